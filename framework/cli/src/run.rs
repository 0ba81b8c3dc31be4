//! `fulcrum run`: a scene run through the runtime. Every scene goes the same way: the
//! launch layer builds the controller, the servo over the scene's backend (the ideal one,
//! a kinematic simulation, when the scene names none) and the loops; the runtime runs
//! them; the reporter turns the telemetry into run.mcap, the CSV exports, the summary and
//! the plots. This module turns the command line into a run and prints the report.

use crate::{errln, outln};
use std::path::PathBuf;
use std::time::Instant;

use fulcrum_core::qpfile::{self, Instance};
use fulcrum_core::Motion;
use fulcrum_host::{Registry, Scene};
use fulcrum_launch::{Launch, Overrides};
use fulcrum_report::{Layout, OutDir, Reporter, RunInfo};
use fulcrum_runtime::{Ended, RunReport, Sink};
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
    /// Real-time scheduling.
    pub realtime: bool,
    /// The keyboard and a terminal screen as the operator (`fulcrum teleop`): real time,
    /// the keyboard instead of the scene's `[input]`.
    pub keyboard: bool,
}

/// Parses `--duration`: seconds, or a time with its unit (`5s`, `500 ms`).
pub fn parse_duration(d: &str) -> Result<f64, String> {
    let q = fulcrum_host::units::parse_quantity(d).map_err(|e| format!("--duration: {e}"))?;
    if q.dimension != fulcrum_plugin_api::Dimension::TIME
        && q.dimension != fulcrum_plugin_api::Dimension::NONE
    {
        return Err(format!("--duration `{d}` is not a time"));
    }
    Ok(q.value)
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

pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

pub fn utc_stamp() -> String {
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

/// Claims a new folder `runs/NAME-UTCSTAMP` for a run's outputs (the scene's name is a
/// safe one: the scene refuses others). Two runs of one scene started in the same second
/// (the stamp's resolution) each get their own: the second is `NAME-UTCSTAMP-2`, the
/// folder claimed by `create_dir`, which only one of them can win.
pub fn new_run_dir(scene: &str) -> Result<PathBuf, String> {
    let runs = PathBuf::from("runs");
    std::fs::create_dir_all(&runs)
        .map_err(|e| format!("{}: cannot create: {e}", runs.display()))?;
    let stamp = utc_stamp();
    for k in 1..=1000 {
        let name = match k {
            1 => format!("{scene}-{stamp}"),
            k => format!("{scene}-{stamp}-{k}"),
        };
        let dir = runs.join(name);
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(format!("{}: cannot create: {e}", dir.display())),
        }
    }
    Err(format!(
        "{}: a thousand runs of `{scene}` started this second; give --out",
        runs.display()
    ))
}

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
    /// The drives could not be confirmed off at the stop (deactivate failed after its
    /// retries): whatever else ended the run, this is what an operator must know first.
    pub const NOT_DEACTIVATED: u8 = 5;
    /// A signal stopped the run: 128 + its number (130 for SIGINT, 143 for SIGTERM), as
    /// shells report a process killed by it.
    pub const SIGNAL_BASE: u8 = 128;
}

/// How a run went, for the exit code and the caller.
#[derive(Clone, Debug)]
pub struct Outcome {
    /// The output folder.
    pub out: PathBuf,
    /// How the run ended.
    pub ended: Ended,
    /// The backend's deactivation at the stop (see [`RunReport::deactivation`]).
    pub deactivation: Result<u32, String>,
}

/// The exit code of a run: [`exit::NOT_DEACTIVATED`] when the drives were not confirmed
/// off, else that of its ending.
pub fn exit_code(outcome: &Outcome) -> u8 {
    if outcome.deactivation.is_err() {
        return exit::NOT_DEACTIVATED;
    }
    ending_code(&outcome.ended)
}

