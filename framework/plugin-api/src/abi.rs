//! The C ABI between the Fulcrum host and its plugins: every type that crosses the
//! dynamic-library boundary is defined here, `#[repr(C)]`, and holds only plain data,
//! raw pointers into host-owned buffers and `extern "C"` function pointers.
//!
//! A plugin library exports exactly one symbol, [`DESCRIPTOR_SYMBOL`], a static
//! [`PluginDescriptor`]. Its first field is an [`AbiHeader`] whose layout never changes
//! between ABI versions, so the host can read the magic and the version before it
//! interprets anything else.
//!
//! Conventions for everything below:
//! - Matrices are column-major with an explicit column stride ([`MatMutRaw`]): element
//!   (r, c) is at `ptr[r + c * col_stride]`. The host owns every buffer; a plugin only
//!   writes into what it is handed, so no call allocates across the boundary.
//! - Poses are 4×4 homogeneous transforms, column-major, 16 `f64`.
//! - Twists are `[v; ω]` (linear velocity first, as in Kapoor et al. 2005); Jacobians
//!   have 6 rows in that order.
//! - Quantities are SI: m, rad, s (and kg, A, V for backends).
//! - Every call returns a [`Status`]; on failure the plugin wrote a UTF-8 message into the
//!   host's [`ErrorBuffer`].

use core::ffi::c_void;

/// First eight bytes of every descriptor.
pub const MAGIC: [u8; 8] = *b"FULCRUM\0";

/// The ABI version this crate speaks. The host refuses a plugin whose header says
/// otherwise. Bump on any change to a `#[repr(C)]` type or vtable in this module.
pub const ABI_VERSION: u32 = 4;

/// Name of the one symbol a plugin library exports (NUL-terminated for `dlsym`).
pub const DESCRIPTOR_SYMBOL: &[u8] = b"fulcrum_plugin_descriptor\0";

/// Opaque plugin instance, created by [`PluginDescriptor::create`].
pub type RawInstance = *mut c_void;

/// Result code of every ABI call.
pub type Status = i32;
/// The call succeeded.
pub const STATUS_OK: Status = 0;
/// The plugin reported an error (message in the error buffer).
pub const STATUS_ERROR: Status = 1;
/// The plugin panicked; the panic was caught in the trampoline (message in the buffer).
pub const STATUS_PANIC: Status = 2;

// The `u32` codes below are those of the enums of `fulcrum-types` (their discriminants),
// named here for the C side of the ABI. Fields carry plain `u32`, never a Rust enum: an
// unknown value from a newer plugin must be a reportable error (`TryFrom<u32>`), not
// undefined behaviour.

/// A robot plugin ([`PluginKind::Robot`]).
pub const KIND_ROBOT: u32 = PluginKind::Robot.code();
/// A task or constraint: contributes objective rows and/or inequality and cone rows.
pub const KIND_TASK: u32 = PluginKind::Task.code();
/// A hardware backend (simulated or real motors).
pub const KIND_BACKEND: u32 = PluginKind::Backend.code();
/// An operator input source (a scene's `[input] source`). Added in ABI 3 without a version
/// change: it adds a kind, and changes nothing a robot, task or backend sees.
pub const KIND_SOURCE: u32 = PluginKind::Source.code();

/// Fixed-layout start of every descriptor: never changes between ABI versions.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct AbiHeader {
    /// Always [`MAGIC`].
    pub magic: [u8; 8],
    /// The [`ABI_VERSION`] the plugin was built against.
    pub abi_version: u32,
    /// `size_of::<PluginDescriptor>()` as the plugin saw it; a second guard.
    pub descriptor_size: u32,
}

/// A borrowed UTF-8 string: pointer and length, no terminator.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct AbiStr {
    /// Start of the bytes (may dangle when `len == 0`).
    pub ptr: *const u8,
    /// Length in bytes.
    pub len: usize,
}

