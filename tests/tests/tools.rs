//! Several tools in one QP (issue 20): tasks/two_slu_throat.toml, two LARS + SLU arms in
//! one throat, the right tool pushed into the left one while the left sutures. The
//! clearance rows hold both pairs (backbones, shafts) at d_safe = 1 mm on every row.
//!
//! Tolerances: the linearized rows land within the measured second-order error of d_safe:
//! 2.0e-9 m below it at worst for the backbones (the approach's first binding tick),
//! 0 for the shafts; asserted at 1e-8 m. The suture's drift stays within 5.1e-7 m
//! (ε = 1e-7 m: in one level the left arm gives way to the clearance, up to its LARS's
//! speed limits, and the centre's linearization error of those ticks adds to ε;
//! docs/robots.md); asserted at 6e-7 m.

use fulcrum_tests::{csv_column, repo_root, run_scene, temp_dir};

#[test]
fn two_tools_in_one_throat_keep_their_clearance_while_one_sutures() {
    let out = temp_dir("two_slu_throat");
    let summary: serde_json::Value = serde_json::from_str(&run_scene(
        &repo_root().join("tasks/two_slu_throat.toml"),
        &out,
        &["--no-plots"],
    ))
    .unwrap();
    assert_eq!(
        summary["status_counts"],
        serde_json::json!({"solved": 2000})
    );
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let backbones = csv_column(&csv, "backbones.distance");
    let shafts = csv_column(&csv, "shafts.distance");
    assert_eq!(backbones.len(), 2001);
    let low = |v: &[f64]| v.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(
        low(&backbones) >= 1e-3 - 1e-8,
        "backbones at {:e} m",
        low(&backbones)
    );
    assert!(
        low(&shafts) >= 1e-3 - 1e-8,
        "shafts at {:e} m",
        low(&shafts)
    );
    // The push is stopped by the clearance: it binds, for hundreds of ticks.
    let binding = backbones.iter().filter(|d| **d < 1e-3 + 1e-8).count();
    assert!(
        binding > 100,
        "the backbones' clearance bound on {binding} ticks"
    );
    // Without it the right tool would have gone 40 mm towards the left one: the two tips
    // start 35 mm apart.
    let drift = csv_column(&csv, "suture.drift");
    let worst = drift.iter().cloned().fold(0.0f64, f64::max);
    assert!(worst <= 6e-7, "the suture drifted {worst:e} m");
}

/// Issue 20: tasks/two_slu_teleop_recorded.toml, the right tool driven by a recorded
/// operator into the left one (2 mm/s, then 20 mm/s: ten times the reach speed), then
/// through the channel wall. Every tick solved; the clearance (backbones and shafts) at
/// least d_safe − 1e-9 m on every row while the push is refused (measured: backbones
/// 1.1e-7 m above d_safe at their nearest, shafts 4.3e-9 m above); the push does reach
/// d_safe and stays pressed there (refused, not lost); the left tool's suture drift at
/// most 1e-9 m throughout (measured 2.6e-10 m: the left arm never yields, level 1); the
/// right shaft held at the throat's wall (measured 3.5e-18 m into it; the fixture keeps
/// no linearization margin, asserted at 1e-8 m) once the second burst reaches it.
#[test]
fn a_recorded_operator_pushing_one_tool_into_the_other_is_refused_and_the_suture_holds() {
    let out = temp_dir("two_slu_teleop_recorded");
    let summary: serde_json::Value = serde_json::from_str(&run_scene(
        &repo_root().join("tasks/two_slu_teleop_recorded.toml"),
        &out,
        &["--no-plots"],
    ))
    .unwrap();
    assert_eq!(summary["status_counts"], serde_json::json!({"solved": 800}));
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let t = csv_column(&csv, "t");
    let low = |v: &[f64]| v.iter().cloned().fold(f64::INFINITY, f64::min);
    let d_safe = 1e-3;
    for body in ["backbones", "shafts"] {
        let d = csv_column(&csv, &format!("{body}.distance"));
        assert_eq!(d.len(), 801);
        assert!(low(&d) >= d_safe - 1e-9, "{body} at {:e} m", low(&d));
    }
    // The first burst (2-4 s, towards the left tool) is refused at d_safe: the backbones
    // reach it (within 1 um) and the right tool stays pressed against the left one (within
    // 1 mm of d_safe, from 10 mm at the start; it slides along, seeking -x) to its end.
    let backbones = csv_column(&csv, "backbones.distance");
    let held: Vec<f64> = t
        .iter()
        .zip(&backbones)
        .filter(|(t, _)| (3.0..4.0).contains(*t))
        .map(|(_, d)| *d)
        .collect();
    assert!(!held.is_empty());
    let high = held.iter().cloned().fold(0.0f64, f64::max);
    assert!(
        low(&held) - d_safe < 1e-6 && high < d_safe + 1e-3,
        "the backbones between 3 and 4 s: {:e} .. {high:e} m",
        low(&held)
    );
    let drift = csv_column(&csv, "suture.drift");
    let worst = drift.iter().cloned().fold(0.0f64, f64::max);
    assert!(worst <= 1e-9, "the suture drifted {worst:e} m");
    // The second burst (4-7 s, +x) drives the right shaft to the throat's wall and no
    // further.
    let wall = csv_column(&csv, "throat_r.min_distance");
    assert!(
        low(&wall) >= -1e-8,
        "the right shaft {:e} m into the wall",
        -low(&wall)
    );
    let at_wall = t
        .iter()
        .zip(&wall)
        .filter(|(t, w)| **t > 4.0 && w.abs() < 1e-6)
        .count();
    assert!(
        at_wall > 100,
        "the right shaft at the wall on {at_wall} ticks"
    );
}

