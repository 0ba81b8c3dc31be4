//! Kinematics of the robot plugins, loaded through the ABI as a user's scene would load
//! them, and of their generic composition.
//!
//! Tolerances: Jacobians are compared with central differences of the forward kinematics
//! with step h = 1e-6 (m or rad); the expected discrepancy is truncation O(h²)·|f'''| ≈
//! 1e-13 plus rounding ≈ eps·|p|/h ≈ 1e-10, so every entry must agree within 1e-8
//! (absolute, in m or rad per unit joint motion). Closed-form poses are checked to 1e-15 m.

use std::f64::consts::{FRAC_PI_2, PI};

use fulcrum_tests::{assemble_text, fd_actuator_jacobian, fd_jacobian, Rng};

const FD_STEP: f64 = 1e-6;
const FD_TOL: f64 = 1e-8;

const LARS: &str = r#"
[[robot]]
plugin = "lars"
parameters = { p_offset = ["0 mm", "0 mm", "-100 mm"] }
"#;

const SLU: &str = r#"
[[robot]]
plugin = "slu"
parameters = { length = "45 mm", pitch_radius = "10 mm", backbones = 3 }
"#;

const LARS_SLU: &str = r#"
[[robot]]
plugin = "lars"
parameters = { p_offset = ["0 mm", "0 mm", "-100 mm"] }
[[robot]]
plugin = "slu"
parameters = { length = "45 mm", pitch_radius = "10 mm", backbones = 3 }
"#;

/// A random state: LARS within its reference limits, SLU with θL ∈ [0, π], δ ∈ ±2π; one
/// state in four within 1e-6 rad of the straight configuration θL = π/2 (one in sixteen
/// exactly on it).
fn random_state(rng: &mut Rng, names: &[String]) -> Vec<f64> {
    let near_straight = rng.unit() < 0.25;
    let exact = rng.unit() < 0.25;
    names
        .iter()
        .map(|n| match n.rsplit('.').next().unwrap_or(n) {
            "d1" | "d2" | "d3" => rng.range(-0.25, 0.25),
            "theta4" | "theta5" => rng.range(-1.39, 1.39),
            "theta6" | "delta" => rng.range(-2.0 * PI, 2.0 * PI),
            "theta_l" if near_straight && exact => FRAC_PI_2,
            "theta_l" if near_straight => FRAC_PI_2 + rng.range(-1e-6, 1e-6),
            "theta_l" => rng.range(0.0, PI),
            other => panic!("unexpected joint {other}"),
        })
        .collect()
}

fn check_jacobians(name: &str, scene: &str, states: usize, seed: u64) {
    let mut a = assemble_text(name, scene).unwrap();
    // Every frame, the published ones too (they are evaluated only once asked for).
    a.chain.ask_all_frames();
    let names: Vec<String> = a.chain.joints().iter().map(|j| j.name.clone()).collect();
    let mut rng = Rng::new(seed);
    let mut worst = 0.0f64;
    let mut worst_act = 0.0f64;
    for _ in 0..states {
        let q = random_state(&mut rng, &names);
        for frame in 0..a.chain.frames().len() {
            let fd = fd_jacobian(&mut a.chain, &q, frame, FD_STEP);
            let j = a.chain.jacobian(frame).clone();
            for (c, col) in fd.iter().enumerate() {
                for (r, v) in col.iter().enumerate() {
                    let e = (j[(r, c)] - v).abs();
                    assert!(
                        e <= FD_TOL,
                        "{name}: frame {} J[{r},{c}] = {} vs FD {v} (|Δ| = {e:e}) at q = {q:?}",
                        a.chain.frames()[frame].name,
                        j[(r, c)]
                    );
                    worst = worst.max(e);
                }
            }
        }
        let fd = fd_actuator_jacobian(&mut a.chain, &q, FD_STEP);
        let ja = a.chain.actuator_jacobian().clone();
        for (c, col) in fd.iter().enumerate() {
            for (r, v) in col.iter().enumerate() {
                let e = (ja[(r, c)] - v).abs();
                assert!(
                    e <= FD_TOL,
                    "{name}: actuator J[{r},{c}] = {} vs FD {v} at {q:?}",
                    ja[(r, c)]
                );
                worst_act = worst_act.max(e);
            }
        }
    }
    println!("{name}: {states} states, worst |J − J_fd| = {worst:e}, actuators {worst_act:e}");
}

