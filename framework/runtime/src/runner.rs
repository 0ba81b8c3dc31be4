//! The loops and how they are scheduled.
//!
//! - The **optimizer loop** (default 100 Hz) plans from its own setpoint (or, optionally,
//!   from the measured state) one tick of ṡ with the controller and publishes the segment
//!   `s(t) = s0 + ṡ (t − t0)` as a latest value.
//! - The **servo loop** (default 1 kHz) never waits for the optimizer: it takes the latest
//!   segment, interpolates it, and runs the supervisor and the PID (see [`crate::servo`]).
//! - **Telemetry** leaves the real-time path through a bounded channel; a full channel drops
//!   the record and counts it, a real-time loop never blocks on it.
//!
//! Lockstep mode steps the loops in a fixed order on one thread with virtual time (at
//! every servo tick: the optimizer first when it is due, then the servo, then the
//! telemetry drain), so runs are deterministic and as fast as the CPU allows. Real-time
//! mode runs each loop on its own thread (crossbeam scoped threads) against the wall clock
//! with absolute deadlines, optionally SCHED_FIFO and pinned to a CPU.

use std::sync::atomic::{AtomicBool, AtomicI32, AtomicU64, Ordering};

use crossbeam_channel::{bounded, Receiver, Sender, TrySendError};
use crossbeam_utils::atomic::AtomicCell;
use fulcrum_core::{Controller, SolveStatus};
use nalgebra::DVector;

use crate::changes::{ChangeEvent, ChangeSource};
use crate::clock::{Clock, LoopStats, VirtualClock, WallClock};
use crate::operator::{InputCounts, Operator};
use crate::servo::{Fault, OperatingState, Segment, Servo, MAX_DOF};

/// Most task outputs a telemetry record carries.
pub const MAX_OUTPUTS: usize = 16;

/// Most tasks whose active rows a telemetry record carries (the tasks with inequality
/// rows, cones or bounds, in task order).
pub const MAX_ACTIVE_TASKS: usize = 32;

/// Most priority levels whose residuals a telemetry record carries (the first, in level
/// order).
pub const MAX_LEVELS: usize = 8;

/// Where the optimizer plans from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlanBasis {
    /// From its own previous setpoint (the commanded trajectory; the default).
    Setpoint,
    /// From the latest measured state.
    Measured,
}

/// Real-time scheduling requests for one loop.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ThreadPolicy {
    /// SCHED_FIFO priority (1-99), if wanted.
    pub fifo_priority: Option<i32>,
    /// CPU to pin the thread to, if wanted.
    pub cpu: Option<usize>,
}

/// How a run is scheduled.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Mode {
    /// Virtual time, fixed order, no sleeping.
    Lockstep,
    /// Wall clock, one thread per loop.
    Realtime {
        /// Optimizer thread policy.
        optimizer: ThreadPolicy,
        /// Servo thread policy.
        servo: ThreadPolicy,
    },
}

/// Rates and duration of a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunConfig {
    /// Optimizer period, s.
    pub optimizer_dt: f64,
    /// Servo period, s.
    pub servo_dt: f64,
    /// Run length, s.
    pub duration: f64,
    /// Scheduling.
    pub mode: Mode,
    /// Where the optimizer plans from.
    pub basis: PlanBasis,
    /// Failed solves in a row that raise FAULT.
    pub max_qp_failures: u32,
    /// Telemetry channel capacity (records).
    pub telemetry_capacity: usize,
    /// Servo overruns in a row (real time) that raise FAULT (reliability row 20).
    pub max_overruns: u32,
    /// Optimizer ticks whose QPs are kept for the report (`fulcrum run --dump-qp`), as a
    /// half-open range; `None`: none. Memory grows with the range, which the user chose.
    pub dump_ticks: Option<(u64, u64)>,
    /// The bound on the first step after a live change.
    pub change_guard: crate::changes::StepGuard,
}

/// One optimizer tick as telemetry: fixed size, `Copy`, no allocation.
#[derive(Clone, Copy, Debug)]
pub struct Record {
    /// Time, s.
    pub t: f64,
    /// Optimizer tick.
    pub tick: u64,
    /// Setpoint the tick planned from (SI).
    pub setpoint: [f64; MAX_DOF],
    /// The joint rates ṡ the tick commanded (SI: m/s, rad/s; zero when it held): the next
    /// tick's setpoint is `setpoint + sdot · ΔT` (planning from the setpoint).
    pub sdot: [f64; MAX_DOF],
    /// Measured joint positions (encoders) at the tick (SI).
    pub measured: [f64; MAX_DOF],
    /// Gripper position from the setpoint (world, m).
    pub gripper_cmd: [f64; 3],
    /// Gripper position from the measured state by forward kinematics (world, m).
    pub gripper_meas: [f64; 3],
    /// Gripper orientation from the setpoint: the rotation matrix from gripper to world,
    /// row-major.
    pub rotation_cmd: [f64; 9],
    /// Gripper orientation from the measured state, row-major (gripper to world).
    pub rotation_meas: [f64; 9],
    /// Solve status: an index into [`STATUS_NAMES`].
    pub status: u8,
    /// Operating state of the servo.
    pub state: OperatingState,
    /// Active rows at the answer.
    pub active_rows: usize,
    /// Per task with inequality rows, cones or bounds (in task order, the first
    /// [`MAX_ACTIVE_TASKS`]), its rows active at the answer.
    pub task_active: [u32; MAX_ACTIVE_TASKS],
    /// Per priority level (the first [`MAX_LEVELS`]), its residual `½‖W (A ṡ − b)‖²` at
    /// the rates commanded (zero motion when the tick held); NaN past the scene's levels.
    pub level_residuals: [f64; MAX_LEVELS],
    /// Levels the tick solved ([`fulcrum_core::Controller::levels_reached`]).
    pub levels_reached: u8,
    /// Solver time, µs (wall clock: not deterministic).
    pub solve_us: f64,
    /// Chain evaluation and tick buffers, µs (wall clock).
    pub kinematics_us: f64,
    /// Task updates and QP assembly, µs (wall clock).
    pub assembly_us: f64,
    /// Task outputs, in task order.
    pub outputs: [f64; MAX_OUTPUTS],
    /// Per input stream (by the index of `[input] tools`; only the first in a scene of
    /// one stream): the operator's input state at the tick ([`fulcrum_core::InputState`]
    /// code; 0 in a run without an input source) and the command that arrived for this
    /// tick, as it arrived (before the checks; run.mcap `/input`, which a recorded source
    /// replays).
    pub tool_inputs: [(u32, Option<fulcrum_core::OperatorCommand>); crate::operator::MAX_TOOLS],
    /// In a scene of several tools, each input tool's pose from the measured state: its
    /// position (world, m), then its rotation to the world, row-major (NaN where forward
    /// kinematics could not give it).
    pub tool_poses: [[f64; 12]; crate::operator::MAX_TOOLS],
    /// The pose of [`Inputs::suture_frame`] (the suture task's frame) from the setpoint:
    /// its position (world, m), then its rotation to the world, row-major; NaN in a run
    /// without one (or where forward kinematics could not give it).
    pub suture_cmd: [f64; 12],
    /// The same from the measured state.
    pub suture_meas: [f64; 12],
}

/// How a run ended. Every ending goes through the same stop sequence: zero motion
/// commanded, the backend deactivated (torque off), the telemetry drained and flushed.
#[derive(Clone, Debug, PartialEq)]
pub enum Ended {
    /// The whole duration ran.
    Completed,
    /// FAULT (the servo's supervisor or the optimizer): the run stopped at it.
    Fault,
    /// A signal asked to stop (its number: SIGINT 2, SIGTERM 15).
    Signal(i32),
    /// The telemetry sink could not write (disk full, unwritable log): the run stopped at
    /// the first failed write.
    IoError(String),
    /// The operator asked to stop (`q` in the terminal UI): [`STOP_BY_OPERATOR`] in the
    /// stop flag.
    Stopped,
}

