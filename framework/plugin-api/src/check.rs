//! A robot plugin's Jacobians against finite differences of its own poses, in its base
//! frame, without the host: the tool and every frame it publishes, at the states given.
//! The test `fulcrum new robot` writes calls it; the algorithm (step, error) is
//! `fulcrum_types::jacobian_check`'s, the one `fulcrum kinematics --check` runs on a chain.

pub use fulcrum_types::jacobian_check::{random_states, FrameCheck, STEP};

use fulcrum_types::jacobian_check::{self as fd, Kinematics};

use crate::{FrameOutputs, MatMut, PluginError, Robot, RobotOutput};

struct Buffers<'r, R: Robot> {
    robot: &'r R,
    pose: [f64; 16],
    jacobian: Vec<f64>,
    actuators: Vec<f64>,
    actuator_jacobian: Vec<f64>,
    indices: Vec<usize>,
    frame_poses: Vec<f64>,
    frame_jacobians: Vec<f64>,
}

impl<R: Robot> Kinematics for Buffers<'_, R> {
    fn frames(&self) -> usize {
        1 + self.indices.len()
    }
    fn evaluate(&mut self, q: &[f64]) -> Result<(), String> {
        let (n, na) = (self.robot.joints().len(), self.robot.actuators().len());
        self.jacobian.fill(0.0);
        self.actuator_jacobian.fill(0.0);
        self.frame_jacobians.fill(0.0);
        self.frame_poses.fill(f64::NAN);
        let mut out = RobotOutput {
            pose: &mut self.pose,
            jacobian: MatMut::from_slice(&mut self.jacobian, 6, n),
            actuators: &mut self.actuators,
            actuator_jacobian: MatMut::from_slice(&mut self.actuator_jacobian, na, n),
            frames: FrameOutputs::new(
                &self.indices,
                &mut self.frame_poses,
                &mut self.frame_jacobians,
                n,
            ),
        };
        self.robot.evaluate(q, &mut out).map_err(|e| e.to_string())
    }
    fn pose(&self, f: usize) -> [f64; 16] {
        if f == 0 {
            return self.pose;
        }
        let mut m = [0.0; 16];
        m.copy_from_slice(&self.frame_poses[16 * (f - 1)..16 * f]);
        m
    }
    fn jacobian(&self, f: usize, r: usize, c: usize) -> f64 {
        let n = self.robot.joints().len();
        if f == 0 {
            self.jacobian[6 * c + r]
        } else {
            self.frame_jacobians[6 * n * (f - 1) + 6 * c + r]
        }
    }
}

/// The tool (`"tool"`) and each published frame, with its verdict, at `states`.
pub fn check_robot<R: Robot>(
    robot: &R,
    states: &[Vec<f64>],
) -> Result<Vec<(String, FrameCheck)>, PluginError> {
    let (n, na, nf) = (
        robot.joints().len(),
        robot.actuators().len(),
        robot.frames().len(),
    );
    let mut k = Buffers {
        robot,
        pose: [0.0; 16],
        jacobian: vec![0.0; 6 * n],
        actuators: vec![0.0; na],
        actuator_jacobian: vec![0.0; na * n],
        indices: (0..nf).collect(),
        frame_poses: vec![0.0; 16 * nf],
        frame_jacobians: vec![0.0; 6 * n * nf],
    };
    let checks = fd::check(&mut k, states).map_err(PluginError::new)?;
    let names = std::iter::once("tool".to_string()).chain(robot.frames().iter().cloned());
    Ok(names.zip(checks).collect())
}

/// The worst relative error over the tool and the published frames at the robot's
/// reference: the states `random_states(joints, count, seed)`.
pub fn worst_error<R: Robot>(robot: &R, count: usize, seed: u64) -> Result<f64, PluginError> {
    let states = random_states(robot.joints(), count.max(1), seed);
    let checks = check_robot(robot, &states)?;
    Ok(checks
        .iter()
        .map(|(_, c)| c.error)
        .fold(0.0f64, |m: f64, e| {
            if e.is_nan() || m.is_nan() {
                f64::NAN
            } else {
                m.max(e)
            }
        }))
}
