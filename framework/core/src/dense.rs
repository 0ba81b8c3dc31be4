//! Our dense active-set solver (`fulcrum-dense-qp`) behind the [`Solver`] trait: linear rows
//! and bounds only (no cones), warm-started from the previous tick's working set, and
//! allocation-free after the first solve.
//!
//! The unknowns are scaled so that every column of the objective has unit norm
//! (`x = D y`, `D_j = 1/√P_jj`), which changes nothing of the argmin but makes the solver's
//! absolute tolerances (primal 1e-9) mean the same thing whatever the units of the joints:
//! in SI a prismatic column is 10³ times a revolute one.
//!
//! A level below the first holds the levels above exactly: its held rows
//! ([`Qp::held_pairs`]) are eliminated ([`crate::held`]) and the level is solved in the
//! directions they leave free; a singular level is regularized in least-squares form and
//! moved by proximal steps to an exact optimum; a level whose answer is unique says so
//! ([`Solver::answer_is_unique`]). docs/dense-qp.md, "Priority levels", has the why and
//! the figures.

use fulcrum_dense_qp::{DenseQp, Problem, QpError};
use nalgebra::{DMatrix, DVector};

use crate::held::{dot, fixed_by_bounds, HeldSpace, DEPENDENT};
use crate::polish::{Polish, Polished};
use crate::qp::{Qp, SolveInfo, SolveStatus, Solver};

/// Which form of the objective the dense solver factors.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DenseForm {
    /// Cholesky of P (fastest; P = fl(AᵀA) as the controller formed it).
    Hessian,
    /// Householder QR of the least-squares rows (cond(A) instead of cond(A)²).
    LeastSquares,
}

/// The dense solver and its row-major, column-scaled buffers.
pub struct DenseSolver {
    solver: DenseQp,
    form: DenseForm,
    n: usize,
    p: Vec<f64>,
    q: Vec<f64>,
    a: Vec<f64>,
    b: Vec<f64>,
    g: Vec<f64>,
    h: Vec<f64>,
    lb: Vec<f64>,
    ub: Vec<f64>,
    d: Vec<f64>,
    y: Vec<f64>,
    /// The linear term before a shift (the proximal steps'), and the
    /// last answer (of the full problem, or of the reduced one in its first `free`
    /// entries).
    q0: Vec<f64>,
    prev: Vec<f64>,
    /// A regularized level's stacked least-squares rows `[A; √λ I]` and right-hand side.
    reg_a: Vec<f64>,
    reg_b: Vec<f64>,
    /// A level below the first: its held rows and its problem in the free directions.
    held: Option<Held>,
    /// The exact optimum of a regularized level on its working set.
    polish: Polish,
    /// The last solve's answer is the level's only optimum (see [`Solver::answer_is_unique`]).
    unique: bool,
    /// Levels below hold this level's optimum ([`Solver::set_held_below`]): solved without
    /// held rows and ill-conditioned, it is refined ([`REFINE_PIVOT`]).
    held_below: bool,
    /// The last solve was refined ([`DenseSolver::refine_objective`]); its detail says so.
    refined: bool,
    /// The refinement's buffers: the least-squares residual (r), the gradient, then the
    /// refined point (n).
    ls_res: Vec<f64>,
    delta: Vec<f64>,
    /// The refinement's step in the free directions of held rows (at most n).
    step: Vec<f64>,
}

/// What a level with held rows ([`Qp::held_pairs`]) needs besides the full problem: the
/// held rows and their centres (scaled), the affine set they leave, and the problem in its
/// free directions `z` (`y = y_p + Z z`), whose general rows are the level's own rows
/// followed by its bounds (two rows per unknown, `h = −∞` where a bound is absent).
struct Held {
    e: Vec<f64>,
    f: Vec<f64>,
    space: HeldSpace,
    p: Vec<f64>,
    q: Vec<f64>,
    a: Vec<f64>,
    b: Vec<f64>,
    g: Vec<f64>,
    h: Vec<f64>,
    /// Scratch: P·Z (n × free), and P·y_p + q.
    pz: Vec<f64>,
    pyq: Vec<f64>,
    /// The level above's answer (scaled), and in the free directions.
    above: Vec<f64>,
    start: Vec<f64>,
    /// The answer in the free directions (the proximal steps keep the last one and the
    /// linear term before the shift in the solver's `prev` and `q0`).
    z: Vec<f64>,
}

impl Held {
    fn new(n: usize, m: usize, r: usize, pairs: usize) -> Self {
        let rows = m - 2 * pairs + 2 * n;
        // Room for a unit row per joint besides the held pairs: a joint whose bounds
        // meet is held too (see `DenseSolver::solve_held`).
        Held {
            e: vec![0.0; (pairs + n) * n],
            f: vec![0.0; pairs + n],
            space: HeldSpace::new(n, pairs + n),
            p: vec![0.0; n * n],
            q: vec![0.0; n],
            a: vec![0.0; r * n],
            b: vec![0.0; r],
            g: vec![0.0; rows * n],
            h: vec![0.0; rows],
            pz: vec![0.0; n.max(r) * n],
            pyq: vec![0.0; n.max(r)],
            above: vec![0.0; n],
            start: vec![0.0; n],
            z: vec![0.0; n],
        }
    }
}

/// The reduced problem over `Held`'s slices: `free` unknowns, `mr` general rows (the
/// level's own, then its bounds as rows). A function of the slices, not a method, so that
/// the caller can still write the answer into `Held::z`.
fn reduced_problem<'a>(
    (free, mr): (usize, usize),
    p: &'a [f64],
    q: &'a [f64],
    g: &'a [f64],
    h: &'a [f64],
) -> Problem<'a> {
    Problem::new(
        free,
        mr,
        &p[..free * free],
        &q[..free],
        &g[..mr * free],
        &h[..mr],
    )
}

impl DenseSolver {
    /// A solver sized for problems shaped like `qp`.
    pub fn new(qp: &Qp, form: DenseForm) -> Self {
        let (n, m) = (qp.n(), qp.m());
        let r = qp.ls.as_ref().map_or(0, |(a, _)| a.nrows());
        let pairs = qp.held_pairs.min(m / 2);
        // A level with held rows solves in its free directions, its bounds as rows.
        let m_cap = if pairs > 0 {
            m.max(m - 2 * pairs + 2 * n)
        } else {
            m
        };
        DenseSolver {
            solver: DenseQp::new(n.max(1), m_cap, r + n),
            held: (pairs > 0).then(|| Held::new(n, m, r, pairs)),
            polish: Polish::new(n, r),
            unique: false,
            held_below: false,
            refined: false,
            ls_res: vec![0.0; r],
            delta: vec![0.0; n],
            step: vec![0.0; n],
            form,
            n,
            p: vec![0.0; n * n],
            q: vec![0.0; n],
            a: vec![0.0; r * n],
            b: vec![0.0; r],
            g: vec![0.0; m * n],
            h: vec![0.0; m],
            lb: vec![0.0; n],
            ub: vec![0.0; n],
            d: vec![1.0; n],
            y: vec![0.0; n],
            q0: vec![0.0; n],
            prev: vec![0.0; n],
            reg_a: vec![0.0; (r + n) * n],
            reg_b: vec![0.0; r + n],
        }
    }

