//! A run's lifecycle, below every front end. [`run`] takes a scene file and the options
//! a front end gathered, checks everything before it takes the output folder or opens a
//! backend, builds the run (through `fulcrum-launch`), attaches the front end (the
//! keyboard console of `fulcrum teleop`, the Zenoh bridge, Python) through one trait,
//! [`FrontEnd`], runs it (`fulcrum-runtime`), finishes the log, the summary and the plots
//! (`fulcrum-report`) whatever the ending, and says how it ended as an [`Outcome`] with its
//! exit code ([`exit_code`]). The words for a terminal are lines ([`report`]) given to a
//! [`Terminal`]: the CLI and the bridge print them, Python keeps them. [`signals`] turns
//! every catchable stop signal into a controlled stop. No front end depends on another:
//! each depends on this crate.

pub mod files;
pub mod report;
pub mod signals;
pub mod terminal;

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicI32;
use std::time::Instant;

use fulcrum_host::assemble::ExtraTasks;
use fulcrum_host::{Registry, Scene};
use fulcrum_launch::{Launch, Overrides};
use fulcrum_report::{Layout, OutDir, Reporter, RunInfo};
use fulcrum_runtime::{Ended, RunReport, Sink};
use serde_json::Value;

pub use files::{new_run_dir, on_disk, utc_stamp};
pub use report::{failure_lines, figure_lines, report_lines};
pub use terminal::{Collected, Stdio, Terminal};

/// What a front end asks of a run.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// The scene file.
    pub scene: PathBuf,
    /// The scene's text, when the caller has it (a variant made with
    /// `Scene::with_parameter`): parsed as if it were the file's (relative paths resolve
    /// against the file's folder), and logged as the scene run.
    pub text: Option<String>,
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
    /// Real-time scheduling (a front end that joins the run always asks for it).
    pub realtime: bool,
    /// The stop request the loops watch every cycle (the signal handlers' [`signals::STOP`]
    /// for a process that installed them).
    pub stop: &'static AtomicI32,
}

