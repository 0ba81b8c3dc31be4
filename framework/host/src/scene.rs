//! Scene files (TOML): which robots make the chain, with their parameters, mounts, start
//! state and limit overrides. Parsing keeps every span so that each error can say
//! `file:line:col`, what was found and what was expected. Unknown keys are errors.
//!
//! This module reads structure only; plugin parameters are checked against each plugin's
//! declarations in [`crate::assemble`], once the plugins are loaded, with the same spans.
//!
//! ```toml
//! [scene]
//! name = "suture_slu"
//! plugin_path = ["../plugins-out"]      # optional, relative to this file
//!
//! [[robot]]
//! name = "lars"                         # instance name (default: the plugin name)
//! plugin = "lars"                       # a plugin name or a path to a library
//! parameters = { p_offset = ["0 mm", "0 mm", "-100 mm"] }
//! mount = { translation = ["0 m", "0 m", "0 m"], rpy = ["0 deg", "0 deg", "0 deg"] }
//! # mount = { on = "torso.tool", ... }   # on a frame of the world or of an earlier robot
//! start = { d1 = "0 mm" }               # missing joints start at 0
//! limits = { d1 = { lower = "-250 mm", upper = "250 mm", max_speed = "10 mm/s" } }
//! actuator_limits = { }                 # same shape, by actuator name
//! ```

use std::ops::Range;
use std::path::{Path, PathBuf};

use fulcrum_plugin_api::Dimension;
use toml::de::{DeTable, DeValue};
use toml::Spanned;

use crate::diag::Diagnostic;
use crate::solvers::{FALLBACK_NAMES, SOLVER_NAMES};
use crate::units;

/// A scene-file error: unreadable file, or a located diagnostic.
#[derive(Debug, Clone, PartialEq)]
pub enum SceneError {
    /// The file could not be read.
    Io {
        /// The path.
        path: PathBuf,
        /// What was wrong, after the path: `: is a FIFO ...`, or `:2:6: ...` for a place.
        message: String,
    },
    /// An error at a place in the file.
    At(Diagnostic),
}

impl std::fmt::Display for SceneError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SceneError::Io { path, message } => write!(f, "{}{message}", path.display()),
            SceneError::At(d) => d.fmt(f),
        }
    }
}

impl std::error::Error for SceneError {}

impl From<Diagnostic> for SceneError {
    fn from(d: Diagnostic) -> Self {
        SceneError::At(d)
    }
}

/// A TOML value kept with its span, owned (the document is dropped after parsing).
#[derive(Clone, Debug, PartialEq)]
pub struct Value {
    /// Byte span in the file.
    pub span: Range<usize>,
    /// The value.
    pub kind: ValueKind,
}

/// TOML value kinds.
#[derive(Clone, Debug, PartialEq)]
pub enum ValueKind {
    /// A string.
    Str(String),
    /// An integer.
    Integer(i64),
    /// A float.
    Float(f64),
    /// A boolean.
    Bool(bool),
    /// An array.
    Array(Vec<Value>),
    /// A table: (key, key span, value).
    Table(Vec<(String, Range<usize>, Value)>),
    /// A date-time (never valid in a scene).
    Datetime(String),
}

impl ValueKind {
    /// The TOML type name, for messages.
    pub fn type_name(&self) -> &'static str {
        match self {
            ValueKind::Str(_) => "a string",
            ValueKind::Integer(_) => "an integer",
            ValueKind::Float(_) => "a float",
            ValueKind::Bool(_) => "a boolean",
            ValueKind::Array(_) => "an array",
            ValueKind::Table(_) => "a table",
            ValueKind::Datetime(_) => "a date-time",
        }
    }
}

fn convert(v: &Spanned<DeValue<'_>>) -> Value {
    let span = v.span();
    let kind = match v.get_ref() {
        DeValue::String(s) => ValueKind::Str(s.to_string()),
        DeValue::Integer(i) => {
            let text = i.as_str().replace('_', "");
            match i64::from_str_radix(&text, i.radix()) {
                Ok(x) => ValueKind::Integer(x),
                Err(_) => ValueKind::Float(f64::NAN),
            }
        }
        DeValue::Float(x) => {
            ValueKind::Float(x.as_str().replace('_', "").parse().unwrap_or(f64::NAN))
        }
        DeValue::Boolean(b) => ValueKind::Bool(*b),
        DeValue::Datetime(d) => ValueKind::Datetime(d.to_string()),
        DeValue::Array(a) => ValueKind::Array(a.iter().map(convert).collect()),
        DeValue::Table(t) => ValueKind::Table(convert_table(t)),
    };
    Value { span, kind }
}

/// The top-level entries of a small TOML text (a live parameter change, `name = value`).
pub fn parse_entries(src: &Source) -> Result<Vec<(String, Range<usize>, Value)>, String> {
    let doc = DeTable::parse(&src.text).map_err(|e| e.to_string())?;
    Ok(convert_table(doc.get_ref()))
}

fn convert_table(t: &DeTable<'_>) -> Vec<(String, Range<usize>, Value)> {
    let mut out: Vec<(String, Range<usize>, Value)> = t
        .iter()
        .map(|(k, v)| (k.get_ref().to_string(), k.span(), convert(v)))
        .collect();
    // Document order makes "first error" mean the first in the file.
    out.sort_by_key(|(_, span, _)| span.start);
    out
}

/// Renders located errors for one source file.
#[derive(Clone, Debug)]
pub struct Source {
    /// The file.
    pub path: PathBuf,
    /// Its text.
    pub text: String,
}

impl Source {
    /// An error at `span`.
    pub fn error(
        &self,
        span: Range<usize>,
        message: impl Into<String>,
        help: Option<String>,
    ) -> Diagnostic {
        Diagnostic::new(&self.path, &self.text, span, message, help)
    }
}

/// Reads the keys of one table, remembering which were used so that the rest can be
/// reported as unknown.
pub struct TableReader<'a> {
    src: &'a Source,
    what: String,
    entries: &'a [(String, Range<usize>, Value)],
    allowed: Vec<&'static str>,
    /// The table's own span (a `[[task]]` header's, for an array of tables).
    span: Range<usize>,
}

impl<'a> TableReader<'a> {
    /// Reads `value` as a table named `what` (e.g. `[[robot]]`) with the given keys.
    pub fn new(
        src: &'a Source,
        what: impl Into<String>,
        value: &'a Value,
        allowed: &[&'static str],
    ) -> Result<Self, Diagnostic> {
        let what = what.into();
        match &value.kind {
            ValueKind::Table(entries) => {
                let r = TableReader {
                    src,
                    what,
                    entries,
                    allowed: allowed.to_vec(),
                    span: value.span.clone(),
                };
                r.check_unknown()?;
                Ok(r)
            }
            k => Err(src.error(
                value.span.clone(),
                format!("{what} must be a table, found {}", k.type_name()),
                Some("a table, e.g. `{ key = value }` or a `[section]`".into()),
            )),
        }
    }

    fn check_unknown(&self) -> Result<(), Diagnostic> {
        for (k, span, _) in self.entries {
            if !self.allowed.contains(&k.as_str()) {
                return Err(self.src.error(
                    span.clone(),
                    format!("unknown key `{k}` in {}", self.what),
                    Some(format!("one of: {}", self.allowed.join(", "))),
                ));
            }
        }
        Ok(())
    }

    /// The value of `key`, if present.
    pub fn get(&self, key: &str) -> Option<&'a Value> {
        self.entries
            .iter()
            .find(|(k, _, _)| k == key)
            .map(|(_, _, v)| v)
    }

    /// The span of the table's first key (for "missing key" errors), or of the table
    /// itself when it has none (an empty `[[task]]`: its header).
    pub fn anchor(&self) -> Range<usize> {
        self.entries
            .first()
            .map_or_else(|| self.span.clone(), |(_, s, _)| s.clone())
    }

    /// The name given in messages.
    pub fn what(&self) -> &str {
        &self.what
    }

    /// A required string.
    pub fn string(&self, key: &str) -> Result<(String, Range<usize>), Diagnostic> {
        match self.get(key) {
            Some(v) => expect_string(self.src, v, key).map(|s| (s, v.span.clone())),
            None => Err(self.src.error(
                self.anchor(),
                format!("{} has no `{key}`", self.what),
                Some(format!("`{key} = \"...\"`")),
            )),
        }
    }

    /// An optional string.
    pub fn opt_string(&self, key: &str) -> Result<Option<(String, Range<usize>)>, Diagnostic> {
        self.get(key)
            .map(|v| expect_string(self.src, v, key).map(|s| (s, v.span.clone())))
            .transpose()
    }
}

/// A string value or an error naming `key`.
pub fn expect_string(src: &Source, v: &Value, key: &str) -> Result<String, Diagnostic> {
    match &v.kind {
        ValueKind::Str(s) => Ok(s.clone()),
        k => Err(src.error(
            v.span.clone(),
            format!("`{key}` must be a string, found {}", k.type_name()),
            Some(format!("`{key} = \"...\"`")),
        )),
    }
}

