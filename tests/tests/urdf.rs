//! The `urdf` robot end to end, as a user's scene uses it: its kinematics through
//! `fulcrum kinematics --json` against pinocchio (an independent implementation reading
//! the same file; reference values made by tests/urdf/make_reference.py), refusals located
//! in the scene, the Panda port scene (tasks/panda_port.toml) holding its port, and a tree
//! of three robots cut from one URDF (tests/urdf/dual_panda.urdf: a torso and two Pandas)
//! against pinocchio per tool, with its scene (tasks/dual_panda.toml) keeping the two tool
//! shafts apart.
//!
//! Tolerances: against pinocchio 1e-12 (m, and absolute in rotation and Jacobian; both
//! compute the same products in doubles, measured ≤ 8e-16); the port within its radius on
//! every row, exactly as the task promises (its margin covers the linearization); the two
//! shafts at least d_safe − 1e-8 m apart (as tests/tests/tools.rs asks of the two SLUs).

use std::path::{Path, PathBuf};

use fulcrum_tests::{csv_column, repo_root, run_fulcrum, run_scene, temp_dir, write_scene};

fn json(text: &str) -> serde_json::Value {
    serde_json::from_str(text).unwrap_or_else(|e| panic!("{e}: {text}"))
}

/// A scene of one `urdf` robot for a reference file, starting at its first state.
fn reference_scene(dir: &Path, reference: &serde_json::Value) -> PathBuf {
    let urdf = repo_root().join(reference["urdf"].as_str().unwrap());
    let joints = reference["joints"].as_array().unwrap();
    let q0 = reference["states"][0]["q"].as_array().unwrap();
    let start: Vec<String> = joints
        .iter()
        .zip(q0)
        .map(|(j, v)| format!("{} = {v}", j.as_str().unwrap()))
        .collect();
    write_scene(
        dir,
        "reference.toml",
        &format!(
            "[[robot]]\nname = \"arm\"\nplugin = \"urdf\"\nparameters = {{ file = \"{}\", base = \"{}\", tip = \"{}\" }}\nstart = {{ {} }}\n",
            urdf.display(),
            reference["base"].as_str().unwrap(),
            reference["tip"].as_str().unwrap(),
            start.join(", ")
        ),
    )
}

fn agrees_with_pinocchio(name: &str) {
    let path = repo_root().join(format!("tests/urdf/reference/{name}.json"));
    let reference = json(&std::fs::read_to_string(&path).unwrap());
    let dir = temp_dir(&format!("urdf_pinocchio_{name}"));
    let scene = reference_scene(&dir, &reference);
    let states = reference["states"].as_array().unwrap();
    assert_eq!(states.len(), 25, "{}", path.display());
    let mut worst = [0.0f64; 3];
    for (k, s) in states.iter().enumerate() {
        let q: Vec<String> = s["q"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.to_string())
            .collect();
        let (code, out, err) = run_fulcrum([
            "kinematics".as_ref(),
            scene.as_os_str(),
            "--state".as_ref(),
            q.join(",").as_ref(),
            "--json".as_ref(),
        ]);
        assert_eq!(code, 0, "{err}");
        let v = json(&out);
        let f = |x: &serde_json::Value| x.as_f64().unwrap();
        for i in 0..3 {
            worst[0] = worst[0].max((f(&v["position"][i]) - f(&s["position"][i])).abs());
            for c in 0..3 {
                // The reference's rotation is row-major, flat.
                let r = f(&s["rotation"][3 * i + c]);
                worst[1] = worst[1].max((f(&v["rotation"][i][c]) - r).abs());
            }
        }
        let rows = s["jacobian_rows"].as_array().unwrap();
        for (r, row) in rows.iter().enumerate() {
            for (c, x) in row.as_array().unwrap().iter().enumerate() {
                worst[2] = worst[2].max((f(&v["jacobian"][r][c]) - f(x)).abs());
            }
        }
        assert!(
            worst.iter().all(|w| *w <= 1e-12),
            "{name}, state {k}: position {:e} m, rotation {:e}, Jacobian {:e} from pinocchio",
            worst[0],
            worst[1],
            worst[2]
        );
    }
    eprintln!(
        "{name}: worst |Δ| from pinocchio: position {:e} m, rotation {:e}, Jacobian {:e}",
        worst[0], worst[1], worst[2]
    );
}