/// The exit code of a run that ended so (its drives confirmed off).
pub fn ending_code(ended: &Ended) -> u8 {
    match ended {
        Ended::Completed => exit::COMPLETED,
        Ended::Fault => exit::FAULT,
        Ended::IoError(_) => exit::IO_ERROR,
        Ended::Signal(s) => exit::SIGNAL_BASE.saturating_add((*s).clamp(0, 127) as u8),
        // A stop the operator asked for is a normal end of a teleoperated run.
        Ended::Stopped => exit::COMPLETED,
    }
}

/// A front end that joins a run from outside the process: the Zenoh console bridge
/// (`fulcrum-zenoh`). It may take the operator's input and the live parameter changes, and
/// it sees every record and change event. A run with one is always in real time: a
/// person or program at the other end lives on the wall clock.
pub trait Remote {
    /// Its name in messages (`zenoh`).
    fn name(&self) -> &str;
    /// Checks the scene is one it can serve and opens its connections: before the scene
    /// is built, the output folder taken or the backend opened, so a refusal (a busy
    /// port) leaves nothing behind.
    fn open(&mut self, scene: &Scene) -> Result<(), String>;
    /// The run is built and about to start: supply the operator's input when the scene's
    /// `[input]` names this remote, and take over (or add to) the change source.
    fn attach(&mut self, scene: &Scene, launch: &mut Launch) -> Result<(), String>;
    /// The telemetry sink of the run: the reporter, seen through the remote.
    fn sink<'a>(&'a mut self, reporter: &'a mut dyn Sink) -> Box<dyn Sink + 'a>;
    /// The run ended so (after the logs were closed).
    fn finish(&mut self, report: &RunReport, ended: &Ended);
    /// Lines for the report on the terminal.
    fn report(&self) -> Vec<String>;
}

/// Whether a scene needs the Zenoh bridge: a `[zenoh]` table or `[input] source = "zenoh"`.
pub fn needs_zenoh(scene: &Scene) -> bool {
    scene.zenoh.is_some() || scene.input.as_ref().is_some_and(|i| i.source.0 == "zenoh")
}

/// Runs the scene; returns the output folder and how the run ended.
pub fn run(opts: &RunOptions) -> Result<Outcome, String> {
    run_with(opts, None)
}

