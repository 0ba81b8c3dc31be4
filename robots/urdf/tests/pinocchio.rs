//! Against pinocchio (tests/urdf/reference/*.json, made by tests/urdf/make_reference.py):
//! the tip's position, rotation and base-frame Jacobian at 25 states per robot, to 1e-12.

mod common;

use common::{eval, urdf_dir};
use fulcrum_robot_urdf::UrdfChain;
use serde_json::Value;

const TOL: f64 = 1e-12;

fn numbers(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(a) => a.iter().flat_map(numbers).collect(),
        Value::Number(n) => vec![n.as_f64().expect("a number")],
        other => panic!("expected numbers, found {other}"),
    }
}

fn compare(name: &str) -> [f64; 3] {
    let text = std::fs::read_to_string(urdf_dir().join(format!("reference/{name}.json")))
        .expect("reference file (run tests/urdf/make_reference.py)");
    let reference: Value = serde_json::from_str(&text).unwrap();
    let urdf = urdf_dir()
        .join("..")
        .join("..")
        .join(reference["urdf"].as_str().unwrap());
    let base = reference["base"].as_str().unwrap();
    let tip = reference["tip"].as_str().unwrap();
    let chain = UrdfChain::load(&urdf, base, tip, None).unwrap();
    let names: Vec<&str> = chain.joints().iter().map(|j| j.name.as_str()).collect();
    let ref_names: Vec<&str> = reference["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(names, ref_names);
    let n = names.len();
    let states = reference["states"].as_array().unwrap();
    assert_eq!(states.len(), 25);
    // Worst |difference| of position, rotation, Jacobian.
    let mut worst = [0.0f64; 3];
    for s in states {
        let q = numbers(&s["q"]);
        let (tool, _) = eval(&chain, &q, &[]);
        let p = numbers(&s["position"]);
        let r = numbers(&s["rotation"]);
        let rows = numbers(&s["jacobian_rows"]);
        assert_eq!((p.len(), r.len(), rows.len()), (3, 9, 6 * n));
        for i in 0..3 {
            worst[0] = worst[0].max((tool.position()[i] - p[i]).abs());
            for j in 0..3 {
                worst[1] = worst[1].max((tool.r(i, j) - r[3 * i + j]).abs());
            }
        }
        for row in 0..6 {
            for col in 0..n {
                worst[2] = worst[2].max((tool.j(row, col) - rows[n * row + col]).abs());
            }
        }
    }
    println!(
        "{name}: worst deviation from pinocchio: position {:.2e} m, rotation {:.2e}, \
         Jacobian {:.2e}",
        worst[0], worst[1], worst[2]
    );
    worst
}

#[test]
fn panda_matches_pinocchio() {
    let w = compare("panda");
    assert!(w.iter().all(|&e| e <= TOL), "{w:?}");
}

#[test]
fn ur5_matches_pinocchio() {
    let w = compare("ur5");
    assert!(w.iter().all(|&e| e <= TOL), "{w:?}");
}
