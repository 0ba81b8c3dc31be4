//! `fulcrum run`: a kinematic simulation of a scene (the joints follow ṡ exactly,
//! s ← s + ṡ ΔT), deterministic and as fast as the CPU allows, with the trajectory, a
//! summary, the QPs solved (on request) and plots written to a folder.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use fulcrum_core::qpfile::{self, Instance};
use fulcrum_core::{Controller, Motion, SolveStatus};
use fulcrum_host::assemble::{build, Built};
use fulcrum_host::loader::ParamValue;
use fulcrum_host::{Registry, Scene};
use fulcrum_plot::{Figure, Panel, Series, Unit};
use fulcrum_runtime::{Decimated, Ended, Histogram};

use crate::rows::{write_atomically, OutDir, RowWriter};
use fulcrum_log::{Layout, RunLog, TickLog};

/// Points kept for the plots: between this and twice this, evenly spaced over the run
/// (a 90 s run at 100 Hz keeps all of its 9001 rows).
pub(crate) const PLOT_POINTS: usize = 10_000;
use nalgebra::{DVector, Matrix3, UnitQuaternion, Vector3};
use serde_json::{json, Map, Value};

/// Options of `fulcrum run`.
pub struct RunOptions {
    /// The scene file.
    pub scene: PathBuf,
    /// Output folder (default: a new folder under `runs/`).
    pub out: Option<PathBuf>,
    /// Run duration override, s.
    pub duration: Option<f64>,
    /// Write the QPs solved to this file.
    pub dump_qp: Option<PathBuf>,
    /// Ticks to dump, `A..B` (half-open); default all.
    pub ticks: Option<(u64, u64)>,
    /// Skip the plots.
    pub no_plots: bool,
    /// Solver override (`auto`, `clarabel`, `dense`).
    pub solver: Option<String>,
    /// Real-time scheduling (scenes with a backend).
    pub realtime: bool,
}

/// The trajectory.csv header: `t`, the joints, the gripper position and drift,
/// `active_rows`, `status`, then `extra` columns (e.g. the operating state), then the task
/// outputs as `TASK.OUTPUT`.
pub(crate) fn trajectory_header(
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

/// Parses `A..B`.
pub fn parse_tick_range(s: &str) -> Result<(u64, u64), String> {
    let (a, b) = s
        .split_once("..")
        .ok_or_else(|| format!("--ticks `{s}`: expected A..B, e.g. 1000..1200"))?;
    let a: u64 = a
        .trim()
        .parse()
        .map_err(|_| format!("--ticks `{s}`: `{a}` is not a tick number"))?;
    let b: u64 = b
        .trim()
        .parse()
        .map_err(|_| format!("--ticks `{s}`: `{b}` is not a tick number"))?;
    if b <= a {
        return Err(format!("--ticks `{s}`: the range is empty (B must be > A)"));
    }
    Ok((a, b))
}

pub(crate) fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// Signed angle of `r_rel` about `axis` (the twist part of a swing-twist decomposition).
pub(crate) fn twist_angle(r_rel: &Matrix3<f64>, axis: &Vector3<f64>) -> f64 {
    let q = UnitQuaternion::from_matrix(r_rel);
    let v = Vector3::new(q.i, q.j, q.k);
    2.0 * axis.dot(&v).atan2(q.w)
}

pub(crate) fn utc_stamp() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + if m <= 2 { 1 } else { 0 };
    format!(
        "{y:04}{m:02}{d:02}T{:02}{:02}{:02}",
        rem / 3600,
        (rem / 60) % 60,
        rem % 60
    )
}

/// The chain's joints, name and kind of motion, in state order (the columns of
/// trajectory.csv and the plots' panels).
pub(crate) fn joint_motions(controller: &Controller) -> Vec<(String, Motion)> {
    controller
        .chain()
        .joints()
        .iter()
        .map(|j| (j.name.clone(), j.motion))
        .collect()
}