/// Reads a quantity of `dim`: a plain number (SI) or a string with a unit.
pub fn quantity(src: &Source, v: &Value, key: &str, dim: Dimension) -> Result<f64, Diagnostic> {
    let help = || {
        Some(format!(
            "{}: a number in SI or a string with a unit, e.g. {}",
            units::describe_a(dim),
            units::example(dim)
        ))
    };
    let value = match &v.kind {
        ValueKind::Integer(i) => *i as f64,
        ValueKind::Float(x) => *x,
        ValueKind::Str(s) => {
            let q = units::parse_quantity(s)
                .map_err(|e| src.error(v.span.clone(), format!("`{key}`: {e}"), help()))?;
            if q.dimension != dim {
                let found = if q.dimension == Dimension::NONE {
                    format!("`{s}` has no unit")
                } else {
                    format!("`{s}` is {}", units::describe_a(q.dimension))
                };
                if !(q.dimension == Dimension::NONE && dim == Dimension::NONE) {
                    return Err(src.error(
                        v.span.clone(),
                        format!("{found}, but `{key}` is {}", units::describe_a(dim)),
                        help(),
                    ));
                }
            }
            q.value
        }
        k => {
            return Err(src.error(
                v.span.clone(),
                format!("`{key}` must be a quantity, found {}", k.type_name()),
                help(),
            ))
        }
    };
    if value.is_nan() {
        return Err(src.error(v.span.clone(), format!("`{key}` is not finite"), help()));
    }
    // ∞ (written, or a finite 1e308 that its unit's scale overflowed) is beyond any bound.
    physical(value, dim)
        .map_err(|(msg, help)| src.error(v.span.clone(), format!("`{key}` = {msg}"), Some(help)))?;
    Ok(value)
}

/// Checks `value` (SI) against the physical bound of its dimension
/// ([`Dimension::physical_limit`]); on refusal, what was found and what would be right.
pub fn physical(value: f64, dim: Dimension) -> Result<(), (String, String)> {
    let limit = dim.physical_limit();
    if value.abs() <= limit {
        return Ok(());
    }
    let unit = if dim == Dimension::NONE {
        String::new()
    } else {
        format!(" {}", units::si_unit(dim))
    };
    let what = units::describe(dim);
    Err((
        format!("{value:e}{unit} is beyond any physical {what}"),
        format!(
            "a value within ±{limit:e}{unit} (the bound of every {what}; a larger one is a \
             slip of units or a typo)"
        ),
    ))
}

/// Reads a list of quantities of `dim`, of length `len` if given.
pub fn quantity_list(
    src: &Source,
    v: &Value,
    key: &str,
    dim: Dimension,
    len: Option<usize>,
) -> Result<Vec<f64>, Diagnostic> {
    let ValueKind::Array(items) = &v.kind else {
        return Err(src.error(
            v.span.clone(),
            format!("`{key}` must be an array, found {}", v.kind.type_name()),
            Some(format!(
                "an array of {}s, e.g. [{0}, {0}, {0}]",
                units::example(dim)
            )),
        ));
    };
    if let Some(n) = len {
        if items.len() != n {
            return Err(src.error(
                v.span.clone(),
                format!("`{key}` has {} elements", items.len()),
                Some(format!("exactly {n} elements")),
            ));
        }
    }
    items.iter().map(|i| quantity(src, i, key, dim)).collect()
}

/// Where a robot's base sits on the previous robot's tool frame (or in the world).
#[derive(Clone, Debug, PartialEq)]
pub struct Mount {
    /// Translation, m.
    pub translation: [f64; 3],
    /// Roll, pitch, yaw about x, y, z, rad: `R = Rz(yaw) Ry(pitch) Rx(roll)`.
    pub rpy: [f64; 3],
    /// The frame it is mounted on (`on = "world"`, `on = "torso.tool"`) and its span;
    /// `None`: the previous robot's tool (the world for the first).
    pub on: Option<(String, Range<usize>)>,
}

/// A limit override for one coordinate.
#[derive(Clone, Debug, PartialEq)]
pub struct LimitOverride {
    /// Joint or actuator name.
    pub name: String,
    /// Span of the name (for errors).
    pub span: Range<usize>,
    /// Lower position limit (SI).
    pub lower: Option<f64>,
    /// Upper position limit (SI).
    pub upper: Option<f64>,
    /// Speed limit (SI).
    pub max_speed: Option<f64>,
    /// The raw table (values' spans for errors).
    pub value: Value,
}

/// One `[[robot]]` of the scene.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotSpec {
    /// Instance name and its span.
    pub name: (String, Range<usize>),
    /// Plugin name or path, and its span.
    pub plugin: (String, Range<usize>),
    /// Raw `parameters` entries (checked against the plugin's declarations later).
    pub parameters: Vec<(String, Range<usize>, Value)>,
    /// The span of the robot table (for "missing parameter" errors).
    pub span: Range<usize>,
    /// Mount transform.
    pub mount: Mount,
    /// Raw start entries: joint name, its span, value.
    pub start: Vec<(String, Range<usize>, Value)>,
    /// Joint limit overrides (values still raw: dimensions depend on the joint).
    pub limits: Vec<(String, Range<usize>, Value)>,
    /// Actuator limit overrides.
    pub actuator_limits: Vec<(String, Range<usize>, Value)>,
}

/// The `[optimizer]` section.
#[derive(Clone, Debug, PartialEq)]
pub struct OptimizerSpec {
    /// Optimizer period ΔT, s.
    pub dt: f64,
    /// Where `dt` is written (`0..0` when it is not).
    pub dt_span: Range<usize>,
    /// Run duration, s.
    pub duration: f64,
    /// Solver name (`clarabel`, `dense`, `auto`) and its span.
    pub solver: (String, Range<usize>),
    /// Relative tolerance to which lower priority levels hold higher levels' optima.
    pub priority_tolerance: f64,
    /// Scaled tolerance of the independent row check.
    pub check_tolerance: f64,
    /// The solver asked when the primary fails on a tick (`auto`: the other one of dense and
    /// clarabel; `none`: no fallback), and its span.
    pub fallback: (String, Range<usize>),
    /// Wall-time budget of one tick's solves, s, as the scene gives it. Without one: none
    /// on the virtual clock, [`DEFAULT_BUDGET_FRACTION`] · dt in real time (see
    /// [`OptimizerSpec::solve_budget`]).
    pub max_solve_time: Option<f64>,
    /// Iteration cap of the primary solver, when the scene sets one (else the solver's own:
    /// 1000 working-set changes for dense, 200 interior-point steps for clarabel). The
    /// fallback keeps its own cap: it is the net under the primary.
    pub max_iterations: Option<usize>,
    /// The bound on the first step after a live change for a linear joint without
    /// `max_speed`, m/s (`change_max_speed`; the runtime's default when not given).
    pub change_max_speed: Option<f64>,
    /// The same for an angular joint, rad/s (`change_max_angular_speed`).
    pub change_max_angular_speed: Option<f64>,
    /// What a tick does when a level below the first fails (`lower_level_failure`:
    /// `keep_above`, the default, or `hold`; [`fulcrum_core::LowerLevelFailure`]).
    pub lower_level_failure: fulcrum_core::LowerLevelFailure,
}

/// The default real-time solve budget as a fraction of the optimizer period: the rest of a
/// tick (kinematics, assembly, the row check) takes microseconds, and a tenth of the period
/// is left for the loop's own lateness.
pub const DEFAULT_BUDGET_FRACTION: f64 = 0.9;

/// The most optimizer ticks a run may have (2³², 497 days at 100 Hz): a duration that needs
/// more is refused where it is written, not discovered as an allocation failure.
pub const MAX_TICKS: f64 = 4_294_967_296.0;

/// The optimizer ticks of a run of `duration` s at `dt` s (a duration between two ticks
/// rounds to the nearer, as the runtime does); refused, with what would be right, when it
/// is no tick at all (a run of 0 ticks would say "completed" having done nothing) or more
/// than [`MAX_TICKS`].
pub fn run_ticks(duration: f64, dt: f64) -> Result<u64, (String, String)> {
    let ticks = (duration / dt).round();
    // Written so that NaN (a zero dt, an infinite duration) is refused too.
    if ticks.is_nan() || ticks < 1.0 {
        return Err((
            format!("{duration:e} s is shorter than one optimizer tick of {dt} s"),
            format!("at least {dt} s"),
        ));
    }
    if ticks > MAX_TICKS {
        return Err((
            format!("{duration:e} s is {ticks:e} ticks of {dt} s, more than a run may have ({MAX_TICKS:e})"),
            format!("at most {:e} s at this dt", MAX_TICKS * dt),
        ));
    }
    Ok(ticks as u64)
}

/// The most servo cycles per optimizer tick: a 100 Hz optimizer over a 100 kHz servo.
/// Beyond it a rate is a slip (`rate = "1e12 Hz"` would spin a run for ever).
pub const MAX_SERVO_CYCLES_PER_TICK: f64 = 1000.0;

