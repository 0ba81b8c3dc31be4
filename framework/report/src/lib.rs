//! The outputs of a run, all made from one stream: the telemetry records the runtime
//! hands its [`Sink`]. [`Reporter`] is that sink: it writes the primary log (run.mcap),
//! exports the trajectory and the solve times as CSV in whole rows, and keeps the run's
//! figures in fixed memory (with a suture task its frame's drift and rotation, every task
//! output's extremes, joint excursions, decimated series for the plots, a solve-time
//! histogram). When the run has ended, [`Reporter::finish`] closes the
//! log and [`summary`] turns the figures and the runtime's [`RunReport`] into
//! summary.json; [`plots::write_plots`] draws them.
//!
//! Over the ideal backend (a kinematic simulation) measured = commanded by construction,
//! so the outputs show the commanded figures only (and no tracking error: there is no
//! drive to lag); over any other backend they show both, and the headline drift is the
//! measured one (encoders and forward kinematics, the paper's Fig. 11).

pub mod figures;
pub mod from_log;
pub mod plots;
pub mod rows;

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};

use fulcrum_core::Motion;
use fulcrum_host::loader::ParamValue;
use fulcrum_launch::{BackendInfo, Launch};
use fulcrum_log::{RunLog, TickLog};
use fulcrum_runtime::runner::{STATUS_FINAL, STATUS_NAMES};
use fulcrum_runtime::{Ended, Record, RunReport, Sink};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use serde_json::{json, Map, Value};

pub use figures::{common_fields, Counts, Figures, SutureTick, TickValues};
pub use plots::{write_plots, PlotData};
pub use rows::{write_atomically, OutDir, RowWriter};

/// Points kept for the plots: between this and twice this, evenly spaced over the run
/// (a 90 s run at 100 Hz keeps all of its 9001 rows).
pub const PLOT_POINTS: usize = 10_000;

/// The trajectory.csv header up to the task outputs: `t`, the joints, the gripper
/// position and drift, `active_rows`, `status`, then `extra` columns (e.g. the operating
/// state), then the task outputs as `TASK.OUTPUT`. [`Reporter::create`] adds the measured
/// columns (a run with a backend) and, last, each constraining task's `TASK.active`.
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

/// What the outputs look like.
#[derive(Clone, Debug)]
pub struct Layout {
    /// Scene name.
    pub scene: String,
    /// The joints, name and kind, in state order.
    pub joints: Vec<(String, Motion)>,
    /// The task outputs the records carry.
    pub outputs: Vec<String>,
    /// The tasks whose active rows the records carry (those with inequality rows, cones
    /// or bounds): trajectory.csv's `TASK.active` columns, the log's `/solver` `active`.
    pub active_tasks: Vec<String>,
    /// The priority levels whose residuals the records carry (the log's `/solver`
    /// `level_residuals`): the scene's, at most [`fulcrum_runtime::MAX_LEVELS`].
    pub levels: usize,
    /// Whether the measured columns and channels are written (false over the ideal
    /// backend, where they equal the commanded ones).
    pub measured: bool,
    /// The run's optimizer ticks, for a progress bar on a terminal (`None`: no bar).
    pub progress: Option<u64>,
    /// The optimizer ticks the run is to have (the log's metadata).
    pub ticks: u64,
    /// The optimizer period, s (the log's metadata).
    pub dt: f64,
    /// The tools of a scene whose `[input]` drives several (their commands are logged
    /// each with its tool); empty for one stream.
    pub input_tools: Vec<String>,
    /// The scene's suture task, if it has one: the suture figures are about its frame.
    pub suture: Option<fulcrum_launch::Suture>,
    /// Whether the plots will be drawn (their series are kept only then).
    pub plots: bool,
    /// What the log's metadata says of the run besides its layout ([`setup_metadata`]:
    /// the scene's text, its validated parameters, the tasks' rows); empty by default.
    pub setup: std::collections::BTreeMap<String, String>,
}