pub(crate) fn param_json(v: &ParamValue) -> Value {
    match v {
        ParamValue::Number(x) => json!(x),
        ParamValue::Integer(x) => json!(x),
        ParamValue::Bool(x) => json!(x),
        ParamValue::Text(x) | ParamValue::Frame(_, x) => json!(x),
        ParamValue::Vector(x) => json!(x),
    }
}

/// Runs the scene; returns the output folder.
/// Exit codes of `fulcrum run` (README, docs/runtime.md): how the run ended.
pub mod exit {
    /// The whole duration ran.
    pub const COMPLETED: u8 = 0;
    /// Anything refused before the run started: the scene, an option, the output folder.
    pub const REFUSED: u8 = 2;
    /// The run ended in FAULT.
    pub const FAULT: u8 = 3;
    /// Writing the logs failed during the run (disk full, unwritable file).
    pub const IO_ERROR: u8 = 4;
    /// A signal stopped the run: 128 + its number (130 for SIGINT, 143 for SIGTERM), as
    /// shells report a process killed by it.
    pub const SIGNAL_BASE: u8 = 128;
}

/// The exit code of a run that ended so.
pub fn exit_code(ended: &Ended) -> u8 {
    match ended {
        Ended::Completed => exit::COMPLETED,
        Ended::Fault => exit::FAULT,
        Ended::IoError(_) => exit::IO_ERROR,
        Ended::Signal(s) => exit::SIGNAL_BASE.saturating_add((*s).clamp(0, 127) as u8),
    }
}

/// The process's peak resident set so far, bytes (getrusage), for the summary: the figure
/// that shows a run's memory does not grow with its length.
pub fn peak_rss_bytes() -> Option<u64> {
    // SAFETY: a zeroed rusage is valid; getrusage fills it.
    unsafe {
        let mut u: libc::rusage = std::mem::zeroed();
        (libc::getrusage(libc::RUSAGE_SELF, &mut u) == 0).then(|| {
            // Linux reports kilobytes, macOS bytes.
            let v = u.ru_maxrss as u64;
            if cfg!(target_os = "macos") {
                v
            } else {
                v * 1024
            }
        })
    }
}

/// `SIGINT`, `SIGTERM`, or the number.
pub fn signal_name(s: i32) -> String {
    match s {
        libc::SIGINT => "SIGINT".into(),
        libc::SIGTERM => "SIGTERM".into(),
        n => format!("signal {n}"),
    }
}

