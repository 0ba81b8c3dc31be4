//! Random hierarchies through the controller, against an independent lexicographic
//! reference: the hierarchy family of the differential harness (issue 23), run by the test
//! `tests/tests/hierarchy.rs` and by the bench (`--hierarchies N` of
//! `tests/examples/differential.rs`).
//!
//! Each hierarchy has 2-4 levels of least-squares tasks on 2-4 unknowns (rank-deficient
//! objectives on purpose: rows repeated or scaled, columns left empty), inequality tasks
//! and rate bounds at any level (hard at every level, as in a scene), and, now and then,
//! constraints that contradict each other. The controller solves it twice: with the dense
//! solver (the levels below the first in the directions the levels above leave free) and
//! with clarabel (the levels above held as equalities).
//!
//! The reference solves each level again by another method: every set of at most n
//! constraints taken as equalities, with the levels above held at the reference's own
//! optimal task values, is solved by SVD (least-norm, so a rank-deficient objective is no
//! obstacle), and the first whose point is feasible and whose multipliers are
//! non-negative (a KKT certificate: the problem is convex, so that point is optimal) is
//! the level's optimum. A level's optimal task values `A_k x` are unique whatever the
//! rank, so those are compared, level by level, relative to their scale
//! (`max(1, ‖y‖∞)`); a hierarchy with no KKT point is infeasible and the controller must
//! say so.

use std::fmt::Write;

use fulcrum_clarabel::ClarabelSolver;
use fulcrum_core::dense::{DenseForm, DenseSolver};
use fulcrum_core::{
    Chain, Controller, ControllerConfig, Coord, Link, LowerLevelFailure, ModelError, Motion,
    RobotEval, RobotModel, SolveStatus, TaskModel, TaskRows, TaskShape, TaskSlot, TickData,
};
use nalgebra::{DMatrix, DVector, IsometryMatrix3};

/// Agreement asked of the dense solver on every level's optimal value `½‖A_k x − b_k‖²`,
/// relative to `max(1, value)`: the issue's target. Measured over 10,000 hierarchies: see
/// docs/dense-qp.md ("Priority levels"); the levels beyond it are counted and printed, and
/// held below [`BOUND`].
pub const AGREEMENT: f64 = 1e-9;

/// What the dense solver's optimal value of every level must meet everywhere the family
/// runs (tests/tests/hierarchy.rs asserts [`AGREEMENT`] besides; 10,000 hierarchies
/// measured 5.9·10⁻¹⁰ at worst).
pub const BOUND: f64 = 1e-8;

/// Agreement asked of the dense solver on every level's task values `A_k x`, relative to
/// `max(1, ‖y‖∞)`. The optimal value pins them only to its square root:
/// `f(y) − f(y*) ≥ ½‖y − y*‖²`, so a value equal to rounding (10⁻¹⁶) leaves them free to
/// 10⁻⁸.
pub const TASK_VALUES: f64 = 1e-6;

/// What clarabel's optimal values must meet, relative as [`BOUND`]: an interior-point
/// answer to its gap tolerance (10⁻⁸ relative), each level's inaccuracy held as an
/// equality by the levels below it.
pub const CLARABEL_BOUND: f64 = 1e-5;

/// What clarabel's task values must meet, relative as [`TASK_VALUES`] (the square root of
/// [`CLARABEL_BOUND`]'s order, as there).
pub const CLARABEL_TASK_VALUES: f64 = 1e-3;

struct Xorshift(u64);

