//! `fulcrum`: the command-line front end. Lists plugins, checks scenes, prints the
//! kinematics of a scene's chain, runs scenes, re-solves dumped QPs.

mod bench;
mod kinematics;
mod new;
mod qp;

use fulcrum_cli::teleop::Keyboard;
use fulcrum_lifecycle::{self as lifecycle, errln, outln, signals, RunOptions, Stdio};

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use fulcrum_host::assemble::fmt_coord;
use fulcrum_host::loader::{default_search_path, Discovered};
use fulcrum_host::{assemble, Registry, Scene};

#[derive(Parser)]
#[command(
    name = "fulcrum",
    version,
    about = "Constrained motion control of surgical and continuum robots"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List the plugins found on the search path (scene-less: $FULCRUM_PLUGIN_PATH, then
    /// the folder of this executable).
    Plugins {
        /// Print the parameters of one plugin.
        #[arg(long, value_name = "NAME")]
        describe: Option<String>,
        /// Extra folders to search first.
        #[arg(long = "path", value_name = "DIR")]
        path: Vec<PathBuf>,
    },
    /// Write a new plugin crate (task, robot, backend or source) that builds out of tree against
    /// this checkout's plugin API, with a test.
    New {
        /// task, robot, backend or source.
        kind: String,
        /// The plugin's name, the one scenes use (lower case, digits, `_`).
        name: String,
        /// Folder to write the crate in (it becomes DIR/NAME).
        #[arg(long, value_name = "DIR", default_value = ".")]
        path: PathBuf,
        /// The plugin API crate (default: this checkout's framework/plugin-api).
        #[arg(long, value_name = "DIR")]
        api: Option<PathBuf>,
    },
    /// Validate a scene, load its plugins, print DoF, joints, limits and parameters, and
    /// solve its first tick from the start state: an infeasible start is refused (exit 2)
    /// naming the conflicting tasks; a task that contributes no rows is warned of.
    Check {
        /// The scene file (TOML).
        scene: PathBuf,
    },
    /// Run a scene over its backend (without a [backend]: the ideal one, joints follow ṡ
    /// exactly) and write its log, the trajectory, a summary and plots.
    Run {
        /// The scene file (TOML).
        scene: PathBuf,
        /// Output folder (default: runs/SCENE-UTCSTAMP).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Duration in s, or with a unit (`5s`, `500ms`); default: the scene's.
        #[arg(long, value_name = "S")]
        duration: Option<String>,
        /// Write the QPs solved to FILE (the format of docs/qp-format.md).
        #[arg(long, value_name = "FILE")]
        dump_qp: Option<PathBuf>,
        /// With --dump-qp: only ticks A..B (half-open).
        #[arg(long, value_name = "A..B")]
        ticks: Option<String>,
        /// Do not write the plots.
        #[arg(long)]
        no_plots: bool,
        /// Override the scene's solver: auto, clarabel or dense.
        #[arg(long, value_name = "NAME")]
        solver: Option<String>,
        /// With a [backend]: run the loops on their own threads against the wall clock
        /// (default: lockstep, virtual time).
        #[arg(long)]
        realtime: bool,
    },
    /// Drive a scene's `teleop` task from the keyboard, in real time, with a terminal
    /// screen of the joints, the constraints and the input; `q` stops (docs/teleop.md).
    Teleop {
        /// The scene file (TOML), with a `teleop` task.
        scene: PathBuf,
        /// Output folder (default: runs/SCENE-UTCSTAMP).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Duration in s, or with a unit; default: the scene's.
        #[arg(long, value_name = "S")]
        duration: Option<String>,
        /// Do not write the plots.
        #[arg(long)]
        no_plots: bool,
    },
    /// Re-make a run's summary (report.json) and plots from its log (run.mcap), a killed
    /// run's or a real robot's too.
    ///
    /// A killed run's log is read up to its last whole record and repaired: completed in
    /// place (its records kept byte for byte, the cut record dropped, summary and footer
    /// added), so that every MCAP reader opens it. A damaged log is read around its damage
    /// (each damaged region listed on stderr and in report.json's `damage`). Exit codes:
    /// 0 the report was made from a complete log or a killed run's; 2 refused, no report
    /// (not an MCAP log: an empty file, other bytes, a FIFO or device, a folder without
    /// run.mcap, more than 16 GiB); 6 the report was made from a damaged log (distinct from
    /// `run`'s 5, drives not confirmed off).
    Report {
        /// A run folder (its run.mcap) or an MCAP file.
        input: PathBuf,
        /// Where to write report.json and the plots (default: the log's folder).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Do not write the plots.
        #[arg(long)]
        no_plots: bool,
        /// Leave a killed run's log as it is (do not complete it in place).
        #[arg(long)]
        no_repair: bool,
    },
    /// Re-solve a QP file (e.g. from `run --dump-qp`, or tests/qp-corpus) with a solver.
    Qp {
        /// The QP file (JSON).
        file: PathBuf,
        /// Solver: clarabel (default), dense, or auto (dense without cones).
        #[arg(long, default_value = "clarabel")]
        solver: String,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Time the optimizer tick of a scene (kinematics, assembly, solve) for every solver
    /// that can take it. Build with --release for meaningful numbers.
    Bench {
        /// The scene file (TOML).
        scene: PathBuf,
        /// Ticks to time (default 2000, at most the scene's duration).
        #[arg(long, default_value_t = 2000)]
        ticks: u64,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Print a frame's pose (the gripper's by default), its world-frame Jacobian and the
    /// actuator values; or, with --check, compare every frame's Jacobian with finite
    /// differences (exit 1 when one is off by more than 1e-6).
    Kinematics {
        /// The scene file (TOML).
        scene: PathBuf,
        /// State as comma-separated values, one per joint: SI numbers or values with a
        /// unit without spaces (`45deg`, `10mm`). Default: the scene's start state.
        #[arg(long, value_name = "V1,V2,...", allow_hyphen_values = true)]
        state: Option<String>,
        /// The frame to print (`fulcrum check` lists them), e.g. `arm.panda_link4`.
        #[arg(long, default_value = "gripper")]
        frame: String,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
        /// Check every frame's Jacobian against central finite differences at the start
        /// state (or --state) and at 20 random states within the limits.
        #[arg(long)]
        check: bool,
    },
}

fn main() -> ExitCode {
    // Like other Unix tools, end quietly when the reader of stdout goes away
    // (`fulcrum ... | head`) instead of panicking on the broken pipe.
    // SAFETY: setting a signal disposition to its default before any thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    match run_command(cli.command) {
        Ok(code) => ExitCode::from(code),
        Err(msg) => {
            errln!("{msg}");
            ExitCode::from(lifecycle::exit::REFUSED)
        }
    }
}

