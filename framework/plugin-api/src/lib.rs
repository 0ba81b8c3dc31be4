//! The crate a Fulcrum plugin author depends on, and nothing else.
//!
//! Fulcrum loads robots, tasks/constraints and hardware backends at run time from dynamic
//! libraries. This crate defines the versioned C ABI they share with the host ([`abi`]),
//! the safe Rust traits a plugin implements ([`Robot`], [`Task`], [`Backend`], all on top
//! of [`Plugin`]), the views over host-owned buffers ([`MatMut`], [`MatRef`], [`Pose`]),
//! parameters ([`ParamField`], [`Frame`], [`Direction`], `#[derive(Choice)]`) and the one
//! export macro ([`export_plugin!`]). It knows nothing of the engine, the solver or the
//! scheduler: a plugin builds against this crate alone (which brings the shared value
//! types of `fulcrum-types` and the code generators of `fulcrum-macros`).
//!
//! Writing a plugin is a struct whose fields are its parameters under
//! `#[plugin(task)]` (or `robot`, `backend`) and the kind's trait:
//!
//! ```ignore
//! use fulcrum_plugin_api::prelude::*;
//!
//! /// Keeps a frame's origin at or above a height (world z).
//! #[plugin(task)]
//! pub struct Floor {
//!     /// The frame kept above the floor.
//!     frame: Frame,
//!     /// The floor's height, world frame.
//!     #[param(unit = "m", default = 0.0)]
//!     height: f64,
//! }
//! ```
//!
//! `fulcrum new task NAME` writes a complete crate; `plugins/examples/plane_fixture` is the
//! worked example of docs/writing-a-constraint-plugin.md.
//!
//! Every trampoline the macros generate runs the plugin's code under `catch_unwind`: a
//! panic becomes an error the host reports with the plugin's name and the call, and the
//! host stays up. (A plugin built with `panic = "abort"` cannot be protected this way.)

// The generated code names this crate by its path; this makes the path valid inside it.
extern crate self as fulcrum_plugin_api;

pub mod abi;
pub mod check;
pub mod geom;
mod params;
#[doc(hidden)]
pub mod trampolines;
mod view;

pub use abi::{ParamDecl, ABI_VERSION};
pub use fulcrum_macros::{plugin, Choice, ParamSet};
pub use fulcrum_types::{
    BackendShape, CodeError, CommandFrame, CommandMode, Coord, Dimension, InputState, Motion,
    OperatorCommand, OperatorInput, ParamType, PluginKind, Space, TaskShape,
};
pub use params::{Direction, Frame, ParamField, ParamSet, Params};
pub use view::{MatMut, MatRef, Pose};

#[doc(hidden)]
pub use trampolines as __private;

use abi::CoordDesc;

/// What a plugin file usually needs, in one `use fulcrum_plugin_api::prelude::*;`.
pub mod prelude {
    pub use crate::export_plugin;
    pub use crate::geom::{add, cross, dot, norm, scale, sub};
    pub use crate::{
        plugin, Backend, BackendShape, ChainView, Choice, CommandFrame, CommandMode, Coord,
        Dimension, Direction, Frame, FrameOutputs, InputState, MatMut, MatRef, Measurement, Motion,
        OperatorCommand, OperatorInput, ParamDecl, ParamSet, Params, Plugin, PluginError, Pose,
        Robot, RobotOutput, Source, Space, Task, TaskRows, TaskShape, TickView,
    };
}

/// An error a plugin reports to the host: a message, shown with the plugin's name and the
/// call that failed.
#[derive(Debug, Clone, PartialEq)]
pub struct PluginError {
    /// What went wrong, and what would be right.
    pub message: String,
}

impl PluginError {
    /// Makes an error from a message.
    pub fn new(message: impl Into<String>) -> Self {
        PluginError {
            message: message.into(),
        }
    }
}

impl core::fmt::Display for PluginError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for PluginError {}