/// The value of the stop flag that means "the operator asked to stop" (a signal number
/// is positive).
pub const STOP_BY_OPERATOR: i32 = -1;

impl Ended {
    /// `completed`, `fault`, `signal`, `io_error` or `stopped` (the summary's `ended`).
    pub fn name(&self) -> &'static str {
        match self {
            Ended::Completed => "completed",
            Ended::Fault => "fault",
            Ended::Signal(_) => "signal",
            Ended::IoError(_) => "io_error",
            Ended::Stopped => "stopped",
        }
    }
    /// The ending the stop flag asks for.
    fn asked(flag: i32) -> Ended {
        if flag == STOP_BY_OPERATOR {
            Ended::Stopped
        } else {
            Ended::Signal(flag)
        }
    }
}

/// What a run produced besides the records.
#[derive(Clone, Debug)]
pub struct RunReport {
    /// How it ended.
    pub ended: Ended,
    /// Run time at which it ended (the stop sequence started), s.
    pub end_t: f64,
    /// The backend's deactivation at the stop: the attempts it took, or why the drives
    /// could not be confirmed off (exit code 5, whatever else ended the run).
    pub deactivation: Result<u32, String>,
    /// Per-loop timing.
    pub stats: Vec<LoopStats>,
    /// Telemetry records dropped because the channel was full.
    pub dropped: u64,
    /// The fault that stopped motion, if any.
    pub fault: Option<Fault>,
    /// Warnings (e.g. SCHED_FIFO not permitted).
    pub warnings: Vec<String>,
    /// Servo cycles without fresh data.
    pub stale_cycles: u64,
    /// Servo cycles refused for non-finite data.
    pub refused_cycles: u64,
    /// Largest |setpoint − measured| per joint over the run.
    pub max_tracking_error: Vec<f64>,
    /// Solve status counts, in the order of [`STATUS_NAMES`].
    pub status_counts: [u64; 5],
    /// Ticks on which the primary solver failed and the fallback was asked.
    pub primary_failures: u64,
    /// Of those, the ticks the fallback solved.
    pub fallback_successes: u64,
    /// The first primary failure: (tick, t, what the primary said).
    pub first_primary_failure: Option<(u64, f64, String)>,
    /// Ticks solved with the answer of a level above one that failed
    /// ([`fulcrum_core::LowerLevelFailure::KeepAbove`]).
    pub lower_level_failures: u64,
    /// The first of them: (tick, t, the level that failed, the solver's words).
    pub first_lower_level_failure: Option<(u64, f64, usize, String)>,
    /// The first tick that did not end solved (after any fallback).
    pub first_failure: Option<TickFailure>,
    /// Largest scaled row violation over the solved ticks (≤ 0: every row held);
    /// `-inf` when no tick solved.
    pub max_violation: f64,
    /// Ticks whose answer the controller's row check refused.
    pub check_refused: u64,
    /// The QPs of the ticks in [`RunConfig::dump_ticks`], in order.
    pub dumps: Vec<QpDump>,
    /// Optimizer ticks the run was to have (duration / period).
    pub optimizer_ticks: u64,
    /// Optimizer ticks solved (or held) before it ended.
    pub ticks_run: u64,
    /// The input source's name and counts, in a run with one.
    pub input: Option<(String, InputCounts)>,
    /// In a scene whose input drives several tools, each tool's counts (by the index of
    /// `[input] tools`); empty otherwise.
    pub input_tools: Vec<InputCounts>,
    /// Live parameter changes applied.
    pub changes_applied: u64,
    /// Live parameter changes refused (nothing changed).
    pub changes_refused: u64,
    /// Each priority level at the last tick: its residual, whether it was solved, and
    /// what held it back (`fulcrum_core::LevelReport`; computed once, at the end).
    pub levels_at_end: Vec<fulcrum_core::LevelReport>,
}

/// The first failed tick of a run: where, how, and, when a level was infeasible, the
/// tasks whose constraints conflict.
#[derive(Clone, Debug, PartialEq)]
pub struct TickFailure {
    /// Optimizer tick.
    pub tick: u64,
    /// Its time, s.
    pub t: f64,
    /// Status name (as in [`STATUS_NAMES`]).
    pub status: &'static str,
    /// The solver's own words.
    pub detail: String,
    /// A minimal conflicting set of tasks (empty unless a level was infeasible).
    pub conflicting_tasks: Vec<String>,
}

/// One level's QP of one tick, kept for `--dump-qp`.
#[derive(Clone, Debug)]
pub struct QpDump {
    /// Optimizer tick.
    pub tick: u64,
    /// Its time, s.
    pub t: f64,
    /// Priority level (index).
    pub level: usize,
    /// The tick's status.
    pub status: &'static str,
    /// The state the tick planned from (SI).
    pub s: Vec<f64>,
    /// The problem.
    pub qp: fulcrum_core::Qp,
    /// The answer ṡ (last level of a solved tick only).
    pub x: Option<Vec<f64>>,
    /// Solver time of the tick, µs.
    pub solve_us: f64,
}

/// The optimizer loop's state.
struct Optimizer {
    controller: Controller,
    plan: Vec<f64>,
    sdot: DVector<f64>,
    failures: u32,
    max_failures: u32,
    basis: PlanBasis,
    n_outputs: usize,
    /// The tasks whose active rows the records carry (see [`Record::task_active`]).
    active_tasks: Vec<usize>,
    status_counts: [u64; 5],
    primary_failures: u64,
    fallback_successes: u64,
    first_primary_failure: Option<(u64, f64, String)>,
    lower_level_failures: u64,
    first_lower_level_failure: Option<(u64, f64, usize, String)>,
    first_failure: Option<TickFailure>,
    max_violation: f64,
    check_refused: u64,
    dump_ticks: Option<(u64, u64)>,
    dumps: Vec<QpDump>,
    /// Ticks stepped so far.
    ticks_run: u64,
    /// The time of the last tick stepped (its record's `t`): the final record is never
    /// before it, so a real-time run whose last tick started late still logs times that
    /// never go back.
    last_t: f64,
    /// The outputs of the last tick (the final record repeats them).
    last_outputs: [f64; MAX_OUTPUTS],
    /// The operator's input, checked before each tick.
    input: Option<Operator>,
    /// The frames of its tools (see [`Inputs::tool_frames`]).
    tool_frames: Vec<usize>,
    /// The suture task's frame (see [`Inputs::suture_frame`]).
    suture_frame: Option<usize>,
    /// Live parameter changes, applied before each tick.
    changes: Option<Box<dyn ChangeSource>>,
    /// This tick's changes, answered once its first step is known.
    pending: Vec<crate::changes::Pending>,
    /// The bound on that first step, and the rates of the tick before it.
    guard: crate::changes::StepGuard,
    before: DVector<f64>,
    events_tx: Option<Sender<ChangeEvent>>,
    changes_applied: u64,
    changes_refused: u64,
    dt: f64,
}

impl Record {
    /// A tick's record before anything is known of it.
    fn empty(t: f64, tick: u64, state: OperatingState) -> Self {
        Record {
            t,
            tick,
            setpoint: [0.0; MAX_DOF],
            sdot: [0.0; MAX_DOF],
            measured: [0.0; MAX_DOF],
            gripper_cmd: [0.0; 3],
            gripper_meas: [0.0; 3],
            rotation_cmd: [0.0; 9],
            rotation_meas: [0.0; 9],
            status: 0,
            state,
            active_rows: 0,
            task_active: [0; MAX_ACTIVE_TASKS],
            level_residuals: [f64::NAN; MAX_LEVELS],
            levels_reached: 0,
            solve_us: 0.0,
            kinematics_us: 0.0,
            assembly_us: 0.0,
            outputs: [0.0; MAX_OUTPUTS],
            tool_inputs: [(0, None); crate::operator::MAX_TOOLS],
            tool_poses: [[f64::NAN; 12]; crate::operator::MAX_TOOLS],
            suture_cmd: [f64::NAN; 12],
            suture_meas: [f64::NAN; 12],
        }
    }
}