#[test]
fn the_panda_agrees_with_pinocchio_at_25_states() {
    agrees_with_pinocchio("panda");
}

#[test]
fn the_ur5_agrees_with_pinocchio_at_25_states() {
    agrees_with_pinocchio("ur5");
}

fn check_refused(dir: &Path, file: &str, params: &str, expect: &[&str]) {
    let scene = write_scene(
        dir,
        file,
        &format!("[[robot]]\nname = \"arm\"\nplugin = \"urdf\"\nparameters = {{ {params} }}\n"),
    );
    let (code, out, err) = run_fulcrum(["check".as_ref(), scene.as_os_str()]);
    assert_eq!(code, 2, "{out}{err}");
    // Located in the scene: the robot's plugin key or the parameter's value.
    assert!(err.contains(&format!("{file}:")), "{err}");
    for e in expect {
        assert!(err.contains(e), "`{e}` not in: {err}");
    }
}

#[test]
fn a_bad_urdf_or_a_bad_chain_is_refused_in_the_scene_naming_the_file_and_element() {
    let dir = temp_dir("urdf_refused");
    let panda = repo_root().join("tests/urdf/panda.urdf");
    let p = panda.display();
    check_refused(
        &dir,
        "missing.toml",
        r#"file = "no_such.urdf", base = "a", tip = "b""#,
        &["no_such.urdf", "file"],
    );
    check_refused(
        &dir,
        "unknown_link.toml",
        &format!(r#"file = "{p}", base = "panda_link0", tip = "panda_elbow""#),
        &["panda_elbow", "panda.urdf", "panda_link"],
    );
    check_refused(
        &dir,
        "not_ancestor.toml",
        &format!(r#"file = "{p}", base = "panda_link5", tip = "panda_link2""#),
        &["panda_link5", "panda_link2", "ancestor"],
    );
    std::fs::write(dir.join("garbage.urdf"), "<robot name='x'><link name='a'>").unwrap();
    check_refused(
        &dir,
        "garbage.toml",
        r#"file = "garbage.urdf", base = "a", tip = "a""#,
        &["garbage.urdf"],
    );
    std::fs::create_dir_all(dir.join("folder.urdf")).unwrap();
    check_refused(
        &dir,
        "folder.toml",
        r#"file = "folder.urdf", base = "a", tip = "a""#,
        &["folder.urdf", "folder"],
    );
}

/// Largest distance between two rows' tip positions.
fn extent(x: &[f64], y: &[f64], z: &[f64]) -> f64 {
    let mut m = 0.0f64;
    for i in (0..x.len()).step_by(5) {
        for j in (i..x.len()).step_by(5) {
            let d = ((x[i] - x[j]).powi(2) + (y[i] - y[j]).powi(2) + (z[i] - z[j]).powi(2)).sqrt();
            m = m.max(d);
        }
    }
    m
}

#[test]
fn the_panda_port_scene_holds_its_port_and_its_limits_bind() {
    let scene = repo_root().join("tasks/panda_port.toml");
    let out = temp_dir("panda_port");
    let summary = json(&run_scene(&scene, &out, &["--no-plots"]));
    assert_eq!(
        summary["status_counts"],
        serde_json::json!({"solved": 600}),
        "{summary:#}"
    );
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let distance = csv_column(&csv, "port.distance");
    // 600 ticks and the final state's row.
    assert_eq!(distance.len(), 601);
    let worst = distance.iter().cloned().fold(0.0f64, f64::max);
    assert!(
        worst <= 0.5e-3,
        "the shaft passed {worst:e} m from the port"
    );
    let (gx, gy, gz) = (
        csv_column(&csv, "gx"),
        csv_column(&csv, "gy"),
        csv_column(&csv, "gz"),
    );
    let e = extent(&gx, &gy, &gz);
    assert!(e >= 0.015, "the tip spanned only {e:e} m");
    // The URDF's limits bind: panda_joint1 reaches its upper limit, 2.8973 rad, and
    // panda_joint6 its speed limit, 2.61 rad/s, during the approach.
    let j1 = csv_column(&csv, "panda_joint1");
    let top = j1.iter().cloned().fold(f64::MIN, f64::max);
    assert!(
        (top - 2.8973).abs() < 1e-9 && top <= 2.8973,
        "panda_joint1 peaked at {top}"
    );
    let j6 = csv_column(&csv, "panda_joint6");
    let speed = j6
        .windows(2)
        .map(|w| (w[1] - w[0]).abs() / 0.01)
        .fold(0.0f64, f64::max);
    assert!(
        (speed - 2.61).abs() < 1e-6,
        "panda_joint6 peaked at {speed} rad/s"
    );
}

#[test]
fn without_the_port_constraint_the_shaft_leaves_the_port() {
    // The same scene with the port's radius 1 m: the row never binds, its distance is
    // still measured, and the circle alone swings the shaft far off the port.
    let text = std::fs::read_to_string(repo_root().join("tasks/panda_port.toml")).unwrap();
    let loose = text.replace(r#"radius = "0.5 mm""#, r#"radius = "1 m""#);
    assert_ne!(loose, text);
    let dir = temp_dir("panda_port_off");
    let scene = write_scene(
        &dir,
        "panda_port.toml",
        &loose.replace(
            "../tests/urdf/",
            &format!("{}/", repo_root().join("tests/urdf").display()),
        ),
    );
    let summary = json(&run_scene(&scene, &dir.join("out"), &["--no-plots"]));
    assert_eq!(summary["status_counts"]["solved"], 600);
    let csv = std::fs::read_to_string(dir.join("out/trajectory.csv")).unwrap();
    let worst = csv_column(&csv, "port.distance")
        .into_iter()
        .fold(0.0f64, f64::max);
    assert!(
        worst > 2e-3,
        "the shaft stayed within {worst:e} m of the port on its own"
    );
}

#[test]
fn the_port_as_one_cone_holds_too_with_clarabel() {
    // The exact disc (a second-order cone) instead of the 16 inscribed facets.
    let text = std::fs::read_to_string(repo_root().join("tasks/panda_port.toml")).unwrap();
    let cone = text
        .replace(r#"shape = "facets", facets = 16"#, r#"shape = "cone""#)
        .replace(r#"solver = "auto""#, r#"solver = "clarabel""#)
        .replace(r#"duration = "6 s""#, r#"duration = "2 s""#)
        .replace(
            "../tests/urdf/",
            &format!("{}/", repo_root().join("tests/urdf").display()),
        );
    assert!(cone.contains(r#"shape = "cone""#) && cone.contains("clarabel"));
    let dir = temp_dir("panda_port_cone");
    let scene = write_scene(&dir, "panda_port.toml", &cone);
    let summary = json(&run_scene(&scene, &dir.join("out"), &["--no-plots"]));
    assert_eq!(
        summary["status_counts"],
        serde_json::json!({"solved": 200}),
        "{summary:#}"
    );
    let csv = std::fs::read_to_string(dir.join("out/trajectory.csv")).unwrap();
    let worst = csv_column(&csv, "port.distance")
        .into_iter()
        .fold(0.0f64, f64::max);
    // Clarabel's answers are feasible to its tolerance (1e-8 relative): within the radius
    // up to that.
    assert!(
        worst <= 0.5e-3 + 1e-9,
        "the shaft passed {worst:e} m from the port"
    );
}

/// A scene of the reference tree's robots (no tool offset: the tools are the URDF's tip
/// links), each mounted on the tool of the robot whose tip is its base, starting at the
/// reference's first state.
fn tree_scene(dir: &Path, reference: &serde_json::Value) -> PathBuf {
    let urdf = repo_root().join(reference["urdf"].as_str().unwrap());
    let robots = reference["robots"].as_array().unwrap();
    let joints = reference["joints"].as_array().unwrap();
    let q0 = reference["states"][0]["q"].as_array().unwrap();
    let mut text = String::new();
    for r in robots {
        let mount = match robots.iter().find(|o| o["tip"] == r["base"]) {
            Some(o) => format!(
                "mount = {{ on = \"{}.tool\" }}\n",
                o["name"].as_str().unwrap()
            ),
            None => String::new(),
        };
        // The robot's own joints (bare names: the URDF's, unique in the tree).
        let start: Vec<String> = r["joints"]
            .as_array()
            .unwrap()
            .iter()
            .map(|j| {
                let k = joints.iter().position(|n| n == j).unwrap();
                format!("{} = {}", j.as_str().unwrap(), q0[k])
            })
            .collect();
        text += &format!(
            "[[robot]]\nname = \"{}\"\nplugin = \"urdf\"\n{mount}parameters = {{ file = \"{}\", base = \"{}\", tip = \"{}\" }}\nstart = {{ {} }}\n\n",
            r["name"].as_str().unwrap(),
            urdf.display(),
            r["base"].as_str().unwrap(),
            r["tip"].as_str().unwrap(),
            start.join(", ")
        );
    }
    write_scene(dir, "tree.toml", &text)
}

/// Two robots from one URDF (issue 20): tests/urdf/dual_panda.urdf cut into a torso and two
/// Pandas mounted on it, against pinocchio's tree (tests/urdf/reference/dual_panda.json,
/// from tests/urdf/make_reference.py) at 25 random states of all 15 joints, per tool
/// (`left` = left_panda_link8, `right` = right_panda_link8): the `tools` list of `fulcrum
/// kinematics --json`, its 6 × 15 Jacobians over the scene's joints. Measured worst: 4.4e-16 m
/// in position, 7.2e-16 in rotation, 7.2e-16 in the Jacobian; asserted at 1e-12. The
/// torso's joint moves both tools (its column is non-zero for each, as pinocchio's), and a
/// tool has exact zeros for the other arm's joints (the tree shares only the torso).
#[test]
fn two_arms_from_one_urdf_agree_with_pinocchio_per_tool_at_25_states() {
    let path = repo_root().join("tests/urdf/reference/dual_panda.json");
    let reference = json(&std::fs::read_to_string(&path).unwrap());
    let dir = temp_dir("urdf_pinocchio_tree");
    let scene = tree_scene(&dir, &reference);
    let states = reference["states"].as_array().unwrap();
    assert_eq!(states.len(), 25, "{}", path.display());
    let names: Vec<&str> = reference["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j.as_str().unwrap())
        .collect();
    assert_eq!(names.len(), 15);
    // Which robot's tool each reference tool link is, and the joints that move it: its
    // robot's and those of the robots below it (each mounted on the one whose tip is its base).
    let robots = reference["robots"].as_array().unwrap();
    let robot_of = |link: &str| -> (String, Vec<String>) {
        let mut r = robots.iter().find(|r| r["tip"] == link).unwrap();
        let name = r["name"].as_str().unwrap().to_string();
        let mut moving = Vec::new();
        loop {
            moving.extend(
                r["joints"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|j| j.as_str().unwrap().to_string()),
            );
            match robots.iter().find(|o| o["tip"] == r["base"]) {
                Some(o) => r = o,
                None => break,
            }
        }
        (name, moving)
    };
    let f = |x: &serde_json::Value| x.as_f64().unwrap();
    let mut worst = [0.0f64; 3];
    // The scene's joints (named `ROBOT.JOINT` where two robots share a name, none here);
    // column c of fulcrum's Jacobian is the reference's column col[c].
    let (code, out, err) =
        run_fulcrum(["kinematics".as_ref(), scene.as_os_str(), "--json".as_ref()]);
    assert_eq!(code, 0, "{err}");
    let joints: Vec<String> = json(&out)["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j.as_str().unwrap().to_string())
        .collect();
    let col: Vec<usize> = joints
        .iter()
        .map(|j| {
            let bare = j.rsplit('.').next().unwrap();
            names
                .iter()
                .position(|n| *n == bare)
                .unwrap_or_else(|| panic!("joint {j}"))
        })
        .collect();
    assert_eq!(col.len(), 15, "{joints:?}");
    for (k, s) in states.iter().enumerate() {
        let q: Vec<String> = col.iter().map(|&c| s["q"][c].to_string()).collect();
        let (code, out, err) = run_fulcrum([
            "kinematics".as_ref(),
            scene.as_os_str(),
            "--state".as_ref(),
            q.join(",").as_ref(),
            "--json".as_ref(),
        ]);
        assert_eq!(code, 0, "{err}");
        let v = json(&out);
        let tools = v["tools"].as_array().unwrap();
        let expected = s["tools"].as_array().unwrap();
        assert_eq!(tools.len(), expected.len(), "{v:#}");
        for rt in expected {
            let (name, moving) = robot_of(rt["frame"].as_str().unwrap());
            let t = tools
                .iter()
                .find(|t| t["name"] == name.as_str())
                .unwrap_or_else(|| panic!("no tool `{name}` in {tools:?}"));
            assert_eq!(t["frame"], format!("{name}.tool"));
            for i in 0..3 {
                worst[0] = worst[0].max((f(&t["position"][i]) - f(&rt["position"][i])).abs());
                for c in 0..3 {
                    let r = f(&rt["rotation"][3 * i + c]);
                    worst[1] = worst[1].max((f(&t["rotation"][i][c]) - r).abs());
                }
            }
            let jac = t["jacobian"].as_array().unwrap();
            assert_eq!(jac.len(), 6);
            for (r, row) in jac.iter().enumerate() {
                let row = row.as_array().unwrap();
                assert_eq!(row.len(), 15, "{name}: {row:?}");
                for (c, x) in row.iter().enumerate() {
                    let p = f(&rt["jacobian_rows"][r][col[c]]);
                    worst[2] = worst[2].max((f(x) - p).abs());
                }
            }
            // The shared torso joint moves this tool; the other arm's joints do not.
            let column = |c: usize| (0..6).map(|r| f(&jac[r][c]).powi(2)).sum::<f64>().sqrt();
            for (c, j) in joints.iter().enumerate() {
                let bare = j.rsplit('.').next().unwrap();
                if bare == "torso_joint" {
                    assert!(
                        column(c) > 0.1,
                        "{name}, state {k}: the torso's column is {:e}",
                        column(c)
                    );
                } else if !moving.iter().any(|m| m == bare) {
                    assert_eq!(column(c), 0.0, "{name}, state {k}: moved by {j}");
                }
            }
            assert!(moving.iter().any(|m| m == "torso_joint"), "{moving:?}");
        }
        assert!(
            worst.iter().all(|w| *w <= 1e-12),
            "dual_panda, state {k}: position {:e} m, rotation {:e}, Jacobian {:e} from pinocchio",
            worst[0],
            worst[1],
            worst[2]
        );
    }
    eprintln!(
        "dual_panda: worst |Δ| from pinocchio over both tools: position {:e} m, rotation {:e}, Jacobian {:e}",
        worst[0], worst[1], worst[2]
    );
}

/// tasks/dual_panda.toml for 4 s: the left tool on its circle, the right tool pushed into
/// it at 30 mm/s from 120 mm apart. Every tick solves, the shafts never come closer than
/// d_safe = 50 mm (measured: 50 mm + 3.9e-7 m at the closest, asserted at − 1e-8 m), and the
/// push gets there (at 2.39 s within 1 mm; 3.9e-7 m above d_safe at 4 s, asserted within 1 mm).
#[test]
fn the_dual_panda_push_stops_at_the_shafts_clearance() {
    let scene = repo_root().join("tasks/dual_panda.toml");
    let text = std::fs::read_to_string(&scene).unwrap();
    assert!(
        text.contains(r#"d_safe = "50 mm""#),
        "the scene's d_safe changed"
    );
    let d_safe = 0.05;
    let out = temp_dir("dual_panda");
    let summary = json(&run_scene(
        &scene,
        &out,
        &["--no-plots", "--duration", "4s"],
    ));
    assert_eq!(
        summary["status_counts"],
        serde_json::json!({"solved": 400}),
        "{summary:#}"
    );
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let distance = csv_column(&csv, "shafts.distance");
    // 400 ticks and the final state's row.
    assert_eq!(distance.len(), 401);
    assert!(
        distance[0] > 0.1,
        "the shafts start {:e} m apart",
        distance[0]
    );
    let low = distance.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(
        low >= d_safe - 1e-8,
        "the shafts came within {low:e} m of each other"
    );
    let end = *distance.last().unwrap();
    assert!(
        end - d_safe <= 1e-3,
        "the push stopped {:e} m short of d_safe",
        end - d_safe
    );
    // Meanwhile the left tool keeps to its circle (after its 20 mm approach).
    let error = csv_column(&csv, "circle.error");
    let worst = error[100..].iter().cloned().fold(0.0f64, f64::max);
    assert!(worst <= 1e-4, "the circle's error reached {worst:e} m");
}
