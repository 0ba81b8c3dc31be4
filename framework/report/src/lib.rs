//! The outputs of a run, all made from one stream: the telemetry records the runtime
//! hands its [`Sink`]. [`Reporter`] is that sink: it writes the primary log (run.mcap),
//! exports the trajectory and the solve times as CSV in whole rows, and keeps the run's
//! figures in fixed memory (drift, rotation, joint excursions, decimated series for the
//! plots, a solve-time histogram). When the run has ended, [`Reporter::finish`] closes the
//! log and [`summary`] turns the figures and the runtime's [`RunReport`] into
//! summary.json; [`plots::write_plots`] draws them.
//!
//! Over the ideal backend (a kinematic simulation) measured = commanded by construction,
//! so the outputs show the commanded figures only; over any other backend they show both,
//! and the headline drift is the measured one (encoders and forward kinematics, the
//! paper's Fig. 11).

pub mod from_log;
pub mod plots;
pub mod rows;

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};

use fulcrum_core::Motion;
use fulcrum_host::loader::ParamValue;
use fulcrum_launch::{BackendInfo, Launch};
use fulcrum_log::{RunLog, TickLog};
use fulcrum_runtime::runner::{STATUS_FAULT, STATUS_FINAL, STATUS_NAMES};
use fulcrum_runtime::{Decimated, Ended, Histogram, Record, RunReport, Sink};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use serde_json::{json, Map, Value};

pub use plots::write_plots;
pub use rows::{write_atomically, OutDir, RowWriter};

/// Points kept for the plots: between this and twice this, evenly spaced over the run
/// (a 90 s run at 100 Hz keeps all of its 9001 rows).
pub const PLOT_POINTS: usize = 10_000;

/// The trajectory.csv header: `t`, the joints, the gripper position and drift,
/// `active_rows`, `status`, then `extra` columns (e.g. the operating state), then the task
/// outputs as `TASK.OUTPUT`.
pub fn trajectory_header(
    joints: &[(String, Motion)],
    extra: &[&str],
    outputs: &[String],
) -> Vec<String> {
    let mut header = vec!["t".to_string()];
    header.extend(joints.iter().map(|(j, _)| j.clone()));
    header.extend(
        [
            "gx",
            "gy",
            "gz",
            "drift_x",
            "drift_y",
            "drift_z",
            "drift",
            "active_rows",
            "status",
        ]
        .iter()
        .chain(extra)
        .map(|s| s.to_string()),
    );
    header.extend(outputs.iter().cloned());
    header
}

/// Signed angle of `r_rel` about `axis` (the twist part of a swing-twist decomposition).
pub fn twist_angle(r_rel: &Matrix3<f64>, axis: &Vector3<f64>) -> f64 {
    let q = UnitQuaternion::from_matrix(r_rel);
    let v = Vector3::new(q.i, q.j, q.k);
    2.0 * axis.dot(&v).atan2(q.w)
}

fn matrix(r: &[f64; 9]) -> Matrix3<f64> {
    Matrix3::new(r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8])
}

/// The rotation of the gripper about its start z axis, unwrapped over the run.
struct Rotation {
    r0: Matrix3<f64>,
    axis0: Vector3<f64>,
    prev: f64,
    angle: f64,
}

impl Rotation {
    fn new(r0: Matrix3<f64>) -> Self {
        Rotation {
            r0,
            axis0: r0.column(2).into_owned(),
            prev: 0.0,
            angle: 0.0,
        }
    }
    fn add(&mut self, r: &Matrix3<f64>) {
        // A pose the robot could not evaluate (NaN) adds nothing; `from_matrix` below
        // iterates until it converges, which NaN never does.
        if !r.iter().all(|x| x.is_finite()) {
            return;
        }
        let tw = twist_angle(&(r * self.r0.transpose()), &self.axis0);
        let mut d = tw - self.prev;
        if d > std::f64::consts::PI {
            d -= std::f64::consts::TAU;
        } else if d < -std::f64::consts::PI {
            d += std::f64::consts::TAU;
        }
        self.angle += d;
        self.prev = tw;
    }
}

