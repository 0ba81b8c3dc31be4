//! The optimizer tick: evaluate the chain, let every task write its rows, assemble one QP
//! per priority level, solve the levels in order (each holding the optimal task values of
//! the levels above), and check the answer against every row independently of the solver.
//!
//! Priorities are strict (lexicographic). Level `k` minimizes the weighted sum of the
//! objective rows of the tasks at level `k`, subject to every inequality row, bound and
//! cone of every task (constraints are hard at all levels), and to the held rows
//! `|A_j ṡ − y_j*| ≤ τ·max(1, ‖y_j*‖∞)` for each higher level `j`, where `y_j* = A_j ṡ_j*`
//! are level j's optimal (weighted) task values. Since ½‖A_j ṡ − b_j‖² is strictly convex in
//! `A_j ṡ`, the optimal task values of a level are unique, so holding them is exactly
//! holding that level's optimum, up to the stated tolerance τ (`priority_tolerance`).
//! Weights act only within a level. Both solvers hold those rows at their centre (the
//! dense solver by solving in the directions they leave free, [`crate::held`]); τ is what
//! the row check allows. A level whose answer is its only optimum
//! ([`Solver::answer_is_unique`]) ends the tick's levels: the ones below have nothing
//! left to choose.

use std::time::Instant;

use nalgebra::{DMatrix, DVector};

use crate::chain::{Chain, ChainError};
use crate::model::ModelError;
use crate::qp::{Qp, SolveStatus, Solver};
use crate::task::{TaskModel, TaskRows, TickData};

/// Whether level `k` of `count` is held by the levels below it: every level but the last
/// (its solvers are told: their rounding becomes the held rows of the levels below).
fn held_below(k: usize, count: usize) -> bool {
    k + 1 < count
}

/// Prefix of [`TickOutcome::detail`] when the independent row check refused an answer.
pub const CHECK_FAILED: &str = "independent row check";

/// A task instance in the controller.
pub struct TaskSlot {
    /// Instance name (unique).
    pub name: String,
    /// Priority level: 0 is the highest.
    pub level: usize,
    /// Scale of all its objective rows.
    pub weight: f64,
    /// The task.
    pub model: Box<dyn TaskModel>,
}

/// Numbers that shape the tick.
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerConfig {
    /// Optimizer period ΔT, s.
    pub dt: f64,
    /// τ: relative tolerance to which lower levels hold a higher level's optimal values.
    pub priority_tolerance: f64,
    /// Scaled tolerance of the independent row check (see [`TickOutcome::max_violation`]).
    pub check_tolerance: f64,
    /// Wall-time budget of one tick's solves (every level, the fallback included), s; a
    /// tick over it holds with [`SolveStatus::OverBudget`]. `f64::INFINITY`: no budget.
    pub max_solve_time: f64,
    /// What a tick does when a level below the first fails (its fallback included).
    pub lower_level_failure: LowerLevelFailure,
}

/// What a tick does when a level below the first fails. Every level has every task's
/// constraints (they are hard at all levels), so the answer of the level above the failed
/// one meets them all and holds the levels above it at their optima: only the failed
/// level and those below it go unmet. A level that can fail there is one whose held rows
/// leave it a sliver of a feasible set (an interior-point solver at its tolerance), or one
/// that runs out of iterations; a conflict among the constraints fails level 0 first.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LowerLevelFailure {
    /// The tick is solved with the answer of the last level solved; the outcome says
    /// which level failed and why ([`TickOutcome::lower_level_failure`]). The default.
    #[default]
    KeepAbove,
    /// The tick fails and holds (ṡ = 0), as a failure of level 0 does.
    Hold,
}

impl LowerLevelFailure {
    /// Every choice.
    const ALL: [Self; 2] = [LowerLevelFailure::KeepAbove, LowerLevelFailure::Hold];

    /// Every choice, as a scene names it.
    pub const NAMES: &'static [&'static str] = &[Self::ALL[0].name(), Self::ALL[1].name()];

    /// The name a scene and the log give it.
    pub const fn name(self) -> &'static str {
        match self {
            LowerLevelFailure::KeepAbove => "keep_above",
            LowerLevelFailure::Hold => "hold",
        }
    }

    /// The choice a scene names, if it is one of [`LowerLevelFailure::NAMES`].
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == name)
    }
}

impl Default for ControllerConfig {
    fn default() -> Self {
        ControllerConfig {
            dt: 0.01,
            priority_tolerance: 1e-8,
            check_tolerance: 1e-6,
            max_solve_time: f64::INFINITY,
            lower_level_failure: LowerLevelFailure::KeepAbove,
        }
    }
}

/// The primary solver failed on a tick and the fallback solver was asked to solve the same
/// QP within the same tick. A run with fallbacks is a finding, not a silent success: the
/// run's summary counts them apart from the ticks the primary solved.
#[derive(Clone, Debug, PartialEq)]
pub struct FallbackUse {
    /// Level whose primary solve failed.
    pub level: usize,
    /// The primary's name and status in its own words.
    pub primary: String,
    /// The fallback's name.
    pub solver: &'static str,
    /// Whether the fallback's answer was taken (solved and passed the row check).
    pub rescued: bool,
}

/// Why a tick could not be computed at all (as opposed to a failed solve, which holds).
#[derive(Debug, Clone, PartialEq)]
pub enum ControllerError {
    /// The chain failed to evaluate.
    Chain(ChainError),
    /// A task failed.
    Task {
        /// Task instance name.
        task: String,
        /// What it reported.
        error: ModelError,
    },
    /// The set-up is unusable.
    Setup(String),
}

impl std::fmt::Display for ControllerError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ControllerError::Chain(e) => e.fmt(f),
            ControllerError::Task { task, error } => write!(f, "task `{task}`: {error}"),
            ControllerError::Setup(s) => f.write_str(s),
        }
    }
}

impl std::error::Error for ControllerError {}

/// What one tick produced besides ṡ.
#[derive(Clone, Debug, PartialEq)]
pub struct TickOutcome {
    /// Status of the solve (the worst over the levels). Not `Solved` ⇒ ṡ = 0 (hold).
    pub status: SolveStatus,
    /// The solver's own words, e.g. `PrimalInfeasible at level 0`.
    pub detail: String,
    /// Chain evaluation and tick buffers, µs.
    pub kinematics_us: f64,
    /// Task updates and QP assembly, µs.
    pub assembly_us: f64,
    /// Solver calls (all levels), µs.
    pub solve_us: f64,
    /// Rows active at the answer sent (0 when the tick holds): every inequality row,
    /// bound and cone of the tasks that holds with equality (see [`ACTIVE_TOLERANCE`]),
    /// and the held rows of the levels above (the last level's QP). Per task:
    /// [`Controller::task_active`].
    pub active_rows: usize,
    /// Largest scaled violation of any row by the answer, independent of units:
    /// general rows `(h − g·x)/(|h| + ‖g‖₁‖x‖∞)`, bounds `(lb − x)/max(|lb|, |x|)`, cones
    /// `(‖v‖ − t)/(|t| + ‖v‖)` (a zero scale counts as 1); ≤ 0 when every row holds.
    pub max_violation: f64,
    /// Set when the primary solver failed and the fallback was asked.
    pub fallback: Option<FallbackUse>,
    /// When a level was infeasible: a minimal set of tasks whose constraints conflict
    /// (no proper subset of them does), by instance name; `level K optimum` stands for the
    /// held optimal values of a higher level K. Empty otherwise.
    pub conflicting_tasks: Vec<String>,
    /// A level below the first that failed while the tick was solved with the answer of
    /// the level above it ([`LowerLevelFailure::KeepAbove`]): the level and the solver's
    /// words. `None` when every level reached was solved.
    pub lower_level_failure: Option<(usize, String)>,
}

/// The row check's tally: the largest scaled violation and the rows active.
struct Checked {
    worst: f64,
    active: usize,
}

