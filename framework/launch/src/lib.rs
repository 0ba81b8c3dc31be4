//! A scene made into a run. [`prepare`] turns a parsed [`Scene`] and the command line's
//! overrides into everything [`fulcrum_runtime::run`] needs: the controller, the servo
//! over the scene's backend, the loops' rates and scheduling, and what the report needs
//! to know about them. Every run goes this one way: a scene without a `[backend]` runs
//! over the `ideal` backend plugin (the kinematic simulation: the joints are where they
//! were commanded), with the servo period equal to the optimizer period, so the servo
//! forwards each tick's setpoint and `s ← s + ṡ ΔT` holds to the bit.
//!
//! The rules that keep hardware safe live here, below every front end: a backend that
//! declares `hardware` always runs in real time (lockstep would send a 10 s motion in a
//! second of wall time). A scene of several `[[backend]]` tables (one per arm) runs one
//! servo over a [`fulcrum_runtime::BackendGroup`] of them: one supervisor, so that a fault
//! on either arm stops both.

use std::path::PathBuf;

use fulcrum_core::{CommandMode, Controller, Motion};
use fulcrum_host::assemble::{
    build_checked_with, build_with_tasks, Built, BuiltBackend, ExtraTasks, RobotInstance,
    TaskInstance,
};
use fulcrum_host::scene::{
    BackendSpec, JointServoSpec, OptimizerSpec, RuntimeSpec, ServoSpec, DEFAULT_SERVO_DT,
};
use fulcrum_host::{Registry, Scene};
use fulcrum_runtime::{Gains, Mode, PlanBasis, RunConfig, Servo, ServoConfig, ThreadPolicy};

/// The backend plugin a scene without `[backend]` runs over.
pub const IDEAL_BACKEND: &str = "ideal";

/// Telemetry channel capacity, records: 40 s of optimizer ticks at 100 Hz.
pub const TELEMETRY_CAPACITY: usize = 4096;

/// What the command line may change in a scene.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Overrides {
    /// Run duration, s (the scene's `[optimizer] duration` otherwise).
    pub duration: Option<f64>,
    /// Solver name (`auto`, `clarabel`, `dense`).
    pub solver: Option<String>,
    /// Real-time scheduling even over a simulated backend.
    pub realtime: bool,
    /// Optimizer ticks whose QPs are kept, half-open.
    pub dump_ticks: Option<(u64, u64)>,
}

/// One backend of a run (of several, one per arm, or the only one).
#[derive(Clone, Debug, PartialEq)]
pub struct BackendPart {
    /// Instance name.
    pub name: String,
    /// Plugin name.
    pub plugin: String,
    /// Library file.
    pub file: PathBuf,
    /// Position or effort commands.
    pub command_mode: CommandMode,
    /// Whether it drives real hardware.
    pub hardware: bool,
    /// The joints it drives, by name.
    pub joints: Vec<String>,
}

/// The backend a run drives.
#[derive(Clone, Debug, PartialEq)]
pub struct BackendInfo {
    /// Plugin name (the plugins joined by `+` over several backends).
    pub plugin: String,
    /// Library file.
    pub file: PathBuf,
    /// Position or effort commands.
    pub command_mode: CommandMode,
    /// Whether it drives real hardware.
    pub hardware: bool,
    /// Whether it is the ideal backend (measured = commanded): the report then shows the
    /// commanded figures only, as a kinematic simulation's.
    pub ideal: bool,
    /// Whether the scene named it (false: the implicit ideal backend).
    pub from_scene: bool,
    /// Each backend, in scene order (one for a single `[backend]`).
    pub parts: Vec<BackendPart>,
}

/// A scene's suture task: the suture figures (the drift of its centre, the rotation about
/// its start z axis) are about its frame, whichever tool that is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Suture {
    /// The task's name.
    pub task: String,
    /// Its `frame` parameter: the frame's name as the scene gives it.
    pub frame: String,
    /// The frame's chain index.
    pub index: usize,
    /// Whether it is the chain's gripper (the last tool's tool frame), whose pose the
    /// records carry anyway.
    pub is_gripper: bool,
}

