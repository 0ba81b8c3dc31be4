//! The vocabulary the Fulcrum engine and its plugins share: how a coordinate moves
//! ([`Motion`]), a joint or actuator with its limits ([`Coord`]), what a task declares
//! ([`TaskShape`]) and a backend ([`BackendShape`], [`Space`], [`CommandMode`]), the plugin
//! kinds ([`PluginKind`]), parameter types ([`ParamType`]), physical dimensions
//! ([`Dimension`]), and the operator's commands ([`OperatorCommand`], [`OperatorInput`]).
//!
//! Each type is defined once, here. `fulcrum-core` (the engine) and `fulcrum-plugin-api`
//! (what a plugin builds against) both re-export it, so a value a plugin returns is the
//! value the engine uses, with no conversion in between. The enums that cross the C ABI
//! carry their `u32` code as the discriminant; [`TryFrom<u32>`] is the one place a code
//! from the other side of the boundary becomes a value, and an unknown code is a
//! [`CodeError`] (a newer plugin's code must be a reportable error, not undefined
//! behaviour). [`file`] reads a user's files (a scene, a recording, a URDF) only as regular
//! files of a bounded size. [`jacobian_check`] holds Jacobians against finite differences,
//! for the chain and for one robot alike. The crate has no dependencies.

mod dimension;
pub mod file;
pub mod jacobian_check;

pub use dimension::Dimension;

/// A `u32` from the other side of the ABI that names no value of the enum it was read as.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CodeError {
    /// What the code was meant to be (`"motion"`, `"plugin kind"`, ...).
    pub what: &'static str,
    /// The code received.
    pub code: u32,
}

impl core::fmt::Display for CodeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "unknown {} code {}", self.what, self.code)
    }
}

impl std::error::Error for CodeError {}