/// Servo cycles per optimizer tick for a servo period `servo_dt` under an optimizer
/// period `dt`: a whole number from 1 to [`MAX_SERVO_CYCLES_PER_TICK`]; refused, with what
/// would be right, otherwise.
pub fn servo_ratio(servo_dt: f64, dt: f64) -> Result<u64, (String, String)> {
    let ratio = (dt / servo_dt).round();
    let hz = 1.0 / servo_dt;
    let right = format!(
        "a servo rate that is a whole multiple of the optimizer's {} Hz, from {} Hz to {} Hz",
        1.0 / dt,
        1.0 / dt,
        MAX_SERVO_CYCLES_PER_TICK / dt
    );
    if ratio.is_nan() || ratio < 1.0 || (ratio * servo_dt - dt).abs() > 1e-9 * dt.max(1e-9) {
        return Err((
            format!(
                "a servo at {hz} Hz (period {servo_dt} s) does not divide the optimizer period \
                 {dt} s into whole servo cycles"
            ),
            right,
        ));
    }
    if ratio > MAX_SERVO_CYCLES_PER_TICK {
        return Err((
            format!("a servo at {hz} Hz runs {ratio:e} cycles per optimizer tick of {dt} s"),
            right,
        ));
    }
    Ok(ratio as u64)
}

impl Default for OptimizerSpec {
    fn default() -> Self {
        OptimizerSpec {
            dt: 0.01,
            dt_span: 0..0,
            duration: 90.0,
            solver: ("auto".into(), 0..0),
            priority_tolerance: 1e-8,
            check_tolerance: 1e-6,
            fallback: ("auto".into(), 0..0),
            max_solve_time: None,
            max_iterations: None,
            change_max_speed: None,
            change_max_angular_speed: None,
            lower_level_failure: fulcrum_core::LowerLevelFailure::KeepAbove,
        }
    }
}

impl OptimizerSpec {
    /// The solve budget in force, s. A budget in wall time means something against the wall
    /// clock: in real time it defaults to [`DEFAULT_BUDGET_FRACTION`] of the period. On the
    /// virtual clock (lockstep simulation) there is none by default, so that a simulation
    /// gives the same result on a fast machine and a loaded one; a budget the scene states
    /// holds in every mode (that is how a test provokes it).
    pub fn solve_budget(&self, realtime: bool) -> f64 {
        match (self.max_solve_time, realtime) {
            (Some(b), _) => b,
            (None, true) => DEFAULT_BUDGET_FRACTION * self.dt,
            (None, false) => f64::INFINITY,
        }
    }
}

/// A `[backend]` table, or one of several `[[backend]]` tables (one per arm): the
/// hardware (or simulated hardware) the servo drives.
#[derive(Clone, Debug, PartialEq)]
pub struct BackendSpec {
    /// Instance name and its span.
    pub name: (String, Range<usize>),
    /// Plugin name or path, and its span.
    pub plugin: (String, Range<usize>),
    /// Raw `parameters` entries.
    pub parameters: Vec<(String, Range<usize>, Value)>,
    /// `robots = [...]`: the robots whose joints this backend drives, each with its span.
    pub robots: Vec<(String, Range<usize>)>,
    /// `joints = [...]`: further joints it drives, by their state names (`ROBOT.JOINT` in
    /// a scene of several robots).
    pub joints: Vec<(String, Range<usize>)>,
}

impl BackendSpec {
    /// Whether the table names the joints it drives (a single `[backend]` need not: it
    /// drives them all).
    pub fn selects(&self) -> bool {
        !self.robots.is_empty() || !self.joints.is_empty()
    }
}

/// Servo gains and supervisor limits for one joint type (SI).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointServoSpec {
    /// Proportional gain (effort per rad or per m).
    pub kp: f64,
    /// Integral gain (per rad·s or m·s).
    pub ki: f64,
    /// Derivative gain (effort·s per rad or per m).
    pub kd: f64,
    /// Velocity feed-forward (effort·s per rad or per m).
    pub kff: f64,
    /// |setpoint − measured| beyond which the supervisor raises FAULT.
    pub tracking_tolerance: f64,
    /// Largest change of a measurement in one servo cycle before FAULT.
    pub max_jump: f64,
}

/// The servo period over a backend when `[servo] rate` is not given, s (1 kHz).
pub const DEFAULT_SERVO_DT: f64 = 1e-3;

/// The `[servo]` table.
#[derive(Clone, Debug, PartialEq)]
pub struct ServoSpec {
    /// Servo period, s (`rate`), if the scene gives one. Otherwise 1 ms
    /// ([`DEFAULT_SERVO_DT`]) over a backend, and the optimizer period over the implicit
    /// ideal backend of a scene without `[backend]` (the kinematic simulation).
    pub dt: Option<f64>,
    /// Where `rate` is written (`0..0` when it is not).
    pub rate_span: Range<usize>,
    /// `setpoint` (default) or `measured`: what the optimizer plans from.
    pub plan_from: String,
    /// Effort saturation (V for voltage amplifiers).
    pub effort_limit: f64,
    /// Angular joints.
    pub angular: JointServoSpec,
    /// Linear joints.
    pub linear: JointServoSpec,
    /// Silent cycles after which the setpoint is held.
    pub silent_hold_cycles: u32,
    /// Silent time after which the backend is faulted, s.
    pub silent_timeout: f64,
    /// How long the same reading (every channel, bit for bit) may repeat while the
    /// setpoint moves before it counts as silence, s.
    pub frozen_timeout: f64,
    /// Servo overruns in a row (real time) that raise FAULT.
    pub overruns_to_fault: u32,
    /// Failed solves in a row that raise FAULT.
    pub qp_failures_to_fault: u32,
    /// Whether the scene has a `[servo]` table (over the ideal backend, its absence means
    /// the kinematic simulation's defaults: see `fulcrum_launch`).
    pub given: bool,
}

impl Default for ServoSpec {
    fn default() -> Self {
        ServoSpec {
            dt: None,
            rate_span: 0..0,
            plan_from: "setpoint".into(),
            effort_limit: 12.0,
            angular: JointServoSpec {
                kp: 0.0,
                ki: 0.0,
                kd: 0.0,
                kff: 0.0,
                tracking_tolerance: 2f64.to_radians(),
                max_jump: 5f64.to_radians(),
            },
            linear: JointServoSpec {
                kp: 0.0,
                ki: 0.0,
                kd: 0.0,
                kff: 0.0,
                tracking_tolerance: 2e-3,
                max_jump: 5e-3,
            },
            silent_hold_cycles: 3,
            silent_timeout: 0.02,
            frozen_timeout: 1.0,
            overruns_to_fault: 25,
            qp_failures_to_fault: 3,
            given: false,
        }
    }
}

/// The input sources built into Fulcrum that `[input] source` may name; any other name is
/// a source plugin (kind `source`), found like every plugin and given `parameters`.
/// `zenoh` is the console's `servo_cv` topic: it needs the Zenoh bridge (`fulcrum-zenoh`) and
/// its endpoints (`[zenoh]` or the command line).
pub const INPUT_SOURCES: &[&str] = &["recorded", "adversarial", "zenoh"];

/// The default silence time-out of an input source, s.
pub const DEFAULT_INPUT_TIMEOUT: f64 = 0.1;

/// The `[input]` table: where the operator's commands come from (docs/teleop.md).
#[derive(Clone, Debug, PartialEq)]
pub struct InputSpec {
    /// The source: one of [`INPUT_SOURCES`], or a source plugin's name or path; and its
    /// span.
    pub source: (String, Range<usize>),
    /// A source plugin's raw `parameters` entries (empty for a built-in source).
    pub parameters: Vec<(String, Range<usize>, Value)>,
    /// A recorded source's file (resolved against the scene's folder) and its span.
    pub file: Option<(PathBuf, Range<usize>)>,
    /// The frame of the commands when the source does not say.
    pub frame: fulcrum_core::CommandFrame,
    /// Nothing fresh for this long is silence (the teleop task holds), s.
    pub timeout: f64,
    /// The adversarial source's seed.
    pub seed: u64,
    /// The adversarial source's command rate, Hz.
    pub rate: f64,
    /// The adversarial source's nominal linear speed, m/s.
    pub speed: f64,
    /// The adversarial source's nominal angular speed, rad/s.
    pub angular_speed: f64,
    /// The adversarial source's burst factor on the nominal speeds.
    pub burst: f64,
    /// The largest linear speed a command may ask for, m/s (beyond it a command is
    /// refused and counted); by default the physical bound of a speed.
    pub max_speed: f64,
    /// The largest angular speed a command may ask for, rad/s.
    pub max_angular_speed: f64,
    /// `tools = ["left", "right"]`: the tools (robots that end a branch) this input
    /// drives, one stream each, in the order the source numbers them; empty: one stream
    /// that every task sees, as in a scene of one tool.
    pub tools: Vec<(String, Range<usize>)>,
    /// Where `tools` is written (`0..0` when it is not).
    pub tools_span: Range<usize>,
}

/// Most tools one `[input]` drives (the runtime's fixed-size records hold that many).
pub use fulcrum_types::MAX_INPUT_TOOLS;