    fn fill(&mut self, qp: &Qp) {
        let n = self.n;
        for j in 0..n {
            let pjj = qp.p[(j, j)];
            self.d[j] = if pjj > 0.0 && pjj.is_finite() {
                1.0 / pjj.sqrt()
            } else {
                1.0
            };
        }
        // The sources are column-major, the solver takes row-major: over plain slices
        // (element access through nalgebra's checked indexing cost three times the solve
        // itself on the SLU corpus; see docs/benchmarks.md).
        let d = &self.d;
        for (j, col) in qp.p.as_slice().chunks_exact(n.max(1)).enumerate() {
            for i in 0..n {
                self.p[i * n + j] = d[i] * col[i] * d[j];
            }
        }
        for i in 0..n {
            self.q[i] = d[i] * qp.q[i];
        }
        self.scale_bounds(qp);
        let m = qp.m();
        scale_transpose(&mut self.g, qp.g.as_slice(), &self.d, m, n);
        self.h.copy_from_slice(qp.h.as_slice());
        // The least-squares rows only when the solver factors them.
        if self.form == DenseForm::LeastSquares {
            if let Some((a, b)) = &qp.ls {
                scale_transpose(&mut self.a, a.as_slice(), &self.d, a.nrows(), n);
                self.b.copy_from_slice(b.as_slice());
            }
        }
    }

    /// The bounds in the scaled unknowns y = D⁻¹x.
    fn scale_bounds(&mut self, qp: &Qp) {
        for i in 0..self.n {
            self.lb[i] = qp.lb[i] / self.d[i];
            self.ub[i] = qp.ub[i] / self.d[i];
        }
    }
}

/// `dst` (row-major m × n) ← `src` (column-major m × n) with column j times `d[j]`, row by
/// row. For n ≤ 12 the row length is a constant, so that each row compiles to
/// straight-line code without index checks; the products are the same either way.
fn scale_transpose(dst: &mut [f64], src: &[f64], d: &[f64], m: usize, n: usize) {
    macro_rules! fixed {
        ($($k:literal)*) => {
            match n {
                $($k => return scale_transpose_n::<$k>(dst, src, d, m),)*
                _ => {}
            }
        };
    }
    fixed!(1 2 3 4 5 6 7 8 9 10 11 12);
    if n == 0 {
        return;
    }
    let src = &src[..n * m];
    for (i, row) in dst[..n * m].chunks_exact_mut(n).enumerate() {
        for j in 0..n {
            row[j] = src[j * m + i] * d[j];
        }
    }
}

fn scale_transpose_n<const N: usize>(dst: &mut [f64], src: &[f64], d: &[f64], m: usize) {
    // Row by row: N sequential read streams and one sequential write stream, which stays
    // in cache for any m (column by column, a large G's row-major copy is swept N times).
    let d: &[f64; N] = d[..N].try_into().expect("N scales");
    let src = &src[..N * m];
    for (i, row) in dst[..N * m].chunks_exact_mut(N).enumerate() {
        for j in 0..N {
            row[j] = src[j * m + i] * d[j];
        }
    }
}

impl Solver for DenseSolver {
    fn name(&self) -> &'static str {
        "dense"
    }

    fn supports_cones(&self) -> bool {
        false
    }

    fn set_iteration_limit(&mut self, iterations: usize) {
        self.solver.settings_mut().max_iterations = iterations;
    }

    fn solve(&mut self, qp: &Qp, x: &mut DVector<f64>) -> SolveInfo {
        let failed = |msg: String| SolveInfo {
            status: SolveStatus::Failed(msg.clone()),
            iterations: 0,
            detail: msg.into(),
        };
        if qp.has_cones() {
            return failed("the dense solver takes no second-order cones: use clarabel".into());
        }
        if qp.n() != self.n || qp.m() * self.n != self.g.len() || x.len() != self.n {
            return failed(format!(
                "problem shape {}×{} differs from the solver's {}×{}",
                qp.m(),
                qp.n(),
                self.h.len(),
                self.n
            ));
        }
        self.fill(qp);
        self.unique = false;
        self.refined = false;
        let attempt = match &self.held {
            Some(_) if qp.held_pairs > 0 => self.solve_held(qp, x),
            _ => self.solve_full(qp, x),
        };
        let (result, regularized) = match attempt {
            Attempt::Pinned => {
                self.unique = true;
                return SolveInfo {
                    status: SolveStatus::Solved,
                    iterations: 0,
                    detail: "Solved (pinned by the levels above)".into(),
                };
            }
            Attempt::Refused(why) => return failed(why),
            Attempt::Solved {
                result,
                regularized,
            } => (result, regularized),
        };
        self.unique = result.is_ok() && !regularized;
        match result {
            Ok(info) => SolveInfo {
                status: SolveStatus::Solved,
                iterations: info.iterations,
                detail: match (info.warm, regularized, self.refined) {
                    (true, false, false) => "Solved (warm)",
                    (false, false, false) => "Solved (cold)",
                    (true, false, true) => "Solved (warm, refined)",
                    (false, false, true) => "Solved (cold, refined)",
                    (true, true, _) => "Solved (warm, regularized)",
                    (false, true, _) => "Solved (cold, regularized)",
                }
                .into(),
            },
            Err(e @ QpError::Infeasible { .. }) => SolveInfo {
                status: SolveStatus::Infeasible,
                iterations: 0,
                detail: e.to_string().into(),
            },
            Err(e) => failed(e.to_string()),
        }
    }

    fn set_held_below(&mut self, held: bool) {
        self.held_below = held;
    }

    fn answer_is_unique(&mut self, qp: &Qp) -> bool {
        // Not regularized, and no pivot of the objective's factor below UNIQUE of its
        // diagonal in the free directions: its optimum is a single point.
        let free = match &self.held {
            Some(h) if qp.held_pairs > 0 => h.space.free(),
            _ => self.n,
        };
        let p = self
            .held
            .as_ref()
            .filter(|_| qp.held_pairs > 0)
            .map(|h| &h.p);
        // The reduced factor's diagonal is Zᵀ P Z's; the full one is scaled to 1.
        let diag = |k: usize| p.map_or(1.0, |p| p[k * free + k]);
        self.unique
            && (free == 0
                || self
                    .solver
                    .pivots()
                    .enumerate()
                    .all(|(k, pivot)| pivot >= UNIQUE * diag(k)))
    }
}

/// Whether a failed solve says the Hessian is singular to working precision.
fn numerically_singular(result: &Result<fulcrum_dense_qp::SolveInfo, QpError>) -> bool {
    matches!(
        result,
        Err(QpError::NotConvex { .. } | QpError::KktCheckFailed { .. })
    )
}

/// How a level's solve went.
enum Attempt {
    /// The held rows fix every unknown: the answer is their point (and it meets the rows).
    Pinned,
    /// The held rows fix every unknown, and their point does not meet the level's rows.
    Refused(String),
    /// The dense solver's result, and whether the level was regularized.
    Solved {
        result: Result<fulcrum_dense_qp::SolveInfo, QpError>,
        regularized: bool,
    },
}

/// Whether `y` meets every row `g_i·y ≥ h_i` (`g` row-major, rows of `y.len()`) to `tol` of
/// its terms, as the dense solver's scan judges them: first against `tol·|h|` alone, which
/// suffices, the terms only for a row that fails it.
fn rows_hold(g: &[f64], h: &[f64], y: &[f64], tol: f64) -> bool {
    g.chunks_exact(y.len()).zip(h).all(|(g, &h)| {
        let s = dot(g, y) - h;
        s >= -tol * h.abs() || {
            let terms: f64 = g.iter().zip(y).map(|(a, b)| (a * b).abs()).sum();
            s >= -tol * (h.abs() + terms)
        }
    })
}