/// Runs the scene with a remote front end joined to it.
pub fn run_with(opts: &RunOptions, mut remote: Option<&mut dyn Remote>) -> Result<Outcome, String> {
    let scene = Scene::load(&opts.scene).map_err(|e| e.to_string())?;
    match remote.as_deref_mut() {
        Some(r) => r.open(&scene)?,
        None if needs_zenoh(&scene) => {
            return Err(format!(
                "scene `{}` talks to a console over Zenoh ({}): run it with `fulcrum-zenoh run {}` \
                 (built with the workspace; docs/teleop.md \"A console over Zenoh\")",
                scene.name,
                if scene.zenoh.is_some() {
                    "a [zenoh] table"
                } else {
                    "[input] source = \"zenoh\""
                },
                opts.scene.display()
            ))
        }
        None => {}
    }
    let overrides = Overrides {
        duration: opts.duration,
        solver: opts.solver.clone(),
        realtime: opts.realtime || opts.keyboard || remote.is_some(),
        dump_ticks: opts
            .dump_qp
            .as_ref()
            .map(|_| opts.ticks.unwrap_or((0, u64::MAX))),
    };
    if opts.keyboard && !scene.tasks.iter().any(|t| t.plugin.0 == "teleop") {
        return Err(format!(
            "fulcrum teleop: scene `{}` has no `teleop` task to turn the keyboard into motion \
             (add a `[[task]]` with `plugin = \"teleop\"`; docs/teleop.md)",
            scene.name
        ));
    }
    let mut registry = Registry::new();
    // Everything checked before the output folder is taken and before the backend is
    // created (which opens its device): a refused scene leaves nothing and moves nothing.
    fulcrum_launch::check(&scene, &mut registry, &overrides)?;
    let out = match &opts.out {
        Some(d) => d.clone(),
        None => new_run_dir(&scene.name)?,
    };
    let out_dir = OutDir::take(&out)?;
    // Every output opened before anything moves: a `--dump-qp` path that cannot be
    // written is refused here, not found after the whole run.
    let dump = match &opts.dump_qp {
        Some(p) => Some(
            fulcrum_types::file::create_output(p)
                .map_err(|e| format!("--dump-qp {}: {e}", p.display()))?,
        ),
        None => None,
    };
    let mut launch = fulcrum_launch::prepare(&scene, &mut registry, &overrides)?;
    let console = if opts.keyboard {
        let info = crate::teleop::ScreenInfo {
            scene: scene.name.clone(),
            joints: launch
                .controller
                .chain()
                .joints()
                .iter()
                .map(|j| (j.name.clone(), j.motion, j.lower, j.upper))
                .collect(),
            outputs: launch.outputs.clone(),
            tools: launch.input_tools.clone(),
        };
        let spec = scene.input.as_ref();
        let (linear, angular) =
            spec.map_or((2e-3, 5f64.to_radians()), |s| (s.speed, s.angular_speed));
        let (console, source, mut changes) =
            crate::teleop::start(info, linear, angular, &crate::signals::STOP)?;
        launch.input = Some(fulcrum_launch::operator(&scene, Box::new(source)));
        changes.schedule = launch.changes.take();
        launch.changes = Some(Box::new(changes));
        Some(console)
    } else {
        None
    };
    if let Some(r) = remote.as_deref_mut() {
        r.attach(&scene, &mut launch)?;
    }
    for n in &launch.notes {
        errln!("note: {n}");
    }
    let info = RunInfo::of(&scene.name, &opts.scene, &launch);
    let suture_frame = launch.suture.as_ref().map(|s| s.index);
    out_dir.mark_started()?;
    let mut layout = Layout::of(&scene.name, &launch);
    layout.plots = !opts.no_plots;
    layout.setup = fulcrum_report::setup_metadata(&opts.scene, &scene.source.text, &info, &launch);
    let mut reporter = Reporter::create(&out, layout)?;
    let Launch {
        controller,
        servo,
        start,
        config,
        input,
        changes,
        input_tool_frames,
        ..
    } = launch;
    let wall = Instant::now();
    let inputs = fulcrum_runtime::Inputs {
        operator: input,
        tool_frames: input_tool_frames,
        suture_frame,
        changes,
    };
    let report = {
        let mut remote_sink;
        let sink: &mut dyn Sink = match remote.as_deref_mut() {
            Some(r) => {
                remote_sink = r.sink(&mut reporter);
                &mut *remote_sink
            }
            None => &mut reporter,
        };
        match &console {
            Some(c) => {
                let mut tee = crate::teleop::Tee {
                    inner: sink,
                    screen: std::sync::Arc::clone(&c.latest),
                    last_change: std::sync::Arc::clone(&c.last_change),
                };
                fulcrum_runtime::run(
                    controller,
                    servo,
                    inputs,
                    &start,
                    config,
                    &mut tee,
                    &crate::signals::STOP,
                )
            }
            None => fulcrum_runtime::run(
                controller,
                servo,
                inputs,
                &start,
                config,
                sink,
                &crate::signals::STOP,
            ),
        }
    };
    if let Some(c) = console {
        c.finish();
    }
    let mut report = report?;
    let wall_s = wall.elapsed().as_secs_f64();
    let mut ended = report.ended.clone();
    if let Some(e) = reporter.finish(&report) {
        if ended == Ended::Completed {
            ended = Ended::IoError(e);
        } else if !matches!(ended, Ended::IoError(_)) {
            errln!("error: {e}");
        }
    }
    // The console learns how the run ended before the plots are drawn.
    if let Some(r) = remote.as_deref_mut() {
        r.finish(&report, &ended);
    }
    let summary = fulcrum_report::summary(&info, &report, &ended, &reporter.figures, &out, wall_s);
    // Written whatever the ending. Whatever fails here is said, with what is on disk: a
    // full disk must not leave a user guessing which files are whole.
    let mut not_written = Vec::new();
    let summary_text = serde_json::to_string_pretty(&summary).unwrap_or_default();
    if let Err(msg) = fulcrum_report::write_atomically(&out.join("summary.json"), &summary_text) {
        not_written.push(format!(
            "summary.json ({msg}): it still says \"incomplete\""
        ));
        fail_io(&mut ended, msg);
    }
    if let (Some(file), Some(path)) = (dump, &opts.dump_qp) {
        if let Err(msg) = write_dump(file, path, &info, &mut report) {
            not_written.push(format!("the QP dump ({msg})"));
            fail_io(&mut ended, msg);
        }
    }
    let figures = &reporter.figures;
    let mut plot_files = Vec::new();
    if !opts.no_plots && !figures.series.t.is_empty() {
        if let Ended::IoError(e) = &ended {
            not_written.push(format!("the plots (not drawn after the I/O error: {e})"));
        } else {
            let plots = fulcrum_report::PlotData::of(
                &scene.name,
                figures,
                &info.joints,
                &info.outputs,
                info.suture
                    .as_ref()
                    .map(|s| (s.task.as_str(), s.frame.as_str())),
                !info.backend.ideal,
            );
            plot_files = plots.files();
            let drawn = fulcrum_report::write_plots(&out, &plots);
            if let Err(msg) = drawn {
                not_written.push(format!("the plots ({msg})"));
                fail_io(&mut ended, msg);
            }
        }
    }
    for w in &report.warnings {
        errln!("warning: {w}");
    }
    print_report(&info, &report, &summary, &out, &plot_files);
    if let Some(r) = remote {
        for line in r.report() {
            outln!("  {line}");
        }
    }
    if let Err(e) = &report.deactivation {
        errln!("error: {e}");
    }
    if !not_written.is_empty() || matches!(ended, Ended::IoError(_)) {
        for n in &not_written {
            errln!("error: not written: {n}");
        }
        errln!("on disk in {}:", out.display());
        for line in on_disk(&out) {
            errln!("  {line}");
        }
    }
    Ok(Outcome {
        out,
        ended,
        deactivation: report.deactivation.clone(),
    })
}