/// The first task of plugin `suture` and its frame.
pub fn suture_of(tasks: &[TaskInstance], controller: &Controller) -> Option<Suture> {
    let task = tasks.iter().find(|t| t.plugin == "suture")?;
    let (index, frame) = task.parameters.iter().find_map(|(spec, v)| match v {
        fulcrum_host::loader::ParamValue::Frame(i, name) if spec.name == "frame" => {
            Some((*i, name.clone()))
        }
        _ => None,
    })?;
    Some(Suture {
        task: task.name.clone(),
        frame,
        index,
        is_gripper: index == controller.chain().gripper_index(),
    })
}

/// A run ready to start.
pub struct Launch {
    /// The optimizer tick.
    pub controller: Controller,
    /// The servo over the backend.
    pub servo: Servo,
    /// The scene's start state (SI).
    pub start: Vec<f64>,
    /// Rates, duration, scheduling.
    pub config: RunConfig,
    /// The `[optimizer]` settings.
    pub optimizer: OptimizerSpec,
    /// The robots, base first.
    pub robots: Vec<RobotInstance>,
    /// The tasks, in scene order.
    pub tasks: Vec<TaskInstance>,
    /// The backend.
    pub backend: BackendInfo,
    /// The joints, name and kind, in state order.
    pub joints: Vec<(String, Motion)>,
    /// The task outputs the records carry (at most [`fulcrum_runtime::MAX_OUTPUTS`]).
    pub outputs: Vec<String>,
    /// The tasks whose active rows the records carry, in their order
    /// ([`fulcrum_runtime::runner::active_task_indices`]): those with inequality rows,
    /// cones or bounds.
    pub active_tasks: Vec<String>,
    /// The scene's (first) suture task, which the suture figures are about; `None` in a
    /// scene without one.
    pub suture: Option<Suture>,
    /// Real time (true) or lockstep.
    pub realtime: bool,
    /// Things the user should know before the run starts (e.g. real time forced).
    pub notes: Vec<String>,
    /// The operator's input, in a scene with `[input]`.
    pub input: Option<fulcrum_runtime::Operator>,
    /// The tools that input drives (`[input] tools`), empty for one stream.
    pub input_tools: Vec<String>,
    /// Their tool frames (chain indices), in the same order.
    pub input_tool_frames: Vec<usize>,
    /// Live parameter changes: the scene's `[[change]]` schedule, if it has one.
    pub changes: Option<Box<dyn fulcrum_runtime::ChangeSource>>,
}

/// The scene's input source, checked by the runtime with the scene's time-out. `plugin`:
/// the source plugin the build created, when `[input] source` names one (none when
/// `checking`: nothing is created then).
fn make_input(
    scene: &Scene,
    plugin: Option<Box<dyn fulcrum_core::InputSource>>,
    checking: bool,
) -> Result<Option<fulcrum_runtime::Operator>, String> {
    let Some(spec) = &scene.input else {
        return Ok(None);
    };
    let source: Box<dyn fulcrum_core::InputSource> = match spec.source.0.as_str() {
        "recorded" => {
            let (file, span) = spec
                .file
                .as_ref()
                .ok_or("[input] source = \"recorded\" needs a `file`")?;
            // A run's log (run.mcap) replays the commands that run received, tick for tick.
            let is_log = file.extension().is_some_and(|x| x == "mcap");
            let tools: Vec<String> = spec.tools.iter().map(|(t, _)| t.clone()).collect();
            let rec = if is_log {
                fulcrum_input::Recorded::open_log_for(file, scene.optimizer.dt, &tools)
            } else {
                fulcrum_input::Recorded::open_for(file, spec.frame, &tools)
            }
            .map_err(|e| {
                scene
                    .source
                    .error(span.clone(), format!("[input] file: {e}"), None)
                    .to_string()
            })?;
            Box::new(rec)
        }
        // One adversary per tool, seeded `seed`, `seed + 1`, ...: independent operators.
        "adversarial" => {
            let adversary = |k: u64| -> Box<dyn fulcrum_core::InputSource> {
                Box::new(fulcrum_input::Adversarial::new(
                    fulcrum_input::AdversarialSpec {
                        seed: spec.seed.wrapping_add(k),
                        rate: spec.rate,
                        linear: spec.speed,
                        angular: spec.angular_speed,
                        burst: spec.burst,
                        frame: spec.frame,
                    },
                ))
            };
            if spec.tools.len() > 1 {
                Box::new(fulcrum_input::PerTool::new(
                    (0..spec.tools.len() as u64).map(adversary).collect(),
                ))
            } else {
                adversary(0)
            }
        }
        // The console's commands come from the Zenoh bridge, which the front end that owns
        // the network (`fulcrum-zenoh`) attaches to the launch.
        "zenoh" => return Ok(None),
        // A source plugin (the build resolved and validated it).
        other => match plugin {
            Some(p) => p,
            // `check`: the build validated its parameters without creating it.
            None if checking => return Ok(None),
            None => return Err(format!("input source `{other}` was not created")),
        },
    };
    Ok(Some(operator(scene, source)))
}