/// The commanded figures of a record (the gripper's position and rotation, the suture
/// frame's pose) from a chain evaluated at the commanded state.
fn commanded_pose(chain: &fulcrum_core::Chain, suture_frame: Option<usize>, rec: &mut Record) {
    let pose = chain.pose(chain.gripper_index());
    let pc = pose.translation.vector;
    rec.gripper_cmd = [pc.x, pc.y, pc.z];
    rec.rotation_cmd = rotation_rows(pose);
    if let Some(f) = suture_frame {
        rec.suture_cmd = pose_row(chain.pose(f));
    }
}

/// A pose as the records carry it: position (world, m), then the rotation to the world,
/// row-major.
fn pose_row(pose: &nalgebra::IsometryMatrix3<f64>) -> [f64; 12] {
    let p = pose.translation.vector;
    let mut out = [0.0; 12];
    out[..3].copy_from_slice(&[p.x, p.y, p.z]);
    out[3..].copy_from_slice(&rotation_rows(pose));
    out
}

/// Row-major rotation matrix of a pose.
fn rotation_rows(pose: &nalgebra::IsometryMatrix3<f64>) -> [f64; 9] {
    let m = pose.rotation.matrix();
    let mut r = [0.0; 9];
    for i in 0..3 {
        for j in 0..3 {
            r[3 * i + j] = m[(i, j)];
        }
    }
    r
}

impl Optimizer {
    /// One tick at `t` with the latest measurement; returns the segment to publish and a
    /// record, or a fault with the record of the tick that raised it (when there is one),
    /// so the log holds the failing tick too.
    // The Ok variant carries a segment and a record too: the Err one is no larger than what
    // every tick moves anyway, and boxing it would allocate on the fault path.
    #[allow(clippy::result_large_err)]
    fn step(
        &mut self,
        t: f64,
        tick: u64,
        measured: &[f64],
        servo_state: OperatingState,
    ) -> Result<(Segment, Record), (Fault, Option<Record>)> {
        let n = self.plan.len();
        let mut rec = Record::empty(t, tick, servo_state);
        self.ticks_run = tick + 1;
        self.last_t = t;
        rec.measured[..n].copy_from_slice(measured);
        self.record_measured_pose(&mut rec, measured);
        if servo_state == OperatingState::Fault {
            return Ok(self.hold_at_fault(rec, t));
        }
        if self.basis == PlanBasis::Measured {
            self.plan.copy_from_slice(measured);
        }
        rec.setpoint[..n].copy_from_slice(&self.plan);
        if let Some(src) = self.changes.as_deref_mut() {
            crate::changes::apply_due(src, &mut self.controller, tick, t, &mut self.pending);
        }
        if let Some(op) = &mut self.input {
            op.at(t).map_err(|f| (f, None))?;
            for k in 0..op.tools() {
                let i = op.input_of(k);
                rec.tool_inputs[k] = (i.state.code(), op.arrived_of(k));
                self.controller.set_tool_input(k, i);
            }
        }
        let outcome = self.guarded_tick(t, tick).map_err(|e| {
            (
                Fault {
                    t,
                    message: format!("optimizer: {e}"),
                },
                None,
            )
        })?;
        self.answer_changes();
        rec.sdot[..n].copy_from_slice(self.sdot.as_slice());
        self.record_outcome(&mut rec, &outcome);
        self.count_outcome(&rec, &outcome, tick, t);
        if outcome.status == SolveStatus::Solved {
            self.failures = 0;
        } else {
            // Hold (ṡ = 0 already); the third failure in a row is a FAULT.
            self.failures = self.failures.saturating_add(1);
            if self.failures >= self.max_failures {
                return Err((
                    Fault {
                        t,
                        message: format!(
                            "the QP failed {} ticks in a row (last: {} {})",
                            self.failures,
                            outcome.status.name(),
                            outcome.detail
                        ),
                    },
                    Some(rec),
                ));
            }
        }
        let mut seg = Segment::hold(&self.plan, t, self.dt);
        for j in 0..n {
            seg.sdot[j] = self.sdot[j];
            self.plan[j] += self.sdot[j] * self.dt;
        }
        seg.seq = tick + 1;
        Ok((seg, rec))
    }

    /// Forward kinematics of the measured state (the paper's Fig. 11 by encoders). A robot
    /// model that cannot evaluate it (NaN) leaves the measured pose NaN: the tick itself,
    /// planned from the setpoint, decides whether anything moves.
    fn record_measured_pose(&mut self, rec: &mut Record, measured: &[f64]) {
        let chain = self.controller.chain_mut();
        if chain.evaluate(measured).is_ok() {
            let g = chain.gripper_index();
            let pm = chain.pose(g).translation.vector;
            rec.gripper_meas = [pm.x, pm.y, pm.z];
            rec.rotation_meas = rotation_rows(chain.pose(g));
            for (pose, &f) in rec.tool_poses.iter_mut().zip(&self.tool_frames) {
                *pose = pose_row(chain.pose(f));
            }
            if let Some(f) = self.suture_frame {
                rec.suture_meas = pose_row(chain.pose(f));
            }
        } else {
            rec.gripper_meas = [f64::NAN; 3];
            rec.rotation_meas = [f64::NAN; 9];
        }
    }

    /// A tick while the servo is in FAULT: zero commanded motion, the plan stays where it
    /// is, and so do the commanded figures (the pose of the frozen plan); the row says
    /// `fault`, not `solved`.
    fn hold_at_fault(&mut self, mut rec: Record, t: f64) -> (Segment, Record) {
        let n = self.plan.len();
        rec.setpoint[..n].copy_from_slice(&self.plan);
        rec.status = STATUS_FAULT;
        let chain = self.controller.chain_mut();
        if chain.evaluate(&self.plan).is_ok() {
            commanded_pose(chain, self.suture_frame, &mut rec);
        } else {
            rec.gripper_cmd = [f64::NAN; 3];
            rec.rotation_cmd = [f64::NAN; 9];
        }
        self.status_counts[STATUS_FAULT as usize] += 1;
        (Segment::hold(&self.plan, t, self.dt), rec)
    }

    /// The tick's answer into its record: the commanded pose, the active rows, the times,
    /// the tasks' outputs and the status.
    fn record_outcome(&mut self, rec: &mut Record, outcome: &fulcrum_core::TickOutcome) {
        commanded_pose(self.controller.chain(), self.suture_frame, rec);
        rec.active_rows = outcome.active_rows;
        let per_task = self.controller.task_active();
        for (slot, &i) in rec.task_active.iter_mut().zip(&self.active_tasks) {
            *slot = per_task[i] as u32;
        }
        let levels = self.controller.levels().min(MAX_LEVELS);
        for (k, r) in rec.level_residuals[..levels].iter_mut().enumerate() {
            *r = self.controller.level_residual(k, self.sdot.as_slice());
        }
        rec.levels_reached = self.controller.levels_reached() as u8;
        rec.solve_us = outcome.solve_us;
        rec.kinematics_us = outcome.kinematics_us;
        rec.assembly_us = outcome.assembly_us;
        let mut k = 0;
        for rows in self.controller.task_rows() {
            for v in &rows.outputs {
                if k < self.n_outputs {
                    rec.outputs[k] = *v;
                    k += 1;
                }
            }
        }
        self.last_outputs = rec.outputs;
        rec.status = match outcome.status {
            SolveStatus::Solved => 0,
            SolveStatus::Infeasible => 1,
            SolveStatus::Failed(_) => 2,
            SolveStatus::OverBudget(_) => 3,
        };
    }