/// What every plugin has: a name, a description, declared parameters and a constructor.
pub trait Plugin: Sized + Send + 'static {
    /// The name scenes use (`plugin = "slu"`). Unique among loaded plugins.
    const NAME: &'static str;
    /// One line on what it is.
    const DESCRIPTION: &'static str;
    /// Declared parameters; the host validates the scene's table against them.
    const PARAMS: &'static [ParamDecl];
    /// Creates an instance from validated parameters (SI units, defaults applied).
    fn create(params: &Params<'_>) -> Result<Self, PluginError>;
    /// Takes a live parameter change between two ticks (docs/teleop.md): `params` is the
    /// whole validated set with one value changed. On error nothing may have changed.
    /// `#[plugin]` writes it (every parameter re-read, `init` re-run, `#[state]` kept);
    /// by default a plugin takes no live changes.
    fn reconfigure(&mut self, params: &Params<'_>) -> Result<(), PluginError> {
        let _ = params;
        Err(PluginError::new(format!(
            "plugin `{}` takes no live parameter changes",
            Self::NAME
        )))
    }
}

/// A coordinate as the ABI carries it (the strings stay borrowed from `c`).
pub(crate) fn coord_raw(c: &Coord) -> CoordDesc {
    CoordDesc {
        name: abi::AbiStr::borrow(&c.name),
        motion: c.motion.code(),
        _reserved: 0,
        lower: c.lower,
        upper: c.upper,
        max_speed: c.max_speed,
    }
}

/// Where a robot writes one evaluation: all host-owned buffers. The Jacobians are zeroed
/// by the host before each call, so a robot writes only its non-zeros.
pub struct RobotOutput<'a> {
    /// `T_base_tool`, column-major 4×4; write it with [`RobotOutput::set_pose`].
    pub pose: &'a mut [f64],
    /// 6 × joints: twist `[v; ω]` of the tool frame relative to the base, in the base
    /// frame (v of the tool origin), per unit joint rate.
    pub jacobian: MatMut<'a>,
    /// Actuator coordinates at q.
    pub actuators: &'a mut [f64],
    /// actuators × joints.
    pub actuator_jacobian: MatMut<'a>,
    /// The published frames the host asks for at this evaluation (ABI 4): usually none.
    pub frames: FrameOutputs<'a>,
}

impl RobotOutput<'_> {
    /// Writes `T_base_tool`.
    pub fn set_pose(&mut self, pose: &Pose) {
        pose.write_column_major(self.pose);
    }
}

/// Where a robot writes the published frames asked for: for each, `T_base_frame` and its
/// 6 × joints Jacobian (same convention as the tool's). Only frames some task named at
/// setup are asked for, so a robot that publishes many pays for the few in use.
pub struct FrameOutputs<'a> {
    indices: &'a [usize],
    poses: &'a mut [f64],
    jacobians: &'a mut [f64],
    joints: usize,
}