/// What the outputs look like.
#[derive(Clone, Debug)]
pub struct Layout {
    /// Scene name.
    pub scene: String,
    /// The joints, name and kind, in state order.
    pub joints: Vec<(String, Motion)>,
    /// The task outputs the records carry.
    pub outputs: Vec<String>,
    /// Whether the measured columns and channels are written (false over the ideal
    /// backend, where they equal the commanded ones).
    pub measured: bool,
    /// The run's optimizer ticks, for a progress bar on a terminal (`None`: no bar).
    pub progress: Option<u64>,
    /// The tools of a scene whose `[input]` drives several (their commands are logged
    /// each with its tool); empty for one stream.
    pub input_tools: Vec<String>,
}

impl Layout {
    /// The layout of a prepared run.
    pub fn of(scene: &str, launch: &Launch) -> Self {
        let ticks = (launch.config.duration / launch.config.optimizer_dt).round() as u64;
        Layout {
            scene: scene.to_string(),
            joints: launch.joints.clone(),
            outputs: launch.outputs.clone(),
            measured: !launch.backend.ideal,
            progress: std::io::stderr().is_terminal().then_some(ticks),
            input_tools: launch.input_tools.clone(),
        }
    }
}

/// The run's figures, in fixed memory whatever its length.
pub struct Figures {
    /// Largest |drift| from the measured state, m.
    pub max_drift_measured: f64,
    /// Largest |drift| from the commanded state, m.
    pub max_drift_commanded: f64,
    /// Per joint, the lowest and highest setpoint (the excursion, exactly).
    pub lo: Vec<f64>,
    /// Highest setpoints.
    pub hi: Vec<f64>,
    rot_cmd: Option<Rotation>,
    rot_meas: Option<Rotation>,
    /// Decimated series for the plots: the setpoints, then the drift (measured, or
    /// commanded over the ideal backend).
    pub series: Decimated,
    /// Solve times of the ticks solved (µs).
    pub solve: Histogram,
    /// The last record's setpoint (the run's final state when it completed).
    pub last_setpoint: Vec<f64>,
    /// Records seen.
    pub records: u64,
    /// The first live parameter changes (at most [`MAX_SUMMARY_CHANGES`]).
    pub changes: Vec<Value>,
}

impl Figures {
    /// Rotation of the gripper about its start z axis from the commanded state, rad.
    pub fn rotation_commanded(&self) -> f64 {
        self.rot_cmd.as_ref().map_or(0.0, |r| r.angle)
    }
    /// The same from the measured state, rad.
    pub fn rotation_measured(&self) -> f64 {
        self.rot_meas.as_ref().map_or(0.0, |r| r.angle)
    }
}

/// The telemetry sink of a run: the log, the CSV exports, the figures.
pub struct Reporter {
    layout: Layout,
    out: PathBuf,
    traj: RowWriter,
    timing: RowWriter,
    log: RunLog,
    p0: Option<Vector3<f64>>,
    /// The figures so far.
    pub figures: Figures,
    row: Vec<f64>,
    line: String,
    error: Option<String>,
}

impl Reporter {
    /// Creates the log and the CSV files in `out` and writes their headers.
    pub fn create(out: &Path, layout: Layout) -> Result<Self, String> {
        let open = |name: &str| RowWriter::create(&out.join(name));
        let mut traj = open("trajectory.csv")?;
        let mut timing = open("timing.csv")?;
        let extra: &[&str] = if layout.measured {
            &["operating_state"]
        } else {
            &[]
        };
        let mut header = trajectory_header(&layout.joints, extra, &layout.outputs);
        if layout.measured {
            header.extend(layout.joints.iter().map(|(j, _)| format!("measured_{j}")));
            header.extend(
                [
                    "measured_drift_x",
                    "measured_drift_y",
                    "measured_drift_z",
                    "measured_drift",
                ]
                .map(String::from),
            );
        }
        let io = |name: &str, e: std::io::Error| format!("{}: {e}", out.join(name).display());
        writeln!(traj, "{}", header.join(",")).map_err(|e| io("trajectory.csv", e))?;
        // Wall-clock times go to their own file: trajectory.csv holds only what the run
        // computed, so two lockstep runs of a scene give byte-identical trajectories.
        writeln!(timing, "t,kinematics_us,assembly_us,solve_us")
            .map_err(|e| io("timing.csv", e))?;
        let log = RunLog::create(
            &out.join(fulcrum_log::FILE_NAME),
            fulcrum_log::Layout {
                joints: layout.joints.iter().map(|(j, _)| j.clone()).collect(),
                joint_units: layout
                    .joints
                    .iter()
                    .map(|(_, m)| m.unit().to_string())
                    .collect(),
                outputs: layout.outputs.clone(),
                measured: layout.measured,
                scene: layout.scene.clone(),
            },
        )?;
        let n = layout.joints.len();
        Ok(Reporter {
            figures: Figures {
                max_drift_measured: 0.0,
                max_drift_commanded: 0.0,
                lo: vec![f64::INFINITY; n],
                hi: vec![f64::NEG_INFINITY; n],
                rot_cmd: None,
                rot_meas: None,
                series: Decimated::new(n + 3, PLOT_POINTS),
                solve: Histogram::new(),
                last_setpoint: Vec::with_capacity(n),
                records: 0,
                changes: Vec::new(),
            },
            layout,
            out: out.to_path_buf(),
            traj,
            timing,
            log,
            p0: None,
            row: Vec::with_capacity(n + 3),
            line: String::with_capacity(1024),
            error: None,
        })
    }

