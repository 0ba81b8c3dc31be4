//! The `teleop` task's command frames and motion scaling (docs/teleop.md, "The teleop
//! task"): the driven frame's world twist tracks `[s_v R v; s_ω R ω]`, `R` the identity for
//! `world`, `R_world_frame` for `tool` and `R_world_camera` for `camera`. The recorded and
//! console scenes of the other tests all send world-frame commands at 1:1 scaling, so the
//! rotations and the scales were never exercised.
//!
//! Each case is one optimizer tick of the LARS + SLU (8 joints) away from its zero pose,
//! with teleop at level 0 and minimal motion at level 1, so that the twist asked for is
//! achieved exactly; the achieved twist is the gripper's world Jacobian times ṡ. Clarabel
//! holds level 0 as equalities (to rounding: measured ≤ 1.7·10⁻¹⁸ m/s and 3.7·10⁻¹⁴ rad/s);
//! the dense solver regularizes the singular level and stops within the priority band
//! (2·10⁻¹¹ m/s, 2·10⁻⁸ rad/s here), which would blur a test of the frames' rotations.

use fulcrum_core::{CommandFrame, InputState, OperatorCommand, OperatorInput, SolveStatus};
use fulcrum_tests::build_text;
use nalgebra::{Matrix3, Vector3};

/// The scene: a start where the LARS is turned (θ4 = 10°, θ5 = −15°, θ6 = 30°) and the SLU
/// bent (θL = 45°, δ = 20°), so that world, tool and camera frames all differ.
fn scene(scale_linear: f64, scale_angular: f64) -> String {
    format!(
        r#"
[[robot]]
name = "lars"
plugin = "lars"
start = {{ theta4 = "10 deg", theta5 = "-15 deg", theta6 = "30 deg" }}
[[robot]]
name = "slu"
plugin = "slu"
start = {{ theta_l = "45 deg", delta = "20 deg" }}
[optimizer]
solver = "clarabel"
[[task]]
name = "teleop"
plugin = "teleop"
parameters = {{ camera = "lars.tool", scale_linear = {scale_linear}, scale_angular = {scale_angular} }}
[[task]]
plugin = "min_motion"
level = 1
"#
    )
}

/// (achieved world twist [v; ω], R_world_gripper, R_world_camera) after one tick with
/// `command` in force.
fn one_tick(
    name: &str,
    text: &str,
    command: OperatorCommand,
) -> ([f64; 6], Matrix3<f64>, Matrix3<f64>) {
    let mut b = build_text(name, text).unwrap();
    let q = b.start.clone();
    b.controller.start(&q).unwrap();
    b.controller.set_operator(OperatorInput {
        state: InputState::Active,
        command,
        age: 0.0,
    });
    let mut sdot = nalgebra::DVector::zeros(q.len());
    let o = b.controller.tick(&q, 0.0, 0, &mut sdot).unwrap();
    assert_eq!(o.status, SolveStatus::Solved, "{name}: {}", o.detail);
    let chain = b.controller.chain();
    let g = chain.gripper_index();
    let twist = chain.jacobian(g) * &sdot;
    let camera = chain.frame_index("lars.tool").expect("frame lars.tool");
    (
        [0, 1, 2, 3, 4, 5].map(|i| twist[i]),
        *chain.pose(g).rotation.matrix(),
        *chain.pose(camera).rotation.matrix(),
    )
}

fn command(frame: CommandFrame, twist: [f64; 6]) -> OperatorCommand {
    OperatorCommand {
        twist,
        frame,
        clutch: false,
        deadman: true,
    }
}

/// The largest |achieved − wanted| over the linear (m/s) and the angular (rad/s) parts.
fn error(got: &[f64; 6], v: Vector3<f64>, w: Vector3<f64>) -> (f64, f64) {
    let lin = (0..3).map(|i| (got[i] - v[i]).abs()).fold(0.0, f64::max);
    let ang = (0..3)
        .map(|i| (got[i + 3] - w[i]).abs())
        .fold(0.0, f64::max);
    (lin, ang)
}

