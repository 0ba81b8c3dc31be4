//! Frames robots publish (ABI 4) and the Jacobian check anyone can run:
//! `fulcrum kinematics SCENE --check`.
//!
//! Tolerances: a published frame equal by construction to another (the SLU's last backbone
//! point and its end disk) is compared bit for bit; `--check` passes at 1e-6 relative (its
//! own differences err by about 1e-10, see `fulcrum_core::jacobian_check`).

use fulcrum_tests::{assemble_text, fixture_dir, lib_name, run_fulcrum, temp_dir, write_scene};

const LARS_SLU: &str = r#"
[[robot]]
name = "lars"
plugin = "lars"
[[robot]]
name = "slu"
plugin = "slu"
parameters = { backbone_points = 6 }
"#;

fn json(text: &str) -> serde_json::Value {
    serde_json::from_str(text).unwrap_or_else(|e| panic!("{e}: {text}"))
}

#[test]
fn published_frames_are_listed_and_cost_nothing_until_asked_for() {
    let mut a = assemble_text("frames_listed", LARS_SLU).unwrap();
    let names: Vec<&str> = a.chain.frames().iter().map(|f| f.name.as_str()).collect();
    let expected = [
        "world",
        "lars.base",
        "lars.stage",
        "lars.rcm",
        "lars.tool",
        "slu.base",
    ];
    assert_eq!(&names[..6], &expected, "{names:?}");
    for k in 0..=6 {
        assert!(
            names.contains(&format!("slu.backbone_{k}").as_str()),
            "{names:?}"
        );
    }
    assert_eq!(&names[names.len() - 2..], &["slu.tool", "gripper"]);
    let q = a.start.clone();
    a.chain.evaluate(&q).unwrap();
    let mid = a.chain.frame_index("slu.backbone_3").unwrap();
    // Not asked for: not evaluated, and NaN so that a task reading it by mistake fails.
    assert!(!a.chain.frame_is_live(mid));
    assert!(a.chain.pose(mid).translation.vector.x.is_nan());
    a.chain.ask_frame(mid);
    a.chain.evaluate(&q).unwrap();
    assert!(a.chain.frame_is_live(mid));
    assert!(a
        .chain
        .pose(mid)
        .translation
        .vector
        .iter()
        .all(|v| v.is_finite()));
    // The last backbone point is the end disk, to the bit.
    let last = a.chain.frame_index("slu.backbone_6").unwrap();
    a.chain.ask_frame(last);
    a.chain.evaluate(&q).unwrap();
    let g = a.chain.gripper_index();
    assert_eq!(a.chain.pose(last), a.chain.pose(g));
    assert_eq!(a.chain.jacobian(last), a.chain.jacobian(g));
    // Frames nobody asked for stay unevaluated.
    let other = a.chain.frame_index("slu.backbone_1").unwrap();
    assert!(!a.chain.frame_is_live(other));
}

#[test]
fn the_lars_rcm_frame_sits_at_the_stage_and_turns_with_the_shaft() {
    let mut a = assemble_text("frames_rcm", LARS_SLU).unwrap();
    a.chain.ask_all_frames();
    let q = [0.01, -0.02, 0.03, 0.2, -0.3, 0.4, 1.2, 0.5];
    a.chain.evaluate(&q).unwrap();
    let rcm = a.chain.pose(a.chain.frame_index("lars.rcm").unwrap());
    let tool = a.chain.pose(a.chain.frame_index("lars.tool").unwrap());
    let p = rcm.translation.vector;
    assert_eq!([p.x, p.y, p.z], [0.01, -0.02, 0.03]);
    // The tool origin lies on the rcm frame's z axis, 100 mm down it (p_offset).
    let lever = rcm.inverse_transform_point(&tool.translation.vector.into());
    assert!(lever.x.abs() < 1e-15 && lever.y.abs() < 1e-15, "{lever:?}");
    assert!((lever.z + 0.1).abs() < 1e-15, "{lever:?}");
}

fn check_json(scene: &std::path::Path) -> (i32, serde_json::Value) {
    let (code, out, err) = run_fulcrum([
        "kinematics".as_ref(),
        scene.as_os_str(),
        "--check".as_ref(),
        "--json".as_ref(),
    ]);
    assert!(code == 0 || code == 1, "{code}: {err}");
    (code, json(&out))
}

