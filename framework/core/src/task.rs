//! What the core needs from a task or constraint (whatever provides it: a plugin through
//! the host, or Rust code in a test), and the host-owned buffers it reads and writes
//! each tick.

use nalgebra::DMatrix;

use crate::chain::Chain;
use crate::model::ModelError;
use fulcrum_types::TaskShape;

/// The chain's state at one tick, in flat host-owned buffers (the layout of the ABI's
/// `TickInputRaw`): poses column-major 4×4 per frame, Jacobians 6 × dof column-major
/// per frame.
#[derive(Clone, Debug)]
pub struct TickData {
    /// Time since start, s.
    pub t: f64,
    /// Optimizer period, s.
    pub dt: f64,
    /// Tick counter.
    pub tick: u64,
    /// State.
    pub q: Vec<f64>,
    /// Number of frames.
    pub n_frames: usize,
    /// `16 · n_frames`.
    pub poses: Vec<f64>,
    /// `6 · dof · n_frames`.
    pub jacobians: Vec<f64>,
    /// Actuator values.
    pub actuators: Vec<f64>,
    /// n_actuators × dof.
    pub actuator_jacobian: DMatrix<f64>,
    /// The operator's input at this tick (silent in a scene without `[input]`).
    pub operator: fulcrum_types::OperatorInput,
}

impl TickData {
    /// Buffers sized for `chain`.
    pub fn new(chain: &Chain, dt: f64) -> Self {
        let (n, nf, na) = (chain.dof(), chain.frames().len(), chain.actuators().len());
        TickData {
            t: 0.0,
            dt,
            tick: 0,
            q: vec![0.0; n],
            n_frames: nf,
            // A published frame nobody asked for stays NaN here (see `Chain::ask_frame`).
            poses: (0..nf)
                .flat_map(|f| {
                    [if chain.frame_is_live(f) {
                        0.0
                    } else {
                        f64::NAN
                    }; 16]
                })
                .collect(),
            jacobians: (0..nf)
                .flat_map(|f| {
                    let v = if chain.frame_is_live(f) {
                        0.0
                    } else {
                        f64::NAN
                    };
                    std::iter::repeat_n(v, 6 * n)
                })
                .collect(),
            actuators: vec![0.0; na],
            actuator_jacobian: DMatrix::zeros(na, n),
            operator: fulcrum_types::OperatorInput::silent(),
        }
    }

    /// Copies an evaluated chain's state in (no allocation).
    pub fn fill(&mut self, chain: &Chain, q: &[f64], t: f64, tick: u64) {
        let n = chain.dof();
        self.t = t;
        self.tick = tick;
        self.q.copy_from_slice(q);
        for f in 0..self.n_frames {
            if !chain.frame_is_live(f) {
                continue;
            }
            let m = chain.pose(f).to_homogeneous();
            self.poses[16 * f..16 * f + 16].copy_from_slice(m.as_slice());
            self.jacobians[6 * n * f..6 * n * (f + 1)]
                .copy_from_slice(chain.jacobian(f).as_slice());
        }
        self.actuators
            .copy_from_slice(chain.actuator_values().as_slice());
        self.actuator_jacobian.copy_from(chain.actuator_jacobian());
    }
}

/// Where a task writes its rows (sized from its shape once).
#[derive(Clone, Debug)]
pub struct TaskRows {
    /// objective_rows × dof.
    pub a: DMatrix<f64>,
    /// objective_rows.
    pub b: Vec<f64>,
    /// objective_rows weights.
    pub w: Vec<f64>,
    /// inequality_rows × dof.
    pub g: DMatrix<f64>,
    /// inequality_rows.
    pub h: Vec<f64>,
    /// (Σ cone dims) × dof.
    pub c: DMatrix<f64>,
    /// Σ cone dims.
    pub d: Vec<f64>,
    /// Telemetry.
    pub outputs: Vec<f64>,
    /// Lower rate bounds (dof).
    pub lower: Vec<f64>,
    /// Upper rate bounds (dof).
    pub upper: Vec<f64>,
}

impl TaskRows {
    /// Zeroed buffers for `shape` and `dof` joints.
    pub fn new(shape: &TaskShape, dof: usize) -> Self {
        let k: usize = shape.cone_dims.iter().sum();
        TaskRows {
            a: DMatrix::zeros(shape.objective_rows, dof),
            b: vec![0.0; shape.objective_rows],
            w: vec![1.0; shape.objective_rows],
            g: DMatrix::zeros(shape.inequality_rows, dof),
            h: vec![0.0; shape.inequality_rows],
            c: DMatrix::zeros(k, dof),
            d: vec![0.0; k],
            outputs: vec![0.0; shape.outputs.len()],
            lower: vec![f64::NEG_INFINITY; dof],
            upper: vec![f64::INFINITY; dof],
        }
    }

    /// Resets every buffer before an update (rows zero, weights one, bounds open).
    pub fn clear(&mut self) {
        // Through the contiguous slices: `DMatrix::fill` walks element by element.
        self.a.as_mut_slice().fill(0.0);
        self.b.fill(0.0);
        self.w.fill(1.0);
        self.g.as_mut_slice().fill(0.0);
        self.h.fill(0.0);
        self.c.as_mut_slice().fill(0.0);
        self.d.fill(0.0);
        self.outputs.fill(0.0);
        self.lower.fill(f64::NEG_INFINITY);
        self.upper.fill(f64::INFINITY);
    }
}

/// A task or constraint as the core uses it.
pub trait TaskModel: Send {
    /// Its shape (fixed after creation).
    fn shape(&self) -> &TaskShape;
    /// Called once with the start state before the first update.
    fn start(&mut self, tick: &TickData) -> Result<(), ModelError>;
    /// Writes this tick's rows into `rows` (cleared by the caller).
    fn update(&mut self, tick: &TickData, rows: &mut TaskRows) -> Result<(), ModelError>;
    /// A live parameter change, `value` in the scene's syntax (a TOML value: `"2e-4 mm"`,
    /// `3`, `["1 mm/s", "0 mm/s", "0 mm/s"]`), validated by the scene's rules and applied
    /// whole or not at all. Returns the value as applied (SI); a refusal says why and
    /// changes nothing. By default a task takes no live changes.
    fn set_parameter(&mut self, parameter: &str, value: &str) -> Result<String, String> {
        let _ = value;
        Err(format!(
            "`{parameter}`: this task takes no live parameter changes"
        ))
    }
    /// The value of `parameter` in force, in the scene's syntax (SI): what a change is
    /// undone with. `None` for a task that takes no live changes or no such parameter.
    fn parameter_text(&self, parameter: &str) -> Option<String> {
        let _ = parameter;
        None
    }
    /// What [`TaskModel::set_parameter`] would answer, without changing anything: the
    /// check a scene's `[[change]]` schedule gets before the run (`fulcrum check`).
    fn check_parameter(&self, parameter: &str, value: &str) -> Result<String, String> {
        let _ = value;
        Err(format!(
            "`{parameter}`: this task takes no live parameter changes"
        ))
    }
}