#[test]
fn lars_jacobian_matches_finite_differences() {
    check_jacobians("lars", LARS, 1000, 1);
}

#[test]
fn slu_jacobian_and_j_lpsi_match_finite_differences_also_near_straight() {
    check_jacobians("slu", SLU, 2000, 2);
}

#[test]
fn composite_jacobian_matches_finite_differences() {
    check_jacobians("lars_slu", LARS_SLU, 1000, 3);
}

#[test]
fn three_robot_chain_with_mounts_matches_finite_differences() {
    // A LARS carrying two SLU segments in series, the second mounted with an offset and
    // a twist: the composition is generic, names are qualified.
    let scene = r#"
[[robot]]
plugin = "lars"
[[robot]]
name = "slu1"
plugin = "slu"
[[robot]]
name = "slu2"
plugin = "slu"
parameters = { length = "30 mm", pitch_radius = "5 mm" }
mount = { translation = ["1 mm", "-2 mm", "5 mm"], rpy = ["10 deg", "-20 deg", "30 deg"] }
"#;
    let a = assemble_text("three", scene).unwrap();
    let names: Vec<&str> = a.chain.joints().iter().map(|j| j.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "d1",
            "d2",
            "d3",
            "theta4",
            "theta5",
            "theta6",
            "slu1.theta_l",
            "slu1.delta",
            "slu2.theta_l",
            "slu2.delta"
        ]
    );
    check_jacobians("three", scene, 300, 4);
}

#[test]
fn slu_closed_forms() {
    let mut a = assemble_text("slu_closed", SLU).unwrap();
    let l = 0.045;
    // Straight: [0, 0, L], identity rotation.
    a.chain.evaluate(&[FRAC_PI_2, 0.3]).unwrap();
    let p = a.chain.gripper_pose().translation.vector;
    assert!(
        p.x.abs() < 1e-15 && p.y.abs() < 1e-15 && (p.z - l).abs() < 1e-15,
        "{p:?}"
    );
    let r = a.chain.gripper_pose().rotation.matrix();
    assert!((r - nalgebra::Matrix3::identity()).abs().max() < 1e-15);
    // 90° bend in the x-z plane: [2L/π, 0, 2L/π].
    a.chain.evaluate(&[0.0, 0.0]).unwrap();
    let p = a.chain.gripper_pose().translation.vector;
    let e = 2.0 * l / PI;
    assert!(
        (p.x - e).abs() < 1e-15 && p.y.abs() < 1e-15 && (p.z - e).abs() < 1e-15,
        "{p:?}"
    );
    // The tip tangent (z_g) is then along +x.
    let z = a
        .chain
        .gripper_pose()
        .rotation
        .matrix()
        .column(2)
        .into_owned();
    assert!((z - nalgebra::Vector3::x()).norm() < 1e-15, "{z:?}");
}

#[test]
fn backbone_lengths_sum_to_3l_and_equal_integrated_arc_lengths() {
    use fulcrum_continuum::Segment;
    let seg = Segment {
        length: 0.045,
        pitch_radius: 0.010,
        backbones: 3,
    };
    let mut a = assemble_text("slu_backbones", SLU).unwrap();
    let mut rng = Rng::new(5);
    for _ in 0..50 {
        let q = [rng.range(0.0, PI), rng.range(-2.0 * PI, 2.0 * PI)];
        a.chain.evaluate(&q).unwrap();
        let li: Vec<f64> = a.chain.actuator_values().iter().copied().collect();
        let sum: f64 = li.iter().sum();
        assert!((sum - 3.0 * 0.045).abs() < 1e-15, "ΣL_i = {sum}");
        // Trace each secondary backbone: the point at pitch radius r, angle 2πi/k, in the
        // disk frame at arc length s, summed as a fine polyline (error ≈ L (κh)²/24 ≈ 1e-12 m).
        let n = 20_000;
        for (i, &l_i) in li.iter().enumerate() {
            let ang = seg.backbone_angle(i);
            let local = [
                seg.pitch_radius * ang.cos(),
                seg.pitch_radius * ang.sin(),
                0.0,
            ];
            let point = |s: f64| {
                let (c, rm) = seg.disk_at(s, q[0], q[1]);
                let off = fulcrum_plugin_api::geom::mul_vec(&rm, &local);
                fulcrum_plugin_api::geom::add(&c, &off)
            };
            let mut length = 0.0;
            let mut prev = point(0.0);
            for k in 1..=n {
                let p = point(seg.length * k as f64 / n as f64);
                length += fulcrum_plugin_api::geom::norm(&fulcrum_plugin_api::geom::sub(&p, &prev));
                prev = p;
            }
            assert!(
                (length - l_i).abs() < 1e-9,
                "backbone {i}: integrated {length} vs eq (3) {l_i} at {q:?}"
            );
        }
    }
}