    /// The layout.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// Closes the log: the fault (if any) or the final operating state, then the footer.
    /// Returns the first error of the run's writing, if any.
    pub fn finish(&mut self, report: &RunReport) -> Option<String> {
        if self.layout.progress.is_some() {
            // Never a panic: the terminal may be gone (SIGHUP) while the run stops.
            let _ = writeln!(std::io::stderr());
        }
        let closed = match &report.fault {
            Some(f) => self.log.fault(f.t, &f.message),
            None => self
                .log
                .state(report.end_t, "DISABLED", report.ended.name()),
        }
        .and_then(|_| match &report.deactivation {
            // The drives may still hold torque: the log says so, as a fault.
            Err(e) => self.log.fault(report.end_t, e),
            Ok(_) => Ok(()),
        })
        .and_then(|_| self.log.finish());
        if let Err(e) = closed {
            self.error.get_or_insert(e);
        }
        self.error.clone()
    }

    /// Logs the operator's commands that arrived for this record: one stream's as it
    /// arrived, or each tool's, named.
    fn log_input(&mut self, r: &Record) -> Result<(), String> {
        let mut put = |c: &fulcrum_core::OperatorCommand, tool: Option<&str>| {
            let entry = fulcrum_log::Command {
                twist: &c.twist,
                frame: c.frame.name(),
                clutch: c.clutch,
                deadman: c.deadman,
                tool,
            };
            self.log.input(r.t, r.tick, &entry)
        };
        if self.layout.input_tools.is_empty() {
            return r.command.as_ref().map_or(Ok(()), |c| put(c, None));
        }
        for (k, tool) in self.layout.input_tools.iter().enumerate() {
            if let Some(c) = r.tool_inputs.get(k).and_then(|(_, c)| c.as_ref()) {
                put(c, Some(tool))?;
            }
        }
        Ok(())
    }

    fn fail(&mut self, name: &str, e: std::io::Error) {
        if self.error.is_none() {
            self.error = Some(format!("{}: {e}", self.out.join(name).display()));
        }
    }
}