impl AbiStr {
    /// The empty string.
    pub const EMPTY: AbiStr = AbiStr {
        ptr: core::ptr::null(),
        len: 0,
    };

    /// Borrows a static string (usable in `const` context).
    pub const fn from_static(s: &'static str) -> Self {
        AbiStr {
            ptr: s.as_ptr(),
            len: s.len(),
        }
    }

    /// Borrows any string; the caller keeps it alive while the `AbiStr` is used.
    pub fn borrow(s: &str) -> Self {
        AbiStr {
            ptr: s.as_ptr(),
            len: s.len(),
        }
    }

    /// Reads the string back.
    ///
    /// # Safety
    /// `ptr..ptr+len` must be readable for `'a`.
    pub unsafe fn as_str<'a>(&self) -> Result<&'a str, core::str::Utf8Error> {
        if self.len == 0 || self.ptr.is_null() {
            return Ok("");
        }
        core::str::from_utf8(core::slice::from_raw_parts(self.ptr, self.len))
    }
}

/// Host-owned buffer the plugin writes an error message into.
#[repr(C)]
#[derive(Debug)]
pub struct ErrorBuffer {
    /// Start of `cap` writable bytes.
    pub ptr: *mut u8,
    /// Capacity in bytes.
    pub cap: usize,
    /// Bytes written (set by the plugin).
    pub len: usize,
}

/// A column-major mutable matrix view into a host-owned buffer.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct MatMutRaw {
    /// Element (0, 0).
    pub ptr: *mut f64,
    /// Number of rows.
    pub rows: usize,
    /// Number of columns.
    pub cols: usize,
    /// Distance between the starts of two columns, in elements (≥ rows).
    pub col_stride: usize,
}

/// A column-major read-only matrix view into a host-owned buffer.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct MatRefRaw {
    /// Element (0, 0).
    pub ptr: *const f64,
    /// Number of rows.
    pub rows: usize,
    /// Number of columns.
    pub cols: usize,
    /// Distance between the starts of two columns, in elements (≥ rows).
    pub col_stride: usize,
}

pub use fulcrum_types::Dimension;
use fulcrum_types::{CommandMode, Motion, ParamType, PluginKind, Space};

/// A number with a dimension (SI), passed in `ParamValue::number`.
pub const PARAM_NUMBER: u32 = ParamType::Number.code();
/// A whole number (passed as an exact `f64`).
pub const PARAM_INTEGER: u32 = ParamType::Integer.code();
/// true / false (passed as 1.0 / 0.0).
pub const PARAM_BOOL: u32 = ParamType::Bool.code();
/// A string, optionally restricted to a list of choices.
pub const PARAM_TEXT: u32 = ParamType::Text.code();
/// A list of numbers of one dimension, optionally of a fixed length.
pub const PARAM_VECTOR: u32 = ParamType::Vector.code();
/// A frame of the chain: the scene names it, the host checks the name against the
/// chain's frames and passes the frame's index in `number` and its name in `text`.
pub const PARAM_FRAME: u32 = ParamType::Frame.code();
/// A file, resolved by the host against the scene's folder and passed as its absolute
/// path (a text value).
pub const PARAM_FILE: u32 = ParamType::File.code();
/// A list of frames: their indices as the value's vector.
pub const PARAM_FRAMES: u32 = ParamType::Frames.code();