impl<'a> FrameOutputs<'a> {
    /// Wraps host buffers: `poses` 16 per index, `jacobians` 6 × `joints` per index.
    pub fn new(
        indices: &'a [usize],
        poses: &'a mut [f64],
        jacobians: &'a mut [f64],
        joints: usize,
    ) -> Self {
        let mut n = indices.len().min(poses.len() / 16);
        if joints > 0 {
            n = n.min(jacobians.len() / (6 * joints));
        }
        FrameOutputs {
            indices: &indices[..n],
            poses,
            jacobians,
            joints,
        }
    }
    /// None asked for.
    pub fn none() -> FrameOutputs<'static> {
        FrameOutputs {
            indices: &[],
            poses: &mut [],
            jacobians: &mut [],
            joints: 0,
        }
    }
    /// How many frames are asked for.
    pub fn len(&self) -> usize {
        self.indices.len()
    }
    /// True when none is.
    pub fn is_empty(&self) -> bool {
        self.indices.is_empty()
    }
    /// The asked frames' indices (into [`Robot::frames`]), ascending.
    pub fn indices(&self) -> &[usize] {
        self.indices
    }
    /// All of it at once: the asked indices, the poses (16 per index) and the Jacobians
    /// (6 × joints per index, column-major), for a robot that fills them in one pass.
    pub fn buffers(&mut self) -> (&[usize], &mut [f64], &mut [f64]) {
        let n = self.indices.len();
        let nj = (6 * self.joints * n).min(self.jacobians.len());
        (
            self.indices,
            &mut self.poses[..16 * n],
            &mut self.jacobians[..nj],
        )
    }
    /// Buffers of the `k`-th asked frame: its pose (16, column-major `T_base_frame`) and
    /// its Jacobian (6 × joints, zeroed by the host).
    pub fn get_mut(&mut self, k: usize) -> (&mut [f64], MatMut<'_>) {
        let n = 6 * self.joints;
        let pose = &mut self.poses[16 * k..16 * k + 16];
        let jac = MatMut::from_slice(&mut self.jacobians[n * k..n * (k + 1)], 6, self.joints);
        (pose, jac)
    }
}

/// A robot: joints, forward kinematics, Jacobian and actuator map.
///
/// Robots are mounted in series by the host (each on the previous one's tool frame); a
/// robot describes only itself, in its own base frame.
pub trait Robot: Plugin {
    /// Joints in state order, with default limits.
    fn joints(&self) -> &[Coord];
    /// Actuator coordinates (identity map: the joints themselves).
    fn actuators(&self) -> &[Coord];
    /// Pose, Jacobian and actuator map at `q` (`q.len() == joints().len()`), and the
    /// published frames in `out.frames`.
    fn evaluate(&self, q: &[f64], out: &mut RobotOutput<'_>) -> Result<(), PluginError>;
    /// Frames it publishes besides its base and tool (ABI 4), named without the instance
    /// (`panda_link4`; the chain calls it `arm.panda_link4`). None by default.
    fn frames(&self) -> &[String] {
        &[]
    }
}

/// One joint or actuator of the composed chain, as a task sees it.
#[derive(Clone, Copy, Debug)]
pub struct CoordInfo<'a> {
    /// Name in the chain (unique).
    pub name: &'a str,
    /// Instance name of the robot it belongs to.
    pub robot: &'a str,
    /// Linear or angular.
    pub motion: Motion,
    /// Effective lower limit (scene overrides applied), SI.
    pub lower: f64,
    /// Effective upper limit, SI.
    pub upper: f64,
    /// Effective symmetric speed limit, SI.
    pub max_speed: f64,
}

/// The composed chain at setup.
pub struct ChainView<'a> {
    raw: &'a abi::ChainInfoRaw,
}

fn coord_info<'a>(c: &'a CoordDesc, robot: *const abi::AbiStr) -> CoordInfo<'a> {
    CoordInfo {
        // SAFETY: the host keeps the names alive for the call.
        name: unsafe { c.name.as_str() }.unwrap_or("?"),
        robot: if robot.is_null() {
            ""
        } else {
            // SAFETY: as above.
            unsafe { (*robot).as_str() }.unwrap_or("?")
        },
        // The host writes the codes from `Motion` itself; anything else is read as angular
        // only so that a view never fails (the host never sends it).
        motion: Motion::try_from(c.motion).unwrap_or(Motion::Angular),
        lower: c.lower,
        upper: c.upper,
        max_speed: c.max_speed,
    }
}

