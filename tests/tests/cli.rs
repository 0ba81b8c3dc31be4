//! The `fulcrum` command as a user runs it: plugin listing, and `kinematics --json`,
//! whose Jacobian must equal central differences of its own printed poses
//! (step 1e-6, tolerance 1e-8 absolute; see `kinematics.rs` for the error budget).

use fulcrum_tests::run_fulcrum;
use serde_json::Value;

#[test]
fn plugins_lists_the_robots_with_their_abi_version() {
    let (code, out, err) = run_fulcrum(["plugins"]);
    assert_eq!(code, 0, "{err}");
    for name in ["lars", "slu", "rigid_tool"] {
        let line = out
            .lines()
            .find(|l| l.split_whitespace().next() == Some(name))
            .unwrap_or_else(|| panic!("{name} not listed:\n{out}"));
        let cols: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(cols[1], "robot", "{line}");
        assert_eq!(
            cols[3],
            fulcrum_plugin_api::ABI_VERSION.to_string(),
            "{line}"
        );
        assert!(cols[4].ends_with(std::env::consts::DLL_EXTENSION), "{line}");
    }
    let (code, out, _) = run_fulcrum(["plugins", "--describe", "slu"]);
    assert_eq!(code, 0);
    assert!(
        out.contains("length") && out.contains("default 0.045 m") && out.contains("pitch_radius"),
        "{out}"
    );
    let (code, _, err) = run_fulcrum(["plugins", "--describe", "snake"]);
    assert_eq!(code, 2);
    assert!(
        err.contains("no plugin named `snake`") && err.contains("slu"),
        "{err}"
    );
}

fn kin(state: Option<&str>) -> Value {
    let mut args = vec!["kinematics", "tasks/suture_slu.toml", "--json"];
    let s;
    if let Some(st) = state {
        s = format!("--state={st}");
        args.push(&s);
    }
    let (code, out, err) = run_fulcrum(&args);
    assert_eq!(code, 0, "{err}");
    serde_json::from_str(&out).unwrap()
}