/// Defines an ABI enum: variants with their codes, `code()`, `name()` and `TryFrom<u32>`.
macro_rules! abi_enum {
    (
        $(#[$m:meta])*
        $name:ident, $what:literal {
            $($(#[$vm:meta])* $variant:ident = $code:literal, $text:literal;)+
        }
    ) => {
        $(#[$m])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
        #[repr(u32)]
        pub enum $name {
            $($(#[$vm])* $variant = $code,)+
        }

        impl $name {
            /// Every value, in code order.
            pub const ALL: &'static [$name] = &[$($name::$variant),+];
            /// The `u32` code this value has in the C ABI.
            pub const fn code(self) -> u32 {
                self as u32
            }
            /// The lower-case name used in messages and scenes.
            pub const fn name(self) -> &'static str {
                match self {
                    $($name::$variant => $text,)+
                }
            }
        }

        impl TryFrom<u32> for $name {
            type Error = CodeError;
            fn try_from(code: u32) -> Result<Self, CodeError> {
                match code {
                    $($code => Ok($name::$variant),)+
                    _ => Err(CodeError { what: $what, code }),
                }
            }
        }

        impl core::fmt::Display for $name {
            fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                f.write_str(self.name())
            }
        }
    };
}

abi_enum! {
    /// How a coordinate moves, which fixes its SI unit.
    Motion, "motion" {
        /// Translation or length: m.
        Linear = 1, "linear";
        /// Rotation or bending angle: rad.
        Angular = 2, "angular";
    }
}

impl Motion {
    /// SI unit of positions.
    pub const fn unit(self) -> &'static str {
        match self {
            Motion::Linear => "m",
            Motion::Angular => "rad",
        }
    }
    /// A position in SI and, beside it, in the unit scenes are written in (mm, deg),
    /// rounded to 1e-9 of it: `0.0813 rad (4.658146874 deg)`, `0.003 m (3 mm)`.
    pub fn show(self, v: f64) -> String {
        if !v.is_finite() {
            return format!("{v}");
        }
        let round = |x: f64| (x * 1e9).round() / 1e9;
        match self {
            Motion::Linear => format!("{v} m ({} mm)", round(v * 1e3)),
            Motion::Angular => format!("{v} rad ({} deg)", round(v.to_degrees())),
        }
    }
    /// SI unit of speeds.
    pub const fn speed_unit(self) -> &'static str {
        match self {
            Motion::Linear => "m/s",
            Motion::Angular => "rad/s",
        }
    }
    /// Dimension of positions.
    pub const fn dimension(self) -> Dimension {
        match self {
            Motion::Linear => Dimension::LENGTH,
            Motion::Angular => Dimension::ANGLE,
        }
    }
    /// Dimension of speeds.
    pub const fn speed_dimension(self) -> Dimension {
        match self {
            Motion::Linear => Dimension::LINEAR_SPEED,
            Motion::Angular => Dimension::ANGULAR_SPEED,
        }
    }
}

abi_enum! {
    /// The four things a plugin library can be.
    PluginKind, "plugin kind" {
        /// A robot: joints, forward kinematics, Jacobian, actuator map.
        Robot = 1, "robot";
        /// A task or constraint: objective, inequality and cone rows.
        Task = 2, "task";
        /// A hardware backend (simulated or real motors).
        Backend = 3, "backend";
        /// An operator input source: commands polled once per optimizer tick.
        Source = 4, "source";
    }
}

abi_enum! {
    /// Types of a declared plugin parameter.
    ParamType, "parameter type" {
        /// A number with a dimension (SI).
        Number = 1, "number";
        /// A whole number.
        Integer = 2, "integer";
        /// true / false.
        Bool = 3, "bool";
        /// A string, optionally one of a list of choices.
        Text = 4, "string";
        /// A list of numbers of one dimension, optionally of a fixed length.
        Vector = 5, "list of numbers";
        /// The name of a frame of the composed chain, resolved by the host to the frame's
        /// index before the plugin is created (tasks and backends only).
        Frame = 6, "frame";
        /// A file, written in the scene relative to the scene's folder; the host resolves
        /// it to an absolute path, checks it is a regular file of at most
        /// [`file::PARAM_FILE_LIMIT`] bytes, and passes the path as text (ABI 4).
        File = 7, "file";
        /// A list of frame names (a polyline through points of the chain: an SLU's
        /// backbone), each resolved to its index by the host and evaluated every tick, as
        /// a frame parameter is (ABI 4); the plugin reads the indices as a vector.
        Frames = 8, "list of frames";
    }
}

abi_enum! {
    /// Whether a backend's channels are the chain's joints or its actuators.
    Space, "backend space" {
        /// One channel per joint of the chain.
        Joint = 1, "joint";
        /// One channel per actuator coordinate.
        Actuator = 2, "actuator";
    }
}

abi_enum! {
    /// What a backend takes as commands.
    CommandMode, "command mode" {
        /// Position setpoints: the drive closes its own loop (smart servos).
        Position = 1, "position";
        /// Efforts / voltages: Fulcrum's software servo closes the loop.
        Effort = 2, "effort";
    }
}

/// A joint or actuator coordinate with its limits (SI; ±∞ when unlimited).
#[derive(Clone, Debug, PartialEq)]
pub struct Coord {
    /// Name, e.g. `theta_l`.
    pub name: String,
    /// Linear (m) or angular (rad).
    pub motion: Motion,
    /// Lower position limit.
    pub lower: f64,
    /// Upper position limit.
    pub upper: f64,
    /// Symmetric speed limit.
    pub max_speed: f64,
}

impl Coord {
    /// A coordinate without limits.
    pub fn new(name: impl Into<String>, motion: Motion) -> Self {
        Coord {
            name: name.into(),
            motion,
            lower: f64::NEG_INFINITY,
            upper: f64::INFINITY,
            max_speed: f64::INFINITY,
        }
    }
    /// With position limits.
    pub fn limits(mut self, lower: f64, upper: f64) -> Self {
        self.lower = lower;
        self.upper = upper;
        self
    }
    /// With a speed limit.
    pub fn max_speed(mut self, max_speed: f64) -> Self {
        self.max_speed = max_speed;
        self
    }
}

/// What a task contributes each tick; declared once at setup, fixed for the run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TaskShape {
    /// Rows of `A ṡ ≈ b`.
    pub objective_rows: usize,
    /// Rows of `G ṡ ≥ h`.
    pub inequality_rows: usize,
    /// Dimension of each second-order cone `C ṡ + d ∈ {(t, x): t ≥ ‖x‖}`.
    pub cone_dims: Vec<usize>,
    /// True when the task writes per-joint rate bounds.
    pub bounds: bool,
    /// Names of the scalar telemetry outputs it writes each tick (e.g. `drift`).
    pub outputs: Vec<String>,
}

impl TaskShape {
    /// `n` objective rows.
    pub fn objectives(n: usize) -> Self {
        TaskShape {
            objective_rows: n,
            ..TaskShape::default()
        }
    }
    /// `n` inequality rows.
    pub fn inequalities(n: usize) -> Self {
        TaskShape {
            inequality_rows: n,
            ..TaskShape::default()
        }
    }
    /// Per-joint rate bounds only.
    pub fn bounds() -> Self {
        TaskShape {
            bounds: true,
            ..TaskShape::default()
        }
    }
    /// With `n` inequality rows.
    pub fn with_inequalities(mut self, n: usize) -> Self {
        self.inequality_rows = n;
        self
    }
    /// With second-order cones of these dimensions.
    pub fn with_cones(mut self, dims: &[usize]) -> Self {
        self.cone_dims = dims.to_vec();
        self
    }
    /// With per-joint rate bounds.
    pub fn with_bounds(mut self) -> Self {
        self.bounds = true;
        self
    }
    /// With named telemetry outputs.
    pub fn with_outputs(mut self, names: &[&str]) -> Self {
        self.outputs = names.iter().map(|s| s.to_string()).collect();
        self
    }
}

/// A backend's channels and command mode (fixed after configuration).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BackendShape {
    /// Joint or actuator space.
    pub space: Space,
    /// Position or effort commands.
    pub command_mode: CommandMode,
    /// Number of channels.
    pub channels: usize,
    /// True when the channels drive real hardware: the run is then real time, never the
    /// virtual clock (which would command the motors faster than the scene says). False
    /// for simulations (simulated motors, the ideal backend), which may run in lockstep.
    pub hardware: bool,
}