    /// The run's counts of the tick: its status, the largest violation of a solved tick,
    /// the first failure and the fallback's uses, and the QP dump when asked.
    fn count_outcome(
        &mut self,
        rec: &Record,
        outcome: &fulcrum_core::TickOutcome,
        tick: u64,
        t: f64,
    ) {
        self.status_counts[rec.status as usize] += 1;
        if outcome.status == SolveStatus::Solved {
            self.max_violation = self.max_violation.max(outcome.max_violation);
        } else {
            if outcome
                .detail
                .starts_with(fulcrum_core::controller::CHECK_FAILED)
            {
                self.check_refused += 1;
            }
            if self.first_failure.is_none() {
                self.first_failure = Some(TickFailure {
                    tick,
                    t,
                    status: STATUS_NAMES[rec.status as usize],
                    detail: outcome.detail.clone(),
                    conflicting_tasks: outcome.conflicting_tasks.clone(),
                });
            }
        }
        if self.dump_ticks.is_some_and(|(a, b)| tick >= a && tick < b) {
            // The answer is the last level solved's (not the level below it that failed).
            let answer = self.controller.levels_solved();
            let solved = outcome.status == SolveStatus::Solved;
            for (level, qp) in self.controller.level_qps().into_iter().enumerate() {
                self.dumps.push(QpDump {
                    tick,
                    t,
                    level,
                    status: STATUS_NAMES[rec.status as usize],
                    s: self.plan.clone(),
                    qp: qp.clone(),
                    x: (level + 1 == answer && solved).then(|| self.sdot.iter().copied().collect()),
                    solve_us: outcome.solve_us,
                });
            }
        }
        if let Some(f) = &outcome.fallback {
            self.primary_failures += 1;
            if f.rescued {
                self.fallback_successes += 1;
            }
            if self.first_primary_failure.is_none() {
                self.first_primary_failure = Some((tick, t, f.primary.clone()));
            }
        }
        if let Some((level, words)) = &outcome.lower_level_failure {
            self.lower_level_failures += 1;
            if self.first_lower_level_failure.is_none() {
                self.first_lower_level_failure = Some((tick, t, *level, words.clone()));
            }
        }
    }
}

/// What the person (or program) in the loop sends a run: operator commands and live
/// parameter changes. `Inputs::default()`: neither.
#[derive(Default)]
pub struct Inputs {
    /// The operator's commands, checked before every tick.
    pub operator: Option<Operator>,
    /// The frames (chain indices) of the tools the operator's streams drive, in stream
    /// order, for their measured poses in the records (a scene of several tools).
    pub tool_frames: Vec<usize>,
    /// The frame (chain index) of the scene's suture task, whose pose the records carry
    /// beside the gripper's ([`Record::suture_cmd`]): the report's suture figures are
    /// about it. `None`: a scene without a suture task.
    pub suture_frame: Option<usize>,
    /// Live parameter changes, applied between two ticks.
    pub changes: Option<Box<dyn ChangeSource>>,
}

/// Names of the solve statuses, indexed by [`Record::status`]; `fault` marks the ticks
/// after a FAULT, when nothing is solved; `final` the record of the state a completed run
/// ends in (after its last tick, nothing solved).
pub const STATUS_NAMES: [&str; 6] = [
    "solved",
    "infeasible",
    "failed",
    "over_budget",
    "fault",
    "final",
];

/// [`Record::status`] of a tick after a FAULT.
pub const STATUS_FAULT: u8 = 4;

/// [`Record::status`] of the final record of a completed run.
pub const STATUS_FINAL: u8 = 5;

impl Optimizer {
    /// The tick at `t`; when live changes were applied before it, their first step is
    /// bounded ([`StepGuard`]): a tick that steps past the bound has every change of the
    /// tick undone and is solved again without them.
    fn guarded_tick(
        &mut self,
        t: f64,
        tick: u64,
    ) -> Result<fulcrum_core::TickOutcome, fulcrum_core::ControllerError> {
        let applied = self.pending.iter().any(|p| p.event.outcome.is_ok());
        if applied {
            self.before.copy_from(&self.sdot);
        }
        let outcome = self.controller.tick(&self.plan, t, tick, &mut self.sdot)?;
        if !applied {
            return Ok(outcome);
        }
        let joints = self.controller.chain().joints();
        let Some(why) = self
            .guard
            .violation(joints, self.sdot.as_slice(), self.before.as_slice())
        else {
            return Ok(outcome);
        };
        for p in self.pending.iter_mut().rev() {
            if p.event.outcome.is_ok() {
                let r = &p.event.request;
                if let Some(prev) = &p.previous {
                    // The value it replaced validated once: it validates again.
                    let _ = self.controller.set_parameter(&r.task, &r.parameter, prev);
                }
                p.event.outcome = Err(why.clone());
            }
        }
        self.controller.tick(&self.plan, t, tick, &mut self.sdot)
    }

    /// Answers the changes of this tick (the source, the counts, the telemetry).
    fn answer_changes(&mut self) {
        for p in self.pending.drain(..) {
            let e = p.event;
            if let Some(src) = self.changes.as_deref_mut() {
                src.answer(&e);
            }
            if e.outcome.is_ok() {
                self.changes_applied += 1;
            } else {
                self.changes_refused += 1;
            }
            if let Some(tx) = &self.events_tx {
                // Unbounded: never full; it fails only once the run's end has dropped
                // the receiver, and the counts above hold the change anyway.
                let _ = tx.send(e);
            }
        }
    }

    /// Rewrites the record of a tick that began after the servo's FAULT (the servo thread
    /// published it while the tick was being planned): the servo executes nothing of it,
    /// so the row says FAULT and `fault`, and the counts move with it.
    fn mark_fault(&mut self, rec: &mut Record) {
        if rec.status != STATUS_FAULT {
            let counted = &mut self.status_counts[rec.status as usize];
            *counted = counted.saturating_sub(1);
            self.status_counts[STATUS_FAULT as usize] += 1;
            rec.status = STATUS_FAULT;
        }
        rec.state = OperatingState::Fault;
    }

    /// The record of the state the run ended in: the plan after the last tick, the last
    /// measurement, the last tick's task outputs; nothing is solved. `status` is
    /// [`STATUS_FINAL`] after a completed run, [`STATUS_FAULT`] after a FAULT. Its time
    /// is `t` or the last tick's, whichever is later: in real time the last tick may start
    /// more than a period late, after the duration's nominal end.
    fn final_record(
        &mut self,
        t: f64,
        tick: u64,
        measured: &[f64],
        state: OperatingState,
        status: u8,
    ) -> Record {
        let n = self.plan.len();
        let t = t.max(self.last_t);
        // Nothing was solved: a pose the chain cannot give stays NaN, not zero.
        let mut rec = Record {
            gripper_cmd: [f64::NAN; 3],
            gripper_meas: [f64::NAN; 3],
            rotation_cmd: [f64::NAN; 9],
            rotation_meas: [f64::NAN; 9],
            status,
            outputs: self.last_outputs,
            ..Record::empty(t, tick, state)
        };
        rec.setpoint[..n].copy_from_slice(&self.plan);
        rec.measured[..n].copy_from_slice(measured);
        let chain = self.controller.chain_mut();
        // A robot that gives NaN at the final state: the record shows NaN.
        if chain.evaluate(measured).is_ok() {
            let pose = chain.pose(chain.gripper_index());
            let p = pose.translation.vector;
            rec.gripper_meas = [p.x, p.y, p.z];
            rec.rotation_meas = rotation_rows(pose);
            if let Some(f) = self.suture_frame {
                rec.suture_meas = pose_row(chain.pose(f));
            }
        }
        if chain.evaluate(&self.plan).is_ok() {
            commanded_pose(chain, self.suture_frame, &mut rec);
        }
        rec
    }
}

