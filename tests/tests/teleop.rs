//! The operator in the loop, from the CLI, on tasks/teleop_slu_recorded.toml: a recorded
//! operator drives the SLU through a throat channel past a forbidden sphere (docs/teleop.md).
//! Each assertion says what it holds; the tolerances are stated where they are set.

use std::path::{Path, PathBuf};

use fulcrum_tests::{csv_column, repo_root, temp_dir, write_scene};
use serde_json::Value;

const DT: f64 = 0.01;

/// How far a fixture may be crossed: its rows are linear in the constrained point and
/// exact for the convex shapes, but the chain's own curvature (the lever arm rotating) is
/// neglected, an error of ½·r·ω²·ΔT² per tick (plugins/virtual_fixture): with shaft
/// samples up to r = 0.1 m from `lars.tool` and the LARS turning at up to ω = 10 deg/s,
/// 1.5e-7 m. (Measured: 2e-14 m on the recorded scene, 4.7e-9 m over the adversarial hour.)
const FIXTURE_TOL: f64 = 1.5e-7;

fn scene() -> PathBuf {
    repo_root().join("tasks/teleop_slu_recorded.toml")
}

fn run(scene: &Path, out: &Path) -> (Value, String) {
    let s = fulcrum_tests::run_scene(scene, out, &["--no-plots"]);
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    (serde_json::from_str(&s).unwrap(), csv)
}

/// Gripper velocity between rows k and k+1 (world, m/s).
fn velocity(g: &[Vec<f64>; 3], k: usize) -> [f64; 3] {
    [0, 1, 2].map(|i| (g[i][k + 1] - g[i][k]) / DT)
}

/// The recorded scene's run: its summary and trajectory, once per test.
fn recorded(name: &str) -> (Value, String) {
    run(&scene(), &temp_dir(name))
}

/// gx, gy, gz of a trajectory.
fn gripper(csv: &str) -> [Vec<f64>; 3] {
    [
        csv_column(csv, "gx"),
        csv_column(csv, "gy"),
        csv_column(csv, "gz"),
    ]
}

/// Over rows `from..to`, the input state is `code` and the gripper does not move
/// (tolerance 1e-12 m/s; measured ≤ 7e-16).
fn holds(csv: &str, from: usize, to: usize, code: f64, what: &str) {
    let g = gripper(csv);
    let state = csv_column(csv, "teleop.state");
    for k in from..to {
        assert_eq!(state[k], code, "t = {} s: not {what}", k as f64 * DT);
        let v = velocity(&g, k);
        assert!(
            v.iter().all(|x| x.abs() < 1e-12),
            "t = {} s ({what}): the gripper moved at {v:?}",
            k as f64 * DT
        );
    }
}

#[test]
fn the_gripper_follows_the_recorded_twist_and_two_lockstep_runs_are_byte_identical() {
    let (s, csv) = recorded("teleop_a");
    let (_, csv_b) = recorded("teleop_b");
    // Replayed on the run's clock: two lockstep runs are byte-identical.
    assert!(csv == csv_b, "two lockstep runs differ");
    assert_eq!(s["ended"], "completed");
    assert_eq!(s["status_counts"]["solved"], 1200, "{}", s["status_counts"]);
    assert_eq!(s["input"]["commands"], 575, "{}", s["input"]);
    // Free space (0.01-1 s, before any fixture binds): the gripper moves at the recorded
    // 2 mm/s along +x. Tolerance 1e-6 m/s (0.05 %): the teleop rows are weighted against
    // the minimum-motion rows, not a constraint (measured 1.6e-7 m/s).
    let g = gripper(&csv);
    for k in 1..100 {
        let v = velocity(&g, k);
        let err = (v[0] - 0.002).abs() + v[1].abs() + v[2].abs();
        assert!(err < 1e-6, "t = {} s: velocity {v:?}", k as f64 * DT);
    }
}

#[test]
fn input_silence_holds_the_gripper() {
    // 0.5 s without commands (6.0-6.5 s): silent from 100 ms after the last one, 41 ticks.
    let (s, csv) = recorded("teleop_silence");
    assert_eq!(s["input"]["ticks"]["silent"], 41, "{}", s["input"]);
    holds(&csv, 609, 650, 4.0, "silent");
}

#[test]
fn nan_input_is_refused_counted_and_holds_the_gripper() {
    // 5 NaN commands (9.0-9.1 s): refused, and the gripper holds until the next valid one.
    let (s, csv) = recorded("teleop_nan");
    assert_eq!(s["input"]["refused"], 5, "{}", s["input"]);
    assert_eq!(s["input"]["ticks"]["refused"], 10, "{}", s["input"]);
    holds(&csv, 900, 910, 5.0, "refused");
    assert!(!csv.contains("NaN"), "a NaN reached the trajectory");
}

