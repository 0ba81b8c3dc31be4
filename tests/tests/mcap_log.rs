//! The run's MCAP log (run.mcap), read by someone else's reader: the Python `mcap` package
//! from PyPI (`python3 -m pip install mcap`; `FULCRUM_PYTHON` names another interpreter).
//! One message per tick per channel, values equal to the CSV export; `fulcrum report`
//! re-makes the summary from the log alone; a killed run's log reads up to its last record.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use fulcrum_tests::{csv_column as column, fulcrum_bin, repo_root, run_scene, temp_dir};
use serde_json::Value;

/// The Python reader's view of a log; fails with how to get the package when missing.
fn python_read(log: &Path) -> Value {
    let python = std::env::var("FULCRUM_PYTHON").unwrap_or_else(|_| "python3".into());
    let o = Command::new(&python)
        .arg(repo_root().join("tests/python/read_mcap.py"))
        .arg(log)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {python}: {e} (set FULCRUM_PYTHON)"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success(),
        "the Python mcap reader failed{}:\n{err}",
        if err.contains("No module named 'mcap'") {
            " (install it: python3 -m pip install mcap; .ci/run does)"
        } else {
            ""
        }
    );
    serde_json::from_slice(&o.stdout).unwrap()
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

#[test]
fn a_killed_runs_log_reads_up_to_its_last_record() {
    let dir = temp_dir("killed_log");
    let out = dir.join("run");
    let mut child = Command::new(fulcrum_bin())
        .args(["run", "--no-plots", "--duration", "1000s", "--out"])
        .arg(&out)
        .arg(repo_root().join("tasks/suture_slu_servo.toml"))
        .spawn()
        .unwrap();
    // Until the log has a few hundred ticks.
    let t0 = std::time::Instant::now();
    while std::fs::metadata(out.join("run.mcap")).map_or(0, |m| m.len()) < 300_000 {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the log does not grow"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let rep = dir.join("report");
    let o = Command::new(fulcrum_bin())
        .arg("report")
        .arg(&out)
        .args(["--no-plots", "--out"])
        .arg(&rep)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: Value =
        serde_json::from_str(&std::fs::read_to_string(rep.join("report.json")).unwrap()).unwrap();
    assert_eq!(r["complete"], false);
    let ticks = r["ticks"].as_u64().unwrap();
    assert!(ticks >= 100, "{ticks} ticks read");
    // (The CSV export is written on its own schedule, 64 KiB at a time, so it can be
    // behind or ahead of the log after a kill; each is whole up to where it ends.)
    // The summary still says incomplete.
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["ended"], "incomplete");
}
