//! Strict priority levels: a lower level can never degrade a higher level's optimum.
//!
//! The LARS + SLU chain has 8 joints for a 6-row suturing twist: two degrees of
//! redundancy. With the suture task at level 0 and a heavily weighted minimal-motion task
//! at level 1, the twist is achieved exactly and the minimal-motion task chooses among
//! the exact solutions. The same two tasks summed at one level trade the twist away.

use fulcrum_tests::build_text;
use nalgebra::{DMatrix, DVector};

fn scene(motion_level: usize, solver: &str) -> String {
    // The dense solver takes no cones: the drift bound as facets there.
    let sphere = if solver == "dense" { "facets" } else { "cone" };
    format!(
        r#"
[[robot]]
plugin = "lars"
[[robot]]
plugin = "slu"
start = {{ theta_l = "45 deg" }}
[optimizer]
solver = "{solver}"
[[task]]
plugin = "suture"
parameters = {{ omega = "1 deg/s", epsilon = "1 mm", sphere = "{sphere}" }}
[[task]]
plugin = "min_motion"
level = {motion_level}
weight = 1e6
parameters = {{ linear_weight = "1 s/mm", angular_weight = "1 s/rad" }}
"#
    )
}

/// (twist error relative to ω, ṡ, J, desired twist)
fn one_tick(motion_level: usize, solver: &str) -> (f64, DVector<f64>, DMatrix<f64>, DVector<f64>) {
    let mut b = build_text(
        &format!("prio{motion_level}_{solver}"),
        &scene(motion_level, solver),
    )
    .unwrap();
    let q = b.start.clone();
    b.controller.start(&q).unwrap();
    let mut sdot = DVector::zeros(q.len());
    let o = b.controller.tick(&q, 0.0, 0, &mut sdot).unwrap();
    assert_eq!(o.status, fulcrum_core::SolveStatus::Solved, "{}", o.detail);
    let chain = b.controller.chain();
    let g = chain.gripper_index();
    let j = chain.jacobian(g).clone();
    let z = chain.pose(g).rotation.matrix().column(2).into_owned();
    let omega = 1f64.to_radians();
    let want = DVector::from_vec(vec![0.0, 0.0, 0.0, omega * z.x, omega * z.y, omega * z.z]);
    let err = (&j * &sdot - &want).amax() / omega;
    (err, sdot, j, want)
}

#[test]
fn a_lower_level_cannot_trade_away_a_higher_levels_optimum_with_clarabel() {
    lower_level_cannot_trade("clarabel");
}

/// The dense solver regularizes the singular level 0 (6 rows, 8 joints): see
/// `fulcrum_core::dense::REGULARIZATION`.
#[test]
fn a_lower_level_cannot_trade_away_a_higher_levels_optimum_with_the_dense_solver() {
    lower_level_cannot_trade("dense");
}

/// docs/engine.md ("Priorities"), per solver: the twist error relative to ω with two
/// levels, and level 1's answer against the closed form, relative. The dense solver
/// regularizes the singular level 0 (λ = 10⁻¹⁰, then proximal steps) and solves level 1
/// in the directions level 0 leaves free (6.1e-8 and 9.2e-8 before, when it took the held
/// rows as a band); clarabel holds the level as equalities. Each is asserted to ten times
/// its figure.
fn documented(solver: &str) -> (f64, f64) {
    if solver == "dense" {
        (3.0e-16, 3.2e-16)
    } else {
        (2.0e-16, 2.5e-16)
    }
}

