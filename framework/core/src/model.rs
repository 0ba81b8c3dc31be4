//! What the core needs from a robot, independent of how it is provided (a dynamic
//! plugin through the host, or Rust code in a test).

use fulcrum_types::Coord;
use nalgebra::DMatrix;

/// One evaluation of a robot, in buffers allocated once.
#[derive(Clone, Debug)]
pub struct RobotEval {
    /// `T_base_tool`, column-major 4×4.
    pub pose: [f64; 16],
    /// 6 × dof: twist `[v; ω]` of the tool relative to the base, in the base frame.
    pub jacobian: DMatrix<f64>,
    /// Actuator values.
    pub actuators: Vec<f64>,
    /// n_act × dof.
    pub actuator_jacobian: DMatrix<f64>,
    /// Published frames asked for (indices into [`RobotModel::frames`], ascending).
    pub frame_indices: Vec<usize>,
    /// `16 ·` asked frames: `T_base_frame`, column-major.
    pub frame_poses: Vec<f64>,
    /// `6 · dof ·` asked frames: Jacobians as for the tool's, column-major blocks.
    pub frame_jacobians: Vec<f64>,
}

impl RobotEval {
    /// Zeroed buffers for a robot with `dof` joints and `n_act` actuators.
    pub fn new(dof: usize, n_act: usize) -> Self {
        let mut pose = [0.0; 16];
        for i in 0..4 {
            pose[5 * i] = 1.0;
        }
        RobotEval {
            pose,
            jacobian: DMatrix::zeros(6, dof),
            actuators: vec![0.0; n_act],
            actuator_jacobian: DMatrix::zeros(n_act, dof),
            frame_indices: Vec::new(),
            frame_poses: Vec::new(),
            frame_jacobians: Vec::new(),
        }
    }

    /// Asks for published frame `k` at every later evaluation (at setup: it allocates);
    /// returns its position among the asked frames.
    pub fn ask_frame(&mut self, k: usize) -> usize {
        if let Some(at) = self.frame_indices.iter().position(|&i| i == k) {
            return at;
        }
        self.frame_indices.push(k);
        self.frame_indices.sort_unstable();
        let n = self.frame_indices.len();
        self.frame_poses.resize(16 * n, 0.0);
        self.frame_jacobians
            .resize(6 * self.jacobian.ncols() * n, 0.0);
        self.frame_indices.iter().position(|&i| i == k).unwrap_or(0)
    }

    /// Position of published frame `k` among the asked frames.
    pub fn asked_position(&self, k: usize) -> Option<usize> {
        self.frame_indices.iter().position(|&i| i == k)
    }
}

/// A failure reported by a robot model.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelError {
    /// The call that failed (e.g. `evaluate`).
    pub call: &'static str,
    /// What the robot said.
    pub message: String,
    /// True when the robot panicked (it is then refused for the rest of the run).
    pub panicked: bool,
}

impl std::fmt::Display for ModelError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.panicked {
            write!(f, "panicked in `{}`: {}", self.call, self.message)
        } else {
            write!(f, "`{}` failed: {}", self.call, self.message)
        }
    }
}

impl std::error::Error for ModelError {}

/// A robot as the core uses it.
pub trait RobotModel: Send {
    /// Joints in state order with default limits.
    fn joints(&self) -> &[Coord];
    /// Actuator coordinates.
    fn actuators(&self) -> &[Coord];
    /// Pose, Jacobian and actuator map at `q`, into `out` (sized by [`RobotEval::new`]),
    /// and the published frames `out.frame_indices` asks for.
    fn evaluate(&mut self, q: &[f64], out: &mut RobotEval) -> Result<(), ModelError>;
    /// Frames it publishes besides its base and tool, named without the instance.
    fn frames(&self) -> &[String] {
        &[]
    }
}