/// `source` with the runtime's checks as the scene's `[input]` states them (its silence
/// time-out and command bounds; the defaults without one): every front end that brings
/// an operator (the keyboard, a Zenoh console) goes through this one.
pub fn operator(
    scene: &Scene,
    source: Box<dyn fulcrum_core::InputSource>,
) -> fulcrum_runtime::Operator {
    let spec = scene.input.as_ref();
    let timeout = spec.map_or(fulcrum_host::scene::DEFAULT_INPUT_TIMEOUT, |s| s.timeout);
    let bounds = spec.map_or_else(fulcrum_runtime::CommandBounds::default, |s| {
        fulcrum_runtime::CommandBounds {
            linear: s.max_speed,
            angular: s.max_angular_speed,
        }
    });
    fulcrum_runtime::Operator::new(source, timeout)
        .with_bounds(bounds)
        .with_tools(spec.map_or(1, |s| s.tools.len()))
}

/// The scene's own backends, or the ideal one.
fn with_backend(scene: &Scene) -> (Scene, bool) {
    if !scene.backends.is_empty() {
        return (scene.clone(), true);
    }
    let mut s = scene.clone();
    s.backends = vec![BackendSpec {
        name: (IDEAL_BACKEND.into(), 0..0),
        plugin: (IDEAL_BACKEND.into(), 0..0),
        parameters: Vec::new(),
        robots: Vec::new(),
        joints: Vec::new(),
    }];
    (s, false)
}

/// The one backend of a scene, or a group of its backends under one supervisor, and what
/// the report says of each.
fn backend_of(
    built: Vec<BuiltBackend>,
    joints: &[(String, Motion)],
) -> Result<(Box<dyn fulcrum_core::BackendModel>, Vec<BackendPart>), String> {
    let mut parts = Vec::new();
    let mut members = Vec::new();
    for b in built {
        let backend = b.backend.ok_or("a backend was not created")?;
        let shape = backend.shape();
        parts.push(BackendPart {
            name: b.name,
            plugin: b.plugin,
            file: b.file,
            command_mode: shape.command_mode,
            hardware: shape.hardware,
            joints: b.joints.iter().map(|&j| joints[j].0.clone()).collect(),
        });
        members.push(fulcrum_runtime::Member {
            backend,
            joints: b.joints,
        });
    }
    if members.len() == 1 {
        let only = members.pop().ok_or("no backend")?;
        return Ok((only.backend, parts));
    }
    let group = fulcrum_runtime::BackendGroup::new(members)?;
    Ok((Box::new(group), parts))
}

/// Checks the overrides on their own (before anything is built or opened).
pub fn check_overrides(o: &Overrides) -> Result<(), String> {
    if let Some(name) = &o.solver {
        if !fulcrum_host::solvers::SOLVER_NAMES.contains(&name.as_str()) {
            return Err(format!(
                "--solver `{name}`: one of {}",
                fulcrum_host::solvers::SOLVER_NAMES.join(", ")
            ));
        }
    }
    if let Some(d) = o.duration {
        if !(d > 0.0 && d.is_finite()) {
            return Err(format!("--duration {d}: must be positive and finite"));
        }
    }
    Ok(())
}