impl Layout {
    /// The layout of a prepared run.
    pub fn of(scene: &str, launch: &Launch) -> Self {
        let ticks = (launch.config.duration / launch.config.optimizer_dt).round() as u64;
        Layout {
            scene: scene.to_string(),
            joints: launch.joints.clone(),
            outputs: launch.outputs.clone(),
            active_tasks: launch.active_tasks.clone(),
            levels: launch.controller.levels().min(fulcrum_runtime::MAX_LEVELS),
            measured: !launch.backend.ideal,
            progress: std::io::stderr().is_terminal().then_some(ticks),
            ticks,
            dt: launch.config.optimizer_dt,
            input_tools: launch.input_tools.clone(),
            suture: launch.suture.clone(),
            plots: true,
            setup: Default::default(),
        }
    }
}

/// A number for JSON: `null` where it is not finite (a joint without a limit).
fn finite_json(x: f64) -> Value {
    if x.is_finite() {
        json!(x)
    } else {
        Value::Null
    }
}

/// What the log's `fulcrum.run` metadata says of the run, so that it can be made again
/// from the log alone: `scene_file` and `scene_text` (the scene as given), `robots` and
/// `tasks` (JSON: each with its parameters as validated, SI; each task with its level,
/// weight and rows per tick: `objective`, `inequality`, `cones` (their dimensions),
/// `bounds`, and its outputs), `optimizer` (JSON: the settings in force, the command
/// line's overrides applied), `start` (the scene's start state, SI) and `joint_limits`
/// (JSON: per joint its unit, lower and upper limit and speed limit, `null` for none).
pub fn setup_metadata(
    scene_file: &Path,
    scene_text: &str,
    info: &RunInfo,
    launch: &Launch,
) -> std::collections::BTreeMap<String, String> {
    let c = &launch.controller;
    let scene_tasks = info
        .tasks
        .as_array()
        .map(|t| t.as_slice())
        .unwrap_or_default();
    let tasks: Vec<Value> = c
        .tasks()
        .iter()
        .enumerate()
        .map(|(i, slot)| {
            let shape = slot.model.shape();
            // A task the caller added (Python's `scene.add_task`) is not in the scene's
            // text: the log names it so, since the run cannot be made again without it.
            let mut t = scene_tasks.get(i).cloned().unwrap_or_else(|| {
                json!({
                    "name": slot.name,
                    "plugin": null,
                    "written_in": "Python (scene.add_task): not in the scene's text",
                    "level": slot.level,
                    "weight": slot.weight,
                })
            });
            t["rows"] = json!({
                "objective": shape.objective_rows,
                "inequality": shape.inequality_rows,
                "cones": shape.cone_dims,
                "bounds": shape.bounds,
            });
            t["outputs"] = json!(shape.outputs);
            t
        })
        .collect();
    let cfg = c.config();
    let optimizer = json!({
        "dt": launch.config.optimizer_dt,
        "duration": launch.config.duration,
        "servo_dt": launch.config.servo_dt,
        "mode": if launch.realtime { "realtime" } else { "lockstep" },
        "plan_from": match launch.config.basis {
            fulcrum_runtime::PlanBasis::Setpoint => "setpoint",
            fulcrum_runtime::PlanBasis::Measured => "measured",
        },
        "solver": launch.optimizer.solver.0,
        "solvers": c.solver_names(),
        "fallbacks": c.fallback_names(),
        "levels": c.levels(),
        "rows_per_tick": c.rows_per_tick(),
        "priority_tolerance": cfg.priority_tolerance,
        "check_tolerance": cfg.check_tolerance,
        "lower_level_failure": cfg.lower_level_failure.name(),
        "max_solve_time": finite_json(cfg.max_solve_time),
        "max_iterations": launch.optimizer.max_iterations,
        "qp_failures_to_fault": launch.config.max_qp_failures,
    });
    let limits: Vec<Value> = c
        .chain()
        .joints()
        .iter()
        .map(|j| {
            json!({"name": j.name, "unit": j.motion.unit(), "lower": finite_json(j.lower),
                "upper": finite_json(j.upper), "max_speed": finite_json(j.max_speed)})
        })
        .collect();
    [
        ("scene_file", scene_file.display().to_string()),
        ("scene_text", scene_text.to_string()),
        ("robots", info.robots.to_string()),
        ("tasks", Value::Array(tasks).to_string()),
        ("optimizer", optimizer.to_string()),
        ("start", json!(launch.start).to_string()),
        ("joint_limits", Value::Array(limits).to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect()
}

/// The telemetry sink of a run: the log, the CSV exports, the figures.
pub struct Reporter {
    layout: Layout,
    out: PathBuf,
    traj: RowWriter,
    timing: RowWriter,
    log: RunLog,
    p0: Option<Vector3<f64>>,
    /// The suture frame's start point (its first finite measured position).
    s0: Option<Vector3<f64>>,
    /// The figures so far.
    pub figures: Figures,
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
        // Last, so that every other column keeps its place.
        header.extend(layout.active_tasks.iter().map(|t| format!("{t}.active")));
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
                active_tasks: layout.active_tasks.clone(),
                measured: layout.measured,
                scene: layout.scene.clone(),
                ticks: layout.ticks,
                dt: layout.dt,
                suture: layout.suture.as_ref().map(|s| fulcrum_log::SutureLayout {
                    task: s.task.clone(),
                    frame: s.frame.clone(),
                    own_channels: !s.is_gripper,
                }),
                setup: layout.setup.clone(),
            },
        )?;
        let n = layout.joints.len();
        Ok(Reporter {
            figures: Figures::new(
                n,
                layout.outputs.len(),
                layout.suture.is_some(),
                layout.plots,
            ),
            layout,
            out: out.to_path_buf(),
            traj,
            timing,
            log,
            p0: None,
            s0: None,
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
        // The log says a fault here (the run's, or drives not confirmed off): so do the
        // figures, as `fulcrum report` reads it back.
        self.figures.faulted |= report.fault.is_some() || report.deactivation.is_err();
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
        // After the fault, which goes to disk first.
        .and_then(|_| {
            self.log
                .levels(report.end_t, &levels_json(&report.levels_at_end))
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
            return r.tool_inputs[0].1.as_ref().map_or(Ok(()), |c| put(c, None));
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

/// The gripper's drift from its first measured position, measured and commanded (m).
struct Drift {
    measured: Vector3<f64>,
    commanded: Vector3<f64>,
}

impl Reporter {
    /// The record's row of trajectory.csv (and of timing.csv but for the final row).
    fn write_rows(&mut self, r: &Record, gc: Vector3<f64>, drift: &Drift, status: &str) {
        use std::fmt::Write as _;
        let n = self.layout.joints.len();
        let k = self.layout.outputs.len();
        let (dm, dc) = (drift.measured, drift.commanded);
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
        for v in &r.task_active[..self.layout.active_tasks.len()] {
            let _ = write!(line, ",{v}");
        }
        line.push('\n');
        if let Err(e) = self.traj.write_all(line.as_bytes()) {
            self.fail("trajectory.csv", e);
        }
        if r.status != STATUS_FINAL {
            if let Err(e) = writeln!(
                self.timing,
                "{},{:.3},{:.3},{:.3}",
                r.t, r.kinematics_us, r.assembly_us, r.solve_us
            ) {
                self.fail("timing.csv", e);
            }
        }
    }

    /// The record into run.mcap (state, tick, operator input); returns the suture
    /// frame's figures for the plots and whether the log took it.
    fn log_record(
        &mut self,
        r: &Record,
        drift: &Drift,
        status: &str,
    ) -> (Option<SutureTick>, Result<(), String>) {
        let n = self.layout.joints.len();
        let k = self.layout.outputs.len();
        let (dm, dc) = (drift.measured, drift.commanded);
        // The suture frame: its drift from its first measured position, as the gripper's.
        let sm = Vector3::new(r.suture_meas[0], r.suture_meas[1], r.suture_meas[2]);
        let sc = Vector3::new(r.suture_cmd[0], r.suture_cmd[1], r.suture_cmd[2]);
        if self.s0.is_none() && sm.iter().all(|x| x.is_finite()) {
            self.s0 = Some(sm);
        }
        let s0 = self.s0.unwrap_or(sm);
        let (sdm, sdc) = (sm - s0, sc - s0);
        let rows = |p: &[f64; 12]| -> [f64; 9] { p[3..].try_into().unwrap_or([f64::NAN; 9]) };
        let suture_pose = |p: Vector3<f64>, d: Vector3<f64>, r: [f64; 9]| fulcrum_log::PoseLog {
            position: [p.x, p.y, p.z],
            drift: [d.x, d.y, d.z],
            rotation: r,
        };
        let suture = self.layout.suture.as_ref().map(|_| SutureTick {
            drift_cmd: [sdc.x, sdc.y, sdc.z],
            drift_meas: self.layout.measured.then_some([sdm.x, sdm.y, sdm.z]),
            rotation_cmd: rows(&r.suture_cmd),
            rotation_meas: self.layout.measured.then_some(rows(&r.suture_meas)),
        });
        let own = self.layout.suture.as_ref().is_some_and(|s| !s.is_gripper);
        let active = &r.task_active[..self.layout.active_tasks.len()];
        let logged = self.log.state(r.t, r.state.name(), "").and_then(|_| {
            self.log.tick(&TickLog {
                t: r.t,
                tick: r.tick,
                commanded: &r.setpoint[..n],
                rates: &r.sdot[..n],
                measured: self.layout.measured.then_some(&r.measured[..n]),
                gripper: r.gripper_cmd,
                drift: [dc.x, dc.y, dc.z],
                rotation: r.rotation_cmd,
                gripper_measured: self
                    .layout
                    .measured
                    .then_some((r.gripper_meas, [dm.x, dm.y, dm.z])),
                rotation_measured: self.layout.measured.then_some(r.rotation_meas),
                status,
                active_rows: r.active_rows,
                task_active: active,
                solve_us: r.solve_us,
                levels_reached: r.levels_reached,
                // The final state solves nothing.
                level_residuals: if status == "final" {
                    &[]
                } else {
                    &r.level_residuals[..self.layout.levels]
                },
                outputs: &r.outputs[..k],
                suture: own.then(|| suture_pose(sc, sdc, rows(&r.suture_cmd))),
                suture_measured: (own && self.layout.measured)
                    .then(|| suture_pose(sm, sdm, rows(&r.suture_meas))),
            })
        });
        (suture, logged.and_then(|_| self.log_input(r)))
    }

    /// The progress bar on stderr, at each percent of the run and at its end.
    fn show_progress(&self, r: &Record) {
        use std::io::Write as _;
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
}

impl Sink for Reporter {
    fn record(&mut self, r: &Record) {
        let gm = Vector3::from(r.gripper_meas);
        let gc = Vector3::from(r.gripper_cmd);
        if self.p0.is_none() && gm.iter().all(|x| x.is_finite()) {
            self.p0 = Some(gm);
        }
        let p0 = self.p0.unwrap_or(gm);
        let drift = Drift {
            measured: gm - p0,
            commanded: gc - p0,
        };
        let status = STATUS_NAMES[r.status as usize];
        self.write_rows(r, gc, &drift, status);
        let (suture, logged) = self.log_record(r, &drift, status);
        if let Err(e) = logged {
            self.error.get_or_insert(e);
        }
        let (n, k) = (self.layout.joints.len(), self.layout.outputs.len());
        // The figures take what the log took (report.json reads the same values back).
        self.figures.observe(&TickValues {
            t: r.t,
            setpoint: &r.setpoint[..n],
            suture,
            outputs: &r.outputs[..k],
            status,
            state: r.state.name(),
            solve_us: r.solve_us,
        });
        self.show_progress(r);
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

/// summary.json's `max_tracking_error_note`, in a run with joints over the ideal backend.
pub const TRACKING_NOTE: &str = "no max_tracking_error for the joints over the ideal backend: \
    measured = commanded there, and what the servo would call tracking error is one cycle of \
    the setpoint's own motion";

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
    /// The task outputs the records carry, in their order.
    pub outputs: Vec<String>,
    /// The scene's suture task, if it has one.
    pub suture: Option<fulcrum_launch::Suture>,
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
            outputs: launch.outputs.clone(),
            suture: launch.suture.clone(),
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
    let primary = info.solvers.first().copied().unwrap_or("");
    let mut head = json!({
        "scene_file": info.scene_file,
        "mode": if info.realtime { "realtime" } else { "lockstep" },
        "backend": backend_fields(&info.backend),
        "ended": ended.name(),
        "ended_reason": ended_reason(ended, fault, out, &report.deactivation),
        "ended_t": report.end_t,
        "deactivated": report.deactivation.is_ok(),
        "deactivation": match &report.deactivation {
            Ok(attempts) => json!({"ok": true, "attempts": attempts}),
            Err(e) => json!({"ok": false, "error": e}),
        },
        "servo_dt_s": info.servo_dt,
        "rows_per_tick": info.rows_per_tick,
        "levels": info.levels,
        "solver": if info.solvers.iter().all(|s| *s == primary) { json!(primary) } else { json!(info.solvers) },
    });
    if let Value::Object(h) = &mut head {
        insert_tracking_error(h, info, report);
    }
    let rest = outcome_fields(info, report, f, primary, wall_time_s);
    // What report.json says too, made by the one function both use.
    let common = common_fields(counts_of(info, report), f, &info.joints, measured);
    if let (Value::Object(h), Value::Object(r)) = (&mut head, rest) {
        h.extend(common);
        h.extend(r);
    }
    head
}

/// The summary's `backend`: the plugin, and each part of several (one per arm).
fn backend_fields(backend: &BackendInfo) -> Value {
    json!({
        "plugin": backend.plugin,
        "file": backend.file.display().to_string(),
        "command_mode": if backend.parts.iter().all(|p| p.command_mode == backend.command_mode) {
            format!("{:?}", backend.command_mode)
        } else {
            "Mixed".to_string()
        },
        "hardware": backend.hardware,
        "ideal": backend.ideal,
        "from_scene": backend.from_scene,
        "parts": backend.parts.iter().map(|p| json!({
            "name": p.name,
            "plugin": p.plugin,
            "file": p.file.display().to_string(),
            "command_mode": format!("{:?}", p.command_mode),
            "hardware": p.hardware,
            "joints": p.joints,
        })).collect::<Vec<_>>(),
    })
}

/// `max_tracking_error` of the joints over a drive, and the note that says why the others
/// have none.
fn insert_tracking_error(h: &mut Map<String, Value>, info: &RunInfo, report: &RunReport) {
    // Tracking error is measured against a drive: over the ideal backend measured =
    // commanded, and what the servo computes (its new setpoint against the position it
    // commanded a cycle before) is one cycle of the setpoint's own motion, not an error.
    // Those joints are left out, and the summary says why.
    let ideal: Vec<&str> = info
        .backend
        .parts
        .iter()
        .filter(|p| p.plugin == fulcrum_launch::IDEAL_BACKEND)
        .flat_map(|p| p.joints.iter().map(String::as_str))
        .collect();
    let over_ideal = |j: &str| info.backend.ideal || ideal.contains(&j);
    let tracked: Map<String, Value> = info
        .joints
        .iter()
        .zip(&report.max_tracking_error)
        .filter(|((j, _), _)| !over_ideal(j))
        .map(|((j, _), e)| (j.clone(), json!(e)))
        .collect();
    if !tracked.is_empty() {
        h.insert("max_tracking_error".into(), Value::Object(tracked));
    }
    if info.joints.iter().any(|(j, _)| over_ideal(j)) {
        h.insert("max_tracking_error_note".into(), json!(TRACKING_NOTE));
    }
}

/// Each priority level at the run's end as summary.json's `levels_at_end` and the log's
/// `/levels` say it.
fn levels_json(levels: &[fulcrum_core::LevelReport]) -> Value {
    levels
        .iter()
        .map(|l| {
            json!({
                "level": l.level, "tasks": l.tasks, "residual": l.residual, "solved": l.solved,
                "blocked_by": l.blocked_by,
            })
        })
        .collect()
}

/// The summary's fields on how the run went: its failures and fallbacks, the row check,
/// the fault, the loops' timing, live changes, the input, warnings and resources.
fn outcome_fields(
    info: &RunInfo,
    report: &RunReport,
    f: &Figures,
    primary: &str,
    wall_time_s: f64,
) -> Value {
    json!({
        "first_failure": report.first_failure.as_ref().map(|x| json!({
            "tick": x.tick, "t": x.t, "status": x.status, "detail": x.detail,
            "conflicting_tasks": x.conflicting_tasks,
        })),
        "levels_at_end": levels_json(&report.levels_at_end),
        "lower_level_failures": {
            "ticks": report.lower_level_failures,
            "first": report.first_lower_level_failure.as_ref().map(|(k, t, level, words)| json!({
                "tick": k, "t": t, "level": level, "detail": words,
            })),
        },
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
        "fault": report.fault.as_ref().map(|x| json!({"t": x.t, "message": x.message})),
        "loops": loops_of(report),
        "telemetry_dropped": report.dropped,
        "changes": {
            "applied": report.changes_applied,
            "refused": report.changes_refused,
            "first": f.changes,
        },
        "input": input_fields(info, report),
        "stale_cycles": report.stale_cycles,
        "refused_cycles": report.refused_cycles,
        "warnings": report.warnings,
        "wall_time_s": wall_time_s,
        "peak_rss_bytes": peak_rss_bytes(),
        "log": fulcrum_log::FILE_NAME,
        "robots": info.robots,
        "tasks": info.tasks,
    })
}

/// Each loop's cycles, overruns and lateness.
fn loops_of(report: &RunReport) -> Vec<Value> {
    report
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
        .collect()
}

/// The input's counts (and each tool's, where it drives several), if the run had one.
fn input_fields(info: &RunInfo, report: &RunReport) -> Option<Value> {
    report.input.as_ref().map(|(name, c)| {
        let mut v = input_counts(c);
        v["source"] = json!(name);
        if !report.input_tools.is_empty() {
            v["tools"] = info
                .input_tools
                .iter()
                .zip(&report.input_tools)
                .map(|(t, c)| (t.clone(), input_counts(c)))
                .collect::<Map<_, _>>()
                .into();
        }
        v
    })
}

/// The run's ticks, statuses, outputs and suture, for the fields report.json shares.
fn counts_of<'a>(info: &'a RunInfo, report: &RunReport) -> Counts<'a> {
    Counts {
        scene: &info.scene,
        ticks: report.optimizer_ticks,
        ticks_run: report.ticks_run,
        dt: info.dt,
        status_counts: STATUS_NAMES
            .iter()
            .zip(report.status_counts)
            .filter(|(_, c)| *c > 0)
            .map(|(n, c)| (n.to_string(), json!(c)))
            .collect(),
        outputs: &info.outputs,
        suture: info
            .suture
            .as_ref()
            .map(|s| (s.task.as_str(), s.frame.as_str())),
    }
}