/// One declared parameter of a plugin. Built with the `const` constructors below so that a
/// plugin's parameter list is a `static` array.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct ParamDecl {
    /// Key in the scene's `parameters` table.
    pub name: AbiStr,
    /// One-line description.
    pub doc: AbiStr,
    /// One of `PARAM_*` ([`ParamType`] codes).
    pub ty: u32,
    /// Dimension of a number or of each vector element.
    pub dimension: Dimension,
    /// For a vector: required length (0 = any).
    pub len: u32,
    /// 1 when the scene must give a value (no default).
    pub required: u8,
    /// 1 when the lower bound is exclusive.
    pub lower_open: u8,
    /// 1 when the upper bound is exclusive.
    pub upper_open: u8,
    /// Padding, always 0.
    pub _reserved: u8,
    /// Lower bound in SI (−∞ for none), applied to numbers, integers and vector elements.
    pub lower: f64,
    /// Upper bound in SI (+∞ for none).
    pub upper: f64,
    /// Default of a number, integer or bool (1.0 / 0.0).
    pub default_number: f64,
    /// Default of a text parameter.
    pub default_text: AbiStr,
    /// Default of a vector parameter.
    pub default_vector: *const f64,
    /// Length of `default_vector`.
    pub default_vector_len: usize,
    /// For text: allowed values separated by `|` (empty = any).
    pub choices: AbiStr,
}

impl ParamDecl {
    const fn base(name: &'static str, ty: u32, dimension: Dimension, doc: &'static str) -> Self {
        ParamDecl {
            name: AbiStr::from_static(name),
            doc: AbiStr::from_static(doc),
            ty,
            dimension,
            len: 0,
            required: 0,
            lower_open: 0,
            upper_open: 0,
            _reserved: 0,
            lower: f64::NEG_INFINITY,
            upper: f64::INFINITY,
            default_number: 0.0,
            default_text: AbiStr::EMPTY,
            default_vector: core::ptr::null(),
            default_vector_len: 0,
            choices: AbiStr::EMPTY,
        }
    }
    /// The declaration of a field of type `ty`, unnamed and required: the start of what
    /// `#[plugin]` generates (`.named(..)`, `.unit(..)`, a default, bounds).
    pub const fn field(ty: ParamType) -> Self {
        let mut p = Self::base("", ty.code(), Dimension::NONE, "");
        p.required = 1;
        p
    }
    /// With its key and one-line description.
    pub const fn named(mut self, name: &'static str, doc: &'static str) -> Self {
        self.name = AbiStr::from_static(name);
        self.doc = AbiStr::from_static(doc);
        self
    }
    /// Numbers (or vector elements) of `dimension`.
    pub const fn unit(mut self, dimension: Dimension) -> Self {
        self.dimension = dimension;
        self
    }
    /// Default of a number or integer (SI); the scene may then leave it out.
    pub const fn default_number(mut self, x: f64) -> Self {
        self.default_number = x;
        self.required = 0;
        self
    }
    /// Default of a boolean.
    pub const fn default_bool(mut self, b: bool) -> Self {
        self.default_number = if b { 1.0 } else { 0.0 };
        self.required = 0;
        self
    }
    /// Default of a text, choice or frame parameter.
    pub const fn default_text(mut self, s: &'static str) -> Self {
        self.default_text = AbiStr::from_static(s);
        self.required = 0;
        self
    }
    /// Default of a vector (SI).
    pub const fn default_vector(mut self, v: &'static [f64]) -> Self {
        self.default_vector = v.as_ptr();
        self.default_vector_len = v.len();
        self.required = 0;
        self
    }
    /// A number of `dimension`, default in SI.
    pub const fn number(
        name: &'static str,
        dimension: Dimension,
        default: f64,
        doc: &'static str,
    ) -> Self {
        let mut p = Self::base(name, PARAM_NUMBER, dimension, doc);
        p.default_number = default;
        p
    }
    /// A whole number.
    pub const fn integer(name: &'static str, default: i64, doc: &'static str) -> Self {
        let mut p = Self::base(name, PARAM_INTEGER, Dimension::NONE, doc);
        p.default_number = default as f64;
        p
    }
    /// A boolean.
    pub const fn boolean(name: &'static str, default: bool, doc: &'static str) -> Self {
        let mut p = Self::base(name, PARAM_BOOL, Dimension::NONE, doc);
        p.default_number = if default { 1.0 } else { 0.0 };
        p
    }
    /// A string.
    pub const fn text(name: &'static str, default: &'static str, doc: &'static str) -> Self {
        let mut p = Self::base(name, PARAM_TEXT, Dimension::NONE, doc);
        p.default_text = AbiStr::from_static(default);
        p
    }
    /// A list of numbers of `dimension`, default in SI.
    pub const fn vector(
        name: &'static str,
        dimension: Dimension,
        default: &'static [f64],
        doc: &'static str,
    ) -> Self {
        let mut p = Self::base(name, PARAM_VECTOR, dimension, doc);
        p.default_vector = default.as_ptr();
        p.default_vector_len = default.len();
        p
    }
    /// No default: the scene must give it.
    pub const fn required(mut self) -> Self {
        self.required = 1;
        self
    }
    /// Value ≥ `lower` (SI).
    pub const fn min(mut self, lower: f64) -> Self {
        self.lower = lower;
        self.lower_open = 0;
        self
    }
    /// Value ≤ `upper` (SI).
    pub const fn max(mut self, upper: f64) -> Self {
        self.upper = upper;
        self.upper_open = 0;
        self
    }
    /// Value > `lower` (SI), exclusive.
    pub const fn above(mut self, lower: f64) -> Self {
        self.lower = lower;
        self.lower_open = 1;
        self
    }
    /// Value < `upper` (SI), exclusive.
    pub const fn below(mut self, upper: f64) -> Self {
        self.upper = upper;
        self.upper_open = 1;
        self
    }
    /// Value > 0.
    pub const fn positive(mut self) -> Self {
        self.lower = 0.0;
        self.lower_open = 1;
        self
    }
    /// A vector of exactly `len` elements.
    pub const fn len(mut self, len: u32) -> Self {
        self.len = len;
        self
    }
    /// Text restricted to `|`-separated choices, e.g. `"facets|cone"`.
    pub const fn choices(mut self, choices: &'static str) -> Self {
        self.choices = AbiStr::from_static(choices);
        self
    }
}