/// The tasks (indices, in task order) whose active rows the records carry: those with
/// inequality rows, cones or bounds, at most [`MAX_ACTIVE_TASKS`].
pub fn active_task_indices(controller: &Controller) -> Vec<usize> {
    (0..controller.tasks().len())
        .filter(|&i| controller.constrains(i))
        .take(MAX_ACTIVE_TASKS)
        .collect()
}

/// Receives telemetry records off the real-time path (CSV writers and the like).
pub trait Sink: Send {
    /// One record.
    fn record(&mut self, r: &Record);
    /// Everything so far to disk (called on a fault and at the end).
    fn flush(&mut self);
    /// The first write that failed, if any: the run stops at it (`Ended::IoError`).
    fn error(&self) -> Option<String> {
        None
    }
    /// A live parameter change, applied or refused, with its tick.
    fn event(&mut self, e: &ChangeEvent) {
        let _ = e;
    }
}

/// A sink borrowed is a sink: a front end with nothing to add passes the reporter on.
impl<S: Sink + ?Sized> Sink for &mut S {
    fn record(&mut self, r: &Record) {
        (**self).record(r);
    }
    fn flush(&mut self) {
        (**self).flush();
    }
    fn error(&self) -> Option<String> {
        (**self).error()
    }
    fn event(&mut self, e: &ChangeEvent) {
        (**self).event(e);
    }
}

/// The signal asking the run to stop, if any (0: none).
fn signalled(stop: &AtomicI32) -> Option<i32> {
    match stop.load(Ordering::Acquire) {
        0 => None,
        s => Some(s),
    }
}

/// The servo cycle to run after cycle `k` ended at `now`: the next one, or, when the loop
/// is already past its deadline (a stall of several periods), the current period's, so
/// that the missed cycles are skipped rather than run back to back (a burst of stale
/// reads and writes helps no drive).
fn next_cycle(k: u64, now: f64, dt: f64) -> u64 {
    let current = (now / dt).floor();
    if current.is_finite() && current > (k + 1) as f64 {
        current as u64
    } else {
        k + 1
    }
}

/// Publishes the servo's operating state to the optimizer, and the time of its fault
/// once it has one.
/// Publishes the servo's state to the optimizer; a new fault with the time it is
/// published, `now`, not the start of the cycle that found it. That is the time the run
/// reports the FAULT at: a tick that starts at or after it reads it after its step and
/// says FAULT, and one that started before it (while the servo was still waiting out a
/// read) says what the servo knew then. Dated at the cycle's start, a tick between the two
/// said ENABLED after the FAULT (issue 18).
fn publish_state(
    servo: &Servo,
    state: &AtomicCell<OperatingState>,
    fault_at: &AtomicCell<f64>,
    now: f64,
) {
    if servo.fault().is_some() && fault_at.load().is_nan() {
        fault_at.store(now);
    }
    state.store(servo.state());
}

/// The overrun watchdog's FAULT message: how many periods, how late, and, when the cause
/// is the machine's scheduling rather than the cycle's own work, the remedy.
fn overrun_message(dt: f64, in_row: u32, since_start: f64, late: f64, fifo: bool) -> String {
    let mut msg = format!(
        "the servo loop overran its {:.1} ms period {in_row} cycles in a row (the last ended \
         {:.2} ms after its start, which was {:.2} ms late)",
        dt * 1e3,
        since_start * 1e3,
        late * 1e3
    );
    if !fifo {
        msg.push_str(
            "; the servo thread runs without real-time priority: grant it SCHED_FIFO \
             ([runtime] servo_priority, run as root or with CAP_SYS_NICE or an rtprio \
             limit) or raise [servo] overruns_to_fault",
        );
    }
    msg
}

/// Locks the process's memory (mlockall) for a real-time run, so that no page fault of
/// the servo's stack or buffers waits on the disk; the reason when it is not done. Only
/// where the lock cannot fail later: with `MCL_FUTURE` under a finite RLIMIT_MEMLOCK a
/// later allocation past the limit would fail, so a process without CAP_IPC_LOCK (not
/// root) and with a finite limit is left unlocked, with a warning naming the remedy.
/// True when locked (the caller unlocks after the loops: a long-lived host, Python,
/// goes on).
fn lock_memory(warnings: &mut Vec<String>) -> bool {
    // SAFETY: getrlimit writes the plain struct; geteuid and mlockall take no pointers.
    unsafe {
        let mut lim: libc::rlimit = std::mem::zeroed();
        let unlimited = libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut lim) == 0
            && lim.rlim_cur == libc::RLIM_INFINITY;
        if !unlimited && libc::geteuid() != 0 {
            warnings.push(format!(
                "memory not locked: RLIMIT_MEMLOCK is {} KiB (a page fault can stall the servo \
                 loop; `ulimit -l unlimited` or run as root to lock it)",
                lim.rlim_cur / 1024
            ));
            return false;
        }
        if libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) != 0 {
            warnings.push(format!(
                "memory not locked: mlockall failed ({})",
                std::io::Error::last_os_error()
            ));
            return false;
        }
    }
    true
}

/// Applies `p` to the calling thread; true when SCHED_FIFO was asked for and granted.
fn apply_policy(name: &str, p: ThreadPolicy, warnings: &mut Vec<String>) -> bool {
    if let Some(cpu) = p.cpu {
        // SAFETY: a zeroed cpu_set_t is valid; CPU_SET and sched_setaffinity on the
        // calling thread (pid 0).
        unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu, &mut set);
            if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
                warnings.push(format!(
                    "{name} loop: cannot pin to CPU {cpu}: {}",
                    std::io::Error::last_os_error()
                ));
            }
        }
    }
    if let Some(prio) = p.fifo_priority {
        // SAFETY: sched_param is plain data; pthread_self is the calling thread.
        unsafe {
            let param = libc::sched_param {
                sched_priority: prio,
            };
            let r = libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param);
            if r != 0 {
                warnings.push(format!(
                    "{name} loop: SCHED_FIFO priority {prio} not permitted ({}); running with normal \
                     scheduling (run as root or grant CAP_SYS_NICE / an rtprio limit)",
                    std::io::Error::from_raw_os_error(r)
                ));
                return false;
            }
            return true;
        }
    }
    false
}

