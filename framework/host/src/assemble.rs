//! From a parsed [`Scene`] to live objects: resolves and loads each robot's plugin,
//! validates the scene's parameter tables against the plugin's declarations, creates the
//! instances, composes the [`Chain`], applies limit overrides and reads the start state.
//! Every error is located in the scene file.

use std::ops::Range;
use std::path::PathBuf;
use std::sync::Arc;

use fulcrum_core::{Chain, Controller, ControllerConfig, Coord, Link, Motion, TaskSlot};
use fulcrum_plugin_api::Dimension;
use nalgebra::{IsometryMatrix3, Rotation3, Translation3, Vector3};

use crate::diag::Diagnostic;
use crate::loader::{default_search_path, Library, ParamSpec, ParamValue, PluginKind, Registry};
pub use crate::params::{fmt_coord, validate_params};
use crate::robot::PluginRobot;
use crate::scene::{limit_override, quantity, OptimizerSpec, Scene};
use crate::solvers::{make_fallback, make_solver};
use crate::task::{ChainDescription, PluginTask};
use crate::units;

/// One robot instance of an assembled scene.
#[derive(Clone, Debug)]
pub struct RobotInstance {
    /// Instance name.
    pub name: String,
    /// The plugin's name.
    pub plugin: String,
    /// The library file.
    pub path: PathBuf,
    /// Validated parameters (SI), in declaration order.
    pub parameters: Vec<(ParamSpec, ParamValue)>,
}

/// A scene made live.
pub struct Assembled {
    /// The composed chain (limits overridden as the scene says).
    pub chain: Chain,
    /// The robots, base first.
    pub robots: Vec<RobotInstance>,
    /// Start state (SI), one value per chain joint.
    pub start: Vec<f64>,
    /// The plugin search path used.
    pub search_path: Vec<PathBuf>,
}

fn position_dim(m: Motion) -> Dimension {
    m.dimension()
}

fn speed_dim(m: Motion) -> Dimension {
    m.speed_dimension()
}

fn mount_isometry(translation: [f64; 3], rpy: [f64; 3]) -> IsometryMatrix3<f64> {
    let rot = Rotation3::from_axis_angle(&Vector3::z_axis(), rpy[2])
        * Rotation3::from_axis_angle(&Vector3::y_axis(), rpy[1])
        * Rotation3::from_axis_angle(&Vector3::x_axis(), rpy[0]);
    IsometryMatrix3::from_parts(
        Translation3::new(translation[0], translation[1], translation[2]),
        rot,
    )
}

/// Resolves a plugin for the scene entry at `span`, of the `kind` needed there.
pub fn resolve_plugin(
    scene: &Scene,
    registry: &mut Registry,
    search: &[PathBuf],
    spec: &str,
    span: Range<usize>,
    kind: PluginKind,
) -> Result<Arc<Library>, Diagnostic> {
    let src = &scene.source;
    let lib = registry
        .resolve(spec, scene.dir(), search)
        .map_err(|e| src.error(span.clone(), e.to_string(), None))?;
    if lib.info.kind != kind {
        return Err(src.error(
            span,
            format!(
                "plugin `{}` ({}) is a {} plugin",
                lib.info.name,
                lib.info.path.display(),
                lib.info.kind
            ),
            Some(format!("a {kind} plugin here")),
        ));
    }
    Ok(lib)
}

/// Loads the robots of `scene` and composes the chain.
/// Every `[[robot]]` resolved, validated and created, as the chain's links (mounted as the
/// scene says) and what the report says of each.
fn build_robots(
    scene: &Scene,
    registry: &mut Registry,
    search: &[PathBuf],
) -> Result<(Vec<Link>, Vec<RobotInstance>), Diagnostic> {
    let src = &scene.source;
    let mut links = Vec::new();
    let mut robots = Vec::new();
    for r in &scene.robots {
        let lib = resolve_plugin(
            scene,
            registry,
            search,
            &r.plugin.0,
            r.plugin.1.clone(),
            PluginKind::Robot,
        )?;
        let values = validate_params(
            src,
            &lib.info.name,
            &lib.info.params,
            &r.parameters,
            r.plugin.1.clone(),
            None,
        )?;
        let robot = PluginRobot::new(&lib, &values)
            .map_err(|e| src.error(r.plugin.1.clone(), e.to_string(), None))?;
        robots.push(RobotInstance {
            name: r.name.0.clone(),
            plugin: lib.info.name.clone(),
            path: lib.info.path.clone(),
            parameters: lib.info.params.iter().cloned().zip(values).collect(),
        });
        links.push(Link {
            name: r.name.0.clone(),
            model: Box::new(robot),
            mount: mount_isometry(r.mount.translation, r.mount.rpy),
            on: r.mount.on.as_ref().map(|(name, _)| name.clone()),
        });
    }
    Ok((links, robots))
}