impl Xorshift {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn uniform(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
    fn chance(&mut self, p: f64) -> bool {
        self.uniform() < p
    }
    /// A value in [-2, 2] on a grid of 1/8 (exact in binary: the reference and the
    /// controller see the same numbers).
    fn entry(&mut self) -> f64 {
        (self.below(33) as f64 - 16.0) / 8.0
    }
}

/// A robot of `n` free joints with no geometry: the tasks write their rows directly.
struct Joints(Vec<Coord>);

impl RobotModel for Joints {
    fn joints(&self) -> &[Coord] {
        &self.0
    }
    fn actuators(&self) -> &[Coord] {
        &[]
    }
    fn evaluate(&mut self, _q: &[f64], _out: &mut RobotEval) -> Result<(), ModelError> {
        Ok(())
    }
}

/// A task whose rows are fixed: objective `A x ≈ b`, inequalities `G x ≥ h`, bounds.
#[derive(Clone, Debug)]
struct Fixed {
    shape: TaskShape,
    a: DMatrix<f64>,
    b: Vec<f64>,
    g: DMatrix<f64>,
    h: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl TaskModel for Fixed {
    fn shape(&self) -> &TaskShape {
        &self.shape
    }
    fn start(&mut self, _tick: &TickData) -> Result<(), ModelError> {
        Ok(())
    }
    fn update(&mut self, _tick: &TickData, rows: &mut TaskRows) -> Result<(), ModelError> {
        rows.a.copy_from(&self.a);
        rows.b.copy_from_slice(&self.b);
        rows.g.copy_from(&self.g);
        rows.h.copy_from_slice(&self.h);
        rows.lower.copy_from_slice(&self.lower);
        rows.upper.copy_from_slice(&self.upper);
        Ok(())
    }
}

/// One random hierarchy: per level its objective tasks, and the constraint tasks.
struct Hierarchy {
    n: usize,
    /// (level, task) of every task, objective and constraint alike.
    tasks: Vec<(usize, Fixed)>,
    levels: usize,
}

fn objective(rng: &mut Xorshift, n: usize) -> Fixed {
    let r = 1 + rng.below(n + 1);
    let mut a = DMatrix::from_fn(r, n, |_, _| rng.entry());
    // Rank deficiency on purpose: a row repeated (scaled), a column left empty.
    if r > 1 && rng.chance(0.3) {
        let s = [2.0, -0.5, 1.0][rng.below(3)];
        let src = a.row(0).into_owned() * s;
        a.set_row(r - 1, &src);
    }
    if rng.chance(0.2) {
        a.column_mut(rng.below(n)).fill(0.0);
    }
    let b = (0..r).map(|_| rng.entry()).collect();
    Fixed {
        shape: TaskShape::objectives(r),
        a,
        b,
        g: DMatrix::zeros(0, n),
        h: Vec::new(),
        lower: vec![f64::NEG_INFINITY; n],
        upper: vec![f64::INFINITY; n],
    }
}

/// Rows `G x ≥ h` through (or short of) a random point, contradictory now and then, and
/// bounds around that point (a joint pinned now and then).
fn constraints(rng: &mut Xorshift, x0: &[f64]) -> Fixed {
    let n = x0.len();
    let m = rng.below(4);
    let mut g = DMatrix::from_fn(m, n, |_, _| rng.entry());
    let mut h: Vec<f64> = (0..m)
        .map(|i| {
            let gx: f64 = (0..n).map(|j| g[(i, j)] * x0[j]).sum();
            gx - if rng.chance(0.5) { 0.0 } else { rng.uniform() }
        })
        .collect();
    if m >= 2 && rng.chance(0.1) {
        // Row 1 = −row 0, past it: g·x ≥ h₀ and g·x ≤ h₀ − ½.
        let neg = -g.row(0).into_owned();
        g.set_row(1, &neg);
        h[1] = -h[0] + 0.5;
    }
    let (mut lower, mut upper) = (vec![f64::NEG_INFINITY; n], vec![f64::INFINITY; n]);
    let bounds = rng.chance(0.5);
    if bounds {
        for j in 0..n {
            if rng.chance(0.1) {
                (lower[j], upper[j]) = (x0[j], x0[j]);
            } else if rng.chance(0.7) {
                lower[j] = x0[j] - rng.below(9) as f64 / 8.0;
                upper[j] = x0[j] + rng.below(9) as f64 / 8.0;
            }
        }
    }
    Fixed {
        shape: TaskShape {
            inequality_rows: m,
            bounds,
            ..TaskShape::default()
        },
        a: DMatrix::zeros(0, n),
        b: Vec::new(),
        g,
        h,
        lower,
        upper,
    }
}

fn hierarchy(rng: &mut Xorshift) -> Hierarchy {
    let n = 2 + rng.below(3);
    let levels = 2 + rng.below(3);
    let mut tasks = Vec::new();
    for k in 0..levels {
        for _ in 0..1 + rng.below(2) {
            tasks.push((k, objective(rng, n)));
        }
    }
    // One point meets every constraint task, unless one contradicts itself.
    let x0: Vec<f64> = (0..n).map(|_| rng.entry()).collect();
    for _ in 0..1 + rng.below(2) {
        let level = rng.below(levels);
        tasks.push((level, constraints(rng, &x0)));
    }
    Hierarchy { n, tasks, levels }
}

/// The level-`k` objective rows (`A`, `b`) as the controller weighs them (weights 1).
fn level_rows(hy: &Hierarchy, k: usize) -> (DMatrix<f64>, DVector<f64>) {
    let n = hy.n;
    let parts: Vec<&Fixed> = hy
        .tasks
        .iter()
        .filter(|(l, t)| *l == k && t.shape.objective_rows > 0)
        .map(|(_, t)| t)
        .collect();
    let r: usize = parts.iter().map(|t| t.b.len()).sum();
    let mut a = DMatrix::zeros(r, n);
    let mut b = DVector::zeros(r);
    let mut i = 0;
    for t in parts {
        for (ti, bi) in t.b.iter().enumerate() {
            a.set_row(i, &t.a.row(ti));
            b[i] = *bi;
            i += 1;
        }
    }
    (a, b)
}

/// Every hard constraint as rows `C x ≥ d` (bounds two rows each where finite).
fn hard_rows(hy: &Hierarchy) -> (DMatrix<f64>, DVector<f64>) {
    let n = hy.n;
    let mut rows: Vec<(Vec<f64>, f64)> = Vec::new();
    for (_, t) in &hy.tasks {
        for i in 0..t.h.len() {
            rows.push(((0..n).map(|j| t.g[(i, j)]).collect(), t.h[i]));
        }
        for j in 0..n {
            let mut e = vec![0.0; n];
            if t.lower[j].is_finite() {
                e[j] = 1.0;
                rows.push((e.clone(), t.lower[j]));
            }
            if t.upper[j].is_finite() {
                e[j] = -1.0;
                rows.push((e, -t.upper[j]));
            }
        }
    }
    let c = DMatrix::from_fn(rows.len(), n, |i, j| rows[i].0[j]);
    let d = DVector::from_iterator(rows.len(), rows.iter().map(|r| r.1));
    (c, d)
}

/// Least-norm solution of `M x = v` and the basis of M's null space, by SVD; `None`
/// when the system is inconsistent beyond rounding.
fn least_norm(
    m: &DMatrix<f64>,
    v: &DVector<f64>,
    n: usize,
) -> Option<(DVector<f64>, DMatrix<f64>)> {
    if m.nrows() == 0 {
        return Some((DVector::zeros(n), DMatrix::identity(n, n)));
    }
    let svd = crate::settled_svd(m);
    let smax = svd.singular_values.max();
    let tol = 1e-11 * smax.max(1e-300) * n as f64;
    let x = svd.solve(v, tol);
    let resid = (m * &x - v).amax();
    let scale = v.amax().max(1.0) + m.abs().max() * x.amax();
    if resid > 1e-10 * scale {
        return None;
    }
    // Null space: the right singular vectors of (numerically) zero singular values, and
    // every direction beyond the rows when M has fewer rows than n.
    let full = crate::settled_svd(&m.clone().resize(n.max(m.nrows()), n, 0.0));
    let vt = full.v_t;
    let basis: Vec<DVector<f64>> = (0..n)
        .filter(|&i| full.singular_values[i] <= tol)
        .map(|i| vt.row(i).transpose())
        .collect();
    let z = if basis.is_empty() {
        DMatrix::zeros(n, 0)
    } else {
        DMatrix::from_columns(&basis)
    };
    Some((x, z))
}

/// One level as the reference solves it: min ½‖A x − b‖² s.t. E x = f (the levels above
/// held), C x ≥ d (every hard row).
struct Level<'a> {
    a: &'a DMatrix<f64>,
    b: &'a DVector<f64>,
    e: &'a DMatrix<f64>,
    f: &'a DVector<f64>,
    c: &'a DMatrix<f64>,
    d: &'a DVector<f64>,
}

/// The reference's optimum of one level by active-set enumeration with a KKT certificate.
/// `None`: no KKT point (infeasible).
fn reference_level(level: &Level) -> Option<DVector<f64>> {
    let n = level.a.ncols();
    let m = level.c.nrows();
    for size in 0..=n.min(m) {
        let mut subset: Vec<usize> = (0..size).collect();
        loop {
            if let Some(x) = try_active(level, &subset) {
                return Some(x);
            }
            if !next_subset(&mut subset, m) {
                break;
            }
        }
    }
    None
}

fn next_subset(s: &mut [usize], m: usize) -> bool {
    let k = s.len();
    for i in (0..k).rev() {
        if s[i] < m - k + i {
            s[i] += 1;
            for j in i + 1..k {
                s[j] = s[j - 1] + 1;
            }
            return true;
        }
    }
    false
}

/// The optimum with the rows of `active` as equalities, if it is feasible and its
/// multipliers certify it.
fn try_active(level: &Level, active: &[usize]) -> Option<DVector<f64>> {
    let Level { a, b, e, f, c, d } = *level;
    let n = a.ncols();
    let k = e.nrows() + active.len();
    let mut eq = DMatrix::zeros(k, n);
    let mut rhs = DVector::zeros(k);
    for i in 0..e.nrows() {
        eq.set_row(i, &e.row(i));
        rhs[i] = f[i];
    }
    for (t, &i) in active.iter().enumerate() {
        eq.set_row(e.nrows() + t, &c.row(i));
        rhs[e.nrows() + t] = d[i];
    }
    let (x0, z) = least_norm(&eq, &rhs, n)?;
    let x = if z.ncols() == 0 {
        x0
    } else {
        let az = a * &z;
        let r = b - a * &x0;
        let w = crate::settled_svd(&az).solve(&r, 1e-11);
        x0 + &z * w
    };
    // Feasible, every row.
    let xs = x.amax().max(1.0);
    for i in 0..c.nrows() {
        let slack = (c.row(i) * &x)[0] - d[i];
        if slack < -1e-10 * (d[i].abs() + c.row(i).abs().sum() * xs) {
            return None;
        }
    }
    // Stationarity: Aᵀ(Ax − b) = Eᵀμ + C_Sᵀλ with λ ≥ 0.
    let grad = a.transpose() * (a * &x - b);
    let mult = if k == 0 {
        DVector::zeros(0)
    } else {
        least_norm(&eq.transpose(), &grad, k).map(|(u, _)| u)?
    };
    let resid = (eq.transpose() * &mult - &grad).amax();
    let gscale = a.abs().max().powi(2) * (xs + b.amax()) * n as f64 + 1.0;
    if resid > 1e-9 * gscale {
        return None;
    }
    let lam_scale = mult.amax().max(1.0);
    if (e.nrows()..k).any(|t| mult[t] < -1e-9 * lam_scale) {
        return None;
    }
    Some(x)
}

/// The reference's lexicographic optimum: every level's task values, or `None` when the
/// constraints admit no point.
fn reference(hy: &Hierarchy) -> Option<Vec<DVector<f64>>> {
    let (c, d) = hard_rows(hy);
    let n = hy.n;
    // Every objective row of the levels solved, and the equalities that hold them: an
    // orthonormal basis of their span (SVD) at the reference's own answer, so that the
    // held system is consistent by construction.
    let mut stacked = DMatrix::zeros(0, n);
    let mut e = DMatrix::zeros(0, n);
    let mut f = DVector::zeros(0);
    let mut values = Vec::new();
    for k in 0..hy.levels {
        let (a, b) = level_rows(hy, k);
        let level = Level {
            a: &a,
            b: &b,
            e: &e,
            f: &f,
            c: &c,
            d: &d,
        };
        let x = reference_level(&level)?;
        values.push(&a * &x);
        let r0 = stacked.nrows();
        stacked = stacked.resize_vertically(r0 + a.nrows(), 0.0);
        for i in 0..a.nrows() {
            stacked.set_row(r0 + i, &a.row(i));
        }
        let svd = crate::settled_svd(&stacked.clone().resize(stacked.nrows().max(n), n, 0.0));
        let vt = svd.v_t;
        let smax = svd.singular_values.max();
        let keep: Vec<usize> = (0..n)
            .filter(|&i| svd.singular_values[i] > 1e-10 * smax)
            .collect();
        e = DMatrix::from_fn(keep.len(), n, |i, j| vt[(keep[i], j)]);
        f = &e * &x;
    }
    Some(values)
}

/// The solver a controller runs the hierarchy with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Which {
    /// The dense active-set solver, held levels eliminated.
    Dense,
    /// clarabel, held levels as equalities.
    Clarabel,
}