/// A tick's solve as it goes: its status and the solver's words, the fallback's use,
/// the level that failed, and the solve and extra assembly times (µs).
struct Solve {
    status: SolveStatus,
    detail: String,
    fallback: Option<FallbackUse>,
    failed_level: Option<usize>,
    /// A lower level's failure the tick was solved past (level, words, infeasible?).
    lower_level_failure: Option<(usize, String, bool)>,
    solve_us: f64,
    assembly_extra: f64,
}

/// A candidate of [`Controller::conflicting_tasks`]: a task's constraints or a level's held
/// optimum. (name, general rows, cone rows, bounds?) per candidate, in the level's row order.
struct Candidate {
    name: String,
    rows: std::ops::Range<usize>,
    cones: std::ops::Range<usize>,
    task: Option<usize>,
}

/// The level's QP with a zero linear term: only whether it is feasible matters.
fn feasibility_probe(base: &Qp) -> Qp {
    let mut probe = base.clone();
    if let Some((_, b)) = &mut probe.ls {
        b.fill(0.0);
    }
    probe.q.fill(0.0);
    probe
}

/// Sets `probe` to `base` with the rows of the candidates not kept made void (`0·x ≥ 0`,
/// cones `(1, 0)`) and the bounds of the tasks kept.
fn void_dropped(
    probe: &mut Qp,
    base: &Qp,
    parts: &[Candidate],
    keep: &[bool],
    rows_of: &[TaskRows],
    n: usize,
) {
    probe.lb.fill(f64::NEG_INFINITY);
    probe.ub.fill(f64::INFINITY);
    for (p, &on) in parts.iter().zip(keep) {
        for i in p.rows.clone() {
            for j in 0..n {
                probe.g[(i, j)] = if on { base.g[(i, j)] } else { 0.0 };
            }
            probe.h[i] = if on { base.h[i] } else { 0.0 };
        }
        let mut first = true;
        for i in p.cones.clone() {
            for j in 0..n {
                probe.c[(i, j)] = if on { base.c[(i, j)] } else { 0.0 };
            }
            // A void cone: (t, v) = (1, 0).
            probe.d[i] = if on {
                base.d[i]
            } else if first {
                1.0
            } else {
                0.0
            };
            first = false;
        }
        if let (true, Some(ti)) = (on, p.task) {
            for j in 0..n {
                probe.lb[j] = probe.lb[j].max(rows_of[ti].lower[j]);
                probe.ub[j] = probe.ub[j].min(rows_of[ti].upper[j]);
            }
        }
    }
}

struct Level {
    /// The scene's level number (levels without objective rows are skipped, so it can
    /// differ from the index).
    id: usize,
    qp: Qp,
    solver: Box<dyn Solver>,
    /// Asked when `solver` fails (see [`Controller::set_fallback`]).
    fallback: Option<Box<dyn Solver>>,
    /// (task index, first row in this level's LS block).
    tasks: Vec<(usize, usize)>,
    rows: usize,
    x: DVector<f64>,
    y: DVector<f64>,
    /// Squared norms of its weighted least-squares rows (assembly).
    row_sq: Vec<f64>,
    /// The rate its objective asks for, [`requested_rate`] of its QP as assembled (the
    /// row norms summed in the assembly's pass over the rows, in another order).
    rate: f64,
}

/// One priority level at the last tick, for explanations ([`Controller::level_report`]).
#[derive(Clone, Debug, PartialEq)]
pub struct LevelReport {
    /// The scene's level number.
    pub level: usize,
    /// The tasks whose objective rows make it.
    pub tasks: Vec<String>,
    /// `½‖W (A ṡ − b)‖²` of its weighted objective rows at the answer sent: 0 where the
    /// level is met exactly.
    pub residual: f64,
    /// Whether it was solved; `false`: a level above had a single optimum, which fixed
    /// ṡ before this level was reached, or this level or one above it failed (a tick
    /// refused before its solve solves none).
    pub solved: bool,
    /// What keeps a solved level from being met, the strongest first
    /// ([`crate::blocking`]): tasks of the levels above (`suture (level 0)`) whose
    /// optimal values it must hold, and constraint tasks active at the answer (their rows
    /// or rate bounds). Empty where the level is met, or was not solved.
    pub blocked_by: Vec<String>,
}

/// The optimizer of one chain and its tasks.
pub struct Controller {
    chain: Chain,
    tasks: Vec<TaskSlot>,
    rows: Vec<TaskRows>,
    levels: Vec<Level>,
    tick: TickData,
    config: ControllerConfig,
    m_ineq: usize,
    cone_dims: Vec<usize>,
    has_bounds: bool,
    /// Per general row of the tasks (the first `m_ineq` rows of every level), its task.
    row_task: Vec<usize>,
    /// Per cone, its task.
    cone_task: Vec<usize>,
    /// Per task, its rows, bounds and cones active at the last answer.
    task_active: Vec<usize>,
    /// The operator's input per tool ([`Controller::bind_tools`]; one by default).
    inputs: Vec<crate::OperatorInput>,
    /// Per task, the tool whose input it sees (`None`: silence).
    task_tool: Vec<Option<usize>>,
    /// The level whose answer the last tick took: the last level, or the first whose
    /// answer was its only optimum (the levels below it had nothing left to choose).
    answer: usize,
    /// Levels the last tick solved (it stops at `answer`, or before a level that failed).
    reached: usize,
    /// The level below the first that failed at the last tick, whose answer was then the
    /// level above's ([`LowerLevelFailure::KeepAbove`]).
    lower_failed: Option<usize>,
}

impl Controller {
    /// Builds the controller; `make_solver` is asked for one solver per level with that
    /// level's QP (so it can choose by shape, e.g. cones or not).
    pub fn new(
        chain: Chain,
        tasks: Vec<TaskSlot>,
        config: ControllerConfig,
        mut make_solver: impl FnMut(&Qp) -> Box<dyn Solver>,
    ) -> Result<Self, ControllerError> {
        let n = chain.dof();
        if n == 0 {
            return Err(ControllerError::Setup(
                "the chain has no joints to move".into(),
            ));
        }
        let rows: Vec<TaskRows> = tasks
            .iter()
            .map(|t| TaskRows::new(t.model.shape(), n))
            .collect();
        let m_ineq: usize = tasks.iter().map(|t| t.model.shape().inequality_rows).sum();
        let cone_dims: Vec<usize> = tasks
            .iter()
            .flat_map(|t| t.model.shape().cone_dims.clone())
            .collect();
        let has_bounds = tasks.iter().any(|t| t.model.shape().bounds);
        let row_task: Vec<usize> = tasks
            .iter()
            .enumerate()
            .flat_map(|(i, t)| std::iter::repeat_n(i, t.model.shape().inequality_rows))
            .collect();
        let cone_task: Vec<usize> = tasks
            .iter()
            .enumerate()
            .flat_map(|(i, t)| std::iter::repeat_n(i, t.model.shape().cone_dims.len()))
            .collect();
        let task_active = vec![0; tasks.len()];
        let mut level_ids: Vec<usize> = tasks
            .iter()
            .filter(|t| t.model.shape().objective_rows > 0)
            .map(|t| t.level)
            .collect();
        level_ids.sort();
        level_ids.dedup();
        if level_ids.is_empty() {
            return Err(ControllerError::Setup(
                "no task contributes objective rows: add a task (e.g. `min_motion`)".into(),
            ));
        }
        let mut levels: Vec<Level> = Vec::new();
        let mut held = 0;
        for &lid in &level_ids {
            let mut members = Vec::new();
            let mut r = 0;
            for (i, t) in tasks.iter().enumerate() {
                if t.level == lid && t.model.shape().objective_rows > 0 {
                    members.push((i, r));
                    r += t.model.shape().objective_rows;
                }
            }
            let mut qp = Qp::zeros(n, m_ineq + 2 * held, r, cone_dims.clone());
            qp.held_pairs = held;
            let mut solver = make_solver(&qp);
            solver.set_time_limit(config.max_solve_time);
            levels.push(Level {
                id: lid,
                qp,
                solver,
                fallback: None,
                tasks: members,
                rows: r,
                x: DVector::zeros(n),
                y: DVector::zeros(r),
                row_sq: vec![0.0; r],
                rate: 0.0,
            });
            held += r;
        }
        let count = levels.len();
        for (k, level) in levels.iter_mut().enumerate() {
            if held_below(k, count) {
                level.solver.set_held_below(true);
            }
        }
        let tick = TickData::new(&chain, config.dt);
        let task_tool = vec![Some(0); tasks.len()];
        Ok(Controller {
            answer: levels.len() - 1,
            reached: 0,
            lower_failed: None,
            inputs: vec![crate::OperatorInput::silent()],
            task_tool,
            chain,
            tasks,
            rows,
            levels,
            tick,
            config,
            m_ineq,
            cone_dims,
            has_bounds,
            row_task,
            cone_task,
            task_active,
        })
    }