/// The scene's limit overrides, per robot, by the robot's own coordinate names.
fn apply_limits(scene: &Scene, chain: &mut Chain) -> Result<(), Diagnostic> {
    let src = &scene.source;
    for (li, r) in scene.robots.iter().enumerate() {
        let jr = chain.link_joint_range(li);
        let ar = chain.link_actuator_range(li);
        let own_joints: Vec<Coord> = chain.links()[li].model.joints().to_vec();
        let own_acts: Vec<Coord> = chain.links()[li].model.actuators().to_vec();
        for (entries, own, range, what) in [
            (&r.limits, &own_joints, jr.clone(), "joint"),
            (&r.actuator_limits, &own_acts, ar, "actuator"),
        ] {
            for (name, span, v) in entries {
                let Some(k) = own.iter().position(|c| &c.name == name) else {
                    let names: Vec<&str> = own.iter().map(|c| c.name.as_str()).collect();
                    return Err(src.error(
                        span.clone(),
                        format!("robot `{}` has no {what} `{name}`", r.name.0),
                        Some(if names.is_empty() {
                            format!("nothing: this robot has no {what}s")
                        } else {
                            format!("one of: {}", names.join(", "))
                        }),
                    ));
                };
                let m = own[k].motion;
                let lo = limit_override(src, name, span.clone(), v, position_dim(m), speed_dim(m))?;
                let coord = if what == "joint" {
                    &mut chain.joints_mut()[range.start + k]
                } else {
                    &mut chain.actuators_mut()[range.start + k]
                };
                if let Some(x) = lo.lower {
                    coord.lower = x;
                }
                if let Some(x) = lo.upper {
                    coord.upper = x;
                }
                if let Some(x) = lo.max_speed {
                    coord.max_speed = x;
                }
                if coord.lower > coord.upper {
                    return Err(src.error(
                        span.clone(),
                        format!(
                            "{what} `{name}`: lower limit {} is above upper limit {}",
                            fmt_coord(coord.lower, m),
                            fmt_coord(coord.upper, m)
                        ),
                        Some("lower ≤ upper".into()),
                    ));
                }
            }
        }
    }

    Ok(())
}

/// The start state, every joint within its limits (a joint the scene does not name starts
/// at 0).
fn start_state(scene: &Scene, chain: &Chain) -> Result<Vec<f64>, Diagnostic> {
    let src = &scene.source;
    let mut start = vec![0.0; chain.dof()];

    for (li, r) in scene.robots.iter().enumerate() {
        let jr = chain.link_joint_range(li);
        let own: Vec<Coord> = chain.links()[li].model.joints().to_vec();
        for (name, span, v) in &r.start {
            let Some(k) = own.iter().position(|c| &c.name == name) else {
                let names: Vec<&str> = own.iter().map(|c| c.name.as_str()).collect();
                return Err(src.error(
                    span.clone(),
                    format!("robot `{}` has no joint `{name}`", r.name.0),
                    Some(if names.is_empty() {
                        "nothing: this robot has no joints".into()
                    } else {
                        format!("one of: {}", names.join(", "))
                    }),
                ));
            };
            let x = quantity(src, v, name, position_dim(own[k].motion))?;
            start[jr.start + k] = x;
        }
        for k in 0..own.len() {
            let j = &chain.joints()[jr.start + k];
            let x = start[jr.start + k];
            if x < j.lower || x > j.upper {
                let (span, how) = match r.start.iter().find(|(n, _, _)| *n == own[k].name) {
                    Some((_, _, v)) => (v.span.clone(), "start value"),
                    None => (r.name.1.clone(), "default start value (0)"),
                };

                return Err(src.error(
                    span,
                    format!(
                        "joint `{}`: {how} {} is outside its limits [{}, {}]",
                        j.name,
                        fmt_coord(x, j.motion),
                        fmt_coord(j.lower, j.motion),
                        fmt_coord(j.upper, j.motion)
                    ),
                    Some(format!(
                        "`start = {{ {} = ... }}` within the limits",
                        own[k].name
                    )),
                ));
            }
        }
    }
    Ok(start)
}