/// Runs the scene; returns the output folder and how the run ended.
pub fn run(opts: &RunOptions) -> Result<(PathBuf, Ended), String> {
    let mut scene = Scene::load(&opts.scene).map_err(|e| e.to_string())?;
    if let Some(name) = &opts.solver {
        if !fulcrum_host::solvers::SOLVER_NAMES.contains(&name.as_str()) {
            return Err(format!(
                "--solver `{name}`: one of {}",
                fulcrum_host::solvers::SOLVER_NAMES.join(", ")
            ));
        }
        scene.optimizer.solver.0 = name.clone();
    }
    let out = match &opts.out {
        Some(d) => d.clone(),
        None => PathBuf::from("runs").join(format!("{}-{}", scene.name, utc_stamp())),
    };
    if scene.backend.is_some() {
        return crate::servo_run::run_servo(
            &out,
            opts,
            &crate::servo_run::ServoOptions {
                realtime: opts.realtime,
            },
            scene,
        );
    }
    if opts.realtime {
        return Err(
            "--realtime needs a scene with a [backend] (a kinematic run has no loops to schedule)"
                .into(),
        );
    }
    let mut reg = Registry::new();
    let Built {
        mut controller,
        robots,
        tasks,
        start,
        optimizer,
        ..
    } = build(&scene, &mut reg).map_err(|e| e.to_string())?;
    let dt = optimizer.dt;
    let duration = opts.duration.unwrap_or(optimizer.duration);
    if duration.is_nan() || duration <= 0.0 {
        return Err(format!("--duration {duration}: must be positive"));
    }
    let ticks = (duration / dt).round() as u64;
    let out_dir = OutDir::take(&out)?;

    let joints = joint_motions(&controller);
    let output_names: Vec<String> = controller.output_names();
    let n = joints.len();
    let mut q = start.clone();
    controller.start(&q).map_err(|e| e.to_string())?;
    let g = controller.chain().gripper_index();
    let p0 = controller.chain().pose(g).translation.vector;
    let r0 = *controller.chain().pose(g).rotation.matrix();
    let axis0 = r0.column(2).into_owned();

    out_dir.mark_started()?;
    let csv_path = out.join("trajectory.csv");
    let mut csv = RowWriter::create(&csv_path)?;
    let header = trajectory_header(&joints, &[], &output_names);
    let io = |e: std::io::Error| format!("{}: {e}", csv_path.display());
    writeln!(csv, "{}", header.join(",")).map_err(io)?;
    // Wall-clock times go to their own file: trajectory.csv holds only what the run
    // computed, so two runs of a scene give byte-identical trajectories.
    let timing_path = out.join("timing.csv");
    let mut timing = RowWriter::create(&timing_path)?;
    writeln!(timing, "t,kinematics_us,assembly_us,solve_us").map_err(io)?;

    let mut sdot = DVector::zeros(n);
    // Fixed memory whatever the duration: plots from a decimated series (the joints, then
    // the drift), solve-time percentiles from a histogram.
    let mut series = Decimated::new(n + 3, PLOT_POINTS);
    let mut solve_times = Histogram::new();
    let mut status_counts: Map<String, Value> = Map::new();
    let (mut max_drift, mut max_violation, mut check_fail) = (0.0f64, f64::NEG_INFINITY, 0u64);
    let mut angle = 0.0f64;
    let mut prev_twist = 0.0f64;
    let mut first_failure: Option<Value> = None;
    let (mut primary_failures, mut fallback_successes) = (0u64, 0u64);
    let mut first_primary_failure: Option<Value> = None;
    let (mut lo, mut hi) = (q.clone(), q.clone());
    let mut dumps: Vec<Instance> = Vec::new();
    let tty = std::io::stderr().is_terminal();
    let wall = Instant::now();
    let levels = controller.levels();
    let mut ended = Ended::Completed;
    let mut ticks_run = 0u64;
    let mut plot_row: Vec<f64> = Vec::with_capacity(n + 3);
    let mut out_row: Vec<f64> = Vec::with_capacity(output_names.len());
    // The primary log; trajectory.csv is an export of the same rows.
    let mut log = RunLog::create(
        &out.join(fulcrum_log::FILE_NAME),
        Layout {
            joints: joints.iter().map(|(j, _)| j.clone()).collect(),
            joint_units: joints.iter().map(|(_, m)| m.unit().to_string()).collect(),
            outputs: output_names.clone(),
            measured: false,
            scene: scene.name.clone(),
        },
    )?;
    log.state(0.0, "ENABLED", "")?;
    // The first failed write of the loop: the run stops at it (no `?` mid-run, so that the
    // summary still says how it ended).
    let mut io_error: Option<String> = None;

    for k in 0..=ticks {
        let t = k as f64 * dt;
        let last = k == ticks;
        if let Some(sig) = crate::signals::received() {
            ended = Ended::Signal(sig);
            break;
        }
        let outcome = if last {
            match controller.chain_mut().evaluate(&q) {
                // A robot that gives NaN at the final state: the row shows NaN, the run ends.
                Ok(()) | Err(fulcrum_core::ChainError::NonFinite { .. }) => {}
                Err(e) => return Err(e.to_string()),
            }
            None
        } else {
            Some(
                controller
                    .tick(&q, t, k, &mut sdot)
                    .map_err(|e| format!("tick {k} (t = {t} s): {e}"))?,
            )
        };
        let pose = *controller.chain().pose(g);
        let p = pose.translation.vector;
        let drift = p - p0;
        max_drift = max_drift.max(drift.norm());
        let tw = twist_angle(&(pose.rotation.matrix() * r0.transpose()), &axis0);
        let mut d = tw - prev_twist;
        if d > std::f64::consts::PI {
            d -= std::f64::consts::TAU;
        } else if d < -std::f64::consts::PI {
            d += std::f64::consts::TAU;
        }
        angle += d;
        prev_twist = tw;
        let (active, status) = match &outcome {
            None => (0, "final".to_string()),
            Some(o) => {
                solve_times.add(o.solve_us);
                if let Err(e) = writeln!(
                    timing,
                    "{t},{:.3},{:.3},{:.3}",
                    o.kinematics_us, o.assembly_us, o.solve_us
                ) {
                    io_error.get_or_insert(io(e));
                }
                let name = o.status.name().to_string();
                *status_counts.entry(name.clone()).or_insert(json!(0)) = json!(
                    status_counts
                        .get(&name)
                        .and_then(Value::as_u64)
                        .unwrap_or(0)
                        + 1
                );
                if o.status != SolveStatus::Solved && first_failure.is_none() {
                    first_failure = Some(failure_json(k, t, o));
                }
                if let Some(f) = &o.fallback {
                    primary_failures += 1;
                    fallback_successes += u64::from(f.rescued);
                    if first_primary_failure.is_none() {
                        first_primary_failure = Some(
                            json!({"tick": k, "t": t, "level": f.level, "primary": f.primary}),
                        );
                    }
                }
                if o.status == SolveStatus::Solved {
                    max_violation = max_violation.max(o.max_violation);
                } else if o.detail.starts_with(fulcrum_core::controller::CHECK_FAILED) {
                    check_fail += 1;
                }
                (o.active_rows, name)
            }
        };
        let mut line = format!("{t}");
        for v in &q {
            line.push_str(&format!(",{v}"));
        }
        line.push_str(&format!(
            ",{},{},{},{},{},{},{},{active},{status}",
            p.x,
            p.y,
            p.z,
            drift.x,
            drift.y,
            drift.z,
            drift.norm()
        ));
        out_row.clear();
        for rows in controller.task_rows() {
            for v in &rows.outputs {
                line.push_str(&format!(",{v}"));
                out_row.push(*v);
            }
        }
        if let Err(e) = writeln!(csv, "{line}") {
            io_error.get_or_insert(io(e));
        }
        let solve_us = outcome.as_ref().map_or(0.0, |o| o.solve_us);
        if let Err(e) = log.tick(&TickLog {
            t,
            tick: k,
            commanded: &q,
            measured: None,
            gripper: [p.x, p.y, p.z],
            drift: [drift.x, drift.y, drift.z],
            gripper_measured: None,
            status: &status,
            active_rows: active,
            solve_us,
            outputs: &out_row,
        }) {
            io_error.get_or_insert(e);
        }
        if let Some(e) = io_error.take() {
            ended = Ended::IoError(e);
            break;
        }
        ticks_run = k;
        for (i, v) in q.iter().enumerate() {
            lo[i] = lo[i].min(*v);
            hi[i] = hi[i].max(*v);
        }
        plot_row.clear();
        plot_row.extend_from_slice(&q);
        plot_row.extend_from_slice(&[drift.x, drift.y, drift.z]);
        series.push(t, &plot_row);
        if let Some(o) = &outcome {
            if let Some(dump) = &opts.dump_qp {
                let _ = dump;
                let in_range = opts.ticks.is_none_or(|(a, b)| k >= a && k < b);
                if in_range {
                    for (lvl, qp) in controller.level_qps().into_iter().enumerate() {
                        let mut extra = Map::new();
                        extra.insert("tick".into(), json!(k));
                        extra.insert("t".into(), json!(t));
                        extra.insert("level".into(), json!(lvl));
                        extra.insert("status".into(), json!(o.status.name()));
                        extra.insert("s".into(), json!(q));
                        dumps.push(Instance {
                            qp: qp.clone(),
                            x_ref: None,
                            x: (lvl + 1 == levels && o.status == SolveStatus::Solved)
                                .then(|| sdot.iter().copied().collect()),
                            solve_us: Some(o.solve_us),
                            extra,
                        });
                    }
                }
            }
            for (qi, v) in q.iter_mut().zip(sdot.iter()) {
                *qi += v * dt;
            }
        }
        if tty && (k % (ticks / 100).max(1) == 0 || last) {
            let frac = k as f64 / ticks.max(1) as f64;
            let bar = (frac * 40.0) as usize;
            eprint!(
                "\r[{}{}] {:>3.0}%  tick {k}/{ticks}",
                "=".repeat(bar),
                " ".repeat(40 - bar),
                frac * 100.0
            );
        }
    }
    if tty {
        eprintln!();
    }
    if let Err(e) = csv.flush().and_then(|_| timing.flush()) {
        if !matches!(ended, Ended::IoError(_)) {
            ended = Ended::IoError(io(e));
        }
    }
    let wall_s = wall.elapsed().as_secs_f64();
    if let Err(e) = log
        .state(ticks_run as f64 * dt, "DISABLED", ended.name())
        .and_then(|_| log.finish())
    {
        if ended == Ended::Completed {
            ended = Ended::IoError(e);
        } else {
            eprintln!("error: {e}");
        }
    }

    let excursion: Map<String, Value> = joints
        .iter()
        .enumerate()
        .map(|(i, (j, _))| (j.clone(), json!(hi[i] - lo[i])))
        .collect();
    let solver_names = controller.solver_names();
    let summary = json!({
        "scene": scene.name,
        "scene_file": opts.scene.display().to_string(),
        "ticks": ticks,
        "ticks_run": ticks_run,
        "ended": ended.name(),
        "ended_reason": crate::servo_run::ended_reason(&ended, None, &out),
        "dt_s": dt,
        "duration_s": ticks as f64 * dt,
        "rows_per_tick": controller.rows_per_tick(),
        "levels": levels,
        "solver": if solver_names.iter().all(|s| *s == solver_names[0]) { json!(solver_names[0]) } else { json!(solver_names) },
        "max_drift_m": max_drift,
        "rotation_rad": angle,
        "rotation_deg": angle.to_degrees(),
        "joint_excursion": excursion,
        "joint_units": joints.iter().map(|(j, m)| (j.clone(), json!(m.unit()))).collect::<Map<_, _>>(),
        "solve_time_us": {
            "median": solve_times.quantile(0.5),
            "p99": solve_times.quantile(0.99),
            "max": solve_times.max(),
        },
        "status_counts": status_counts,
        "first_failure": first_failure,
        "fallback": fallback_json(solver_names[0], primary_failures, fallback_successes, first_primary_failure),
        "row_check": {
            "max_scaled_violation": if max_violation.is_finite() { max_violation } else { 0.0 },
            "tolerance": controller.config().check_tolerance,
            "ticks_refused": check_fail,
        },
        "final_state": q,
        "wall_time_s": wall_s,
        "peak_rss_bytes": peak_rss_bytes(),
        "log": fulcrum_log::FILE_NAME,
        "robots": robots.iter().map(|r| json!({
            "name": r.name, "plugin": r.plugin,
            "parameters": r.parameters.iter().map(|(s, v)| (s.name.clone(), param_json(v))).collect::<Map<_, _>>(),
        })).collect::<Vec<_>>(),
        "tasks": tasks.iter().map(|t| json!({
            "name": t.name, "plugin": t.plugin, "level": t.level, "weight": t.weight,
            "parameters": t.parameters.iter().map(|(s, v)| (s.name.clone(), param_json(v))).collect::<Map<_, _>>(),
        })).collect::<Vec<_>>(),
        "units": "SI: m, rad, s; drift is the gripper origin's displacement from its start point, in the world frame",
    });
    let summary_path = out.join("summary.json");
    if let Err(msg) = write_atomically(
        &summary_path,
        &serde_json::to_string_pretty(&summary).unwrap_or_default(),
    ) {
        if ended == Ended::Completed {
            return Err(msg);
        }
        eprintln!("error: {msg}");
    }

    if let Some(dump) = &opts.dump_qp {
        let meta = json!({
            "description": format!("QPs solved by fulcrum run of scene {}", scene.name),
            "form": "min 1/2 x^T P x + q^T x  s.t.  G x >= h ; equivalently min 1/2||A_ls x - b_ls||^2",
            "split_form": "rows [0,m_gen) general; rows [m_gen, m_gen+n) are x >= lb; rows [m_gen+n, m) are -x >= -ub",
            "units": "SI: m, rad, s; x = s_dot (m/s, rad/s)",
            "dt": dt,
            "joints": joints.iter().map(|(j, _)| j.clone()).collect::<Vec<_>>(),
            "solver": solver_names,
        });
        qpfile::write(dump, meta, &dumps).map_err(|e| e.to_string())?;
    }

    if !opts.no_plots && !matches!(ended, Ended::IoError(_)) {
        write_plots(
            &out,
            &scene.name,
            &series.t,
            &joints,
            &series.values[..n],
            &series.values[n..],
            "",
        )?;
    }

    println!(
        "scene {}: {} ticks of {} s, {} rows per tick, solver {}",
        scene.name,
        ticks,
        dt,
        controller.rows_per_tick(),
        solver_names.join(" / ")
    );
    println!(
        "  max drift of the gripper origin: {max_drift:.3e} m ({:.3e} mm)",
        max_drift * 1e3
    );
    println!(
        "  rotation about the start z axis: {:.9} deg",
        angle.to_degrees()
    );
    for (i, (j, m)) in joints.iter().enumerate() {
        let ex = hi[i] - lo[i];
        let shown = match m {
            Motion::Linear => format!("{:.6} mm", ex * 1e3),
            Motion::Angular => format!("{:.6} deg", ex.to_degrees()),
        };
        println!("  {j:<10} moved {shown}");
    }
    println!(
        "  solve time: median {:.1} us, p99 {:.1} us; statuses: {}",
        solve_times.quantile(0.5),
        solve_times.quantile(0.99),
        Value::Object(
            summary["status_counts"]
                .as_object()
                .cloned()
                .unwrap_or_default()
        )
    );
    print_failures(&summary);
    println!(
        "  wrote {} (trajectory.csv, timing.csv, summary.json{})",
        out.display(),
        if opts.no_plots {
            ""
        } else {
            ", joints.png/svg, drift.png/svg"
        }
    );
    if ended != Ended::Completed {
        println!(
            "  ended: {} after {ticks_run} of {ticks} ticks{}",
            ended.name(),
            match crate::servo_run::ended_reason(&ended, None, &out) {
                Value::String(r) => format!(" ({r})"),
                _ => String::new(),
            }
        );
    }
    Ok((out, ended))
}

