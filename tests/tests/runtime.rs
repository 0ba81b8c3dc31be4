//! The runtime end to end from the CLI: lockstep determinism, the servo run of Fig. 11
//! (suture-centre motion from encoders and forward kinematics), QP failures raising FAULT
//! with everything logged up to it on disk, and refused ticks on NaN Jacobians.

use std::path::Path;

use fulcrum_tests::{fixture_dir, lib_name, repo_root, temp_dir};
use serde_json::Value;

fn run(scene: &Path, out: &Path, extra: &[&str]) -> Value {
    serde_json::from_str(&fulcrum_tests::run_scene(scene, out, extra)).unwrap()
}

#[test]
fn two_lockstep_servo_runs_are_byte_identical_and_reproduce_fig_11() {
    let scene = repo_root().join("tasks/suture_slu_servo.toml");
    let (a, b) = (temp_dir("det_a"), temp_dir("det_b"));
    let sa = run(&scene, &a, &["--no-plots"]);
    let _ = run(&scene, &b, &["--no-plots"]);
    let ta = std::fs::read(a.join("trajectory.csv")).unwrap();
    let tb = std::fs::read(b.join("trajectory.csv")).unwrap();
    assert!(ta.len() > 100_000, "trajectory too short");
    assert!(ta == tb, "two lockstep runs differ");
    assert_eq!(sa["mode"], "lockstep");
    assert_eq!(sa["ticks"], 9000);
    assert_eq!(sa["operating_state"], "ENABLED", "{}", sa["fault"]);
    assert_eq!(sa["status_counts"]["solved"], 9000);
    // Fig. 11: the suture centre from encoder readings and forward kinematics. The paper
    // measured 0.8 µm on its hardware; with 2000-count encoders behind 100:1 gears the
    // quantization of θ6 and δ (3.1e-5 rad) at the SLU's 17 mm lever sets a floor of a
    // few tenths of a µm.
    let meas = sa["max_drift_m"].as_f64().unwrap();
    let cmd = sa["commanded_max_drift_m"].as_f64().unwrap();
    println!("servo run: suture-centre drift from encoders + FK {meas:e} m, commanded {cmd:e} m");
    assert!(meas > 1e-8 && meas < 2e-6, "encoder drift {meas}");
    assert!(cmd < 1e-12, "commanded drift {cmd}");
    // Lockstep runs every cycle of both loops on the virtual clock: 9000 optimizer ticks
    // and 90,000 servo cycles, none skipped, none late. (Overruns are not asserted: on the
    // virtual clock no cycle can overrun, so 0 held by construction and proved nothing.)
    let loops = sa["loops"].as_array().unwrap();
    for (name, cycles) in [("optimizer", 9000), ("servo", 90_000)] {
        let l = loops
            .iter()
            .find(|l| l["loop"] == name)
            .unwrap_or_else(|| panic!("no {name} loop in {loops:?}"));
        assert_eq!(l["cycles"], cycles, "{l}");
        assert_eq!(l["missed"], 0, "{l}");
        assert_eq!(l["lateness_us"]["max"], 0.0, "{l}");
    }
    assert_eq!(sa["telemetry_dropped"], 0);
    // The joints that should move did (the setpoints logged at the 9000 optimizer ticks
    // and the final state after the last one: 90°), tracking within the tolerance.
    let e = sa["joint_excursion"]["theta6"]
        .as_f64()
        .unwrap()
        .to_degrees();
    assert!((e - 90.0).abs() < 1e-6, "theta6 setpoint moved {e} deg");
    let tr = sa["max_tracking_error"]["delta"].as_f64().unwrap();
    assert!(tr < 1f64.to_radians(), "tracking error {tr}");
}

#[test]
fn three_failed_solves_in_a_row_raise_fault_and_the_log_up_to_it_is_on_disk() {
    let out = temp_dir("servo_conflict");
    // A FAULT is not a success: exit code 3.
    let (s, _) = fulcrum_tests::run_scene_exiting(
        &repo_root().join("tests/scenes/servo_conflict.toml"),
        &out,
        &["--no-plots"],
        3,
    );
    let s: Value = serde_json::from_str(&s).unwrap();
    assert_eq!(s["operating_state"], "FAULT");
    assert_eq!(s["ended"], "fault");
    // The run ends at the FAULT (t = 20 ms), not at the end of its 0.5 s duration.
    assert!(
        (s["ended_t"].as_f64().unwrap() - 0.02).abs() < 1e-12,
        "{}",
        s["ended_t"]
    );
    let f = &s["fault"];
    assert!(
        f["message"]
            .as_str()
            .unwrap()
            .contains("the QP failed 3 ticks in a row"),
        "{f}"
    );
    assert!((f["t"].as_f64().unwrap() - 0.02).abs() < 1e-12, "{f}");
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    // Ticks 0 and 1 (infeasible, held) and tick 2, whose failure raised the fault, are
    // logged, then the state the FAULT left (status `fault`, operating state FAULT, at
    // the fault's time), and nothing after it: the run stopped there.
    assert_eq!(rows.len(), 4, "{csv}");
    assert!(
        rows[..3].iter().all(|r| r.contains(",infeasible,")),
        "{csv}"
    );
    assert!(rows[3].starts_with("0.02,"), "{csv}");
    assert!(rows[3].contains(",fault,FAULT,"), "{csv}");
    // Nothing moved: every joint's setpoint excursion is zero.
    for (j, e) in s["joint_excursion"].as_object().unwrap() {
        assert_eq!(e.as_f64().unwrap(), 0.0, "{j}");
    }
}

