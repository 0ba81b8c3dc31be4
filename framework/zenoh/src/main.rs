//! `fulcrum-zenoh run SCENE`: `fulcrum run` with the Zenoh console bridge joined to the
//! run. The endpoints come from the scene's `[zenoh]` table or the command line (which
//! replaces them); the scene's `[input] source = "zenoh"` makes `servo_cv` the operator's
//! input. Real time always. A separate binary so that `fulcrum` itself does not carry
//! Zenoh's 279 crates (docs/teleop.md "A console over Zenoh").

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use fulcrum_host::Scene;
use fulcrum_launch::Launch;
use fulcrum_lifecycle::{self as lifecycle, FrontEnd, RunOptions, Stdio};
use fulcrum_runtime::{Ended, RunReport, Sink};
use fulcrum_zenoh::{Bridge, Endpoints};

#[derive(Parser)]
#[command(
    name = "fulcrum-zenoh",
    version,
    about = "Run a Fulcrum scene with a console over Zenoh (CRTK topics under fulcrum/SCENE/)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scene in real time with the Zenoh bridge: servo_cv and set in; measured_cp,
    /// measured_js, operating_state and events out.
    Run {
        /// The scene file (TOML).
        scene: PathBuf,
        /// Listen on this endpoint (`tcp/127.0.0.1:7447`); replaces the scene's.
        #[arg(long, value_name = "ENDPOINT")]
        listen: Vec<String>,
        /// Connect to this endpoint; replaces the scene's.
        #[arg(long, value_name = "ENDPOINT")]
        connect: Vec<String>,
        /// Output folder (default: runs/SCENE-UTCSTAMP).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Duration in s, or with a unit (`5s`, `500ms`); default: the scene's.
        #[arg(long, value_name = "S")]
        duration: Option<String>,
        /// Do not write the plots.
        #[arg(long)]
        no_plots: bool,
        /// Override the scene's solver: auto, clarabel or dense.
        #[arg(long, value_name = "NAME")]
        solver: Option<String>,
    },
}

/// The bridge as the run's remote front end.
struct ZenohRemote {
    /// Endpoints from the command line (they replace the scene's when given).
    cli: Endpoints,
    bridge: Option<Bridge>,
    /// Whether `servo_cv` is the operator's input.
    drives: bool,
    joints: Vec<String>,
}

impl FrontEnd for ZenohRemote {
    fn name(&self) -> &str {
        "zenoh"
    }

    fn open(&mut self, scene: &Scene) -> Result<(), String> {
        let endpoints = if self.cli.listen.is_empty() && self.cli.connect.is_empty() {
            let z = scene.zenoh.clone().ok_or_else(|| {
                format!(
                    "scene `{}` has no [zenoh] table: give the endpoints with --listen or \
                     --connect (e.g. --listen tcp/127.0.0.1:7447)",
                    scene.name
                )
            })?;
            Endpoints {
                listen: z.listen,
                connect: z.connect,
            }
        } else {
            self.cli.clone()
        };
        let input = scene.input.as_ref();
        self.drives = input.is_some_and(|i| i.source.0 == "zenoh");
        let frame = input.map_or(fulcrum_core::CommandFrame::World, |i| i.frame);
        let silence = scene
            .input
            .as_ref()
            .map_or(fulcrum_host::scene::DEFAULT_INPUT_TIMEOUT, |i| i.timeout);
        let tools: Vec<String> = input
            .map(|i| i.tools.iter().map(|(t, _)| t.clone()).collect())
            .unwrap_or_default();
        let bridge = Bridge::open(&scene.name, &endpoints, frame, silence, &tools)?;
        let p = bridge.prefix();
        let per_tool = |topic: &str| -> String {
            if tools.is_empty() {
                format!("{p}/{topic}")
            } else {
                tools
                    .iter()
                    .map(|t| format!("{p}/{t}/{topic}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            }
        };
        fulcrum_lifecycle::errln!(
            "zenoh: {p} on listen {:?} connect {:?}; in: {}{}, {p}/set; out: {}{}, \
             {p}/measured_js, {p}/operating_state, {p}/events",
            endpoints.listen,
            endpoints.connect,
            per_tool("servo_cv"),
            if self.drives {
                " (the operator)"
            } else {
                " (not read: the scene's [input] is not zenoh)"
            },
            per_tool("measured_cp"),
            if tools.is_empty() {
                String::new()
            } else {
                format!(", {p}/measured_cp (the gripper)")
            },
        );
        self.bridge = Some(bridge);
        Ok(())
    }

    fn attach(&mut self, scene: &Scene, launch: &mut Launch) -> Result<(), String> {
        let bridge = self
            .bridge
            .as_mut()
            .ok_or("zenoh: the bridge is not open")?;
        if self.drives {
            launch.input = Some(fulcrum_launch::operator(scene, Box::new(bridge.input())));
        }
        let schedule = launch.changes.take();
        launch.changes = bridge
            .changes(schedule)
            .map(|c| Box::new(c) as Box<dyn fulcrum_runtime::ChangeSource>);
        self.joints = launch.joints.iter().map(|(j, _)| j.clone()).collect();
        launch
            .notes
            .push("a console over Zenoh joins this run: real time".into());
        Ok(())
    }

    fn sink<'a>(&'a mut self, reporter: &'a mut dyn Sink) -> Box<dyn Sink + 'a> {
        match &self.bridge {
            Some(b) => Box::new(b.sink(reporter, self.joints.clone())),
            None => Box::new(reporter),
        }
    }

    fn finish(&mut self, report: &RunReport, ended: &Ended) {
        let Some(b) = &self.bridge else { return };
        if let Some(f) = &report.fault {
            b.publish_state("FAULT", &format!("t = {} s: {}", f.t, f.message));
        }
        b.publish_state("DISABLED", &format!("run ended: {}", ended.name()));
    }

    fn report(&self) -> Vec<String> {
        let Some(b) = &self.bridge else {
            return Vec::new();
        };
        let c = b.counts();
        let n = |a: &std::sync::atomic::AtomicU64| a.load(std::sync::atomic::Ordering::Relaxed);
        vec![format!(
            "zenoh {}: servo_cv {} received ({} unreadable), set {} received ({} refused unread), {} published ({} failed)",
            b.prefix(),
            n(&c.commands),
            n(&c.bad_commands),
            n(&c.sets),
            n(&c.bad_sets),
            n(&c.published),
            n(&c.publish_errors)
        )]
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let r = match cli.command {
        Command::Run {
            scene,
            listen,
            connect,
            out,
            duration,
            no_plots,
            solver,
        } => (|| {
            for e in listen.iter().chain(&connect) {
                fulcrum_host::scene::check_endpoint(e)?;
            }
            let duration = duration
                .map(|d| lifecycle::parse_duration(&d))
                .transpose()?;
            lifecycle::signals::install();
            let mut remote = ZenohRemote {
                cli: Endpoints { listen, connect },
                bridge: None,
                drives: false,
                joints: Vec::new(),
            };
            let opts = RunOptions {
                out,
                duration,
                no_plots,
                solver,
                realtime: true,
                ..RunOptions::new(scene)
            };
            let result = lifecycle::run(&opts, Some(&mut remote), &mut Stdio);
            if let Some(b) = remote.bridge.take() {
                b.close();
            }
            result.map(|outcome| lifecycle::exit_code(&outcome))
        })(),
    };
    match r {
        Ok(code) => ExitCode::from(code),
        Err(msg) => {
            fulcrum_lifecycle::errln!("{msg}");
            ExitCode::from(lifecycle::exit::REFUSED)
        }
    }
}