/// The servo period and the run's length in optimizer ticks, each refused where the
/// scene or the command line states it: one rule for [`check`] and [`prepare`], so that
/// nothing `check` passes is refused by `run`.
fn timing(scene: &Scene, ideal: bool, o: &Overrides) -> Result<(f64, u64), String> {
    let opt = &scene.optimizer;
    let servo = &scene.servo;
    let servo_dt = servo
        .dt
        .unwrap_or(if ideal { opt.dt } else { DEFAULT_SERVO_DT });
    fulcrum_host::scene::servo_ratio(servo_dt, opt.dt).map_err(|(msg, help)| {
        let (span, what) = match servo.dt {
            Some(_) => (servo.rate_span.clone(), "[servo] rate"),
            None => (
                opt.dt_span.clone(),
                "[optimizer] dt (with the default 1 kHz servo)",
            ),
        };
        scene
            .source
            .error(span, format!("{what}: {msg}"), Some(help))
            .to_string()
    })?;
    let ticks = match o.duration {
        Some(d) => fulcrum_host::scene::run_ticks(d, opt.dt)
            .map_err(|(msg, help)| format!("--duration {msg}: {help}"))?,
        None => fulcrum_host::scene::run_ticks(opt.duration, opt.dt).map_err(|(msg, help)| {
            scene
                .source
                .error(
                    opt.dt_span.clone(),
                    format!("[optimizer] duration {msg}"),
                    Some(help),
                )
                .to_string()
        })?,
    };
    Ok((servo_dt, ticks))
}

/// The scene as [`check`] and [`prepare`] build it: the overrides checked, the ideal
/// backend where the scene names none (and whether it named one), the solver override in.
fn scene_to_run(scene: &Scene, o: &Overrides) -> Result<(Scene, bool), String> {
    check_overrides(o)?;
    let (mut scene, from_scene) = with_backend(scene);
    if let Some(name) = &o.solver {
        scene.optimizer.solver.0 = name.clone();
    }
    Ok((scene, from_scene))
}

/// Validates everything [`prepare`] would build without creating the backend (which
/// opens its device): a front end calls it before it takes an output folder, so a
/// refused scene leaves nothing behind and touches no hardware. Returns what it built
/// (`backend` is `None`; `backend_info` names the ideal backend for a scene without one).
pub fn check(scene: &Scene, registry: &mut Registry, o: &Overrides) -> Result<Built, String> {
    check_with(scene, registry, o, &mut |_| Ok(Vec::new()))
}

/// [`check`] with `extra` tasks after the scene's (Python's `scene.add_task`).
pub fn check_with(
    scene: &Scene,
    registry: &mut Registry,
    o: &Overrides,
    extra: ExtraTasks<'_>,
) -> Result<Built, String> {
    let (scene, _) = scene_to_run(scene, o)?;
    let built = build_checked_with(&scene, registry, extra)?;
    let ideal = built.backends.iter().all(|b| b.plugin == IDEAL_BACKEND);
    timing(&scene, ideal, o)?;
    check_changes(&scene, &built.controller)?;
    make_input(&scene, None, true)?;
    Ok(built)
}

/// Each `[[change]]` of the schedule validated as the run would apply it (against the
/// scene's own values: the task, the parameter, the unit, the bounds, the QP's shape), so
/// that a change the run would refuse is refused here, where it is written. A change
/// marked `expect = "refused"` is one the scene means to be refused (a test of the
/// refusal path, as in the soak): it is not refused here. (A change only the running
/// plugin can refuse, its `init` failing on the live instance, is refused at run.)
fn check_changes(scene: &Scene, controller: &Controller) -> Result<(), String> {
    for c in scene.changes.iter().filter(|c| !c.expect_refused) {
        let Err(why) = controller.check_parameter(&c.task, &c.parameter, &c.value) else {
            continue;
        };
        let [task_span, parameter_span, value_span] = c.spans.clone();
        let span = if controller.tasks().iter().all(|t| t.name != c.task) {
            task_span
        } else if why.contains("has no parameter") {
            parameter_span
        } else {
            value_span
        };
        return Err(scene
            .source
            .error(
                span,
                format!("[[change]] the run would refuse this change: {why}"),
                Some(
                    "a task, parameter and value the task takes live (or `expect = \
                     \"refused\"` for a change meant to be refused)"
                        .into(),
                ),
            )
            .to_string());
    }
    Ok(())
}

