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
