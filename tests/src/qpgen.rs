//! A generator of the per-tick QPs Fulcrum solves, built by the framework itself: the
//! scenes of `tasks/*.toml` are varied (priority levels, joint limits tightened around the
//! state or pinned, virtual fixtures placed on their boundary, the suture's ε and facets),
//! built into controllers with the plugins of this build, started at one state and ticked
//! at another (joints inside, exactly at or just past their limits; the suture centre
//! drifted so that facet rows bind), and every level's QP of every tick is taken as it
//! was assembled. The differential harness (`crate::differential`) solves these QPs with
//! both solvers and certifies the answers (`crate::kkt`).
//!
//! Every scenario is a pure function of `(seed, index)`: its generator is seeded from the
//! pair alone, and what it reads from the scene's probe controller (task outputs and task
//! rows, never a solver's answer) does not depend on earlier scenarios, so a failure is
//! replayed by `Generator::scenario(seed, index)` without running what came before.

use std::path::{Path, PathBuf};

use fulcrum_core::{Controller, Qp, SolveStatus};
use fulcrum_host::assemble::Built;
use fulcrum_host::{Registry, Scene};
use nalgebra::{DMatrix, DVector, Vector3};

use crate::Rng;

/// The scene files the generator varies (`tasks/NAME.toml`). For the servo and Dynamixel
/// scenes the `[backend]`, `[servo]` and `[runtime]` tables are dropped: only the robots,
/// tasks and optimizer are used, so no hardware is touched.
pub const SCENES: &[&str] = &[
    "suture_slu",
    "suture_rigid",
    "channel_slu",
    "suture_slu_servo",
    "suture_slu_dynamixel",
];

/// What a scenario stresses. Every case starts from a random state; the case says what is
/// done to it and to the scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Case {
    /// Every joint strictly inside its limits.
    Inside,
    /// One to three joints exactly at a limit (a rate bound of exactly 0).
    AtLimit,
    /// One to three joints past a limit by 1e-12..1e-3 of the span (a bound that pushes
    /// back; past ψ̇_max·ΔT it contradicts the speed limit and the QP is infeasible).
    PastLimit,
    /// Limits tightened around the state (from 1e-12 to 1e-2 of the span, or exactly at it
    /// on one side), the state inside, on or just past the new limits.
    TightLimits,
    /// One or two joints pinned: lower = upper = the state, so lb = ub = 0.
    Pinned,
    /// The controller started at one state and ticked at another: the suture centre has
    /// drifted from its start point by 0.2..1.6 ε, so that facet rows bind (several at a
    /// facet vertex).
    Drift,
    /// The objective tasks spread over one to three priority levels (lower levels hold the
    /// upper levels' optimum as band pairs).
    Levels,
    /// Virtual fixtures on their boundary: channel_slu's throat cylinder and forbidden
    /// sphere resized so that the current point is on or near it, and a plane fixture
    /// through a point of the chain, facing against the objectives' motion.
    Fixture,
    /// The suture's ε from 1e-10 to 1e-5 m and its facet counts varied, with a drift.
    Epsilon,
    /// Each of the above with probability 0.4.
    Mixed,
}

impl Case {
    /// Every case, in report order.
    pub const ALL: [Case; 10] = [
        Case::Inside,
        Case::AtLimit,
        Case::PastLimit,
        Case::TightLimits,
        Case::Pinned,
        Case::Drift,
        Case::Levels,
        Case::Fixture,
        Case::Epsilon,
        Case::Mixed,
    ];

    /// Short name for reports and file names.
    pub fn name(self) -> &'static str {
        match self {
            Case::Inside => "inside",
            Case::AtLimit => "at_limit",
            Case::PastLimit => "past_limit",
            Case::TightLimits => "tight_limits",
            Case::Pinned => "pinned",
            Case::Drift => "drift",
            Case::Levels => "levels",
            Case::Fixture => "fixture",
            Case::Epsilon => "epsilon",
            Case::Mixed => "mixed",
        }
    }

    /// Whether the case means anything for a scene (drift and ε need a suture task).
    fn applies(self, has_suture: bool) -> bool {
        has_suture || !matches!(self, Case::Drift | Case::Epsilon)
    }
}

