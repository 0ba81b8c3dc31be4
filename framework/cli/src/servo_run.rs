//! `fulcrum run` of a scene with a `[backend]`: the optimizer over the software servo and a
//! hardware backend (simulated motors or real ones), in lockstep (default) or real time.

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use fulcrum_core::Motion;
use fulcrum_host::assemble::{build, Built};
use fulcrum_host::{Registry, Scene};
use fulcrum_runtime::{
    run, Ended, Gains, Mode, PlanBasis, Record, RunConfig, Servo, ServoConfig, Sink, ThreadPolicy,
    MAX_OUTPUTS,
};
use fulcrum_runtime::{Decimated, Histogram};
use serde_json::{json, Map, Value};

use crate::rows::{write_atomically, OutDir, RowWriter};
use crate::run::{
    fallback_json, joint_motions, param_json, print_failures, trajectory_header, write_plots,
    RunOptions,
};
use fulcrum_log::{Layout, RunLog, TickLog};

struct CsvSink {
    n: usize,
    outputs: usize,
    traj: RowWriter,
    timing: RowWriter,
    p0: Option<[f64; 3]>,
    max_drift_meas: f64,
    max_drift_cmd: f64,
    /// Per joint, the lowest and highest setpoint logged (the excursion, exactly).
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// For the plots, in fixed memory: the setpoints, then the measured drift.
    series: Decimated,
    row: Vec<f64>,
    solve: Histogram,
    /// The primary log (run.mcap); the CSVs are exports of the same records.
    log: RunLog,
    error: Option<String>,
}

impl Sink for CsvSink {
    fn record(&mut self, r: &Record) {
        let p0 = *self.p0.get_or_insert(r.gripper_meas);
        let dm: Vec<f64> = (0..3).map(|i| r.gripper_meas[i] - p0[i]).collect();
        let dc: Vec<f64> = (0..3).map(|i| r.gripper_cmd[i] - p0[i]).collect();
        let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        self.max_drift_meas = self.max_drift_meas.max(norm(&dm));
        if r.status == 0 {
            self.max_drift_cmd = self.max_drift_cmd.max(norm(&dc));
        }
        let mut line = format!("{}", r.t);
        for v in &r.setpoint[..self.n] {
            line.push_str(&format!(",{v}"));
        }
        for v in r.gripper_cmd {
            line.push_str(&format!(",{v}"));
        }
        line.push_str(&format!(",{},{},{},{}", dc[0], dc[1], dc[2], norm(&dc)));
        line.push_str(&format!(
            ",{},{},{}",
            r.active_rows,
            fulcrum_runtime::runner::STATUS_NAMES[r.status as usize],
            r.state.name()
        ));
        for v in &r.outputs[..self.outputs] {
            line.push_str(&format!(",{v}"));
        }
        for v in &r.measured[..self.n] {
            line.push_str(&format!(",{v}"));
        }
        line.push_str(&format!(",{},{},{},{}", dm[0], dm[1], dm[2], norm(&dm)));
        if let Err(e) = writeln!(self.traj, "{line}") {
            self.error.get_or_insert(format!("trajectory.csv: {e}"));
        }
        if let Err(e) = writeln!(self.timing, "{},{:.3}", r.t, r.solve_us) {
            self.error.get_or_insert(format!("timing.csv: {e}"));
        }
        let logged = self.log.state(r.t, r.state.name(), "").and_then(|_| {
            self.log.tick(&TickLog {
                t: r.t,
                tick: r.tick,
                commanded: &r.setpoint[..self.n],
                measured: Some(&r.measured[..self.n]),
                gripper: r.gripper_cmd,
                drift: [dc[0], dc[1], dc[2]],
                gripper_measured: Some((r.gripper_meas, [dm[0], dm[1], dm[2]])),
                status: fulcrum_runtime::runner::STATUS_NAMES[r.status as usize],
                active_rows: r.active_rows,
                solve_us: r.solve_us,
                outputs: &r.outputs[..self.outputs],
            })
        });
        if let Err(e) = logged {
            self.error.get_or_insert(e);
        }
        for j in 0..self.n {
            self.lo[j] = self.lo[j].min(r.setpoint[j]);
            self.hi[j] = self.hi[j].max(r.setpoint[j]);
        }
        self.row.clear();
        self.row.extend_from_slice(&r.setpoint[..self.n]);
        self.row.extend_from_slice(&dm);
        self.series.push(r.t, &self.row);
        self.solve.add(r.solve_us);
    }
    fn flush(&mut self) {
        if let Err(e) = self.traj.flush() {
            self.error.get_or_insert(format!("trajectory.csv: {e}"));
        }
        if let Err(e) = self.timing.flush() {
            self.error.get_or_insert(format!("timing.csv: {e}"));
        }
    }
    fn error(&self) -> Option<String> {
        self.error.clone()
    }
}