impl<'a> ChainView<'a> {
    /// Wraps the raw chain info.
    ///
    /// # Safety
    /// Every array in `raw` must be valid for `'a`.
    pub unsafe fn from_raw(raw: &'a abi::ChainInfoRaw) -> Self {
        ChainView { raw }
    }
    /// Number of state coordinates.
    pub fn dof(&self) -> usize {
        self.raw.dof
    }
    /// Optimizer period ΔT, s.
    pub fn dt(&self) -> f64 {
        self.raw.dt
    }
    /// Joint `i` of the augmented state.
    pub fn joint(&self, i: usize) -> CoordInfo<'a> {
        assert!(i < self.raw.dof, "joint {i} out of range");
        // SAFETY: `from_raw` contract.
        unsafe { coord_info(&*self.raw.joints.add(i), opt_add(self.raw.joint_robots, i)) }
    }
    /// Number of actuator coordinates.
    pub fn n_actuators(&self) -> usize {
        self.raw.n_actuators
    }
    /// Actuator `i`.
    pub fn actuator(&self, i: usize) -> CoordInfo<'a> {
        assert!(i < self.raw.n_actuators, "actuator {i} out of range");
        // SAFETY: `from_raw` contract.
        unsafe {
            coord_info(
                &*self.raw.actuators.add(i),
                opt_add(self.raw.actuator_robots, i),
            )
        }
    }
    /// Number of frames.
    pub fn n_frames(&self) -> usize {
        self.raw.n_frames
    }
    /// Name of frame `i`.
    pub fn frame_name(&self, i: usize) -> &'a str {
        assert!(i < self.raw.n_frames, "frame {i} out of range");
        // SAFETY: `from_raw` contract.
        unsafe { (*self.raw.frames.add(i)).name.as_str() }.unwrap_or("?")
    }
    /// Index of the frame called `name`.
    pub fn frame_index(&self, name: &str) -> Option<usize> {
        (0..self.n_frames()).find(|&i| self.frame_name(i) == name)
    }
    /// The scene's start state (SI), one value per joint (zeros if the host gave none).
    pub fn start(&self, i: usize) -> f64 {
        assert!(i < self.raw.dof, "joint {i} out of range");
        if self.raw.start.is_null() {
            0.0
        } else {
            // SAFETY: `from_raw` contract.
            unsafe { *self.raw.start.add(i) }
        }
    }
    /// Index of the frame called `name`, or an error listing the chain's frames: the
    /// lookup every task attached to a frame does in `setup`.
    pub fn require_frame(&self, name: &str) -> Result<usize, PluginError> {
        self.frame_index(name).ok_or_else(|| {
            PluginError::new(format!(
                "no frame `{name}` in the chain; frames are: {}",
                self.frame_names().join(", ")
            ))
        })
    }
    /// All frame names, for error messages.
    pub fn frame_names(&self) -> Vec<&'a str> {
        (0..self.n_frames()).map(|i| self.frame_name(i)).collect()
    }
}

/// `p + i`, or null when `p` is null.
///
/// # Safety
/// When non-null, `p` points to at least `i + 1` elements.
unsafe fn opt_add<T>(p: *const T, i: usize) -> *const T {
    if p.is_null() {
        p
    } else {
        p.add(i)
    }
}

/// The chain's state at one tick.
pub struct TickView<'a> {
    raw: &'a abi::TickInputRaw,
}