/// A validated parameter value handed from host to plugin, in declaration order, SI units,
/// defaults already applied.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct ParamValue {
    /// Number, integer (exact) or bool (1.0 / 0.0).
    pub number: f64,
    /// Text value.
    pub text: AbiStr,
    /// Vector elements.
    pub vector: *const f64,
    /// Number of vector elements.
    pub vector_len: usize,
}

/// What a plugin exports. The host reads `header` first and nothing else on a mismatch.
#[repr(C)]
pub struct PluginDescriptor {
    /// Magic and ABI version.
    pub header: AbiHeader,
    /// One of `KIND_*`.
    pub kind: u32,
    /// Padding, always 0.
    pub _reserved: u32,
    /// Plugin name, the one a scene uses (`plugin = "slu"`).
    pub name: AbiStr,
    /// The plugin's own version (its crate version).
    pub version: AbiStr,
    /// One-line description.
    pub description: AbiStr,
    /// Declared parameters.
    pub params: *const ParamDecl,
    /// Number of declared parameters.
    pub n_params: usize,
    /// Creates an instance from validated parameters (`n` = `n_params`).
    pub create: unsafe extern "C" fn(
        params: *const ParamValue,
        n: usize,
        out: *mut RawInstance,
        err: *mut ErrorBuffer,
    ) -> Status,
    /// Destroys an instance.
    pub destroy: unsafe extern "C" fn(instance: RawInstance, err: *mut ErrorBuffer) -> Status,
    /// Takes a live parameter change: the whole validated set (`n` = `n_params`) with one
    /// value changed; on error the instance is unchanged (ABI 3).
    pub reconfigure: unsafe extern "C" fn(
        instance: RawInstance,
        params: *const ParamValue,
        n: usize,
        err: *mut ErrorBuffer,
    ) -> Status,
    /// Kind-specific vtable: `*const RobotVTable`, `*const TaskVTable` or
    /// `*const BackendVTable` according to `kind`.
    pub vtable: *const c_void,
}