impl Sink for Reporter {
    fn record(&mut self, r: &Record) {
        use std::fmt::Write as _;
        let n = self.layout.joints.len();
        let k = self.layout.outputs.len();
        let gm = Vector3::from(r.gripper_meas);
        let gc = Vector3::from(r.gripper_cmd);
        if self.p0.is_none() && gm.iter().all(|x| x.is_finite()) {
            self.p0 = Some(gm);
        }
        let p0 = self.p0.unwrap_or(gm);
        let dm = gm - p0;
        let dc = gc - p0;
        let f = &mut self.figures;
        f.records += 1;
        f.max_drift_measured = f.max_drift_measured.max(dm.norm());
        f.max_drift_commanded = f.max_drift_commanded.max(dc.norm());
        let (rc, rm) = (matrix(&r.rotation_cmd), matrix(&r.rotation_meas));
        if rm.iter().all(|x| x.is_finite()) {
            f.rot_meas.get_or_insert_with(|| Rotation::new(rm));
            f.rot_cmd.get_or_insert_with(|| Rotation::new(rm));
        }
        if let Some(x) = f.rot_cmd.as_mut() {
            x.add(&rc);
        }
        if let Some(x) = f.rot_meas.as_mut() {
            x.add(&rm);
        }
        let status = STATUS_NAMES[r.status as usize];
        let line = &mut self.line;
        line.clear();
        let _ = write!(line, "{}", r.t);
        for v in &r.setpoint[..n] {
            let _ = write!(line, ",{v}");
        }
        let _ = write!(
            line,
            ",{},{},{},{},{},{},{},{},{status}",
            gc.x,
            gc.y,
            gc.z,
            dc.x,
            dc.y,
            dc.z,
            dc.norm(),
            r.active_rows
        );
        if self.layout.measured {
            let _ = write!(line, ",{}", r.state.name());
        }
        for v in &r.outputs[..k] {
            let _ = write!(line, ",{v}");
        }
        if self.layout.measured {
            for v in &r.measured[..n] {
                let _ = write!(line, ",{v}");
            }
            let _ = write!(line, ",{},{},{},{}", dm.x, dm.y, dm.z, dm.norm());
        }
        line.push('\n');
        if let Err(e) = self.traj.write_all(line.as_bytes()) {
            self.fail("trajectory.csv", e);
        }
        let solved_or_held = r.status != STATUS_FINAL && r.status != STATUS_FAULT;
        if r.status != STATUS_FINAL {
            if let Err(e) = writeln!(
                self.timing,
                "{},{:.3},{:.3},{:.3}",
                r.t, r.kinematics_us, r.assembly_us, r.solve_us
            ) {
                self.fail("timing.csv", e);
            }
        }
        let logged = self.log.state(r.t, r.state.name(), "").and_then(|_| {
            self.log.tick(&TickLog {
                t: r.t,
                tick: r.tick,
                commanded: &r.setpoint[..n],
                measured: self.layout.measured.then_some(&r.measured[..n]),
                gripper: r.gripper_cmd,
                drift: [dc.x, dc.y, dc.z],
                gripper_measured: self
                    .layout
                    .measured
                    .then_some((r.gripper_meas, [dm.x, dm.y, dm.z])),
                status,
                active_rows: r.active_rows,
                solve_us: r.solve_us,
                outputs: &r.outputs[..k],
            })
        });
        let logged = logged.and_then(|_| self.log_input(r));
        if let Err(e) = logged {
            self.error.get_or_insert(e);
        }
        let f = &mut self.figures;
        for j in 0..n {
            f.lo[j] = f.lo[j].min(r.setpoint[j]);
            f.hi[j] = f.hi[j].max(r.setpoint[j]);
        }
        f.last_setpoint.clear();
        f.last_setpoint.extend_from_slice(&r.setpoint[..n]);
        self.row.clear();
        self.row.extend_from_slice(&r.setpoint[..n]);
        let d = if self.layout.measured { dm } else { dc };
        self.row.extend_from_slice(d.as_slice());
        f.series.push(r.t, &self.row);
        if solved_or_held {
            f.solve.add(r.solve_us);
        }
        if let Some(total) = self.layout.progress {
            if r.tick.is_multiple_of((total / 100).max(1)) || r.status == STATUS_FINAL {
                let frac = (r.tick as f64 / total.max(1) as f64).min(1.0);
                let bar = (frac * 40.0) as usize;
                let _ = write!(
                    std::io::stderr(),
                    "\r[{}{}] {:>3.0}%  tick {}/{total}",
                    "=".repeat(bar),
                    " ".repeat(40 - bar),
                    frac * 100.0,
                    r.tick
                );
            }
        }
    }
    fn flush(&mut self) {
        if let Err(e) = self.traj.flush() {
            self.fail("trajectory.csv", e);
        }
        if let Err(e) = self.timing.flush() {
            self.fail("timing.csv", e);
        }
    }
    fn error(&self) -> Option<String> {
        self.error.clone()
    }
    fn event(&mut self, e: &fulcrum_runtime::ChangeEvent) {
        let (applied, result) = match &e.outcome {
            Ok(v) => (true, v.as_str()),
            Err(why) => (false, why.as_str()),
        };
        if let Err(err) = self.log.event(
            e.t,
            e.tick,
            &e.request.task,
            &e.request.parameter,
            &e.request.value,
            applied,
            result,
        ) {
            self.error.get_or_insert(err);
        }
        // The first ones for the summary; all of them are in the log.
        if self.figures.changes.len() < MAX_SUMMARY_CHANGES {
            self.figures.changes.push(json!({
                "tick": e.tick, "t": e.t, "task": e.request.task, "parameter": e.request.parameter,
                "value": e.request.value, "applied": applied, "result": result,
            }));
        }
    }
}