/// Runs the controller and the servo for `config.duration`, feeding `sink`.
/// `start` is the scene's start state (the optimizer's first plan when planning from the
/// setpoint). `stop` is set (to a signal number) by whoever wants the run to end early:
/// the loops see it within one servo cycle. A FAULT, a signal and a failed telemetry write
/// each end the run at once, through the same stop sequence as the end of the duration.
/// `inputs.operator`, when given, is polled and checked before every optimizer tick and
/// handed to the tasks (a `teleop` task turns it into rows); `inputs.changes` are applied
/// between two ticks.
pub fn run(
    controller: Controller,
    mut servo: Servo,
    inputs: Inputs,
    start: &[f64],
    config: RunConfig,
    sink: &mut dyn Sink,
    stop: &AtomicI32,
) -> Result<RunReport, String> {
    let n = start.len();
    let (ratio, servo_ticks) = ticks_of(n, &config)?;
    let n_outputs = controller
        .tasks()
        .iter()
        .map(|t| t.model.shape().outputs.len())
        .sum::<usize>()
        .min(MAX_OUTPUTS);
    let active_tasks = active_task_indices(&controller);
    // The robot starts where it is: the plan is seeded from the first measurement (a
    // simulated backend starts at the scene's start state; a real robot may not be there).
    servo.activate(0.0).map_err(|f| f.message)?;
    let measured0: Vec<f64> = servo.measured().to_vec();
    let mut warnings = start_warnings(&controller, &measured0, start);
    let mut opt = Optimizer::start(controller, &measured0, inputs, &config)?;
    opt.n_outputs = n_outputs;
    opt.active_tasks = active_tasks;
    // Unbounded: changes are rare, each already allocates, and none may go unlogged.
    let (etx, erx) = crossbeam_channel::unbounded::<ChangeEvent>();
    opt.events_tx = Some(etx);
    let (tx, rx) = bounded::<Record>(config.telemetry_capacity.max(1));
    let dropped = AtomicU64::new(0);
    let mut loops = Loops {
        n,
        opt,
        servo,
        config,
        ratio,
        servo_ticks,
        opt_ticks: servo_ticks / ratio,
        stats: [
            LoopStats::new("optimizer", config.optimizer_dt),
            LoopStats::new("servo", config.servo_dt),
        ],
        rx,
        erx,
        dropped,
    };
    let ending = match config.mode {
        Mode::Lockstep => loops.lockstep(&measured0, &tx, sink, stop),
        Mode::Realtime {
            optimizer,
            servo: servo_policy,
        } => loops.realtime(
            &measured0,
            tx,
            sink,
            stop,
            [optimizer, servo_policy],
            &mut warnings,
        )?,
    };
    Ok(loops.stop_and_report(ending, sink, warnings))
}

/// The servo cycles of the run and the servo cycles per optimizer tick, or why the
/// scene's periods cannot run.
fn ticks_of(n: usize, config: &RunConfig) -> Result<(u64, u64), String> {
    if n > MAX_DOF {
        return Err(format!("{n} joints, at most {MAX_DOF}"));
    }
    let ratio = (config.optimizer_dt / config.servo_dt).round() as u64;
    if ratio == 0 || ((ratio as f64) * config.servo_dt - config.optimizer_dt).abs() > 1e-9 {
        return Err(format!(
            "the optimizer period {} s must be a whole multiple of the servo period {} s",
            config.optimizer_dt, config.servo_dt
        ));
    }
    // A whole number of optimizer ticks, and the servo cycles of exactly those: a duration
    // between two ticks rounds to the nearer, in both modes alike.
    let servo_ticks =
        ((config.duration / config.optimizer_dt).round() as u64).saturating_mul(ratio);
    Ok((ratio, servo_ticks))
}

/// A warning for each joint measured away from the scene's start at activation.
fn start_warnings(controller: &Controller, measured0: &[f64], start: &[f64]) -> Vec<String> {
    let mut warnings = Vec::new();
    for (joint, (m, s)) in controller
        .chain()
        .joints()
        .iter()
        .zip(measured0.iter().zip(start))
    {
        if (m - s).abs() > 1e-6 * (1.0 + s.abs()) && (m - s).abs() > 1e-3 {
            warnings.push(format!(
                "joint `{}`: measured {} at activation, the scene's start is {}; planning from the measured state",
                joint.name,
                joint.motion.show(*m),
                joint.motion.show(*s)
            ));
        }
    }
    warnings
}

impl Optimizer {
    /// The optimizer loop at its start: the controller started at the measured state, the
    /// plan seeded from it.
    fn start(
        mut controller: Controller,
        measured0: &[f64],
        inputs: Inputs,
        config: &RunConfig,
    ) -> Result<Self, String> {
        let n = measured0.len();
        controller.start(measured0).map_err(|e| e.to_string())?;
        Ok(Optimizer {
            controller,
            plan: measured0.to_vec(),
            sdot: DVector::zeros(n),
            failures: 0,
            max_failures: config.max_qp_failures.max(1),
            basis: config.basis,
            n_outputs: 0,
            active_tasks: Vec::new(),
            status_counts: [0; 5],
            primary_failures: 0,
            fallback_successes: 0,
            first_primary_failure: None,
            lower_level_failures: 0,
            first_lower_level_failure: None,
            first_failure: None,
            max_violation: f64::NEG_INFINITY,
            check_refused: 0,
            dump_ticks: config.dump_ticks,
            dumps: Vec::new(),
            ticks_run: 0,
            last_t: 0.0,
            last_outputs: [0.0; MAX_OUTPUTS],
            input: inputs.operator,
            tool_frames: inputs.tool_frames,
            suture_frame: inputs.suture_frame,
            changes: inputs.changes,
            pending: Vec::new(),
            guard: config.change_guard,
            before: DVector::zeros(n),
            events_tx: None,
            changes_applied: 0,
            changes_refused: 0,
            dt: config.optimizer_dt,
        })
    }
}

/// How the loops ended: why, when the stop began, and the fault if there was one.
struct Ending {
    ended: Ended,
    end_t: f64,
    fault: Option<Fault>,
}

/// The two loops of a run, their statistics and the telemetry's receiving ends.
struct Loops {
    /// Joints.
    n: usize,
    opt: Optimizer,
    servo: Servo,
    config: RunConfig,
    /// Servo cycles per optimizer tick.
    ratio: u64,
    servo_ticks: u64,
    opt_ticks: u64,
    /// The optimizer's, then the servo's.
    stats: [LoopStats; 2],
    rx: Receiver<Record>,
    erx: Receiver<ChangeEvent>,
    /// Records the full telemetry channel refused.
    dropped: AtomicU64,
}

/// Sends a record without blocking the loop; one the full channel refuses is counted.
fn send(tx: &Sender<Record>, r: Record, dropped: &AtomicU64) {
    if let Err(TrySendError::Full(_)) = tx.try_send(r) {
        dropped.fetch_add(1, Ordering::Relaxed);
    }
}

/// What the real-time loops share: the clock, the latest plan and measurement, and the
/// flags by which each learns how the other ended.
struct Shared<'a> {
    clock: WallClock,
    latest: AtomicCell<Segment>,
    measured: AtomicCell<Segment>,
    servo_state: AtomicCell<OperatingState>,
    /// The caller's flag (a signal number).
    signal: &'a AtomicI32,
    /// The loops' own "abort" flag (the servo ended early: a fault, a signal, a failed
    /// write), on which the optimizer stops at once; a servo that ran its whole duration
    /// does not set it, so the optimizer still runs its last tick (with equal periods both
    /// loops wake at the same last deadline, and the optimizer used to lose that race).
    stop: AtomicBool,
    /// The loops that have returned; the telemetry drains until both have.
    loops_done: std::sync::atomic::AtomicUsize,
    opt_fault: AtomicCell<bool>,
    /// Set by the telemetry thread at the first failed write.
    io_failed: AtomicBool,
    servo_end: AtomicCell<f64>,
    /// When the servo faulted (NaN: not yet), stored the moment it happens: a tick that
    /// starts after it must say FAULT even when it read the servo's state before the
    /// servo thread published it.
    fault_at: AtomicCell<f64>,
}