impl RunOptions {
    /// The scene's own run: its duration, solver and clock, into a new folder, with plots.
    pub fn new(scene: impl Into<PathBuf>) -> Self {
        Self {
            scene: scene.into(),
            text: None,
            out: None,
            duration: None,
            dump_qp: None,
            ticks: None,
            no_plots: false,
            solver: None,
            realtime: false,
            stop: &signals::STOP,
        }
    }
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

/// How a run went, for the exit code and the caller.
#[derive(Clone, Debug)]
pub struct Outcome {
    /// The output folder.
    pub out: PathBuf,
    /// How the run ended.
    pub ended: Ended,
    /// The backend's deactivation at the stop (see [`RunReport::deactivation`]).
    pub deactivation: Result<u32, String>,
    /// The run's summary, as written to summary.json.
    pub summary: Value,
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

/// A front end that joins a run: the keyboard console (`fulcrum teleop`), the Zenoh
/// console bridge (`fulcrum-zenoh`). It may take the operator's input and the live
/// parameter changes, and it sees every record and change event. A run with one is always
/// in real time: a person or program at the other end lives on the wall clock.
pub trait FrontEnd {
    /// Its name in messages (`zenoh`, `keyboard`).
    fn name(&self) -> &str;
    /// Checks the scene is one it can serve and opens its connections: before the scene
    /// is built, the output folder taken or the backend opened, so a refusal (a busy
    /// port) leaves nothing behind.
    fn open(&mut self, scene: &Scene) -> Result<(), String>;
    /// The run is built and about to start: supply the operator's input when the scene's
    /// `[input]` names this front end, and take over (or add to) the change source.
    fn attach(&mut self, scene: &Scene, launch: &mut Launch) -> Result<(), String>;
    /// The telemetry sink of the run: the reporter, seen through the front end.
    fn sink<'a>(&'a mut self, reporter: &'a mut dyn Sink) -> Box<dyn Sink + 'a>;
    /// The run's loops have stopped: give back what the run held (a raw terminal).
    fn stopped(&mut self) {}
    /// The run ended so (after the logs were closed).
    fn finish(&mut self, report: &RunReport, ended: &Ended);
    /// Lines for the report on the terminal.
    fn report(&self) -> Vec<String>;
}

/// Whether a scene needs the Zenoh bridge: a `[zenoh]` table or `[input] source = "zenoh"`.
pub fn needs_zenoh(scene: &Scene) -> bool {
    scene.zenoh.is_some() || scene.input.as_ref().is_some_and(|i| i.source.0 == "zenoh")
}

/// Runs the scene with a front end joined to it (or none), telling `term` what it does;
/// returns the output folder, how the run ended and its summary. An `Err` is a refusal
/// before anything moved (exit code [`exit::REFUSED`]).
pub fn run<'f>(
    opts: &RunOptions,
    front: Option<&mut (dyn FrontEnd + 'f)>,
    term: &mut dyn Terminal,
) -> Result<Outcome, String> {
    run_with_tasks(opts, front, term, &mut |_| Ok(Vec::new()))
}

/// [`run`] with `extra` tasks after the scene's (Python's `scene.add_task`): made from
/// the chain for the checks and again for the run.
pub fn run_with_tasks<'f>(
    opts: &RunOptions,
    mut front: Option<&mut (dyn FrontEnd + 'f)>,
    term: &mut dyn Terminal,
    extra: ExtraTasks<'_>,
) -> Result<Outcome, String> {
    let scene = match &opts.text {
        Some(text) => Scene::parse(&opts.scene, text.clone()),
        None => Scene::load(&opts.scene),
    }
    .map_err(|e| e.to_string())?;
    open_front(&scene, opts, front.as_deref_mut())?;
    let overrides = Overrides {
        duration: opts.duration,
        solver: opts.solver.clone(),
        realtime: opts.realtime || front.is_some(),
        dump_ticks: opts
            .dump_qp
            .as_ref()
            .map(|_| opts.ticks.unwrap_or((0, u64::MAX))),
    };
    let mut registry = Registry::new();
    // Everything checked before the output folder is taken and before the backend is
    // created (which opens its device): a refused scene leaves nothing and moves nothing.
    fulcrum_launch::check_with(&scene, &mut registry, &overrides, extra)?;
    let out = match &opts.out {
        Some(d) => d.clone(),
        None => new_run_dir(&scene.name)?,
    };
    let out_dir = OutDir::take(&out)?;
    // Every output opened before anything moves: a `--dump-qp` path that cannot be
    // written is refused here, not found after the whole run.
    let dump = match &opts.dump_qp {
        Some(p) => Some((
            fulcrum_types::file::create_output(p)
                .map_err(|e| format!("--dump-qp {}: {e}", p.display()))?,
            p.clone(),
        )),
        None => None,
    };
    let mut launch = fulcrum_launch::prepare_with(&scene, &mut registry, &overrides, extra)?;
    if let Some(f) = front.as_deref_mut() {
        f.attach(&scene, &mut launch)?;
    }
    for n in &launch.notes {
        term.err(&format!("note: {n}"));
    }
    let info = RunInfo::of(&scene.name, &opts.scene, &launch);
    out_dir.mark_started()?;
    let mut layout = Layout::of(&scene.name, &launch);
    layout.plots = !opts.no_plots;
    layout.setup = fulcrum_report::setup_metadata(&opts.scene, &scene.source.text, &info, &launch);
    let mut reporter = Reporter::create(&out, layout)?;
    let wall = Instant::now();
    let report = execute(launch, &mut reporter, front.as_deref_mut(), opts.stop);
    if let Some(f) = front.as_deref_mut() {
        f.stopped();
    }
    let report = report?;
    let done = Done {
        info: &info,
        scene: &scene.name,
        out: &out,
        wall_s: wall.elapsed().as_secs_f64(),
        plots: !opts.no_plots,
    };
    Ok(finish(&done, report, reporter, dump, front, term))
}

/// The front end's `open`, or the refusal of a scene that needs one it was not given.
fn open_front<'f>(
    scene: &Scene,
    opts: &RunOptions,
    front: Option<&mut (dyn FrontEnd + 'f)>,
) -> Result<(), String> {
    match front {
        Some(f) => f.open(scene),
        None if needs_zenoh(scene) => Err(format!(
            "scene `{}` talks to a console over Zenoh ({}): run it with `fulcrum-zenoh run {}` \
             (built with the workspace; docs/teleop.md \"A console over Zenoh\")",
            scene.name,
            if scene.zenoh.is_some() {
                "a [zenoh] table"
            } else {
                "[input] source = \"zenoh\""
            },
            opts.scene.display()
        )),
        None => Ok(()),
    }
}

/// The run's loops, with the telemetry going to the reporter through the front end.
fn execute<'f>(
    launch: Launch,
    reporter: &mut Reporter,
    front: Option<&mut (dyn FrontEnd + 'f)>,
    stop: &AtomicI32,
) -> Result<RunReport, String> {
    let suture_frame = launch.suture.as_ref().map(|s| s.index);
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
    let inputs = fulcrum_runtime::Inputs {
        operator: input,
        tool_frames: input_tool_frames,
        suture_frame,
        changes,
    };
    let mut front_sink;
    let sink: &mut dyn Sink = match front {
        Some(f) => {
            front_sink = f.sink(reporter);
            &mut *front_sink
        }
        None => reporter,
    };
    fulcrum_runtime::run(controller, servo, inputs, &start, config, sink, stop)
}

/// What [`finish`] needs to know of the run.
struct Done<'a> {
    info: &'a RunInfo,
    scene: &'a str,
    out: &'a Path,
    wall_s: f64,
    plots: bool,
}

/// After the loops: the log closed, the front end told, the summary, the QP dump and the
/// plots written whatever the ending, and the report to the terminal. Whatever fails here
/// is said, with what is on disk: a full disk must not leave a user guessing which files
/// are whole.
fn finish<'f>(
    done: &Done<'_>,
    mut report: RunReport,
    mut reporter: Reporter,
    dump: Option<(File, PathBuf)>,
    mut front: Option<&mut (dyn FrontEnd + 'f)>,
    term: &mut dyn Terminal,
) -> Outcome {
    let mut ended = report.ended.clone();
    if let Some(e) = reporter.finish(&report) {
        if ended == Ended::Completed {
            ended = Ended::IoError(e);
        } else if !matches!(ended, Ended::IoError(_)) {
            term.err(&format!("error: {e}"));
        }
    }
    // The console learns how the run ended before the plots are drawn.
    if let Some(f) = front.as_deref_mut() {
        f.finish(&report, &ended);
    }
    let (info, out) = (done.info, done.out);
    let summary =
        fulcrum_report::summary(info, &report, &ended, &reporter.figures, out, done.wall_s);
    let mut not_written = Vec::new();
    let summary_text = serde_json::to_string_pretty(&summary).unwrap_or_default();
    if let Err(msg) = fulcrum_report::write_atomically(&out.join("summary.json"), &summary_text) {
        not_written.push(format!(
            "summary.json ({msg}): it still says \"incomplete\""
        ));
        files::fail_io(&mut ended, msg);
    }
    if let Some((file, path)) = dump {
        if let Err(msg) = files::write_dump(file, &path, info, &mut report) {
            not_written.push(format!("the QP dump ({msg})"));
            files::fail_io(&mut ended, msg);
        }
    }
    let plot_files = if done.plots {
        draw_plots(done, &reporter, &mut ended, &mut not_written)
    } else {
        Vec::new()
    };
    for w in &report.warnings {
        term.err(&format!("warning: {w}"));
    }
    for line in report_lines(info, &report, &summary, out, &plot_files) {
        term.out(&line);
    }
    if let Some(f) = front {
        for line in f.report() {
            term.out(&format!("  {line}"));
        }
    }
    if let Err(e) = &report.deactivation {
        term.err(&format!("error: {e}"));
    }
    if !not_written.is_empty() || matches!(ended, Ended::IoError(_)) {
        for n in &not_written {
            term.err(&format!("error: not written: {n}"));
        }
        term.err(&format!("on disk in {}:", out.display()));
        for line in on_disk(out) {
            term.err(&format!("  {line}"));
        }
    }
    Outcome {
        out: out.to_path_buf(),
        ended,
        deactivation: report.deactivation.clone(),
        summary,
    }
}

/// The run's plots (none after an I/O error: the disk that failed would fail them too);
/// returns the files drawn.
fn draw_plots(
    done: &Done<'_>,
    reporter: &Reporter,
    ended: &mut Ended,
    not_written: &mut Vec<String>,
) -> Vec<&'static str> {
    let figures = &reporter.figures;
    if figures.series.t.is_empty() {
        return Vec::new();
    }
    if let Ended::IoError(e) = &ended {
        not_written.push(format!("the plots (not drawn after the I/O error: {e})"));
        return Vec::new();
    }
    let info = done.info;
    let plots = fulcrum_report::PlotData::of(
        done.scene,
        figures,
        &info.joints,
        &info.outputs,
        info.suture
            .as_ref()
            .map(|s| (s.task.as_str(), s.frame.as_str())),
        !info.backend.ideal,
    );
    let plot_files = plots.files();
    if let Err(msg) = fulcrum_report::write_plots(done.out, &plots) {
        not_written.push(format!("the plots ({msg})"));
        files::fail_io(ended, msg);
    }
    plot_files
}