/// One `[[change]]`: a live parameter change at a time of the run (a scripted operator;
/// docs/teleop.md). It is applied by the same path as a console's, so a bad one is
/// refused at run time, not at load.
#[derive(Clone, Debug, PartialEq)]
pub struct ChangeSpec {
    /// When, s.
    pub at: f64,
    /// Repeated every this long after `at`, s (`None`: once).
    pub every: Option<f64>,
    /// The task's instance name.
    pub task: String,
    /// The parameter.
    pub parameter: String,
    /// The value as written in the scene (TOML text).
    pub value: String,
    /// Whether the change is meant to be refused (`expect = "refused"`: a test of the
    /// refusal path, such as the soak's): `fulcrum check` then lets it through.
    pub expect_refused: bool,
    /// Where the task, the parameter and the value are written.
    pub spans: [Range<usize>; 3],
}

/// The `[zenoh]` table: the console bridge's endpoints (docs/teleop.md "A console over
/// Zenoh"). A scene with it runs under `fulcrum-zenoh`, in real time; its telemetry is
/// published under `fulcrum/<scene name>/`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ZenohSpec {
    /// Endpoints to listen on (`tcp/HOST:PORT`).
    pub listen: Vec<String>,
    /// Endpoints to connect to.
    pub connect: Vec<String>,
}

/// Checks a Zenoh endpoint's form: `tcp/HOST:PORT` (the bridge is built with Zenoh's TCP
/// transport only).
pub fn check_endpoint(e: &str) -> Result<(), String> {
    let addr = e.strip_prefix("tcp/").ok_or_else(|| {
        format!(
            "endpoint `{e}`: only `tcp/HOST:PORT` (the bridge has Zenoh's TCP transport only), \
             e.g. \"tcp/127.0.0.1:7447\""
        )
    })?;
    let (host, port) = addr
        .rsplit_once(':')
        .ok_or_else(|| format!("endpoint `{e}`: no port, e.g. \"tcp/127.0.0.1:7447\""))?;
    if host.is_empty() {
        return Err(format!(
            "endpoint `{e}`: no host, e.g. \"tcp/127.0.0.1:7447\""
        ));
    }
    port.parse::<u16>()
        .map_err(|_| format!("endpoint `{e}`: port `{port}` is not a number in 0-65535"))?;
    Ok(())
}

/// The `[runtime]` table: real-time scheduling requests.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RuntimeSpec {
    /// SCHED_FIFO priority of the optimizer thread.
    pub optimizer_priority: Option<i32>,
    /// SCHED_FIFO priority of the servo thread.
    pub servo_priority: Option<i32>,
    /// CPU of the optimizer thread.
    pub optimizer_cpu: Option<usize>,
    /// CPU of the servo thread.
    pub servo_cpu: Option<usize>,
}

/// One `[[task]]` of the scene.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskSpec {
    /// Instance name and its span.
    pub name: (String, Range<usize>),
    /// Plugin name or path, and its span.
    pub plugin: (String, Range<usize>),
    /// Priority level (0 highest).
    pub level: usize,
    /// Scale of the task's objective rows.
    pub weight: f64,
    /// Raw `parameters` entries.
    pub parameters: Vec<(String, Range<usize>, Value)>,
}

/// A parsed scene.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The file and its text.
    pub source: Source,
    /// Scene name.
    pub name: String,
    /// One-line description.
    pub description: String,
    /// Extra plugin folders (resolved against the scene's folder).
    pub plugin_path: Vec<PathBuf>,
    /// The chain, base first.
    pub robots: Vec<RobotSpec>,
    /// The optimizer settings (defaults when the section is absent).
    pub optimizer: OptimizerSpec,
    /// Tasks and constraints, in file order.
    pub tasks: Vec<TaskSpec>,
    /// The hardware backends, if the scene runs with a servo: one `[backend]`, or one
    /// `[[backend]]` per group of joints (the joints none names run over the ideal one).
    pub backends: Vec<BackendSpec>,
    /// Servo and supervisor settings.
    pub servo: ServoSpec,
    /// Real-time scheduling requests.
    pub runtime: RuntimeSpec,
    /// The operator's input, if the scene has one.
    pub input: Option<InputSpec>,
    /// Scheduled live parameter changes.
    pub changes: Vec<ChangeSpec>,
    /// The Zenoh console bridge, if the scene has one.
    pub zenoh: Option<ZenohSpec>,
    /// The document (for sections other modules read, e.g. tasks).
    pub root: Value,
}

/// Top-level keys a scene may have. Each later layer (tasks, runtime) reads its own
/// sections from [`Scene::root`]; they are listed here so unknown keys are still caught.
pub const TOP_LEVEL_KEYS: &[&str] = &[
    "scene",
    "robot",
    "optimizer",
    "task",
    "backend",
    "servo",
    "runtime",
    "input",
    "change",
    "zenoh",
];

fn table_entries(v: &Value) -> &[(String, Range<usize>, Value)] {
    match &v.kind {
        ValueKind::Table(e) => e,
        _ => &[],
    }
}

impl Scene {
    /// This scene with task `task`'s parameter `parameter` set to `value` (TOML, as a
    /// scene writes it: `"2e-4 mm"` with its quotes, `0.5`), as the new scene parsed from
    /// its edited text: the value replaces the one written, or joins the task's
    /// `parameters` (a table of its own when the task has none). The file is not written;
    /// the new scene's text is its source, so its log holds the scene as run. A sweep's
    /// variants are made so (Python's `fulcrum.sweep`).
    pub fn with_parameter(
        &self,
        task: &str,
        parameter: &str,
        value: &str,
    ) -> Result<Scene, String> {
        let t = self
            .tasks
            .iter()
            .find(|t| t.name.0 == task)
            .ok_or_else(|| {
                let names: Vec<&str> = self.tasks.iter().map(|t| t.name.0.as_str()).collect();
                format!("no task `{task}`; tasks: {}", names.join(", "))
            })?;
        self.with_entry(&t.name.1, &t.parameters, parameter, value)
            .map_err(|e| format!("{task}.{parameter} = {value}: {e}"))
    }

    /// [`Scene::with_parameter`] for robot `robot`'s parameter (`slu.length`): a study
    /// of a model that is not the robot's (a calibration error) makes the true robot so.
    pub fn with_robot_parameter(
        &self,
        robot: &str,
        parameter: &str,
        value: &str,
    ) -> Result<Scene, String> {
        let r = self
            .robots
            .iter()
            .find(|r| r.name.0 == robot)
            .ok_or_else(|| {
                let names: Vec<&str> = self.robots.iter().map(|r| r.name.0.as_str()).collect();
                format!("no robot `{robot}`; robots: {}", names.join(", "))
            })?;
        self.with_entry(&r.name.1, &r.parameters, parameter, value)
            .map_err(|e| format!("robot {robot}.{parameter} = {value}: {e}"))
    }

    /// The scene with `parameter = value` in the `parameters` of the table whose `name`
    /// is at `name` (its `entries`): replaced where written, else added.
    fn with_entry(
        &self,
        name: &Range<usize>,
        entries: &[(String, Range<usize>, Value)],
        parameter: &str,
        value: &str,
    ) -> Result<Scene, String> {
        let text = &self.source.text;
        let edited = match entries.iter().find(|(k, _, _)| k == parameter) {
            Some((_, _, v)) => splice(text, v.span.clone(), value),
            None => match entries.iter().map(|(_, _, v)| v.span.end).max() {
                Some(end) => {
                    let rest = &text[end..];
                    let inline = rest.trim_start_matches([' ', '\t']).starts_with([',', '}']);
                    if inline {
                        splice(text, end..end, &format!(", {parameter} = {value}"))
                    } else {
                        let eol = end + rest.find('\n').unwrap_or(rest.len());
                        splice(text, eol..eol, &format!("\n{parameter} = {value}"))
                    }
                }
                None => {
                    let rest = &text[name.end..];
                    let eol = name.end + rest.find('\n').unwrap_or(rest.len());
                    let line = format!("\nparameters = {{ {parameter} = {value} }}");
                    splice(text, eol..eol, &line)
                }
            },
        };
        Scene::parse(&self.source.path, edited)
            .map_err(|e| format!("the edited scene is refused: {e}"))
    }