// SAFETY: the descriptor is immutable static data (pointers into the library's own
// read-only statics), so sharing it between threads is sound.
unsafe impl Sync for PluginDescriptor {}

// ---------------------------------------------------------------------------------------
// Robots
// ---------------------------------------------------------------------------------------

/// Translation or length: m ([`Motion::Linear`]).
pub const MOTION_LINEAR: u32 = Motion::Linear.code();
/// Rotation or bending angle: rad.
pub const MOTION_ANGULAR: u32 = Motion::Angular.code();

/// A joint (state coordinate) or an actuator coordinate of a robot.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct CoordDesc {
    /// Name, e.g. `theta_l`.
    pub name: AbiStr,
    /// `MOTION_LINEAR` (m) or `MOTION_ANGULAR` (rad).
    pub motion: u32,
    /// Padding, always 0.
    pub _reserved: u32,
    /// Default lower position limit (SI, −∞ for none).
    pub lower: f64,
    /// Default upper position limit (SI, +∞ for none).
    pub upper: f64,
    /// Default speed limit (SI, +∞ for none), symmetric.
    pub max_speed: f64,
}

/// Counts a robot reports once after creation.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct RobotShape {
    /// Number of joints (columns of its Jacobian).
    pub joints: usize,
    /// Number of actuator coordinates.
    pub actuators: usize,
    /// Number of frames it publishes besides its base and tool (ABI 4): links, points
    /// along a backbone, the ends of a shaft.
    pub frames: usize,
}

/// Where a robot writes one evaluation.
#[repr(C)]
#[derive(Debug)]
pub struct RobotEvalRaw {
    /// 16 elements: `T_base_tool`, column-major 4×4.
    pub pose: *mut f64,
    /// 6 × joints: twist `[v; ω]` of the tool frame relative to the base frame, expressed
    /// in the base frame, `v` being the velocity of the tool frame's origin.
    pub jacobian: MatMutRaw,
    /// `actuators` values of the actuator map at q.
    pub actuators: *mut f64,
    /// actuators × joints: derivative of the actuator map.
    pub actuator_jacobian: MatMutRaw,
    /// How many of its published frames the host asks for (ABI 4): those some task named
    /// at setup; 0 most of the time. A frame nobody asked for costs nothing.
    pub n_frames: usize,
    /// `n_frames` distinct indices into the robot's published frames, ascending.
    pub frame_indices: *const usize,
    /// `16 * n_frames`: `T_base_frame` of each asked frame, column-major 4×4.
    pub frame_poses: *mut f64,
    /// `6 * joints * n_frames`: per asked frame a 6 × joints column-major block (column
    /// stride 6), the twist `[v; ω]` of that frame relative to the base, in the base frame,
    /// `v` of its origin, as for `jacobian`. Columns of joints that do not move it are 0.
    pub frame_jacobians: *mut f64,
}

/// Calls of a robot plugin.
#[repr(C)]
pub struct RobotVTable {
    /// Reports the counts.
    pub shape: unsafe extern "C" fn(
        instance: RawInstance,
        out: *mut RobotShape,
        err: *mut ErrorBuffer,
    ) -> Status,
    /// Describes joint `index`. Strings stay valid while the instance lives.
    pub joint: unsafe extern "C" fn(
        instance: RawInstance,
        index: usize,
        out: *mut CoordDesc,
        err: *mut ErrorBuffer,
    ) -> Status,
    /// Describes actuator `index`.
    pub actuator: unsafe extern "C" fn(
        instance: RawInstance,
        index: usize,
        out: *mut CoordDesc,
        err: *mut ErrorBuffer,
    ) -> Status,
    /// Forward kinematics, Jacobian and actuator map at `q` (`n` = joints).
    pub evaluate: unsafe extern "C" fn(
        instance: RawInstance,
        q: *const f64,
        n: usize,
        out: *mut RobotEvalRaw,
        err: *mut ErrorBuffer,
    ) -> Status,
    /// Names published frame `index` (ABI 4), without the robot's instance name: the host
    /// calls it `NAME.FRAME`. The string stays valid while the instance lives.
    pub frame: unsafe extern "C" fn(
        instance: RawInstance,
        index: usize,
        out: *mut FrameDesc,
        err: *mut ErrorBuffer,
    ) -> Status,
}