    /// Gives every level a fallback solver, asked within the same tick when the level's
    /// solver fails (an error status, a non-finite answer, or an answer the row check
    /// refuses). `make` is called once per level with its QP, as the primary's factory is;
    /// `None` leaves that level without one.
    pub fn set_fallback(&mut self, mut make: impl FnMut(&Qp) -> Option<Box<dyn Solver>>) {
        let count = self.levels.len();
        for (k, level) in self.levels.iter_mut().enumerate() {
            level.fallback = make(&level.qp).map(|mut s| {
                s.set_time_limit(self.config.max_solve_time);
                s.set_held_below(held_below(k, count));
                s
            });
        }
    }

    /// Sets the wall-time budget of one tick's solves, s (`f64::INFINITY`: none), and hands
    /// it to the solvers that can stop themselves.
    pub fn set_solve_budget(&mut self, seconds: f64) {
        self.config.max_solve_time = seconds;
        for level in &mut self.levels {
            level.solver.set_time_limit(seconds);
            if let Some(f) = &mut level.fallback {
                f.set_time_limit(seconds);
            }
        }
    }

    /// Names of the fallback solvers, one per level (empty when there is none).
    pub fn fallback_names(&self) -> Vec<&'static str> {
        self.levels
            .iter()
            .filter_map(|l| l.fallback.as_ref().map(|s| s.name()))
            .collect()
    }

    /// The chain.
    pub fn chain(&self) -> &Chain {
        &self.chain
    }
    /// Mutable chain (e.g. to evaluate it at a measured state).
    pub fn chain_mut(&mut self) -> &mut Chain {
        &mut self.chain
    }
    /// The tasks.
    pub fn tasks(&self) -> &[TaskSlot] {
        &self.tasks
    }
    /// Names of every task output as `TASK.OUTPUT`, in the order the tasks write them.
    pub fn output_names(&self) -> Vec<String> {
        self.tasks
            .iter()
            .flat_map(|t| {
                t.model
                    .shape()
                    .outputs
                    .iter()
                    .map(move |o| format!("{}.{o}", t.name))
            })
            .collect()
    }
    /// The latest rows each task wrote (outputs included), in task order.
    pub fn task_rows(&self) -> &[TaskRows] {
        &self.rows
    }
    /// Per task (in task order), its inequality rows, bounds and cones active at the last
    /// tick's answer (all 0 when the tick held): what [`TickOutcome::active_rows`] counts,
    /// less the held rows of higher levels. A bound that several tasks set to the same
    /// value counts for the first of them.
    pub fn task_active(&self) -> &[usize] {
        &self.task_active
    }
    /// Whether task `i` can be active: it writes inequality rows, cones or bounds.
    pub fn constrains(&self, i: usize) -> bool {
        let s = self.tasks[i].model.shape();
        s.inequality_rows > 0 || !s.cone_dims.is_empty() || s.bounds
    }
    /// The configuration.
    pub fn config(&self) -> &ControllerConfig {
        &self.config
    }
    /// Number of priority levels with objectives.
    pub fn levels(&self) -> usize {
        self.levels.len()
    }
    /// Names of the solvers, one per level.
    pub fn solver_names(&self) -> Vec<&'static str> {
        self.levels.iter().map(|l| l.solver.name()).collect()
    }
    /// The QP of each level solved at the last tick, as assembled (for dumps and
    /// replay): every level, unless a level's answer was its only optimum, which ends the
    /// tick's levels there (see [`Solver::answer_is_unique`]), or a level below the first
    /// failed, which ends them with it (its QP is the last; the answer is the level above's,
    /// [`Controller::levels_solved`]).
    pub fn level_qps(&self) -> Vec<&Qp> {
        let last = self.lower_failed.unwrap_or(self.answer);
        self.levels[..=last].iter().map(|l| &l.qp).collect()
    }

    /// The levels solved at the last tick (see [`Controller::level_qps`]).
    pub fn levels_solved(&self) -> usize {
        self.answer + 1
    }

    /// Every level at the last tick, with its residual at `sdot` (the answer sent; zero
    /// when the tick held) computed from the tasks' rows and weights, whatever was solved.
    pub fn level_report(&self, sdot: &DVector<f64>) -> Vec<LevelReport> {
        self.levels
            .iter()
            .enumerate()
            .map(|(k, level)| {
                let residual = self.level_residual(k, sdot.as_slice());
                let solved = k < self.reached;
                LevelReport {
                    level: level.id,
                    tasks: level
                        .tasks
                        .iter()
                        .map(|&(ti, _)| self.tasks[ti].name.clone())
                        .collect(),
                    residual,
                    solved,
                    blocked_by: if solved {
                        self.blocked_by(k, sdot)
                    } else {
                        Vec::new()
                    },
                }
            })
            .collect()
    }
    /// Level `k`'s residual `½ Σ (w·wt·(a·ṡ − b))²` at `sdot`, from its tasks' rows and
    /// weights (allocates nothing: the per-tick log's figure).
    pub fn level_residual(&self, k: usize, sdot: &[f64]) -> f64 {
        let mut residual = 0.0;
        for &(ti, _) in &self.levels[k].tasks {
            let rows = &self.rows[ti];
            let wt = self.tasks[ti].weight;
            for i in 0..rows.b.len() {
                let ax: f64 = (0..sdot.len()).map(|j| rows.a[(i, j)] * sdot[j]).sum();
                let r = rows.w[i] * wt * (ax - rows.b[i]);
                residual += 0.5 * r * r;
            }
        }
        residual
    }

    /// Levels the last tick solved: it stops at the level whose answer was its only
    /// optimum, or before a level that failed (0: level 0 failed, or the tick was refused).
    pub fn levels_reached(&self) -> usize {
        self.reached
    }

    /// The conflict set of level `k` at `sdot` ([`LevelReport::blocked_by`]): its
    /// objective's gradient against the rows of the levels above and the constraint rows
    /// and rate bounds active at `sdot` (to 10⁻⁹ of their terms).
    fn blocked_by(&self, k: usize, sdot: &DVector<f64>) -> Vec<String> {
        let n = sdot.len();
        let mut grad = DVector::<f64>::zeros(n);
        let mut terms = DVector::<f64>::zeros(n);
        for &(ti, _) in &self.levels[k].tasks {
            let rows = &self.rows[ti];
            let wt = self.tasks[ti].weight;
            for i in 0..rows.b.len() {
                let w2 = (rows.w[i] * wt).powi(2);
                let ax: f64 = (0..n).map(|j| rows.a[(i, j)] * sdot[j]).sum();
                let size: f64 = (0..n).map(|j| (rows.a[(i, j)] * sdot[j]).abs()).sum();
                for j in 0..n {
                    grad[j] += rows.a[(i, j)] * w2 * (ax - rows.b[i]);
                    terms[j] += rows.a[(i, j)].abs() * w2 * (size + rows.b[i].abs());
                }
            }
        }
        let mut normals: Vec<(String, DVector<f64>)> = Vec::new();
        for upper in &self.levels[..k] {
            for &(ti, _) in &upper.tasks {
                let name = format!("{} (level {})", self.tasks[ti].name, upper.id);
                let a = &self.rows[ti].a;
                for i in 0..a.nrows() {
                    normals.push((name.clone(), a.row(i).transpose()));
                }
            }
        }
        let qp = &self.levels[k].qp;
        for i in 0..self.m_ineq {
            let g = qp.g.row(i);
            let gx: f64 = (0..n).map(|j| g[j] * sdot[j]).sum();
            let size: f64 = (0..n).map(|j| (g[j] * sdot[j]).abs()).sum::<f64>() + qp.h[i].abs();
            if qp.h[i].is_finite() && gx - qp.h[i] <= 1e-9 * size {
                normals.push((self.tasks[self.row_task[i]].name.clone(), g.transpose()));
            }
        }
        for j in 0..n {
            for (bound, sign) in [(qp.lb[j], 1.0), (qp.ub[j], -1.0)] {
                if !bound.is_finite()
                    || sign * (sdot[j] - bound) > 1e-9 * (bound.abs() + sdot[j].abs())
                {
                    continue;
                }
                let owner = self.rows.iter().position(|r| {
                    if sign > 0.0 {
                        r.lower[j] == bound
                    } else {
                        r.upper[j] == bound
                    }
                });
                if let Some(ti) = owner {
                    let mut e = DVector::zeros(n);
                    e[j] = sign;
                    normals.push((self.tasks[ti].name.clone(), e));
                }
            }
        }
        crate::blocking::blockers(&grad, terms.norm(), &normals)
    }

    /// Constraint rows per tick: inequality rows, two bound rows per joint if any task
    /// bounds the rates, and cone rows.
    pub fn rows_per_tick(&self) -> usize {
        let n = self.chain.dof();
        self.m_ineq + if self.has_bounds { 2 * n } else { 0 } + self.cone_dims.iter().sum::<usize>()
    }

    fn eval(&mut self, q: &[f64], t: f64, tick: u64) -> Result<(), ControllerError> {
        self.chain.evaluate(q).map_err(ControllerError::Chain)?;
        self.tick.fill(&self.chain, q, t, tick);
        Ok(())
    }

    /// Evaluates the start state and lets every task latch its references.
    pub fn start(&mut self, q: &[f64]) -> Result<(), ControllerError> {
        self.eval(q, 0.0, 0)?;
        for t in &mut self.tasks {
            t.model
                .start(&self.tick)
                .map_err(|error| ControllerError::Task {
                    task: t.name.clone(),
                    error,
                })?;
        }
        Ok(())
    }

    /// A live parameter change of task `task` (by instance name), between two ticks:
    /// validated and applied whole, or refused with the reason and nothing changed (see
    /// [`TaskModel::set_parameter`]). Returns the value as applied.
    pub fn set_parameter(
        &mut self,
        task: &str,
        parameter: &str,
        value: &str,
    ) -> Result<String, String> {
        match self.tasks.iter_mut().find(|t| t.name == task) {
            Some(slot) => slot
                .model
                .set_parameter(parameter, value)
                .map_err(|e| format!("task `{task}`: {e}")),
            None => {
                let names: Vec<&str> = self.tasks.iter().map(|t| t.name.as_str()).collect();
                Err(format!("no task `{task}`; tasks: {}", names.join(", ")))
            }
        }
    }

    /// The value of task `task`'s `parameter` in force, in the scene's syntax (SI).
    pub fn parameter_text(&self, task: &str, parameter: &str) -> Option<String> {
        self.tasks
            .iter()
            .find(|t| t.name == task)
            .and_then(|slot| slot.model.parameter_text(parameter))
    }

    /// What [`Controller::set_parameter`] would answer, nothing changed.
    pub fn check_parameter(
        &self,
        task: &str,
        parameter: &str,
        value: &str,
    ) -> Result<String, String> {
        match self.tasks.iter().find(|t| t.name == task) {
            Some(slot) => slot
                .model
                .check_parameter(parameter, value)
                .map_err(|e| format!("task `{task}`: {e}")),
            None => {
                let names: Vec<&str> = self.tasks.iter().map(|t| t.name.as_str()).collect();
                Err(format!("no task `{task}`; tasks: {}", names.join(", ")))
            }
        }
    }

    /// The operator's input for the next ticks (what a `teleop` task turns into rows),
    /// until set again: the first tool's. The runtime sets it before every tick of a
    /// scene with `[input]`.
    pub fn set_operator(&mut self, input: crate::OperatorInput) {
        self.set_tool_input(0, input);
    }

    /// As [`Controller::set_operator`], for tool `k` of [`Controller::bind_tools`].
    pub fn set_tool_input(&mut self, k: usize, input: crate::OperatorInput) {
        if let Some(slot) = self.inputs.get_mut(k) {
            *slot = input;
        }
    }

    /// An input of `tools` streams, and per task (in scene order) the tool whose input it
    /// sees, `None` for silence. By default there is one, and every task sees it.
    pub fn bind_tools(&mut self, tools: usize, task_tool: Vec<Option<usize>>) {
        self.inputs = vec![crate::OperatorInput::silent(); tools.max(1)];
        self.task_tool = task_tool;
        self.task_tool.resize(self.tasks.len(), None);
    }

    /// One optimizer tick at state `q`, time `t`: writes ṡ (zero when the solve failed).
    pub fn tick(
        &mut self,
        q: &[f64],
        t: f64,
        tick: u64,
        sdot: &mut DVector<f64>,
    ) -> Result<TickOutcome, ControllerError> {
        let t0 = Instant::now();
        if !q.iter().all(|v| v.is_finite()) {
            sdot.fill(0.0);
            return Ok(self.refused("the state has a non-finite value".into()));
        }
        match self.eval(q, t, tick) {
            Ok(()) => {}
            // A robot gave NaN or Inf (pose, Jacobian, actuators): the tick is refused and
            // the joints hold; it is not a reason to stop the program.
            Err(ControllerError::Chain(e @ ChainError::NonFinite { .. })) => {
                sdot.fill(0.0);
                return Ok(self.refused(e.to_string()));
            }
            Err(e) => return Err(e),
        }
        let t1 = Instant::now();
        self.update_tasks()?;
        self.assemble_shared();
        let t2 = Instant::now();
        let mut s = self.solve_levels(t2);
        let (mut active_rows, mut max_violation) = if s.status == SolveStatus::Solved {
            self.take_answer(sdot);
            self.check(sdot)
        } else {
            sdot.fill(0.0);
            self.task_active.fill(0);
            (0, 0.0)
        };
        if s.status == SolveStatus::Solved && max_violation > self.config.check_tolerance {
            (active_rows, max_violation) =
                self.rescue_refused(&mut s, sdot, (active_rows, max_violation));
        }
        if s.status == SolveStatus::Solved && s.solve_us > self.config.max_solve_time * 1e6 {
            let msg = format!(
                "the solve took {:.1} us, over its budget of {:.1} us ([optimizer] max_solve_time)",
                s.solve_us,
                self.config.max_solve_time * 1e6
            );
            s.detail = msg.clone();
            s.status = SolveStatus::OverBudget(msg);
            sdot.fill(0.0);
        }
        if s.status != SolveStatus::Solved {
            // Nothing of the answer is sent: no row is active at what is.
            active_rows = 0;
            self.task_active.fill(0);
        }
        let conflicting_tasks = match (&s.status, s.failed_level) {
            (SolveStatus::Infeasible, Some(k)) => self.conflicting_tasks(k),
            _ => Vec::new(),
        };
        if !conflicting_tasks.is_empty() {
            s.detail = format!(
                "{}; conflicting tasks: {}",
                s.detail,
                conflicting_tasks.join(", ")
            );
        }
        let lower_level_failure = s.lower_level_failure.take().map(|(k, words, infeasible)| {
            let conflict = if infeasible {
                self.conflicting_tasks(k)
            } else {
                Vec::new()
            };
            if conflict.is_empty() {
                (k, words)
            } else {
                (
                    k,
                    format!("{words}; conflicting tasks: {}", conflict.join(", ")),
                )
            }
        });
        Ok(TickOutcome {
            status: s.status,
            detail: s.detail,
            kinematics_us: (t1 - t0).as_secs_f64() * 1e6,
            assembly_us: (t2 - t1).as_secs_f64() * 1e6 + s.assembly_extra,
            solve_us: s.solve_us,
            active_rows,
            max_violation,
            fallback: s.fallback,
            conflicting_tasks,
            lower_level_failure,
        })
    }

    /// Every task's rows for this tick (each task sees its tool's operator input).
    fn update_tasks(&mut self) -> Result<(), ControllerError> {
        for ((slot, rows), tool) in self
            .tasks
            .iter_mut()
            .zip(&mut self.rows)
            .zip(&self.task_tool)
        {
            rows.clear();
            self.tick.operator = tool
                .and_then(|k| self.inputs.get(k).copied())
                .unwrap_or_else(crate::OperatorInput::silent);
            slot.model
                .update(&self.tick, rows)
                .map_err(|error| ControllerError::Task {
                    task: slot.name.clone(),
                    error,
                })?;
        }
        Ok(())
    }

    /// The levels assembled and solved in order (each level's fallback asked where its
    /// primary fails), up to the first that fails. `t2`: when the shared assembly ended.
    fn solve_levels(&mut self, t2: Instant) -> Solve {
        let mut s = Solve {
            status: SolveStatus::Solved,
            detail: String::new(),
            fallback: None,
            failed_level: None,
            lower_level_failure: None,
            solve_us: 0.0,
            assembly_extra: 0.0,
        };
        let n_levels = self.levels.len();
        self.answer = n_levels - 1;
        self.reached = 0;
        self.lower_failed = None;
        for k in 0..n_levels {
            // Level 0's assembly starts where the shared assembly ended (one clock read
            // fewer per tick).
            let ta = if k == 0 { t2 } else { Instant::now() };
            self.assemble_level(k);
            if k > 0 {
                let (above, here) = self.levels.split_at_mut(k);
                here[0].qp.held_point.copy_from(&above[k - 1].x);
            }
            let tb = Instant::now();
            s.assembly_extra += (tb - ta).as_secs_f64() * 1e6;
            let level = &mut self.levels[k];
            let mut info = level.solver.solve(&level.qp, &mut level.x);
            let mut ok = solved_finite(&info.status, &level.x);
            let below = k + 1 < n_levels;
            let mut unique = ok && below && level.solver.answer_is_unique(&level.qp);
            if !ok {
                if let Some(fb) = &mut level.fallback {
                    let primary = format!("{}: {}", level.solver.name(), status_words(&info));
                    let info2 = fb.solve(&level.qp, &mut level.x);
                    ok = solved_finite(&info2.status, &level.x);
                    unique = ok && below && fb.answer_is_unique(&level.qp);
                    if s.fallback.is_none() {
                        s.fallback = Some(FallbackUse {
                            level: k,
                            primary,
                            solver: fb.name(),
                            rescued: ok,
                        });
                    }
                    info = info2;
                }
            }
            s.solve_us += tb.elapsed().as_secs_f64() * 1e6;
            if !ok {
                s.status = if info.status == SolveStatus::Solved {
                    SolveStatus::Failed("non-finite answer".into())
                } else {
                    info.status
                };
                s.detail = match &s.fallback {
                    Some(f) if f.level == k => {
                        format!("{} at level {k} (the primary, {})", info.detail, f.primary)
                    }
                    _ => format!("{} at level {k}", info.detail),
                };
                s.failed_level = Some(k);
                if k > 0 && self.config.lower_level_failure == LowerLevelFailure::KeepAbove {
                    // The level above's answer meets every constraint (see
                    // LowerLevelFailure): the tick is solved with it.
                    let infeasible = s.status == SolveStatus::Infeasible;
                    s.lower_level_failure = Some((k, std::mem::take(&mut s.detail), infeasible));
                    s.status = SolveStatus::Solved;
                    self.answer = k - 1;
                    self.lower_failed = Some(k);
                }
                break;
            }
            self.reached = k + 1;
            // The only optimum: the levels below would find the same ṡ.
            if unique {
                self.answer = k;
                break;
            }
            // y = A x: the optimal task values that the levels below hold (the last level
            // has none below it).
            if k + 1 < n_levels {
                if let Some((a, _)) = &level.qp.ls {
                    a.mul_to(&level.x, &mut level.y);
                }
            }
        }
        s
    }

    /// The row check refused the last level's answer (`checked`: its active rows and
    /// largest violation): the fallback solves the same QP, unless the refused answer was
    /// the fallback's own; without a rescue the tick fails. Returns the rows and violation
    /// of the answer judged.
    fn rescue_refused(
        &mut self,
        s: &mut Solve,
        sdot: &mut DVector<f64>,
        checked: (usize, f64),
    ) -> (usize, f64) {
        let (mut active_rows, mut max_violation) = checked;
        let last = self.answer;
        let tol = self.config.check_tolerance;
        let used_fallback = s.fallback.as_ref().is_some_and(|f| f.level == last);
        // Whose answer the refused figure belongs to.
        let mut judged = match (&self.levels[last].fallback, used_fallback) {
            (Some(fb), true) => fb.name(),
            _ => self.levels[last].solver.name(),
        };
        // The primary's answer is refused: the fallback solves the same QP (unless it is
        // the fallback's own answer that was refused).
        let mut rescued = false;
        if !used_fallback {
            let primary = format!("{judged}: {}", row_refusal(max_violation, tol));
            let tb = Instant::now();
            let level = &mut self.levels[last];
            if let Some(fb) = &mut level.fallback {
                let info = fb.solve(&level.qp, &mut level.x);
                let name = fb.name();
                s.solve_us += tb.elapsed().as_secs_f64() * 1e6;
                if solved_finite(&info.status, &level.x) {
                    self.take_answer(sdot);
                    (active_rows, max_violation) = self.check(sdot);
                    rescued = max_violation <= tol;
                    judged = name;
                }
                match &mut s.fallback {
                    None => {
                        s.fallback = Some(FallbackUse {
                            level: last,
                            primary,
                            solver: name,
                            rescued,
                        })
                    }
                    Some(f) => f.rescued &= rescued,
                }
            }
        }
        if !rescued {
            let msg = format!("{judged} {}", row_refusal(max_violation, tol));
            s.status = SolveStatus::Failed(msg.clone());
            s.detail = format!("{CHECK_FAILED}: {msg}");
            sdot.fill(0.0);
        }
        (active_rows, max_violation)
    }

    /// ṡ ← the last level's answer, clamped into the bounds: a solver may return a rate
    /// past a bound by rounding (an interior-point method approaches a bound from either
    /// side), and a joint at its limit must not creep past it by that rounding, tick after
    /// tick. The move is within the check tolerance of every row; the row check then
    /// judges the clamped answer, the one that is sent.
    fn take_answer(&self, sdot: &mut DVector<f64>) {
        let last = &self.levels[self.answer];
        sdot.copy_from(&last.x);
        for j in 0..sdot.len() {
            let (lo, hi) = (last.qp.lb[j], last.qp.ub[j]);
            if sdot[j] < lo {
                sdot[j] = lo;
            }
            if sdot[j] > hi {
                sdot[j] = hi;
            }
        }
    }

    /// A minimal set of tasks whose constraints conflict at level `k` (the QP as last
    /// assembled): a deletion filter. Start from every task that contributes constraints
    /// (and the held optimum of each level above); drop each in turn and keep it dropped if
    /// the rest is still infeasible. What remains is infeasible while no task can be left
    /// out of it: an irreducible conflict at the granularity of tasks, found with at most
    /// one feasibility solve per task. Each probe is the level's QP with the other tasks'
    /// rows made void (`0·x ≥ 0`, bounds open, cones `(1, 0)`) and a zero linear term, so
    /// the QP keeps its shape; it is solved by the level's fallback solver when there is one
    /// (the primary then keeps its warm start), else by the primary. Probes that end in
    /// anything but `Solved` count as infeasible.
    fn conflicting_tasks(&mut self, k: usize) -> Vec<String> {
        let n = self.chain.dof();
        let parts = self.conflict_candidates(k);
        let base = self.levels[k].qp.clone();
        let mut probe = feasibility_probe(&base);
        let rows_of = &self.rows;
        let level = &mut self.levels[k];
        let solver: &mut Box<dyn Solver> = match &mut level.fallback {
            Some(f) => f,
            None => &mut level.solver,
        };
        let mut x = DVector::zeros(n);
        let mut feasible = |keep: &[bool]| {
            void_dropped(&mut probe, &base, &parts, keep, rows_of, n);
            solver.solve(&probe, &mut x).status == SolveStatus::Solved
        };
        let mut keep = vec![true; parts.len()];
        if feasible(&keep) {
            // Not reproducible with the void rows: say nothing rather than guess.
            return Vec::new();
        }
        for i in 0..parts.len() {
            keep[i] = false;
            if feasible(&keep) {
                keep[i] = true;
            }
        }
        parts
            .iter()
            .zip(&keep)
            .filter(|(_, &on)| on)
            .map(|(p, _)| p.name.clone())
            .collect()
    }

    /// The candidates of a conflict at level `k`: each task that contributes rows, cones or
    /// bounds, then each level above's held optimum, in the level's row order.
    fn conflict_candidates(&self, k: usize) -> Vec<Candidate> {
        let mut parts = Vec::new();
        let (mut r, mut kc) = (0, 0);
        for (ti, rows) in self.rows.iter().enumerate() {
            let m = rows.h.len();
            let c = rows.d.len();
            let bounds = rows
                .lower
                .iter()
                .chain(rows.upper.iter())
                .any(|v| v.is_finite());
            if m > 0 || c > 0 || bounds {
                parts.push(Candidate {
                    name: self.tasks[ti].name.clone(),
                    rows: r..r + m,
                    cones: kc..kc + c,
                    task: Some(ti),
                });
            }
            r += m;
            kc += c;
        }
        for upper in &self.levels[..k] {
            let nr = 2 * upper.rows;
            parts.push(Candidate {
                name: format!("level {} optimum", upper.id),
                rows: r..r + nr,
                cones: 0..0,
                task: None,
            });
            r += nr;
        }
        parts
    }

    fn refused(&mut self, why: String) -> TickOutcome {
        self.task_active.fill(0);
        self.reached = 0;
        self.lower_failed = None;
        TickOutcome {
            status: SolveStatus::Failed(why.clone()),
            detail: format!("tick refused: {why}"),
            kinematics_us: 0.0,
            assembly_us: 0.0,
            solve_us: 0.0,
            active_rows: 0,
            max_violation: 0.0,
            fallback: None,
            conflicting_tasks: Vec::new(),
            lower_level_failure: None,
        }
    }

    /// Writes the rows every level shares (inequalities, bounds, cones) into level 0 and
    /// copies them to the others.
    fn assemble_shared(&mut self) {
        let n = self.chain.dof();
        let (first, rest) = self.levels.split_first_mut().expect("at least one level");
        let qp = &mut first.qp;
        let (mut r, mut kc) = (0, 0);
        qp.lb.fill(f64::NEG_INFINITY);
        qp.ub.fill(f64::INFINITY);
        for rows in &self.rows {
            let m = rows.h.len();
            copy_rows(&mut qp.g, r, &rows.g, m);
            qp.h.as_mut_slice()[r..r + m].copy_from_slice(&rows.h);
            r += m;
            let k = rows.d.len();
            copy_rows(&mut qp.c, kc, &rows.c, k);
            qp.d.as_mut_slice()[kc..kc + k].copy_from_slice(&rows.d);
            kc += k;
            for j in 0..n {
                qp.lb[j] = qp.lb[j].max(rows.lower[j]);
                qp.ub[j] = qp.ub[j].min(rows.upper[j]);
            }
        }
        for level in rest {
            let q = &mut level.qp;
            copy_rows(&mut q.g, 0, &qp.g, self.m_ineq);
            q.h.as_mut_slice()[..self.m_ineq].copy_from_slice(&qp.h.as_slice()[..self.m_ineq]);
            q.c.as_mut_slice().copy_from_slice(qp.c.as_slice());
            q.d.as_mut_slice().copy_from_slice(qp.d.as_slice());
            q.lb.as_mut_slice().copy_from_slice(qp.lb.as_slice());
            q.ub.as_mut_slice().copy_from_slice(qp.ub.as_slice());
        }
    }

    /// Writes level `k`'s objective rows and the rows holding the levels above.
    fn assemble_level(&mut self, k: usize) {
        let (above, here) = self.levels.split_at_mut(k);
        let level = &mut here[0];
        // The rate the objective asks for (`requested_rate`, for the row check's activity
        // test), from the squared row norms summed in this pass.
        let mut rate = 0.0f64;
        let implied = |b: f64, sq: f64| {
            if sq > 0.0 && b.is_finite() {
                b.abs() / sq.sqrt()
            } else {
                0.0
            }
        };
        if let Some((a, b)) = &mut level.qp.ls {
            // Column by column over contiguous slices (column-major storage).
            let lda = a.nrows();
            let a = a.as_mut_slice();
            level.row_sq.fill(0.0);
            for &(ti, r0) in &level.tasks {
                let rows = &self.rows[ti];
                let wt = self.tasks[ti].weight;
                let nr = rows.b.len();
                if nr == 0 {
                    continue;
                }
                let sq = &mut level.row_sq[r0..r0 + nr];
                for (c, src) in rows.a.as_slice().chunks_exact(nr).enumerate() {
                    let dst = &mut a[c * lda + r0..c * lda + r0 + nr];
                    for i in 0..nr {
                        let v = (rows.w[i] * wt) * src[i];
                        dst[i] = v;
                        sq[i] += v * v;
                    }
                }
                for i in 0..nr {
                    b[r0 + i] = (rows.w[i] * wt) * rows.b[i];
                    rate = rate.max(implied(b[r0 + i], sq[i]));
                }
            }
        }
        normal_equations(&mut level.qp);
        let mut r = self.m_ineq;
        let ldg = level.qp.g.nrows();
        for upper in above.iter() {
            let Some((a, _)) = &upper.qp.ls else { continue };
            let scale = upper.y.amax().max(1.0);
            let tol = self.config.priority_tolerance * scale;
            let nr = upper.rows;
            if nr > 0 {
                let g = level.qp.g.as_mut_slice();
                for (c, src) in a.as_slice().chunks_exact(nr).enumerate() {
                    let dst = &mut g[c * ldg + r..c * ldg + r + 2 * nr];
                    for i in 0..nr {
                        dst[2 * i] = src[i];
                        dst[2 * i + 1] = -src[i];
                    }
                }
            }
            for i in 0..nr {
                level.qp.h[r] = upper.y[i] - tol;
                level.qp.h[r + 1] = -(upper.y[i] + tol);
                let sq = upper.row_sq[i];
                rate = rate
                    .max(implied(level.qp.h[r], sq))
                    .max(implied(level.qp.h[r + 1], sq));
                r += 2;
            }
        }
        level.rate = rate;
    }

    /// Independent check of the last level's answer against every row of its QP:
    /// (active rows, largest scaled violation), and per task its active rows in
    /// [`Controller::task_active`]. Each row is judged against its own scale
    /// (`|h| + ‖g‖₁‖x‖∞`); only when that refuses is the rounding floor added (see
    /// [`ROUNDING_FLOOR`]), so the common path costs one pass.
    fn check(&mut self, x: &DVector<f64>) -> (usize, f64) {
        let mut per_task = std::mem::take(&mut self.task_active);
        let last = &self.levels[self.answer];
        let (qp, rate) = (&last.qp, last.rate);
        debug_assert!(
            (rate - requested_rate(qp)).abs() <= 1e-12 * rate,
            "the assembly's rate {rate:e} against {:e}",
            requested_rate(qp)
        );
        let mut result = self.check_with(x, 0.0, rate, &mut per_task);
        if result.1 > self.config.check_tolerance {
            let floor = ROUNDING_FLOOR * requested_rate(qp);
            result = self.check_with(x, floor, rate, &mut per_task);
        }
        self.task_active = per_task;
        result
    }

    /// [`Controller::check`] with `floor` added to the answer's size in every row's and
    /// bound's scale; `rate` is the rate the objective asks for ([`requested_rate`], as
    /// the assembly computed it), the scale below which a row's slack is rounding (see
    /// [`ACTIVE_TOLERANCE`]). Fills `per_task`.
    fn check_with(
        &self,
        x: &DVector<f64>,
        floor: f64,
        rate: f64,
        per_task: &mut [usize],
    ) -> (usize, f64) {
        let qp = &self.levels[self.answer].qp;
        per_task.fill(0);
        let acc = Checked {
            worst: f64::NEG_INFINITY,
            active: 0,
        };
        let acc = self.check_rows(qp, x, floor, rate, per_task, acc);
        let acc = self.check_bounds(qp, x, floor, rate, per_task, acc);
        // The answer's size for the activity test (as the rows').
        let xact = x.amax().max(rate);
        let acc = self.check_cones(qp, x, xact, per_task, acc);
        let worst = acc.worst;
        (acc.active, if worst.is_finite() { worst } else { 0.0 })
    }

    /// The general rows of [`Controller::check_with`].
    #[inline]
    fn check_rows(
        &self,
        qp: &Qp,
        x: &DVector<f64>,
        floor: f64,
        rate: f64,
        per_task: &mut [usize],
        acc: Checked,
    ) -> Checked {
        let Checked {
            mut worst,
            mut active,
        } = acc;
        let xmax = x.amax() + floor;
        // The answer's size for the activity test: the rates in play, the answer's or
        // the objective's, whichever is larger (a row that holds the answer at zero
        // against a requested rate is active up to that rate's rounding).
        let xact = x.amax().max(rate);
        let m_tasks = self.m_ineq;
        let row_task = &self.row_task;
        let mut row = |i: usize, gx: f64, gabs: f64, per_task: &mut [usize]| {
            let scale = nonzero(qp.h[i].abs() + gabs * xmax);
            let slack = qp.h[i] - gx;
            worst = worst.max(slack / scale);
            if slack.abs() <= ACTIVE_TOLERANCE * (qp.h[i].abs() + gabs * xact) {
                active += 1;
                if i < m_tasks {
                    per_task[row_task[i]] += 1;
                }
            }
        };
        // g·x and ‖g‖₁ of the rows, four rows at a time over G's contiguous columns (a
        // row of the column-major G is strided), then the rest one by one: per row, the
        // same terms added in the same order from the same start (−0.0) as an
        // iterator's `sum` over the row; rows visited in order.
        // Every row, the held priority rows included: an answer that gives up a higher
        // level's optimum beyond τ is as wrong as one that crosses a fixture.
        let m = qp.m();
        if m > 0 {
            let (g, ldg) = (qp.g.as_slice(), qp.g.nrows());
            let mut i = 0;
            while i + 4 <= m {
                let (sx, sa) = row_sums::<4>(g, ldg, i, x.as_slice());
                for t in 0..4 {
                    row(i + t, sx[t], sa[t], per_task);
                }
                i += 4;
            }
            while i < m {
                let (sx, sa) = row_sums::<1>(g, ldg, i, x.as_slice());
                row(i, sx[0], sa[0], per_task);
                i += 1;
            }
        }
        Checked { worst, active }
    }

    /// The rate bounds of [`Controller::check_with`], each active one counted for the
    /// task that set it.
    #[inline]
    fn check_bounds(
        &self,
        qp: &Qp,
        x: &DVector<f64>,
        floor: f64,
        rate: f64,
        per_task: &mut [usize],
        acc: Checked,
    ) -> Checked {
        let Checked {
            mut worst,
            mut active,
        } = acc;
        for j in 0..x.len() {
            for (bound, sign, lower) in [(qp.lb[j], 1.0, true), (qp.ub[j], -1.0, false)] {
                if bound.is_finite() {
                    let v = sign * (bound - x[j]) / nonzero(bound.abs().max(x[j].abs()) + floor);
                    worst = worst.max(v);
                    let size = bound.abs().max(x[j].abs()).max(rate);
                    if (bound - x[j]).abs() <= ACTIVE_TOLERANCE * size {
                        active += 1;
                        // The bound is the tightest of the tasks' (assemble_shared): it
                        // is the first task's that set exactly this value.
                        let owner = self.rows.iter().position(|r| {
                            let b = if lower { r.lower[j] } else { r.upper[j] };
                            b.to_bits() == bound.to_bits()
                        });
                        if let Some(t) = owner {
                            per_task[t] += 1;
                        }
                    }
                }
            }
        }
        Checked { worst, active }
    }

    /// The second-order cones of [`Controller::check_with`].
    #[inline]
    fn check_cones(
        &self,
        qp: &Qp,
        x: &DVector<f64>,
        xact: f64,
        per_task: &mut [usize],
        acc: Checked,
    ) -> Checked {
        let Checked {
            mut worst,
            mut active,
        } = acc;
        let mut r0 = 0;
        for (c, &k) in qp.cone_dims.iter().enumerate() {
            let mut t = qp.d[r0];
            let mut vv = 0.0;
            let mut c0 = 0.0;
            for i in 0..k {
                let val: f64 =
                    qp.c.row(r0 + i)
                        .iter()
                        .zip(x.iter())
                        .map(|(a, b)| a * b)
                        .sum::<f64>()
                        + qp.d[r0 + i];
                if i == 0 {
                    t = val;
                    c0 = qp.c.row(r0).iter().map(|a| a.abs()).sum::<f64>();
                } else {
                    vv += val * val;
                }
            }
            let norm = vv.sqrt();
            let v = (norm - t) / nonzero(t.abs() + norm);
            worst = worst.max(v);
            if (norm - t).abs() <= ACTIVE_TOLERANCE * (t.abs() + norm + c0 * xact) {
                active += 1;
                per_task[self.cone_task[c]] += 1;
            }
            r0 += k;
        }
        Checked { worst, active }
    }
}