/// A failed tick for summary.json: where, how, and (when a level was infeasible) the
/// tasks whose constraints conflict.
pub(crate) fn failure_json(tick: u64, t: f64, o: &fulcrum_core::TickOutcome) -> Value {
    json!({
        "tick": tick,
        "t": t,
        "status": o.status.name(),
        "detail": o.detail,
        "conflicting_tasks": o.conflicting_tasks,
    })
}

/// The fallback's record for summary.json: primary failures and fallback successes
/// counted apart, and the first primary failure with its tick.
pub(crate) fn fallback_json(
    primary: &str,
    primary_failures: u64,
    fallback_successes: u64,
    first: Option<Value>,
) -> Value {
    json!({
        "primary": primary,
        "primary_failures": primary_failures,
        "fallback_successes": fallback_successes,
        "first_primary_failure": first,
    })
}

/// Prints what went wrong in a run, from its summary: fallbacks (a finding even when
/// every tick ended solved) and the first failed tick.
pub(crate) fn print_failures(summary: &Value) {
    let fb = &summary["fallback"];
    let pf = fb["primary_failures"].as_u64().unwrap_or(0);
    if pf > 0 {
        let first = &fb["first_primary_failure"];
        println!(
            "  FALLBACK: the primary solver ({}) failed on {pf} ticks; the fallback solved {} of them; first at tick {} (t = {} s): {}",
            fb["primary"].as_str().unwrap_or("?"),
            fb["fallback_successes"].as_u64().unwrap_or(0),
            first["tick"],
            first["t"],
            first["primary"].as_str().unwrap_or("")
        );
    }
    let f = &summary["first_failure"];
    if f.is_object() {
        println!(
            "  first failed solve: tick {} (t = {} s): {} ({}) (joint rates held at zero on failed ticks)",
            f["tick"],
            f["t"],
            f["status"].as_str().unwrap_or(""),
            f["detail"].as_str().unwrap_or("")
        );
        if let Some(c) = f["conflicting_tasks"].as_array().filter(|c| !c.is_empty()) {
            let names: Vec<&str> = c.iter().filter_map(Value::as_str).collect();
            println!("  conflicting tasks: {}", names.join(", "));
        }
    }
}