fn vec_of(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn kinematics_json_has_the_documented_shape_and_its_jacobian_is_its_own_derivative() {
    let k = kin(None);
    let joints: Vec<&str> = k["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j.as_str().unwrap())
        .collect();
    assert_eq!(
        joints,
        ["d1", "d2", "d3", "theta4", "theta5", "theta6", "theta_l", "delta"]
    );
    let q = vec_of(&k["state"]);
    assert_eq!(q[6], 45f64.to_radians());
    assert_eq!(k["rotation"].as_array().unwrap().len(), 3);
    assert_eq!(k["jacobian"].as_array().unwrap().len(), 6);
    assert_eq!(vec_of(&k["actuators"]).len(), 9);
    assert_eq!(k["robots"][1]["plugin"], "slu");
    assert_eq!(k["robots"][1]["parameters"]["length"], 0.045);
    assert_eq!(k["units"]["position"], "m");

    // A state away from home, given with units, then finite differences of the printed
    // poses (positions and rotations) against the printed Jacobian.
    let q0 = [0.01, -0.02, 0.03, 0.2, -0.3, 0.4, 1.2, -0.7];
    let fmt = |q: &[f64]| {
        q.iter()
            .map(|x| format!("{x:e}"))
            .collect::<Vec<_>>()
            .join(",")
    };
    let k0 = kin(Some(&fmt(&q0)));
    assert_eq!(vec_of(&k0["state"]), q0);
    let jac: Vec<Vec<f64>> = k0["jacobian"]
        .as_array()
        .unwrap()
        .iter()
        .map(vec_of)
        .collect();
    let rot = |k: &Value| -> Vec<Vec<f64>> {
        k["rotation"]
            .as_array()
            .unwrap()
            .iter()
            .map(vec_of)
            .collect()
    };
    let r0 = rot(&k0);
    let h = 1e-6;
    for c in 0..8 {
        let (mut qp, mut qm) = (q0.to_vec(), q0.to_vec());
        qp[c] += h;
        qm[c] -= h;
        let (kp, km) = (kin(Some(&fmt(&qp))), kin(Some(&fmt(&qm))));
        let (pp, pm) = (vec_of(&kp["position"]), vec_of(&km["position"]));
        let (rp, rm) = (rot(&kp), rot(&km));
        // dR Rᵀ = [ω]×
        let mut w = [[0.0; 3]; 3];
        for (i, row) in w.iter_mut().enumerate() {
            for (j, x) in row.iter_mut().enumerate() {
                *x = (0..3)
                    .map(|k| (rp[i][k] - rm[i][k]) / (2.0 * h) * r0[j][k])
                    .sum();
            }
        }
        let fd = [
            (pp[0] - pm[0]) / (2.0 * h),
            (pp[1] - pm[1]) / (2.0 * h),
            (pp[2] - pm[2]) / (2.0 * h),
            0.5 * (w[2][1] - w[1][2]),
            0.5 * (w[0][2] - w[2][0]),
            0.5 * (w[1][0] - w[0][1]),
        ];
        for r in 0..6 {
            assert!(
                (jac[r][c] - fd[r]).abs() < 1e-8,
                "J[{r},{c}] = {} vs FD {}",
                jac[r][c],
                fd[r]
            );
        }
    }
}

#[test]
fn kinematics_takes_units_and_rejects_bad_states() {
    let a = kin(Some("0,0,0,0,0,0,45deg,0"));
    let b = kin(None);
    assert_eq!(a["position"], b["position"]);
    let (code, _, err) = run_fulcrum(["kinematics", "tasks/suture_slu.toml", "--state", "0,0,0"]);
    assert_eq!(code, 2);
    assert!(
        err.contains("--state has 3 values, the chain has 8 joints"),
        "{err}"
    );
    let (code, _, err) = run_fulcrum([
        "kinematics",
        "tasks/suture_slu.toml",
        "--state",
        "0,0,0,0,0,0,45mm,0",
    ]);
    assert_eq!(code, 2);
    assert!(
        err.contains("`45mm` for `theta_l` is a length (m), expected an angle (rad)"),
        "{err}"
    );
}

/// `--dump-qp` to a path that cannot be written is refused before the first tick (issue 18
/// item 10): it used to fail after the whole run, hardware runs too, with a summary that
/// said completed.
#[test]
fn an_unwritable_dump_qp_is_refused_before_the_run() {
    let dir = fulcrum_tests::temp_dir("dump_qp_unwritable");
    let scene = fulcrum_tests::repo_root().join("tasks/suture_slu.toml");
    let out = dir.join("run");
    let started = std::time::Instant::now();
    let (code, _, err) = run_fulcrum([
        "run".as_ref(),
        scene.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--dump-qp".as_ref(),
        dir.join("no_such_folder/qps.json").as_os_str(),
        "--no-plots".as_ref(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("no_such_folder"), "{err}");
    // Refused at once: the 90 s scene (9000 ticks) never ran, and no summary says otherwise.
    assert!(started.elapsed() < std::time::Duration::from_secs(5));
    assert!(!out.join("summary.json").exists());
}

/// `fulcrum run --help` says what it does: over the scene's backend, the ideal one by
/// default (it used to say "in simulation", whatever the backend; issue 21 item 5).
#[test]
fn run_help_says_it_runs_over_the_scenes_backend() {
    let (code, out, err) = run_fulcrum(["run", "--help"]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("over its backend") && out.contains("ideal"),
        "{out}"
    );
    assert!(!out.contains("Run a scene in simulation"), "{out}");
}

/// The figures of one solver in `fulcrum bench --json`: each part's median and p99 (µs).
fn bench_parts(v: &Value, solver: &str) -> Vec<(&'static str, f64, f64)> {
    let s = &v["solvers"][solver];
    ["kinematics_us", "assembly_us", "solve_us", "tick_us"]
        .iter()
        .map(|k| {
            let m = s[k]["median"]
                .as_f64()
                .unwrap_or_else(|| panic!("{solver} {k}: {s}"));
            let p = s[k]["p99"].as_f64().unwrap();
            (*k, m, p)
        })
        .collect()
}

/// `fulcrum bench` (README "Commands"): the optimizer tick per solver that can take the
/// scene, split into kinematics, assembly and solve, median and p99 in µs over the ticks
/// after the first ten. What its figures must satisfy on any machine: every solver of a
/// scene without cones is timed (dense and clarabel), one with a cone by clarabel only; the
/// ticks are `--ticks` less the ten of warm-up, at most the scene's duration; no solve
/// failed; each part is positive, its median at most its p99 and at most the tick's (a
/// part of each tick: the order statistics keep the order), and together the parts are
/// most of the tick (the medians sum to at least half the tick's); the dense solve is the
/// faster (0.4-3 µs against clarabel's milliseconds); the text table shows the same
/// solvers.
#[test]
fn bench_times_each_solver_and_splits_the_tick_into_its_parts() {
    let dir = fulcrum_tests::temp_dir("bench");
    let scene = fulcrum_tests::repo_root().join("tasks/suture_slu.toml");
    let s = scene.to_str().unwrap();
    let (code, out, err) = run_fulcrum(["bench", s, "--ticks", "60", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: Value = serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}: {out}"));
    assert_eq!(v["scene"], "suture_slu");
    let solvers: Vec<&String> = v["solvers"].as_object().unwrap().keys().collect();
    assert_eq!(solvers, ["clarabel", "dense"], "{v}");
    for solver in ["dense", "clarabel"] {
        let s = &v["solvers"][solver];
        assert_eq!(s["ticks"], 50, "{solver}: 60 ticks less the 10 of warm-up");
        assert_eq!(s["failed_solves"], 0, "{solver}");
        let parts = bench_parts(&v, solver);
        let (_, tick_median, tick_p99) = parts[3];
        for &(k, median, p99) in &parts {
            assert!(
                median > 0.0 && median <= p99,
                "{solver} {k}: {median} / {p99}"
            );
            assert!(
                median <= tick_median && p99 <= tick_p99,
                "{solver} {k}: {median} / {p99} µs, more than the tick's {tick_median} / {tick_p99}"
            );
        }
        let sum: f64 = parts[..3].iter().map(|p| p.1).sum();
        assert!(
            sum >= 0.5 * tick_median,
            "{solver}: the parts' medians sum to {sum} µs of a {tick_median} µs tick"
        );
    }
    let solve = |solver: &str| bench_parts(&v, solver)[2].1;
    assert!(
        solve("dense") < solve("clarabel"),
        "dense {} µs, clarabel {} µs",
        solve("dense"),
        solve("clarabel")
    );

    // A cone: clarabel only. A scene of 30 ticks: 20 timed, whatever --ticks asks.
    let text = std::fs::read_to_string(fulcrum_tests::repo_root().join("tasks/suture_rigid.toml"))
        .unwrap()
        .replace("sphere = \"facets\"", "sphere = \"cone\"");
    let text = text.replacen("duration = \"90 s\"", "duration = \"0.3 s\"", 1);
    assert!(text.contains("duration = \"0.3 s\""), "the scene changed");
    let cone = fulcrum_tests::write_scene(&dir, "cone.toml", &text);
    let (code, out, err) = run_fulcrum(["bench", cone.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: Value = serde_json::from_str(&out).unwrap();
    let solvers: Vec<&String> = v["solvers"].as_object().unwrap().keys().collect();
    assert_eq!(solvers, ["clarabel"], "{v}");
    assert_eq!(v["solvers"]["clarabel"]["ticks"], 20, "{v}");

    // The table: a header and one row per solver, with its four median / p99 cells.
    let (code, out, err) = run_fulcrum(["bench", s, "--ticks", "20"]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.starts_with("scene suture_slu: optimizer tick, µs"),
        "{out}"
    );
    for solver in ["dense", "clarabel"] {
        let row = out
            .lines()
            .find(|l| l.split_whitespace().next() == Some(solver))
            .unwrap_or_else(|| panic!("no {solver} row:\n{out}"));
        assert_eq!(row.matches(" / ").count(), 4, "{row}");
    }
}

/// Issue 21 item 5: `max_tracking_error` over the ideal backend reported one tick of the
/// setpoint's own motion as an error (theta6 and delta 1.745e-4 rad: 1 deg/s for 10 ms on
/// tasks/suture_slu.toml). Over the ideal backend measured = commanded: the joints it drives
/// are left out of `max_tracking_error`, and `max_tracking_error_note` says why; over a
/// servo backend every joint's figure is there, and in a scene of both only the servo's.
#[test]
fn max_tracking_error_leaves_out_the_joints_over_the_ideal_backend_and_says_why() {
    use fulcrum_tests::{repo_root, run_scene, temp_dir, write_scene};
    let dir = temp_dir("tracking_error");
    let summary = |scene: &std::path::Path, name: &str| -> Value {
        let text = run_scene(
            scene,
            &dir.join(name),
            &["--no-plots", "--duration", "0.5s"],
        );
        serde_json::from_str(&text).unwrap()
    };
    let lars = ["d1", "d2", "d3", "theta4", "theta5", "theta6"];
    // The kinematic run: no figure, a note.
    let s = summary(&repo_root().join("tasks/suture_slu.toml"), "ideal");
    assert!(
        s.get("max_tracking_error").is_none(),
        "{}",
        s["max_tracking_error"]
    );
    assert_eq!(s["max_tracking_error_note"], fulcrum_report_note(), "{s}");
    // Over simulated motors: every joint, no note.
    let s = summary(&repo_root().join("tasks/suture_slu_servo.toml"), "servo");
    let e = s["max_tracking_error"]
        .as_object()
        .expect("max_tracking_error");
    assert_eq!(e.len(), 8, "{e:?}");
    assert!(s.get("max_tracking_error_note").is_none(), "{s}");
    // The motors on the LARS only, the SLU over the ideal backend: the LARS's figures.
    let text = std::fs::read_to_string(repo_root().join("tasks/suture_slu_servo.toml")).unwrap();
    let mixed = text.replacen(
        "[backend]\nname = \"motors\"",
        "[[backend]]\nname = \"motors\"\nrobots = [\"lars\"]",
        1,
    );
    assert_ne!(mixed, text, "the servo scene's [backend] table changed");
    let s = summary(&write_scene(&dir, "mixed.toml", &mixed), "mixed");
    let e = s["max_tracking_error"]
        .as_object()
        .expect("max_tracking_error");
    let mut joints: Vec<&str> = e.keys().map(String::as_str).collect();
    joints.sort();
    let mut want = lars.to_vec();
    want.sort();
    assert_eq!(joints, want, "{e:?}");
    assert_eq!(s["max_tracking_error_note"], fulcrum_report_note(), "{s}");
}

/// The note summary.json gives (`fulcrum_report::TRACKING_NOTE`).
fn fulcrum_report_note() -> &'static str {
    "no max_tracking_error for the joints over the ideal backend: measured = commanded there, \
     and what the servo would call tracking error is one cycle of the setpoint's own motion"
}