/// Builds the run of `scene` with the command line's overrides.
pub fn prepare(scene: &Scene, registry: &mut Registry, o: &Overrides) -> Result<Launch, String> {
    prepare_with(scene, registry, o, &mut |_| Ok(Vec::new()))
}

/// [`prepare`] with `extra` tasks after the scene's (a run with Python's tasks).
pub fn prepare_with(
    scene: &Scene,
    registry: &mut Registry,
    o: &Overrides,
    extra: ExtraTasks<'_>,
) -> Result<Launch, String> {
    let (scene, from_scene) = scene_to_run(scene, o)?;
    let Built {
        mut controller,
        robots,
        tasks,
        start,
        optimizer,
        backends,
        input,
        ..
    } = build_with_tasks(&scene, registry, extra)?;
    let ideal = backends.iter().all(|b| b.plugin == IDEAL_BACKEND);
    let plugin = backends
        .iter()
        .map(|b| b.plugin.as_str())
        .collect::<Vec<_>>()
        .join("+");
    let file = backends.first().map(|b| b.file.clone()).unwrap_or_default();
    let joints = joints_of(&controller);
    let (backend, parts) = backend_of(backends, &joints)?;
    let shape = backend.shape();
    let mut notes = Vec::new();
    // Real hardware is never driven by the virtual clock.
    let realtime = o.realtime || shape.hardware;
    if shape.hardware && !o.realtime {
        notes.push(format!(
            "backend `{plugin}` drives hardware: running in real time (lockstep is for \
             simulated backends; pass --realtime to say so yourself)"
        ));
    }
    if realtime {
        controller.set_solve_budget(optimizer.solve_budget(true));
    }
    let spec = &supervision_of(&scene, ideal);
    // Over the ideal backend the servo only forwards the optimizer's setpoints: one servo
    // cycle per tick keeps the simulation exact (and cheap), unless the scene asks.
    let (servo_dt, _) = timing(&scene, ideal, o)?;
    let servo = Servo::new(
        backend,
        servo_config_of(spec, &joints, &controller, servo_dt),
    )?;
    let (input_tools, input_tool_frames) = input_tools_of(&scene, &controller);
    let outputs: Vec<String> = controller
        .output_names()
        .into_iter()
        .take(fulcrum_runtime::MAX_OUTPUTS)
        .collect();
    let active_tasks = active_task_names(&controller);
    let suture = suture_of(&tasks, &controller);
    let config = run_config_of(
        &optimizer,
        spec,
        servo_dt,
        o.duration.unwrap_or(optimizer.duration),
        mode_of(&scene.runtime, realtime),
        o.dump_ticks,
    );
    Ok(Launch {
        controller,
        servo,
        start,
        config,
        optimizer,
        robots,
        tasks,
        backend: BackendInfo {
            plugin,
            file,
            command_mode: shape.command_mode,
            hardware: shape.hardware,
            ideal,
            from_scene,
            parts,
        },
        joints,
        outputs,
        active_tasks,
        suture,
        realtime,
        notes,
        input: make_input(&scene, input, false)?,
        input_tools: input_tools.clone(),
        input_tool_frames,
        changes: change_schedule_of(&scene),
    })
}

/// Each joint of the chain, by name, with its motion (the chain's order).
fn joints_of(controller: &Controller) -> Vec<(String, Motion)> {
    controller
        .chain()
        .joints()
        .iter()
        .map(|j| (j.name.clone(), j.motion))
        .collect()
}

/// The tools the scene's `[input]` drives, and the index of each one's `.tool` frame in
/// the chain (a tool without one has none).
fn input_tools_of(scene: &Scene, controller: &Controller) -> (Vec<String>, Vec<usize>) {
    let input_tools: Vec<String> = scene
        .input
        .as_ref()
        .map(|i| i.tools.iter().map(|(t, _)| t.clone()).collect())
        .unwrap_or_default();
    let input_tool_frames: Vec<usize> = input_tools
        .iter()
        .filter_map(|t| controller.chain().frame_index(&format!("{t}.tool")))
        .collect();
    (input_tools, input_tool_frames)
}

/// The names of the tasks whose active rows the records carry (inequalities, cones or
/// bounds).
fn active_task_names(controller: &Controller) -> Vec<String> {
    fulcrum_runtime::runner::active_task_indices(controller)
        .into_iter()
        .map(|i| controller.tasks()[i].name.clone())
        .collect()
}