fn lower_level_cannot_trade(solver: &str) {
    let (err_sum, _, _, _) = one_tick(0, solver);
    let (err_prio, sdot, j, want) = one_tick(1, solver);
    let (twist_doc, closed_doc) = documented(solver);
    println!(
        "{solver}: twist error relative to ω: weighted sum {err_sum:e}, two levels {err_prio:e} (docs/engine.md: {twist_doc:e})"
    );
    // One level: the heavy minimal-motion weight wins over the twist: 71 % of it is lost
    // (docs/engine.md; 70.71 % measured with both solvers, held to half a percent).
    assert!(
        (err_sum - 0.71).abs() <= 0.005,
        "weighted sum: the twist error is {err_sum:e} of ω, docs/engine.md says 71 %"
    );
    // Two levels: the twist is held to the priority tolerance (1e-8 relative to the
    // level's task values, here ~1e3·ω) and the solver's accuracy.
    assert!(
        err_prio <= 10.0 * twist_doc,
        "priority degraded the twist (error {err_prio:e}, documented {twist_doc:e})"
    );
    // And level 1 picked the minimal-motion exact solution: with W = diag(1e3 for the
    // prismatic joints (1 s/mm), 1 for the angles), ṡ* = W⁻² Jᵀ (J W⁻² Jᵀ)⁻¹ ẋ_d (no
    // inequality is active at the start).
    let w2inv = DMatrix::from_diagonal(&DVector::from_fn(8, |i, _| if i < 3 { 1e-6 } else { 1.0 }));
    let jw = &j * &w2inv * j.transpose();
    let best = &w2inv * j.transpose() * jw.lu().solve(&want).unwrap();
    let rel = (&sdot - &best).amax() / best.amax();
    println!("{solver}: level-1 answer vs closed form: {rel:e} (docs/engine.md: {closed_doc:e})");
    assert!(
        rel <= 10.0 * closed_doc,
        "level 1 is not the minimal-motion solution: {rel:e} (documented {closed_doc:e})\n{sdot}\n{best}"
    );
}

/// The dense solver holds a higher level's optimal task values at their centre, exactly
/// (it solves level 1 in the directions level 0 leaves free), whatever the band τ: τ is
/// only what the row check allows. Before 2026-12-21 it took the band's two rows as
/// inequalities and used the band to its edge (twist error 7.1e-4, 7.1e-6, 6.1e-8 of ω for
/// τ = 1e-3, 1e-5, 1e-8); held exactly, the error is rounding for every τ.
#[test]
fn the_dense_solver_holds_a_higher_levels_values_exactly_whatever_the_band() {
    let mut twist_errors = Vec::new();
    for tau in [1e-3, 1e-5, 1e-8] {
        let text = scene(1, "dense").replacen(
            "[optimizer]\n",
            &format!("[optimizer]\npriority_tolerance = {tau:e}\n"),
            1,
        );
        let mut b = build_text(&format!("prio_tol_{tau:e}"), &text).unwrap();
        let q = b.start.clone();
        b.controller.start(&q).unwrap();
        let mut sdot = DVector::zeros(q.len());
        let o = b.controller.tick(&q, 0.0, 0, &mut sdot).unwrap();
        assert_eq!(o.status, fulcrum_core::SolveStatus::Solved, "{}", o.detail);
        let qps = b.controller.level_qps();
        assert_eq!(qps.len(), 2, "level 0 does not pin ṡ: level 1 is solved");
        let level1 = qps[1];
        let pairs = level1.held_pairs;
        let m = level1.g.nrows();
        assert!(pairs > 0, "level 1 holds no row of level 0");
        let mut scale = 1.0f64;
        let mut deviation = 0.0f64;
        for i in 0..pairs {
            let (ra, rb) = (m - 2 * pairs + 2 * i, m - 2 * pairs + 2 * i + 1);
            let yi = 0.5 * (level1.h[ra] - level1.h[rb]);
            scale = scale.max(yi.abs());
            let value = (level1.g.row(ra) * &sdot)[0];
            deviation = deviation.max((value - yi).abs());
        }
        println!("τ = {tau:e}: largest deviation from level 0's values {deviation:e} (‖y*‖∞ = {scale:e})");
        // Rounding of the held rows' values (their products sum 8 terms of size ‖y*‖∞).
        assert!(
            deviation <= 1e-12 * scale,
            "τ = {tau:e}: the answer deviates {deviation:e} from level 0's values"
        );
        let chain = b.controller.chain();
        let g = chain.gripper_index();
        let z = chain.pose(g).rotation.matrix().column(2).into_owned();
        let omega = 1f64.to_radians();
        let want_twist =
            DVector::from_vec(vec![0.0, 0.0, 0.0, omega * z.x, omega * z.y, omega * z.z]);
        twist_errors.push((chain.jacobian(g) * &sdot - want_twist).amax() / omega);
    }
    println!("twist error relative to ω for τ = 1e-3, 1e-5, 1e-8: {twist_errors:?}");
    for e in &twist_errors {
        assert!(
            *e <= 1e-9,
            "the twist is not held exactly: {twist_errors:?}"
        );
    }
}