/// Runs a subcommand: its exit code, or why it refused.
fn run_command(command: Command) -> Result<u8, String> {
    match command {
        Command::Plugins { describe, path } => cmd_plugins(describe, path).map(|()| 0),
        Command::New {
            kind,
            name,
            path,
            api,
        } => cmd_new(&kind, &name, &path, api.as_deref()),
        Command::Check { scene } => cmd_check(scene).map(|()| 0),
        Command::Kinematics {
            scene,
            state,
            frame,
            json,
            check,
        } => load(&scene).and_then(|(_, a)| {
            kinematics::cmd_kinematics(
                a,
                kinematics::Options {
                    state,
                    frame,
                    json,
                    check,
                },
            )
        }),
        Command::Teleop {
            scene,
            out,
            duration,
            no_plots,
        } => {
            let duration = duration
                .map(|d| lifecycle::parse_duration(&d))
                .transpose()?;
            cmd_teleop(RunOptions {
                out,
                duration,
                no_plots,
                realtime: true,
                ..RunOptions::new(scene)
            })
        }
        Command::Run {
            scene,
            out,
            duration,
            dump_qp,
            ticks,
            no_plots,
            solver,
            realtime,
        } => {
            let duration = duration
                .map(|d| lifecycle::parse_duration(&d))
                .transpose()?;
            let ticks = ticks.map(|t| parse_tick_range(&t)).transpose()?;
            cmd_run(RunOptions {
                out,
                duration,
                dump_qp,
                ticks,
                no_plots,
                solver,
                realtime,
                ..RunOptions::new(scene)
            })
        }
        Command::Report {
            input,
            out,
            no_plots,
            no_repair,
        } => cmd_report(&input, out.as_deref(), no_plots, no_repair),
        Command::Qp { file, solver, json } => qp::cmd_qp(&file, &solver, json).map(|()| 0),
        Command::Bench { scene, ticks, json } => bench::cmd_bench(&scene, ticks, json).map(|()| 0),
    }
}