/// The run's supervisor: the scene's `[servo]` table, with the tracking and jump limits
/// off over the ideal backend unless the scene gives that table.
fn supervision_of(scene: &Scene, ideal: bool) -> ServoSpec {
    // The kinematic simulation's supervisor: over the ideal backend without a `[servo]`
    // table, an ideal drive cannot lose track or jump (what the servo would call tracking
    // error is the setpoint's own motion in one cycle), so those two limits are off.
    // Everything else holds as over any backend, the FAULT after `qp_failures_to_fault`
    // failed ticks in a row too (reliability row 8); a study of where a solver fails
    // raises that count in `[servo]`.
    let mut spec = scene.servo.clone();
    if ideal && !spec.given {
        for s in [&mut spec.angular, &mut spec.linear] {
            s.tracking_tolerance = f64::INFINITY;
            s.max_jump = f64::INFINITY;
        }
    }
    spec
}

/// The servo's per-joint gains and limits: each joint takes the angular or the linear
/// values of `spec` by its motion, and its position limits from the chain.
fn servo_config_of(
    spec: &ServoSpec,
    joints: &[(String, Motion)],
    controller: &Controller,
    servo_dt: f64,
) -> ServoConfig {
    let n = joints.len();
    let of = |m: Motion| -> &JointServoSpec {
        match m {
            Motion::Angular => &spec.angular,
            Motion::Linear => &spec.linear,
        }
    };
    ServoConfig {
        dt: servo_dt,
        names: joints.iter().map(|(j, _)| j.clone()).collect(),
        motions: joints.iter().map(|(_, m)| *m).collect(),
        gains: joints
            .iter()
            .map(|(_, m)| {
                let s = of(*m);
                Gains {
                    kp: s.kp,
                    ki: s.ki,
                    kd: s.kd,
                    kff: s.kff,
                }
            })
            .collect(),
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
        tracking_tolerance: joints
            .iter()
            .map(|(_, m)| of(*m).tracking_tolerance)
            .collect(),
        max_jump: joints.iter().map(|(_, m)| of(*m).max_jump).collect(),
        silent_hold_cycles: spec.silent_hold_cycles,
        silent_timeout: spec.silent_timeout,
        frozen_timeout: spec.frozen_timeout,
    }
}

/// Real time with the scene's `[runtime]` priorities and CPUs, or lockstep.
fn mode_of(rt: &RuntimeSpec, realtime: bool) -> Mode {
    if realtime {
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
    }
}

fn run_config_of(
    optimizer: &OptimizerSpec,
    spec: &ServoSpec,
    servo_dt: f64,
    duration: f64,
    mode: Mode,
    dump_ticks: Option<(u64, u64)>,
) -> RunConfig {
    RunConfig {
        optimizer_dt: optimizer.dt,
        servo_dt,
        duration,
        mode,
        basis: if spec.plan_from == "measured" {
            PlanBasis::Measured
        } else {
            PlanBasis::Setpoint
        },
        max_qp_failures: spec.qp_failures_to_fault,
        telemetry_capacity: TELEMETRY_CAPACITY,
        max_overruns: spec.overruns_to_fault,
        dump_ticks,
        change_guard: {
            let d = fulcrum_runtime::StepGuard::default();
            fulcrum_runtime::StepGuard {
                linear: optimizer.change_max_speed.unwrap_or(d.linear),
                angular: optimizer.change_max_angular_speed.unwrap_or(d.angular),
            }
        },
    }
}

/// The scene's `[[change]]` tables as the run's schedule of live changes (none without).
fn change_schedule_of(scene: &Scene) -> Option<Box<dyn fulcrum_runtime::ChangeSource>> {
    (!scene.changes.is_empty()).then(|| {
        Box::new(fulcrum_runtime::Schedule::repeating(
            scene
                .changes
                .iter()
                .map(|c| {
                    (
                        c.at,
                        c.every,
                        fulcrum_runtime::ChangeRequest {
                            task: c.task.clone(),
                            parameter: c.parameter.clone(),
                            value: c.value.clone(),
                        },
                    )
                })
                .collect(),
        )) as Box<dyn fulcrum_runtime::ChangeSource>
    })
}