pub fn assemble(scene: &Scene, registry: &mut Registry) -> Result<Assembled, Diagnostic> {
    let src = &scene.source;
    let search = default_search_path(&scene.plugin_path);
    let (links, robots) = build_robots(scene, registry, &search)?;
    let mut chain = Chain::new(links).map_err(|e| {
        // Located at the robot's `on` when the mount is at fault.
        let span = match &e {
            fulcrum_core::ChainError::UnknownMount { robot, .. } => scene
                .robots
                .iter()
                .find(|r| &r.name.0 == robot)
                .and_then(|r| r.mount.on.as_ref().map(|(_, s)| s.clone())),
            _ => None,
        };
        src.error(span.unwrap_or(0..0), e.to_string(), None)
    })?;

    apply_limits(scene, &mut chain)?;
    let start = start_state(scene, &chain)?;
    Ok(Assembled {
        chain,
        robots,
        start,
        search_path: search,
    })
}

/// Dimension of a joint's position, for unit parsing of user input (e.g. `--state`).
pub fn joint_dimension(c: &Coord) -> Dimension {
    position_dim(c.motion)
}

/// Reads one user-typed value for coordinate `c`: a plain number in SI or `45deg`.
pub fn parse_coord_value(text: &str, c: &Coord) -> Result<f64, String> {
    let dim = joint_dimension(c);
    let q = units::parse_quantity(text).map_err(|e| format!("`{text}` for `{}`: {e}", c.name))?;
    if q.dimension == Dimension::NONE {
        return Ok(q.value);
    }
    if q.dimension != dim {
        return Err(format!(
            "`{text}` for `{}` is {}, expected {}",
            c.name,
            units::describe_a(q.dimension),
            units::describe_a(dim)
        ));
    }
    Ok(q.value)
}

/// One task instance of a built scene.
#[derive(Clone, Debug)]
pub struct TaskInstance {
    /// Instance name.
    pub name: String,
    /// The plugin's name.
    pub plugin: String,
    /// The library file.
    pub path: PathBuf,
    /// Priority level.
    pub level: usize,
    /// Weight scale.
    pub weight: f64,
    /// Validated parameters (SI), in declaration order.
    pub parameters: Vec<(ParamSpec, ParamValue)>,
}

/// A scene made live with its tasks: the controller owns the chain.
pub struct Built {
    /// The optimizer tick, ready to start.
    pub controller: Controller,
    /// The robots, base first.
    pub robots: Vec<RobotInstance>,
    /// The tasks, in scene order.
    pub tasks: Vec<TaskInstance>,
    /// Start state (SI).
    pub start: Vec<f64>,
    /// The `[optimizer]` settings.
    pub optimizer: OptimizerSpec,
    /// The scene's backends (one `[backend]`, or one per `[[backend]]` and the ideal one
    /// for the joints none names), in scene order.
    pub backends: Vec<BuiltBackend>,
    /// The operator's input source, when `[input] source` names a source plugin (created
    /// by [`build`] only: a source may open a device, as a backend does).
    pub input: Option<Box<dyn fulcrum_core::InputSource>>,
    /// That source plugin's name and file.
    pub input_info: Option<(String, PathBuf)>,
}

/// One backend of a built scene.
pub struct BuiltBackend {
    /// Instance name.
    pub name: String,
    /// The plugin's name.
    pub plugin: String,
    /// The library file.
    pub file: PathBuf,
    /// The joints it drives (state indices, its channels' order).
    pub joints: Vec<usize>,
    /// The configured backend ([`build`] only: [`build_checked`] opens no device).
    pub backend: Option<Box<dyn fulcrum_core::BackendModel>>,
}

/// The name of the ideal backend that drives the joints no `[[backend]]` names.
pub const IDEAL_REST: &str = "ideal";