/// Issue 21 item 5: in a scene of several tools the suture figures are the suturing
/// tool's. The gripper is the last tool, the right one the operator pushes about; the
/// suture turns the left one. summary.json, report.json and the printout said the right
/// tool's 31 mm of "drift" and its "rotation"; they now say the left suture's: its centre
/// within 1e-9 m of its start (the same figure as the suture task's own `drift` output,
/// to 1e-15 m), 8 s at 1 deg/s about its start z axis (to 1e-5 deg; measured 7.99999976).
#[test]
fn the_suture_figures_of_a_two_tool_scene_are_the_suturing_tools() {
    let out = temp_dir("two_slu_suture_figures");
    let (summary, stdout) = fulcrum_tests::run_scene_printing(
        &repo_root().join("tasks/two_slu_teleop_recorded.toml"),
        &out,
        &[],
    );
    let s: serde_json::Value = serde_json::from_str(&summary).unwrap();
    assert_eq!(
        s["suture"],
        serde_json::json!({"task": "suture", "frame": "slu_l.tool"})
    );
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let own = csv_column(&csv, "suture.drift")
        .into_iter()
        .fold(0.0f64, f64::max);
    let drift = s["max_drift_m"].as_f64().unwrap();
    assert!(drift <= 1e-9, "the suture drift is {drift:e} m");
    assert!(
        (drift - own).abs() <= 1e-15,
        "{drift:e} m, the task says {own:e} m"
    );
    let deg = s["rotation_deg"].as_f64().unwrap();
    assert!((deg - 8.0).abs() < 1e-5, "rotation {deg} deg");
    assert!(
        stdout.contains("suture `suture` (frame slu_l.tool): max drift of its centre"),
        "{stdout}"
    );
    assert!(out.join("drift.png").is_file(), "no drift figure");
    // The log has the left tool's pose on its own channels: the report says the same.
    let o = std::process::Command::new(fulcrum_tests::fulcrum_bin())
        .args(["report", "--no-plots", "--out"])
        .arg(out.join("report"))
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report/report.json")).unwrap())
            .unwrap();
    for key in ["suture", "max_drift_m", "rotation_deg"] {
        assert_eq!(r[key], s[key], "{key}");
    }
}