impl Loops {
    /// The loops stepped inline on this thread in a fixed order, on the virtual clock
    /// (the same loop bodies the real-time threads run; docs/runtime.md).
    fn lockstep(
        &mut self,
        measured0: &[f64],
        tx: &Sender<Record>,
        sink: &mut dyn Sink,
        stop: &AtomicI32,
    ) -> Ending {
        let config = self.config;
        let ratio = self.ratio;
        let (opt, servo, dropped) = (&mut self.opt, &mut self.servo, &self.dropped);
        let [opt_stats, servo_stats] = &mut self.stats;
        let mut fault: Option<Fault> = None;
        let mut ended = Ended::Completed;
        let mut end_t = 0.0;
        let clock = VirtualClock::new();
        let mut segment = Segment::hold(measured0, 0.0, config.optimizer_dt);
        for k in 0..self.servo_ticks {
            let t = k as f64 * config.servo_dt;
            clock.set(t);
            end_t = t;
            if let Some(sig) = signalled(stop) {
                ended = Ended::asked(sig);
                break;
            }
            if k % ratio == 0 {
                // The optimizer's time from its own tick count (k·ΔT_servo drifts from
                // tick·ΔT in the last bits).
                let t_opt = (k / ratio) as f64 * config.optimizer_dt;
                match opt.step(t_opt, k / ratio, servo.measured(), servo.state()) {
                    Ok((seg, rec)) => {
                        segment = seg;
                        send(tx, rec, dropped);
                    }
                    Err((f, rec)) => {
                        if let Some(rec) = rec {
                            send(tx, rec, dropped);
                        }
                        if fault.is_none() {
                            fault = Some(f);
                        }
                        segment = Segment::hold(servo.measured(), t, config.optimizer_dt);
                    }
                }
                opt_stats.record(clock.wait_until(t), false);
            }
            if fault.is_some() && servo.state() != OperatingState::Fault {
                // An optimizer fault stops the servo as well.
                let msg = fault
                    .as_ref()
                    .map(|f| f.message.clone())
                    .unwrap_or_default();
                servo.force_fault(t, msg);
            }
            servo.step(t, &segment);
            servo_stats.record(0.0, false);
            if fault.is_none() {
                if let Some(f) = servo.fault() {
                    fault = Some(f.clone());
                }
            }
            for r in self.rx.try_iter() {
                sink.record(&r);
            }
            for e in self.erx.try_iter() {
                sink.event(&e);
            }
            if let Some(e) = sink.error() {
                ended = Ended::IoError(e);
                break;
            }
            if fault.is_some() {
                // The FAULT cycle commanded zero motion; the run ends here (the stop
                // sequence below), not at the end of the duration.
                ended = Ended::Fault;
                break;
            }
        }
        Ending {
            ended,
            end_t,
            fault,
        }
    }

    /// The optimizer and the servo on threads of their own against the wall clock, the
    /// telemetry on this one.
    fn realtime(
        &mut self,
        measured0: &[f64],
        tx: Sender<Record>,
        sink: &mut dyn Sink,
        signal: &AtomicI32,
        [optimizer, servo_policy]: [ThreadPolicy; 2],
        warnings: &mut Vec<String>,
    ) -> Result<Ending, String> {
        let config = self.config;
        let locked = lock_memory(warnings);
        let shared = Shared {
            clock: WallClock::new(),
            latest: AtomicCell::new(Segment::hold(measured0, 0.0, config.optimizer_dt)),
            measured: AtomicCell::new(Segment::hold(self.servo.measured(), 0.0, 0.0)),
            servo_state: AtomicCell::new(OperatingState::Enabled),
            signal,
            stop: AtomicBool::new(false),
            loops_done: std::sync::atomic::AtomicUsize::new(0),
            opt_fault: AtomicCell::new(false),
            io_failed: AtomicBool::new(false),
            servo_end: AtomicCell::new(0.0f64),
            fault_at: AtomicCell::new(f64::NAN),
        };
        let mut opt_result: Option<Fault> = None;
        let mut w_opt = Vec::new();
        let mut w_servo = Vec::new();
        let (n, opt_ticks, servo_ticks) = (self.n, self.opt_ticks, self.servo_ticks);
        let rx2: Receiver<Record> = self.rx.clone();
        {
            let Loops {
                opt,
                servo,
                stats: [opt_stats, servo_stats],
                dropped,
                erx,
                ..
            } = self;
            let optimizer_loop = OptimizerLoop {
                opt,
                stats: opt_stats,
                result: &mut opt_result,
                warnings: &mut w_opt,
                tx: tx.clone(),
                policy: optimizer,
            };
            let servo_loop = ServoLoop {
                servo,
                stats: servo_stats,
                warnings: &mut w_servo,
                policy: servo_policy,
            };
            let (shared, dropped) = (&shared, &*dropped);
            crossbeam_utils::thread::scope(|s| {
                s.spawn(move |_| optimizer_loop.run(shared, dropped, &config, opt_ticks, n));
                s.spawn(move |_| servo_loop.run(shared, dropped, &config, servo_ticks));
                // Telemetry on this thread: drain until both loops are done.
                drop(tx);
                drain(shared, sink, &rx2, erx);
            })
            .map_err(|_| "a loop thread panicked".to_string())?;
        }
        for r in self.rx.try_iter() {
            sink.record(&r);
        }
        warnings.extend(w_opt);
        warnings.extend(w_servo);
        if locked {
            // SAFETY: no arguments; undoes this run's mlockall.
            unsafe { libc::munlockall() };
        }
        Ok(self.realtime_ending(opt_result, &shared, sink))
    }

    /// How the real-time loops ended: the first fault (the optimizer's, else the servo's
    /// as the run learnt of it), a failed or overrun sink, a signal, or the duration.
    fn realtime_ending(
        &self,
        opt_result: Option<Fault>,
        shared: &Shared,
        sink: &mut dyn Sink,
    ) -> Ending {
        let (config, signal) = (self.config, shared.signal);
        let fault = opt_result.or_else(|| {
            // The servo's fault at the time the run learnt of it (`publish_state`).
            self.servo.fault().cloned().map(|mut f| {
                let published = shared.fault_at.load();
                if published.is_finite() {
                    f.t = f.t.max(published);
                }
                f
            })
        });
        // The stop began with the fault, never before it.
        let end_t = shared
            .servo_end
            .load()
            .max(fault.as_ref().map_or(0.0, |f| f.t));
        let lost = self.dropped.load(Ordering::Relaxed);
        let ended = if fault.is_some() {
            Ended::Fault
        } else if let Some(e) = sink.error() {
            Ended::IoError(e)
        } else if lost > 0 {
            // Nothing logged may be lost: a sink that cannot keep up ends the run.
            Ended::IoError(format!(
                "the telemetry sink could not keep up: {lost} records dropped (a full \
                 channel of {} records)",
                config.telemetry_capacity
            ))
        } else if let Some(sig) = signalled(signal) {
            Ended::asked(sig)
        } else {
            Ended::Completed
        };
        Ending {
            ended,
            end_t,
            fault,
        }
    }

    /// The stop sequence, the same for every ending (zero motion, torque off, logs out),
    /// then the run's report.
    fn stop_and_report(
        mut self,
        mut ending: Ending,
        sink: &mut dyn Sink,
        warnings: Vec<String>,
    ) -> RunReport {
        // Deactivation comes before the flush, so a slow or full disk cannot keep the
        // drives on.
        let servo = &mut self.servo;
        servo.stop(ending.end_t);
        let deactivation = servo.deactivate();
        for r in self.rx.try_iter() {
            sink.record(&r);
        }
        for e in self.erx.try_iter() {
            sink.event(&e);
        }
        let opt = &mut self.opt;
        if ending.ended == Ended::Completed {
            // The state the run ends in, after its last tick (the kinematic simulation's
            // last row): the duration's end, nothing solved.
            let t = self.opt_ticks as f64 * self.config.optimizer_dt;
            let rec = opt.final_record(
                t,
                self.opt_ticks,
                servo.measured(),
                servo.state(),
                STATUS_FINAL,
            );
            sink.record(&rec);
        } else if ending.ended == Ended::Fault {
            // The state a FAULT left the robot in, at the stop's start: the last row of the
            // trajectory says FAULT (the tick that faulted was planned while ENABLED).
            let state = OperatingState::Fault;
            let (t, ticks) = (ending.end_t, opt.ticks_run);
            let rec = opt.final_record(t, ticks, servo.measured(), state, STATUS_FAULT);
            sink.record(&rec);
        }
        sink.flush();
        if ending.ended == Ended::Completed {
            if let Some(e) = sink.error() {
                ending.ended = Ended::IoError(e);
            }
        }
        self.report(ending, deactivation, warnings)
    }