/// One joint of a scene's chain, with the scene's effective limits.
#[derive(Clone, Debug)]
struct Joint {
    /// Index of its robot in the scene's `[[robot]]` list.
    robot: usize,
    /// The robot's own name for it (the key of `limits` and `start`).
    own: String,
    lower: f64,
    upper: f64,
    /// The scene's start value.
    start: f64,
}

/// A scene as read, stripped of its hardware, with a controller built from it to probe
/// the geometry (task outputs and rows at a state; its solver's answers are never used).
struct Base {
    name: &'static str,
    /// The scene's TOML, `[backend]`, `[servo]`, `[runtime]` removed, `solver = "dense"`.
    table: toml::Table,
    probe: Controller,
    joints: Vec<Joint>,
    /// Index (scene order) of the suture task, if any.
    suture: Option<usize>,
    /// Scene-order indices of the tasks with objective rows.
    objective_tasks: Vec<usize>,
    /// Scene-order indices of the sphere and cylinder fixtures.
    fixtures: Vec<usize>,
    /// Names of the chain's frames that move (a plane fixture can hold a point of them).
    moving_frames: Vec<String>,
}

/// The QPs of one tick.
#[derive(Clone, Debug)]
pub struct TickQps {
    /// Tick number within the scenario (1-based; `start` is tick 0).
    pub tick: usize,
    /// The state of the tick.
    pub q: Vec<f64>,
    /// The controller's own status (dense solver, warm along the scenario).
    pub status: SolveStatus,
    /// The controller's own words.
    pub detail: String,
    /// The QP of every level the controller assembled this tick, in level order (a failed
    /// level ends the tick: the levels below it were not assembled and are left out).
    pub qps: Vec<Qp>,
}

/// One generated scenario: a scene variant, started at `q0` and ticked along its motion.
#[derive(Clone, Debug)]
pub struct Scenario {
    /// The scene file it comes from.
    pub scene: &'static str,
    /// What it stresses.
    pub case: Case,
    /// The run's seed.
    pub seed: u64,
    /// Its index in the run.
    pub index: u64,
    /// The scene variant's text (TOML), as built.
    pub text: String,
    /// Number of priority levels.
    pub levels: usize,
    /// The state `start` latched.
    pub q0: Vec<f64>,
    /// The ticks.
    pub ticks: Vec<TickQps>,
}

/// Builds scenes into controllers and generates scenarios.
pub struct Generator {
    plugin_dir: PathBuf,
    registry: Registry,
    bases: Vec<Base>,
}

/// SplitMix64's finaliser: spreads `(seed, index)` over the whole state, so that
/// neighbouring indices start unrelated streams.
fn mix(seed: u64, index: u64) -> u64 {
    let mut z = seed
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(index.wrapping_add(1).wrapping_mul(0xD1B5_4A32_D192_ED03));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// `k` distinct joints of `n`, at random.
fn pick(rng: &mut Rng, n: usize, k: usize) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        idx.swap(i, rng.below(i + 1));
    }
    idx.truncate(k.min(n));
    idx
}

/// Small helpers on the crate's RNG.
trait RngExt {
    fn below(&mut self, n: usize) -> usize;
    fn chance(&mut self, p: f64) -> bool;
    fn log_uniform(&mut self, lo_exp: f64, hi_exp: f64) -> f64;
    fn unit_vector(&mut self) -> Vector3<f64>;
}

impl RngExt for Rng {
    fn below(&mut self, n: usize) -> usize {
        ((self.unit() * n as f64) as usize).min(n.saturating_sub(1))
    }
    fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }
    /// 10^U(lo_exp, hi_exp).
    fn log_uniform(&mut self, lo_exp: f64, hi_exp: f64) -> f64 {
        10f64.powf(self.range(lo_exp, hi_exp))
    }
    fn unit_vector(&mut self) -> Vector3<f64> {
        loop {
            let v = Vector3::new(
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
            );
            let n = v.norm();
            if n > 0.1 && n <= 1.0 {
                return v / n;
            }
        }
    }
}