/// Issue 20 item 4: `[[backend]]` tables say which joints they drive; a table that does
/// not, a robot or joint the scene lacks, or a joint two tables claim is refused by
/// `fulcrum check` (exit 2) at the `line:col` where it is written, naming what would be
/// right. The two-arm scene itself checks out, each backend with its joints.
#[test]
fn backend_tables_name_their_joints_or_are_refused_where_written() {
    let text = std::fs::read_to_string(repo_root().join("tasks/two_slu_servo.toml")).unwrap();
    let dir = temp_dir("backend_tables");
    let check = |name: &str, text: &str| {
        let path = dir.join(format!("{name}.toml"));
        std::fs::write(&path, text).unwrap();
        let o = std::process::Command::new(fulcrum_tests::fulcrum_bin())
            .arg("check")
            .arg(&path)
            .output()
            .unwrap();
        let all = format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        (o.status.code(), all, path)
    };
    let (code, out, _) = check("ok", &text);
    assert_eq!(code, Some(0), "{out}");
    assert!(
        out.contains("backend `left`: plugin `dynamixel`") && out.contains("for lars_l.d1,"),
        "{out}"
    );
    assert!(out.contains("backend `right`: plugin `sim_motor`"), "{out}");
    // Where `needle` starts in `text`, as `line:col` (1-based).
    let at = |text: &str, needle: &str| {
        let i = text.find(needle).unwrap_or_else(|| panic!("no `{needle}`"));
        let line = text[..i].matches('\n').count() + 1;
        let col = i - text[..i].rfind('\n').map_or(0, |n| n + 1) + 1;
        format!("{line}:{col}")
    };
    let left = "robots = [\"lars_l\", \"slu_l\"]";
    let right = "robots = [\"lars_r\", \"slu_r\"]";
    for (name, edited, needle, said) in [
        (
            "unknown_robot",
            text.replace(left, "robots = [\"lars_x\", \"slu_l\"]"),
            "\"lars_x\"",
            "backend `left`: no robot `lars_x` in the scene",
        ),
        (
            "unknown_robot_named",
            text.replace(left, "robots = [\"lars_x\", \"slu_l\"]"),
            "\"lars_x\"",
            "one of: lars_l, slu_l, lars_r, slu_r",
        ),
        (
            "unknown_joint",
            text.replace(right, "robots = [\"lars_r\"]\njoints = [\"slu_r.nope\"]"),
            "\"slu_r.nope\"",
            "backend `right`: no joint `slu_r.nope` in the scene",
        ),
        (
            "claimed_twice",
            text.replace(right, "robots = [\"lars_r\", \"slu_r\", \"slu_l\"]"),
            "\"slu_l\"]\nparameters = { counts",
            "joint `slu_l.theta_l` is already driven by backend `left`",
        ),
    ] {
        let (code, out, path) = check(name, &edited);
        assert_eq!(code, Some(2), "{name}: {out}");
        let loc = format!("{}:{}:", path.display(), at(&edited, needle));
        assert!(out.contains(&loc), "{name}: expected {loc} in\n{out}");
        assert!(out.contains(said), "{name}: expected `{said}` in\n{out}");
    }
    // A table of several that names no joints: refused at the table, with the remedy.
    let edited = text.replace(&format!("{left}\n"), "");
    let (code, out, _) = check("unnamed", &edited);
    assert_eq!(code, Some(2), "{out}");
    assert!(
        out.contains("[[backend]] `left` does not say which joints it drives")
            && out.contains("`robots = [\"ROBOT\", ...]`"),
        "{out}"
    );
}