/// A write after the run failed: the run ends as an I/O error unless it had already
/// ended otherwise (a FAULT stays the FAULT; the failure is reported beside it).
fn fail_io(ended: &mut Ended, msg: String) {
    if *ended == Ended::Completed {
        *ended = Ended::IoError(msg);
    }
}

/// Every file of a run's folder with its size, and for a CSV its whole rows: what exists
/// after a run whose writes failed.
fn on_disk(out: &std::path::Path) -> Vec<String> {
    let Ok(entries) = std::fs::read_dir(out) else {
        return vec![format!("(the folder cannot be read)")];
    };
    let mut names: Vec<_> = entries.flatten().map(|e| e.path()).collect();
    names.sort();
    names
        .iter()
        .filter(|p| p.file_name().is_some_and(|n| n != ".fulcrum-run.lock"))
        .map(|p| {
            let name = p
                .file_name()
                .unwrap_or_default()
                .to_string_lossy()
                .into_owned();
            let size = std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
            if p.extension().is_some_and(|x| x == "csv") {
                let rows = std::fs::read(p)
                    .map(|b| b.iter().filter(|c| **c == b'\n').count())
                    .unwrap_or(0);
                format!("{name}: {size} bytes, {rows} whole lines (the header and rows)")
            } else {
                format!("{name}: {size} bytes")
            }
        })
        .collect()
}