#[test]
fn a_nan_jacobian_refuses_the_tick_and_the_joints_hold() {
    let lib = fixture_dir().join(lib_name("fixture_panicky"));
    let dir = temp_dir("nan_jacobian");
    let scene = dir.join("nan.toml");
    std::fs::write(
        &scene,
        format!(
            r#"
[[robot]]
plugin = "{}"
parameters = {{ panic_in = "nan" }}
[optimizer]
duration = "10 s"
[[task]]
plugin = "twist"
parameters = {{ linear = ["10 mm/s", "0 mm/s", "0 mm/s"], weight_angular = 0 }}
[[task]]
plugin = "min_motion"
"#,
            lib.display()
        ),
    )
    .unwrap();
    // Every tick after the first NaN is refused and holds; the third in a row is a FAULT
    // (reliability row 8; exit code 3).
    let (s, _) = fulcrum_tests::run_scene_exiting(&scene, &dir.join("out"), &["--no-plots"], 3);
    let s: Value = serde_json::from_str(&s).unwrap();
    assert_eq!(s["ended"], "fault", "{}", s["ended_reason"]);
    let failed = s["status_counts"]["failed"].as_u64().unwrap();
    assert_eq!(failed, 3, "{}", s["status_counts"]);
    let first = s["first_failure"]["detail"].as_str().unwrap();
    assert!(first.contains("non-finite jacobian"), "{first}");
    // It moved up to the first NaN and held there.
    let x = s["final_state"][0].as_f64().unwrap();
    assert!(x > 0.05 && x < 0.0502, "final x {x}");
}

/// One run path, and the kinematic simulation kept to the bit: `fulcrum run` of a scene
/// without `[backend]` goes through the runtime over the `ideal` backend, and its
/// trajectory equals, bit for bit, the paper's kinematic loop integrated here outside the
/// runtime (`s ← s + ṡ ΔT` with the same controller), joint by joint, tick by tick,
/// including the final state.
#[test]
fn the_ideal_backend_run_is_the_kinematic_loop_to_the_bit() {
    let scene = repo_root().join("tasks/suture_slu.toml");
    let out = temp_dir("ideal_bits");
    let s = run(&scene, &out, &["--no-plots", "--duration", "3s"]);
    assert_eq!(s["backend"]["plugin"], "ideal", "{}", s["backend"]);
    assert_eq!(s["backend"]["from_scene"], false);
    assert_eq!(s["ended"], "completed");
    assert_eq!(s["ticks"], 300);
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    assert!(
        !header.iter().any(|h| h.starts_with("measured_")),
        "the ideal backend's outputs show the commanded figures only: {header:?}"
    );
    let text = std::fs::read_to_string(&scene).unwrap();
    let built = fulcrum_tests::build_text("ideal_bits_ref", &text).unwrap();
    let mut controller = built.controller;
    let dt = built.optimizer.dt;
    let mut q = built.start.clone();
    controller.start(&q).unwrap();
    let mut sdot = nalgebra::DVector::zeros(q.len());
    let joints: Vec<String> = controller
        .chain()
        .joints()
        .iter()
        .map(|j| j.name.clone())
        .collect();
    let cols: Vec<Vec<f64>> = joints
        .iter()
        .map(|j| fulcrum_tests::csv_column(&csv, j))
        .collect();
    assert_eq!(cols[0].len(), 301, "300 ticks and the final state");
    for k in 0..=300usize {
        for (j, c) in cols.iter().enumerate() {
            assert_eq!(
                c[k].to_bits(),
                q[j].to_bits(),
                "tick {k}, joint {}: run {} vs kinematic loop {}",
                joints[j],
                c[k],
                q[j]
            );
        }
        if k < 300 {
            let o = controller
                .tick(&q, k as f64 * dt, k as u64, &mut sdot)
                .unwrap();
            assert_eq!(o.status, fulcrum_core::SolveStatus::Solved, "tick {k}");
            for (qi, v) in q.iter_mut().zip(sdot.iter()) {
                *qi += v * dt;
            }
        }
    }
    let last = csv.lines().last().unwrap();
    assert!(last.contains(",final"), "{last}");
}