/// The levels explained (issue 23): the brief's example (the suture alone at level 0, the
/// LARS's least motion at 1, the SLU's at 2) meets level 0 exactly, level 1 as well as it
/// can (residual > 0), and never reaches level 2 (levels 0 and 1 fix all eight rates);
/// levels_3 (the paper's full-rank level 0) reaches neither level below it. The same
/// report is `fulcrum check`'s level lines and Python's `explain()["levels"]`.
#[test]
fn the_level_report_says_which_levels_are_met_and_which_are_never_reached() {
    let report = |file: &str| {
        let path = fulcrum_tests::repo_root().join(file);
        let text = std::fs::read_to_string(&path).unwrap();
        let name = path.file_stem().unwrap().to_string_lossy().into_owned();
        let mut b = build_text(&name, &text).unwrap();
        let q = b.start.clone();
        b.controller.start(&q).unwrap();
        let mut sdot = DVector::zeros(q.len());
        let o = b.controller.tick(&q, 0.0, 0, &mut sdot).unwrap();
        assert_eq!(o.status, fulcrum_core::SolveStatus::Solved, "{}", o.detail);
        b.controller.level_report(&sdot)
    };
    let brief = report("tasks/bench/levels_3_dense.toml");
    println!("{brief:?}");
    assert_eq!(brief.len(), 3);
    assert_eq!(brief[0].tasks, ["suture"]);
    // The suture's weighted rows are 1e3-scale: met to rounding.
    assert!(brief[0].residual <= 1e-20, "{brief:?}");
    assert!(
        brief[0].solved && brief[1].solved && !brief[2].solved,
        "{brief:?}"
    );
    assert!(brief[1].residual > 0.0, "{brief:?}");
    // A tick that fails solves no level, whatever the level count.
    let path = fulcrum_tests::repo_root().join("tests/scenes/conflicting_fixtures.toml");
    let mut b = build_text(
        "conflicting_fixtures",
        &std::fs::read_to_string(path).unwrap(),
    )
    .unwrap();
    let q = b.start.clone();
    b.controller.start(&q).unwrap();
    let mut sdot = DVector::zeros(q.len());
    let o = b.controller.tick(&q, 0.0, 0, &mut sdot).unwrap();
    assert_eq!(
        o.status,
        fulcrum_core::SolveStatus::Infeasible,
        "{}",
        o.detail
    );
    let failed = b.controller.level_report(&sdot);
    assert!(failed.iter().all(|l| !l.solved), "{failed:?}");
    let full = report("tasks/bench/levels_3.toml");
    assert!(
        full[0].solved && !full[1].solved && !full[2].solved,
        "{full:?}"
    );
    // The brief's example: the LARS's least motion gives way to the suture above it.
    assert_eq!(brief[1].blocked_by, ["suture (level 0)"], "{brief:?}");
    assert!(brief[0].blocked_by.is_empty(), "{brief:?}");
}