/// 1 mm/s and a few deg/s: rates the task reaches in one tick without any bound.
const TWIST: [f64; 6] = [1e-3, -2e-3, 0.5e-3, 0.02, -0.01, 0.03];
/// How close the achieved twist must be, m/s and rad/s: ten times the largest error
/// measured over the cases (1.7·10⁻¹⁸ m/s, 3.7·10⁻¹⁴ rad/s, printed). A command turned by
/// the wrong rotation, or not scaled, is off by 10⁻⁴ m/s and 10⁻³ rad/s or more.
const TOL_V: f64 = 2e-17;
const TOL_W: f64 = 4e-13;

#[test]
fn teleop_tracks_commands_in_the_world_tool_and_camera_frames() {
    let v = Vector3::new(TWIST[0], TWIST[1], TWIST[2]);
    let w = Vector3::new(TWIST[3], TWIST[4], TWIST[5]);
    let text = scene(1.0, 1.0);
    let (world, r_grip, r_cam) =
        one_tick("teleop_world", &text, command(CommandFrame::World, TWIST));
    let (tool, _, _) = one_tick("teleop_tool", &text, command(CommandFrame::Tool, TWIST));
    let (camera, _, _) = one_tick("teleop_camera", &text, command(CommandFrame::Camera, TWIST));
    // The three frames differ at this start: a test of R, not of the identity.
    assert!((r_grip - Matrix3::identity()).amax() > 0.1, "{r_grip}");
    assert!((r_cam - Matrix3::identity()).amax() > 0.1, "{r_cam}");
    assert!((r_cam - r_grip).amax() > 0.1, "{r_cam} vs {r_grip}");
    for (what, got, r) in [
        ("world", world, Matrix3::identity()),
        ("tool", tool, r_grip),
        ("camera", camera, r_cam),
    ] {
        let (lin, ang) = error(&got, r * v, r * w);
        println!("{what}: |Δv| {lin:e} m/s, |Δω| {ang:e} rad/s");
        assert!(
            lin <= TOL_V && ang <= TOL_W,
            "{what} frame: achieved {got:?}, off by {lin:e} m/s, {ang:e} rad/s"
        );
    }
    // And the frame matters: the tool-frame command is not the world one.
    let (lin, ang) = error(&tool, v, w);
    assert!(
        lin > 1e-4 && ang > 1e-3,
        "the tool-frame command moved as a world one"
    );
}

#[test]
fn teleop_scales_the_linear_and_angular_commands_apart() {
    // A master's motion scaling: the robot moves 0.2 of the hand's translation and 3 times
    // its rotation, in the command's frame (here the tool's: the scaling is applied after
    // the rotation into the world, which for a scalar is the same).
    let (sv, sw) = (0.2, 3.0);
    let v = Vector3::new(TWIST[0], TWIST[1], TWIST[2]);
    let w = Vector3::new(TWIST[3], TWIST[4], TWIST[5]);
    for frame in [CommandFrame::World, CommandFrame::Tool] {
        let (got, r_grip, _) = one_tick(
            &format!("teleop_scaled_{}", frame.name()),
            &scene(sv, sw),
            command(frame, TWIST),
        );
        let r = if frame == CommandFrame::Tool {
            r_grip
        } else {
            Matrix3::identity()
        };
        let (lin, ang) = error(&got, sv * (r * v), sw * (r * w));
        println!(
            "scaled, {}: |Δv| {lin:e} m/s, |Δω| {ang:e} rad/s",
            frame.name()
        );
        assert!(
            lin <= TOL_V && ang <= TOL_W,
            "{}: achieved {got:?}, off by {lin:e} m/s, {ang:e} rad/s",
            frame.name()
        );
        // Unscaled it would be 5 times faster along and 3 times slower about.
        let (lin, ang) = error(&got, r * v, r * w);
        assert!(
            lin > 1e-4 && ang > 1e-3,
            "{}: the scaling did nothing",
            frame.name()
        );
    }
}