/// Changes listed in summary.json (all are in run.mcap's `/events`).
pub const MAX_SUMMARY_CHANGES: usize = 100;

/// A validated parameter as JSON.
pub fn param_json(v: &ParamValue) -> Value {
    match v {
        ParamValue::Number(x) => json!(x),
        ParamValue::Integer(x) => json!(x),
        ParamValue::Bool(x) => json!(x),
        ParamValue::Text(x) | ParamValue::Frame(_, x) => json!(x),
        ParamValue::Frames(_, names) => json!(names),
        ParamValue::Vector(x) => json!(x),
    }
}

/// The signal's name (`SIGHUP`), or its number for one that does not stop a run.
pub fn signal_name(s: i32) -> String {
    let known = [
        (libc::SIGHUP, "SIGHUP"),
        (libc::SIGINT, "SIGINT"),
        (libc::SIGQUIT, "SIGQUIT"),
        (libc::SIGTERM, "SIGTERM"),
        (libc::SIGUSR1, "SIGUSR1"),
        (libc::SIGUSR2, "SIGUSR2"),
        (libc::SIGPIPE, "SIGPIPE"),
        (libc::SIGALRM, "SIGALRM"),
        (libc::SIGXCPU, "SIGXCPU"),
        (libc::SIGXFSZ, "SIGXFSZ"),
        (libc::SIGVTALRM, "SIGVTALRM"),
        (libc::SIGPROF, "SIGPROF"),
        (libc::SIGIO, "SIGIO"),
        (libc::SIGPWR, "SIGPWR"),
    ];
    known
        .iter()
        .find(|(n, _)| *n == s)
        .map_or_else(|| format!("signal {s}"), |(_, name)| (*name).to_string())
}

/// Why a run ended, for the summary (`null` when it completed and its drives went off).
/// A failed deactivation is said whatever ended the run: the drives may still hold torque.
pub fn ended_reason(
    ended: &Ended,
    fault: Option<&str>,
    out: &Path,
    deactivation: &Result<u32, String>,
) -> Value {
    let stop = match deactivation {
        Ok(_) => "stopped, drives deactivated".to_string(),
        Err(e) => format!("stopped, but the drives were not confirmed off: {e}"),
    };
    let reason = match ended {
        Ended::Completed => None,
        Ended::Fault => Some(fault.unwrap_or("FAULT").to_string()),
        Ended::Signal(s) => Some(format!("{} received; {stop}", signal_name(*s))),
        Ended::IoError(e) => Some(format!("writing the logs in {}: {e}", out.display())),
        Ended::Stopped => Some(format!("the operator asked to stop; {stop}")),
    };
    match (reason, deactivation) {
        (Some(r), Err(e)) if !r.contains(e.as_str()) => json!(format!("{r}; {e}")),
        (Some(r), _) => json!(r),
        (None, Err(e)) => json!(e),
        (None, Ok(_)) => Value::Null,
    }
}

/// The process's peak resident set so far, bytes, for the summary: the figure that shows
/// a run's memory does not grow with its length. On Linux the high-water mark of this
/// program's own memory (`VmHWM` of /proc/self/status), not getrusage's `ru_maxrss`, which
/// the kernel carries across exec: a run started by a large process through fork and exec
/// (a test harness) reported the parent's 96 MB as its own.
pub fn peak_rss_bytes() -> Option<u64> {
    if cfg!(target_os = "linux") {
        let status = std::fs::read_to_string("/proc/self/status").ok()?;
        let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
        let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
        return Some(kb * 1024);
    }
    // SAFETY: a zeroed rusage is valid; getrusage fills it.
    unsafe {
        let mut u: libc::rusage = std::mem::zeroed();
        // macOS reports bytes (Linux, kilobytes, is handled above).
        (libc::getrusage(libc::RUSAGE_SELF, &mut u) == 0).then_some(u.ru_maxrss as u64)
    }
}

/// What the summary says about a run besides its figures: fixed before it starts.
#[derive(Clone, Debug)]
pub struct RunInfo {
    /// Scene name.
    pub scene: String,
    /// The scene file as given.
    pub scene_file: String,
    /// The backend.
    pub backend: BackendInfo,
    /// Real time (true) or lockstep.
    pub realtime: bool,
    /// Optimizer period, s.
    pub dt: f64,
    /// Servo period, s.
    pub servo_dt: f64,
    /// QP rows per tick.
    pub rows_per_tick: usize,
    /// Priority levels.
    pub levels: usize,
    /// Solver per level.
    pub solvers: Vec<&'static str>,
    /// The controller's row-check tolerance.
    pub check_tolerance: f64,
    /// The robots with their parameters (JSON).
    pub robots: Value,
    /// The tasks with their parameters (JSON).
    pub tasks: Value,
    /// The joints, name and kind, in state order.
    pub joints: Vec<(String, Motion)>,
    /// The tools of an input that drives several (`[input] tools`).
    pub input_tools: Vec<String>,
}