    /// Reads and parses a scene file.
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        let text = fulcrum_types::file::read_text(path, fulcrum_types::file::SCENE_LIMIT, "scene")
            .map_err(|e| SceneError::Io {
                path: path.to_path_buf(),
                message: e.after_path(),
            })?;
        Scene::parse(path, text)
    }

    /// Parses scene text (`path` is used for messages and relative paths).
    pub fn parse(path: &Path, text: String) -> Result<Scene, SceneError> {
        let src = Source {
            path: path.to_path_buf(),
            text,
        };
        let root = toml_root(&src)?;
        let top = TableReader::new(&src, "the scene file", &root, TOP_LEVEL_KEYS)?;
        let SceneTable {
            name,
            description,
            plugin_path,
        } = parse_scene_table(&src, &top, path)?;
        let robots = parse_robots(&src, &top)?;
        let optimizer = match top.get("optimizer") {
            None => OptimizerSpec::default(),
            Some(v) => parse_optimizer(&src, v)?,
        };
        let tasks = match top.get("task") {
            None => Vec::new(),
            Some(v) => array_of_tables(&src, v, "task")?
                .iter()
                .map(|item| parse_task(&src, item))
                .collect::<Result<Vec<_>, _>>()?,
        };
        unique_names(&src, tasks.iter().map(|t| &t.name), "task")?;
        let backends = match top.get("backend") {
            None => Vec::new(),
            Some(v) => parse_backends(&src, v)?,
        };
        let servo = match top.get("servo") {
            None => ServoSpec::default(),
            Some(v) => parse_servo(&src, v)?,
        };
        let runtime = match top.get("runtime") {
            None => RuntimeSpec::default(),
            Some(v) => parse_runtime(&src, v)?,
        };
        let input = top
            .get("input")
            .map(|v| parse_input(&src, v, path.parent().unwrap_or(Path::new("."))))
            .transpose()?;
        let changes = match top.get("change") {
            None => Vec::new(),
            Some(v) => array_of_tables(&src, v, "change")?
                .iter()
                .map(|item| parse_change(&src, item))
                .collect::<Result<Vec<_>, _>>()?,
        };
        let zenoh = top.get("zenoh").map(|v| parse_zenoh(&src, v)).transpose()?;
        Ok(Scene {
            source: src,
            name,
            description,
            plugin_path,
            robots,
            optimizer,
            tasks,
            backends,
            servo,
            runtime,
            input,
            changes,
            zenoh,
            root,
        })
    }

    /// The entries of a top-level section (empty if absent).
    pub fn section(&self, key: &str) -> Option<&Value> {
        table_entries(&self.root)
            .iter()
            .find(|(k, _, _)| k == key)
            .map(|(_, _, v)| v)
    }

    /// The scene's folder (for relative paths).
    pub fn dir(&self) -> &Path {
        self.source.path.parent().unwrap_or(Path::new("."))
    }
}

/// The items of a `[[key]]` array of tables.
fn array_of_tables<'a>(src: &Source, v: &'a Value, key: &str) -> Result<&'a [Value], Diagnostic> {
    match &v.kind {
        ValueKind::Array(items) => Ok(items),
        k => Err(src.error(
            v.span.clone(),
            format!(
                "`{key}` must be an array of tables, found {}",
                k.type_name()
            ),
            Some(format!("`[[{key}]]` sections")),
        )),
    }
}

/// Refuses a second `[[what]]` with a name already used.
fn unique_names<'a>(
    src: &Source,
    names: impl Iterator<Item = &'a (String, Range<usize>)>,
    what: &str,
) -> Result<(), Diagnostic> {
    let mut seen: Vec<&(String, Range<usize>)> = Vec::new();
    for n in names {
        if let Some(o) = seen.iter().find(|o| o.0 == n.0) {
            return Err(src.error(
                n.1.clone(),
                format!(
                    "a second {what} named `{}` (the first is at line {})",
                    n.0,
                    src.error(o.1.clone(), "", None).line
                ),
                Some(format!("a unique `name = \"...\"` for each [[{what}]]")),
            ));
        }
        seen.push(n);
    }
    Ok(())
}

/// The `name`, `plugin` and `parameters` every plugin table has; the name defaults to the
/// plugin's (its file stem when the plugin is given by path).
#[allow(clippy::type_complexity)]
fn plugin_entry(
    src: &Source,
    t: &TableReader<'_>,
    section: &str,
) -> Result<
    (
        (String, Range<usize>),
        (String, Range<usize>),
        Vec<(String, Range<usize>, Value)>,
    ),
    Diagnostic,
> {
    let plugin = t.string("plugin")?;
    let name = match t.opt_string("name")? {
        Some(n) => n,
        None => {
            let stem = Path::new(&plugin.0)
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| plugin.0.clone());
            (stem, plugin.1.clone())
        }
    };
    safe_name(src, &name.0, name.1.clone(), section, false)?;
    let parameters = match t.get("parameters") {
        None => Vec::new(),
        Some(v) => match &v.kind {
            ValueKind::Table(e) => e.clone(),
            k => {
                return Err(src.error(
                    v.span.clone(),
                    format!("`parameters` must be a table, found {}", k.type_name()),
                    Some(format!(
                        "`parameters = {{ ... }}` or a `[{section}.parameters]` section"
                    )),
                ))
            }
        },
    };
    Ok((name, plugin, parameters))
}

/// `text` with `span` replaced by `with`.
fn splice(text: &str, span: Range<usize>, with: &str) -> String {
    let mut out = String::with_capacity(text.len() + with.len());
    out.push_str(&text[..span.start]);
    out.push_str(with);
    out.push_str(&text[span.end..]);
    out
}

/// The longest name a scene, robot, task or backend may have.
pub const MAX_NAME_LEN: usize = 64;

/// Whether `name` is one Fulcrum uses as it is in paths, columns and topics: 1 to
/// [`MAX_NAME_LEN`] ASCII letters, digits, `_` and `-` (and, for a scene, `.`), starting
/// with a letter or a digit. A scene's name names its output folder (`runs/NAME-STAMP`)
/// and its Zenoh topics: `name = "../../x"` once wrote outside `runs/`; a robot's or a
/// task's joins its joints and outputs with a `.` (`lars.d1`, `suture.drift`).
pub fn is_safe_name(name: &str, dots: bool) -> bool {
    let ok = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == '-' || (dots && c == '.');
    name.len() <= MAX_NAME_LEN
        && name
            .chars()
            .next()
            .is_some_and(|c| c.is_ascii_alphanumeric())
        && name.chars().all(ok)
}

fn safe_name(
    src: &Source,
    name: &str,
    span: Range<usize>,
    what: &str,
    dots: bool,
) -> Result<(), Diagnostic> {
    if is_safe_name(name, dots) {
        return Ok(());
    }
    Err(src.error(
        span,
        format!("{what} name `{name}` is not a name Fulcrum can use in paths, columns and topics"),
        Some(format!(
            "1 to {MAX_NAME_LEN} letters, digits, `_` or `-`{}, starting with a letter or a digit",
            if dots { ", `.`" } else { "" }
        )),
    ))
}

/// The scene text as a TOML table, each value with its span.
fn toml_root(src: &Source) -> Result<Value, Diagnostic> {
    let doc = DeTable::parse(&src.text).map_err(|e| {
        let span = e.span().unwrap_or(0..0);
        let msg = e.message().trim().to_string();
        src.error(span, format!("TOML syntax: {msg}"), None)
    })?;
    Ok(Value {
        span: doc.span(),
        kind: ValueKind::Table(convert_table(doc.get_ref())),
    })
}

/// The scene's name when `[scene]` gives none: the file's stem, made a usable name.
fn name_of_file(path: &Path) -> String {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    // A file name Fulcrum could not use as it is (`my scene.toml`) still names its
    // scene: its other characters become `_`.
    let stem: String = stem
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "_-.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    match stem.trim_start_matches(['.', '-', '_']) {
        "" => "scene".to_string(),
        s => s.chars().take(MAX_NAME_LEN).collect(),
    }
}

/// What `[scene]` says (every field optional).
struct SceneTable {
    name: String,
    description: String,
    plugin_path: Vec<PathBuf>,
}

fn parse_scene_table(
    src: &Source,
    top: &TableReader,
    path: &Path,
) -> Result<SceneTable, SceneError> {
    let (mut name, mut description, mut plugin_path) =
        (name_of_file(path), String::new(), Vec::new());
    if let Some(v) = top.get("scene") {
        let t = TableReader::new(src, "[scene]", v, &["name", "description", "plugin_path"])?;
        if let Some((n, span)) = t.opt_string("name")? {
            safe_name(src, &n, span, "scene", true)?;
            name = n;
        }
        if let Some((d, _)) = t.opt_string("description")? {
            description = d;
        }
        if let Some(pp) = t.get("plugin_path") {
            let ValueKind::Array(items) = &pp.kind else {
                return Err(src
                    .error(
                        pp.span.clone(),
                        format!(
                            "`plugin_path` must be an array, found {}",
                            pp.kind.type_name()
                        ),
                        Some("an array of folders, e.g. [\"../target/release\"]".into()),
                    )
                    .into());
            };
            let base = path.parent().unwrap_or(Path::new("."));
            for i in items {
                plugin_path.push(base.join(expect_string(src, i, "plugin_path")?));
            }
        }
    }
    Ok(SceneTable {
        name,
        description,
        plugin_path,
    })
}

/// The `[[robot]]` tables: at least one, each name once.
fn parse_robots(src: &Source, top: &TableReader) -> Result<Vec<RobotSpec>, SceneError> {
    let Some(robot_items) = top.get("robot") else {
        return Err(src
            .error(
                0..0,
                "the scene has no robot",
                Some("at least one `[[robot]]` table with `plugin = \"...\"`".into()),
            )
            .into());
    };
    let robots = array_of_tables(src, robot_items, "robot")?
        .iter()
        .map(|item| parse_robot(src, item))
        .collect::<Result<Vec<_>, _>>()?;
    unique_names(src, robots.iter().map(|r| &r.name), "robot")?;
    Ok(robots)
}