/// The joints of each backend table (state indices, in the order the table names them),
/// and those none names. A single table that names none drives every joint.
fn backend_joints(
    scene: &Scene,
    chain: &Chain,
) -> Result<(Vec<Vec<usize>>, Vec<usize>), Diagnostic> {
    let src = &scene.source;
    let n = chain.dof();
    let mut owner: Vec<Option<usize>> = vec![None; n];
    let mut out = Vec::new();
    for (k, b) in scene.backends.iter().enumerate() {
        if !b.selects() {
            out.push((0..n).collect());
            owner.iter_mut().for_each(|o| *o = Some(k));
            continue;
        }
        let mut joints = Vec::new();
        for (robot, span) in &b.robots {
            let li = chain
                .links()
                .iter()
                .position(|l| &l.name == robot)
                .ok_or_else(|| {
                    let names: Vec<&str> = chain.links().iter().map(|l| l.name.as_str()).collect();
                    src.error(
                        span.clone(),
                        format!("backend `{}`: no robot `{robot}` in the scene", b.name.0),
                        Some(format!("one of: {}", names.join(", "))),
                    )
                })?;
            joints.extend(chain.link_joint_range(li).map(|j| (j, span.clone())));
        }
        for (joint, span) in &b.joints {
            let j = chain
                .joints()
                .iter()
                .position(|c| &c.name == joint)
                .ok_or_else(|| {
                    let names: Vec<&str> = chain.joints().iter().map(|c| c.name.as_str()).collect();
                    src.error(
                        span.clone(),
                        format!("backend `{}`: no joint `{joint}` in the scene", b.name.0),
                        Some(format!("one of: {}", names.join(", "))),
                    )
                })?;
            joints.push((j, span.clone()));
        }
        for (j, span) in &joints {
            if let Some(o) = owner[*j] {
                return Err(src.error(
                    span.clone(),
                    format!(
                        "backend `{}`: joint `{}` is already driven by backend `{}`",
                        b.name.0,
                        chain.joints()[*j].name,
                        scene.backends[o].name.0
                    ),
                    Some("each joint in one backend".into()),
                ));
            }
            owner[*j] = Some(k);
        }
        out.push(joints.into_iter().map(|(j, _)| j).collect());
    }
    let rest = (0..n).filter(|&j| owner[j].is_none()).collect();
    Ok((out, rest))
}

/// Resolves, validates and (when `create`) configures each backend of the scene, each
/// seeing only its joints; the joints no backend names run over the ideal backend.
fn build_backends(
    scene: &Scene,
    registry: &mut Registry,
    a: &mut Assembled,
    dt: f64,
    frames: &[String],
    create: bool,
) -> Result<Vec<BuiltBackend>, Diagnostic> {
    let src = &scene.source;
    let (selected, rest) = backend_joints(scene, &a.chain)?;
    let mut specs: Vec<(crate::scene::BackendSpec, Vec<usize>)> =
        scene.backends.iter().cloned().zip(selected).collect();
    if !rest.is_empty() && !specs.is_empty() {
        specs.push((
            crate::scene::BackendSpec {
                name: (IDEAL_REST.into(), 0..0),
                plugin: (IDEAL_REST.into(), 0..0),
                parameters: Vec::new(),
                robots: Vec::new(),
                joints: Vec::new(),
            },
            rest,
        ));
    }
    let whole = specs.len() == 1 && specs[0].1.len() == a.chain.dof();
    let mut out = Vec::new();
    for (b, joints) in specs {
        let lib = resolve_plugin(
            scene,
            registry,
            &a.search_path,
            &b.plugin.0,
            b.plugin.1.clone(),
            PluginKind::Backend,
        )?;
        let values = validate_params(
            src,
            &lib.info.name,
            &lib.info.params,
            &b.parameters,
            b.plugin.1.clone(),
            Some(frames),
        )?;
        ask_frames(&mut a.chain, &values);
        let backend = if create {
            // One backend of several sees only its own joints, as if they were the chain.
            let description = if whole {
                ChainDescription::new(&a.chain, dt, &a.start)
            } else {
                ChainDescription::for_backend(&a.chain, dt, &a.start, &joints)
            };
            let be = crate::backend::PluginBackend::new(&b.name.0, &lib, &values, &description)
                .map_err(|e| {
                    src.error(
                        b.plugin.1.clone(),
                        format!("backend `{}`: {e}", b.name.0),
                        None,
                    )
                })?;
            Some(Box::new(be) as Box<dyn fulcrum_core::BackendModel>)
        } else {
            None
        };
        out.push(BuiltBackend {
            name: b.name.0.clone(),
            plugin: lib.info.name.clone(),
            file: lib.info.path.clone(),
            joints,
            backend,
        });
    }
    Ok(out)
}

