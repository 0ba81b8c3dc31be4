//! Several tools in one QP (issue 20): tasks/two_slu_throat.toml, two LARS + SLU arms in
//! one throat, the right tool pushed into the left one while the left sutures. The
//! clearance rows hold both pairs (backbones, shafts) at d_safe = 1 mm on every row.
//!
//! Tolerances: the linearized rows land within the measured second-order error of d_safe:
//! 2.2e-9 m below it at worst for the backbones (the approach's first binding tick),
//! 0 for the shafts; asserted at 1e-8 m. The suture's drift stays within 1.8e-7 m
//! (ε = 1e-7 m; its facets circumscribe the sphere, docs/robots.md); asserted at 2e-7 m.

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
    assert!(worst <= 2e-7, "the suture drifted {worst:e} m");
}