#[test]
fn the_jacobian_check_passes_on_every_shipped_scene() {
    let mut checked = 0;
    for entry in std::fs::read_dir(fulcrum_tests::repo_root().join("tasks")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let (code, v) = check_json(&path);
        let worst = v["worst"].as_f64().unwrap_or(f64::NAN);
        assert!(
            code == 0 && worst <= 1e-6 && v["pass"] == true,
            "{}: worst {worst:e}\n{v:#}",
            path.display()
        );
        assert_eq!(v["states"], 21);
        checked += 1;
    }
    assert!(checked >= 8, "only {checked} scenes in tasks/");
}

#[test]
fn a_wrong_jacobian_is_caught_by_the_check() {
    let dir = temp_dir("frames_wrong");
    let lib = fixture_dir().join(lib_name("fixture_panicky"));
    let scene = write_scene(
        &dir,
        "wrong.toml",
        &format!(
            "[[robot]]\nplugin = \"{}\"\nparameters = {{ panic_in = \"wrong_jacobian\" }}\n",
            lib.display()
        ),
    );
    let (code, v) = check_json(&scene);
    assert_eq!(code, 1, "{v:#}");
    assert_eq!(v["pass"], false);
    let gripper = v["frames"]
        .as_array()
        .unwrap()
        .iter()
        .find(|f| f["frame"] == "gripper")
        .unwrap();
    // J = 2 where the pose moves at 1: off by 1, relative to the largest entry 2.
    let e = gripper["error"].as_f64().unwrap();
    assert!((e - 0.5).abs() < 1e-6, "{gripper}");
    assert_eq!(gripper["row"], "vx");
    assert_eq!(gripper["joint"], "x");
    let (_, text, _) = run_fulcrum(["kinematics".as_ref(), scene.as_os_str(), "--check".as_ref()]);
    assert!(text.contains("FAILS the check"), "{text}");
}

#[test]
fn kinematics_prints_any_frame_and_names_the_frames_when_one_is_unknown() {
    let scene = fulcrum_tests::repo_root().join("tasks/suture_slu.toml");
    let (code, out, err) = run_fulcrum([
        "kinematics".as_ref(),
        scene.as_os_str(),
        "--frame".as_ref(),
        "slu.backbone_2".as_ref(),
        "--json".as_ref(),
    ]);
    assert_eq!(code, 0, "{err}");
    let v = json(&out);
    assert_eq!(v["frame"], "slu.backbone_2");
    // One tool, the SLU's: the gripper, its figures those of the gripper frame.
    assert_eq!(v["tools"].as_array().unwrap().len(), 1, "{v}");
    assert_eq!(v["tools"][0]["name"], "slu");
    assert_eq!(v["tools"][0]["frame"], "slu.tool");
    assert!(v["position"][2].as_f64().unwrap().is_finite(), "{v}");
    let (code, _, err) = run_fulcrum([
        "kinematics".as_ref(),
        scene.as_os_str(),
        "--frame".as_ref(),
        "slu.elbow".as_ref(),
    ]);
    assert_ne!(code, 0);
    assert!(
        err.contains("no such frame") && err.contains("slu.backbone_4"),
        "{err}"
    );
}

/// Radial distance from the insertion axis (world z) of `frame` at `q`.
fn radial(scene: &std::path::Path, q: &str, frame: &str) -> f64 {
    let (code, out, err) = run_fulcrum([
        "kinematics".as_ref(),
        scene.as_os_str(),
        "--state".as_ref(),
        q.as_ref(),
        "--frame".as_ref(),
        frame.as_ref(),
        "--json".as_ref(),
    ]);
    assert_eq!(code, 0, "{err}");
    let p = &json(&out)["position"];
    let (x, y) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
    x.hypot(y)
}