/// The robot a frame belongs to (`gripper`: the last tool's), if any.
fn frame_robot<'a>(chain: &'a Chain, frame: &'a str) -> Option<&'a str> {
    if frame == "gripper" {
        let last = chain.tools().last()?;
        return frame_robot(chain, &chain.frames()[*last].name);
    }
    frame.split_once('.').map(|(robot, _)| robot)
}

/// How many tools an input drives, and per task (scene order) the tool whose stream it sees.
type ToolBinding = (usize, Vec<Option<usize>>);

/// The tools of `[input] tools` checked against the scene's (the robots that end a
/// branch), and per task the tool whose stream it sees: the first tool one of its frame
/// parameters belongs to, none when no frame does. `None` when the input names no tools
/// (one stream, every task sees it).
fn input_tools(
    scene: &Scene,
    chain: &Chain,
    tasks: &[TaskInstance],
) -> Result<Option<ToolBinding>, Diagnostic> {
    let Some(spec) = scene.input.as_ref().filter(|i| !i.tools.is_empty()) else {
        return Ok(None);
    };
    let src = &scene.source;
    let names: Vec<&str> = chain
        .tools()
        .iter()
        .filter_map(|&f| frame_robot(chain, &chain.frames()[f].name))
        .collect();
    for (k, (tool, span)) in spec.tools.iter().enumerate() {
        if !names.contains(&tool.as_str()) {
            return Err(src.error(
                span.clone(),
                format!("[input] tools: no tool `{tool}` in the scene"),
                Some(format!(
                    "the scene's tools (the robots that end a branch): {}",
                    names.join(", ")
                )),
            ));
        }
        if spec.tools[..k].iter().any(|(t, _)| t == tool) {
            return Err(src.error(
                span.clone(),
                format!("[input] tools: `{tool}` is named twice"),
                Some("each tool once: its stream is its own".into()),
            ));
        }
    }
    let binding = tasks
        .iter()
        .map(|t| {
            t.parameters.iter().find_map(|(_, v)| {
                let frames: Vec<usize> = match v {
                    ParamValue::Frame(i, _) => vec![*i],
                    ParamValue::Frames(ix, _) => ix.iter().map(|i| *i as usize).collect(),
                    _ => return None,
                };
                frames.iter().find_map(|&i| {
                    let robot = frame_robot(chain, &chain.frames().get(i)?.name)?;
                    spec.tools.iter().position(|(t, _)| t == robot)
                })
            })
        })
        .collect();
    Ok(Some((spec.tools.len(), binding)))
}

/// Loads robots and tasks of `scene` and builds the controller.
pub fn build(scene: &Scene, registry: &mut Registry) -> Result<Built, Diagnostic> {
    build_impl(scene, registry, true)
}

/// What `fulcrum check` needs: everything [`build`] does (every robot and task created,
/// with its parameters validated, the controller and its solvers built) except that the
/// backend's parameters are only validated, not handed to the plugin: creating a hardware
/// backend opens its device. `Built::backend` is then `None` and `backend_info` is set.
pub fn build_checked(scene: &Scene, registry: &mut Registry) -> Result<Built, Diagnostic> {
    build_impl(scene, registry, false)
}

/// Tasks a caller adds to a scene's own (Python's `scene.add_task`): made from the chain
/// once it is built, appended after the scene's tasks.
pub type ExtraTasks<'a> = &'a mut dyn FnMut(&Chain) -> Result<Vec<TaskSlot>, String>;

/// [`build_checked`] with `extra` tasks after the scene's (their names must not be the
/// scene's).
pub fn build_checked_with(
    scene: &Scene,
    registry: &mut Registry,
    extra: ExtraTasks<'_>,
) -> Result<Built, String> {
    build_with(scene, registry, false, extra)
}

/// [`build`] with `extra` tasks after the scene's (a run with Python's tasks).
pub fn build_with_tasks(
    scene: &Scene,
    registry: &mut Registry,
    extra: ExtraTasks<'_>,
) -> Result<Built, String> {
    build_with(scene, registry, true, extra)
}