fn build_scene(
    registry: &mut Registry,
    plugin_dir: &Path,
    name: &str,
    text: String,
) -> Result<Built, String> {
    // The path only names the scene in messages (and would anchor a relative
    // `plugin_path`, which these scenes do not have).
    let path = crate::repo_root()
        .join("tasks")
        .join(format!("{name}.toml"));
    let mut scene = Scene::parse(&path, text).map_err(|e| e.to_string())?;
    scene.plugin_path.push(plugin_dir.to_path_buf());
    fulcrum_host::assemble::build(&scene, registry).map_err(|e| e.to_string())
}

fn tasks_of(table: &toml::Table) -> &[toml::Value] {
    table
        .get("task")
        .and_then(toml::Value::as_array)
        .map_or(&[], Vec::as_slice)
}

fn tasks_mut(table: &mut toml::Table) -> &mut Vec<toml::Value> {
    table
        .get_mut("task")
        .and_then(toml::Value::as_array_mut)
        .expect("the scene has tasks")
}

fn sub_table<'a>(v: &'a mut toml::Value, key: &str) -> &'a mut toml::Table {
    let t = v.as_table_mut().expect("a table");
    t.entry(key.to_string())
        .or_insert_with(|| toml::Value::Table(toml::Table::new()))
        .as_table_mut()
        .expect("a table")
}

fn plugin_of(task: &toml::Value) -> &str {
    task.get("plugin")
        .and_then(toml::Value::as_str)
        .unwrap_or("")
}

fn floats(v: &[f64]) -> toml::Value {
    toml::Value::Array(v.iter().map(|x| toml::Value::Float(*x)).collect())
}

/// The scene's number in SI, if it is one: a plain number, or `"<number> mm"` (the only
/// unit the fixtures' vectors use in these scenes).
fn si_length(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(x) => Some(*x),
        toml::Value::Integer(i) => Some(*i as f64),
        toml::Value::String(s) => {
            let s = s.trim();
            if let Some(mm) = s.strip_suffix("mm") {
                mm.trim().parse::<f64>().ok().map(|x| x * 1e-3)
            } else if let Some(m) = s.strip_suffix('m') {
                m.trim().parse::<f64>().ok()
            } else {
                s.parse().ok()
            }
        }
        _ => None,
    }
}