#[test]
fn an_open_clutch_holds_the_gripper() {
    // The clutch open for 1 s (3-4 s): 100 ticks held.
    let (s, csv) = recorded("teleop_clutch");
    assert_eq!(s["input"]["ticks"]["clutched"], 100, "{}", s["input"]);
    holds(&csv, 300, 400, 2.0, "clutched");
}

#[test]
fn pushing_past_the_sphere_and_the_throat_the_fixtures_hold() {
    // The burst at 20 mm/s (ten times the reach) into the sphere (6.5-9 s), and the
    // channel: both fixtures bind and hold (within FIXTURE_TOL), whatever the operator asks.
    let (_, csv) = recorded("teleop_fixtures");
    let lump = csv_column(&csv, "lump.min_distance");
    let throat = csv_column(&csv, "throat.min_distance");
    for (k, (l, t)) in lump.iter().zip(&throat).enumerate() {
        assert!(
            *l >= -FIXTURE_TOL && *t >= -FIXTURE_TOL,
            "t = {} s: lump {l}, throat {t}",
            k as f64 * DT
        );
    }
    assert!(
        lump[650..900].iter().any(|l| *l < 1e-6),
        "the burst never reached the sphere: the test would not see a push"
    );
    assert!(
        throat.iter().any(|t| t.abs() < 1e-9),
        "the throat never bound"
    );
}

/// The `TASK.active` columns of a trajectory, by task name.
fn active_columns(csv: &str) -> Vec<(String, Vec<f64>)> {
    let header = csv.lines().next().expect("a header");
    header
        .split(',')
        .filter_map(|h| h.strip_suffix(".active"))
        .map(|t| (t.to_string(), csv_column(csv, &format!("{t}.active"))))
        .collect()
}

/// Every row: `active_rows` counts at least the rows the tasks count (it adds the held
/// rows of higher levels), and the log's `/solver` `active` says what the CSV says.
fn active_rows_add_up(csv: &str, log: &Path) {
    let total = csv_column(csv, "active_rows");
    let per_task = active_columns(csv);
    assert!(!per_task.is_empty(), "no TASK.active column");
    for (k, t) in total.iter().enumerate() {
        let sum: f64 = per_task.iter().map(|(_, v)| v[k]).sum();
        assert!(
            *t >= sum,
            "row {k}: active_rows {t} < {sum}, the tasks' sum"
        );
    }
    let read = fulcrum_log::read(log).unwrap();
    let solver: Vec<&Value> = read
        .messages
        .iter()
        .filter(|m| m.topic == "/solver")
        .map(|m| &m.value)
        .collect();
    assert_eq!(solver.len(), total.len(), "one /solver message per row");
    for (name, col) in &per_task {
        for (k, (m, v)) in solver.iter().zip(col).enumerate() {
            assert_eq!(
                m["active"][name].as_f64(),
                Some(*v),
                "tick {k}, task {name}"
            );
        }
    }
}

/// The issue's finding: a plane fixture holds the gripper on its plane against an
/// operator who pushes into it, and `active_rows` said 0. The answer is rounding-sized
/// there (ṡ ≈ 4e-12, a slack of 5e-19 = ε × the push), which against the answer's own
/// size read as a slack of 1e-7 and was not counted; the activity test now also scales by
/// the rate the objective asks for (the push, 5 mm/s).
#[test]
fn a_plane_that_stops_the_operators_push_is_active_while_it_holds() {
    let dir = temp_dir("teleop_plane");
    // 5 mm/s along world +x for 3 s; the gripper starts at x = 16.8 mm, the plane is at 20.
    let mut rec = String::from("t,vx,vy,vz,wx,wy,wz\n");
    for k in 0..300 {
        rec.push_str(&format!("{},0.005,0,0,0,0,0\n", k as f64 * DT));
    }
    std::fs::write(dir.join("push.csv"), rec).unwrap();
    let scene = write_scene(
        &dir,
        "plane.toml",
        r#"
[[robot]]
name = "lars"
plugin = "lars"
[[robot]]
name = "tool"
plugin = "rigid_tool"
[optimizer]
duration = "3 s"
[input]
source = "recorded"
file = "push.csv"
frame = "world"
timeout = "100 ms"
[[task]]
name = "teleop"
plugin = "teleop"
parameters = { weight_linear = "1000 s/mm", weight_angular = "100 s/rad" }
[[task]]
name = "motion"
plugin = "min_motion"
[[task]]
name = "wall"
plugin = "virtual_fixture"
parameters = { shape = "plane", origin = ["20 mm", "0 mm", "0 mm"], normal = [-1, 0, 0], frame = "gripper" }
"#,
    );
    let out = dir.join("run");
    let (s, csv) = run(&scene, &out);
    assert_eq!(s["status_counts"]["solved"], 300, "{}", s["status_counts"]);
    let d = csv_column(&csv, "wall.min_distance");
    let wall = csv_column(&csv, "wall.active");
    let total = csv_column(&csv, "active_rows");
    let mut held = 0;
    for k in 0..d.len() - 1 {
        if d[k] > 1e-4 {
            // Farther than one tick of the push (50 µm): the plane is not active.
            assert_eq!(wall[k], 0.0, "row {k}: d = {} m, yet active", d[k]);
        }
        // On the plane over the whole tick: the fixture held the gripper there.
        if d[k].abs() < 1e-12 && d[k + 1].abs() < 1e-12 {
            held += 1;
            assert_eq!(
                wall[k], 1.0,
                "row {k}: the plane holds the gripper, wall.active 0"
            );
            assert!(total[k] >= 1.0, "row {k}: active_rows {}", total[k]);
        }
    }
    // The push reaches the plane at 0.64 s: about 230 rows on it.
    assert!(
        held > 200,
        "the gripper sat on the plane for {held} rows only"
    );
    active_rows_add_up(&csv, &out.join("run.mcap"));
}

