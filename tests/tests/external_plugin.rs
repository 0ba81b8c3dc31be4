//! A user's workflow: copy `plugins/template` somewhere outside the workspace, build it
//! with cargo against fulcrum-plugin-api only, and load it from a scene by path, without
//! rebuilding anything of Fulcrum.

use fulcrum_tests::{
    assemble_text, cargo_build, lib_name, out_of_tree_target, repo_root, temp_dir,
};

#[test]
fn a_plugin_built_outside_the_workspace_loads_from_a_path_and_works() {
    let dir = temp_dir("user_plugin");
    let crate_dir = dir.join("my_plugin");
    std::fs::create_dir_all(crate_dir.join("src")).unwrap();
    let template = repo_root().join("plugins/template");
    let api = repo_root().join("framework/plugin-api");
    let manifest = std::fs::read_to_string(template.join("Cargo.toml"))
        .unwrap()
        .replace("../../framework/plugin-api", &api.display().to_string());
    std::fs::write(crate_dir.join("Cargo.toml"), manifest).unwrap();
    std::fs::copy(template.join("src/lib.rs"), crate_dir.join("src/lib.rs")).unwrap();

    let target = out_of_tree_target();
    cargo_build(&crate_dir.join("Cargo.toml"), &target);
    let lib = target
        .join("debug")
        .join(lib_name("fulcrum_robot_linear_stage"));
    assert!(lib.is_file(), "{} was not built", lib.display());

    // Mounted on the LARS tool, travelling along the tool's z axis.
    let scene = format!(
        r#"
[[robot]]
plugin = "lars"
[[robot]]
name = "stage"
plugin = "{}"
parameters = {{ axis = [0, 0, 1], travel = "20 mm" }}
start = {{ s = "5 mm" }}
"#,
        lib.display()
    );
    let mut a = assemble_text("user_scene", &scene).unwrap();
    assert_eq!(a.chain.dof(), 7);
    assert_eq!(a.chain.joints()[6].name, "s");
    assert_eq!(a.chain.joints()[6].upper, 0.02);
    assert_eq!(a.start[6], 0.005);
    let q = a.start.clone();
    a.chain.evaluate(&q).unwrap();
    // At the LARS home the tool z axis is −z_world (R(x, π)), from p_offset = −100 mm.
    let p = a.chain.gripper_pose().translation.vector;
    assert!((p.z - (-0.1 - 0.005)).abs() < 1e-15, "{p:?}");
    let j = a.chain.gripper_jacobian();
    assert!((j[(2, 6)] + 1.0).abs() < 1e-15);
    // Its parameters are validated by the host like any plugin's.
    let bad = scene.replace("\"20 mm\"", "\"-20 mm\"");
    let err = assemble_text("user_scene_bad", &bad).err().unwrap();
    assert!(err.contains("`travel` = -0.02 m is out of range"), "{err}");
}

/// The worked example of docs/writing-a-constraint-plugin.md, built out of tree as the
/// page says and run from a scene with `fulcrum run`: the plane binds.
#[test]
fn the_documented_plane_fixture_builds_outside_and_binds_in_a_run() {
    let example = repo_root().join("plugins/examples/plane_fixture");
    let code = std::fs::read_to_string(example.join("src/lib.rs")).unwrap();
    let doc =
        std::fs::read_to_string(repo_root().join("docs/writing-a-constraint-plugin.md")).unwrap();
    assert!(
        doc.contains(code.trim()),
        "the doc's code is not the tested example's"
    );

    let dir = temp_dir("plane_fixture");
    let crate_dir = dir.join("plane_fixture");
    std::fs::create_dir_all(crate_dir.join("src")).unwrap();
    let api = repo_root().join("framework/plugin-api");
    let manifest = std::fs::read_to_string(example.join("Cargo.toml"))
        .unwrap()
        .replace("../../../framework/plugin-api", &api.display().to_string());
    std::fs::write(crate_dir.join("Cargo.toml"), manifest).unwrap();
    std::fs::write(crate_dir.join("src/lib.rs"), code).unwrap();
    let target = out_of_tree_target();
    cargo_build(&crate_dir.join("Cargo.toml"), &target);
    let lib = target
        .join("debug")
        .join(lib_name("fulcrum_task_plane_fixture"));

    let scene = format!(
        r#"
[[robot]]
plugin = "lars"
[[robot]]
plugin = "rigid_tool"
[optimizer]
duration = "1 s"
[[task]]
plugin = "min_motion"
[[task]]
plugin = "{}"
parameters = {{ frame = "gripper", origin = ["20 mm", "0 mm", "0 mm"], normal = [1, 0, 0] }}
"#,
        lib.display()
    );
    let scene_path = dir.join("plane.toml");
    std::fs::write(&scene_path, scene).unwrap();
    let out = dir.join("run");
    let o = std::process::Command::new(fulcrum_tests::fulcrum_bin())
        .args(["run", "--no-plots", "--out"])
        .arg(&out)
        .arg(&scene_path)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (gx, active) = (col("gx"), col("active_rows"));
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    let x: Vec<f64> = rows.iter().map(|r| r[gx].parse().unwrap()).collect();
    assert!(x[0] < 0.0168, "start x {}", x[0]);
    // The first tick lands on the plane up to its linearization error (the least-motion
    // answer turns θ4 about the remote centre, so the gripper moves on an arc)…
    assert!((x[1] - 0.02).abs() < 1e-5, "after one tick x = {}", x[1]);
    // …which the next ticks remove (each re-linearizes at the new state).
    for (k, xk) in x.iter().enumerate().skip(3) {
        assert!(
            (xk - 0.02).abs() < 1e-12,
            "tick {k}: gripper x {xk} not on the plane x = 20 mm"
        );
    }
    // The row is active at every solved tick.
    for r in &rows[..rows.len() - 1] {
        assert_eq!(r[active], "1", "{r:?}");
    }
}