// ---------------------------------------------------------------------------------------
// Tasks and constraints
// ---------------------------------------------------------------------------------------

/// A frame of the chain that tasks can attach to.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct FrameDesc {
    /// e.g. `world`, `lars.base`, `lars.tool`, `slu.tool`, `gripper`.
    pub name: AbiStr,
}

/// The composed chain as a task sees it at setup. All arrays are host-owned and valid for
/// the duration of the call only; a task copies what it needs.
#[repr(C)]
#[derive(Debug)]
pub struct ChainInfoRaw {
    /// Number of state coordinates (columns of every Jacobian).
    pub dof: usize,
    /// Optimizer period ΔT in s.
    pub dt: f64,
    /// `dof` joints with the scene's effective limits.
    pub joints: *const CoordDesc,
    /// Number of actuator coordinates of the whole chain.
    pub n_actuators: usize,
    /// `n_actuators` actuators with the scene's effective limits.
    pub actuators: *const CoordDesc,
    /// Number of frames.
    pub n_frames: usize,
    /// `n_frames` frames, in the order of [`TickInputRaw`]'s poses.
    pub frames: *const FrameDesc,
    /// `dof` entries: the instance name of the robot each joint belongs to.
    pub joint_robots: *const AbiStr,
    /// `n_actuators` entries: the robot each actuator belongs to.
    pub actuator_robots: *const AbiStr,
    /// `dof` entries: the scene's start state (SI). A simulated backend starts there.
    pub start: *const f64,
}

/// Most second-order cones a task may declare.
pub const MAX_CONES_PER_TASK: usize = 16;

/// Row counts a task declares at setup; fixed for the whole run.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct TaskShapeRaw {
    /// Rows of `A ṡ ≈ b`.
    pub objective_rows: usize,
    /// Rows of `G ṡ ≥ h`.
    pub inequality_rows: usize,
    /// Number of second-order cones.
    pub cones: usize,
    /// Dimension of each cone (first `cones` entries): `C ṡ + d` in
    /// `{(t, x) : t ≥ ‖x‖}`.
    pub cone_dims: [usize; MAX_CONES_PER_TASK],
    /// Number of named scalar outputs (telemetry) the task writes each tick.
    pub outputs: usize,
    /// 1 when the task writes rate bounds (`lower ≤ ṡ ≤ upper`, one pair per joint).
    pub bounds: u8,
}

impl Default for TaskShapeRaw {
    fn default() -> Self {
        TaskShapeRaw {
            objective_rows: 0,
            inequality_rows: 0,
            cones: 0,
            cone_dims: [0; MAX_CONES_PER_TASK],
            outputs: 0,
            bounds: 0,
        }
    }
}

/// The chain's state at one tick. Host-owned, read-only, valid for the call.
#[repr(C)]
#[derive(Debug)]
pub struct TickInputRaw {
    /// Time since the start of the run, s.
    pub t: f64,
    /// Optimizer period ΔT, s.
    pub dt: f64,
    /// Tick counter from 0.
    pub tick: u64,
    /// `dof` state values.
    pub q: *const f64,
    /// Number of state coordinates.
    pub dof: usize,
    /// Number of frames.
    pub n_frames: usize,
    /// `16 * n_frames`: `T_world_frame` of each frame, column-major.
    pub poses: *const f64,
    /// `6 * dof * n_frames`: for each frame a 6 × dof column-major block (column stride 6),
    /// the world-frame twist `[v; ω]` of that frame (v of its origin) per unit ṡ.
    pub jacobians: *const f64,
    /// `n_actuators` actuator values.
    pub actuators: *const f64,
    /// Number of actuator coordinates.
    pub n_actuators: usize,
    /// n_actuators × dof actuator Jacobian.
    pub actuator_jacobian: MatRefRaw,
    /// The operator's input at this tick (ABI 3).
    pub operator: OperatorRaw,
}