/// On the recorded scene the throat binds on 905 rows (its `min_distance` within 1e-12
/// of 0 on a row and the next): `throat.active` counts its rows there, and every row's
/// `active_rows` is at least the tasks' sum (in the log too).
#[test]
fn the_throat_is_active_where_it_binds_and_active_rows_add_up() {
    let dir = temp_dir("teleop_active");
    let (_, csv) = run(&scene(), &dir);
    let d = csv_column(&csv, "throat.min_distance");
    let throat = csv_column(&csv, "throat.active");
    let mut bound = 0;
    for k in 0..d.len() - 1 {
        if d[k].abs() < 1e-12 && d[k + 1].abs() < 1e-12 {
            bound += 1;
            assert!(
                throat[k] >= 1.0,
                "row {k}: the throat binds, throat.active 0"
            );
        }
    }
    assert!(bound > 800, "the throat bound on {bound} rows only");
    active_rows_add_up(&csv, &dir.join("run.mcap"));
}

#[test]
fn an_operator_pushing_into_a_joint_limit_stops_the_joint_there_and_the_rest_goes_on() {
    // The SLU's bending θL limited to ≥ 35° (it starts at 45°; unlimited, the recording
    // takes it down to 28.3°): the limit binds. The joint reaches it and never passes it
    // (1e-9 rad); the operator's motion goes on through the other joints.
    let text = std::fs::read_to_string(scene()).unwrap();
    let recording = repo_root().join("tasks/recordings/channel_push.csv");
    let text = text
        .replace(
            "file = \"recordings/channel_push.csv\"",
            &format!("file = \"{}\"", recording.display()),
        )
        .replace(
            "start = { theta_l = \"45 deg\", delta = \"0 deg\" }",
            "start = { theta_l = \"45 deg\", delta = \"0 deg\" }\nlimits = { theta_l = { lower = \"35 deg\", upper = \"90 deg\" } }",
        );
    let dir = temp_dir("teleop_limit");
    let path = write_scene(&dir, "limit.toml", &text);
    let (s, csv) = run(&path, &dir.join("out"));
    assert_eq!(s["ended"], "completed", "{}", s["first_failure"]);
    let lower = 35f64.to_radians();
    let theta_l = csv_column(&csv, "theta_l");
    let low = theta_l.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(low >= lower - 1e-9, "θL {low} rad past its limit {lower}");
    assert!(
        low < lower + 1e-9,
        "θL went down to {} deg only: the push never reached the limit",
        low.to_degrees()
    );
    let gz = csv_column(&csv, "gz");
    assert!(
        gz.last().unwrap() - gz[910] > 0.004,
        "the last phase (+z at 2 mm/s for 2.9 s) did not go on"
    );
}

/// A run's log replays its operator: the recorded scene's run.mcap (`/input`: each command
/// as it arrived, NaN as null) as the `[input] file` of the same scene gives the same
/// trajectory byte for byte, and the same input counts; a log without `/input` is refused.
#[test]
fn a_run_log_replays_its_operator_tick_for_tick() {
    let dir = temp_dir("teleop_replay");
    let (first, csv) = run(&scene(), &dir.join("first"));
    let text = std::fs::read_to_string(scene())
        .unwrap()
        .replace("recordings/channel_push.csv", "first/run.mcap");
    assert!(text.contains("first/run.mcap"));
    let replay = write_scene(&dir, "replay.toml", &text);
    let (second, csv2) = run(&replay, &dir.join("second"));
    assert!(
        csv == csv2,
        "the replay's trajectory differs from the run it replays"
    );
    assert_eq!(first["input"]["ticks"], second["input"]["ticks"]);
    assert_eq!(first["input"]["commands"], second["input"]["commands"]);
    assert_eq!(first["input"]["refused"], second["input"]["refused"]);
    assert_eq!(second["input"]["source"], "recorded run.mcap (log)");

    // The paper's run has no operator: its log cannot stand in for one.
    let plain = dir.join("plain");
    fulcrum_tests::run_scene(
        &repo_root().join("tasks/suture_slu.toml"),
        &plain,
        &["--no-plots", "--duration", "1s"],
    );
    let text = text.replace("first/run.mcap", "plain/run.mcap");
    let bad = write_scene(&dir, "bad_replay.toml", &text);
    let (code, _, err) = fulcrum_tests::run_fulcrum(["check".as_ref(), bad.as_os_str()]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("bad_replay.toml:") && err.contains("has no operator commands (`/input`)"),
        "{err}"
    );
}