impl Generator {
    /// Reads and builds every scene of [`SCENES`], finding plugins in `plugin_dir` (the
    /// build folder: `target/debug` for the tests, `target/release` for the bench).
    pub fn new(plugin_dir: &Path) -> Result<Self, String> {
        let mut registry = Registry::new();
        let mut bases = Vec::new();
        for &name in SCENES {
            let path = crate::repo_root()
                .join("tasks")
                .join(format!("{name}.toml"));
            let text =
                std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
            let mut table: toml::Table = text
                .parse()
                .map_err(|e| format!("{}: {e}", path.display()))?;
            for hardware in ["backend", "servo", "runtime"] {
                table.remove(hardware);
            }
            let opt = table
                .entry("optimizer".to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()))
                .as_table_mut()
                .ok_or("[optimizer] is not a table")?;
            opt.insert("solver".into(), toml::Value::String("dense".into()));
            let built = build_scene(&mut registry, plugin_dir, name, table.to_string())
                .map_err(|e| format!("{name}: {e}"))?;
            let chain = built.controller.chain();
            let mut joints = Vec::new();
            for li in 0..chain.links().len() {
                let range = chain.link_joint_range(li);
                for (k, own) in chain.links()[li].model.joints().iter().enumerate() {
                    let c = &chain.joints()[range.start + k];
                    joints.push(Joint {
                        robot: li,
                        own: own.name.clone(),
                        lower: c.lower,
                        upper: c.upper,
                        start: built.start[range.start + k],
                    });
                }
            }
            let first_base = format!("{}.base", chain.links()[0].name);
            // Frames the chain always evaluates (a published frame is evaluated only once a
            // task names it, and reads NaN in the probe before that).
            let moving_frames = chain
                .frames()
                .iter()
                .filter(|f| f.published.is_none())
                .map(|f| f.name.clone())
                .filter(|f| f != "world" && *f != first_base)
                .collect();
            let tasks = tasks_of(&table);
            let suture = tasks.iter().position(|t| plugin_of(t) == "suture");
            let objective_tasks = built
                .controller
                .tasks()
                .iter()
                .enumerate()
                .filter(|(_, t)| t.model.shape().objective_rows > 0)
                .map(|(i, _)| i)
                .collect();
            let fixtures = tasks
                .iter()
                .enumerate()
                .filter(|(_, t)| {
                    plugin_of(t) == "virtual_fixture"
                        && matches!(
                            t.get("parameters")
                                .and_then(|p| p.get("shape"))
                                .and_then(toml::Value::as_str),
                            Some("sphere" | "cylinder")
                        )
                })
                .map(|(i, _)| i)
                .collect();
            bases.push(Base {
                name,
                table,
                probe: built.controller,
                joints,
                suture,
                objective_tasks,
                fixtures,
                moving_frames,
            });
        }
        Ok(Generator {
            plugin_dir: plugin_dir.to_path_buf(),
            registry,
            bases,
        })
    }

    /// The scene and case scenario `index` of a run with `seed` will have (without
    /// building it).
    pub fn plan(&self, seed: u64, index: u64) -> (&'static str, Case) {
        let mut rng = Rng::new(mix(seed, index));
        let b = &self.bases[rng.below(self.bases.len())];
        let cases: Vec<Case> = Case::ALL
            .into_iter()
            .filter(|c| c.applies(b.suture.is_some()))
            .collect();
        (b.name, cases[rng.below(cases.len())])
    }

    /// Scenario `index` of a run with `seed`: a pure function of the two.
    pub fn scenario(&mut self, seed: u64, index: u64) -> Result<Scenario, String> {
        let mut rng = Rng::new(mix(seed, index));
        let bi = rng.below(self.bases.len());
        let has_suture = self.bases[bi].suture.is_some();
        let cases: Vec<Case> = Case::ALL
            .into_iter()
            .filter(|c| c.applies(has_suture))
            .collect();
        let case = cases[rng.below(cases.len())];
        let feature =
            |rng: &mut Rng, c: Case| case == c || (case == Case::Mixed && rng.chance(0.4));
        let (f_at, f_past, f_tight, f_pin, f_drift, f_levels, f_fix, f_eps) = {
            let r = &mut rng;
            (
                feature(r, Case::AtLimit),
                feature(r, Case::PastLimit),
                feature(r, Case::TightLimits),
                feature(r, Case::Pinned),
                feature(r, Case::Drift) && has_suture,
                feature(r, Case::Levels),
                feature(r, Case::Fixture),
                feature(r, Case::Epsilon) && has_suture,
            )
        };
        let base = &mut self.bases[bi];
        let n = base.joints.len();
        let mut table = base.table.clone();

        // The state: inside the limits, either anywhere in them or near the scene's start
        // (where the reference runs live).
        let mut lower: Vec<f64> = base.joints.iter().map(|j| j.lower).collect();
        let mut upper: Vec<f64> = base.joints.iter().map(|j| j.upper).collect();
        let spread = [1.0, 0.2, 0.02, 0.002][rng.below(4)];
        let mut q: Vec<f64> = base
            .joints
            .iter()
            .map(|j| {
                let span = j.upper - j.lower;
                let c = if rng.chance(0.5) {
                    j.start
                } else {
                    0.5 * (j.lower + j.upper)
                };
                (c + span * spread * rng.range(-0.5, 0.5)).clamp(j.lower, j.upper)
            })
            .collect();
        let span = |j: usize, lo: &[f64], hi: &[f64]| (hi[j] - lo[j]).max(0.0);
        // Limits tightened or pinned around the state (written into the scene: the
        // joint_limits task reads the limits when it is set up).
        let mut limits_changed = vec![false; n];
        if f_tight {
            let k = 1 + rng.below(3);
            for j in pick(&mut rng, n, k) {
                let s = span(j, &lower, &upper);
                let side = |rng: &mut Rng| {
                    if rng.chance(0.25) {
                        0.0
                    } else {
                        s * rng.log_uniform(-12.0, -2.0)
                    }
                };
                let (a, b) = (side(&mut rng), side(&mut rng));
                lower[j] = (q[j] - a).max(lower[j]);
                upper[j] = (q[j] + b).min(upper[j]);
                limits_changed[j] = true;
                // The state inside the new limits, on one, or just past one.
                let at_upper = rng.chance(0.5);
                let limit = if at_upper { upper[j] } else { lower[j] };
                match rng.below(3) {
                    0 => {}
                    1 => q[j] = limit,
                    _ => {
                        let d =
                            span(j, &lower, &upper).max(1e-6 * s) * rng.log_uniform(-12.0, -3.0);
                        q[j] = if at_upper { limit + d } else { limit - d };
                    }
                }
            }
        }
        if f_pin {
            let k = 1 + rng.below(2);
            for j in pick(&mut rng, n, k) {
                lower[j] = q[j];
                upper[j] = q[j];
                limits_changed[j] = true;
            }
        }
        // The scene's start must lie within its limits; the controller is started at q0
        // (below) whatever the scene says.
        let starts: Vec<f64> = (0..n).map(|j| q[j].clamp(lower[j], upper[j])).collect();
        // Joints at or past a limit.
        if f_at {
            let k = 1 + rng.below(3);
            for j in pick(&mut rng, n, k) {
                q[j] = if rng.chance(0.5) { lower[j] } else { upper[j] };
            }
        }
        if f_past {
            let k = 1 + rng.below(3);
            for j in pick(&mut rng, n, k) {
                let s = span(j, &lower, &upper)
                    .max(1e-3 * (base.joints[j].upper - base.joints[j].lower));
                let d = s * rng.log_uniform(-12.0, -3.0);
                q[j] = if rng.chance(0.5) {
                    lower[j] - d
                } else {
                    upper[j] + d
                };
            }
        }

        {
            let robots = table
                .get_mut("robot")
                .and_then(toml::Value::as_array_mut)
                .ok_or("the scene has no robots")?;
            for (j, joint) in base.joints.iter().enumerate() {
                let r = &mut robots[joint.robot];
                sub_table(r, "start").insert(joint.own.clone(), toml::Value::Float(starts[j]));
                if limits_changed[j] {
                    let lim = sub_table(r, "limits");
                    let entry = lim
                        .entry(joint.own.clone())
                        .or_insert_with(|| toml::Value::Table(toml::Table::new()))
                        .as_table_mut()
                        .ok_or("a limits entry is not a table")?;
                    entry.insert("lower".into(), toml::Value::Float(lower[j]));
                    entry.insert("upper".into(), toml::Value::Float(upper[j]));
                }
            }
        }

        // The suture's ε and facets.
        let mut epsilon = None;
        if let Some(si) = base.suture {
            let p = sub_table(&mut tasks_mut(&mut table)[si], "parameters");
            epsilon = p.get("epsilon").and_then(|v| {
                // "1e-4 mm" in the scenes.
                let s = v.as_str()?;
                si_length(&toml::Value::String(s.replace(' ', "")))
            });
            if f_eps {
                let e = rng.log_uniform(-10.0, -5.0);
                p.insert("epsilon".into(), toml::Value::Float(e));
                p.insert(
                    "facets_n".into(),
                    toml::Value::Integer(3 + rng.below(14) as i64),
                );
                p.insert(
                    "facets_m".into(),
                    toml::Value::Integer(1 + rng.below(10) as i64),
                );
                epsilon = Some(e);
            }
        }

        // The start state: with a drift, q0 is moved so that the suture centre at q lies
        // 0.2..1.6 ε from where it was at q0 (along a random joint direction, scaled by
        // the centre's linear Jacobian at q).
        let mut q0 = q.clone();
        if f_drift || (f_eps && rng.chance(0.7)) {
            let eps = epsilon.unwrap_or(1e-7);
            let chain = base.probe.chain_mut();
            chain.evaluate(&q).map_err(|e| e.to_string())?;
            let g = chain.gripper_index();
            let jv = chain.jacobian(g).rows(0, 3).into_owned();
            let dir = DVector::from_fn(n, |_, _| rng.range(-1.0, 1.0));
            let speed = (&jv * &dir).norm();
            if speed > 0.0 {
                let t = eps * rng.range(0.2, 1.6) / speed;
                for j in 0..n {
                    q0[j] = q[j] - t * dir[j];
                }
            }
        }

        // Probe the geometry at (q0, q): task outputs and rows only (deterministic).
        base.probe.start(&q0).map_err(|e| e.to_string())?;
        let mut sdot = DVector::zeros(n);
        base.probe
            .tick(&q, 0.0, 1, &mut sdot)
            .map_err(|e| e.to_string())?;

        // Fixtures on their boundary: the sphere's radius grown, the cylinder's shrunk, by
        // the current distance, to a target distance of 0, a little inside or a little out.
        let target = |rng: &mut Rng| match rng.below(3) {
            0 => 0.0,
            1 => rng.log_uniform(-12.0, -4.0),
            _ => -rng.log_uniform(-12.0, -5.0),
        };
        if f_fix {
            for &ti in &base.fixtures.clone() {
                if !rng.chance(0.7) {
                    continue;
                }
                let md = base.probe.task_rows()[ti].outputs[0];
                let d = target(&mut rng);
                let p = sub_table(&mut tasks_mut(&mut table)[ti], "parameters");
                let shape = p.get("shape").and_then(toml::Value::as_str).unwrap_or("");
                let r = p.get("radius").and_then(|v| {
                    v.as_str()
                        .map(|s| toml::Value::String(s.replace(' ', "")))
                        .as_ref()
                        .and_then(si_length)
                        .or_else(|| v.as_float())
                });
                let Some(r) = r else { continue };
                let facets = p
                    .get("facets")
                    .and_then(toml::Value::as_integer)
                    .unwrap_or(8) as f64;
                let r_new = if shape == "sphere" {
                    r + (md - d)
                } else {
                    // The inscribed polygon's sides are r·cos(π/facets) from the axis.
                    r - (md - d) / (std::f64::consts::PI / facets).cos()
                };
                if r_new > 0.0 {
                    p.insert("radius".into(), toml::Value::Float(r_new));
                }
            }
            // A plane through a point of a moving frame, its normal against the velocity
            // the objectives alone would give that point (min-norm least squares of every
            // objective row), tilted at random.
            if base.fixtures.is_empty() || rng.chance(0.5) {
                let frame = base.moving_frames[rng.below(base.moving_frames.len())].clone();
                let point = if rng.chance(0.5) {
                    Vector3::zeros()
                } else {
                    rng.unit_vector() * rng.range(0.0, 0.03)
                };
                let (p_world, v) = point_motion(&base.probe, &frame, &point);
                let mut normal = if v.norm() > 0.0 && rng.chance(0.8) {
                    -v.normalize() + rng.unit_vector() * rng.range(0.0, 0.7)
                } else {
                    rng.unit_vector()
                };
                if normal.norm() < 1e-3 {
                    normal = rng.unit_vector();
                }
                let normal = normal.normalize();
                let origin = p_world - normal * target(&mut rng);
                let mut params = toml::Table::new();
                params.insert("shape".into(), toml::Value::String("plane".into()));
                params.insert("origin".into(), floats(origin.as_slice()));
                params.insert("normal".into(), floats(normal.as_slice()));
                params.insert("frame".into(), toml::Value::String(frame));
                params.insert("point".into(), floats(point.as_slice()));
                let mut t = toml::Table::new();
                t.insert("name".into(), toml::Value::String("generated_plane".into()));
                t.insert(
                    "plugin".into(),
                    toml::Value::String("virtual_fixture".into()),
                );
                t.insert("parameters".into(), toml::Value::Table(params));
                tasks_mut(&mut table).push(toml::Value::Table(t));
            }
        }

        // Priority levels: the objective tasks spread over 1..3 levels, each non-empty;
        // the constraint-only tasks anywhere (their rows hold at every level).
        let mut levels = 1;
        if f_levels {
            let obj = &base.objective_tasks;
            levels = 1 + rng.below(obj.len().min(3));
            let mut order = obj.clone();
            for i in (1..order.len()).rev() {
                order.swap(i, rng.below(i + 1));
            }
            let tasks = tasks_mut(&mut table);
            for (k, &ti) in order.iter().enumerate() {
                let level = if k < levels { k } else { rng.below(levels) };
                tasks[ti]
                    .as_table_mut()
                    .expect("a task table")
                    .insert("level".into(), toml::Value::Integer(level as i64));
            }
            for (ti, t) in tasks.iter_mut().enumerate() {
                if !obj.contains(&ti) {
                    t.as_table_mut().expect("a task table").insert(
                        "level".into(),
                        toml::Value::Integer(rng.below(levels) as i64),
                    );
                }
            }
        }

        let text = table.to_string();
        let name = base.name;
        let mut built = build_scene(&mut self.registry, &self.plugin_dir, name, text.clone())
            .map_err(|e| format!("{name} (seed {seed}, index {index}): {e}\n{text}"))?;
        let c = &mut built.controller;
        c.start(&q0).map_err(|e| e.to_string())?;
        let dt = c.config().dt;
        let n_ticks = 1 + rng.below(3);
        let mut ticks = Vec::with_capacity(n_ticks);
        let mut q_k = q;
        for k in 1..=n_ticks {
            let o = c
                .tick(&q_k, k as f64 * dt, k as u64, &mut sdot)
                .map_err(|e| e.to_string())?;
            let valid = assembled_levels(&o.status, &o.detail, c.levels());
            ticks.push(TickQps {
                tick: k,
                q: q_k.clone(),
                status: o.status,
                detail: o.detail,
                qps: c.level_qps().into_iter().take(valid).cloned().collect(),
            });
            // Follow the motion, as a run does (ṡ = 0 on a failed tick: the joints hold).
            for j in 0..n {
                q_k[j] += sdot[j] * dt;
            }
        }
        Ok(Scenario {
            scene: name,
            case,
            seed,
            index,
            text,
            levels,
            q0,
            ticks,
        })
    }
}

