//! The Jacobians against central differences of the poses, for the tool and every frame
//! of the Panda and the UR5, at 20 random states within the limits.

mod common;

use common::{all_frames, eval, random_state, urdf_dir, worst_fd_error, Rng};
use fulcrum_robot_urdf::{TipOffset, UrdfChain};

const STATES: usize = 20;
const H: f64 = 1e-6;
const TOL: f64 = 1e-6;

fn check(chain: &UrdfChain, seed: u64, label: &str) {
    let mut rng = Rng::new(seed);
    let mut worst: f64 = 0.0;
    for _ in 0..STATES {
        let q = random_state(chain, &mut rng);
        worst = worst.max(worst_fd_error(chain, &q, H));
    }
    println!("{label}: worst relative FD error {worst:.3e} over {STATES} states");
    assert!(
        worst <= TOL,
        "{label}: worst relative FD error {worst:e} > {TOL:e}"
    );
}

/// The Panda hand's TCP as a tool offset, so the tool's Jacobian is not the tip's.
fn panda_tcp() -> TipOffset {
    TipOffset {
        translation: [0.0, 0.0, 0.1034],
        rpy: [0.0, 0.0, -std::f64::consts::FRAC_PI_4],
    }
}

#[test]
fn panda_jacobians_match_finite_differences() {
    let path = urdf_dir().join("panda.urdf");
    let chain = UrdfChain::load(&path, "panda_link0", "panda_link8", Some(panda_tcp())).unwrap();
    assert_eq!(chain.joints().len(), 7);
    assert_eq!(chain.frames().len(), 9);
    check(&chain, 0x5eed_0001, "panda");
}

#[test]
fn ur5_jacobians_match_finite_differences() {
    let path = urdf_dir().join("ur5_robot.urdf");
    let chain = UrdfChain::load(&path, "base_link", "tool0", None).unwrap();
    assert_eq!(chain.joints().len(), 6);
    check(&chain, 0x5eed_0002, "ur5");
}

/// Frames agree with the tool: the tip frame times the offset is the tool, the base frame
/// is the identity with a zero Jacobian, and every buffer element is written.
#[test]
fn frames_are_consistent_with_the_tool() {
    let path = urdf_dir().join("panda.urdf");
    let plain = UrdfChain::load(&path, "panda_link0", "panda_link8", None).unwrap();
    let chain = UrdfChain::load(&path, "panda_link0", "panda_link8", Some(panda_tcp())).unwrap();
    let names: Vec<String> = (0..=8).map(|i| format!("panda_link{i}")).collect();
    assert_eq!(chain.frames(), &names[..]);
    let q = [0.3, -0.4, 0.5, -1.6, 0.2, 1.9, -0.7];
    // Frames asked in scrambled order, one twice.
    let idx = [8, 0, 3, 8, 5, 1, 2, 4, 6, 7];
    let (tool, frames) = eval(&chain, &q, &idx);
    let (plain_tool, _) = eval(&plain, &q, &[]);
    assert_eq!(frames[0].pose, plain_tool.pose);
    assert_eq!(frames[0].jac, plain_tool.jac);
    assert_eq!(frames[3].pose, frames[0].pose);
    let id = [
        1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1.,
    ];
    assert_eq!(frames[1].pose, id);
    assert!(frames[1].jac.iter().all(|&x| x == 0.0));
    // Link k (k = 1..7) moves with joints 1..k only: its later columns are exactly 0.
    for (slot, &k) in idx.iter().enumerate() {
        for col in k.min(7)..7 {
            for row in 0..6 {
                assert_eq!(frames[slot].j(row, col), 0.0, "frame {k} column {col}");
            }
        }
    }
    // The tool is the tip times the offset: the offset's z is 0.1034 along the tip's z.
    let tip = &frames[0];
    for i in 0..3 {
        let expect = tip.position()[i] + 0.1034 * tip.r(i, 2);
        assert!((tool.position()[i] - expect).abs() < 1e-15);
    }
    assert!(tool.pose.iter().chain(&tool.jac).all(|x| x.is_finite()));
    assert_ne!(frames[0].jac, tool.jac);
}

/// Wrong buffer sizes do not panic: they give NaN where they are.
#[test]
fn wrong_sizes_give_nan_not_a_panic() {
    let path = urdf_dir().join("panda.urdf");
    let chain = UrdfChain::load(&path, "panda_link0", "panda_link8", None).unwrap();
    let mut pose = [0.0; 16];
    let mut jac = vec![0.0; 42];
    chain.evaluate(&[0.0; 6], &mut pose, &mut jac, &mut []);
    assert!(pose.iter().chain(&jac).all(|x| x.is_nan()));
    let (mut p1, mut j1) = ([0.0; 16], vec![0.0; 42]);
    let (mut p2, mut j2) = ([0.0; 16], vec![0.0; 41]);
    let mut req = [
        fulcrum_robot_urdf::FrameOut {
            index: 9,
            pose: &mut p1,
            jacobian: &mut j1,
        },
        fulcrum_robot_urdf::FrameOut {
            index: 3,
            pose: &mut p2,
            jacobian: &mut j2,
        },
    ];
    chain.evaluate(&[0.0; 7], &mut pose, &mut jac, &mut req);
    assert!(pose.iter().chain(&jac).all(|x| x.is_finite()));
    assert!(p1
        .iter()
        .chain(&j1)
        .chain(&p2)
        .chain(&j2)
        .all(|x| x.is_nan()));
}

#[test]
fn more_frames_than_the_stack_order_holds() {
    // 20 requests (over the 16 ordered on the stack) give the same as one at a time.
    let path = urdf_dir().join("panda.urdf");
    let chain = UrdfChain::load(&path, "panda_link0", "panda_link8", None).unwrap();
    let q = [0.1, 0.2, -0.3, -1.0, 0.5, 1.0, 0.4];
    let idx: Vec<usize> = (0..20).map(|i| (i * 7) % 9).collect();
    let (_, many) = eval(&chain, &q, &idx);
    for (slot, &k) in idx.iter().enumerate() {
        let (_, one) = eval(&chain, &q, &[k]);
        assert_eq!(many[slot].pose, one[0].pose);
        assert_eq!(many[slot].jac, one[0].jac);
    }
    let _ = all_frames(&chain);
}