/// The chain evaluates the published frames that parameters name, and only those: a robot
/// publishing every link costs nothing for the links no task uses.
fn ask_frames(chain: &mut Chain, values: &[ParamValue]) {
    for v in values {
        match v {
            ParamValue::Frame(i, _) => {
                chain.ask_frame(*i);
            }
            ParamValue::Frames(indices, _) => {
                for i in indices {
                    chain.ask_frame(*i as usize);
                }
            }
            _ => {}
        }
    }
}

/// Every `[[task]]` resolved, validated and created, in scene order: the controller's slots
/// and what the report says of each.
fn build_tasks(
    scene: &Scene,
    registry: &mut Registry,
    a: &mut Assembled,
    description: &Arc<ChainDescription>,
    frames: &[String],
) -> Result<(Vec<TaskSlot>, Vec<TaskInstance>), Diagnostic> {
    let src = &scene.source;
    let mut slots = Vec::new();
    let mut infos = Vec::new();
    for t in &scene.tasks {
        let lib = resolve_plugin(
            scene,
            registry,
            &a.search_path,
            &t.plugin.0,
            t.plugin.1.clone(),
            PluginKind::Task,
        )?;
        let values = validate_params(
            src,
            &lib.info.name,
            &lib.info.params,
            &t.parameters,
            t.plugin.1.clone(),
            Some(frames),
        )?;
        ask_frames(&mut a.chain, &values);
        let model = PluginTask::new(&lib, &values, description).map_err(|e| {
            let msg = e.to_string();
            src.error(
                t.plugin.1.clone(),
                format!("task `{}`: {msg}", t.name.0),
                None,
            )
        })?;
        infos.push(TaskInstance {
            name: t.name.0.clone(),
            plugin: lib.info.name.clone(),
            path: lib.info.path.clone(),
            level: t.level,
            weight: t.weight,
            parameters: lib.info.params.iter().cloned().zip(values).collect(),
        });
        slots.push(TaskSlot {
            name: t.name.0.clone(),
            level: t.level,
            weight: t.weight,
            model: Box::new(model),
        });
    }
    Ok((slots, infos))
}

/// An input source plugin (when created) and its name and file.
type BuiltSource = (
    Option<Box<dyn fulcrum_core::InputSource>>,
    Option<(String, PathBuf)>,
);

/// The input source plugin `[input] source` names, if it is not a built-in one: resolved
/// and validated, and created when `create` (a source may open a device, as a backend does).
fn build_input_source(
    scene: &Scene,
    registry: &mut Registry,
    a: &Assembled,
    create: bool,
) -> Result<BuiltSource, Diagnostic> {
    let src = &scene.source;
    let mut input = None;
    let mut input_info = None;
    if let Some(spec) = scene
        .input
        .as_ref()
        .filter(|i| !crate::scene::INPUT_SOURCES.contains(&i.source.0.as_str()))
    {
        let (name, span) = &spec.source;
        let lib = resolve_plugin(
            scene,
            registry,
            &a.search_path,
            name,
            span.clone(),
            PluginKind::Source,
        )
        .map_err(|d| {
            src.error(
                span.clone(),
                format!(
                    "no input source `{name}`: not one built in ({}) and no source plugin: {}",
                    crate::scene::INPUT_SOURCES.join(", "),
                    d.message
                ),
                Some("`fulcrum plugins` lists the source plugins found".into()),
            )
        })?;
        let values = validate_params(
            src,
            &lib.info.name,
            &lib.info.params,
            &spec.parameters,
            span.clone(),
            None,
        )?;
        input_info = Some((lib.info.name.clone(), lib.info.path.clone()));
        if create {
            let s = crate::source::PluginSource::new(&lib, &values).map_err(|e| {
                src.error(span.clone(), format!("input source `{name}`: {e}"), None)
            })?;
            input = Some(Box::new(s) as Box<dyn fulcrum_core::InputSource>);
        }
    }
    Ok((input, input_info))
}