/// How many levels the controller assembled on a tick that ended with `status`: all of
/// them unless a level's solve failed (`… at level K` in the detail: levels `0..=K`), or
/// the tick was refused before any (a non-finite state).
fn assembled_levels(status: &SolveStatus, detail: &str, levels: usize) -> usize {
    if *status == SolveStatus::Solved {
        return levels;
    }
    if detail.starts_with("tick refused") {
        return 0;
    }
    if let Some(pos) = detail.rfind(" at level ") {
        let digits: String = detail[pos + " at level ".len()..]
            .chars()
            .take_while(char::is_ascii_digit)
            .collect();
        if let Ok(k) = digits.parse::<usize>() {
            return (k + 1).min(levels);
        }
    }
    // The row check refused the answer, or the tick was over its time budget: every level
    // was assembled and solved.
    levels
}

/// World position of `point` (in `frame`) and the velocity the objectives alone would give
/// it: ṡ the minimum-norm least-squares solution of every objective row the probe's tasks
/// wrote (weighted as the controller weights them), through the frame's Jacobian.
fn point_motion(
    probe: &Controller,
    frame: &str,
    point: &Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let chain = probe.chain();
    let f = chain.frame_index(frame).expect("a frame of the chain");
    let pose = chain.pose(f);
    let arm = pose.rotation * point;
    let p = pose.translation.vector + arm;
    let n = chain.dof();
    let rows: usize = probe.task_rows().iter().map(|r| r.b.len()).sum();
    let mut a = DMatrix::zeros(rows, n);
    let mut b = DVector::zeros(rows);
    let mut r0 = 0;
    for (slot, tr) in probe.tasks().iter().zip(probe.task_rows()) {
        for i in 0..tr.b.len() {
            let w = tr.w[i] * slot.weight;
            for j in 0..n {
                a[(r0 + i, j)] = w * tr.a[(i, j)];
            }
            b[r0 + i] = w * tr.b[i];
        }
        r0 += tr.b.len();
    }
    let svd = crate::settled_svd(&a);
    let tol = 1e-12 * svd.singular_values.max();
    let x = svd.solve(&b, tol);
    let jac = chain.jacobian(f);
    let v_o = jac.rows(0, 3) * &x;
    let w = jac.rows(3, 3) * &x;
    let v = Vector3::new(v_o[0], v_o[1], v_o[2]) + Vector3::new(w[0], w[1], w[2]).cross(&arm);
    (p, v)
}