/// The SLU's middle (a backbone point, not its tip) held in the throat: in
/// tasks/channel_slu_backbone.toml the constraint binds and holds; in channel_slu.toml,
/// without it, the same reach takes the middle 11.8 mm off the axis, past the 8 mm.
#[test]
fn a_backbone_point_is_held_in_the_channel_and_leaves_it_without_the_constraint() {
    let root = fulcrum_tests::repo_root();
    let with = root.join("tasks/channel_slu_backbone.toml");
    let out = temp_dir("frames_middle");
    let summary = json(&fulcrum_tests::run_scene(&with, &out, &["--no-plots"]));
    assert_eq!(
        summary["status_counts"],
        serde_json::json!({"solved": 1500})
    );
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let d = fulcrum_tests::csv_column(&csv, "middle.min_distance");
    let binding = d.iter().filter(|v| v.abs() < 1e-9).count();
    assert!(binding > 100, "the middle bound on {binding} ticks only");
    // Held: the polygon inscribed in the 8 mm circle, so the point is within 8 mm.
    assert!(
        d.iter().all(|v| *v > -1e-9),
        "{:e}",
        d.iter().cloned().fold(0.0, f64::min)
    );
    let names = [
        "d1", "d2", "d3", "theta4", "theta5", "theta6", "theta_l", "delta",
    ];
    let state_at = |csv: &str, row: usize| -> String {
        names
            .iter()
            .map(|n| fulcrum_tests::csv_column(csv, n)[row].to_string())
            .collect::<Vec<_>>()
            .join(",")
    };
    for row in (0..d.len()).step_by(150) {
        let r = radial(&with, &state_at(&csv, row), "slu.backbone_2");
        assert!(
            r <= 8e-3 + 1e-9,
            "row {row}: the middle {r:e} m off the axis"
        );
    }
    let without = root.join("tasks/channel_slu.toml");
    let out = temp_dir("frames_middle_off");
    fulcrum_tests::run_scene(&without, &out, &["--no-plots"]);
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let rows = fulcrum_tests::csv_column(&csv, "t").len();
    let worst = (0..rows)
        .step_by(100)
        .chain([rows - 1])
        .map(|row| radial(&without, &state_at(&csv, row), "slu.backbone_2"))
        .fold(0.0f64, f64::max);
    assert!(
        worst > 10e-3,
        "without the constraint the middle stayed within {worst:e} m"
    );
}

/// A tree (issue 20): two SLUs on one LARS tool. The second is mounted on `lars.tool`
/// explicitly, so it shares the LARS's joints and not the first SLU's; its Jacobian has
/// zeros in the first SLU's columns, and every frame passes the finite-difference check.
#[test]
fn robots_mounted_on_one_frame_share_the_joints_above_it_only() {
    let text = r#"
[[robot]]
name = "lars"
plugin = "lars"
[[robot]]
name = "left"
plugin = "slu"
[[robot]]
name = "right"
plugin = "slu"
mount = { on = "lars.tool", translation = ["5 mm", "0 mm", "0 mm"] }
"#;
    let mut a = assemble_text("frames_tree", text).unwrap();
    let names: Vec<&str> = a.chain.joints().iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names.len(), 10, "{names:?}");
    let q = [0.01, 0.02, -0.01, 0.1, -0.2, 0.3, 0.7, 0.4, 1.1, -0.5];
    a.chain.evaluate(&q).unwrap();
    let right = a.chain.frame_index("right.tool").unwrap();
    let left = a.chain.frame_index("left.tool").unwrap();
    let j = a.chain.jacobian(right);
    // Columns 6, 7 are the left SLU's: they do not move the right one.
    for r in 0..6 {
        assert_eq!(j[(r, 6)], 0.0);
        assert_eq!(j[(r, 7)], 0.0);
        assert_eq!(a.chain.jacobian(left)[(r, 8)], 0.0);
    }
    // The right SLU's base is 5 mm along the LARS tool's x.
    let tool = a.chain.pose(a.chain.frame_index("lars.tool").unwrap());
    let base = a.chain.pose(a.chain.frame_index("right.base").unwrap());
    let off = tool.inverse() * base;
    assert!((off.translation.vector - nalgebra::Vector3::new(0.005, 0.0, 0.0)).norm() < 1e-15);
    // Two branches, two tools (the LARS carries both, so it is not one).
    let tools: Vec<&str> = a
        .chain
        .tools()
        .iter()
        .map(|&t| a.chain.frames()[t].name.as_str())
        .collect();
    assert_eq!(tools, ["left.tool", "right.tool"]);
    let states = fulcrum_core::jacobian_check::random_states(&a.chain, 20, 3);
    let checks = fulcrum_core::jacobian_check::check_jacobians(&mut a.chain, &states).unwrap();
    for (c, f) in checks.iter().zip(a.chain.frames()) {
        assert!(c.error <= 1e-6, "{}: {:e}", f.name, c.error);
    }
    // An unknown mount is refused at its `on`, listing the frames it could be.
    let bad = text.replace(r#"on = "lars.tool""#, r#"on = "lars.elbow""#);
    let err = assemble_text("frames_tree_bad", &bad).err().unwrap();
    assert!(err.contains("frames_tree_bad.toml:11:"), "{err}");
    assert!(
        err.contains("lars.elbow") && err.contains("lars.rcm"),
        "{err}"
    );
}