/// What the objective refinement ([`DenseSolver::refine_objective`]) did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Refined {
    /// The answer stands (not a case for it, or the refined point misses a row).
    Not,
    /// The answer moved by the step.
    Yes,
    /// The step was too large to be a rounding correction ([`SINGULAR_STEP`]).
    Singular,
}

/// Proximal steps after a regularized solve. Each solves the same regularized problem with
/// its linear term shifted by −λ·(the last answer), i.e. `min f + λ/2‖y − y_last‖²`, whose
/// fixed point is an exact optimum of the level without λ (the proximal point method): in
/// a direction of curvature σ the regularization's error shrinks by λ/(σ + λ) per step,
/// and the directions the objective leaves free (σ = 0) keep the first solve's tie-break,
/// the least scaled step. The factor is the same (only the linear term moves), so a step
/// costs a warm solve without a factorization.
pub const PROXIMAL_STEPS: usize = 3;

/// A reduced right-hand side `h − g·y_p` relaxed by [`REDUCED_SLACK`] of its terms
/// (`size`: |h| + Σ|g_j y_p,j|): the solver judges a row against the size of the numbers it
/// sees, and rows that meet at the level above's answer (a joint at its limit under active
/// facet rows, two rows turned opposite in the free directions) otherwise contradict each
/// other by the rounding of `y_p` and of the held rows (10⁻²²–10⁻¹⁴ where the terms are
/// 10⁻⁷–10⁻¹: the differential harness's findings).
fn relax_rounding(h: &mut f64, size: f64) {
    *h -= REDUCED_SLACK * size;
}

/// How much a reduced row is relaxed, relative to its terms: above the rounding of `y_p`
/// (ε·cond of the held rows), far below the solver's own tolerance (10⁻⁹) and the row
/// check's (10⁻⁶), which judges the answer sent against the rows as they are. It is
/// small because it is not small where it lands: in the free directions it is a step of
/// `REDUCED_SLACK·size/‖g Z‖`, long where a row nearly lies in the held rows' span, and
/// the level takes it wherever the row binds. At 10⁻¹² that step put 4 levels of 10⁵
/// random hierarchies 1.0–3.5·10⁻⁹ of scale below the reference's optimum (a hard row
/// missed by 4·10⁻¹²–10⁻¹¹); at 10⁻¹⁴ the worst of 10⁵ is 4.2·10⁻¹⁰ (2.4·10⁻¹⁰ with the
/// polish's fixed bounds, `snap_fixed_members`), and the rows that
/// meet at the level above's answer are met there by [`met_at_start`]; the one case the
/// larger value had hidden, a joint whose bounds meet, is held ([`hold_fixed_joints`]).
pub const REDUCED_SLACK: f64 = 1e-14;

/// How far (relative to a row's terms) the level above's answer may miss a row and still
/// count as meeting it: its own solve held it to 10⁻⁹ in its own column scaling, which
/// differs from this level's by the ratio of the levels' column scales; the controller's
/// row check (10⁻⁶) judges the answer sent.
pub const HELD_SLACK: f64 = 1e-7;

/// A reduced row `g_z·z ≥ h` that the level above's answer (`g_z·z_above = at_start`)
/// violates by no more than `allowed` (the dense tolerance of the row's terms, which the
/// level above was held to) is relaxed to hold there exactly: the level's feasible set then
/// contains the level above's answer, as it does in exact arithmetic. Without it, rows
/// active at that answer (a vertex of several, a joint pinned too) read the rounding of
/// the held rows' point as a contradiction no step can fix.
fn met_at_start(h: &mut f64, at_start: f64, allowed: f64) {
    let short = *h - at_start;
    if short > 0.0 && short <= allowed {
        *h = at_start;
    }
}

/// Appends a unit row `e_j·y = lb_j` to the held rows (`e`, `f`, from their start) for
/// every joint whose bounds meet (`lb_j = ub_j`, a rate the joint's limits or the scene
/// fix), and returns how many. Left to the level's rows, such a joint is a slab of width
/// zero, two reduced rows `±Z_j z` whose right-hand sides only the rounding relaxation
/// ([`REDUCED_SLACK`]) keeps apart: a warm start that meets one of them to rounding of
/// the answer's terms (10³ in the reduced unknowns where a 1000 s/mm weight meets a
/// sideways twist) finds the other violated, dependent on the first to the rounding of
/// `L⁻¹`, and takes a primal step of 10¹⁴ along it (the differential harness's
/// channel_slu mixed seed 1 index 2019, with the relaxation at 10⁻¹⁴). Held, the joint's
/// direction leaves the free directions and its rows drop out ([`disable_if_fixed`]).
fn hold_fixed_joints(lb: &[f64], ub: &[f64], e: &mut [f64], f: &mut [f64]) -> usize {
    let n = lb.len();
    let mut k = 0;
    for (j, (&lo, &hi)) in lb.iter().zip(ub).enumerate() {
        if fixed_by_bounds(lo, hi) {
            let row = &mut e[k * n..(k + 1) * n];
            row.fill(0.0);
            row[j] = 1.0;
            f[k] = lo;
            k += 1;
        }
    }
    k
}

/// A reduced row `g_z·z ≥ h` whose normal is within [`DEPENDENT`] of zero (relative to the
/// full row's norm `full`) lies in the span of the held rows: they fix its value, so it
/// is disabled (`h = −∞`) rather than left to read the rounding of `h − g·y_p` as a
/// violation no step can fix (a joint pinned by its bounds and by the level above). Its
/// slack at `y_p` is the level above's, which the row check judges.
fn disable_if_fixed(g_z: &mut [f64], h: &mut f64, full: f64) {
    let len = dot(g_z, g_z).sqrt();
    if len <= DEPENDENT * full && h.is_finite() {
        *h = f64::NEG_INFINITY;
    }
}

/// A least-squares row in the free directions `a_z = A_k Z` within [`DEPENDENT`] of zero
/// (relative to the full row's norm `full`) is a task value the held rows fix: it is made
/// exactly zero. Left as the rounding of an exact zero (10⁻¹⁷ where a level's task is
/// parallel to one above it), it gave a reduced Hessian of 10⁻³⁴ that a Cholesky factor
/// takes as positive definite (its pivot test is relative to its own diagonal) and a
/// linear term of 10⁻¹⁷: an answer of 10¹⁷ along a direction the level does not weigh
/// (the random hierarchies' seed 74385, found at 10⁵). Zeroed, the level is singular in
/// that direction and is regularized like any other such level.
fn zero_if_fixed(a_z: &mut [f64], full: f64) {
    if dot(a_z, a_z).sqrt() <= DEPENDENT * full {
        a_z.fill(0.0);
    }
}

/// `out` (`r × free`, row-major) ← the rows of `a` (`r × n`, row-major) in the free
/// directions of `space`, the rounding of exact zeros made zero: a row the held rows fix
/// ([`zero_if_fixed`]), and a free direction no row weighs beyond [`DEPENDENT`] of the
/// largest row's norm (the rows' scale, as each row's own test uses its norm; the
/// rounding of `a_k·z` is ε‖a_k‖, so a column below DEPENDENT of the largest row holds
/// nothing but rounding whatever r is) — its column of `A Z` is rounding, whose square a
/// Cholesky factor takes as a pivot of its own size, and the answer along it was 10¹⁶
/// (the random hierarchies' seed 409180, found at 10⁶: a level whose rows all have equal
/// first two entries, held with a row that has them too). Zeroed, the direction is free,
/// and the level is regularized along it like any singular level.
fn rows_in_free_directions(a: &[f64], n: usize, r: usize, space: &HeldSpace, out: &mut [f64]) {
    let free = space.free();
    let mut scale = 0.0f64;
    for k in 0..r {
        let ak = &a[k * n..(k + 1) * n];
        let full = dot(ak, ak).sqrt();
        scale = scale.max(full);
        let row = &mut out[k * free..(k + 1) * free];
        for (c, v) in row.iter_mut().enumerate() {
            *v = dot(ak, space.direction(c));
        }
        zero_if_fixed(row, full);
    }
    for c in 0..free {
        let weight = (0..r)
            .map(|k| out[k * free + c].powi(2))
            .sum::<f64>()
            .sqrt();
        if weight <= DEPENDENT * scale {
            (0..r).for_each(|k| out[k * free + c] = 0.0);
        }
    }
}