/// When a row counts as active at an answer x: its slack `|h − g·x|` is at most this
/// fraction of `|h| + ‖g‖₁·max(‖x‖∞, r)`, with r the rate the objective asks for
/// ([`requested_rate`]); a bound's `|b − xⱼ|` of `max(|b|, |xⱼ|, r)`; a cone's
/// `|‖v‖ − t|` of `|t| + ‖v‖ + ‖c₀‖₁·max(‖x‖∞, r)`. With r in the scale a row that holds the
/// answer at (rounding-sized) zero against a requested rate counts: a fixture that stops
/// an operator's push leaves ṡ ≈ 10⁻¹² with a slack of 10⁻¹⁹ (ε × the push), which
/// against `‖g‖₁‖x‖∞` alone read as 10⁻⁷ and was not counted (`active_rows` 0 while the
/// plane held the gripper on it).
pub const ACTIVE_TOLERANCE: f64 = 1e-9;

/// The row check's floor, relative to the rates the objective asks for
/// ([`requested_rate`]): a row `g·x ≥ h` is judged against `|h| + ‖g‖₁(‖x‖∞ + floor)`.
/// Any solver computes its answer with an absolute rounding error of order ε times the
/// rates it worked with (the objective's), even where the answer comes out at rounding
/// size: a robot pinned by its limits, whose answer is 10⁻¹⁶ m/s against rows whose
/// right-hand sides are 10⁻¹⁵ (tick 44194 of suture_slu, docs/dense-qp.md), reads a
/// "violation" of 6·10⁻⁴ of that rounding-sized scale for an error of 1.5·10⁻¹⁸ m/s. With
/// the check tolerance 10⁻⁶ the floor is 10⁻¹⁴ of `‖g‖₁ × requested rate` (≈ 45ε): the
/// rounding of the answer, not a looser tolerance; the dense solver's scan has the same
/// floor.
pub const ROUNDING_FLOOR: f64 = 1e-8;