/// Issue 20 item 5: two operators, one tool each, from one input (tasks/
/// two_slu_two_operators.toml: a recording whose `tool` column names each command's tool,
/// `[input] tools = ["slu_l", "slu_r"]`). Each teleop task sees its own tool's stream: a
/// NaN on the left stream holds the left tool (refused) while the right one stays active;
/// both tools move (the backbones close faster than one tool alone could: 5 mm/s each);
/// the clearance stops them at d_safe − 1e-9 m at worst (measured 7.1e-9 m above it); the
/// summary counts each tool's stream; the run's log replays to the same trajectory, byte
/// for byte, each command to its tool.
#[test]
fn two_operators_drive_two_tools_each_its_own_stream() {
    let out = temp_dir("two_operators");
    let scene = repo_root().join("tasks/two_slu_two_operators.toml");
    let summary: serde_json::Value =
        serde_json::from_str(&run_scene(&scene, &out.join("run"), &["--no-plots"])).unwrap();
    assert_eq!(summary["status_counts"], serde_json::json!({"solved": 400}));
    let tools = &summary["input"]["tools"];
    assert_eq!(tools["slu_l"]["commands"], 200, "{tools}");
    assert_eq!(tools["slu_l"]["refused"], 5, "{tools}");
    assert_eq!(tools["slu_r"]["refused"], 0, "{tools}");
    assert_eq!(tools["slu_r"]["ticks"]["active"], 400, "{tools}");
    let csv = std::fs::read_to_string(out.join("run/trajectory.csv")).unwrap();
    let t = csv_column(&csv, "t");
    let left = csv_column(&csv, "teleop_l.state");
    let right = csv_column(&csv, "teleop_r.state");
    for ((t, l), r) in t.iter().zip(&left).zip(&right) {
        if (2.0..2.095).contains(t) {
            assert_eq!((*l, *r), (5.0, 1.0), "at {t} s: left {l}, right {r}");
        }
    }
    let d = csv_column(&csv, "backbones.distance");
    let at = |s: f64| d[t.iter().position(|x| (x - s).abs() < 1e-9).unwrap()];
    let closing = (at(0.5) - at(1.0)) / 0.5;
    assert!(closing > 6e-3, "the backbones closed at {closing} m/s");
    for body in ["backbones", "shafts"] {
        let d = csv_column(&csv, &format!("{body}.distance"));
        let low = d.iter().cloned().fold(f64::INFINITY, f64::min);
        assert!(low >= 1e-3 - 1e-9, "{body} at {low:e} m");
    }
    // The log replays: each /input message names its tool.
    let text = std::fs::read_to_string(&scene).unwrap().replace(
        "file = \"recordings/two_operators.csv\"",
        &format!("file = \"{}\"", out.join("run/run.mcap").display()),
    );
    let replay = out.join("replay.toml");
    std::fs::write(&replay, text).unwrap();
    run_scene(&replay, &out.join("replayed"), &["--no-plots"]);
    let again = std::fs::read_to_string(out.join("replayed/trajectory.csv")).unwrap();
    assert!(again == csv, "the replay differs from the run");
}

/// `[input] tools` names the scene's tools, each once; a recording's `tool` column names
/// one of them, and a recording with one needs them: each refused where it is written.
#[test]
fn input_tools_are_the_scenes_and_a_recording_names_only_them() {
    let scene = std::fs::read_to_string(repo_root().join("tasks/two_slu_two_operators.toml"))
        .unwrap()
        .replace(
            "file = \"recordings/",
            &format!(
                "file = \"{}/",
                repo_root().join("tasks/recordings").display()
            ),
        );
    let dir = temp_dir("input_tools");
    let check = |name: &str, text: &str| {
        let path = dir.join(format!("{name}.toml"));
        std::fs::write(&path, text).unwrap();
        let o = std::process::Command::new(fulcrum_tests::fulcrum_bin())
            .args(["run", "--no-plots", "--out"])
            .arg(dir.join(format!("{name}-run")))
            .arg(&path)
            .output()
            .unwrap();
        let all = format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        (o.status.code(), all)
    };
    let tools = "tools = [\"slu_l\", \"slu_r\"]";
    let (code, out) = check(
        "unknown",
        &scene.replace(tools, "tools = [\"slu_l\", \"lars_r\"]"),
    );
    assert_eq!(code, Some(2), "{out}");
    assert!(
        out.contains("[input] tools: no tool `lars_r` in the scene")
            && out.contains("slu_l, slu_r"),
        "{out}"
    );
    let (code, out) = check(
        "twice",
        &scene.replace(tools, "tools = [\"slu_l\", \"slu_l\"]"),
    );
    assert_eq!(code, Some(2), "{out}");
    assert!(out.contains("`slu_l` is named twice"), "{out}");
    let (code, out) = check("none", &scene.replace(tools, ""));
    assert_eq!(code, Some(2), "{out}");
    assert!(
        out.contains("two_operators.csv:1:") && out.contains("names no `tools`"),
        "{out}"
    );
    let (code, out) = check("other", &scene.replace(tools, "tools = [\"slu_l\"]"));
    assert_eq!(code, Some(2), "{out}");
    assert!(
        out.contains("two_operators.csv:3:") && out.contains("tool `slu_r` is not one of"),
        "{out}"
    );
}