/// The controller over `chain` and the tasks' slots, with the scene's solver per level and
/// its fallback; an unknown solver or fallback is refused where the scene names it.
fn build_controller(
    scene: &Scene,
    chain: Chain,
    slots: Vec<TaskSlot>,
) -> Result<Controller, Diagnostic> {
    let src = &scene.source;
    let opt = &scene.optimizer;
    let config = ControllerConfig {
        dt: opt.dt,
        priority_tolerance: opt.priority_tolerance,
        check_tolerance: opt.check_tolerance,
        // The virtual clock's budget; a real-time run sets its own
        // (`Controller::set_solve_budget` with `OptimizerSpec::solve_budget(true)`).
        max_solve_time: opt.solve_budget(false),
        lower_level_failure: opt.lower_level_failure,
    };
    let mut solver_error = None;
    let solver_name = opt.solver.0.clone();
    let mut controller = Controller::new(chain, slots, config, |qp| {
        match make_solver(&solver_name, qp) {
            Ok(mut s) => {
                if let Some(k) = opt.max_iterations {
                    s.set_iteration_limit(k);
                }
                s
            }
            Err(e) => {
                solver_error = Some(e);
                Box::new(fulcrum_clarabel::ClarabelSolver::new())
            }
        }
    })
    .map_err(|e| {
        src.error(
            0..0,
            e.to_string(),
            Some("at least one [[task]] with objective rows".into()),
        )
    })?;
    if let Some(e) = solver_error {
        return Err(src.error(opt.solver.1.clone(), e.to_string(), None));
    }
    // A fallback per level, where the primary and the problem leave one to ask.
    let mut fallback_error = None;
    controller.set_fallback(
        |qp| match make_fallback(&solver_name, &opt.fallback.0, qp) {
            // The scene's iteration cap is the primary's: the fallback, the net under it,
            // keeps its own.
            Ok(s) => s,
            Err(e) => {
                fallback_error = Some(e);
                None
            }
        },
    );
    if let Some(e) = fallback_error {
        return Err(src.error(opt.fallback.1.clone(), e.to_string(), None));
    }
    Ok(controller)
}

fn build_impl(
    scene: &Scene,
    registry: &mut Registry,
    create_backend: bool,
) -> Result<Built, Diagnostic> {
    build_parts(scene, registry, create_backend, &mut |_| Ok(Vec::new())).map_err(|e| match e {
        PartsError::Scene(d) => d,
        // No extra tasks: never reached.
        PartsError::Extra(m) => {
            Diagnostic::new(&scene.source.path, &scene.source.text, 0..0, m, None)
        }
    })
}

fn build_with(
    scene: &Scene,
    registry: &mut Registry,
    create_backend: bool,
    extra: ExtraTasks<'_>,
) -> Result<Built, String> {
    build_parts(scene, registry, create_backend, extra).map_err(|e| match e {
        PartsError::Scene(d) => d.to_string(),
        PartsError::Extra(m) => m,
    })
}

/// Why [`build_parts`] failed: the scene (located) or the caller's extra tasks.
enum PartsError {
    Scene(Diagnostic),
    Extra(String),
}

impl From<Diagnostic> for PartsError {
    fn from(d: Diagnostic) -> Self {
        PartsError::Scene(d)
    }
}

fn build_parts(
    scene: &Scene,
    registry: &mut Registry,
    create_backend: bool,
    extra: ExtraTasks<'_>,
) -> Result<Built, PartsError> {
    let mut a = assemble(scene, registry)?;
    let opt = scene.optimizer.clone();
    let description = std::sync::Arc::new(ChainDescription::new(&a.chain, opt.dt, &a.start));
    let frames: Vec<String> = a.chain.frames().iter().map(|f| f.name.clone()).collect();
    let (slots, infos) = build_tasks(scene, registry, &mut a, &description, &frames)?;
    let backends = build_backends(scene, registry, &mut a, opt.dt, &frames, create_backend)?;
    let tools = input_tools(scene, &a.chain, &infos)?;
    let (input, input_info) = build_input_source(scene, registry, &a, create_backend)?;
    let mut slots = slots;
    for slot in extra(&a.chain).map_err(PartsError::Extra)? {
        if slots.iter().any(|s| s.name == slot.name) {
            return Err(PartsError::Extra(format!(
                "task `{}`: the scene has a task of that name",
                slot.name
            )));
        }
        slots.push(slot);
    }
    let mut controller = build_controller(scene, a.chain, slots)?;
    if let Some((n, binding)) = tools {
        controller.bind_tools(n, binding);
    }
    Ok(Built {
        controller,
        robots: a.robots,
        tasks: infos,
        start: a.start,
        optimizer: opt,
        backends,
        input,
        input_info,
    })
}