#[test]
fn a_bad_input_table_or_recording_is_refused_with_where() {
    let dir = temp_dir("teleop_bad");
    let text = std::fs::read_to_string(scene()).unwrap();
    let bad = text.replace("source = \"recorded\"", "source = \"joystick\"");
    let path = write_scene(&dir, "bad_source.toml", &bad);
    let (code, _, err) = fulcrum_tests::run_fulcrum(["check".as_ref(), path.as_os_str()]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("bad_source.toml:") && err.contains("no input source `joystick`"),
        "{err}"
    );
    assert!(
        err.contains("recorded"),
        "the known sources are named: {err}"
    );

    std::fs::write(
        dir.join("broken.csv"),
        "t,vx,vy,vz,wx,wy,wz\n0,0,0,0,0,0,0\n0.1,0,zero,0,0,0,0\n",
    )
    .unwrap();
    let bad = text.replace("recordings/channel_push.csv", "broken.csv");
    let path = write_scene(&dir, "bad_csv.toml", &bad);
    // `check` refuses what `run` refuses, and `run` refuses it before it takes a folder.
    let (code, _, err) = fulcrum_tests::run_fulcrum(["check".as_ref(), path.as_os_str()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("broken.csv:3:"), "{err}");
    let (code, _, err) = fulcrum_tests::run_fulcrum([
        "run".as_ref(),
        path.as_os_str(),
        "--out".as_ref(),
        dir.join("out").as_os_str(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("broken.csv:3: `zero` in column `vy` is not a number"),
        "{err}"
    );
    assert!(
        !dir.join("out").exists(),
        "a refused scene leaves no output folder"
    );
}

/// The adversarial soak, shortened for CI (docs/teleop.md has the hour): 100 s of
/// tasks/soak_slu_servo.toml, 10,000 optimizer ticks over the 1 kHz servo and simulated
/// motors, a seeded adversarial operator (bursts at 10x, reversals, long pushes, silences,
/// NaN and Inf bursts, clutch). Limit breaches 0, NaN anywhere 0, fixture and row
/// violations beyond tolerance 0, lost log records 0, every tick solved.
#[test]
fn the_adversarial_soak_breaches_nothing_and_loses_nothing() {
    soak(&ONE_TOOL, "soak", None, 10_000);
}

/// The hour of docs/teleop.md (360,000 ticks, 3.6 million servo cycles; about 25 s in a
/// debug build): `cargo test -p fulcrum-tests --test teleop -- --ignored`.
#[test]
#[ignore = "long: the adversarial hour, about 25 s in a debug build; its figures in docs/teleop.md"]
fn the_adversarial_hour_breaches_nothing_and_loses_nothing() {
    soak(&ONE_TOOL, "soak_hour", Some("3600s"), 360_000);
}

/// Issue 20: tasks/soak_two_slu_servo.toml, the soak with two tools (each arm on its own
/// simulated motors, both operators adversarial, seeds 7 and 8), 10,000 ticks: every
/// check of the one-tool soak, and the clearance between the shafts and between the
/// backbones never below d_safe − 1e-9 m (measured: 2.7e-6 m above it at the shafts'
/// nearest, the clearance's 3 um margin; the backbones 6.8e-5 m above it; the hour:
/// 1.2e-6 and 3.0e-6 m), the throat around both shafts never breached beyond the fixture
/// tolerance (measured 1.2e-14 m; the hour 2.2e-8 m).
#[test]
fn the_two_tool_soak_breaches_nothing_and_loses_nothing() {
    soak(&TWO_TOOLS, "soak_two", None, 10_000);
}

/// The two-tool hour (docs/teleop.md): `cargo test -p fulcrum-tests --test teleop --
/// --ignored two_tool`.
#[test]
#[ignore = "long: the two-tool hour; its figures in docs/teleop.md"]
fn the_two_tool_hour_breaches_nothing_and_loses_nothing() {
    soak(&TWO_TOOLS, "soak_two_hour", Some("3600s"), 360_000);
}

/// A soak scene and what its fixtures must hold.
struct Soak {
    /// The scene, under tasks/.
    scene: &'static str,
    /// Task outputs that are distances to a fixture's boundary: never below -FIXTURE_TOL.
    fixtures: &'static [&'static str],
    /// The one that must bind (|d| < 1 um) on more than 100 rows.
    binds: &'static str,
    /// Clearance distances and their d_safe: never below d_safe - 1e-9 m.
    clearances: &'static [(&'static str, f64)],
}