fn cmd_new(
    kind: &str,
    name: &str,
    path: &std::path::Path,
    api: Option<&std::path::Path>,
) -> Result<u8, String> {
    new::new_plugin(kind, name, path, api).map(|root| {
        outln!("wrote {}", root.display());
        outln!(
            "next: cd {} && cargo build && fulcrum plugins --path {}",
            root.display(),
            root.join("target/debug").display()
        );
        0
    })
}

/// Drives the scene from the keyboard, in real time.
fn cmd_teleop(opts: RunOptions) -> Result<u8, String> {
    signals::install();
    let mut keyboard = Keyboard::default();
    lifecycle::run(&opts, Some(&mut keyboard), &mut Stdio)
        .map(|outcome| lifecycle::exit_code(&outcome))
}

fn cmd_run(opts: RunOptions) -> Result<u8, String> {
    // From here a signal is a request to stop in a controlled way.
    signals::install();
    lifecycle::run(&opts, None, &mut Stdio).map(|outcome| lifecycle::exit_code(&outcome))
}

/// Re-makes a run's report from its log; the exit code says what the findings found.
fn cmd_report(
    input: &std::path::Path,
    out: Option<&std::path::Path>,
    no_plots: bool,
    no_repair: bool,
) -> Result<u8, String> {
    fulcrum_report::from_log::report(input, out, no_plots, !no_repair).map(|(path, r)| {
        print_log_report(&path, &r);
        let found = fulcrum_report::from_log::findings(&r);
        for line in &found.notes {
            outln!("  {line}");
        }
        for line in &found.warnings {
            errln!("{line}");
        }
        found.exit_code
    })
}