/// The conflict set across levels: channel_slu with the reach alone at level 0 and the
/// least motions at level 1. While the gripper slides along a fixture, the fixture is what
/// keeps the reach from being met, and the reach (level 0) is what keeps the least motion
/// from being met; before any fixture binds, nothing holds the reach back.
#[test]
fn the_level_report_names_what_holds_each_level_back() {
    let path = fulcrum_tests::repo_root().join("tasks/channel_slu.toml");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace(
            "name = \"lars_motion\"\n",
            "name = \"lars_motion\"\nlevel = 1\n",
        )
        .replace(
            "name = \"slu_motion\"\n",
            "name = \"slu_motion\"\nlevel = 1\n",
        );
    assert_eq!(
        text.matches("level = 1").count(),
        2,
        "the scene's task names changed"
    );
    let mut b = build_text("channel_two_levels", &text).unwrap();
    let mut q = b.start.clone();
    b.controller.start(&q).unwrap();
    let mut sdot = DVector::zeros(q.len());
    let mut seen_free = false;
    let mut seen_fixture = None;
    for tick in 0..1500u64 {
        let t = tick as f64 * 0.01;
        let o = b.controller.tick(&q, t, tick, &mut sdot).unwrap();
        assert_eq!(o.status, fulcrum_core::SolveStatus::Solved, "{}", o.detail);
        let levels = b.controller.level_report(&sdot);
        assert_eq!(levels.len(), 2);
        assert!(levels[1].solved, "{levels:?}");
        let reach = &levels[0].blocked_by;
        if reach.is_empty() && levels[0].residual <= 1e-20 {
            seen_free = true;
        }
        if reach.iter().any(|n| n == "throat" || n == "lump") {
            assert!(
                levels[1].blocked_by.iter().any(|n| n == "reach (level 0)"),
                "tick {tick}: {levels:?}"
            );
            seen_fixture = Some((tick, levels));
            break;
        }
        for (qi, v) in q.iter_mut().zip(sdot.iter()) {
            *qi += v * 0.01;
        }
    }
    assert!(seen_free, "the reach was never met freely");
    let (tick, levels) = seen_fixture.expect("no fixture ever held the reach back");
    println!("tick {tick}: {levels:?}");
}

/// The run's summary says, for the last tick, each level's residual, whether it was solved
/// and what held it back (`levels_at_end`), as `fulcrum check` does for tick 0; the log
/// says the same at its close (`/levels`), and every tick's `/solver` message carries each
/// level's residual and the levels solved, the last tick's equal to the summary's.
#[test]
fn the_summary_names_what_held_each_level_back_at_the_end() {
    let out = fulcrum_tests::temp_dir("priority-levels-at-end");
    let text = fulcrum_tests::run_scene(
        &fulcrum_tests::repo_root().join("tasks/bench/levels_3_dense.toml"),
        &out,
        &["--duration", "0.2s", "--no-plots"],
    );
    let summary: serde_json::Value = serde_json::from_str(&text).unwrap();
    let levels = summary["levels_at_end"].as_array().expect("levels_at_end");
    assert_eq!(levels.len(), 3, "{levels:?}");
    assert_eq!(levels[0]["tasks"], serde_json::json!(["suture"]));
    assert_eq!(levels[0]["blocked_by"], serde_json::json!([]));
    assert_eq!(
        levels[1]["blocked_by"],
        serde_json::json!(["suture (level 0)"])
    );
    assert_eq!(
        levels
            .iter()
            .map(|l| l["solved"].as_bool().unwrap())
            .collect::<Vec<_>>(),
        [true, true, false]
    );
    assert_eq!(
        summary["lower_level_failures"],
        serde_json::json!({"ticks": 0, "first": null}),
        "no level failed"
    );
    let log = fulcrum_log::read(&out.join("run.mcap")).expect("run.mcap");
    let optimizer: serde_json::Value =
        serde_json::from_str(&log.metadata["optimizer"]).expect("the log's optimizer");
    assert_eq!(optimizer["lower_level_failure"], "keep_above");
    let at_close: Vec<&serde_json::Value> = log
        .messages
        .iter()
        .filter(|m| m.topic == "/levels")
        .map(|m| &m.value["levels"])
        .collect();
    assert_eq!(at_close, [&summary["levels_at_end"]], "the log's /levels");
    let ticks: Vec<&serde_json::Value> = log
        .messages
        .iter()
        .filter(|m| m.topic == "/solver" && m.value["status"] != "final")
        .map(|m| &m.value)
        .collect();
    assert_eq!(ticks.len(), 20, "/solver messages of the ticks");
    for m in &ticks {
        assert_eq!(
            m["level_residuals"].as_array().map(Vec::len),
            Some(3),
            "{m}"
        );
        // levels_3_dense: level 1's answer is unique, so level 2 is never solved.
        assert_eq!(m["levels_reached"], 2, "{m}");
    }
    let last = ticks.last().unwrap();
    for (k, l) in levels.iter().enumerate() {
        assert_eq!(
            last["level_residuals"][k], l["residual"],
            "level {k}: the last tick's residual"
        );
    }
}