const ONE_TOOL: Soak = Soak {
    scene: "tasks/soak_slu_servo.toml",
    fixtures: &["lump.min_distance", "throat.min_distance"],
    binds: "throat.min_distance",
    clearances: &[],
};

const TWO_TOOLS: Soak = Soak {
    scene: "tasks/soak_two_slu_servo.toml",
    fixtures: &["throat_l.min_distance", "throat_r.min_distance"],
    binds: "throat_r.min_distance",
    clearances: &[("shafts.distance", 1e-3), ("backbones.distance", 1e-3)],
};

fn soak(spec: &Soak, name: &str, duration: Option<&str>, expected_ticks: u64) {
    let scene = repo_root().join(spec.scene);
    let out = temp_dir(name);
    let mut extra = vec!["--no-plots"];
    if let Some(d) = duration {
        extra.extend(["--duration", d]);
    }
    let s: Value = serde_json::from_str(&fulcrum_tests::run_scene(&scene, &out, &extra)).unwrap();
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    println!(
        "soak {name}: {} ticks, statuses {}, input {}, changes {} applied {} refused, row check {}, wall {} s, peak RSS {} B",
        s["ticks"],
        s["status_counts"],
        s["input"],
        s["changes"]["applied"],
        s["changes"]["refused"],
        s["row_check"],
        s["wall_time_s"],
        s["peak_rss_bytes"]
    );
    assert_eq!(s["ended"], "completed", "{}", s["ended_reason"]);
    let ticks = s["ticks"].as_u64().unwrap();
    assert_eq!(ticks, expected_ticks);
    assert_eq!(
        s["status_counts"]["solved"].as_u64(),
        Some(ticks),
        "{}",
        s["status_counts"]
    );
    // The scheduled changes, each repeated with its period, all came due while the
    // operator pushed: the good ones applied, the two bad kinds refused (nothing changed:
    // every later tick still solves and holds, below).
    let sc = fulcrum_host::Scene::load(&scene).unwrap();
    let last_t = (ticks - 1) as f64 * DT;
    let (mut applied, mut refused) = (0u64, 0u64);
    for c in &sc.changes {
        let n = match c.every {
            Some(p) if c.at <= last_t + 1e-9 => ((last_t + 1e-9 - c.at) / p).floor() as u64 + 1,
            _ => u64::from(c.at <= last_t + 1e-9),
        };
        if c.value.contains("kg") || c.parameter == "no_such_parameter" {
            refused += n;
        } else {
            applied += n;
        }
    }
    assert!(applied > 0 && refused > 0, "the soak scene has no changes");
    assert_eq!(
        s["changes"]["applied"].as_u64(),
        Some(applied),
        "{}",
        s["changes"]
    );
    assert_eq!(
        s["changes"]["refused"].as_u64(),
        Some(refused),
        "{}",
        s["changes"]
    );
    // The adversary did what it is for.
    let input = &s["input"];
    for k in ["refused", "silent", "clutched"] {
        assert!(input["ticks"][k].as_u64().unwrap() > 50, "{k}: {input}");
    }
    // No row of any answer violates its constraint beyond the check's tolerance.
    let rc = &s["row_check"];
    assert!(
        rc["max_scaled_violation"].as_f64().unwrap() <= rc["tolerance"].as_f64().unwrap(),
        "{rc}"
    );
    // Lost records: none dropped, and the log has one /solver message per tick and the
    // final state.
    assert_eq!(s["telemetry_dropped"], 0);
    let log = fulcrum_log::read(&out.join("run.mcap")).unwrap();
    assert!(!log.truncated);
    let solver = log.messages.iter().filter(|m| m.topic == "/solver").count() as u64;
    assert_eq!(solver, ticks + 1, "records in the log");
    assert_eq!(
        csv.lines().count() as u64,
        ticks + 2,
        "rows in trajectory.csv"
    );
    // NaN nowhere: not in a setpoint, a measurement, a pose or an output.
    for (i, line) in csv.lines().enumerate().skip(1) {
        assert!(
            !line.contains("NaN") && !line.contains("inf"),
            "row {i}: {line}"
        );
    }
    // Joint limits and speed limits: the setpoints stay within [lower, upper] (1e-9 in SI)
    // and move no faster than max_speed (relative 1e-6); the measured joints within the
    // servo's tracking tolerance of them (1 mm, 1 deg).
    let built = fulcrum_tests::build_text("soak_limits", &std::fs::read_to_string(&scene).unwrap())
        .unwrap();
    let mut at_limit = 0;
    for j in built.controller.chain().joints() {
        let q = csv_column(&csv, &j.name);
        let reached = q
            .iter()
            .filter(|x| (*x - j.lower).abs() < 1e-6 || (*x - j.upper).abs() < 1e-6)
            .count();
        println!("soak: {} at a position limit on {reached} rows", j.name);
        at_limit += usize::from(reached > 0);
        let m = csv_column(&csv, &format!("measured_{}", j.name));
        let tol = match j.motion {
            fulcrum_core::Motion::Linear => 1e-3,
            fulcrum_core::Motion::Angular => 1f64.to_radians(),
        };
        for (k, (x, y)) in q.iter().zip(&m).enumerate() {
            assert!(
                *x >= j.lower - 1e-9 && *x <= j.upper + 1e-9,
                "{} = {x} at row {k}, limits [{}, {}]",
                j.name,
                j.lower,
                j.upper
            );
            assert!(
                (x - y).abs() <= tol,
                "{}: measured {y}, setpoint {x} at row {k}",
                j.name
            );
        }
        if j.max_speed.is_finite() {
            for k in 0..q.len() - 1 {
                let v = (q[k + 1] - q[k]).abs() / DT;
                assert!(
                    v <= j.max_speed * (1.0 + 1e-6),
                    "{} at {v} > {} at row {k}",
                    j.name,
                    j.max_speed
                );
            }
        }
    }
    assert!(
        at_limit > 0,
        "the operator never pushed a joint into a limit"
    );
    // The fixtures hold (commanded), whatever the operator pushes; the throat binds.
    for name in spec.fixtures {
        let d = csv_column(&csv, name);
        let low = d.iter().cloned().fold(f64::INFINITY, f64::min);
        let bound = d.iter().filter(|x| x.abs() < 1e-6).count();
        println!("soak: {name} down to {low:e} m, bound (|d| < 1 µm) on {bound} rows");
        assert!(low >= -FIXTURE_TOL, "{name} down to {low} m");
        if *name == spec.binds {
            assert!(bound > 100, "{name} bound on {bound} rows only");
        }
    }
    for (name, d_safe) in spec.clearances {
        let d = csv_column(&csv, name);
        assert_eq!(d.len() as u64, ticks + 1, "{name}");
        let low = d.iter().cloned().fold(f64::INFINITY, f64::min);
        let bound = d.iter().filter(|x| (**x - d_safe).abs() < 2e-6).count();
        println!(
            "soak: {name} down to d_safe {:+e} m, within 2 µm of it on {bound} rows",
            low - d_safe
        );
        assert!(
            low >= d_safe - 1e-9,
            "{name} down to {low:e} m (d_safe {d_safe})"
        );
    }
}