/// The operator's input as it crosses the ABI ([`fulcrum_types::OperatorInput`]).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OperatorRaw {
    /// [`fulcrum_types::InputState`] code.
    pub state: u32,
    /// [`fulcrum_types::CommandFrame`] code.
    pub frame: u32,
    /// `[vx, vy, vz, wx, wy, wz]` (m/s, rad/s) in `frame`; zero unless active.
    pub twist: [f64; 6],
    /// Clutch open (1) or closed (0).
    pub clutch: u8,
    /// Deadman held (1) or not (0).
    pub deadman: u8,
    /// Reserved, zero.
    pub _reserved: [u8; 6],
    /// Seconds since the last fresh command (infinite before the first).
    pub age: f64,
}

impl OperatorRaw {
    /// The raw form of `input`.
    pub fn from_input(input: &fulcrum_types::OperatorInput) -> Self {
        OperatorRaw {
            state: input.state.code(),
            frame: input.command.frame.code(),
            twist: input.command.twist,
            clutch: u8::from(input.command.clutch),
            deadman: u8::from(input.command.deadman),
            _reserved: [0; 6],
            age: input.age,
        }
    }
    /// Back to the value; an unknown code reads as a silent input (zero motion).
    pub fn to_input(&self) -> fulcrum_types::OperatorInput {
        match (
            fulcrum_types::InputState::try_from(self.state),
            fulcrum_types::CommandFrame::try_from(self.frame),
        ) {
            (Ok(state), Ok(frame)) => fulcrum_types::OperatorInput {
                state,
                command: fulcrum_types::OperatorCommand {
                    twist: self.twist,
                    frame,
                    clutch: self.clutch != 0,
                    deadman: self.deadman != 0,
                },
                age: self.age,
            },
            _ => fulcrum_types::OperatorInput::silent(),
        }
    }
}

/// Where a task writes its rows for one tick (all host-owned, sized from its shape).
#[repr(C)]
#[derive(Debug)]
pub struct TaskRowsRaw {
    /// objective_rows × dof.
    pub a: MatMutRaw,
    /// objective_rows.
    pub b: *mut f64,
    /// objective_rows: weight of each row (the residual is multiplied by it).
    pub w: *mut f64,
    /// inequality_rows × dof.
    pub g: MatMutRaw,
    /// inequality_rows.
    pub h: *mut f64,
    /// (Σ cone_dims) × dof.
    pub c: MatMutRaw,
    /// Σ cone_dims.
    pub d: *mut f64,
    /// `outputs` scalar telemetry values.
    pub outputs: *mut f64,
    /// `dof` lower rate bounds, pre-filled with −∞ (written only by tasks with `bounds`).
    pub lower: *mut f64,
    /// `dof` upper rate bounds, pre-filled with +∞.
    pub upper: *mut f64,
}

/// Calls of a task/constraint plugin.
#[repr(C)]
pub struct TaskVTable {
    /// Sees the chain once; declares its shape.
    pub setup: unsafe extern "C" fn(
        instance: RawInstance,
        chain: *const ChainInfoRaw,
        out: *mut TaskShapeRaw,
        err: *mut ErrorBuffer,
    ) -> Status,
    /// Name of output `index` (valid while the instance lives).
    pub output_name: unsafe extern "C" fn(
        instance: RawInstance,
        index: usize,
        out: *mut AbiStr,
        err: *mut ErrorBuffer,
    ) -> Status,
    /// Called once with the start state before the first update (latches references).
    pub start: unsafe extern "C" fn(
        instance: RawInstance,
        tick: *const TickInputRaw,
        err: *mut ErrorBuffer,
    ) -> Status,
    /// Fills this tick's rows.
    pub update: unsafe extern "C" fn(
        instance: RawInstance,
        tick: *const TickInputRaw,
        out: *mut TaskRowsRaw,
        err: *mut ErrorBuffer,
    ) -> Status,
}