/// Options beyond those of a kinematic run.
pub struct ServoOptions {
    /// Wall-clock scheduling instead of lockstep.
    pub realtime: bool,
}

/// Runs a scene with a backend; returns the output folder and how the run ended.
pub fn run_servo(
    out: &std::path::Path,
    opts: &RunOptions,
    sopts: &ServoOptions,
    mut scene: Scene,
) -> Result<(PathBuf, Ended), String> {
    // The output folder first: refused or busy, the hardware is not touched.
    let out_dir = OutDir::take(out)?;
    let out = out.to_path_buf();
    if let Some(name) = &opts.solver {
        scene.optimizer.solver.0 = name.clone();
    }
    let mut reg = Registry::new();
    let Built {
        mut controller,
        robots,
        tasks,
        start,
        optimizer,
        backend,
        backend_info,
    } = build(&scene, &mut reg).map_err(|e| e.to_string())?;
    let backend = backend.ok_or("the scene has no [backend]")?;
    // Real hardware is never driven by the virtual clock: lockstep would send a 10 s motion
    // in a second or two of wall time, faster than every speed limit of the scene.
    let hardware = backend.shape().hardware;
    let realtime = sopts.realtime || hardware;
    if hardware && !sopts.realtime {
        eprintln!(
            "note: backend `{}` drives hardware: running in real time (lockstep is for \
             simulated backends; pass --realtime to say so yourself)",
            backend_info.as_ref().map_or("?", |(n, _)| n.as_str())
        );
    }
    if realtime {
        controller.set_solve_budget(optimizer.solve_budget(true));
    }
    let spec = &scene.servo;
    let joints = joint_motions(&controller);
    let n = joints.len();
    let per = |f: &dyn Fn(&fulcrum_host::scene::JointServoSpec) -> f64| -> Vec<f64> {
        joints
            .iter()
            .map(|(_, m)| match m {
                Motion::Angular => f(&spec.angular),
                Motion::Linear => f(&spec.linear),
            })
            .collect()
    };
    let gains = joints
        .iter()
        .map(|(_, m)| {
            let s = if *m == Motion::Angular {
                &spec.angular
            } else {
                &spec.linear
            };
            Gains {
                kp: s.kp,
                ki: s.ki,
                kd: s.kd,
                kff: s.kff,
            }
        })
        .collect();
    let config = ServoConfig {
        dt: spec.dt,
        names: joints.iter().map(|(j, _)| j.clone()).collect(),
        motions: joints.iter().map(|(_, m)| *m).collect(),
        gains,
        effort_limit: vec![spec.effort_limit; n],
        lower: controller
            .chain()
            .joints()
            .iter()
            .map(|j| j.lower)
            .collect(),
        upper: controller
            .chain()
            .joints()
            .iter()
            .map(|j| j.upper)
            .collect(),
        tracking_tolerance: per(&|s| s.tracking_tolerance),
        max_jump: per(&|s| s.max_jump),
        silent_hold_cycles: spec.silent_hold_cycles,
        silent_timeout: spec.silent_timeout,
        frozen_timeout: spec.frozen_timeout,
    };
    let servo = Servo::new(backend, config)?;
    let mode_name = servo.mode();
    let duration = opts.duration.unwrap_or(optimizer.duration);
    let rt = &scene.runtime;
    let mode = if realtime {
        Mode::Realtime {
            optimizer: ThreadPolicy {
                fifo_priority: rt.optimizer_priority,
                cpu: rt.optimizer_cpu,
            },
            servo: ThreadPolicy {
                fifo_priority: rt.servo_priority,
                cpu: rt.servo_cpu,
            },
        }
    } else {
        Mode::Lockstep
    };
    let outputs: Vec<String> = controller
        .output_names()
        .into_iter()
        .take(MAX_OUTPUTS)
        .collect();
    out_dir.mark_started()?;
    let open = |name: &str| RowWriter::create(&out.join(name));
    let mut traj = open("trajectory.csv")?;
    let mut timing = open("timing.csv")?;
    let mut header = trajectory_header(&joints, &["operating_state"], &outputs);
    header.extend(joints.iter().map(|(j, _)| format!("measured_{j}")));
    header.extend(
        [
            "measured_drift_x",
            "measured_drift_y",
            "measured_drift_z",
            "measured_drift",
        ]
        .map(String::from),
    );
    writeln!(traj, "{}", header.join(",")).map_err(|e| e.to_string())?;
    writeln!(timing, "t,solve_us").map_err(|e| e.to_string())?;
    let mut sink = CsvSink {
        n,
        outputs: outputs.len(),
        traj,
        timing,
        p0: None,
        max_drift_meas: 0.0,
        max_drift_cmd: 0.0,
        lo: vec![f64::INFINITY; n],
        hi: vec![f64::NEG_INFINITY; n],
        series: Decimated::new(n + 3, crate::run::PLOT_POINTS),
        row: Vec::with_capacity(n + 3),
        solve: Histogram::new(),
        log: RunLog::create(
            &out.join(fulcrum_log::FILE_NAME),
            Layout {
                joints: joints.iter().map(|(j, _)| j.clone()).collect(),
                joint_units: joints.iter().map(|(_, m)| m.unit().to_string()).collect(),
                outputs: outputs.clone(),
                measured: true,
                scene: scene.name.clone(),
            },
        )?,
        error: None,
    };
    let rows_per_tick = controller.rows_per_tick();
    let solver_names: Vec<&'static str> = controller.solver_names();
    let rc = RunConfig {
        optimizer_dt: optimizer.dt,
        servo_dt: spec.dt,
        duration,
        mode,
        basis: if spec.plan_from == "measured" {
            PlanBasis::Measured
        } else {
            PlanBasis::Setpoint
        },
        max_qp_failures: spec.qp_failures_to_fault,
        telemetry_capacity: 4096,
        max_overruns: spec.overruns_to_fault,
    };
    let wall = Instant::now();
    let report = run(
        controller,
        servo,
        &start,
        rc,
        &mut sink,
        &crate::signals::STOP,
    )?;
    let wall_s = wall.elapsed().as_secs_f64();
    // The log's last records: the fault, the final state, the footer.
    let closed = match &report.fault {
        Some(f) => sink.log.fault(f.t, &f.message),
        None => sink
            .log
            .state(report.end_t, "DISABLED", report.ended.name()),
    }
    .and_then(|_| sink.log.finish());
    if let Err(e) = closed {
        eprintln!("error: {e}");
    }
    let mut excursion = Map::new();
    for (j, (name, _)) in joints.iter().enumerate() {
        let (lo, hi) = (sink.lo[j], sink.hi[j]);
        excursion.insert(
            name.clone(),
            json!(if lo.is_finite() { hi - lo } else { 0.0 }),
        );
    }
    let loops: Vec<Value> = report
        .stats
        .iter()
        .map(|s| {
            let (p50, p99, max) = s.lateness();
            json!({
                "loop": s.name, "period_s": s.period, "cycles": s.cycles, "overruns": s.overruns,
                "lateness_us": { "p50": p50 * 1e6, "p99": p99 * 1e6, "max": max * 1e6 },
            })
        })
        .collect();
    let summary = json!({
        "scene": scene.name,
        "scene_file": opts.scene.display().to_string(),
        "mode": if realtime { "realtime" } else { "lockstep" },
        "ended": report.ended.name(),
        "ended_reason": ended_reason(&report.ended, report.fault.as_ref().map(|f| f.message.as_str()), &out),
        "ended_t": report.end_t,
        "ticks": report.optimizer_ticks,
        "dt_s": optimizer.dt,
        "servo_dt_s": spec.dt,
        "rows_per_tick": rows_per_tick,
        "solver": solver_names.first().copied().unwrap_or(""),
        "backend": backend_info.as_ref().map(|(n, p)| json!({"plugin": n, "file": p.display().to_string(),
            "command_mode": format!("{mode_name:?}")})),
        "max_drift_m": sink.max_drift_meas,
        "max_drift_m_source": "encoder readings and forward kinematics, sampled at the optimizer ticks",
        "commanded_max_drift_m": sink.max_drift_cmd,
        "joint_excursion": excursion,
        "max_tracking_error": joints.iter().zip(&report.max_tracking_error).map(|((j, _), e)| (j.clone(), json!(e))).collect::<Map<_, _>>(),
        "solve_time_us": { "median": sink.solve.quantile(0.5), "p99": sink.solve.quantile(0.99), "max": sink.solve.max() },
        "status_counts": fulcrum_runtime::runner::STATUS_NAMES.iter().zip(report.status_counts).filter(|(_, c)| *c > 0).map(|(n, c)| (n.to_string(), json!(c))).collect::<Map<_, _>>(),
        "fallback": fallback_json(solver_names.first().copied().unwrap_or(""), report.primary_failures, report.fallback_successes, report.first_primary_failure.as_ref().map(|(k, t, w)| json!({"tick": k, "t": t, "primary": w}))),
        "operating_state": if report.fault.is_some() { "FAULT" } else { "ENABLED" },
        "fault": report.fault.as_ref().map(|f| json!({"t": f.t, "message": f.message})),
        "loops": loops,
        "telemetry_dropped": report.dropped,
        "stale_cycles": report.stale_cycles,
        "refused_cycles": report.refused_cycles,
        "warnings": report.warnings,
        "wall_time_s": wall_s,
        "peak_rss_bytes": crate::run::peak_rss_bytes(),
        "log": fulcrum_log::FILE_NAME,
        "robots": robots.iter().map(|r| json!({"name": r.name, "plugin": r.plugin,
            "parameters": r.parameters.iter().map(|(s, v)| (s.name.clone(), param_json(v))).collect::<Map<_, _>>()})).collect::<Vec<_>>(),
        "tasks": tasks.iter().map(|t| json!({"name": t.name, "plugin": t.plugin, "level": t.level, "weight": t.weight})).collect::<Vec<_>>(),
        "units": "SI: m, rad, s",
    });
    // Written whatever the ending; after an I/O error it may fail too, which is reported
    // and does not change the exit code (the run already ended in io_error).
    if let Err(msg) = write_atomically(
        &out.join("summary.json"),
        &serde_json::to_string_pretty(&summary).unwrap_or_default(),
    ) {
        if report.ended == Ended::Completed {
            return Err(msg);
        }
        eprintln!("error: {msg}");
    }
    if !opts.no_plots && !sink.series.t.is_empty() && !matches!(report.ended, Ended::IoError(_)) {
        write_plots(
            &out,
            &scene.name,
            &sink.series.t,
            &joints,
            &sink.series.values[..n],
            &sink.series.values[n..],
            ", from encoders and forward kinematics",
        )?;
    }
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    println!(
        "scene {} ({}): {} optimizer ticks of {} s over a {} s servo, backend {}",
        scene.name,
        if realtime { "real time" } else { "lockstep" },
        report.optimizer_ticks,
        optimizer.dt,
        spec.dt,
        backend_info
            .as_ref()
            .map_or("?".to_string(), |(n, _)| n.clone())
    );
    println!(
        "  suture-centre drift from encoders + FK: {:.3e} m ({:.3} µm); commanded: {:.3e} m",
        sink.max_drift_meas,
        sink.max_drift_meas * 1e6,
        sink.max_drift_cmd
    );
    for s in &report.stats {
        let (p50, p99, max) = s.lateness();
        println!(
            "  {:<9} period {:.3} ms, {} cycles, lateness p50 {:.1} us, p99 {:.1} us, max {:.1} us, {} overruns",
            s.name,
            s.period * 1e3,
            s.cycles,
            p50 * 1e6,
            p99 * 1e6,
            max * 1e6,
            s.overruns
        );
    }
    print_failures(&summary);
    if let Some(f) = &report.fault {
        println!("  FAULT at t = {} s: {}", f.t, f.message);
    }
    println!(
        "  telemetry dropped: {}; wrote {}",
        report.dropped,
        out.display()
    );
    println!(
        "  ended: {} at t = {} s{}",
        report.ended.name(),
        report.end_t,
        match ended_reason(
            &report.ended,
            report.fault.as_ref().map(|f| f.message.as_str()),
            &out
        ) {
            Value::String(r) => format!(" ({r})"),
            _ => String::new(),
        }
    );
    Ok((out, report.ended))
}

/// Why a run ended, for the summary (`null` when it completed).
pub(crate) fn ended_reason(ended: &Ended, fault: Option<&str>, out: &std::path::Path) -> Value {
    match ended {
        Ended::Completed => Value::Null,
        Ended::Fault => json!(fault.unwrap_or("FAULT")),
        Ended::Signal(s) => json!(format!(
            "{} received; stopped, drives deactivated",
            crate::run::signal_name(*s)
        )),
        Ended::IoError(e) => json!(format!("writing the logs in {}: {e}", out.display())),
    }
}