/// `fulcrum teleop` through a pseudo-terminal (tests/python/teleop_pty.py): the screen
/// comes up with the joints against their limits, holding `d` for 1 s moves the gripper
/// along +x at the keyboard's 2 mm/s, and `q` stops the run in a controlled way (exit 0,
/// `ended` = `stopped`, drives deactivated, the log complete).
#[test]
fn the_terminal_ui_takes_keys_moves_the_gripper_and_q_stops() {
    let dir = temp_dir("teleop_pty");
    let out = dir.join("out");
    let script = repo_root().join("tests/python/teleop_pty.py");
    let o = std::process::Command::new(fulcrum_tests::python::python())
        .arg(&script)
        .arg(fulcrum_tests::fulcrum_bin())
        .arg(scene())
        .arg(&out)
        .output()
        .expect("python3 (the pty driver needs it)");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let r: Value = serde_json::from_str(stdout.trim()).unwrap_or_else(|e| panic!("{e}: {stdout}"));
    assert_eq!(r["started"], true, "the screen never came up: {r}");
    assert_eq!(r["exit"], 0, "{r}");
    for k in [
        "saw_active",
        "saw_bars",
        "saw_keys_line",
        "saw_prompt",
        "saw_applied",
        "saw_refused",
    ] {
        assert_eq!(r[k], true, "{k}: {}", r["last_frame"]);
    }
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["ended"], "stopped", "{}", s["ended_reason"]);
    assert_eq!(s["mode"], "realtime");
    assert_eq!(s["input"]["source"], "keyboard");
    // The prompt's two changes went the one path: one applied, one refused.
    assert_eq!(s["changes"]["applied"], 1, "{}", s["changes"]);
    assert_eq!(s["changes"]["refused"], 1, "{}", s["changes"]);
    assert!(
        s["input"]["ticks"]["active"].as_u64().unwrap() > 50,
        "{}",
        s["input"]
    );
    // About 1.15 s of +x at 2 mm/s (the held second and the key's hold time); a loaded
    // machine may stretch or shorten the key repeats: 1-4 mm.
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let (gx, gy) = (csv_column(&csv, "gx"), csv_column(&csv, "gy"));
    let dx = gx.last().unwrap() - gx[0];
    let dy = (gy.last().unwrap() - gy[0]).abs();
    assert!(dx > 1e-3 && dx < 4e-3, "the gripper moved {dx} m along x");
    assert!(dy < 1e-4, "and {dy} m along y");
    let log = fulcrum_log::read(&out.join("run.mcap")).unwrap();
    assert!(!log.truncated, "the log was not closed");
}