/// The largest rate the objective asks for: `max |bᵢ| / ‖aᵢ‖₂` over the least-squares rows
/// and the held priority rows (`|h| / ‖g‖₂`), or `max |qⱼ| / Pⱼⱼ` without a
/// least-squares form. Cheap (one pass over the objective), solver-independent, and
/// defined for a rank-deficient objective.
fn requested_rate(qp: &Qp) -> f64 {
    // |b| / ‖a‖₂ of one row of `m`.
    fn implied(m: &DMatrix<f64>, i: usize, b: f64) -> f64 {
        let norm = m.row(i).norm();
        if norm > 0.0 && b.is_finite() {
            b.abs() / norm
        } else {
            0.0
        }
    }
    let mut rate = 0.0f64;
    match &qp.ls {
        Some((a, b)) => {
            for i in 0..a.nrows() {
                rate = rate.max(implied(a, i, b[i]));
            }
        }
        None => {
            for j in 0..qp.q.len() {
                let pjj = qp.p[(j, j)];
                if pjj > 0.0 && qp.q[j].is_finite() {
                    rate = rate.max(qp.q[j].abs() / pjj);
                }
            }
        }
    }
    let m = qp.g.nrows();
    for i in m.saturating_sub(2 * qp.held_pairs)..m {
        rate = rate.max(implied(&qp.g, i, qp.h[i]));
    }
    rate
}