/// `rows` (`k × k`, row-major) ← √λ I.
fn regularization_rows(rows: &mut [f64], k: usize) {
    rows.fill(0.0);
    for j in 0..k {
        rows[j * k + j] = REGULARIZATION.sqrt();
    }
}

/// The regularized rows' right-hand side ← √λ·(the proximal centre).
fn centre_at(rhs: &mut [f64], centre: &[f64]) {
    for (r, c) in rhs.iter_mut().zip(centre) {
        *r = REGULARIZATION.sqrt() * c;
    }
}

/// The largest magnitude in `v` (0 for none).
fn amax(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |a, e| a.max(e.abs()))
}

/// A refinement `step` from `at` too large, or not finite, to be a rounding correction
/// ([`SINGULAR_STEP`]).
fn singular_step(step: &[f64], at: &[f64]) -> bool {
    let largest = amax(step);
    largest.is_nan() || largest > SINGULAR_STEP * amax(at)
}

/// A proximal step moved nothing beyond rounding.
fn settled(y: &[f64], prev: &[f64]) -> bool {
    let size = amax(y);
    y.iter()
        .zip(prev)
        .all(|(a, b)| (a - b).abs() <= 4.0 * f64::EPSILON * size)
}

/// A level's answer is claimed to be its only optimum ([`Solver::answer_is_unique`]) only
/// when no pivot of its factor is below this fraction of its diagonal: below it, the
/// level below is solved too (it finds the directions left free by its own rank-revealing
/// factorization of the held rows), since a pivot of 10⁻¹³ may be rounding of an exact
/// zero (rows repeated, which a Cholesky factor survives). The shipped scenes' smallest
/// scaled pivots: suture_slu 2.7·10⁻⁵, channel_slu 1.2·10⁻⁹, dof_24 1.0·10⁻¹², dual_panda
/// 1.5·10⁻¹³.
pub const UNIQUE: f64 = 1e-10;

/// A level without held rows that the levels below hold ([`Solver::set_held_below`]) is
/// refined once ([`DenseSolver::refine_objective`]) when its scaled factor's least pivot is
/// below this and not below [`UNIQUE`]. The least pivot understates the conditioning:
/// where it reads 2.7·10⁻⁵, cond₁(P) is 1.1·10⁷ (levels_2's level 0) and 1.7·10⁷ (the
/// random hierarchies' seed 776348), and the normal equations left those answers
/// 2–4·10⁻¹¹ (against the exact optimum, in rational arithmetic) and 7·10⁻¹⁰ off (the
/// levels below 776348's 1.5·10⁻⁹ off); refined, 1.5·10⁻¹⁶ and 10⁻¹⁴. 10⁻⁶ until the tenth
/// session (seed 224026, pivot 1.3·10⁻⁶, was just outside: its levels below 1.7·10⁻⁹ off).
pub const REFINE_PIVOT: f64 = 1e-4;

/// A refinement step larger than this fraction of the answer (componentwise largest, in the
/// scaled unknowns) is no rounding correction: the factor survived a singular P (a pivot
/// that is the rounding of a zero, amplified by another small one), and its answer is one
/// point of a set of optima, placed by rounding. The level is then solved as a singular
/// one (regularized, then polished). Measured: random hierarchy seed 1550759 (found at
/// seeds 10⁶–2·10⁶): level 0's A has two proportional rows, yet its scaled pivots read
/// 1.4·10⁻⁷ and 8.8·10⁻¹⁰, above [`UNIQUE`]; the step moved the answer by 0.1 of 0.6 along
/// the null direction, the level was taken as unique, and level 1 came out 2.5·10⁻² of
/// scale above its optimum. The corrections of full-rank levels measure 10⁻¹⁰–10⁻⁹ of the
/// answer (seeds 787, 224026, 776348; levels_2).
pub const SINGULAR_STEP: f64 = 1e-6;

/// λ of the regularization of singular levels, relative to the scaled Hessian's unit
/// diagonal.
pub const REGULARIZATION: f64 = 1e-10;

impl DenseSolver {
    /// A level without held rows: the whole problem, regularized where singular.
    fn solve_full(&mut self, qp: &Qp, x: &mut DVector<f64>) -> Attempt {
        // A level with fewer objective rows than joints (a higher priority level with a
        // 6-row task on an 8-joint chain) has a singular Hessian, which a primal Cholesky
        // cannot factor. Such levels are regularized with λI (λ = REGULARIZATION, relative
        // to the unit diagonal of the scaled Hessian): the task values A ṡ they hold for the
        // levels below stay optimal to O(λ), and the tie between equally good ṡ is broken
        // towards the smallest scaled step. A full-rank level is solved exactly, and is
        // regularized only if it proves numerically singular (its factorization or its
        // final KKT check fails).
        let n = self.n;
        let rows = qp.ls.as_ref().map_or(n, |(a, _)| a.nrows());
        if rows < n {
            return self.regularized_full(qp, x);
        }
        let result = self.solve_filled(qp, x);
        // Numerically singular shows as a failed pivot or as a final KKT check that cannot
        // be met (an almost empty level under held rows: the differential harness's
        // finding). A factor that survives on rows repeated (a pivot of rounding size) is
        // regularized only where levels below hold the level (`singular_held_above`);
        // elsewhere its answer meets the checks, and the uniqueness test (UNIQUE) keeps
        // the levels below from taking it as the only optimum.
        if numerically_singular(&result) || self.singular_held_above(&result) {
            return self.regularized_full(qp, x);
        }
        if self.held_below && result.is_ok() && self.refine_objective(qp, x) == Refined::Singular {
            return self.regularized_full(qp, x);
        }
        Attempt::Solved {
            result,
            regularized: false,
        }
    }

    /// A level without held rows (the first solved) that levels below hold, solved, whose
    /// factor has a pivot below [`UNIQUE`]: its
    /// objective is singular to rounding (rows that repeat or combine, which a Cholesky
    /// factor survives with a pivot of 10⁻¹⁶), so its optimum is a set, and the task values
    /// the levels below hold are those of a point the normal equations placed only to
    /// their rounding. Such a level is solved as a singular one (regularized in
    /// least-squares form, then polished), whose task values are exact: the random
    /// hierarchies' seed 224199 (found at 10⁶; A of 4 × 4 of rank 3, answers of 10³) held
    /// task values 1.5·10⁻⁹ off, and its level 1 came out 5.5·10⁻⁸ below the exact
    /// lexicographic optimum (rational arithmetic). A level nothing holds keeps its
    /// answer: it meets the checks, and the last level's tie-break is not the task values'.
    /// A level with held rows is not covered: its reduced problem is solved as it is
    /// (`solve_in_free_directions`), not seen to need it in 10⁶ random hierarchies.
    fn singular_held_above(&self, result: &Result<fulcrum_dense_qp::SolveInfo, QpError>) -> bool {
        self.held_below
            && result.is_ok()
            && self.solver.pivots().fold(f64::INFINITY, f64::min) < UNIQUE
    }