impl<'a> TickView<'a> {
    /// Wraps the raw tick input.
    ///
    /// # Safety
    /// Every array in `raw` must be valid for `'a`.
    pub unsafe fn from_raw(raw: &'a abi::TickInputRaw) -> Self {
        TickView { raw }
    }
    /// Time since start, s.
    pub fn t(&self) -> f64 {
        self.raw.t
    }
    /// Optimizer period ΔT, s.
    pub fn dt(&self) -> f64 {
        self.raw.dt
    }
    /// Tick counter.
    pub fn tick(&self) -> u64 {
        self.raw.tick
    }
    /// State values.
    pub fn q(&self) -> &'a [f64] {
        // SAFETY: `from_raw` contract.
        unsafe { slice_or_empty(self.raw.q, self.raw.dof) }
    }
    /// Number of state coordinates.
    pub fn dof(&self) -> usize {
        self.raw.dof
    }
    /// `T_world_frame` of a frame (a [`Frame`] parameter or an index).
    pub fn pose(&self, frame: impl Into<usize>) -> Pose {
        let i = frame.into();
        assert!(i < self.raw.n_frames, "frame {i} out of range");
        // SAFETY: `from_raw` contract.
        let m = unsafe { core::slice::from_raw_parts(self.raw.poses.add(16 * i), 16) };
        Pose::from_column_major(m)
    }
    /// Origin of a frame in the world frame, m.
    pub fn position(&self, frame: impl Into<usize>) -> [f64; 3] {
        self.pose(frame).translation
    }
    /// World-frame Jacobian (6 × dof, `[v; ω]`, v of the frame origin) of a frame; its
    /// columns' parts are [`MatRef::linear`] and [`MatRef::angular`].
    pub fn jacobian(&self, frame: impl Into<usize>) -> MatRef<'a> {
        let i = frame.into();
        assert!(i < self.raw.n_frames, "frame {i} out of range");
        let dof = self.raw.dof;
        // SAFETY: `from_raw` contract.
        let s = unsafe { slice_or_empty(self.raw.jacobians.add(6 * dof * i), 6 * dof) };
        MatRef::from_slice(s, 6, dof)
    }
    /// The operator's input at this tick: its state after the runtime's checks (silent
    /// in a scene without `[input]`) and the command in force (zero unless active).
    pub fn operator(&self) -> OperatorInput {
        self.raw.operator.to_input()
    }
    /// Actuator values.
    pub fn actuators(&self) -> &'a [f64] {
        // SAFETY: `from_raw` contract.
        unsafe { slice_or_empty(self.raw.actuators, self.raw.n_actuators) }
    }
    /// Actuator Jacobian (n_actuators × dof).
    pub fn actuator_jacobian(&self) -> MatRef<'a> {
        // SAFETY: `from_raw` contract.
        unsafe { MatRef::from_raw(self.raw.actuator_jacobian) }
    }
}

/// # Safety
/// `ptr` valid for `len` reads when `len > 0`.
unsafe fn slice_or_empty<'a>(ptr: *const f64, len: usize) -> &'a [f64] {
    if len == 0 {
        &[]
    } else {
        core::slice::from_raw_parts(ptr, len)
    }
}

/// Where a task writes its rows for one tick. Every row buffer is zeroed by the host
/// before the call, so a task writes only its non-zeros; the host multiplies objective
/// rows and targets by the row weights and the scene's task weight.
pub struct TaskRows<'a> {
    /// objective_rows × dof.
    pub a: MatMut<'a>,
    /// objective_rows targets.
    pub b: &'a mut [f64],
    /// objective_rows weights (residual multipliers).
    pub w: &'a mut [f64],
    /// inequality_rows × dof.
    pub g: MatMut<'a>,
    /// inequality_rows right-hand sides (`G ṡ ≥ h`).
    pub h: &'a mut [f64],
    /// (Σ cone_dims) × dof.
    pub c: MatMut<'a>,
    /// Σ cone_dims offsets (`C ṡ + d` in the cone).
    pub d: &'a mut [f64],
    /// Telemetry values, one per output name.
    pub outputs: &'a mut [f64],
    /// Lower rate bounds, one per joint, pre-filled with −∞ (tasks declaring `bounds`).
    pub lower: &'a mut [f64],
    /// Upper rate bounds, one per joint, pre-filled with +∞.
    pub upper: &'a mut [f64],
}