/// Why the row check refused an answer (after the solver's name).
fn row_refusal(violation: f64, tol: f64) -> String {
    format!("answered, but a row is violated by {violation:e} (scaled), above the check tolerance {tol:e}")
}

/// A status of `Solved` with a finite answer.
fn solved_finite(status: &SolveStatus, x: &DVector<f64>) -> bool {
    *status == SolveStatus::Solved && x.iter().all(|v| v.is_finite())
}

/// A solve's status in the solver's own words.
fn status_words(info: &crate::qp::SolveInfo) -> String {
    match &info.status {
        SolveStatus::Solved => "non-finite answer".into(),
        s => format!("{} ({})", s.name(), info.detail),
    }
}

/// `P = AᵀA` and `q = −Aᵀb` from `qp`'s least-squares rows: bit for bit what
/// [`Qp::update_from_ls`] computes (every entry is nalgebra's dot product of two columns,
/// reproduced by [`nalgebra_dot`]), over contiguous column slices and for one triangle of
/// the symmetric P only: the products `a_ki a_kj` are the same numbers in either order, so
/// `P[(i, j)]` and `P[(j, i)]` are too.
fn normal_equations(qp: &mut Qp) {
    let Some((a, b)) = &qp.ls else { return };
    let (r, n) = a.shape();
    if r == 0 {
        qp.update_from_ls();
        return;
    }
    let cols = a.as_slice();
    let col = |i: usize| &cols[i * r..(i + 1) * r];
    for j in 0..n {
        for i in 0..=j {
            let v = nalgebra_dot(col(i), col(j));
            qp.p[(i, j)] = v;
            qp.p[(j, i)] = v;
        }
        qp.q[j] = -nalgebra_dot(col(j), b.as_slice());
    }
}