/// Parses `A..B`.
fn parse_tick_range(s: &str) -> Result<(u64, u64), String> {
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

fn cmd_plugins(describe: Option<String>, extra: Vec<PathBuf>) -> Result<(), String> {
    let dirs = default_search_path(&extra);
    let mut reg = Registry::new();
    let found = reg.discover(&dirs);
    if let Some(name) = describe {
        describe_plugin(&plugin_named(&found, &name)?.info);
        return Ok(());
    }
    list_plugins(&found);
    // Plugins are code that runs in this process: the search path is the list of folders
    // whose code the user trusts, so it is printed whole (docs/plugin-abi.md, "Trust").
    outln!(
        "search path (folders whose code you trust; only {}fulcrum_{{plugin,robot,task,backend}}_*{} files are opened):",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    );
    for d in &dirs {
        outln!("  {}", d.display());
    }
    Ok(())
}

/// The first plugin found named `name`, or an error listing the ones found.
fn plugin_named(
    found: &[Discovered],
    name: &str,
) -> Result<std::sync::Arc<fulcrum_host::loader::Library>, String> {
    found
        .iter()
        .find_map(|d| match d {
            Discovered::Plugin(l) if l.info.name == name => Some(l.clone()),
            _ => None,
        })
        .ok_or_else(|| {
            let names: Vec<String> = found
                .iter()
                .filter_map(|d| match d {
                    Discovered::Plugin(l) => Some(l.info.name.clone()),
                    _ => None,
                })
                .collect();
            format!("no plugin named `{name}`; found: {}", names.join(", "))
        })
}

/// `plugins --describe`: what a plugin is, and each parameter it declares.
fn describe_plugin(i: &fulcrum_host::loader::PluginInfo) {
    outln!(
        "{} ({} plugin, version {}, ABI {})",
        i.name,
        i.kind,
        i.version,
        i.abi_version
    );
    outln!("  {}", i.description);
    outln!("  file: {}", i.path.display());
    if i.params.is_empty() {
        outln!("  parameters: none");
    } else {
        outln!("  parameters:");
        for p in &i.params {
            let unit = p.unit();
            let default = match &p.default {
                Some(v) => format!(
                    "default {v}{}",
                    if unit.is_empty() {
                        String::new()
                    } else {
                        format!(" {unit}")
                    }
                ),
                None => "required".into(),
            };
            let mut ty = p.ty.name().to_string();
            if p.len > 0 {
                ty = format!("{ty} [{}]", p.len);
            }
            if !unit.is_empty() {
                ty = format!("{ty}, {unit}");
            }
            if !p.choices.is_empty() {
                ty = format!("{ty}, one of {}", p.choices.join("|"));
            }
            outln!("    {:<14} {:<28} {:<28} {}", p.name, ty, default, p.doc);
        }
    }
}

/// The plugins found, in search order (a name found again is shadowed), and the files
/// skipped.
fn list_plugins(found: &[Discovered]) {
    outln!(
        "{:<16} {:<8} {:<9} {:<4} file",
        "name",
        "kind",
        "version",
        "ABI"
    );
    let mut seen: Vec<String> = Vec::new();
    for d in found {
        match d {
            Discovered::Plugin(l) => {
                let i = &l.info;
                let shadow = if seen.contains(&i.name) {
                    "  (shadowed by an earlier one)"
                } else {
                    ""
                };
                outln!(
                    "{:<16} {:<8} {:<9} {:<4} {}{shadow}",
                    i.name,
                    i.kind.name(),
                    i.version,
                    i.abi_version,
                    i.path.display()
                );
                seen.push(i.name.clone());
            }
            Discovered::Skipped(e) => outln!("skipped: {e}"),
        }
    }
}

fn load(scene: &std::path::Path) -> Result<(Scene, fulcrum_host::Assembled), String> {
    let s = Scene::load(scene).map_err(|e| e.to_string())?;
    let mut reg = Registry::new();
    let a = assemble(&s, &mut reg).map_err(|e| e.to_string())?;
    Ok((s, a))
}

/// `fulcrum check`: everything `run` does before its first tick (every robot and task
/// created with its parameters validated, the controller and its solvers built, the
/// backend's parameters validated without opening its device), so that a scene `check`
/// accepts is one `run` accepts; then that first tick, so that a start `run` would hold
/// and FAULT on (infeasible) is refused here, and a task that adds nothing is said.
fn cmd_check(path: PathBuf) -> Result<(), String> {
    let scene = Scene::load(&path).map_err(|e| e.to_string())?;
    let mut reg = Registry::new();
    // The run's own check (the implicit ideal backend, the input source), so that check and
    // run refuse the same scenes; what it built is what is printed.
    let mut b = fulcrum_launch::check(&scene, &mut reg, &fulcrum_launch::Overrides::default())?;
    // Tick 0 as `run` solves it (from the start state): an infeasible start is refused here
    // rather than held and faulted at run; what is only worth knowing is said after the
    // listing.
    let first = first_tick(&scene, &mut b)?;
    outln!("scene {} ({}): OK", scene.name, path.display());
    if !scene.description.is_empty() {
        outln!("  {}", scene.description);
    }
    outln!("robots (base first):");
    for r in &b.robots {
        outln!(
            "  {} = plugin `{}` ({})",
            r.name,
            r.plugin,
            r.path.display()
        );
        print_params(&r.parameters);
    }
    print_joints(&b);
    let frames: Vec<&str> = b
        .controller
        .chain()
        .frames()
        .iter()
        .map(|f| f.name.as_str())
        .collect();
    outln!("frames: {}", frames.join(", "));
    outln!("tasks (level 0 is the highest priority):");
    for t in &b.tasks {
        outln!(
            "  {} = plugin `{}`, level {}, weight {} ({})",
            t.name,
            t.plugin,
            t.level,
            t.weight,
            t.path.display()
        );
        print_params(&t.parameters);
    }
    print_optimizer(&b);
    outln!("tick 0 (from the scene's start state): {first}");
    for w in idle_tasks(&b) {
        errln!("warning: {w}");
    }
    // The scene's own backends only: the ideal one of a scene without `[backend]` is implied.
    if !scene.backends.is_empty() {
        print_backends(&b);
    }
    Ok(())
}

/// A plugin instance's validated parameters, one a line, in their units.
fn print_params(
    params: &[(
        fulcrum_host::loader::ParamSpec,
        fulcrum_host::loader::ParamValue,
    )],
) {
    for (spec, v) in params {
        let u = spec.unit();
        outln!(
            "    {:<14} = {v}{}",
            spec.name,
            if u.is_empty() {
                String::new()
            } else {
                format!(" {u}")
            }
        );
    }
}

/// The chain's joints (limits, speed limit, start) and its actuators, if it has any.
fn print_joints(b: &fulcrum_host::assemble::Built) {
    let chain = b.controller.chain();
    outln!("DoF: {}", chain.dof());
    outln!(
        "  {:<10} {:<36} {:<36} {:<36} start",
        "joint",
        "lower",
        "upper",
        "max speed"
    );
    for (j, s) in chain.joints().iter().zip(&b.start) {
        outln!(
            "  {:<10} {:<36} {:<36} {:<36} {}",
            j.name,
            fmt_coord(j.lower, j.motion),
            fmt_coord(j.upper, j.motion),
            if j.max_speed.is_finite() {
                format!("{} {}", j.max_speed, j.motion.speed_unit())
            } else {
                "none".into()
            },
            fmt_coord(*s, j.motion)
        );
    }
    if !chain.actuators().is_empty() {
        outln!("actuators: {}", chain.actuators().len());
        for c in chain.actuators() {
            outln!(
                "  {:<10} max speed {}",
                c.name,
                if c.max_speed.is_finite() {
                    format!("{} {}", c.max_speed, c.motion.speed_unit())
                } else {
                    "none".into()
                }
            );
        }
    }
}

/// The optimizer's line: its period and duration, the QP's shape, the solvers, the budget.
fn print_optimizer(b: &fulcrum_host::assemble::Built) {
    let o = &b.optimizer;
    let solvers = b.controller.solver_names();
    let fallbacks = b.controller.fallback_names();
    outln!(
        "optimizer: dt {} s, duration {} s ({} ticks), {} priority level(s){}, {} rows per tick, solver {}, fallback {}, solve budget {}",
        o.dt,
        o.duration,
        (o.duration / o.dt).round(),
        b.controller.levels(),
        match (b.controller.levels() > 1, o.lower_level_failure) {
            (false, _) => "",
            (true, fulcrum_core::LowerLevelFailure::KeepAbove) => {
                " (a failed lower level sends the level above's answer)"
            }
            (true, fulcrum_core::LowerLevelFailure::Hold) => " (a failed lower level holds)",
        },
        b.controller.rows_per_tick(),
        solvers.join(" / "),
        if fallbacks.is_empty() {
            "none".to_string()
        } else {
            fallbacks.join(" / ")
        },
        match o.max_solve_time {
            Some(b) => format!("{:.3} ms", b * 1e3),
            None => format!(
                "none on the virtual clock, {:.3} ms in real time",
                o.solve_budget(true) * 1e3
            ),
        }
    );
}

/// Each backend and the joints it drives.
fn print_backends(b: &fulcrum_host::assemble::Built) {
    for be in &b.backends {
        let names: Vec<&str> = be
            .joints
            .iter()
            .map(|&j| b.controller.chain().joints()[j].name.as_str())
            .collect();
        outln!(
            "backend `{}`: plugin `{}` ({}) for {}, parameters validated (the device is opened by `run` only)",
            be.name,
            be.plugin,
            be.file.display(),
            if names.len() == b.controller.chain().dof() {
                "every joint".to_string()
            } else {
                names.join(", ")
            }
        );
    }
}

/// Tick 0 of the scene, solved as `run` solves it: the tasks latch their references at the
/// start state and the controller ticks once there (no operator input, which holds a
/// `teleop` task; a run over a real robot plans from where the robot is, which `check`
/// cannot know). An infeasible tick is refused at the `[[task]]` of the first conflicting
/// task, naming them all (the controller's minimal conflicting set); any other outcome is
/// said in words, for the listing.
fn first_tick(scene: &Scene, b: &mut fulcrum_host::assemble::Built) -> Result<String, String> {
    let c = &mut b.controller;
    let mut sdot = nalgebra::DVector::zeros(c.chain().dof());
    c.start(&b.start)
        .and_then(|()| c.tick(&b.start, 0.0, 0, &mut sdot))
        .map_err(|e| format!("{}: tick 0, from the scene's start state: {e}", scene.source.path.display()))
        .and_then(|o| {
            use fulcrum_core::SolveStatus;
            let rescued = match &o.fallback {
                Some(f) if f.rescued => format!(
                    " (by the fallback {}: the primary {})",
                    f.solver, f.primary
                ),
                _ => String::new(),
            };
            match &o.status {
                SolveStatus::Solved => Ok(format!(
                    "solved{rescued}, {} row(s) active at the answer{}",
                    o.active_rows,
                    levels_words(&c.level_report(&sdot), o.lower_level_failure.as_ref())
                )),
                SolveStatus::Infeasible => Err(infeasible_start(scene, &o)),
                // A solver's own failure (a cap, a budget) is the run's to count and hold.
                other => Ok(format!(
                    "{} ({}): a run holds such ticks and FAULTs after [servo] qp_failures_to_fault in a row",
                    other.name(),
                    o.detail
                )),
            }
        })
}

/// Each priority level's residual at tick 0, when there is more than one: which levels the
/// answer meets exactly, which a level above fixed before they were reached, and which
/// failed (`failed`: a level below the first, whose failure sent the level above's answer).
fn levels_words(levels: &[fulcrum_core::LevelReport], failed: Option<&(usize, String)>) -> String {
    if levels.len() < 2 {
        return String::new();
    }
    let mut s = String::new();
    for (k, l) in levels.iter().enumerate() {
        let why = match failed {
            Some((f, words)) if k == *f => format!(
                ", failed ({words}): the answer sent is level {}'s",
                levels[k - 1].level
            ),
            Some((f, _)) if k > *f => format!(", not reached: level {} failed", levels[*f].level),
            _ if l.solved => String::new(),
            _ => ", not solved: the levels above fix the joint rates".to_string(),
        };
        s.push_str(&format!(
            "\n  level {} ({}): residual {:.3e}{why}",
            l.level,
            l.tasks.join(", "),
            l.residual,
        ));
        if !l.blocked_by.is_empty() {
            s.push_str(&format!(", held back by {}", l.blocked_by.join(", ")));
        }
    }
    s
}

/// The refusal of an infeasible tick 0: located at the first conflicting task.
fn infeasible_start(scene: &Scene, o: &fulcrum_core::TickOutcome) -> String {
    let names: Vec<String> = o
        .conflicting_tasks
        .iter()
        .map(|t| {
            if scene.tasks.iter().any(|s| &s.name.0 == t) {
                format!("`{t}`")
            } else {
                t.clone()
            }
        })
        .collect();
    let message = if names.is_empty() {
        format!(
            "tick 0 is infeasible from the scene's start state ({}); no smaller set of tasks \
             reproduces the conflict",
            o.detail
        )
    } else {
        format!(
            "tick 0 is infeasible from the scene's start state: conflicting tasks: {} (no \
             joint rates satisfy their constraints together)",
            names.join(", ")
        )
    };
    let help = "constraints that some rates satisfy at the start state (a `run` would hold \
                every tick and FAULT after [servo] qp_failures_to_fault in a row)"
        .to_string();
    let span = o
        .conflicting_tasks
        .iter()
        .find_map(|t| scene.tasks.iter().find(|s| &s.name.0 == t))
        .map(|s| s.name.1.clone());
    match span {
        Some(span) => scene.source.error(span, message, Some(help)).to_string(),
        None => format!("{}: {message}", scene.source.path.display()),
    }
}

/// The tasks that contribute nothing to the QP (no objective rows, no inequality rows, no
/// cones, no bounds), each said with its name: such a task changes nothing in a run, which
/// is rarely what its scene means (`joint_speed` over actuators without speed limits).
fn idle_tasks(b: &fulcrum_host::assemble::Built) -> Vec<String> {
    b.controller
        .tasks()
        .iter()
        .filter_map(|t| {
            let s = t.model.shape();
            let idle = s.objective_rows == 0
                && s.inequality_rows == 0
                && s.cone_dims.is_empty()
                && !s.bounds;
            idle.then(|| {
                format!(
                    "task `{}`: contributes no rows (no objective rows, no inequality rows, no \
                     cones, no bounds): it changes nothing in a run{}{}",
                    t.name,
                    match b.tasks.iter().find(|i| i.name == t.name) {
                        Some(i) if i.plugin == "joint_speed" => {
                            "; none of its actuators has a speed limit (give them one in \
                             [[robot]] actuator_limits)"
                        }
                        _ => "",
                    },
                    if s.outputs.is_empty() {
                        String::new()
                    } else {
                        format!(" (it only writes its outputs: {})", s.outputs.join(", "))
                    }
                )
            })
        })
        .collect()
}

/// What `fulcrum report` found in a log.
fn print_log_report(path: &std::path::Path, r: &serde_json::Value) {
    outln!(
        "log {}: {} ticks to t = {} s{}",
        r["log"].as_str().unwrap_or("?"),
        r["ticks_run"],
        r["last_t"],
        if r["damaged"] == true {
            " (damaged: the report is made from the records around the damage, listed below)"
        } else if r["complete"] == false {
            " (incomplete: the log ends before its footer; every whole record before the cut read)"
        } else {
            ""
        }
    );
    for line in lifecycle::figure_lines(r) {
        outln!("{line}");
    }
    outln!("  statuses: {}", r["status_counts"]);
    outln!("  wrote {}", path.display());
}