/// A real-time run whose servo and optimizer share a period (the ideal backend: one servo
/// cycle per tick) runs every optimizer tick: both loops wake at the last deadline, and the
/// servo's normal end no longer stops the optimizer before its last tick. That was a race
/// (found by reading the runner; the old code passed these ten runs on an idle machine,
/// the optimizer usually checking first), so the test holds the contract rather than
/// reproducing the loss: ten short runs, each with every tick and the final state logged.
#[test]
fn a_real_time_run_with_equal_periods_runs_its_last_tick() {
    let scene = repo_root().join("tasks/suture_slu.toml");
    for i in 0..10 {
        let out = temp_dir(&format!("rt_last_tick_{i}"));
        let s = run(&scene, &out, &["--realtime", "--duration", "0.3s"]);
        assert_eq!(s["ended"], "completed", "run {i}: {}", s["ended_reason"]);
        assert_eq!(s["ticks"], 30, "run {i}: {}", s["status_counts"]);
        let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
        // Header, 30 ticks, the final state; over-budget ticks (a preempted solve on a
        // busy machine) held, counted and logged, never lost.
        assert_eq!(csv.lines().count(), 32, "run {i}: rows of trajectory.csv");
        fulcrum_tests::realtime::assert_every_tick_logged(&s, &csv, 30);
    }
}

/// The real-time contract where every solve overruns its budget (1 ns): each tick is held,
/// counted `over_budget` in the summary and logged as such, none is lost, nothing moves;
/// with `qp_failures_to_fault` raised the run goes on to its end. (What a busy machine does
/// to a few ticks, done to all of them, so that the count is exact on any machine.)
#[test]
fn a_real_time_run_counts_every_over_budget_tick_and_loses_none() {
    let text = std::fs::read_to_string(repo_root().join("tasks/suture_slu.toml")).unwrap();
    let text = fulcrum_tests::with_optimizer_lines(
        &text,
        "max_solve_time = \"1 ns\"\nfallback = \"none\"",
    );
    let dir = temp_dir("rt_over_budget");
    let scene = fulcrum_tests::write_scene(
        &dir,
        "over_budget.toml",
        &format!("{text}\n[servo]\nqp_failures_to_fault = 1000000\n"),
    );
    let out = dir.join("out");
    let s = run(
        &scene,
        &out,
        &["--realtime", "--duration", "0.3s", "--no-plots"],
    );
    assert_eq!(s["mode"], "realtime");
    assert_eq!(s["ended"], "completed", "{}", s["ended_reason"]);
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    fulcrum_tests::realtime::assert_rows_match_the_summary(&s, &csv, 30);
    assert_eq!(
        s["status_counts"]["over_budget"], 30,
        "{}",
        s["status_counts"]
    );
    for (j, e) in s["joint_excursion"].as_object().unwrap() {
        assert_eq!(e.as_f64().unwrap(), 0.0, "{j} moved on over-budget ticks");
    }
}

/// A real-time run whose optimizer falls more than a period behind just before its end
/// (the fixture task `slow_task`, tests/fixtures, sleeps 35 ms in tick 48 of 50, so tick
/// 49 starts after the nominal end, 0.5 s) logs times that never go back: the final
/// state's row is dated at the late tick, not before it. (CI found this on a loaded
/// machine: the final row took the nominal end while the last tick's row took the wall
/// clock. Before the fix this run's rows went 0.48, 0.515, 0.5.)
#[test]
fn a_late_last_tick_in_real_time_keeps_the_logs_times_in_order() {
    let text = std::fs::read_to_string(repo_root().join("tasks/suture_slu.toml"))
        .unwrap()
        .replacen(
            "[scene]\n",
            &format!(
                "[scene]\nplugin_path = [{:?}]\n",
                fixture_dir().display().to_string()
            ),
            1,
        )
        + "\n[[task]]\nname = \"slow\"\nplugin = \"slow_task\"\n\
           parameters = { tick = 48, stall = \"35 ms\" }\n";
    let dir = temp_dir("rt_late_last_tick");
    let scene = fulcrum_tests::write_scene(&dir, "late.toml", &text);
    let out = dir.join("out");
    let s = run(
        &scene,
        &out,
        &["--realtime", "--duration", "0.5s", "--no-plots"],
    );
    assert_eq!(s["ended"], "completed", "{}", s["ended_reason"]);
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    fulcrum_tests::realtime::assert_rows_match_the_summary(&s, &csv, 50);
    let t = fulcrum_tests::csv_column(&csv, "t");
    let (last_tick, final_row) = (t[t.len() - 2], t[t.len() - 1]);
    assert!(
        last_tick > 0.5,
        "tick 49 started at {last_tick} s, not after the nominal end: the stall did not bite"
    );
    assert_eq!(final_row, last_tick, "the final row's time");
}