fn controller(hy: &Hierarchy, solver: Which, lower: LowerLevelFailure) -> Controller {
    let joints = (0..hy.n)
        .map(|j| Coord::new(format!("j{j}"), Motion::Linear))
        .collect();
    let chain = Chain::new(vec![Link {
        name: "r".into(),
        model: Box::new(Joints(joints)),
        mount: IsometryMatrix3::identity(),
        on: None,
    }])
    .expect("chain");
    let slots = hy
        .tasks
        .iter()
        .enumerate()
        .map(|(i, (level, t))| TaskSlot {
            name: format!("t{i}"),
            level: *level,
            weight: 1.0,
            model: Box::new(t.clone()),
        })
        .collect();
    Controller::new(
        chain,
        slots,
        ControllerConfig {
            lower_level_failure: lower,
            ..ControllerConfig::default()
        },
        |qp| match solver {
            Which::Dense => Box::new(DenseSolver::new(qp, DenseForm::Hessian)),
            Which::Clarabel => Box::new(ClarabelSolver::new()),
        },
    )
    .expect("controller")
}

/// One solver's agreement with the reference over the hierarchies run.
#[derive(Default, Debug, Clone)]
pub struct Comparison {
    /// Levels compared (of feasible hierarchies the solver solved).
    pub levels: usize,
    /// Worst optimal value, relative to `max(1, value)`.
    pub worst_value: f64,
    /// Worst task values, relative to `max(1, ‖y‖∞)`.
    pub worst_task_values: f64,
    /// (seed, level, relative difference of the optimal value) beyond [`AGREEMENT`].
    pub beyond_target: Vec<(u64, usize, f64)>,
    /// Every disagreement beyond the solver's bounds, and every feasibility verdict that
    /// differs from the reference's.
    pub disagreements: Vec<String>,
    /// Hierarchies the reference solved and the solver did not (failed or infeasible).
    pub unsolved: usize,
    /// Hierarchies the reference finds infeasible and the solver solved.
    pub solved_infeasible: usize,
    /// Hierarchies solved by both whose levels differ beyond the solver's bounds.
    pub off: usize,
    /// Hierarchies solved with the answer of the level above one that failed
    /// (`LowerLevelFailure::KeepAbove`, the default): only the levels above the failed one
    /// are compared.
    pub lower_level_failures: usize,
    /// Hierarchies the reference solved and the solver did not with
    /// `LowerLevelFailure::Hold`: every lower-level failure, and every failure of level 0.
    pub unsolved_holding: usize,
}