fn parse_robot(src: &Source, item: &Value) -> Result<RobotSpec, SceneError> {
    let t = TableReader::new(
        src,
        "[[robot]]",
        item,
        &[
            "name",
            "plugin",
            "parameters",
            "mount",
            "start",
            "limits",
            "actuator_limits",
        ],
    )?;
    let (name, plugin, parameters) = plugin_entry(src, &t, "robot")?;
    let sub = |key: &str| -> Result<Vec<(String, Range<usize>, Value)>, Diagnostic> {
        match t.get(key) {
            None => Ok(Vec::new()),
            Some(v) => match &v.kind {
                ValueKind::Table(e) => Ok(e.clone()),
                k => Err(src.error(
                    v.span.clone(),
                    format!("`{key}` must be a table, found {}", k.type_name()),
                    Some(format!("`{key} = {{ ... }}` or a `[robot.{key}]` section")),
                )),
            },
        }
    };
    let mut mount = Mount {
        translation: [0.0; 3],
        rpy: [0.0; 3],
        on: None,
    };
    if let Some(m) = t.get("mount") {
        let mt = TableReader::new(src, "`mount`", m, &["translation", "rpy", "on"])?;
        mount.on = mt.opt_string("on")?;
        if let Some(v) = mt.get("translation") {
            let x = quantity_list(src, v, "translation", Dimension::LENGTH, Some(3))?;
            mount.translation = [x[0], x[1], x[2]];
        }
        if let Some(v) = mt.get("rpy") {
            let x = quantity_list(src, v, "rpy", Dimension::ANGLE, Some(3))?;
            mount.rpy = [x[0], x[1], x[2]];
        }
    }
    Ok(RobotSpec {
        name,
        plugin,
        parameters,
        span: item.span.clone(),
        mount,
        start: sub("start")?,
        limits: sub("limits")?,
        actuator_limits: sub("actuator_limits")?,
    })
}

/// Reads a `{ lower, upper, max_speed }` override for a coordinate of the given units.
pub fn limit_override(
    src: &Source,
    name: &str,
    span: Range<usize>,
    v: &Value,
    position: Dimension,
    speed: Dimension,
) -> Result<LimitOverride, Diagnostic> {
    let t = TableReader::new(
        src,
        format!("the limits of `{name}`"),
        v,
        &["lower", "upper", "max_speed"],
    )?;
    let get = |k: &str, d: Dimension| t.get(k).map(|x| quantity(src, x, k, d)).transpose();
    let lo = LimitOverride {
        name: name.to_string(),
        span,
        lower: get("lower", position)?,
        upper: get("upper", position)?,
        max_speed: get("max_speed", speed)?,
        value: v.clone(),
    };
    if let Some(s) = lo.max_speed {
        if s <= 0.0 {
            return Err(src.error(
                t.get("max_speed").map_or(0..0, |x| x.span.clone()),
                format!("`max_speed` of `{name}` is {s}, not positive"),
                Some("a speed > 0".into()),
            ));
        }
    }
    Ok(lo)
}

fn parse_optimizer(src: &Source, v: &Value) -> Result<OptimizerSpec, SceneError> {
    let t = TableReader::new(
        src,
        "[optimizer]",
        v,
        &[
            "dt",
            "duration",
            "solver",
            "priority_tolerance",
            "check_tolerance",
            "fallback",
            "max_solve_time",
            "max_iterations",
            "change_max_speed",
            "change_max_angular_speed",
            "lower_level_failure",
        ],
    )?;
    let mut o = OptimizerSpec::default();
    let positive = |key: &str, dim: Dimension, x: &mut f64| -> Result<(), Diagnostic> {
        if let Some(v) = t.get(key) {
            let val = quantity(src, v, key, dim)?;
            // `!(val > 0)` so that NaN is refused too; ∞ is no period or tolerance either.
            if !(val > 0.0 && val.is_finite()) {
                return Err(src.error(
                    v.span.clone(),
                    format!("`{key}` = {val} must be finite and positive"),
                    Some(format!(
                        "a positive {}, e.g. {}",
                        units::describe(dim),
                        units::example(dim)
                    )),
                ));
            }
            *x = val;
        }
        Ok(())
    };
    positive("dt", Dimension::TIME, &mut o.dt)?;
    positive("duration", Dimension::TIME, &mut o.duration)?;
    positive(
        "priority_tolerance",
        Dimension::NONE,
        &mut o.priority_tolerance,
    )?;
    positive("check_tolerance", Dimension::NONE, &mut o.check_tolerance)?;
    if t.get("max_solve_time").is_some() {
        let mut b = 0.0;
        positive("max_solve_time", Dimension::TIME, &mut b)?;
        o.max_solve_time = Some(b);
    }
    for (key, dim, slot) in [
        (
            "change_max_speed",
            Dimension::LINEAR_SPEED,
            &mut o.change_max_speed,
        ),
        (
            "change_max_angular_speed",
            Dimension::ANGULAR_SPEED,
            &mut o.change_max_angular_speed,
        ),
    ] {
        if t.get(key).is_some() {
            let mut x = 0.0;
            positive(key, dim, &mut x)?;
            *slot = Some(x);
        }
    }
    if let Some(v) = t.get("max_iterations") {
        o.max_iterations = Some(whole(src, v, "max_iterations", 1, 1_000_000_000)? as usize);
    }
    if let Some(v) = t.get("dt") {
        o.dt_span = v.span.clone();
    }
    if let Some(v) = t.get("duration") {
        if let Err((msg, help)) = run_ticks(o.duration, o.dt) {
            return Err(src
                .error(v.span.clone(), format!("`duration` = {msg}"), Some(help))
                .into());
        }
    }
    if let Some(choice) = one_of(src, &t, "fallback", FALLBACK_NAMES)? {
        o.fallback = choice;
    }
    if let Some(choice) = one_of(src, &t, "solver", SOLVER_NAMES)? {
        o.solver = choice;
    }
    let names = fulcrum_core::LowerLevelFailure::NAMES;
    if let Some((choice, _)) = one_of(src, &t, "lower_level_failure", names)? {
        // `one_of` refused any other name.
        if let Some(c) = fulcrum_core::LowerLevelFailure::from_name(&choice) {
            o.lower_level_failure = c;
        }
    }
    Ok(o)
}

/// The string at `key`, refused at its location unless it is one of `names`.
fn one_of(
    src: &Source,
    t: &TableReader<'_>,
    key: &str,
    names: &[&str],
) -> Result<Option<(String, Range<usize>)>, Diagnostic> {
    match t.opt_string(key)? {
        Some((name, span)) if !names.contains(&name.as_str()) => Err(src.error(
            span,
            format!("unknown {key} `{name}`"),
            Some(format!("one of: {}", names.join(", "))),
        )),
        other => Ok(other),
    }
}

fn parse_task(src: &Source, item: &Value) -> Result<TaskSpec, SceneError> {
    let t = TableReader::new(
        src,
        "[[task]]",
        item,
        &["name", "plugin", "level", "weight", "parameters"],
    )?;
    let (name, plugin, parameters) = plugin_entry(src, &t, "task")?;
    let level = match t.get("level") {
        None => 0,
        Some(v) => match &v.kind {
            ValueKind::Integer(i) if *i >= 0 => *i as usize,
            k => {
                return Err(src
                    .error(
                        v.span.clone(),
                        format!(
                            "`level` must be a non-negative integer, found {}",
                            k.type_name()
                        ),
                        Some("0 for the highest priority, 1 below it, ...".into()),
                    )
                    .into())
            }
        },
    };
    let weight = match t.get("weight") {
        None => 1.0,
        Some(v) => {
            let w = quantity(src, v, "weight", Dimension::NONE)?;
            if w <= 0.0 {
                return Err(src
                    .error(
                        v.span.clone(),
                        format!("`weight` = {w} must be positive"),
                        Some("a number > 0".into()),
                    )
                    .into());
            }
            w
        }
    };
    Ok(TaskSpec {
        name,
        plugin,
        level,
        weight,
        parameters,
    })
}