impl RunInfo {
    /// Everything but the figures, from a prepared run.
    pub fn of(scene: &str, scene_file: &Path, launch: &Launch) -> Self {
        let params = |p: &[(fulcrum_host::loader::ParamSpec, ParamValue)]| {
            p.iter()
                .map(|(s, v)| (s.name.clone(), param_json(v)))
                .collect::<Map<_, _>>()
        };
        RunInfo {
            input_tools: launch.input_tools.clone(),
            scene: scene.to_string(),
            scene_file: scene_file.display().to_string(),
            backend: launch.backend.clone(),
            realtime: launch.realtime,
            dt: launch.config.optimizer_dt,
            servo_dt: launch.config.servo_dt,
            rows_per_tick: launch.controller.rows_per_tick(),
            levels: launch.controller.levels(),
            solvers: launch.controller.solver_names(),
            check_tolerance: launch.controller.config().check_tolerance,
            robots: launch
                .robots
                .iter()
                .map(|r| json!({"name": r.name, "plugin": r.plugin, "parameters": params(&r.parameters)}))
                .collect(),
            tasks: launch
                .tasks
                .iter()
                .map(|t| {
                    json!({"name": t.name, "plugin": t.plugin, "level": t.level, "weight": t.weight,
                        "parameters": params(&t.parameters)})
                })
                .collect(),
            joints: launch.joints.clone(),
        }
    }
}

/// One input stream's counts, as summary.json says them.
fn input_counts(c: &fulcrum_runtime::InputCounts) -> Value {
    json!({
        "commands": c.commands,
        "refused": c.refused,
        "ticks": {
            "active": c.active_ticks,
            "clutched": c.clutched_ticks,
            "released": c.released_ticks,
            "silent": c.silent_ticks,
            "refused": c.refused_ticks,
        },
    })
}

