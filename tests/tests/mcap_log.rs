//! The run's MCAP log (run.mcap), read by someone else's reader: the Python `mcap` package
//! from PyPI (in the tests' own virtual environment: `fulcrum_tests::python`).
//! One message per tick per channel, values equal to the CSV export, a summary section
//! whose statistics, CRCs and offsets that reader accepts; `fulcrum report` re-makes the
//! summary from the log alone; a killed run's log reads up to its last record and is
//! repaired into a complete file; what is not a log is refused at once (exit 2); a damaged
//! log is reported around its damage (exit 6).

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use fulcrum_tests::{csv_column as column, fulcrum_bin, repo_root, run_scene, temp_dir};
use serde_json::Value;

/// Runs the tests' Python (its venv has the `mcap` package) with `args`.
fn python(args: &[&std::ffi::OsStr]) -> Output {
    let python = fulcrum_tests::python::python();
    Command::new(&python)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", python.display()))
}

/// The Python reader's view of a log (`make_reader(f).iter_messages()`, the default entry
/// point, which reads the footer and the summary first): `Err` with its error when it
/// cannot read it.
fn python_try_read(log: &Path) -> Result<Value, String> {
    let script = repo_root().join("tests/python/read_mcap.py");
    let o = python(&[script.as_os_str(), log.as_os_str()]);
    if o.status.success() {
        Ok(serde_json::from_slice(&o.stdout).unwrap())
    } else {
        Err(String::from_utf8_lossy(&o.stderr).into_owned())
    }
}

fn python_read(log: &Path) -> Value {
    python_try_read(log).unwrap_or_else(|e| panic!("the Python mcap reader failed:\n{e}"))
}

/// The summary as the Python reader sees it, with the CRCs checked: the data section's by
/// its `StreamReader(validate_crcs=True)` (which raises on a mismatch), the summary's here.
const SUMMARY_PY: &str = r#"
import json, struct, sys, zlib
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader

path = sys.argv[1]
with open(path, "rb") as f:
    reader = make_reader(f)
    counts = {}
    for _schema, channel, _message in reader.iter_messages():
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
    summary = reader.get_summary()
topics = {c.id: c.topic for c in summary.channels.values()}
st = summary.statistics
with open(path, "rb") as f:
    records = sum(1 for _ in StreamReader(f, validate_crcs=True).records)
data = open(path, "rb").read()
_op, _len, summary_start, _offsets, crc = struct.unpack("<BQQQI", data[-37:-8])
print(json.dumps({
    "counts": counts,
    "statistics": {topics[k]: v for k, v in st.channel_message_counts.items() if v > 0},
    "message_count": st.message_count,
    "channel_count": st.channel_count,
    "metadata": [m.name for m in summary.metadata_indexes],
    "summary_crc_ok": zlib.crc32(data[summary_start:-12]) == crc,
    "records": records,
}))
"#;