/// The QPs of the ticks asked for, as a QP file (docs/qp-format.md).
fn write_dump(
    file: std::fs::File,
    path: &std::path::Path,
    info: &RunInfo,
    report: &mut RunReport,
) -> Result<(), String> {
    let dumps: Vec<Instance> = std::mem::take(&mut report.dumps)
        .into_iter()
        .map(|d| {
            let mut extra = Map::new();
            extra.insert("tick".into(), json!(d.tick));
            extra.insert("t".into(), json!(d.t));
            extra.insert("level".into(), json!(d.level));
            extra.insert("status".into(), json!(d.status));
            extra.insert("s".into(), json!(d.s));
            Instance {
                qp: d.qp,
                x_ref: None,
                x: d.x,
                solve_us: Some(d.solve_us),
                extra,
            }
        })
        .collect();
    let meta = json!({
        "description": format!("QPs solved by fulcrum run of scene {}", info.scene),
        "form": "min 1/2 x^T P x + q^T x  s.t.  G x >= h ; equivalently min 1/2||A_ls x - b_ls||^2",
        "split_form": "rows [0,m_gen) general; rows [m_gen, m_gen+n) are x >= lb; rows [m_gen+n, m) are -x >= -ub",
        "units": "SI: m, rad, s; x = s_dot (m/s, rad/s)",
        "dt": info.dt,
        "joints": info.joints.iter().map(|(j, _)| j.clone()).collect::<Vec<_>>(),
        "solver": info.solvers,
    });
    qpfile::write_to(file, path, meta, &dumps).map_err(|e| e.to_string())
}