    /// One step of iterative refinement of a full-rank level without held rows, in Hessian
    /// form, whose factor is ill-conditioned (its least pivot between [`UNIQUE`] and
    /// [`REFINE_PIVOT`] of its unit diagonal) and at whose answer no constraint is active:
    /// P = fl(AᵀA) carries a relative error of ε, which moves the answer by cond(A)²·ε (the
    /// random hierarchies' seed 787: cond(A) = 6.8·10³, the levels below 1.25·10⁻⁹ off).
    /// The step is Newton's with the same factor, `δ = −P⁻¹ D Aᵀ(Ax − b)`, the gradient
    /// taken from the least-squares rows themselves, so that P's error scales δ, not the
    /// answer: cond(A)²·ε becomes (cond(A)²·ε)² plus the residual's own rounding,
    /// cond(A)·ε. Nothing being active, the optimum is the unconstrained minimiser and no
    /// second solve is needed; `y + δ` is kept only if every row and bound still holds to
    /// the solver's tolerance. (Solving the problem shifted to the answer instead, as until
    /// the tenth session, cost levels_2 a second scan of its 141 rows a tick: 1.25× levels_1
    /// in instructions.) Only where nothing is active: at a constrained optimum the gradient
    /// is the active normals' combination, not small, and −P⁻¹∇f carries the rounding the
    /// step is meant to remove, which stays in the answer along the working set's free
    /// directions (random hierarchy seed 188697, found at 10⁶: a level pinned by a row and
    /// two bounds, exact to 3·10⁻¹³ unrefined, moved 3.7·10⁻⁹ along the row by the step,
    /// and the levels below 3·10⁻⁹ off).
    fn refine_objective(&mut self, qp: &Qp, x: &mut DVector<f64>) -> Refined {
        let Some((a, b)) = &qp.ls else {
            return Refined::Not;
        };
        if a.nrows() != self.ls_res.len() || !self.refinable() {
            return Refined::Not;
        }
        let n = self.n;
        self.scaled_gradient(a, b, x);
        if !self.solver.newton_step(&mut self.delta[..n]) {
            return Refined::Not;
        }
        if singular_step(&self.delta[..n], &self.y[..n]) {
            return Refined::Singular;
        }
        for j in 0..n {
            self.delta[j] += self.y[j];
        }
        if !self.holds(&self.delta[..n]) {
            return Refined::Not;
        }
        self.refined = true;
        self.y[..n].copy_from_slice(&self.delta[..n]);
        for j in 0..n {
            x[j] = self.d[j] * self.y[j];
        }
        Refined::Yes
    }

    /// Whether the level just solved is one to refine: in Hessian form, ill-conditioned
    /// but not singular to rounding (below UNIQUE the level may be singular, rows
    /// repeated: its error then lies along directions the task values do not see, and a
    /// correction along them would be amplified by 1/pivot, so only the range between),
    /// and with no constraint active at its answer.
    fn refinable(&self) -> bool {
        let least = self.solver.pivots().fold(f64::INFINITY, f64::min);
        self.form == DenseForm::Hessian
            && (UNIQUE..REFINE_PIVOT).contains(&least)
            && self.solver.active_set().next().is_none()
    }

    /// The objective's gradient at `x` (= D y) in the scaled unknowns, `D Aᵀ(Ax − b)`,
    /// into `delta`.
    fn scaled_gradient(&mut self, a: &DMatrix<f64>, b: &DVector<f64>, x: &DVector<f64>) {
        let (n, r) = (self.n, a.nrows());
        let (a, x) = (a.as_slice(), x.as_slice());
        for (i, e) in self.ls_res[..r].iter_mut().enumerate() {
            *e = (0..n).map(|j| a[j * r + i] * x[j]).sum::<f64>() - b[i];
        }
        for j in 0..n {
            self.delta[j] = self.d[j] * dot(&a[j * r..(j + 1) * r], &self.ls_res[..r]);
        }
    }

    /// Whether the scaled point `y` meets every general row and bound of the level to the
    /// solver's primal tolerance of its terms, as the solver's own scan judges them (first
    /// against `tol·|h|` alone, which suffices, as in the scan: the terms only for a row
    /// that fails it).
    fn holds(&self, y: &[f64]) -> bool {
        let tol = self.solver.settings().primal_tol;
        let rows = rows_hold(&self.g, &self.h, y, tol);
        let bounds = y
            .iter()
            .zip(self.lb.iter().zip(&self.ub))
            .all(|(&v, (&lo, &hi))| {
                v - lo >= -tol * (v.abs() + lo.abs()) && hi - v >= -tol * (v.abs() + hi.abs())
            });
        rows && bounds
    }

    /// A singular level without held rows, regularized: in least-squares form
    /// `‖[A; √λ I] y − [b; √λ c]‖²` (QR, so cond(A) rather than cond(A)² = cond(P)
    /// bounds its accuracy) with the proximal centre `c` at 0, then moved to each answer
    /// ([`PROXIMAL_STEPS`]); without least-squares rows, `P + λI` and the same steps on
    /// the linear term.
    fn regularized_full(&mut self, qp: &Qp, x: &mut DVector<f64>) -> Attempt {
        let n = self.n;
        let Some((a, b)) = &qp.ls else {
            self.add_regularization();
            let mut result = self.solve_filled(qp, x);
            if result.is_ok() {
                self.refine_full(qp, x, &mut result);
            }
            return Attempt::Solved {
                result,
                regularized: true,
            };
        };
        let r = a.nrows();
        scale_transpose(&mut self.reg_a[..r * n], a.as_slice(), &self.d, r, n);
        self.reg_b[..r].copy_from_slice(b.as_slice());
        regularization_rows(&mut self.reg_a[r * n..(r + n) * n], n);
        self.reg_b[r..r + n].fill(0.0);
        let mut result = self.solve_stacked(qp, r, x);
        if result.is_ok() && self.polish_full(qp, r, x) == Polished::Optimal {
            return Attempt::Solved {
                result,
                regularized: true,
            };
        }
        for _ in 0..PROXIMAL_STEPS {
            if result.is_err() {
                break;
            }
            self.prev.copy_from_slice(&self.y);
            centre_at(&mut self.reg_b[r..r + n], &self.prev);
            match self.solve_stacked(qp, r, x) {
                Ok(info) => result = Ok(info),
                Err(_) => {
                    // Keep the last answer that solved.
                    self.y.copy_from_slice(&self.prev);
                    for j in 0..n {
                        x[j] = self.d[j] * self.y[j];
                    }
                    break;
                }
            }
            if settled(&self.y, &self.prev) {
                break;
            }
        }
        Attempt::Solved {
            result,
            regularized: true,
        }
    }

    /// [`Polish`] of a regularized level without held rows: the level as it is (the
    /// stacked rows' first `r`, without √λ I), the regularized solve's working set.
    fn polish_full(&mut self, qp: &Qp, r: usize, x: &mut DVector<f64>) -> Polished {
        let n = self.n;
        let prob = Problem::new(n, qp.m(), &self.p, &self.q, &self.g, &self.h)
            .with_bounds(&self.lb, &self.ub)
            .with_least_squares(&self.reg_a[..r * n], &self.reg_b[..r], r);
        let tol = self.solver.settings().primal_tol;
        let active = self.solver.active_set().map(|(c, _)| c);
        let found = self.polish.run(&prob, active, tol, &mut self.y);
        if found == Polished::Optimal {
            for j in 0..n {
                x[j] = self.d[j] * self.y[j];
            }
        }
        found
    }