/// summary.json of a run: how it ended, its figures, its loops, what it ran.
pub fn summary(
    info: &RunInfo,
    report: &RunReport,
    ended: &Ended,
    f: &Figures,
    out: &Path,
    wall_time_s: f64,
) -> Value {
    let measured = !info.backend.ideal;
    let fault = report.fault.as_ref().map(|x| x.message.as_str());
    let loops: Vec<Value> = report
        .stats
        .iter()
        .map(|s| {
            let (p50, p99, max) = s.lateness();
            json!({
                "loop": s.name, "period_s": s.period, "cycles": s.cycles, "overruns": s.overruns,
                "missed": s.missed, "behind_max_us": s.behind_max * 1e6,
                "lateness_us": { "p50": p50 * 1e6, "p99": p99 * 1e6, "max": max * 1e6 },
            })
        })
        .collect();
    let primary = info.solvers.first().copied().unwrap_or("");
    let (rot, rot_cmd) = (
        if measured {
            f.rotation_measured()
        } else {
            f.rotation_commanded()
        },
        f.rotation_commanded(),
    );
    let mut head = json!({
        "scene": info.scene,
        "scene_file": info.scene_file,
        "mode": if info.realtime { "realtime" } else { "lockstep" },
        "backend": {
            "plugin": info.backend.plugin,
            "file": info.backend.file.display().to_string(),
            "command_mode": if info.backend.parts.iter().all(|p| p.command_mode == info.backend.command_mode) {
                format!("{:?}", info.backend.command_mode)
            } else {
                "Mixed".to_string()
            },
            "hardware": info.backend.hardware,
            "ideal": info.backend.ideal,
            "from_scene": info.backend.from_scene,
            "parts": info.backend.parts.iter().map(|p| json!({
                "name": p.name,
                "plugin": p.plugin,
                "file": p.file.display().to_string(),
                "command_mode": format!("{:?}", p.command_mode),
                "hardware": p.hardware,
                "joints": p.joints,
            })).collect::<Vec<_>>(),
        },
        "ended": ended.name(),
        "ended_reason": ended_reason(ended, fault, out, &report.deactivation),
        "ended_t": report.end_t,
        "deactivated": report.deactivation.is_ok(),
        "deactivation": match &report.deactivation {
            Ok(attempts) => json!({"ok": true, "attempts": attempts}),
            Err(e) => json!({"ok": false, "error": e}),
        },
        "ticks": report.optimizer_ticks,
        "ticks_run": report.ticks_run,
        "dt_s": info.dt,
        "servo_dt_s": info.servo_dt,
        "duration_s": report.optimizer_ticks as f64 * info.dt,
        "rows_per_tick": info.rows_per_tick,
        "levels": info.levels,
        "solver": if info.solvers.iter().all(|s| *s == primary) { json!(primary) } else { json!(info.solvers) },
        "max_drift_m": if measured { f.max_drift_measured } else { f.max_drift_commanded },
        "max_drift_m_source": if measured {
            "encoder readings and forward kinematics, sampled at the optimizer ticks"
        } else {
            "the commanded joints (ideal backend: measured = commanded)"
        },
        "commanded_max_drift_m": f.max_drift_commanded,
        "rotation_rad": rot,
        "rotation_deg": rot.to_degrees(),
        "commanded_rotation_deg": rot_cmd.to_degrees(),
        "joint_excursion": info.joints.iter().enumerate().map(|(j, (name, _))| {
            let (lo, hi) = (f.lo[j], f.hi[j]);
            (name.clone(), json!(if lo.is_finite() { hi - lo } else { 0.0 }))
        }).collect::<Map<_, _>>(),
        "joint_units": info.joints.iter().map(|(j, m)| (j.clone(), json!(m.unit()))).collect::<Map<_, _>>(),
        "max_tracking_error": info.joints.iter().zip(&report.max_tracking_error).map(|((j, _), e)| (j.clone(), json!(e))).collect::<Map<_, _>>(),
        "solve_time_us": { "median": f.solve.quantile(0.5), "p99": f.solve.quantile(0.99), "max": f.solve.max() },
    });
    let rest = json!({
        "status_counts": STATUS_NAMES.iter().zip(report.status_counts).filter(|(_, c)| *c > 0).map(|(n, c)| (n.to_string(), json!(c))).collect::<Map<_, _>>(),
        "first_failure": report.first_failure.as_ref().map(|x| json!({
            "tick": x.tick, "t": x.t, "status": x.status, "detail": x.detail,
            "conflicting_tasks": x.conflicting_tasks,
        })),
        "fallback": {
            "primary": primary,
            "primary_failures": report.primary_failures,
            "fallback_successes": report.fallback_successes,
            "first_primary_failure": report.first_primary_failure.as_ref().map(|(k, t, w)| json!({"tick": k, "t": t, "primary": w})),
        },
        "row_check": {
            "max_scaled_violation": if report.max_violation.is_finite() { report.max_violation } else { 0.0 },
            "tolerance": info.check_tolerance,
            "ticks_refused": report.check_refused,
        },
        "operating_state": if report.fault.is_some() { "FAULT" } else { "ENABLED" },
        "fault": report.fault.as_ref().map(|x| json!({"t": x.t, "message": x.message})),
        "loops": loops,
        "telemetry_dropped": report.dropped,
        "changes": {
            "applied": report.changes_applied,
            "refused": report.changes_refused,
            "first": f.changes,
        },
        "input": report.input.as_ref().map(|(name, c)| {
            let mut v = input_counts(c);
            v["source"] = json!(name);
            if !report.input_tools.is_empty() {
                v["tools"] = info.input_tools.iter().zip(&report.input_tools)
                    .map(|(t, c)| (t.clone(), input_counts(c)))
                    .collect::<Map<_, _>>()
                    .into();
            }
            v
        }),
        "stale_cycles": report.stale_cycles,
        "refused_cycles": report.refused_cycles,
        "warnings": report.warnings,
        "final_state": f.last_setpoint,
        "wall_time_s": wall_time_s,
        "peak_rss_bytes": peak_rss_bytes(),
        "log": fulcrum_log::FILE_NAME,
        "robots": info.robots,
        "tasks": info.tasks,
        "units": "SI: m, rad, s; drift is the gripper origin's displacement from its start point, in the world frame",
    });
    if let (Value::Object(h), Value::Object(r)) = (&mut head, rest) {
        h.extend(r);
    }
    head
}