#[test]
fn composite_pose_is_the_product_of_the_robots_transforms() {
    let mut lars = assemble_text("prod_lars", LARS).unwrap();
    let mut slu = assemble_text("prod_slu", SLU).unwrap();
    let mut both = assemble_text("prod_both", LARS_SLU).unwrap();
    let names: Vec<String> = both.chain.joints().iter().map(|j| j.name.clone()).collect();
    let mut rng = Rng::new(6);
    for _ in 0..200 {
        let q = random_state(&mut rng, &names);
        lars.chain.evaluate(&q[..6]).unwrap();
        slu.chain.evaluate(&q[6..]).unwrap();
        both.chain.evaluate(&q).unwrap();
        let product = lars.chain.gripper_pose() * slu.chain.gripper_pose();
        let g = both.chain.gripper_pose();
        assert!((product.translation.vector - g.translation.vector).norm() < 1e-15);
        assert!(
            (product.rotation.matrix() - g.rotation.matrix())
                .abs()
                .max()
                < 1e-15
        );
    }
}

#[test]
fn reference_start_pose_matches_eq_1_and_7_by_hand() {
    let mut a = assemble_text("ref", LARS_SLU).unwrap();
    let q = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, PI / 4.0, 0.0];
    a.chain.evaluate(&q).unwrap();
    // p = p_offset + R(x, π) L [(cos α − 1)/α, 0, sin α/α], α = −π/4.
    let (l, al) = (0.045, -PI / 4.0);
    let expect = [l * (al.cos() - 1.0) / al, 0.0, -0.1 - l * al.sin() / al];
    let p = a.chain.gripper_pose().translation.vector;
    for k in 0..3 {
        assert!((p[k] - expect[k]).abs() < 1e-15, "{p:?} vs {expect:?}");
    }
}

#[test]
fn rigid_tool_is_the_slu_frozen() {
    let rigid = r#"
[[robot]]
plugin = "lars"
[[robot]]
plugin = "rigid_tool"
parameters = { theta_l = "30 deg", delta = "20 deg" }
"#;
    let mut a = assemble_text("rigid", rigid).unwrap();
    let mut b = assemble_text("rigid_ref", LARS_SLU).unwrap();
    assert_eq!(a.chain.dof(), 6);
    let mut rng = Rng::new(7);
    for _ in 0..100 {
        let q: Vec<f64> = (0..6).map(|_| rng.range(-1.0, 1.0)).collect();
        let mut qs = q.clone();
        qs.extend([30f64.to_radians(), 20f64.to_radians()]);
        a.chain.evaluate(&q).unwrap();
        b.chain.evaluate(&qs).unwrap();
        let (pa, pb) = (a.chain.gripper_pose(), b.chain.gripper_pose());
        assert!((pa.translation.vector - pb.translation.vector).norm() < 1e-15);
        // And the rigid chain's Jacobian is the LARS columns of the SLU chain's.
        let (ja, jb) = (a.chain.gripper_jacobian(), b.chain.gripper_jacobian());
        for r in 0..6 {
            for c in 0..6 {
                assert!((ja[(r, c)] - jb[(r, c)]).abs() < 1e-15);
            }
        }
    }
    check_jacobians("rigid_fd", rigid, 300, 8);
}