fn python_summary(log: &Path) -> Value {
    let o = python(&["-c".as_ref(), SUMMARY_PY.as_ref(), log.as_os_str()]);
    assert!(
        o.status.success(),
        "the Python mcap reader refused the summary of {}:\n{}",
        log.display(),
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

/// Checks the Python reader's summary of a log: statistics equal to the messages it
/// iterated (and to `messages`, ours), both CRCs good, the run's metadata indexed.
fn check_summary(log: &Path, messages: u64) {
    let s = python_summary(log);
    assert_eq!(s["statistics"], s["counts"], "{}: {s}", log.display());
    assert_eq!(s["message_count"], messages, "{}: {s}", log.display());
    let counted: u64 = s["counts"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert_eq!(counted, messages);
    assert_eq!(s["summary_crc_ok"], true, "{s}");
    assert_eq!(s["metadata"], serde_json::json!(["fulcrum.run"]));
    assert!(s["records"].as_u64().unwrap() > messages);
}

const JOINTS: [&str; 8] = [
    "d1", "d2", "d3", "theta4", "theta5", "theta6", "theta_l", "delta",
];

#[test]
fn the_python_mcap_reader_sees_one_message_per_tick_equal_to_the_csv() {
    for (scene, ticks, rows, measured) in [
        ("tasks/suture_slu.toml", 200, 201, false),
        // Every completed run ends with the record of its final state (status `final`).
        ("tasks/suture_slu_servo.toml", 200, 201, true),
    ] {
        let out = temp_dir(&format!("mcap_{}", scene.len()));
        let s: Value = serde_json::from_str(&run_scene(
            &repo_root().join(scene),
            &out,
            &["--no-plots", "--duration", "2s"],
        ))
        .unwrap();
        assert_eq!(s["log"], "run.mcap");
        assert_eq!(s["ticks"], ticks);
        let py = python_read(&out.join("run.mcap"));
        let counts = &py["counts"];
        let mut topics = vec![
            "/joints/commanded",
            "/gripper/commanded",
            "/tasks/outputs",
            "/solver",
        ];
        if measured {
            topics.extend(["/joints/measured", "/gripper/measured"]);
        }
        for t in topics {
            assert_eq!(counts[t], rows, "{scene}: {t}: {counts}");
        }
        assert_eq!(py["states"][0], "ENABLED", "{scene}");
        assert!(
            py["message_count"].as_u64().unwrap() > 4 * rows,
            "{scene}: no summary section"
        );
        let ours = fulcrum_log::read(&out.join("run.mcap")).unwrap();
        assert!(!ours.truncated && ours.damage.is_empty());
        check_summary(&out.join("run.mcap"), ours.messages.len() as u64);
        // The values are the CSV's, to the bit (both shortest round-trip decimal forms).
        let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
        for (j, name) in JOINTS.iter().enumerate() {
            let col = column(&csv, name);
            let logged: Vec<f64> = py["commanded"]
                .as_array()
                .unwrap()
                .iter()
                .map(|r| r[j].as_f64().unwrap())
                .collect();
            assert_eq!(col, logged, "{scene}: joint {name}");
            if measured {
                let col = column(&csv, &format!("measured_{name}"));
                let logged: Vec<f64> = py["measured"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|r| r[j].as_f64().unwrap())
                    .collect();
                assert_eq!(col, logged, "{scene}: measured {name}");
            }
        }
    }
}

#[test]
fn fulcrum_report_remakes_the_summary_from_the_log_alone() {
    for scene in ["tasks/suture_slu.toml", "tasks/suture_slu_servo.toml"] {
        let out = temp_dir(&format!("report_{}", scene.len()));
        let s: Value = serde_json::from_str(&run_scene(
            &repo_root().join(scene),
            &out,
            &["--no-plots", "--duration", "3s"],
        ))
        .unwrap();
        let rep = out.join("report");
        let o = Command::new(fulcrum_bin())
            .arg("report")
            .arg(&out)
            .arg("--out")
            .arg(&rep)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let r: Value =
            serde_json::from_str(&std::fs::read_to_string(rep.join("report.json")).unwrap())
                .unwrap();
        assert_eq!(r["complete"], true);
        assert_eq!(r["ticks"], s["ticks"], "{scene}");
        assert_eq!(r["max_drift_m"], s["max_drift_m"], "{scene}");
        if let Some(c) = s.get("commanded_max_drift_m") {
            assert_eq!(&r["commanded_max_drift_m"], c, "{scene}");
        }
        assert_eq!(r["joint_excursion"], s["joint_excursion"], "{scene}");
        assert_eq!(r["status_counts"], s["status_counts"], "{scene}");
        for p in ["joints.png", "joints.svg", "drift.png", "drift.svg"] {
            assert!(rep.join(p).is_file(), "{scene}: no {p}");
        }
    }
}

/// The fields summary.json and report.json share (`fulcrum_report::common_fields`, the one
/// function that writes them for both; `levels_at_end`, which the log's `/levels` holds).
const COMMON: [&str; 21] = [
    "scene",
    "ticks",
    "ticks_run",
    "dt_s",
    "duration_s",
    "status_counts",
    "operating_state",
    "suture",
    "max_drift_m",
    "max_drift_m_source",
    "commanded_max_drift_m",
    "rotation_rad",
    "rotation_deg",
    "commanded_rotation_deg",
    "joint_excursion",
    "joint_units",
    "solve_time_us",
    "final_state",
    "task_outputs",
    "units",
    "levels_at_end",
];

/// One summary, one set of fields, from either path: a short run's summary.json and the
/// report.json `fulcrum report` makes from its run.mcap alone have the same shared keys
/// with the same values, over the ideal backend, over simulated motors, and for a run that
/// FAULTs (report.json said `operating_state: DISABLED` where summary.json said `ENABLED`,
/// and had no `rotation_*`); in a scene without a suture task (its suture figures null in
/// both) and in one whose suture is about another tool than the gripper (its pose logged on
/// `/suture/*`).
#[test]
fn report_json_and_summary_json_agree_on_every_shared_field() {
    for (scene, extra, code, state) in [
        ("tasks/suture_slu.toml", "3s", 0, "ENABLED"),
        ("tasks/suture_slu_servo.toml", "3s", 0, "ENABLED"),
        ("tests/scenes/conflicting_fixtures.toml", "0.1s", 3, "FAULT"),
        ("tasks/channel_slu.toml", "3s", 0, "ENABLED"),
        ("tasks/two_slu_teleop_recorded.toml", "3s", 0, "ENABLED"),
    ] {
        let out = temp_dir(&format!("agree_{code}_{}", scene.len()));
        let (summary, _) = fulcrum_tests::run_scene_exiting(
            &repo_root().join(scene),
            &out,
            &["--no-plots", "--duration", extra],
            code,
        );
        let s: Value = serde_json::from_str(&summary).unwrap();
        let rep = out.join("report");
        let o = Command::new(fulcrum_bin())
            .arg("report")
            .arg(out.join("run.mcap"))
            .args(["--no-plots", "--out"])
            .arg(&rep)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let r: Value =
            serde_json::from_str(&std::fs::read_to_string(rep.join("report.json")).unwrap())
                .unwrap();
        for key in COMMON {
            assert!(s.get(key).is_some(), "{scene}: summary.json has no `{key}`");
            assert!(r.get(key).is_some(), "{scene}: report.json has no `{key}`");
            assert_eq!(r[key], s[key], "{scene}: `{key}` differs");
        }
        assert_eq!(s["operating_state"], state, "{scene}");
        if s["suture"].is_null() {
            for key in ["max_drift_m", "rotation_rad", "rotation_deg"] {
                assert!(
                    r[key].is_null(),
                    "{scene}: `{key}` {} without a suture",
                    r[key]
                );
            }
        } else if code == 0 {
            // 3 s at 1 deg/s about the suture axis (by the encoders over the motors, which
            // lag the setpoint by about a servo cycle's motion: 2.9988 deg).
            let deg = r["rotation_deg"].as_f64().unwrap();
            assert!((deg - 3.0).abs() < 2e-3, "{scene}: rotation {deg} deg");
        } else {
            assert_eq!(r["ticks_run"], 3, "{scene}");
            assert_eq!(r["status_counts"], serde_json::json!({"infeasible": 3}));
        }
    }
}

/// Issue 21 item 5: a scene without a suture task (the channel: fixtures, no suture)
/// prints, plots and summarizes what its tasks measure, not a suture's figures. Before,
/// every run printed "max drift of the gripper origin" and "rotation about the start z
/// axis", drew a "suture-centre drift" figure and wrote the numbers in summary.json.
#[test]
fn a_scene_without_a_suture_prints_and_plots_its_tasks_outputs_and_no_suture() {
    let out = temp_dir("channel_outputs");
    let (summary, stdout) = fulcrum_tests::run_scene_printing(
        &repo_root().join("tasks/channel_slu.toml"),
        &out,
        &["--duration", "5s"],
    );
    let s: Value = serde_json::from_str(&summary).unwrap();
    let report = Command::new(fulcrum_bin())
        .arg("report")
        .arg(&out)
        .arg("--out")
        .arg(out.join("report"))
        .output()
        .unwrap();
    assert!(report.status.success());
    let r: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report/report.json")).unwrap())
            .unwrap();
    let report_stdout = String::from_utf8_lossy(&report.stdout).into_owned();
    for (what, printed, v, dir) in [
        ("run", &stdout, &s, out.clone()),
        ("report", &report_stdout, &r, out.join("report")),
    ] {
        for word in ["suture", "drift", "rotation"] {
            assert!(
                !printed.to_lowercase().contains(word),
                "{what} printed `{word}`:\n{printed}"
            );
        }
        for o in ["throat.min_distance", "lump.min_distance"] {
            assert!(printed.contains(o), "{what} did not print {o}:\n{printed}");
        }
        for key in [
            "suture",
            "max_drift_m",
            "max_drift_m_source",
            "commanded_max_drift_m",
            "rotation_rad",
            "rotation_deg",
            "commanded_rotation_deg",
        ] {
            assert!(v[key].is_null(), "{what}: `{key}` is {}", v[key]);
        }
        // The throat binds from 4 s (its closest distance 0 to rounding); the sphere is
        // 2 mm off at 5 s, its start 5.8 mm.
        let throat = &v["task_outputs"]["throat.min_distance"];
        assert!(
            throat["min"].as_f64().unwrap().abs() < 1e-12,
            "{what}: {throat}"
        );
        assert!(
            (throat["max"].as_f64().unwrap() - 3.6955e-3).abs() < 1e-6,
            "{what}: {throat}"
        );
        let lump = &v["task_outputs"]["lump.min_distance"];
        let low = lump["min"].as_f64().unwrap();
        assert!(low > 1e-3 && low < 3e-3, "{what}: {lump}");
        assert!(dir.join("outputs.png").is_file() && dir.join("outputs.svg").is_file());
        assert!(
            !dir.join("drift.png").exists(),
            "{what} drew a drift figure"
        );
    }
    assert!(stdout.contains("outputs.png/svg"), "{stdout}");
    assert!(!stdout.contains("drift.png"), "{stdout}");
}

/// Issue 21 item 5: a run can be made again from its log alone. The log holds the
/// commanded joint rates ṡ of every tick (`/joints/commanded` `velocity`: each tick's
/// position is the last one's plus ṡ·ΔT, to the bit), the scene's text and file, its
/// robots' and tasks' parameters as validated (SI, equal to summary.json's), each task's
/// rows per tick, the optimizer's settings in force and the start state (the log's
/// `fulcrum.run` metadata). The scene's text taken from the log, its operator replayed from
/// the same log (`[input] file` = the log), runs the same trajectory, byte for byte.
#[test]
fn a_log_holds_what_remakes_its_run_and_remakes_it() {
    let dir = temp_dir("remake");
    let scene = repo_root().join("tasks/teleop_slu_recorded.toml");
    let out = dir.join("first");
    let s: Value = serde_json::from_str(&run_scene(
        &scene,
        &out,
        &["--no-plots", "--duration", "3s"],
    ))
    .unwrap();
    let log = fulcrum_log::read(&out.join("run.mcap")).unwrap();
    let meta = &log.metadata;
    let json = |key: &str| -> Value {
        serde_json::from_str(
            meta.get(key)
                .unwrap_or_else(|| panic!("no metadata `{key}`")),
        )
        .unwrap_or_else(|e| panic!("metadata `{key}`: {e}"))
    };
    // The scene as given.
    assert_eq!(
        meta["scene_text"],
        std::fs::read_to_string(&scene).unwrap(),
        "scene_text"
    );
    assert!(meta["scene_file"].ends_with("teleop_slu_recorded.toml"));
    // Its parameters as validated (SI), as summary.json says them.
    let (robots, tasks) = (json("robots"), json("tasks"));
    assert_eq!(robots, s["robots"]);
    let names: Vec<&str> = tasks
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "teleop",
            "lars_motion",
            "slu_motion",
            "backbone_speed",
            "limits",
            "throat",
            "lump"
        ]
    );
    for (t, st) in tasks
        .as_array()
        .unwrap()
        .iter()
        .zip(s["tasks"].as_array().unwrap())
    {
        assert_eq!(t["parameters"], st["parameters"], "{}", t["name"]);
        assert_eq!(t["level"], st["level"], "{}", t["name"]);
    }
    // The rows per task: the throat's 5 samples of an 8-facet cylinder, the lump's one
    // tangent plane, the limits' bounds, the teleop's twist (6 rows).
    let rows = |name: &str| {
        &tasks.as_array().unwrap()[names.iter().position(|n| *n == name).unwrap()]["rows"]
    };
    assert_eq!(rows("throat")["inequality"], 40, "{}", rows("throat"));
    assert_eq!(rows("lump")["inequality"], 1);
    assert_eq!(rows("limits")["bounds"], true);
    assert_eq!(rows("teleop")["objective"], 6);
    let optimizer = json("optimizer");
    assert_eq!(optimizer["duration"], 3.0, "{optimizer}");
    assert_eq!(
        optimizer["rows_per_tick"], s["rows_per_tick"],
        "{optimizer}"
    );
    // The rates: every tick's position is the previous one's plus ṡ·ΔT, to the bit.
    let dt: f64 = meta["dt"].parse().unwrap();
    let commanded: Vec<&Value> = log
        .messages
        .iter()
        .filter(|m| m.topic == "/joints/commanded")
        .map(|m| &m.value)
        .collect();
    let floats = |v: &Value| -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    assert_eq!(json("start"), commanded[0]["position"], "the start state");
    assert_eq!(commanded.len(), 301);
    let mut moving = 0;
    for k in 0..commanded.len() - 1 {
        let (q, v) = (
            floats(&commanded[k]["position"]),
            floats(&commanded[k]["velocity"]),
        );
        let next = floats(&commanded[k + 1]["position"]);
        for j in 0..q.len() {
            assert_eq!(
                next[j].to_bits(),
                (q[j] + v[j] * dt).to_bits(),
                "tick {k}, joint {j}"
            );
        }
        moving += usize::from(v.iter().any(|x| *x != 0.0));
    }
    assert!(moving > 250, "ṡ is zero on all but {moving} ticks");
    // Made again from the log: the scene's text, the operator from the same log.
    let text = meta["scene_text"].replace(
        "recordings/channel_push.csv",
        &out.join("run.mcap").display().to_string(),
    );
    let again = fulcrum_tests::write_scene(&dir, "again.toml", &text);
    let duration = format!("{}s", optimizer["duration"]);
    run_scene(
        &again,
        &dir.join("again"),
        &["--no-plots", "--duration", &duration],
    );
    let csv = |d: &str| std::fs::read_to_string(dir.join(d).join("trajectory.csv")).unwrap();
    assert!(
        csv("first") == csv("again"),
        "the run made from its log differs"
    );
}

/// `fulcrum report ARGS`, which must end within `limit`: its exit code, stdout, stderr.
fn report_within(args: &[&std::ffi::OsStr], limit: Duration) -> (Option<i32>, String, String) {
    let t0 = Instant::now();
    let mut child = Command::new(fulcrum_bin())
        .arg("report")
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    while child.try_wait().unwrap().is_none() {
        if t0.elapsed() > limit {
            let _ = child.kill();
            let o = child.wait_with_output().unwrap();
            panic!(
                "fulcrum report {args:?} did not end in {limit:?}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let o = child.wait_with_output().unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn a_killed_runs_log_reads_up_to_its_last_record_and_is_repaired() {
    let dir = temp_dir("killed_log");
    let out = dir.join("run");
    let mut child = Command::new(fulcrum_bin())
        .args(["run", "--no-plots", "--duration", "1000s", "--out"])
        .arg(&out)
        .arg(repo_root().join("tasks/suture_slu_servo.toml"))
        .spawn()
        .unwrap();
    // Until the log has a few hundred ticks.
    let t0 = Instant::now();
    let log = out.join("run.mcap");
    while std::fs::metadata(&log).map_or(0, |m| m.len()) < 300_000 {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the log does not grow"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let killed = std::fs::read(&log).unwrap();
    // Python's default reader needs the footer: it refuses the killed log.
    assert!(
        python_try_read(&log).is_err(),
        "a killed log read as complete"
    );
    let cut = fulcrum_log::read(&log).unwrap();
    assert!(cut.truncated && cut.damage.is_empty());
    let rep = dir.join("report");
    let args = [
        log.as_os_str(),
        "--no-plots".as_ref(),
        "--out".as_ref(),
        rep.as_os_str(),
    ];
    let (code, stdout, stderr) = report_within(&args, Duration::from_secs(60));
    assert_eq!(code, Some(0), "{stdout}\n{stderr}");
    assert!(
        stdout.contains("the run was killed: its log is repaired: "),
        "{stdout}"
    );
    let r: Value =
        serde_json::from_str(&std::fs::read_to_string(rep.join("report.json")).unwrap()).unwrap();
    assert_eq!(r["complete"], false);
    assert_eq!(r["damaged"], false);
    let ticks = r["ticks_run"].as_u64().unwrap();
    assert!(ticks >= 100, "{ticks} ticks read");
    // The run was to have 1000 s of ticks: the log says so.
    assert_eq!(r["ticks"], 100_000, "{r}");
    // The repaired file: the killed one's whole records byte for byte, then the summary.
    let repair = &r["repair"];
    assert_eq!(repair["repaired"], true, "{r}");
    let kept = repair["kept_bytes"].as_u64().unwrap() as usize;
    assert_eq!(
        kept as u64 + repair["dropped_bytes"].as_u64().unwrap(),
        killed.len() as u64
    );
    assert_eq!(repair["messages"], cut.messages.len() as u64);
    let repaired = std::fs::read(&log).unwrap();
    assert_eq!(repaired[..kept], killed[..kept]);
    let py = python_read(&log);
    assert_eq!(py["counts"]["/solver"], ticks);
    check_summary(&log, cut.messages.len() as u64);
    // A second report reads a complete log, with the same ticks, and changes nothing.
    let (code, stdout, stderr) = report_within(&args, Duration::from_secs(60));
    assert_eq!(code, Some(0), "{stdout}\n{stderr}");
    let r: Value =
        serde_json::from_str(&std::fs::read_to_string(rep.join("report.json")).unwrap()).unwrap();
    assert_eq!(
        (r["complete"].clone(), r["ticks_run"].clone()),
        (Value::Bool(true), ticks.into())
    );
    assert_eq!(r["repair"], Value::Null);
    assert_eq!(std::fs::read(&log).unwrap(), repaired);
    // (The CSV export is written on its own schedule, 64 KiB at a time, so it can be
    // behind or ahead of the log after a kill; each is whole up to where it ends.)
    // The summary still says incomplete.
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["ended"], "incomplete");
}

#[test]
fn fulcrum_report_refuses_what_is_not_a_log_at_once() {
    let dir = temp_dir("not_logs");
    let random = dir.join("random.mcap");
    let mut x = 0x9E37_79B9_7F4A_7C15u64;
    let bytes: Vec<u8> = (0..65_536)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x as u8
        })
        .collect();
    assert_ne!(bytes[0], 0x89);
    std::fs::write(&random, &bytes).unwrap();
    let empty = dir.join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let fifo = dir.join("fifo.mcap");
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    let folder = dir.join("folder");
    std::fs::create_dir(&folder).unwrap();
    // A run folder whose run.mcap is a folder.
    let odd = dir.join("odd_run");
    std::fs::create_dir_all(odd.join("run.mcap")).unwrap();
    let huge = dir.join("huge.mcap");
    std::fs::File::create(&huge)
        .unwrap()
        .set_len(fulcrum_log::MAX_LOG_BYTES + 1)
        .unwrap();
    let rep = dir.join("report");
    for (input, says) in [
        (random.as_path(), "not an MCAP log: it starts with bytes "),
        (empty.as_path(), "empty (0 bytes): not an MCAP log"),
        (
            Path::new("/dev/null"),
            "/dev/null: a character device, not an MCAP log",
        ),
        (
            Path::new("/dev/zero"),
            "/dev/zero: a character device, not an MCAP log",
        ),
        (fifo.as_path(), "a FIFO (named pipe), not an MCAP log"),
        (
            folder.as_path(),
            "a folder without a run.mcap: not a run's folder",
        ),
        (odd.as_path(), "run.mcap: a directory, not an MCAP log"),
        (huge.as_path(), "more than the 17,179,869,184 bytes (16 GiB"),
    ] {
        let t0 = Instant::now();
        let (code, stdout, stderr) = report_within(
            &[input.as_os_str(), "--out".as_ref(), rep.as_os_str()],
            Duration::from_secs(5),
        );
        assert_eq!(code, Some(2), "{}: {stdout}\n{stderr}", input.display());
        assert!(stderr.contains(says), "{}: {stderr}", input.display());
        assert!(!stdout.contains("ticks"), "{stdout}");
        assert!(t0.elapsed() < Duration::from_secs(5));
    }
    assert!(
        !rep.join("report.json").exists(),
        "a report was made from no log"
    );
    std::fs::remove_file(&huge).unwrap();
}

#[test]
fn a_damaged_log_is_reported_around_its_damage() {
    let out = temp_dir("damaged_log");
    let s: Value = serde_json::from_str(&run_scene(
        &repo_root().join("tasks/suture_slu_servo.toml"),
        &out,
        &["--no-plots", "--duration", "20s"],
    ))
    .unwrap();
    let log = out.join("run.mcap");
    let mut bytes = std::fs::read(&log).unwrap();
    assert!(bytes.len() > 2_000_000, "{} bytes", bytes.len());
    let ours = fulcrum_log::read(&log).unwrap();
    // A /joints/commanded message halfway (its tick still counts: /solver closes a tick).
    let middle = (ours.messages.len() / 2..)
        .find(|&i| ours.messages[i].topic == "/joints/commanded")
        .unwrap();
    // Its record: the `middle`-th Message record, walking the records by their lengths.
    let (mut at, mut seen, mut middle_at) = (8usize, 0, 0);
    while at + 9 <= bytes.len() {
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        if bytes[at] == 0x05 {
            if seen == middle {
                middle_at = at;
                break;
            }
            seen += 1;
        }
        at += 9 + len;
    }
    assert!(middle_at > 0);
    // The first record (the Header, at byte 8) says it is 2^60 bytes long; that Message
    // says it is 5 bytes shorter than it is (its JSON cut).
    bytes[9..17].copy_from_slice(&(1u64 << 60).to_le_bytes());
    let len = u64::from_le_bytes(bytes[middle_at + 1..middle_at + 9].try_into().unwrap());
    bytes[middle_at + 1..middle_at + 9].copy_from_slice(&(len - 5).to_le_bytes());
    std::fs::write(&log, &bytes).unwrap();
    let rep = out.join("report");
    let (code, stdout, stderr) = report_within(
        &[
            log.as_os_str(),
            "--no-plots".as_ref(),
            "--out".as_ref(),
            rep.as_os_str(),
        ],
        Duration::from_secs(60),
    );
    assert_eq!(code, Some(6), "{stdout}\n{stderr}");
    assert!(
        stderr.contains("damaged at byte 8 (a Header record of length 1152921504606846976, with "),
        "{stderr}"
    );
    assert!(
        stderr.contains(&format!(
            "damaged at byte {} (a Message on /joints/commanded whose JSON does not parse",
            fulcrum_log::grouped(middle_at as u64)
        )),
        "{stderr}"
    );
    assert!(
        stderr.contains("report made from a damaged log (exit 6)"),
        "{stderr}"
    );
    let r: Value =
        serde_json::from_str(&std::fs::read_to_string(rep.join("report.json")).unwrap()).unwrap();
    assert_eq!(r["damaged"], true);
    assert_eq!(r["damage_regions"], 2);
    assert_eq!(r["complete"], true, "the footer is whole");
    assert_eq!(r["repair"], Value::Null, "a damaged log is not repaired");
    let ticks = s["ticks"].as_u64().unwrap();
    // Every tick is recovered: after the first region all, after the second about half.
    assert_eq!(r["ticks"], ticks, "{r}");
    assert_eq!(r["damage"][0]["ticks_after"], ticks);
    let after = r["damage"][1]["ticks_after"].as_u64().unwrap();
    assert!(
        after > ticks / 3 && after < ticks * 2 / 3,
        "{after} of {ticks}"
    );
    assert_eq!(
        r["messages_read"].as_u64().unwrap() + 1,
        ours.messages.len() as u64
    );
    assert_eq!(
        std::fs::read(&log).unwrap(),
        bytes,
        "a damaged log is left as it is"
    );
}
