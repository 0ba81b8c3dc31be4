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