/// The dot product of two equally long slices in exactly the order of nalgebra's
/// `Matrix::dot` for dynamically sized column vectors (nalgebra 0.35, `dotx`): eight
/// running sums over blocks of eight, folded as (0+4), (1+5), (2+6), (3+7) into a total
/// that starts at +0.0, then the remainder added one by one.
fn nalgebra_dot(a: &[f64], b: &[f64]) -> f64 {
    let len = a.len().min(b.len());
    let (a, b) = (&a[..len], &b[..len]);
    let mut acc = [0.0f64; 8];
    let mut blocks_a = a.chunks_exact(8);
    let mut blocks_b = b.chunks_exact(8);
    for (x, y) in (&mut blocks_a).zip(&mut blocks_b) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    let mut res = 0.0;
    res += acc[0] + acc[4];
    res += acc[1] + acc[5];
    res += acc[2] + acc[6];
    res += acc[3] + acc[7];
    for (x, y) in blocks_a.remainder().iter().zip(blocks_b.remainder()) {
        res += x * y;
    }
    res
}

/// `(g·x, ‖g‖₁)` of rows `i0..i0 + B` of the column-major `g` (leading dimension `ldg`),
/// each summed over the columns in order from −0.0, as `Iterator::sum` does.
fn row_sums<const B: usize>(g: &[f64], ldg: usize, i0: usize, x: &[f64]) -> ([f64; B], [f64; B]) {
    let mut sx = [-0.0f64; B];
    let mut sa = [-0.0f64; B];
    for (col, &xc) in g.chunks_exact(ldg).zip(x) {
        let blk = &col[i0..i0 + B];
        for t in 0..B {
            sx[t] += blk[t] * xc;
            sa[t] += blk[t].abs();
        }
    }
    (sx, sa)
}