/// Sources are plugins too (kind `source`): tasks/teleop_slu_sine.toml's operator is the
/// `sine_input` plugin (plugins/sine_input), 2 mm/s·sin(π t) along world y at 50 Hz until
/// 8 s. The gripper follows the command in force (the latest sent at or before each tick)
/// within 1e-6 m/s, as with the recorded source, and holds once the plugin falls silent
/// (the runtime's time-out, not the plugin, decides: ≤ 1e-12 m/s).
#[test]
fn a_source_plugin_drives_the_gripper_and_its_silence_holds() {
    let out = temp_dir("teleop_sine");
    let (s, csv) = run(&repo_root().join("tasks/teleop_slu_sine.toml"), &out);
    assert_eq!(s["input"]["source"], "sine_input", "{}", s["input"]);
    let (g, t) = (gripper(&csv), csv_column(&csv, "t"));
    let mut worst = 0.0f64;
    for k in 0..790 {
        let sent = (t[k] * 50.0 + 1e-9).floor() / 50.0;
        let want = 2e-3 * (std::f64::consts::PI * sent).sin();
        let v = velocity(&g, k);
        worst = worst
            .max((v[1] - want).abs())
            .max(v[0].abs())
            .max(v[2].abs());
    }
    println!("sine source: worst velocity error {worst:e} m/s over 7.9 s");
    assert!(
        worst < 1e-6,
        "the gripper's velocity is {worst} m/s off the command"
    );
    // The last command is sent at 7.98 s; silence from 8.08 s (100 ms time-out).
    holds(
        &csv,
        812,
        t.len() - 2,
        4.0,
        "silent after the plugin stopped",
    );
    // `fulcrum plugins` lists it with its kind.
    let (code, list, err) = fulcrum_tests::run_fulcrum(["plugins"]);
    assert_eq!(code, 0, "{err}");
    assert!(
        list.lines()
            .any(|l| l.contains("sine_input") && l.contains("source")),
        "{list}"
    );
}

/// A source plugin that panics in `poll` (tests/fixtures/panicky_source) is caught at the
/// ABI: the run ends in FAULT (exit 3) naming the plugin and the call, the drives are off,
/// the log is whole; the host never goes down.
#[test]
fn a_source_plugin_that_panics_faults_the_run_and_names_itself() {
    let dir = temp_dir("teleop_panicky_source");
    let text = std::fs::read_to_string(scene())
        .unwrap()
        .replacen(
            "[scene]\n",
            &format!(
                "[scene]\nplugin_path = [{:?}]\n",
                fulcrum_tests::fixture_dir().display().to_string()
            ),
            1,
        )
        .replace(
            "source = \"recorded\"\nfile = \"recordings/channel_push.csv\"",
            "source = \"panicky_source\"\nparameters = { panic_at = \"0.5 s\" }",
        );
    assert!(text.contains("panicky_source"));
    let path = write_scene(&dir, "panicky.toml", &text);
    let (summary, stdout) =
        fulcrum_tests::run_scene_exiting(&path, &dir.join("out"), &["--no-plots"], 3);
    let s: Value = serde_json::from_str(&summary).unwrap();
    assert_eq!(s["ended"], "fault");
    let why = s["ended_reason"].as_str().unwrap_or("");
    assert!(
        why.contains("panicky_source") && why.contains("poll") && why.contains("panicked"),
        "{why}\n{stdout}"
    );
    assert!(
        !fulcrum_log::read(&dir.join("out/run.mcap"))
            .unwrap()
            .truncated
    );
}