    /// The full problem with the stacked regularized rows (`r` of the objective's).
    fn solve_stacked(
        &mut self,
        qp: &Qp,
        r: usize,
        x: &mut DVector<f64>,
    ) -> Result<fulcrum_dense_qp::SolveInfo, QpError> {
        let n = self.n;
        let rr = r + n;
        let prob = Problem::new(n, qp.m(), &self.p, &self.q, &self.g, &self.h)
            .with_bounds(&self.lb, &self.ub)
            .with_least_squares(&self.reg_a[..rr * n], &self.reg_b[..rr], rr);
        let info = self.solver.solve(&prob, &mut self.y)?;
        for j in 0..n {
            x[j] = self.d[j] * self.y[j];
        }
        Ok(info)
    }

    /// The [`PROXIMAL_STEPS`] of a regularized level without held rows.
    fn refine_full(
        &mut self,
        qp: &Qp,
        x: &mut DVector<f64>,
        result: &mut Result<fulcrum_dense_qp::SolveInfo, QpError>,
    ) {
        let n = self.n;
        self.q0.copy_from_slice(&self.q);
        for _ in 0..PROXIMAL_STEPS {
            self.prev.copy_from_slice(&self.y);
            for i in 0..n {
                self.q[i] = self.q0[i] - REGULARIZATION * self.prev[i];
            }
            match self.solve_filled(qp, x) {
                Ok(info) => *result = Ok(info),
                Err(_) => {
                    // Keep the last answer that solved.
                    self.y.copy_from_slice(&self.prev);
                    for j in 0..n {
                        x[j] = self.d[j] * self.y[j];
                    }
                    break;
                }
            }
            if settled(&self.y, &self.prev) {
                break;
            }
        }
    }

    fn add_regularization(&mut self) {
        let n = self.n;
        for j in 0..n {
            self.p[j * n + j] += REGULARIZATION;
        }
    }

    /// A level below the first: the held rows (the optimal task values of the levels
    /// above) kept exactly at their centres, by solving in the directions they leave free
    /// ([`HeldSpace`]). The band `τ` of [`Qp::held_pairs`] is then not used: the row check
    /// still judges the answer against it.
    fn solve_held(&mut self, qp: &Qp, x: &mut DVector<f64>) -> Attempt {
        let (n, m) = (self.n, qp.m());
        let pairs = qp.held_pairs.min(m / 2);
        let m0 = m - 2 * pairs;
        let held = self.held.as_mut().expect("a level with held rows");
        for i in 0..pairs {
            let r = m0 + 2 * i;
            held.e[i * n..(i + 1) * n].copy_from_slice(&self.g[r * n..(r + 1) * n]);
            held.f[i] = 0.5 * (self.h[r] - self.h[r + 1]);
        }
        let rows = pairs
            + hold_fixed_joints(
                &self.lb,
                &self.ub,
                &mut held.e[pairs * n..],
                &mut held.f[pairs..],
            );
        held.space.factor(&held.e[..rows * n], &held.f[..rows]);
        let free = held.space.free();
        // The level above's answer (scaled) in the free directions: where the rows it met
        // are met (see `met_at_start`).
        for j in 0..n {
            held.above[j] = qp.held_point[j] / self.d[j];
        }
        for c in 0..free {
            held.start[c] = dot(held.space.direction(c), &held.above);
        }
        let attempt = if free == 0 {
            self.take_point(m0, pairs, x)
        } else {
            self.solve_in_free_directions(qp, m0, x)
        };
        match attempt {
            // The elimination read the level as infeasible, or the held point off a row,
            // where the level above's answer met the same rows: rounding of the held
            // set, not a property of the level (the differential harness's findings).
            // The level is solved as before the elimination, the held rows as bands.
            Attempt::Refused(_)
            | Attempt::Solved {
                result: Err(QpError::Infeasible { .. }),
                ..
            } => self.solve_full(qp, x),
            other => other,
        }
    }

    /// The level in the free directions of its held rows (at least one).
    fn solve_in_free_directions(&mut self, qp: &Qp, m0: usize, x: &mut DVector<f64>) -> Attempt {
        let n = self.n;
        let free = self
            .held
            .as_ref()
            .expect("a level with held rows")
            .space
            .free();
        self.reduce(qp, m0);
        let rows = qp.ls.as_ref().map_or(n, |(a, _)| a.nrows());
        // As in `solve_full`: regularized only where singular, here in the free directions
        // (λ‖z‖² = λ‖y − y_p‖², y_p ⟂ Z: the same tie-break towards the least scaled step).
        if rows < free {
            return self.regularized_reduced(qp, m0, x);
        }
        let result = self.solve_reduced(qp, m0, x);
        if numerically_singular(&result) {
            return self.regularized_reduced(qp, m0, x);
        }
        if self.held_below
            && result.is_ok()
            && self.refine_reduced_objective(qp, m0, x) == Refined::Singular
        {
            return self.regularized_reduced(qp, m0, x);
        }
        Attempt::Solved {
            result,
            regularized: false,
        }
    }

    /// [`DenseSolver::refine_objective`] in the free directions of the held rows: the
    /// gradient from the level's own least-squares rows at the answer, `Zᵀ D Aᵀ(Ax − b)`
    /// (the reduced rows `A Z`, `b − A y_p` carry the reduction's rounding, which is the
    /// error to remove: from them the step reads 0), and Newton's step with the reduced
    /// factor. The random hierarchies' seed 1088887 (found in seeds 10⁶–2·10⁶): level 1,
    /// square in the free directions of the row held from level 0, answers of 10⁴ 4·10⁻⁵
    /// off, the level below 1.5·10⁻⁸ off.
    fn refine_reduced_objective(&mut self, qp: &Qp, m0: usize, x: &mut DVector<f64>) -> Refined {
        let n = self.n;
        let Some((a, b)) = &qp.ls else {
            return Refined::Not;
        };
        if a.nrows() == 0 || a.nrows() > self.ls_res.len() || !self.refinable() {
            return Refined::Not;
        }
        self.scaled_gradient(a, b, x);
        let tol = self.solver.settings().primal_tol;
        let held = self.held.as_mut().expect("a level with held rows");
        let free = held.space.free();
        let z = &held.z[..free];
        let step = &mut self.step[..free];
        for (c, s) in step.iter_mut().enumerate() {
            *s = dot(held.space.direction(c), &self.delta[..n]);
        }
        if !self.solver.newton_step(step) {
            return Refined::Not;
        }
        if singular_step(step, z) {
            return Refined::Singular;
        }
        for (s, &v) in step.iter_mut().zip(z) {
            *s += v;
        }
        let m = m0 + 2 * n;
        if !rows_hold(&held.g[..m * free], &held.h[..m], step, tol) {
            return Refined::Not;
        }
        held.z[..free].copy_from_slice(&self.step[..free]);
        self.refined = true;
        self.map_back(x);
        Refined::Yes
    }