fn parse_input(src: &Source, v: &Value, base: &Path) -> Result<InputSpec, SceneError> {
    let keys: &[&str] = &[
        "source",
        "parameters",
        "file",
        "frame",
        "timeout",
        "seed",
        "rate",
        "speed",
        "angular_speed",
        "burst",
        "max_speed",
        "max_angular_speed",
        "tools",
    ];
    let t = TableReader::new(src, "[input]", v, keys)?;
    let InputTools {
        tools,
        span: tools_span,
    } = input_tools(src, &t)?;
    let (source, span) = t.string("source")?;
    let parameters = source_parameters(src, &t, &source)?;
    let file = t.opt_string("file")?.map(|(f, s)| (base.join(f), s));
    if source == "recorded" && file.is_none() {
        return Err(src
            .error(
                t.anchor(),
                "[input] source = \"recorded\" needs a `file`".to_string(),
                Some("`file = \"recordings/x.csv\"` (t,vx,vy,vz,wx,wy,wz[,clutch]; relative to the scene)".into()),
            )
            .into());
    }
    let frame = command_frame(src, &t)?;
    let timeout = input_timeout(src, &t)?;
    let positive =
        |key: &str, dim: Dimension, default: f64| positive_or(src, &t, key, dim, default);
    let rate = positive("rate", Dimension::FREQUENCY, 100.0)?;
    let speed = positive("speed", Dimension::LINEAR_SPEED, 2e-3)?;
    let angular_speed = positive("angular_speed", Dimension::ANGULAR_SPEED, 5f64.to_radians())?;
    let burst = positive("burst", Dimension::NONE, 10.0)?;
    let max_speed = positive(
        "max_speed",
        Dimension::LINEAR_SPEED,
        Dimension::LINEAR_SPEED.physical_limit(),
    )?;
    let max_angular_speed = positive(
        "max_angular_speed",
        Dimension::ANGULAR_SPEED,
        Dimension::ANGULAR_SPEED.physical_limit(),
    )?;
    let seed = match t.get("seed") {
        None => 1,
        Some(v) => whole(src, v, "seed", 0, i64::MAX)? as u64,
    };
    Ok(InputSpec {
        source: (source, span),
        parameters,
        file,
        frame,
        timeout,
        seed,
        rate,
        speed,
        angular_speed,
        burst,
        max_speed,
        max_angular_speed,
        tools,
        tools_span,
    })
}

/// `[input] tools` (none by default, at most [`MAX_INPUT_TOOLS`]): each with its span, and
/// the list's span.
struct InputTools {
    tools: Vec<(String, Range<usize>)>,
    span: Range<usize>,
}

fn input_tools(src: &Source, t: &TableReader) -> Result<InputTools, SceneError> {
    let (tools, tools_span) = match t.get("tools") {
        None => (Vec::new(), 0..0),
        Some(v) => (string_list(src, v, "tools")?, v.span.clone()),
    };
    if tools.len() > MAX_INPUT_TOOLS {
        return Err(src
            .error(
                tools_span,
                format!(
                    "`tools`: {} tools, an input drives at most {MAX_INPUT_TOOLS}",
                    tools.len()
                ),
                None,
            )
            .into());
    }
    Ok(InputTools {
        tools,
        span: tools_span,
    })
}

/// A source plugin's raw `parameters`; a built-in source takes none.
fn source_parameters(
    src: &Source,
    t: &TableReader,
    source: &str,
) -> Result<Vec<(String, Range<usize>, Value)>, SceneError> {
    let builtin = INPUT_SOURCES.contains(&source);
    Ok(match t.get("parameters") {
        None => Vec::new(),
        Some(p) if builtin => {
            return Err(src
                .error(
                    p.span.clone(),
                    format!("[input] source = \"{source}\" is built in and takes no `parameters`"),
                    Some("`parameters` are for a source plugin (`source = \"my_source\"`)".into()),
                )
                .into())
        }
        Some(p) => match &p.kind {
            ValueKind::Table(e) => e.clone(),
            k => {
                return Err(src
                    .error(
                        p.span.clone(),
                        format!("`parameters` must be a table, found {}", k.type_name()),
                        Some("`parameters = { ... }`".into()),
                    )
                    .into())
            }
        },
    })
}

/// `[input] frame`: the frame of the commands when the source does not say (the world's
/// by default).
fn command_frame(src: &Source, t: &TableReader) -> Result<fulcrum_core::CommandFrame, SceneError> {
    let mut frame = fulcrum_core::CommandFrame::World;
    if let Some((f, s)) = t.opt_string("frame")? {
        frame = *fulcrum_core::CommandFrame::ALL
            .iter()
            .find(|c| c.name() == f)
            .ok_or_else(|| {
                src.error(
                    s,
                    format!("`frame` = \"{f}\""),
                    Some("\"world\", \"tool\" or \"camera\"".into()),
                )
            })?;
    }
    Ok(frame)
}

/// `[input] timeout`, s: positive and finite.
fn input_timeout(src: &Source, t: &TableReader) -> Result<f64, SceneError> {
    let mut timeout = DEFAULT_INPUT_TIMEOUT;
    if let Some(v) = t.get("timeout") {
        timeout = quantity(src, v, "timeout", Dimension::TIME)?;
        if !(timeout > 0.0 && timeout.is_finite()) {
            return Err(src
                .error(
                    v.span.clone(),
                    format!("`timeout` = {timeout} s must be positive"),
                    Some("e.g. `timeout = \"100 ms\"`".into()),
                )
                .into());
        }
    }
    Ok(timeout)
}

/// The quantity `key` of dimension `dim` if given (positive and finite), else `default`.
fn positive_or(
    src: &Source,
    t: &TableReader,
    key: &str,
    dim: Dimension,
    default: f64,
) -> Result<f64, Diagnostic> {
    match t.get(key) {
        None => Ok(default),
        Some(v) => {
            let x = quantity(src, v, key, dim)?;
            if x > 0.0 && x.is_finite() {
                Ok(x)
            } else {
                Err(src.error(
                    v.span.clone(),
                    format!("`{key}` = {x} must be positive"),
                    None,
                ))
            }
        }
    }
}

fn parse_zenoh(src: &Source, v: &Value) -> Result<ZenohSpec, SceneError> {
    let t = TableReader::new(src, "[zenoh]", v, &["listen", "connect"])?;
    let endpoints = |key: &str| -> Result<Vec<String>, Diagnostic> {
        let Some(v) = t.get(key) else {
            return Ok(Vec::new());
        };
        let ValueKind::Array(items) = &v.kind else {
            return Err(src.error(
                v.span.clone(),
                format!("`{key}` must be an array, found {}", v.kind.type_name()),
                Some(format!("`{key} = [\"tcp/127.0.0.1:7447\"]`")),
            ));
        };
        items
            .iter()
            .map(|i| {
                let e = expect_string(src, i, key)?;
                check_endpoint(&e).map_err(|m| src.error(i.span.clone(), m, None))?;
                Ok(e)
            })
            .collect()
    };
    let spec = ZenohSpec {
        listen: endpoints("listen")?,
        connect: endpoints("connect")?,
    };
    if spec.listen.is_empty() && spec.connect.is_empty() {
        return Err(src
            .error(
                v.span.clone(),
                "[zenoh] has no endpoint",
                Some("`listen = [\"tcp/127.0.0.1:7447\"]` (a console connects to it) or `connect = [...]`".into()),
            )
            .into());
    }
    Ok(spec)
}

fn parse_change(src: &Source, v: &Value) -> Result<ChangeSpec, SceneError> {
    let t = TableReader::new(
        src,
        "[[change]]",
        v,
        &["at", "every", "task", "parameter", "value", "expect"],
    )?;
    let at = match t.get("at") {
        Some(v) => {
            let at = quantity(src, v, "at", Dimension::TIME)?;
            if at < 0.0 {
                return Err(src
                    .error(
                        v.span.clone(),
                        format!("`at` = {at} s is before the run starts"),
                        Some("a time ≥ 0 from the start of the run, e.g. `at = \"5 s\"`".into()),
                    )
                    .into());
            }
            at
        }
        None => {
            return Err(src
                .error(
                    t.anchor(),
                    "[[change]] has no `at`".to_string(),
                    Some("`at = \"5 s\"`: when, from the start of the run".into()),
                )
                .into())
        }
    };
    let every = match t.get("every") {
        None => None,
        Some(v) => {
            let e = quantity(src, v, "every", Dimension::TIME)?;
            // A tick is the finest a change can be applied; less than a millisecond is a
            // slip of the unit, not a schedule.
            if !(e >= 1e-3 && e.is_finite()) {
                return Err(src
                    .error(
                        v.span.clone(),
                        format!("`every` = {e} s: at least 1 ms"),
                        Some("e.g. `every = \"20 s\"`: the change repeats at at + k·every".into()),
                    )
                    .into());
            }
            Some(e)
        }
    };
    let (task, task_span) = t.string("task")?;
    let (parameter, parameter_span) = t.string("parameter")?;
    let expect_refused = match t.opt_string("expect")? {
        None => false,
        Some((e, _)) if e == "applied" => false,
        Some((e, _)) if e == "refused" => true,
        Some((e, span)) => {
            return Err(src
                .error(
                    span,
                    format!("`expect` = \"{e}\""),
                    Some("\"applied\" (the default) or \"refused\"".into()),
                )
                .into())
        }
    };
    let (value, value_span) = match t.get("value") {
        Some(v) => (src.text[v.span.clone()].to_string(), v.span.clone()),
        None => {
            return Err(src
                .error(
                    t.anchor(),
                    "[[change]] has no `value`".to_string(),
                    Some("`value = \"2e-4 mm\"`, written as in the task's `parameters`".into()),
                )
                .into())
        }
    };
    Ok(ChangeSpec {
        at,
        every,
        task,
        parameter,
        value,
        expect_refused,
        spans: [task_span, parameter_span, value_span],
    })
}

