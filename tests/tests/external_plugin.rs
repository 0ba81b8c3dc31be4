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
    // The issue's promise: a constraint plugin in 20 lines of Rust (blank lines and
    // comments not counted).
    let lines = code
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with("//"))
        .count();
    assert!(lines <= 20, "the plane fixture is {lines} lines of code");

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
    let task_active = col("libfulcrum_task_plane_fixture.active");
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
    // The row is active at every solved tick, and counted as the fixture's.
    for r in &rows[..rows.len() - 1] {
        assert_eq!(r[active], "1", "{r:?}");
        assert_eq!(r[task_active], "1", "{r:?}");
    }
}

/// `fulcrum new KIND NAME --path DIR` writes a crate that builds out of tree against the
/// plugin API, passes its own test, and is listed by `fulcrum plugins --path`; the task it
/// writes runs in a scene and its row binds.
#[test]
fn fulcrum_new_writes_crates_that_build_test_and_are_listed() {
    let dir = temp_dir("fulcrum_new");
    let target = out_of_tree_target();
    for (kind, name) in [
        ("task", "my_fixture"),
        ("robot", "my_stage"),
        ("backend", "my_motors"),
        ("source", "my_master"),
    ] {
        let (code, out, err) = fulcrum_tests::run_fulcrum([
            "new".as_ref(),
            kind.as_ref(),
            name.as_ref(),
            "--path".as_ref(),
            dir.as_os_str(),
        ]);
        assert_eq!(code, 0, "{out}{err}");
        let manifest = dir.join(name).join("Cargo.toml");
        assert!(manifest.is_file(), "{out}");
        if kind == "robot" {
            // A robot is written with the Jacobian check in its test (run just below).
            let code = std::fs::read_to_string(dir.join(name).join("src/lib.rs")).unwrap();
            assert!(code.contains("check::worst_error"), "{code}");
        }
        cargo_build(&manifest, &target);
        // Its own test passes.
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let t = std::process::Command::new(cargo)
            .args(["test", "--quiet", "--manifest-path"])
            .arg(&manifest)
            .arg("--target-dir")
            .arg(&target)
            .output()
            .unwrap();
        assert!(
            t.status.success(),
            "cargo test of {name}: {}",
            String::from_utf8_lossy(&t.stderr)
        );
        let lib = target
            .join("debug")
            .join(lib_name(&format!("fulcrum_{kind}_{name}")));
        assert!(lib.is_file(), "{} was not built", lib.display());
    }
    // Listed by name from the build folder (the naming scheme), with its kind.
    let (code, out, err) = fulcrum_tests::run_fulcrum([
        "plugins".as_ref(),
        "--path".as_ref(),
        target.join("debug").as_os_str(),
    ]);
    assert_eq!(code, 0, "{err}");
    for (kind, name) in [
        ("task", "my_fixture"),
        ("robot", "my_stage"),
        ("backend", "my_motors"),
        ("source", "my_master"),
    ] {
        let line = out
            .lines()
            .find(|l| l.split_whitespace().next() == Some(name))
            .unwrap_or_else(|| panic!("{name} not listed:\n{out}"));
        assert!(line.contains(kind), "{line}");
    }
    // A second `new` of the same name is refused, naming the folder.
    let (code, _, err) = fulcrum_tests::run_fulcrum([
        "new".as_ref(),
        "task".as_ref(),
        "my_fixture".as_ref(),
        "--path".as_ref(),
        dir.as_os_str(),
    ]);
    assert_ne!(code, 0);
    assert!(err.contains("exists already"), "{err}");

    // The task by name, from a scene whose plugin path is the build folder: the gripper
    // starts at z = −140.5 mm, 5.5 mm below a floor at −135 mm; the row lifts it above the
    // floor in one tick (the least-motion answer turns the LARS about its remote centre, so
    // the linearized step lands above the floor, which the row allows) and it stays there.
    let scene = format!(
        r#"[scene]
name = "floor"
plugin_path = ["{}"]
[[robot]]
plugin = "lars"
[[robot]]
plugin = "rigid_tool"
[optimizer]
duration = "1 s"
[[task]]
plugin = "min_motion"
[[task]]
plugin = "my_fixture"
parameters = {{ height = "-135 mm" }}
"#,
        target.join("debug").display()
    );
    let scene_path = dir.join("floor.toml");
    std::fs::write(&scene_path, scene).unwrap();
    let run = dir.join("run");
    let (code, out, err) = fulcrum_tests::run_fulcrum([
        "run".as_ref(),
        "--no-plots".as_ref(),
        "--out".as_ref(),
        run.as_os_str(),
        scene_path.as_os_str(),
    ]);
    assert_eq!(code, 0, "{out}{err}");
    let csv = std::fs::read_to_string(run.join("trajectory.csv")).unwrap();
    let z = fulcrum_tests::csv_column(&csv, "gz");
    assert!(z.len() > 50, "{} rows", z.len());
    assert!(z[0] < -0.140, "start z {}", z[0]);
    for (k, zk) in z.iter().enumerate().skip(1) {
        assert!(
            *zk >= -0.135 - 1e-12,
            "tick {k}: gripper z = {zk}, below the floor at −135 mm"
        );
    }
}