    /// What the run did, for the summary.
    fn report(
        mut self,
        ending: Ending,
        deactivation: Result<u32, String>,
        warnings: Vec<String>,
    ) -> RunReport {
        let (opt, servo, n) = (&mut self.opt, &self.servo, self.n);
        let [opt_stats, servo_stats] = self.stats;
        RunReport {
            ended: ending.ended,
            end_t: ending.end_t,
            deactivation,
            stats: vec![opt_stats, servo_stats],
            dropped: self.dropped.load(Ordering::Relaxed),
            fault: ending.fault.or_else(|| servo.fault().cloned()),
            warnings,
            stale_cycles: servo.stale_cycles,
            refused_cycles: servo.refused_cycles,
            max_tracking_error: servo.max_tracking_error[..n].to_vec(),
            status_counts: opt.status_counts,
            primary_failures: opt.primary_failures,
            fallback_successes: opt.fallback_successes,
            first_primary_failure: opt.first_primary_failure.clone(),
            lower_level_failures: opt.lower_level_failures,
            first_lower_level_failure: opt.first_lower_level_failure.clone(),
            first_failure: opt.first_failure.clone(),
            max_violation: opt.max_violation,
            check_refused: opt.check_refused,
            dumps: std::mem::take(&mut opt.dumps),
            optimizer_ticks: self.opt_ticks,
            ticks_run: opt.ticks_run,
            input: opt
                .input
                .as_ref()
                .map(|op| (op.name().to_string(), op.counts_of(0))),
            input_tools: opt.input.as_ref().map_or_else(Vec::new, |op| {
                if op.tools() > 1 {
                    (0..op.tools()).map(|k| op.counts_of(k)).collect()
                } else {
                    Vec::new()
                }
            }),
            changes_applied: opt.changes_applied,
            changes_refused: opt.changes_refused,
            levels_at_end: opt.controller.level_report(&opt.sdot),
        }
    }
}

/// The optimizer's thread: its loop and what it hands back.
struct OptimizerLoop<'a> {
    opt: &'a mut Optimizer,
    stats: &'a mut LoopStats,
    /// The first fault (the one reported, as in lockstep).
    result: &'a mut Option<Fault>,
    warnings: &'a mut Vec<String>,
    tx: Sender<Record>,
    policy: ThreadPolicy,
}

impl OptimizerLoop<'_> {
    fn run(self, shared: &Shared, dropped: &AtomicU64, config: &RunConfig, ticks: u64, n: usize) {
        let OptimizerLoop {
            opt,
            stats,
            result,
            warnings,
            tx,
            policy,
        } = self;
        let clock = &shared.clock;
        apply_policy("optimizer", policy, warnings);
        for k in 0..ticks {
            let deadline = k as f64 * config.optimizer_dt;
            let late = clock.wait_until(deadline);
            if shared.stop.load(Ordering::Acquire) {
                break;
            }
            let m = shared.measured.load();
            let state = shared.servo_state.load();
            let t = clock.now();
            match opt.step(t, k, &m.s0[..n], state) {
                Ok((seg, mut rec)) => {
                    shared.latest.store(seg);
                    if shared.fault_at.load() <= t {
                        opt.mark_fault(&mut rec);
                    }
                    send(&tx, rec, dropped);
                }
                Err((f, rec)) => {
                    if let Some(rec) = rec {
                        send(&tx, rec, dropped);
                    }
                    // The first fault is the one reported (as in lockstep).
                    if result.is_none() {
                        *result = Some(f);
                    }
                    shared.opt_fault.store(true);
                }
            }
            let end = clock.now();
            let overran = end > deadline + config.optimizer_dt;
            stats.record(late, overran);
            stats.behind_max = stats.behind_max.max(end - deadline);
        }
        shared.loops_done.fetch_add(1, Ordering::AcqRel);
    }
}

/// The servo's thread: its loop, with the overrun watchdog.
struct ServoLoop<'a> {
    servo: &'a mut Servo,
    stats: &'a mut LoopStats,
    warnings: &'a mut Vec<String>,
    policy: ThreadPolicy,
}

impl ServoLoop<'_> {
    fn run(self, shared: &Shared, dropped: &AtomicU64, config: &RunConfig, ticks: u64) {
        let ServoLoop {
            servo,
            stats,
            warnings,
            policy,
        } = self;
        let (clock, servo_state, fault_at) = (&shared.clock, &shared.servo_state, &shared.fault_at);
        let servo_policy_granted = apply_policy("servo", policy, warnings);
        let mut overruns_in_row = 0u32;
        let mut early = false;
        let mut k = 0u64;
        while k < ticks {
            let deadline = k as f64 * config.servo_dt;
            let late = clock.wait_until(deadline);
            shared.servo_end.store(clock.now());
            if signalled(shared.signal).is_some()
                || shared.io_failed.load(Ordering::Acquire)
                || dropped.load(Ordering::Relaxed) > 0
            {
                early = true;
                break;
            }
            if shared.opt_fault.load() && servo.state() != OperatingState::Fault {
                servo.force_fault(deadline, "optimizer fault".into());
                publish_state(servo, servo_state, fault_at, clock.now());
            }
            let seg = shared.latest.load();
            servo.step(clock.now(), &seg);
            shared
                .measured
                .store(Segment::hold(servo.measured(), deadline, 0.0));
            publish_state(servo, servo_state, fault_at, clock.now());
            let now = clock.now();
            let next = next_cycle(k, now, config.servo_dt);
            let missed = next - k - 1;
            let overran = now > deadline + config.servo_dt;
            stats.record(late, overran);
            stats.missed += missed;
            stats.behind_max = stats.behind_max.max(now - deadline);
            // Cycles, not periods: a cycle that cannot keep its period (a read blocking
            // 5 ms each time) faults at the count; one stall of the machine, however long,
            // is one late cycle, its skipped periods counted as `missed` (and the silence
            // watchdog still measures the backend's own silence in seconds).
            overruns_in_row = if overran { overruns_in_row + 1 } else { 0 };
            if overruns_in_row >= config.max_overruns.max(1)
                && servo.state() != OperatingState::Fault
            {
                servo.force_fault(
                    now,
                    overrun_message(
                        config.servo_dt,
                        overruns_in_row,
                        now - deadline,
                        late,
                        servo_policy_granted,
                    ),
                );
                publish_state(servo, servo_state, fault_at, clock.now());
            }
            if servo.state() == OperatingState::Fault {
                // Zero motion was commanded in this cycle; end the run.
                early = true;
                break;
            }
            k = next;
        }
        if early {
            shared.stop.store(true, Ordering::Release);
        }
        shared.loops_done.fetch_add(1, Ordering::AcqRel);
    }
}

/// The telemetry of a real-time run, on the caller's thread: records and change events
/// to the sink until both loops are done; the first failed write is flagged to the servo.
fn drain(shared: &Shared, sink: &mut dyn Sink, rx: &Receiver<Record>, erx: &Receiver<ChangeEvent>) {
    loop {
        for e in erx.try_iter() {
            sink.event(&e);
        }
        match rx.recv_timeout(std::time::Duration::from_millis(20)) {
            Ok(r) => {
                sink.record(&r);
                if !shared.io_failed.load(Ordering::Relaxed) && sink.error().is_some() {
                    shared.io_failed.store(true, Ordering::Release);
                }
            }
            Err(crossbeam_channel::RecvTimeoutError::Timeout) => {
                if shared.loops_done.load(Ordering::Acquire) == 2 && rx.is_empty() {
                    break;
                }
            }
            Err(crossbeam_channel::RecvTimeoutError::Disconnected) => break,
        }
    }
}