/// Copies the first `m` rows of `src` into rows `r0..r0 + m` of `dst` (same column count),
/// column by column over the contiguous column-major storage.
fn copy_rows(dst: &mut DMatrix<f64>, r0: usize, src: &DMatrix<f64>, m: usize) {
    let (lds, ldd) = (src.nrows(), dst.nrows());
    if m == 0 || lds == 0 {
        return;
    }
    let d = dst.as_mut_slice();
    for (c, col) in src.as_slice().chunks_exact(lds).enumerate() {
        d[c * ldd + r0..c * ldd + r0 + m].copy_from_slice(&col[..m]);
    }
}

fn nonzero(scale: f64) -> f64 {
    if scale > 0.0 {
        scale
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SplitMix64 in [-1, 1), with some exact zeros, negative zeros and wide exponents.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            match z % 16 {
                0 => 0.0,
                1 => -0.0,
                _ => {
                    let u = (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0;
                    u * 10f64.powi((z % 13) as i32 - 6)
                }
            }
        }
    }

    #[test]
    fn normal_equations_are_bit_identical_to_update_from_ls() {
        let mut rng = Rng(7);
        for r in 1..40 {
            for n in 1..14 {
                let mut qp = Qp::zeros(n, 0, r, vec![]);
                if let Some((a, b)) = &mut qp.ls {
                    a.iter_mut().for_each(|v| *v = rng.next());
                    b.iter_mut().for_each(|v| *v = rng.next());
                }
                let mut want = qp.clone();
                want.update_from_ls();
                normal_equations(&mut qp);
                for (x, y) in qp.p.iter().zip(want.p.iter()) {
                    assert_eq!(x.to_bits(), y.to_bits(), "P, r = {r}, n = {n}");
                }
                for (x, y) in qp.q.iter().zip(want.q.iter()) {
                    assert_eq!(x.to_bits(), y.to_bits(), "q, r = {r}, n = {n}");
                }
            }
        }
    }
}