/// What the hierarchies run gave.
#[derive(Default, Debug, Clone)]
pub struct Tally {
    /// Hierarchies run.
    pub hierarchies: usize,
    /// Of those, the ones the reference finds infeasible.
    pub infeasible: usize,
    /// Levels (of feasible hierarchies) whose objective rows have rank below n.
    pub rank_deficient_levels: usize,
    /// The dense solver's agreement.
    pub dense: Comparison,
    /// clarabel's.
    pub clarabel: Comparison,
}

/// Runs hierarchy `seed` through both solvers and the reference, and counts it.
pub fn run_one(seed: u64, tally: &mut Tally) {
    let mut rng = Xorshift(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
    let hy = hierarchy(&mut rng);
    tally.hierarchies += 1;
    let reference = reference(&hy);
    match &reference {
        None => tally.infeasible += 1,
        Some(_) => {
            tally.rank_deficient_levels += (0..hy.levels)
                .filter(|&k| {
                    let (a, _) = level_rows(&hy, k);
                    crate::settled_svd(&a).rank(1e-12 * a.abs().max().max(1e-300)) < hy.n
                })
                .count();
        }
    }
    for which in [Which::Dense, Which::Clarabel] {
        let Solved {
            sdot,
            status,
            detail,
            lower,
        } = solve(&hy, which, LowerLevelFailure::KeepAbove);
        if std::env::var("FULCRUM_HIERARCHY_SEED").ok() == Some(seed.to_string()) {
            println!("--- {which:?}: {status:?} {detail} (lower level failed: {lower:?})");
            print_hierarchy(&hy, &sdot, &reference);
            print_level_qps(&hy, which);
        }
        let (cmp, bounds) = match which {
            Which::Dense => (&mut tally.dense, (BOUND, TASK_VALUES)),
            Which::Clarabel => (&mut tally.clarabel, (CLARABEL_BOUND, CLARABEL_TASK_VALUES)),
        };
        let solved = status == SolveStatus::Solved;
        match &reference {
            None if solved => {
                cmp.solved_infeasible += 1;
                cmp.disagreements.push(format!(
                    "seed {seed}: the reference finds no point, the controller solved"
                ));
            }
            None => {}
            Some(_) if !solved => {
                cmp.unsolved += 1;
                cmp.disagreements.push(format!(
                    "seed {seed}: the controller says {status:?} ({detail}), the reference solved"
                ));
            }
            Some(values) => {
                let before = cmp.disagreements.len();
                // The levels the answer is for: those above a level that failed.
                let upto = lower.map_or(values.len(), |k| k);
                cmp.lower_level_failures += usize::from(lower.is_some());
                compare(seed, &hy, &values[..upto], &sdot, bounds, cmp);
                cmp.off += usize::from(cmp.disagreements.len() > before);
                let holding = solve(&hy, which, LowerLevelFailure::Hold);
                cmp.unsolved_holding += usize::from(holding.status != SolveStatus::Solved);
            }
        }
    }
}

/// A controller's answer to one hierarchy.
struct Solved {
    sdot: DVector<f64>,
    status: SolveStatus,
    detail: String,
    /// The level that failed below the answer's (`LowerLevelFailure::KeepAbove`).
    lower: Option<usize>,
}

/// The hierarchy through the controller with `which`, a failure below level 0 handled as
/// `lower` says.
fn solve(hy: &Hierarchy, which: Which, lower: LowerLevelFailure) -> Solved {
    let mut ctl = controller(hy, which, lower);
    let q = vec![0.0; hy.n];
    ctl.start(&q).expect("start");
    let mut sdot = DVector::zeros(hy.n);
    let out = ctl.tick(&q, 0.0, 0, &mut sdot).expect("tick");
    if let Some((k, _)) = &out.lower_level_failure {
        // The failed level's QP is the last one kept (for dumps and replay); the answer
        // is the level above's.
        assert_eq!(
            (ctl.level_qps().len(), ctl.levels_solved()),
            (k + 1, *k),
            "level {k} failed: the QPs kept and the levels solved"
        );
    }
    Solved {
        sdot,
        status: out.status,
        detail: out.detail,
        lower: out.lower_level_failure.map(|(k, _)| k),
    }
}

/// Level by level, first decided: the optimal value (the lexicographic order), then the
/// task values, against the reference's `values` within `(value, task values)` bounds.
fn compare(
    seed: u64,
    hy: &Hierarchy,
    values: &[DVector<f64>],
    sdot: &DVector<f64>,
    (value_bound, task_bound): (f64, f64),
    cmp: &mut Comparison,
) {
    for (k, y_ref) in values.iter().enumerate() {
        let (a, b) = level_rows(hy, k);
        let y = &a * sdot;
        let f = 0.5 * (&y - &b).norm_squared();
        let f_ref = 0.5 * (y_ref - &b).norm_squared();
        let value_diff = (f - f_ref).abs() / f_ref.max(1.0);
        let diff = (&y - y_ref).amax() / y_ref.amax().max(1.0);
        cmp.levels += 1;
        cmp.worst_value = cmp.worst_value.max(value_diff);
        cmp.worst_task_values = cmp.worst_task_values.max(diff);
        if value_diff > AGREEMENT {
            cmp.beyond_target.push((seed, k, value_diff));
        }
        if value_diff > value_bound || diff > task_bound {
            cmp.disagreements.push(format!(
                "seed {seed}: level {k} of {}: optimal value {f:e} against {f_ref:e} \
                 ({value_diff:.2e} of scale), task values differ by {diff:.2e} of scale",
                hy.levels
            ));
        }
    }
}

/// The hierarchy, the dense answer and the reference in full (`FULCRUM_HIERARCHY_SEED`).
fn print_hierarchy(hy: &Hierarchy, sdot: &DVector<f64>, reference: &Option<Vec<DVector<f64>>>) {
    for (l, t) in &hy.tasks {
        println!(
            "level {l}: A {} b {:?} G {} h {:?} lower {:?} upper {:?}",
            t.a, t.b, t.g, t.h, t.lower, t.upper
        );
    }
    println!("sdot {sdot}\nreference {reference:?}");
    let (c, d) = hard_rows(hy);
    println!("controller: least slack {:e}", (&c * sdot - &d).min());
    if let Some(vals) = reference {
        for (k, v) in vals.iter().enumerate() {
            let (a, b) = level_rows(hy, k);
            let fc = 0.5 * (&a * sdot - &b).norm_squared();
            let fr = 0.5 * (v - &b).norm_squared();
            println!("level {k}: objective controller {fc:.17e} reference {fr:.17e}");
        }
    }
}

/// Each level's QP as the controller with `which` assembled it, solved again by a fresh
/// dense solver and a fresh clarabel, each answer certified: which solver errs on which
/// level (`FULCRUM_HIERARCHY_SEED`).
fn print_level_qps(hy: &Hierarchy, which: Which) {
    use fulcrum_core::Solver;
    let mut ctl = controller(hy, which, LowerLevelFailure::KeepAbove);
    let q = vec![0.0; hy.n];
    ctl.start(&q).expect("start");
    let mut sdot = DVector::zeros(hy.n);
    let _ = ctl.tick(&q, 0.0, 0, &mut sdot);
    let tol = crate::kkt::Tolerances::default();
    for (k, qp) in ctl.level_qps().into_iter().enumerate() {
        for (name, mut solver) in [
            (
                "dense",
                Box::new(DenseSolver::new(qp, DenseForm::Hessian)) as Box<dyn Solver>,
            ),
            ("clarabel", Box::new(ClarabelSolver::new())),
        ] {
            let mut x = DVector::zeros(hy.n);
            let info = solver.solve(qp, &mut x);
            let c = crate::kkt::certify(qp, &x, &tol);
            println!(
                "  level {k} ({} held pairs) {name}: {:?} {} x {:?}: primal {:.2e} stationarity {:.2e} objective {:.12e}",
                qp.held_pairs,
                info.status,
                info.detail,
                x.as_slice(),
                c.primal,
                c.stationarity,
                c.objective
            );
        }
    }
}

/// Runs hierarchies `seeds`.
pub fn run(seeds: std::ops::RangeInclusive<u64>) -> Tally {
    let mut tally = Tally::default();
    for seed in seeds {
        run_one(seed, &mut tally);
    }
    tally
}

impl Tally {
    /// The summary: counts, each solver's worst figures and disagreements, the dense
    /// solver's levels beyond the target with their seeds.
    pub fn report(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{} hierarchies ({} infeasible), {} rank-deficient levels",
            self.hierarchies, self.infeasible, self.rank_deficient_levels
        );
        for (name, c, bounds) in [
            ("dense", &self.dense, (BOUND, TASK_VALUES)),
            (
                "clarabel",
                &self.clarabel,
                (CLARABEL_BOUND, CLARABEL_TASK_VALUES),
            ),
        ] {
            let _ = writeln!(
                s,
                "  {name}: {} levels compared, worst optimal value {:.2e} of scale, worst task \
                 values {:.2e} of scale, {} levels beyond {AGREEMENT:e}; {} hierarchies the \
                 reference solved left unsolved, {} infeasible ones solved, {} solved beyond \
                 {:e} / {:e}; {} solved past a failed lower level (unsolved holding: {})",
                c.levels,
                c.worst_value,
                c.worst_task_values,
                c.beyond_target.len(),
                c.unsolved,
                c.solved_infeasible,
                c.off,
                bounds.0,
                bounds.1,
                c.lower_level_failures,
                c.unsolved_holding
            );
            for d in c.disagreements.iter().take(10) {
                let _ = writeln!(s, "    {d}");
            }
        }
        let mut beyond = self.dense.beyond_target.clone();
        beyond.sort_by(|a, b| b.2.total_cmp(&a.2));
        for (seed, level, diff) in beyond.iter().take(10) {
            let _ = writeln!(
                s,
                "  dense beyond {AGREEMENT:e}: seed {seed} level {level}: {diff:.2e} \
                 (FULCRUM_HIERARCHY_SEED={seed} prints it)"
            );
        }
        s
    }
}