/// One `[backend]` table (all joints unless it names some), or `[[backend]]` tables,
/// each naming the robots or joints it drives.
fn parse_backends(src: &Source, v: &Value) -> Result<Vec<BackendSpec>, SceneError> {
    if let ValueKind::Table(_) = v.kind {
        return Ok(vec![parse_backend(src, v, "[backend]")?]);
    }
    let items = array_of_tables(src, v, "backend")?;
    let specs = items
        .iter()
        .map(|item| parse_backend(src, item, "[[backend]]"))
        .collect::<Result<Vec<_>, _>>()?;
    unique_names(src, specs.iter().map(|b| &b.name), "backend")?;
    for (b, item) in specs.iter().zip(items) {
        if !b.selects() {
            return Err(src
                .error(
                    item.span.clone(),
                    format!(
                        "[[backend]] `{}` does not say which joints it drives",
                        b.name.0
                    ),
                    Some(
                        "`robots = [\"ROBOT\", ...]` or `joints = [\"ROBOT.JOINT\", ...]` in \
                         each [[backend]] of a scene with several (one [backend] table drives \
                         every joint)"
                            .into(),
                    ),
                )
                .into());
        }
    }
    Ok(specs)
}

fn parse_backend(src: &Source, v: &Value, what: &str) -> Result<BackendSpec, SceneError> {
    let t = TableReader::new(
        src,
        what,
        v,
        &["name", "plugin", "parameters", "robots", "joints"],
    )?;
    let (name, plugin, parameters) = plugin_entry(src, &t, "backend")?;
    let names = |key: &str| match t.get(key) {
        None => Ok(Vec::new()),
        Some(v) => string_list(src, v, key),
    };
    Ok(BackendSpec {
        name,
        plugin,
        parameters,
        robots: names("robots")?,
        joints: names("joints")?,
    })
}

/// An array of strings, each with its span.
fn string_list(
    src: &Source,
    v: &Value,
    key: &str,
) -> Result<Vec<(String, Range<usize>)>, Diagnostic> {
    let expected = || Some(format!("`{key} = [\"name\", ...]`"));
    let ValueKind::Array(items) = &v.kind else {
        return Err(src.error(
            v.span.clone(),
            format!(
                "`{key}` must be an array of strings, found {}",
                v.kind.type_name()
            ),
            expected(),
        ));
    };
    items
        .iter()
        .map(|item| match &item.kind {
            ValueKind::Str(s) => Ok((s.clone(), item.span.clone())),
            k => Err(src.error(
                item.span.clone(),
                format!("`{key}` holds names, found {}", k.type_name()),
                expected(),
            )),
        })
        .collect()
}

/// A whole number in `[min, max]` (the cast its caller makes then cannot wrap).
fn whole(src: &Source, v: &Value, key: &str, min: i64, max: i64) -> Result<i64, Diagnostic> {
    let range = || Some(format!("an integer from {min} to {max}"));
    match &v.kind {
        ValueKind::Integer(i) if (min..=max).contains(i) => Ok(*i),
        ValueKind::Integer(i) if *i < min => Err(src.error(
            v.span.clone(),
            format!("`{key}` = {i} is below {min}"),
            range(),
        )),
        ValueKind::Integer(i) => Err(src.error(
            v.span.clone(),
            format!("`{key}` = {i} is above {max}"),
            range(),
        )),
        k => Err(src.error(
            v.span.clone(),
            format!("`{key}` must be an integer, found {}", k.type_name()),
            range(),
        )),
    }
}

fn parse_joint_servo(
    src: &Source,
    v: &Value,
    what: &str,
    linear: bool,
    mut spec: JointServoSpec,
) -> Result<JointServoSpec, Diagnostic> {
    let t = TableReader::new(
        src,
        format!("`{what}`"),
        v,
        &["kp", "ki", "kd", "kff", "tracking_tolerance", "max_jump"],
    )?;
    // Effort per unit of error: V/m or V/rad (with one more or one less second).
    let l = if linear { 1 } else { 0 };
    let a = if linear { 0 } else { -1 };
    let e = |s: i8| Dimension::new(2 - l, 1, -3 + s, -1, a);
    let pos = if linear {
        Dimension::LENGTH
    } else {
        Dimension::ANGLE
    };
    let get = |key: &str, dim: Dimension, x: &mut f64| -> Result<(), Diagnostic> {
        if let Some(v) = t.get(key) {
            let val = quantity(src, v, key, dim)?;
            if val < 0.0 {
                return Err(src.error(
                    v.span.clone(),
                    format!("`{key}` = {val} is negative"),
                    Some("a value ≥ 0".into()),
                ));
            }
            *x = val;
        }
        Ok(())
    };
    get("kp", e(0), &mut spec.kp)?;
    get("ki", e(-1), &mut spec.ki)?;
    get("kd", e(1), &mut spec.kd)?;
    get("kff", e(1), &mut spec.kff)?;
    get("tracking_tolerance", pos, &mut spec.tracking_tolerance)?;
    get("max_jump", pos, &mut spec.max_jump)?;
    Ok(spec)
}

fn parse_servo(src: &Source, v: &Value) -> Result<ServoSpec, SceneError> {
    let t = TableReader::new(
        src,
        "[servo]",
        v,
        &[
            "rate",
            "plan_from",
            "effort_limit",
            "angular",
            "linear",
            "silent_hold_cycles",
            "silent_timeout",
            "frozen_timeout",
            "overruns_to_fault",
            "qp_failures_to_fault",
        ],
    )?;
    let mut s = ServoSpec {
        given: true,
        ..ServoSpec::default()
    };
    if let Some(v) = t.get("rate") {
        let hz = quantity(src, v, "rate", Dimension::FREQUENCY)?;
        if hz <= 0.0 {
            return Err(src
                .error(
                    v.span.clone(),
                    format!("`rate` = {hz} Hz must be positive"),
                    Some("e.g. \"1 kHz\"".into()),
                )
                .into());
        }
        s.dt = Some(1.0 / hz);
        s.rate_span = v.span.clone();
    }
    if let Some((p, span)) = t.opt_string("plan_from")? {
        if p != "setpoint" && p != "measured" {
            return Err(src
                .error(
                    span,
                    format!("`plan_from` = \"{p}\""),
                    Some("\"setpoint\" or \"measured\"".into()),
                )
                .into());
        }
        s.plan_from = p;
    }
    if let Some(v) = t.get("effort_limit") {
        s.effort_limit = quantity(src, v, "effort_limit", Dimension::VOLTAGE)?;
    }
    if let Some(v) = t.get("angular") {
        s.angular = parse_joint_servo(src, v, "angular", false, s.angular)?;
    }
    if let Some(v) = t.get("linear") {
        s.linear = parse_joint_servo(src, v, "linear", true, s.linear)?;
    }
    if let Some(v) = t.get("silent_hold_cycles") {
        s.silent_hold_cycles = whole(src, v, "silent_hold_cycles", 1, i64::from(u32::MAX))? as u32;
    }
    if let Some(v) = t.get("silent_timeout") {
        s.silent_timeout = quantity(src, v, "silent_timeout", Dimension::TIME)?;
    }
    if let Some(v) = t.get("frozen_timeout") {
        s.frozen_timeout = quantity(src, v, "frozen_timeout", Dimension::TIME)?;
        if !(s.frozen_timeout > 0.0 && s.frozen_timeout.is_finite()) {
            return Err(src
                .error(
                    v.span.clone(),
                    format!("`frozen_timeout` = {} s must be positive", s.frozen_timeout),
                    Some("e.g. `frozen_timeout = \"1 s\"`".into()),
                )
                .into());
        }
    }
    if let Some(v) = t.get("overruns_to_fault") {
        s.overruns_to_fault = whole(src, v, "overruns_to_fault", 1, i64::from(u32::MAX))? as u32;
    }
    if let Some(v) = t.get("qp_failures_to_fault") {
        s.qp_failures_to_fault =
            whole(src, v, "qp_failures_to_fault", 1, i64::from(u32::MAX))? as u32;
    }
    Ok(s)
}

/// The largest CPU index a loop may be pinned to: `CPU_SETSIZE` − 1, the last a
/// `cpu_set_t` holds (SCHED_FIFO priorities, 1 to 99, are checked the same way).
const MAX_CPU: i64 = 1023;

fn parse_runtime(src: &Source, v: &Value) -> Result<RuntimeSpec, SceneError> {
    let t = TableReader::new(
        src,
        "[runtime]",
        v,
        &[
            "optimizer_priority",
            "servo_priority",
            "optimizer_cpu",
            "servo_cpu",
        ],
    )?;
    let mut r = RuntimeSpec::default();
    if let Some(v) = t.get("optimizer_priority") {
        r.optimizer_priority = Some(whole(src, v, "optimizer_priority", 1, 99)? as i32);
    }
    if let Some(v) = t.get("servo_priority") {
        r.servo_priority = Some(whole(src, v, "servo_priority", 1, 99)? as i32);
    }
    if let Some(v) = t.get("optimizer_cpu") {
        r.optimizer_cpu = Some(whole(src, v, "optimizer_cpu", 0, MAX_CPU)? as usize);
    }
    if let Some(v) = t.get("servo_cpu") {
        r.servo_cpu = Some(whole(src, v, "servo_cpu", 0, MAX_CPU)? as usize);
    }
    Ok(r)
}