abi_enum! {
    /// The frame an operator's twist is expressed in (its linear and angular parts both;
    /// v is the velocity of the driven frame's origin).
    CommandFrame, "command frame" {
        /// The world frame.
        World = 1, "world";
        /// The driven frame itself (the tool, or gripper): "forward" is along its own z.
        Tool = 2, "tool";
        /// The teleop task's `camera` frame: the operator's view.
        Camera = 3, "camera";
    }
}

abi_enum! {
    /// What the operator's input is at a tick, after the runtime's checks. Anything but
    /// `Active` commands zero motion: the teleop task holds, the other tasks go on.
    InputState, "input state" {
        /// A fresh, finite command with the clutch closed and the deadman held.
        Active = 1, "active";
        /// The clutch is open (pressed): the operator repositions the master, the robot
        /// holds.
        Clutched = 2, "clutched";
        /// The deadman is released: no one holds the master.
        Released = 3, "released";
        /// Nothing fresh for longer than the input's time-out (or nothing yet).
        Silent = 4, "silent";
        /// The last command had a NaN or infinite value: refused.
        Refused = 5, "refused";
    }
}

/// One command of the operator (a master, a keyboard, a console over the network): a
/// twist `[v; ω]` in SI (m/s, rad/s) in a named frame, with the clutch and deadman
/// buttons. Plain data, `Copy`: it crosses the loops in a latest-value cell.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OperatorCommand {
    /// `[vx, vy, vz, wx, wy, wz]`, m/s and rad/s, in `frame`.
    pub twist: [f64; 6],
    /// The frame of `twist`.
    pub frame: CommandFrame,
    /// Clutch open (pressed): zero motion.
    pub clutch: bool,
    /// Deadman held (the operator is there). A source without one sets it true.
    pub deadman: bool,
}

impl OperatorCommand {
    /// A command of `twist` in the world frame, clutch closed, deadman held.
    pub const fn world(twist: [f64; 6]) -> Self {
        OperatorCommand {
            twist,
            frame: CommandFrame::World,
            clutch: false,
            deadman: true,
        }
    }
}

/// Most tools one operator input drives (`[input] tools`): the scene refuses more, and
/// the runtime's fixed-size records hold that many streams.
pub const MAX_INPUT_TOOLS: usize = 4;

/// What a task sees of the operator at a tick: the state, and the command that is in
/// force (zero unless the state is `Active`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OperatorInput {
    /// After the runtime's checks.
    pub state: InputState,
    /// The command; its twist is zero unless `state` is `Active`.
    pub command: OperatorCommand,
    /// Seconds since the last fresh command (infinite before the first).
    pub age: f64,
}

impl OperatorInput {
    /// No operator: silent, zero twist.
    pub const fn silent() -> Self {
        OperatorInput {
            state: InputState::Silent,
            command: OperatorCommand::world([0.0; 6]),
            age: f64::INFINITY,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_code_round_trips_and_an_unknown_code_is_an_error() {
        for m in Motion::ALL {
            assert_eq!(Motion::try_from(m.code()), Ok(*m));
        }
        for k in PluginKind::ALL {
            assert_eq!(PluginKind::try_from(k.code()), Ok(*k));
        }
        for t in ParamType::ALL {
            assert_eq!(ParamType::try_from(t.code()), Ok(*t));
        }
        assert_eq!(
            Space::try_from(7),
            Err(CodeError {
                what: "backend space",
                code: 7
            })
        );
        assert_eq!(
            CommandMode::try_from(0).unwrap_err().to_string(),
            "unknown command mode code 0"
        );
        // The codes are the ABI's: fixed forever for a given ABI version.
        assert_eq!((Motion::Linear.code(), Motion::Angular.code()), (1, 2));
        assert_eq!(
            (
                PluginKind::Robot.code(),
                PluginKind::Task.code(),
                PluginKind::Backend.code()
            ),
            (1, 2, 3)
        );
        assert_eq!(ParamType::Frame.code(), 6);
    }
}