// ---------------------------------------------------------------------------------------
// Hardware backends
// ---------------------------------------------------------------------------------------

/// A backend's channels are the chain's joints.
pub const SPACE_JOINT: u32 = Space::Joint.code();
/// A backend's channels are the chain's actuator coordinates.
pub const SPACE_ACTUATOR: u32 = Space::Actuator.code();

/// The backend takes position setpoints (smart drives that close their own loop).
pub const COMMAND_POSITION: u32 = CommandMode::Position.code();
/// The backend takes efforts / voltages (plain amplifiers; Fulcrum's servo closes the loop).
pub const COMMAND_EFFORT: u32 = CommandMode::Effort.code();

/// What a backend declares at configure.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct BackendShapeRaw {
    /// `SPACE_JOINT` or `SPACE_ACTUATOR`.
    pub space: u32,
    /// `COMMAND_POSITION` or `COMMAND_EFFORT`.
    pub command_mode: u32,
    /// Number of channels.
    pub channels: usize,
    /// 1 when the channels drive real hardware (the run is then real time), 0 for a
    /// simulation. Added in ABI version 2.
    pub hardware: u32,
    /// Padding, always 0.
    pub _reserved: u32,
}

/// Where a backend writes one reading.
#[repr(C)]
#[derive(Debug)]
pub struct MeasurementRaw {
    /// `channels` positions, SI.
    pub position: *mut f64,
    /// `channels` velocities, SI.
    pub velocity: *mut f64,
    /// Number of channels.
    pub channels: usize,
    /// Set to 1 when this cycle produced no fresh data (bus silent, timeout).
    pub stale: u8,
    /// Set to 1 when the hardware reports a fault (details in the error buffer).
    pub fault: u8,
}

/// Calls of an input source plugin. `poll` runs in the optimizer loop once per tick and
/// must not block.
#[repr(C)]
pub struct SourceVTable {
    /// The command that arrived since the last poll, at run time `t` (s): written to `out`
    /// (`state`, `age` unused) with `fresh` set to 1, or `fresh` left 0 for none.
    pub poll: unsafe extern "C" fn(
        instance: RawInstance,
        t: f64,
        out: *mut OperatorRaw,
        fresh: *mut u8,
        err: *mut ErrorBuffer,
    ) -> Status,
}

/// Calls of a backend plugin. `read` and `write` are the only calls in the real-time loop
/// and must not block or allocate; the others may.
#[repr(C)]
pub struct BackendVTable {
    /// Sees the chain; declares its channels and command mode.
    pub configure: unsafe extern "C" fn(
        instance: RawInstance,
        chain: *const ChainInfoRaw,
        out: *mut BackendShapeRaw,
        err: *mut ErrorBuffer,
    ) -> Status,
    /// Powers up / enables torque.
    pub activate: unsafe extern "C" fn(instance: RawInstance, err: *mut ErrorBuffer) -> Status,
    /// Disables torque.
    pub deactivate: unsafe extern "C" fn(instance: RawInstance, err: *mut ErrorBuffer) -> Status,
    /// Reads positions and velocities at time `t` after a period `dt`.
    pub read: unsafe extern "C" fn(
        instance: RawInstance,
        t: f64,
        dt: f64,
        out: *mut MeasurementRaw,
        err: *mut ErrorBuffer,
    ) -> Status,
    /// Writes `n` commands (positions or efforts, per the command mode).
    pub write: unsafe extern "C" fn(
        instance: RawInstance,
        t: f64,
        dt: f64,
        command: *const f64,
        n: usize,
        err: *mut ErrorBuffer,
    ) -> Status,
}