    /// [`DenseSolver::regularized_full`] in the free directions: `[A Z; √λ I]`,
    /// `[b − A y_p; √λ c]`.
    fn regularized_reduced(&mut self, qp: &Qp, m0: usize, x: &mut DVector<f64>) -> Attempt {
        let n = self.n;
        let Some((a, b)) = &qp.ls else {
            self.regularize_reduced();
            let mut result = self.solve_reduced(qp, m0, x);
            if result.is_ok() {
                self.refine_reduced(qp, m0, x, &mut result);
            }
            return Attempt::Solved {
                result,
                regularized: true,
            };
        };
        let r = a.nrows();
        scale_transpose(&mut self.a[..r * n], a.as_slice(), &self.d, r, n);
        let held = self.held.as_mut().expect("a level with held rows");
        let free = held.space.free();
        rows_in_free_directions(&self.a, n, r, &held.space, &mut self.reg_a[..r * free]);
        for k in 0..r {
            self.reg_b[k] = b[k] - dot(&self.a[k * n..(k + 1) * n], held.space.point());
        }
        regularization_rows(&mut self.reg_a[r * free..(r + free) * free], free);
        self.reg_b[r..r + free].fill(0.0);
        let mut result = self.solve_reduced_stacked(qp, m0, r, x);
        if result.is_ok() && self.polish_reduced(m0, r, x) == Polished::Optimal {
            return Attempt::Solved {
                result,
                regularized: true,
            };
        }
        for _ in 0..PROXIMAL_STEPS {
            if result.is_err() {
                break;
            }
            let z = &self.held.as_ref().expect("a level with held rows").z;
            self.prev[..free].copy_from_slice(&z[..free]);
            centre_at(&mut self.reg_b[r..r + free], &self.prev[..free]);
            match self.solve_reduced_stacked(qp, m0, r, x) {
                Ok(info) => result = Ok(info),
                Err(_) => {
                    self.restore_reduced(free, x);
                    break;
                }
            }
            if settled(&self.reduced_answer()[..free], &self.prev[..free]) {
                break;
            }
        }
        Attempt::Solved {
            result,
            regularized: true,
        }
    }

    /// [`Polish`] of a regularized level in its free directions (its bounds are rows).
    fn polish_reduced(&mut self, m0: usize, r: usize, x: &mut DVector<f64>) -> Polished {
        let n = self.n;
        let Held {
            space,
            p,
            q,
            g,
            h,
            z,
            ..
        } = self.held.as_mut().expect("a level with held rows");
        let free = space.free();
        let prob = reduced_problem((free, m0 + 2 * n), p, q, g, h).with_least_squares(
            &self.reg_a[..r * free],
            &self.reg_b[..r],
            r,
        );
        let tol = self.solver.settings().primal_tol;
        let active = self.solver.active_set().map(|(c, _)| c);
        let found = self.polish.run(&prob, active, tol, &mut z[..free]);
        if found == Polished::Optimal {
            self.map_back(x);
        }
        found
    }

    /// The reduced problem with the stacked regularized rows (`r` of the objective's).
    fn solve_reduced_stacked(
        &mut self,
        qp: &Qp,
        m0: usize,
        r: usize,
        x: &mut DVector<f64>,
    ) -> Result<fulcrum_dense_qp::SolveInfo, QpError> {
        let _ = qp;
        let n = self.n;
        let Held {
            space,
            p,
            q,
            g,
            h,
            z,
            ..
        } = self.held.as_mut().expect("a level with held rows");
        let free = space.free();
        let rr = r + free;
        let prob = reduced_problem((free, m0 + 2 * n), p, q, g, h).with_least_squares(
            &self.reg_a[..rr * free],
            &self.reg_b[..rr],
            rr,
        );
        let info = self.solver.solve(&prob, &mut z[..free])?;
        self.map_back(x);
        Ok(info)
    }

    /// The held rows fix every unknown: their point is the answer, if it meets the
    /// level's rows and bounds (to the dense solver's primal tolerance, as it would judge
    /// them; it does unless the levels above answered wrongly).
    fn take_point(&mut self, m0: usize, pairs: usize, x: &mut DVector<f64>) -> Attempt {
        let n = self.n;
        // The answer above met these rows in its own column scaling (see HELD_SLACK).
        let tol = HELD_SLACK;
        let held = self.held.as_ref().expect("a level with held rows");
        // The point is the level above's answer, which the solve above left exactly in its
        // bounds; the held rows' point is that answer only up to their conditioning. So
        // the answer above, wherever it meets the held rows.
        // The held pairs only: a fixed joint's unit row is the bounds' business (checked and
        // clamped below), and an answer above that meets it to rounding is still the answer.
        let meets = (0..pairs).all(|i| {
            let e = &held.e[i * n..(i + 1) * n];
            let ey = dot(e, &held.above);
            let terms: f64 = e.iter().zip(&held.above).map(|(a, b)| (a * b).abs()).sum();
            (ey - held.f[i]).abs() <= tol * (held.f[i].abs() + terms)
        });
        let y: &[f64] = if meets {
            &held.above
        } else {
            held.space.point()
        };
        let ynorm = y.iter().map(|v| v * v).sum::<f64>().sqrt();
        for i in 0..m0 {
            let g = &self.g[i * n..(i + 1) * n];
            let gy: f64 = g.iter().zip(y).map(|(a, b)| a * b).sum();
            let terms: f64 = g.iter().zip(y).map(|(a, b)| (a * b).abs()).sum();
            let gnorm = g.iter().map(|v| v * v).sum::<f64>().sqrt();
            let scale = self.h[i].abs() + terms + 1e-5 * gnorm * ynorm;
            if gy - self.h[i] < -tol * scale {
                return Attempt::Refused(format!(
                    "the levels above fix every joint and their answer violates row {i} by \
                     {:.3e} (relative)",
                    (self.h[i] - gy) / scale
                ));
            }
        }
        for j in 0..n {
            let scale = y[j].abs() + 1e-5 * ynorm;
            let (lo, hi) = (self.lb[j], self.ub[j]);
            if y[j] < lo - tol * (scale + lo.abs()) || y[j] > hi + tol * (scale + hi.abs()) {
                return Attempt::Refused(format!(
                    "the levels above fix every joint and their answer leaves the bounds of \
                     joint {j}"
                ));
            }
        }
        for j in 0..n {
            x[j] = self.d[j] * y[j].clamp(self.lb[j], self.ub[j]);
        }
        Attempt::Pinned
    }