/// The gamepad source plugin (plugins/gamepad, the Linux joystick interface) driven through
/// a FIFO that speaks the kernel's protocol (8-byte `js_event`s), as a person with a pad
/// would, in real time: deadman held and the left stick full down for 1 s moves the
/// gripper 2 mm along −y (the default 2 mm/s at full deflection; 15 % for the test's
/// sleeps), not along x; the stick pushed with the deadman released moves nothing
/// (`released`); the pad unplugged (the FIFO closed) is silence, which holds.
#[test]
fn a_gamepad_drives_the_gripper_through_the_joystick_interface() {
    use std::io::Write;
    let dir = temp_dir("teleop_gamepad");
    let fifo = dir.join("js0");
    let ok = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .expect("mkfifo");
    assert!(ok.success(), "mkfifo {}", fifo.display());
    let text = std::fs::read_to_string(scene()).unwrap().replace(
        "source = \"recorded\"\nfile = \"recordings/channel_push.csv\"",
        &format!(
            "source = \"gamepad\"\nparameters = {{ device = {:?} }}",
            fifo.display().to_string()
        ),
    );
    assert!(text.contains("gamepad"));
    let path = write_scene(&dir, "gamepad.toml", &text);
    let writer = {
        let fifo = fifo.clone();
        std::thread::spawn(move || {
            let ev = |value: i16, kind: u8, number: u8| {
                let v = value.to_le_bytes();
                [0u8, 0, 0, 0, v[0], v[1], kind, number]
            };
            // Blocks until the plugin opens the device.
            let mut pad = std::fs::OpenOptions::new().write(true).open(&fifo).unwrap();
            let mut send = |events: &[[u8; 8]]| {
                for e in events {
                    pad.write_all(e).unwrap();
                }
                pad.flush().unwrap();
            };
            send(&[ev(1, 0x81, 4), ev(0, 0x82, 0), ev(0, 0x82, 1)]);
            std::thread::sleep(std::time::Duration::from_millis(500));
            // The left stick full down: −y.
            send(&[ev(32767, 2, 1)]);
            std::thread::sleep(std::time::Duration::from_millis(1000));
            send(&[ev(0, 2, 1)]);
            std::thread::sleep(std::time::Duration::from_millis(500));
            send(&[ev(0, 1, 4), ev(32767, 2, 1)]);
            std::thread::sleep(std::time::Duration::from_millis(500));
            // Unplugged.
        })
    };
    let out = dir.join("out");
    let s: Value = serde_json::from_str(&fulcrum_tests::run_scene(
        &path,
        &out,
        &["--no-plots", "--realtime", "--duration", "4s"],
    ))
    .unwrap();
    writer.join().unwrap();
    assert_eq!(s["ended"], "completed", "{}", s["ended_reason"]);
    let input = &s["input"];
    assert_eq!(input["source"], "gamepad", "{input}");
    for (k, at_least) in [("active", 100), ("released", 20), ("silent", 50)] {
        assert!(
            input["ticks"][k].as_u64().unwrap() >= at_least,
            "{k}: {input}"
        );
    }
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let g = gripper(&csv);
    let (dx, dy) = (
        g[0].last().unwrap() - g[0][0],
        g[1].last().unwrap() - g[1][0],
    );
    println!("gamepad: moved {dx:e} m along x, {dy:e} m along y; input {input}");
    assert!((dy + 2e-3).abs() < 3e-4, "moved {dy} m along y for −2 mm");
    assert!(dx.abs() < 1e-5, "and {dx} m along x");

    // No pad: refused, saying what to connect.
    let missing = text.replace(&fifo.display().to_string(), "/nonexistent/js9");
    let path = write_scene(&dir, "no_pad.toml", &missing);
    let (code, _, err) = fulcrum_tests::run_fulcrum([
        "run".as_ref(),
        path.as_os_str(),
        "--out".as_ref(),
        dir.join("no_pad_out").as_os_str(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("cannot open the gamepad `/nonexistent/js9`"),
        "{err}"
    );
}

/// Issue 20 item 5: in `fulcrum teleop` of a scene whose input drives two tools
/// (tasks/two_slu_two_operators.toml), Tab switches the tool the keys move: `d` held for
/// 1 s drives the left tool (its teleop task sees the keyboard's 2 mm/s, the right one's
/// zero), then Tab, and `w` held for 1 s drives the right one (and the left one holds).
#[test]
fn tab_switches_the_tool_the_keyboard_drives() {
    let dir = temp_dir("teleop_tab");
    let out = dir.join("out");
    let o = std::process::Command::new(fulcrum_tests::python::python())
        .arg(repo_root().join("tests/python/teleop_pty.py"))
        .arg(fulcrum_tests::fulcrum_bin())
        .arg(repo_root().join("tasks/two_slu_two_operators.toml"))
        .arg(&out)
        .arg("tab")
        .output()
        .expect("python3 (the pty driver needs it)");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let r: Value = serde_json::from_str(stdout.trim()).unwrap_or_else(|e| panic!("{e}: {stdout}"));
    assert_eq!(r["exit"], 0, "{r}");
    for k in ["started", "saw_first_selected", "switched"] {
        assert_eq!(r[k], true, "{k}: {}", r["last_frame"]);
    }
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let t = csv_column(&csv, "t");
    let left = csv_column(&csv, "teleop_l.v_desired");
    let right = csv_column(&csv, "teleop_r.v_desired");
    // The ticks each tool was commanded to move, and when.
    let moving = |v: &[f64]| -> Vec<f64> {
        t.iter()
            .zip(v)
            .filter(|(_, x)| (**x - 2e-3).abs() < 1e-9)
            .map(|(t, _)| *t)
            .collect()
    };
    let (l, rr) = (moving(&left), moving(&right));
    assert!(
        l.len() > 50,
        "the left tool was driven on {} ticks",
        l.len()
    );
    assert!(
        rr.len() > 50,
        "the right tool was driven on {} ticks",
        rr.len()
    );
    // One at a time: every tick of the left one's motion comes before the right one's.
    assert!(
        l.last().unwrap() < rr.first().unwrap(),
        "left until {} s, right from {} s",
        l.last().unwrap(),
        rr.first().unwrap()
    );
    let both = left
        .iter()
        .zip(&right)
        .filter(|(a, b)| **a > 0.0 && **b > 0.0)
        .count();
    assert_eq!(both, 0, "both tools driven on {both} ticks");
}