pub(crate) fn write_plots(
    out: &Path,
    name: &str,
    t: &[f64],
    joints: &[(String, Motion)],
    q: &[Vec<f64>],
    drift: &[Vec<f64>],
    drift_source: &str,
) -> Result<(), String> {
    let panels = joints
        .iter()
        .zip(q)
        .map(|((j, m), v)| {
            let unit = match m {
                Motion::Linear => Unit::Scaled {
                    factor: 1e3,
                    label: "mm".into(),
                },
                Motion::Angular => Unit::Scaled {
                    factor: 180.0 / std::f64::consts::PI,
                    label: "deg".into(),
                },
            };
            // Like the paper's Figs. 7-8, a joint that barely moves is drawn flat: each
            // panel spans at least 1 mm or 1 deg, so solver-level noise (1e-12) does not
            // fill the panel.
            let min_span = match m {
                Motion::Linear => 1e-3,
                Motion::Angular => 1f64.to_radians(),
            };
            let (lo, hi) = v
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                    (a.min(*x), b.max(*x))
                });
            let mut panel = Panel::new(
                j.clone(),
                unit,
                vec![Series::new(j.clone(), t.to_vec(), v.clone())],
            );
            if lo.is_finite() && hi - lo < min_span {
                let mid = 0.5 * (lo + hi);
                panel.y_range = Some((mid - 0.5 * min_span, mid + 0.5 * min_span));
            }
            panel
        })
        .collect();
    let mut fig = Figure::new(format!("Joint motions: {name}"), "time [s]", panels);
    fig.height_px = Figure::default_height(joints.len());
    let plot_err = |e: fulcrum_plot::PlotError| e.to_string();
    fulcrum_plot::write_png(&fig, &out.join("joints.png")).map_err(plot_err)?;
    fulcrum_plot::write_svg(&fig, &out.join("joints.svg")).map_err(plot_err)?;
    let panels = ["x", "y", "z"]
        .iter()
        .zip(drift)
        .map(|(axis, v)| {
            Panel::new(
                format!("{axis} error"),
                Unit::AutoSi("m".into()),
                vec![Series::new(
                    format!("p_g,{axis} − p_g,start,{axis}"),
                    t.to_vec(),
                    v.clone(),
                )],
            )
        })
        .collect();
    let mut fig = Figure::new(
        format!("Suture-centre drift p_g − p_g,start (world{drift_source}): {name}"),
        "time [s]",
        panels,
    );
    fig.height_px = Figure::default_height(3);
    fulcrum_plot::write_png(&fig, &out.join("drift.png")).map_err(plot_err)?;
    fulcrum_plot::write_svg(&fig, &out.join("drift.svg")).map_err(plot_err)?;
    Ok(())
}
