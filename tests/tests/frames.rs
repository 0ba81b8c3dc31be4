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