/// A robot that is not where the scene starts it is planned from where it is, and the
/// warning says so by joint name and in the scene's units (mm, deg) beside SI: here
/// one-count-per-turn encoders read d1 (started at 3 mm) and theta_l (45 deg) as 0.
#[test]
fn the_measured_start_warning_names_the_joint_in_the_scenes_units() {
    let text = std::fs::read_to_string(repo_root().join("tasks/suture_slu_servo.toml")).unwrap();
    let (from_motor, from_start) = (
        "counts_per_rev = 2000, gear_ratio = 100",
        "start = { d1 = \"0 mm\"",
    );
    assert!(
        text.contains(from_motor) && text.contains(from_start),
        "the scene changed"
    );
    let text = text
        .replacen(
            from_motor,
            "counts_per_rev = 1, gear_ratio = 1, screw_ratio = \"1 rad/mm\"",
            1,
        )
        .replacen(from_start, "start = { d1 = \"3 mm\"", 1);
    let dir = temp_dir("measured_start");
    let scene = fulcrum_tests::write_scene(&dir, "coarse_encoders.toml", &text);
    let (summary, _) = fulcrum_tests::run_scene_printing(
        &scene,
        &dir.join("out"),
        &["--no-plots", "--duration", "0.05s"],
    );
    let s: Value = serde_json::from_str(&summary).unwrap();
    let warnings: Vec<&str> = s["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(Value::as_str)
        .collect();
    for want in [
        "joint `d1`: measured 0 m (0 mm) at activation, the scene's start is 0.003 m (3 mm)",
        "joint `theta_l`: measured 0 rad (0 deg) at activation, the scene's start is \
         0.7853981633974483 rad (45 deg)",
    ] {
        assert!(
            warnings.iter().any(|w| w.starts_with(want)),
            "no `{want}` in {warnings:?}"
        );
    }
    assert!(
        !warnings.iter().any(|w| w.starts_with("joint 0:")),
        "{warnings:?}"
    );
}

/// `[servo] plan_from` (docs/runtime.md, "Loops"): with `"measured"` each optimizer tick
/// plans from the latest measurement, so every tick's setpoint row starts from the measured
/// state, joint by joint and to the bit; with `"setpoint"` (the default) it plans from its
/// own previous setpoint, which the encoders' quantization and the motors' lag keep apart
/// from the measurement. Both runs of the servo scene (1 s, lockstep over sim_motor) solve
/// every tick and keep the suture centre within a few µm.
#[test]
fn plan_from_measured_starts_each_tick_at_the_measured_state() {
    let text = std::fs::read_to_string(repo_root().join("tasks/suture_slu_servo.toml")).unwrap();
    assert!(
        text.contains("plan_from = \"setpoint\""),
        "the scene changed"
    );
    let dir = temp_dir("plan_from");
    let mut gaps = Vec::new();
    for basis in ["measured", "setpoint"] {
        let scene = fulcrum_tests::write_scene(
            &dir,
            &format!("{basis}.toml"),
            &text.replace(
                "plan_from = \"setpoint\"",
                &format!("plan_from = \"{basis}\""),
            ),
        );
        let out = dir.join(basis);
        let s = run(&scene, &out, &["--no-plots", "--duration", "1s"]);
        assert_eq!(
            s["status_counts"]["solved"], 100,
            "{basis}: {}",
            s["status_counts"]
        );
        let drift = s["max_drift_m"].as_f64().unwrap();
        assert!(drift < 2e-6, "{basis}: drift {drift} m");
        let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
        let status = fulcrum_tests::csv_text_column(&csv, "status");
        let mut gap = 0.0f64;
        for j in [
            "d1", "d2", "d3", "theta4", "theta5", "theta6", "theta_l", "delta",
        ] {
            let planned = fulcrum_tests::csv_column(&csv, j);
            let measured = fulcrum_tests::csv_column(&csv, &format!("measured_{j}"));
            for k in 0..planned.len() {
                if status[k] == "solved" {
                    gap = gap.max((planned[k] - measured[k]).abs());
                }
            }
        }
        gaps.push(gap);
    }
    println!(
        "largest |setpoint − measured| at a tick: measured {:e}, setpoint {:e}",
        gaps[0], gaps[1]
    );
    assert_eq!(
        gaps[0], 0.0,
        "plan_from = \"measured\" planned from elsewhere"
    );
    // The default's plan runs ahead of the encoders (a count is 3.1e-5 rad of θ6 and δ).
    assert!(
        gaps[1] > 1e-6,
        "plan_from = \"setpoint\" planned from the measurement"
    );
}