/// A task or constraint: contributes weighted objective rows, inequality rows and
/// second-order cones each tick. Priority level and a weight scale come from the scene.
pub trait Task: Plugin {
    /// Sees the chain once and declares the row counts and telemetry outputs (fixed for
    /// the run).
    fn setup(&mut self, chain: &ChainView<'_>) -> Result<TaskShape, PluginError>;
    /// Called once with the start state, before the first `update`.
    fn start(&mut self, _tick: &TickView<'_>) -> Result<(), PluginError> {
        Ok(())
    }
    /// Writes this tick's rows.
    fn update(&mut self, tick: &TickView<'_>, rows: &mut TaskRows<'_>) -> Result<(), PluginError>;
}

/// One reading of a backend.
pub struct Measurement<'a> {
    /// Positions, SI.
    pub position: &'a mut [f64],
    /// Velocities, SI.
    pub velocity: &'a mut [f64],
    /// Set when no fresh data arrived this cycle.
    pub stale: bool,
}

/// A hardware backend (simulated or real). `read` and `write` run in the real-time loop:
/// they must not block or allocate. `configure`, `activate`, `deactivate` may.
pub trait Backend: Plugin {
    /// Sees the chain; declares channels and command mode.
    fn configure(&mut self, chain: &ChainView<'_>) -> Result<BackendShape, PluginError>;
    /// Enables the drives.
    fn activate(&mut self) -> Result<(), PluginError>;
    /// Disables the drives.
    fn deactivate(&mut self) -> Result<(), PluginError>;
    /// Reads the measured state; an `Err` is a hardware fault.
    fn read(&mut self, t: f64, dt: f64, out: &mut Measurement<'_>) -> Result<(), PluginError>;
    /// Writes commands (positions or efforts per the command mode).
    fn write(&mut self, t: f64, dt: f64, command: &[f64]) -> Result<(), PluginError>;
}

/// An operator input source: where the commands of the person (or program) in the loop
/// come from, for a scene's `[input] source = "<name>"`. `poll` runs in the optimizer
/// loop once per tick and must not block: a source fed by its own thread hands its latest
/// command over through a latest-value cell and `poll` only reads it. The runtime checks
/// every command before a task sees it (NaN refused, silence past the time-out holds,
/// clutch and deadman hold); an `Err` is a failure of the source: a FAULT of the run.
pub trait Source: Plugin {
    /// The command that arrived since the last poll, at run time `t` (s), if any.
    fn poll(&mut self, t: f64) -> Result<Option<OperatorCommand>, PluginError>;
}

/// Exports a plugin type as this library's plugin: `export_plugin!(robot MyRobot)`,
/// `export_plugin!(task MyTask)`, `export_plugin!(backend MyBackend)` or
/// `export_plugin!(source MySource)`. `#[plugin]` calls
/// it for you; call it once, yourself, only for a hand-written `impl Plugin`.
#[macro_export]
macro_rules! export_plugin {
    (robot $t:ty) => {
        $crate::export_plugin!(@ $t, KIND_ROBOT, RobotVTable, robot_vtable);
    };
    (task $t:ty) => {
        $crate::export_plugin!(@ $t, KIND_TASK, TaskVTable, task_vtable);
    };
    (backend $t:ty) => {
        $crate::export_plugin!(@ $t, KIND_BACKEND, BackendVTable, backend_vtable);
    };
    (source $t:ty) => {
        $crate::export_plugin!(@ $t, KIND_SOURCE, SourceVTable, source_vtable);
    };
    (@ $t:ty, $kind:ident, $vt:ident, $make:ident) => {
        #[doc(hidden)]
        static __FULCRUM_VTABLE: $crate::abi::$vt = $crate::__private::$make::<$t>();
        #[doc(hidden)]
        #[allow(non_upper_case_globals)]
        #[no_mangle]
        pub static fulcrum_plugin_descriptor: $crate::abi::PluginDescriptor =
            $crate::__private::descriptor::<$t>(
                $crate::abi::$kind,
                env!("CARGO_PKG_VERSION"),
                &__FULCRUM_VTABLE as *const $crate::abi::$vt as *const ::core::ffi::c_void,
            );
    };
}