/// The report on the terminal, from the summary.
fn print_report(
    info: &RunInfo,
    report: &RunReport,
    summary: &Value,
    out: &std::path::Path,
    plot_files: &[&str],
) {
    let backend = if info.backend.from_scene {
        format!(", backend {}", info.backend.plugin)
    } else {
        String::new()
    };
    outln!(
        "scene {} ({}{backend}): {} ticks of {} s, {} rows per tick, solver {}",
        info.scene,
        if info.realtime {
            "real time"
        } else {
            "lockstep"
        },
        report.optimizer_ticks,
        info.dt,
        info.rows_per_tick,
        info.solvers.join(" / ")
    );
    for line in figure_lines(summary) {
        outln!("{line}");
    }
    for (j, m) in &info.joints {
        let ex = summary["joint_excursion"][j].as_f64().unwrap_or(f64::NAN);
        let shown = match m {
            Motion::Linear => format!("{:.6} mm", ex * 1e3),
            Motion::Angular => format!("{:.6} deg", ex.to_degrees()),
        };
        outln!("  {j:<10} moved {shown}");
    }
    outln!(
        "  solve time: median {:.1} us, p99 {:.1} us; statuses: {}",
        summary["solve_time_us"]["median"].as_f64().unwrap_or(0.0),
        summary["solve_time_us"]["p99"].as_f64().unwrap_or(0.0),
        summary["status_counts"]
    );
    if !info.backend.ideal {
        for s in &report.stats {
            let (p50, p99, max) = s.lateness();
            outln!(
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
    }
    if let Some((name, c)) = &report.input {
        outln!(
            "  input {name}: {} commands, {} refused; ticks active {}, clutched {}, released {}, silent {}, refused {}",
            c.commands,
            c.refused,
            c.active_ticks,
            c.clutched_ticks,
            c.released_ticks,
            c.silent_ticks,
            c.refused_ticks
        );
    }
    if report.changes_applied + report.changes_refused > 0 {
        outln!(
            "  parameter changes: {} applied, {} refused",
            report.changes_applied,
            report.changes_refused
        );
        for c in summary["changes"]["first"]
            .as_array()
            .into_iter()
            .flatten()
            .take(10)
        {
            outln!(
                "    tick {} (t = {} s): {}.{} = {}: {} {}",
                c["tick"],
                c["t"],
                c["task"].as_str().unwrap_or("?"),
                c["parameter"].as_str().unwrap_or("?"),
                c["value"].as_str().unwrap_or("?"),
                if c["applied"] == true {
                    "applied,"
                } else {
                    "REFUSED:"
                },
                c["result"].as_str().unwrap_or("")
            );
        }
    }
    print_failures(summary);
    if let Some(x) = &report.fault {
        outln!("  FAULT at t = {} s: {}", x.t, x.message);
    }
    if report.dropped > 0 {
        outln!("  telemetry dropped: {}", report.dropped);
    }
    let ended = summary["ended"].as_str().unwrap_or("?");
    if ended == "io_error" {
        outln!(
            "  outputs in {}: cut short by the I/O error (on stderr: what was not written, and \
             what is on disk)",
            out.display()
        );
    } else {
        outln!(
            "  wrote {} (run.mcap, trajectory.csv, timing.csv, summary.json{})",
            out.display(),
            plot_files
                .iter()
                .filter_map(|f| f.strip_suffix(".png"))
                .map(|f| format!(", {f}.png/svg"))
                .collect::<String>()
        );
    }
    if ended != "completed" {
        outln!(
            "  ended: {ended} after {} of {} ticks, at t = {} s{}",
            report.ticks_run,
            report.optimizer_ticks,
            report.end_t,
            match &summary["ended_reason"] {
                Value::String(r) => format!(" ({r})"),
                _ => String::new(),
            }
        );
    }
}

/// What a run's summary (or a log's report) says its scene's tasks measured: the suture
/// figures, about the suture task's frame, in a scene with a suture task (the drift of its
/// centre from its start point, its rotation about its start z axis); every task output's
/// smallest and largest value over the run.
pub fn figure_lines(summary: &Value) -> Vec<String> {
    let mut lines = Vec::new();
    let f = |k: &str| summary[k].as_f64().unwrap_or(f64::NAN);
    if let Some(s) = summary["suture"].as_object() {
        let task = s.get("task").and_then(Value::as_str).unwrap_or("?");
        let frame = s.get("frame").and_then(Value::as_str).unwrap_or("?");
        let measured = summary["max_drift_m_source"]
            .as_str()
            .is_some_and(|s| s.starts_with("encoder"));
        if measured {
            lines.push(format!(
                "  suture `{task}` (frame {frame}): centre drift from encoders + FK {:.3e} m ({:.3} µm); commanded {:.3e} m",
                f("max_drift_m"),
                f("max_drift_m") * 1e6,
                f("commanded_max_drift_m")
            ));
        } else {
            lines.push(format!(
                "  suture `{task}` (frame {frame}): max drift of its centre {:.3e} m ({:.3e} mm)",
                f("max_drift_m"),
                f("max_drift_m") * 1e3
            ));
        }
        lines.push(format!(
            "  suture `{task}`: rotation about its start z axis {:.9} deg",
            f("rotation_deg")
        ));
    }
    if let Some(outputs) = summary["task_outputs"]
        .as_object()
        .filter(|o| !o.is_empty())
    {
        lines.push("  task outputs over the run (min .. max, SI):".to_string());
        let width = outputs.keys().map(String::len).max().unwrap_or(0);
        let num = |v: &Value| v.as_f64().map_or("-".to_string(), |x| format!("{x:.4e}"));
        for (name, v) in outputs {
            lines.push(format!(
                "    {name:<width$}  {} .. {}",
                num(&v["min"]),
                num(&v["max"])
            ));
        }
    }
    lines
}

/// Prints what went wrong in a run, from its summary: fallbacks (a finding even when
/// every tick ended solved) and the first failed tick.
pub fn print_failures(summary: &Value) {
    let fb = &summary["fallback"];
    let pf = fb["primary_failures"].as_u64().unwrap_or(0);
    if pf > 0 {
        let first = &fb["first_primary_failure"];
        outln!(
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
        outln!(
            "  first failed solve: tick {} (t = {} s): {} ({}) (joint rates held at zero on failed ticks)",
            f["tick"],
            f["t"],
            f["status"].as_str().unwrap_or(""),
            f["detail"].as_str().unwrap_or("")
        );
        if let Some(c) = f["conflicting_tasks"].as_array().filter(|c| !c.is_empty()) {
            let names: Vec<&str> = c.iter().filter_map(Value::as_str).collect();
            outln!("  conflicting tasks: {}", names.join(", "));
        }
    }
}