    /// The level's problem in the free directions `z` (`y = y_p + Z z`): `ZᵀPZ`,
    /// `Zᵀ(P y_p + q)`, `A Z` and `b − A y_p`, the level's rows `G Z ≥ h − G y_p`, then
    /// its bounds as rows `±Z_j z ≥ …` (`h = −∞` where a bound is absent).
    fn reduce(&mut self, qp: &Qp, m0: usize) {
        let n = self.n;
        let tol = self.solver.settings().primal_tol;
        let held = self.held.as_mut().expect("a level with held rows");
        let Held {
            space,
            p,
            q,
            a,
            b,
            g,
            h,
            pz,
            pyq,
            start,
            above,
            ..
        } = held;
        let y_above: &[f64] = above;
        let free = space.free();
        let y_p = space.point();
        match &qp.ls {
            // From the least-squares rows: `(AZ)ᵀ(AZ)` and `(AZ)ᵀ(A y_p − b)`. Through P,
            // `Zᵀ(P y_p + q)` is the difference of two terms of the objective's scale
            // (10¹³ where a 10⁶ s/m weight meets 25 rad/s held above), whose rounding
            // swamps the gradient in a direction the objective barely weighs: the
            // differential harness's channel_slu findings (answers off by 10⁻¹ in the
            // flat direction, stationarity 0.34). Here the error of each entry scales
            // with ‖A Z_c‖, the direction's own weight.
            Some((a_ls, b_ls)) if a_ls.nrows() > 0 => {
                let r = a_ls.nrows();
                scale_transpose(&mut self.reg_a[..r * n], a_ls.as_slice(), &self.d, r, n);
                let az = &mut pz[..r * free];
                rows_in_free_directions(&self.reg_a, n, r, space, az);
                for k in 0..r {
                    pyq[k] = dot(&self.reg_a[k * n..(k + 1) * n], y_p) - b_ls[k];
                }
                for i in 0..free {
                    for c in 0..free {
                        p[i * free + c] = (0..r).map(|k| az[k * free + i] * az[k * free + c]).sum();
                    }
                    q[i] = (0..r).map(|k| az[k * free + i] * pyq[k]).sum();
                }
            }
            _ => {
                for i in 0..n {
                    let row = &self.p[i * n..(i + 1) * n];
                    for c in 0..free {
                        pz[i * free + c] = dot(row, space.direction(c));
                    }
                    pyq[i] = dot(row, y_p) + self.q[i];
                }
                for r in 0..free {
                    let zr = space.direction(r);
                    for c in 0..free {
                        p[r * free + c] = (0..n).map(|i| zr[i] * pz[i * free + c]).sum();
                    }
                    q[r] = dot(zr, pyq);
                }
            }
        }
        for i in 0..m0 {
            let gi = &self.g[i * n..(i + 1) * n];
            for c in 0..free {
                g[i * free + c] = dot(gi, space.direction(c));
            }
            h[i] = self.h[i] - dot(gi, y_p);
            let at_point: f64 = gi.iter().zip(y_p).map(|(a, b)| (a * b).abs()).sum();
            relax_rounding(&mut h[i], self.h[i].abs() + at_point);
            let terms: f64 = gi.iter().zip(y_above).map(|(a, b)| (a * b).abs()).sum();
            let at_start = dot(&g[i * free..(i + 1) * free], start);
            met_at_start(&mut h[i], at_start, HELD_SLACK * (self.h[i].abs() + terms));
            let gn = dot(gi, gi).sqrt();
            disable_if_fixed(&mut g[i * free..(i + 1) * free], &mut h[i], gn);
        }
        for j in 0..n {
            let (lo, hi) = (m0 + 2 * j, m0 + 2 * j + 1);
            for c in 0..free {
                let zj = space.direction(c)[j];
                g[lo * free + c] = zj;
                g[hi * free + c] = -zj;
            }
            h[lo] = self.lb[j] - y_p[j];
            h[hi] = y_p[j] - self.ub[j];
            relax_rounding(&mut h[lo], self.lb[j].abs() + y_p[j].abs());
            relax_rounding(&mut h[hi], self.ub[j].abs() + y_p[j].abs());
            let at_start = dot(&g[lo * free..(lo + 1) * free], start);
            met_at_start(
                &mut h[lo],
                at_start,
                tol * (self.lb[j].abs() + y_above[j].abs()),
            );
            met_at_start(
                &mut h[hi],
                -at_start,
                tol * (self.ub[j].abs() + y_above[j].abs()),
            );
            disable_if_fixed(&mut g[lo * free..(lo + 1) * free], &mut h[lo], 1.0);
            disable_if_fixed(&mut g[hi * free..(hi + 1) * free], &mut h[hi], 1.0);
        }
        if self.form == DenseForm::LeastSquares {
            let rows = qp.ls.as_ref().map_or(0, |(a, _)| a.nrows());
            rows_in_free_directions(&self.a, n, rows, space, &mut a[..rows * free]);
            for k in 0..rows {
                b[k] = self.b[k] - dot(&self.a[k * n..(k + 1) * n], y_p);
            }
        }
    }

    /// The [`PROXIMAL_STEPS`] of a regularized level in its free directions.
    fn refine_reduced(
        &mut self,
        qp: &Qp,
        m0: usize,
        x: &mut DVector<f64>,
        result: &mut Result<fulcrum_dense_qp::SolveInfo, QpError>,
    ) {
        let held = self.held.as_ref().expect("a level with held rows");
        let free = held.space.free();
        self.q0[..free].copy_from_slice(&held.q[..free]);
        for _ in 0..PROXIMAL_STEPS {
            let z = &self.held.as_ref().expect("a level with held rows").z;
            self.prev[..free].copy_from_slice(&z[..free]);
            let held = self.held.as_mut().expect("a level with held rows");
            for c in 0..free {
                held.q[c] = self.q0[c] - REGULARIZATION * self.prev[c];
            }
            match self.solve_reduced(qp, m0, x) {
                Ok(info) => *result = Ok(info),
                Err(_) => {
                    self.restore_reduced(free, x);
                    break;
                }
            }
            if settled(&self.reduced_answer()[..free], &self.prev[..free]) {
                break;
            }
        }
    }

    /// The reduced problem's last answer `z`.
    fn reduced_answer(&self) -> &[f64] {
        &self.held.as_ref().expect("a level with held rows").z
    }

    /// A proximal step failed: back to the last answer that solved (kept in `prev`).
    fn restore_reduced(&mut self, free: usize, x: &mut DVector<f64>) {
        let held = self.held.as_mut().expect("a level with held rows");
        held.z[..free].copy_from_slice(&self.prev[..free]);
        self.map_back(x);
    }

    fn regularize_reduced(&mut self) {
        let held = self.held.as_mut().expect("a level with held rows");
        let free = held.space.free();
        for c in 0..free {
            held.p[c * free + c] += REGULARIZATION;
        }
    }

    /// Solves the reduced problem and maps `y = y_p + Z z` back to `x`.
    fn solve_reduced(
        &mut self,
        qp: &Qp,
        m0: usize,
        x: &mut DVector<f64>,
    ) -> Result<fulcrum_dense_qp::SolveInfo, QpError> {
        let n = self.n;
        let Held {
            space,
            p,
            q,
            a,
            b,
            g,
            h,
            z,
            ..
        } = self.held.as_mut().expect("a level with held rows");
        let free = space.free();
        let mut prob = reduced_problem((free, m0 + 2 * n), p, q, g, h);
        let rows = qp.ls.as_ref().map_or(0, |(a, _)| a.nrows());
        if self.form == DenseForm::LeastSquares && rows > 0 {
            prob = prob.with_least_squares(&a[..rows * free], &b[..rows], rows);
        }
        let info = self.solver.solve(&prob, &mut z[..free])?;
        self.map_back(x);
        Ok(info)
    }

    /// `x = D (y_p + Z z)`, a joint whose bounds meet at them in the scaled unknowns (held,
    /// it is there to the rounding of the held rows' point; `D·(lb/D)` may be an ulp off
    /// a bound that is not 0).
    fn map_back(&self, x: &mut DVector<f64>) {
        let held = self.held.as_ref().expect("a level with held rows");
        let free = held.space.free();
        for j in 0..self.n {
            let mut y = held.space.point()[j];
            for c in 0..free {
                y += held.space.direction(c)[j] * held.z[c];
            }
            if fixed_by_bounds(self.lb[j], self.ub[j]) {
                y = self.lb[j];
            }
            x[j] = self.d[j] * y;
        }
    }

    /// Solves the filled (scaled) problem and maps the answer back to `x`.
    fn solve_filled(
        &mut self,
        qp: &Qp,
        x: &mut DVector<f64>,
    ) -> Result<fulcrum_dense_qp::SolveInfo, QpError> {
        let n = self.n;
        let mut prob = Problem::new(n, qp.m(), &self.p, &self.q, &self.g, &self.h)
            .with_bounds(&self.lb, &self.ub);
        if self.form == DenseForm::LeastSquares && !self.b.is_empty() {
            prob = prob.with_least_squares(&self.a, &self.b, self.b.len());
        }
        let info = self.solver.solve(&prob, &mut self.y)?;
        for j in 0..n {
            x[j] = self.d[j] * self.y[j];
        }
        Ok(info)
    }
}
