//! Fulcrum's conic QP backend: [`ClarabelSolver`] implements [`fulcrum_core::Solver`] with
//! the Clarabel interior-point solver, so that a scene can state exact second-order cones
//! (`C_k x + d_k ∈ SOC`), which the dense active-set solver can only approximate by facet
//! polytopes, and so that the dense solver has an independent solver to be checked against.
//!
//! What it is not: it is not the fast path. An interior-point method cannot be warm-started
//! from the last tick (each solve starts from Clarabel's default point and takes 10–15
//! iterations, ≈ 300 µs on the suturing scene), and unlike the dense solver it makes no
//! promise of an allocation-free solve (that is up to Clarabel). It exposes only what [`Qp`]
//! can state: no exponential, power or semidefinite cones.
//!
//! # Mapping
//! Clarabel solves `min ½ x̃ᵀP̃x̃ + q̃ᵀx̃  s.t.  Ã x̃ + s = b̃, s ∈ K`. The rows of `Ã`, in order:
//!
//! | rows | `Ã`, `b̃` | cone |
//! |---|---|---|
//! | least-squares rows (lifted form only) | `[A_ls  −I]`, `b_ls` | zero (equalities) |
//! | each held pair `(a, −a)` of `G` ([`Qp::held_pairs`]) | `a`, `y` (the band's centre) | zero (equalities) |
//! | the other rows `G x ≥ h` | `−G`, `−h` | nonnegative |
//! | finite `lb` only | `−e_i`, `−lb_i` | nonnegative |
//! | finite `ub` only | `e_i`, `ub_i` | nonnegative |
//! | each cone `C_k x + d_k` | `−C_k`, `d_k` | second-order (dim 1: nonnegative) |
//!
//! Every entry of the dense `P` (upper triangle of its symmetric part), `G`, `C` and `A_ls` is
//! stored, explicit zeros included, so the sparsity pattern depends only on the *structure*
//! (n, m, which bounds are finite, the cone dimensions, the number of least-squares rows).
//! The first solve sets Clarabel up; later solves with the same structure overwrite the values
//! in place (`update_P`, `update_q`, `update_A`, `update_b`), which keeps the symbolic
//! factorisation (AMD ordering, elimination tree, KKT maps); a change of structure builds a new
//! Clarabel solver. Presolve (which drops rows) and zero dropping are always off, since either
//! makes Clarabel refuse updates. [`Stats`] counts set-ups and updates and times them. On the
//! corpus (medians) a set-up costs ≈ 25–35 µs, an update ≈ 1–2 µs and the interior-point run
//! ≈ 260–320 µs, so updating in place saves ≈ 10 % a tick and no more: most of the work is
//! the numeric factorisation in every iteration, which no update can spare.
//!
//! # Accuracy on badly conditioned objectives
//! Fulcrum's objectives are `½‖A x − b‖²` with weights that make cond(A) ≈ 1.4·10⁵, so
//! cond(P = AᵀA) ≈ 2·10¹⁰. Two settings matter, both chosen on the evidence of the corpus
//! test (`tests/corpus.rs`: 400 instances, every one within 1e-6 of a certified optimum):
//!
//! - **Equilibration off.** With Clarabel's default Ruiz equilibration the SLU instances come
//!   back `Solved` yet wrong by up to 2·10⁻³ relative (`tests/corpus.rs` keeps an ignored test
//!   that shows it). The stopping test cannot see such an error: Clarabel's dual residual is
//!   `‖Px + q − Ãᵀz‖ / max(1, ‖q‖∞ + ‖x‖ + ‖z‖)`, here ‖q‖∞ ≈ 1.2·10⁴ and λ_min(P) ≈ 1, so at
//!   tol = 1e-8 it lets through an error of ≈ 1.2·10⁻⁴ along the weakest eigenvector, against
//!   max|x| ≈ 0.017. Without equilibration the iterates end far inside that allowance (worst
//!   3·10⁻⁸), with it near its edge. Tighter tolerances do not rescue equilibration (at 1e-10
//!   every SLU instance stops at `AlmostSolved`), and an equilibration would in any case stay
//!   frozen at the first tick's scaling, since Clarabel's updates re-apply the set-up scaling.
//! - **Lifted least squares ([`Objective::LiftedLeastSquares`], the default).** When `qp.ls`
//!   is given, the solver does not use `P = AᵀA` at all: it adds `r = A x − b` as variables
//!   with equality rows and minimises `½‖r‖²`. The KKT system then holds `A` (entries ≈ 10⁵)
//!   instead of `AᵀA` (entries ≈ 10¹⁰): rounding scales with cond(A) rather than cond(A)²
//!   (at `x_ref` of an SLU instance, `Px + q` evaluates to ≈ 10⁻⁸ of pure rounding, the
//!   floor of any test in the Hessian form), and the stopping test is normalised by
//!   ‖b‖∞ ≈ 12 instead of ‖q‖∞ ≈ 1.2·10⁴, so what it lets through along the weakest direction
//!   drops from ≈ 10⁻⁴ to ≈ tol·‖b‖∞/σ_min(A) ≈ 10⁻⁷. On the corpus the worst error goes from
//!   ≈ 3·10⁻⁸ (Hessian form, same settings) to ≈ 1·10⁻⁹, for ≈ 15–20 % more time (12–14 more
//!   unknowns and equality rows). It is the argument that makes the dense solver factor `A` by
//!   QR rather than `AᵀA` by Cholesky. The price: with `ls` present, `qp.p` and `qp.q` are not
//!   read, so they must describe the same objective (as [`Qp`] promises; `Qp::update_from_ls`
//!   makes them so). Without `ls` the Hessian form is used; it too passes the corpus test.
//!
//! Everything else is Clarabel's default. Tolerances stay at 1e-8 (gap, relative gap,
//! feasibility; set explicitly so that a change of Clarabel's defaults does not change ours):
//! 1e-10 gains nothing the corpus needs and already makes some feasible random SOCPs stop at
//! `AlmostSolved`, 1e-12 does so at the rigid tool's degenerate vertex. Static regularisation
//! stays on (the lifted `P̃` has a zero block, so the KKT matrix is quasi-definite only with
//! it), and so does iterative refinement: turning it off was ≈ 40 % faster and as accurate on
//! the corpus, but it is what repairs the regularised factorisation on less kind problems.
//!
//! # Statuses
//! `Solved` → [`SolveStatus::Solved`]; `PrimalInfeasible` and `AlmostPrimalInfeasible` →
//! [`SolveStatus::Infeasible`]; everything else, `AlmostSolved` included (its tolerances,
//! 5·10⁻⁵ to 10⁻⁴, are far too loose for this conditioning), → [`SolveStatus::Failed`].
//! Clarabel's status name is always in [`SolveInfo::detail`]. Infeasibility is detected
//! reliably on moderately weighted problems; in a random probe with weights of 10⁵ on
//! *inconsistent* least-squares rows (objective ≈ 10¹⁰), infeasible problems mostly ended
//! at `MaxIterations`, i.e. `Failed`, rather than `Infeasible`. Data that Clarabel must not see (NaN or
//! infinite entries, `lb = +∞`, `ub = −∞`, inconsistent shapes) is reported as `Failed` with
//! the offending entry, before Clarabel is called; `x` is written only when `Solved`.
//!
//! ```
//! use fulcrum_clarabel::ClarabelSolver;
//! use fulcrum_core::{Qp, SolveStatus, Solver};
//! use nalgebra::{DMatrix, DVector};
//! // min ½‖x − (3, 4)‖²  s.t.  ‖x‖ ≤ 1: the projection (0.6, 0.8) onto the unit disc.
//! let mut qp = Qp::zeros(2, 0, 0, vec![3]);
//! qp.p.fill_with_identity();
//! qp.q.copy_from_slice(&[-3.0, -4.0]);
//! qp.d[0] = 1.0; // (t, v) = (1, x)
//! qp.c[(1, 0)] = 1.0;
//! qp.c[(2, 1)] = 1.0;
//! let mut solver = ClarabelSolver::new();
//! let mut x = DVector::zeros(2);
//! let info = solver.solve(&qp, &mut x);
//! assert_eq!(info.status, SolveStatus::Solved);
//! assert!((x[0] - 0.6).abs() < 1e-7 && (x[1] - 0.8).abs() < 1e-7);
//! ```

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::{Duration, Instant};

use clarabel::algebra::CscMatrix;
/// Clarabel's settings, for [`ClarabelSolver::with_settings`].
pub use clarabel::solver::DefaultSettings;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use fulcrum_core::{Qp, SolveInfo, SolveStatus, Solver};
use nalgebra::{DMatrix, DVector};

/// How the objective is handed to Clarabel (see the crate docs for why lifting is the default).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Objective {
    /// `½ xᵀPx + qᵀx` with `qp.p`, `qp.q` as they are.
    Hessian,
    /// When `qp.ls = Some((A, b))`: the extra variables `r = A x − b` (equality rows) and the
    /// objective `½‖r‖²`; `qp.p`/`qp.q` are then not read. Falls back to `Hessian` without `ls`.
    #[default]
    LiftedLeastSquares,
}

/// Counters and clocks of a [`ClarabelSolver`], to tell set-up from update cost.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Stats {
    /// Solver objects built (first solve, and every change of structure).
    pub setups: usize,
    /// Solves that updated the existing object in place.
    pub updates: usize,
    /// Time of the last set-up (building the sparse data and `DefaultSolver::new`).
    pub last_setup: Duration,
    /// Time of the last in-place update (refilling values and `update_P/q/A/b`).
    pub last_update: Duration,
    /// Time of the last interior-point run (`solve`).
    pub last_solve: Duration,
}

/// Clarabel behind the [`Solver`] trait, set up once and updated in place.
pub struct ClarabelSolver {
    settings: DefaultSettings<f64>,
    objective: Objective,
    prepared: Option<Prepared>,
    stats: Stats,
    /// Row scales of the general rows, then one per cone block (see [`row_scales`]).
    scales: Vec<f64>,
    /// The column-scaled copy of the problem handed to Clarabel (see [`scale_columns`]).
    scaled: Option<Qp>,
    /// Column scales `D` (x = D y).
    col: DVector<f64>,
}

/// What decides the sparsity pattern; a change of any of it forces a new set-up.
#[derive(Debug)]
struct Key {
    n: usize,
    m: usize,
    lb_finite: Vec<bool>,
    ub_finite: Vec<bool>,
    cone_dims: Vec<usize>,
    /// Least-squares rows when lifted, 0 otherwise.
    r: usize,
    held_pairs: usize,
}

struct Prepared {
    key: Key,
    solver: DefaultSolver<f64>,
    p_nz: Vec<f64>,
    q: Vec<f64>,
    a_nz: Vec<f64>,
    b: Vec<f64>,
}

impl Default for ClarabelSolver {
    fn default() -> Self {
        Self::new()
    }
}

impl ClarabelSolver {
    /// The solver with [`ClarabelSolver::default_settings`] and the lifted objective.
    pub fn new() -> Self {
        Self::with_settings(Self::default_settings(), Objective::default())
    }

    /// The solver with other Clarabel settings or objective form. `presolve_enable`,
    /// `input_sparse_dropzeros` and `verbose` are forced off: the first two would stop the
    /// in-place updates, the third would print every solve.
    pub fn with_settings(mut settings: DefaultSettings<f64>, objective: Objective) -> Self {
        // Forced whatever the caller asks: updates in place need the structure untouched.
        settings.presolve_enable = false;
        settings.input_sparse_dropzeros = false;
        settings.verbose = false;
        ClarabelSolver {
            settings,
            objective,
            prepared: None,
            scales: Vec::new(),
            scaled: None,
            col: DVector::zeros(0),
            stats: Stats::default(),
        }
    }

    /// Clarabel's defaults, except equilibration, presolve and printing off and the stopping
    /// tolerances stated explicitly (1e-8); see the crate docs for why.
    pub fn default_settings() -> DefaultSettings<f64> {
        DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            .equilibrate_enable(false)
            .tol_gap_abs(1e-8)
            .tol_gap_rel(1e-8)
            .tol_feas(1e-8)
            .build()
            .expect("every field above has a valid value")
    }

    /// The Clarabel settings in use.
    pub fn settings(&self) -> &DefaultSettings<f64> {
        &self.settings
    }

    /// The objective form in use.
    pub fn objective(&self) -> Objective {
        self.objective
    }

    /// Set-up and update counts and times.
    pub fn stats(&self) -> &Stats {
        &self.stats
    }

    fn key_matches(&self, qp: &Qp, r: usize) -> bool {
        let Some(p) = &self.prepared else {
            return false;
        };
        let k = &p.key;
        k.n == qp.n()
            && k.m == qp.m()
            && k.r == r
            && k.held_pairs == qp.held_pairs
            && k.cone_dims == qp.cone_dims
            && k.lb_finite
                .iter()
                .zip(qp.lb.iter())
                .all(|(f, v)| *f == v.is_finite())
            && k.ub_finite
                .iter()
                .zip(qp.ub.iter())
                .all(|(f, v)| *f == v.is_finite())
    }
}

fn failed(msg: String) -> SolveInfo {
    SolveInfo {
        status: SolveStatus::Failed(msg.clone()),
        iterations: 0,
        detail: msg.into(),
    }
}

fn no_unknowns(qp: &Qp) -> SolveInfo {
    let mut feasible = qp.h.iter().all(|h| *h <= 0.0);
    let mut r0 = 0;
    for &k in &qp.cone_dims {
        let d = qp.d.rows(r0, k);
        r0 += k;
        if k > 0 && d[0] < d.rows(1, k - 1).norm() {
            feasible = false;
        }
    }
    let detail: std::borrow::Cow<'static, str> = "no unknowns: Clarabel not run".into();
    SolveInfo {
        status: if feasible {
            SolveStatus::Solved
        } else {
            SolveStatus::Infeasible
        },
        iterations: 0,
        detail,
    }
}

fn finite_vec(what: &str, v: &DVector<f64>) -> Result<(), String> {
    match v.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(i) => Err(format!("{what}[{i}] = {}", v[i])),
    }
}

fn finite_mat(what: &str, m: &DMatrix<f64>) -> Result<(), String> {
    // Column-major: flat index k is entry (k % rows, k / rows).
    match m.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(k) => {
            let (i, j) = (k % m.nrows(), k / m.nrows());
            Err(format!("{what}[({i}, {j})] = {}", m[(i, j)]))
        }
    }
}

/// Checks shapes and values so that Clarabel only ever sees finite, consistent data.
fn validate(qp: &Qp, x_len: usize) -> Result<(), String> {
    let n = qp.n();
    let m = qp.m();
    let k: usize = qp.cone_dims.iter().sum();
    let shape = |what: &str, got: (usize, usize), want: (usize, usize)| {
        if got == want {
            Ok(())
        } else {
            Err(format!(
                "{what} is {}×{}, expected {}×{}",
                got.0, got.1, want.0, want.1
            ))
        }
    };
    shape("P", qp.p.shape(), (n, n))?;
    shape("G", qp.g.shape(), (m, n))?;
    shape("C", qp.c.shape(), (k, n))?;
    shape("lb", qp.lb.shape(), (n, 1))?;
    shape("ub", qp.ub.shape(), (n, 1))?;
    shape("d", qp.d.shape(), (k, 1))?;
    shape("x", (x_len, 1), (n, 1))?;
    if let Some((a, b)) = &qp.ls {
        shape("A_ls", a.shape(), (b.len(), n))?;
    }
    finite_vec("q", &qp.q)?;
    finite_vec("h", &qp.h)?;
    finite_vec("d", &qp.d)?;
    finite_mat("P", &qp.p)?;
    finite_mat("G", &qp.g)?;
    finite_mat("C", &qp.c)?;
    if let Some((a, b)) = &qp.ls {
        finite_mat("A_ls", a)?;
        finite_vec("b_ls", b)?;
    }
    for i in 0..n {
        let (l, u) = (qp.lb[i], qp.ub[i]);
        if l.is_nan() || l == f64::INFINITY {
            return Err(format!("lb[{i}] = {l}"));
        }
        if u.is_nan() || u == f64::NEG_INFINITY {
            return Err(format!("ub[{i}] = {u}"));
        }
    }
    Ok(())
}

/// The general rows of `qp` split as Clarabel sees them: `(free, held)`, the `free` rows of
/// `G` taken as inequalities and the `held` pairs after them as one equality each.
fn split_rows(qp: &Qp) -> (usize, usize) {
    let held = qp.held_pairs.min(qp.m() / 2);
    (qp.m() - 2 * held, held)
}

/// Row layout of Clarabel's `A`: [least-squares equalities r][held equalities][free G rows]
/// [finite lb][finite ub][cones]. Walks the entries column by column, rows ascending (CSC
/// order), calling `f(col, row, value)`.
///
/// A held pair `(a, −a)` with `h = (y − τ, −(y + τ))` becomes the one row `a·x = y`: the
/// band it states is τ = 10⁻⁸·max(1, ‖y‖∞) wide, narrower than the interior-point method's
/// own feasibility tolerance, and an interior point inside it barely exists. Held as
/// inequalities, levels 2-3 of `tasks/bench/levels_*_clarabel.toml` violated their held rows
/// by 10⁻⁵ of their size and failed the row check from tick 182 on; as equalities they hold.
fn a_entries(qp: &Qp, r: usize, scales: &[f64], mut f: impl FnMut(usize, usize, f64)) {
    let n = qp.n();
    let (m, held) = split_rows(qp);
    let n_lb = qp.lb.iter().filter(|v| v.is_finite()).count();
    let n_ub = qp.ub.iter().filter(|v| v.is_finite()).count();
    let g0 = r + held;
    let (mut lb_row, mut ub_row) = (g0 + m, g0 + m + n_lb);
    let cone_row = g0 + m + n_lb + n_ub;
    for j in 0..n {
        if let (true, Some((a, _))) = (r > 0, &qp.ls) {
            for i in 0..r {
                f(j, i, a[(i, j)]);
            }
        }
        for k in 0..held {
            let i = m + 2 * k;
            f(j, r + k, qp.g[(i, j)] * scales[i]);
        }
        for i in 0..m {
            f(j, g0 + i, -qp.g[(i, j)] * scales[i]);
        }
        if qp.lb[j].is_finite() {
            f(j, lb_row, -1.0);
            lb_row += 1;
        }
        if qp.ub[j].is_finite() {
            f(j, ub_row, 1.0);
            ub_row += 1;
        }
        let mut i = 0;
        for (k, &dim) in qp.cone_dims.iter().enumerate() {
            for _ in 0..dim {
                f(j, cone_row + i, -qp.c[(i, j)] * scales[m + k]);
                i += 1;
            }
        }
    }
    // The lifted residual columns: A x − r = b.
    for i in 0..r {
        f(n + i, i, -1.0);
    }
}

fn b_fill(qp: &Qp, r: usize, scales: &[f64], b: &mut [f64]) {
    let mut k = 0;
    let mut put = |v: f64| {
        b[k] = v;
        k += 1;
    };
    if let (true, Some((_, bl))) = (r > 0, &qp.ls) {
        bl.iter().for_each(|v| put(*v));
    }
    let (m, held) = split_rows(qp);
    for k in 0..held {
        let i = m + 2 * k;
        // The band's centre: h = y − τ and h' = −(y + τ) give y = (h − h')/2.
        put(0.5 * (qp.h[i] - qp.h[i + 1]) * scales[i]);
    }
    qp.h.iter()
        .zip(scales)
        .take(m)
        .for_each(|(v, s)| put(-v * s));
    qp.lb.iter().filter(|v| v.is_finite()).for_each(|v| put(-v));
    qp.ub.iter().filter(|v| v.is_finite()).for_each(|v| put(*v));
    let mut i = 0;
    for (k, &dim) in qp.cone_dims.iter().enumerate() {
        for _ in 0..dim {
            put(qp.d[i] * scales[qp.m() + k]);
            i += 1;
        }
    }
}

/// Scales every general row `g_i x ≥ h_i` by `1/‖g_i‖∞` and every cone block by
/// `1/‖C_k‖∞` (a positive multiple of a cone member is a member), into `out`
/// (no allocation once its capacity is reached). Neither changes the feasible set, but it
/// makes Clarabel's absolute feasibility tolerance mean the same thing whatever the units
/// of the rows: in SI the paper's sphere rows are of order 1e-3 m/s, and unscaled they were
/// "feasible" while violated by a few per cent of their own size.
fn row_scales(qp: &Qp, out: &mut Vec<f64>) {
    out.clear();
    let inv = |norm: f64| {
        if norm > 0.0 && norm.is_finite() {
            1.0 / norm
        } else {
            1.0
        }
    };
    for i in 0..qp.m() {
        out.push(inv(qp.g.row(i).amax()));
    }
    let mut r0 = 0;
    for &dim in &qp.cone_dims {
        out.push(inv(qp.c.rows(r0, dim).amax()));
        r0 += dim;
    }
}

/// Upper triangle of the Hessian, every entry kept. It is taken from the symmetric part of
/// `qp.p`, which is what `½ xᵀPx` means, so a P that is symmetric only up to rounding loses
/// nothing to the choice of triangle. In the lifted form it is `blockdiag(0, I_r)`.
fn p_entries(qp: &Qp, r: usize, mut f: impl FnMut(usize, usize, f64)) {
    let n = qp.n();
    if r > 0 {
        for i in 0..r {
            f(n + i, n + i, 1.0);
        }
        return;
    }
    for j in 0..n {
        for i in 0..=j {
            f(j, i, 0.5 * (qp.p[(i, j)] + qp.p[(j, i)]));
        }
    }
}

fn q_fill(qp: &Qp, r: usize, q: &mut [f64]) {
    if r > 0 {
        q.iter_mut().for_each(|v| *v = 0.0);
    } else {
        q.copy_from_slice(qp.q.as_slice());
    }
}

fn csc(
    rows: usize,
    cols: usize,
    entries: impl FnOnce(&mut dyn FnMut(usize, usize, f64)),
) -> CscMatrix<f64> {
    let mut colptr = vec![0usize; cols + 1];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    entries(&mut |j, i, v| {
        colptr[j + 1] += 1;
        rowval.push(i);
        nzval.push(v);
    });
    for j in 0..cols {
        colptr[j + 1] += colptr[j];
    }
    CscMatrix::new(rows, cols, colptr, rowval, nzval)
}

impl ClarabelSolver {
    fn lifted_rows(&self, qp: &Qp) -> usize {
        match (self.objective, &qp.ls) {
            (Objective::LiftedLeastSquares, Some((a, _))) => a.nrows(),
            _ => 0,
        }
    }

    fn setup(&mut self, qp: &Qp, r: usize) -> Result<(), String> {
        let t0 = Instant::now();
        let n = qp.n();
        let nv = n + r;
        let key = Key {
            n,
            m: qp.m(),
            lb_finite: qp.lb.iter().map(|v| v.is_finite()).collect(),
            ub_finite: qp.ub.iter().map(|v| v.is_finite()).collect(),
            cone_dims: qp.cone_dims.clone(),
            r,
            held_pairs: qp.held_pairs,
        };
        let n_lb = key.lb_finite.iter().filter(|f| **f).count();
        let n_ub = key.ub_finite.iter().filter(|f| **f).count();
        // A held pair is one row (an equality) instead of two.
        let (m_free, held) = split_rows(qp);
        let rows = r + held + m_free + n_lb + n_ub + qp.c.nrows();
        let p = csc(nv, nv, |f| p_entries(qp, r, f));
        row_scales(qp, &mut self.scales);
        let a = csc(rows, nv, |f| a_entries(qp, r, &self.scales, f));
        let mut q = vec![0.0; nv];
        q_fill(qp, r, &mut q);
        let mut b = vec![0.0; rows];
        b_fill(qp, r, &self.scales, &mut b);
        let mut cones = Vec::new();
        if r + held > 0 {
            cones.push(SupportedConeT::ZeroConeT(r + held));
        }
        if m_free + n_lb + n_ub > 0 {
            cones.push(SupportedConeT::NonnegativeConeT(m_free + n_lb + n_ub));
        }
        for &k in &key.cone_dims {
            match k {
                0 => {}
                // A 1-dimensional "cone" t ≥ ‖∅‖ is t ≥ 0; Clarabel's SOC asserts dim ≥ 2.
                1 => cones.push(SupportedConeT::NonnegativeConeT(1)),
                k => cones.push(SupportedConeT::SecondOrderConeT(k)),
            }
        }
        let solver = DefaultSolver::new(&p, &q, &a, &b, &cones, self.settings.clone())
            .map_err(|e| format!("clarabel set-up: {e}"))?;
        self.prepared = Some(Prepared {
            key,
            solver,
            p_nz: p.nzval,
            q,
            a_nz: a.nzval,
            b,
        });
        self.stats.setups += 1;
        self.stats.last_setup = t0.elapsed();
        Ok(())
    }

    fn update(&mut self, qp: &Qp, r: usize) -> Result<(), String> {
        let t0 = Instant::now();
        row_scales(qp, &mut self.scales);
        let pr = self.prepared.as_mut().expect("update after set-up");
        // The same walks as at set-up, over the same structure, so the k-th value lands in
        // the k-th stored entry; only values are written, nothing is allocated.
        let mut k = 0;
        p_entries(qp, r, |_, _, v| {
            pr.p_nz[k] = v;
            k += 1;
        });
        let mut k = 0;
        a_entries(qp, r, &self.scales, |_, _, v| {
            pr.a_nz[k] = v;
            k += 1;
        });
        q_fill(qp, r, &mut pr.q);
        b_fill(qp, r, &self.scales, &mut pr.b);
        let s = &mut pr.solver;
        let e = |e| format!("clarabel update: {e}");
        s.update_P(&pr.p_nz).map_err(e)?;
        s.update_q(&pr.q).map_err(e)?;
        s.update_A(&pr.a_nz).map_err(e)?;
        s.update_b(&pr.b).map_err(e)?;
        self.stats.updates += 1;
        self.stats.last_update = t0.elapsed();
        Ok(())
    }
}

impl Solver for ClarabelSolver {
    fn name(&self) -> &'static str {
        "clarabel"
    }

    fn supports_cones(&self) -> bool {
        true
    }

    fn set_iteration_limit(&mut self, iterations: usize) {
        let limit = u32::try_from(iterations).unwrap_or(u32::MAX);
        if self.settings.max_iter != limit {
            self.settings.max_iter = limit;
            self.prepared = None;
        }
    }

    fn set_time_limit(&mut self, seconds: f64) {
        let limit = if seconds > 0.0 {
            seconds
        } else {
            f64::INFINITY
        };
        if self.settings.time_limit != limit {
            self.settings.time_limit = limit;
            // Clarabel keeps its settings private once built: the next solve sets up anew.
            self.prepared = None;
        }
    }

    fn solve(&mut self, qp: &Qp, x: &mut DVector<f64>) -> SolveInfo {
        if let Err(msg) = validate(qp, x.len()) {
            return failed(msg);
        }
        if qp.n() == 0 {
            // Clarabel's LDL indexes past an empty KKT matrix; with nothing to choose, only the
            // constant rows (0 ≥ h, d ∈ SOC) decide.
            return no_unknowns(qp);
        }
        // Clarabel works on the column-scaled problem; the answer is mapped back below.
        let mut scaled = self
            .scaled
            .take()
            .filter(|s| same_shape(s, qp))
            .unwrap_or_else(|| qp.clone());
        if self.col.len() != qp.n() {
            self.col = DVector::zeros(qp.n());
        }
        scale_columns(qp, &mut scaled, &mut self.col);
        let result = self.solve_scaled(&scaled, x);
        self.scaled = Some(scaled);
        if result.status == SolveStatus::Solved {
            x.component_mul_assign(&self.col);
        }
        result
    }
}

/// True when `a` and `b` have the same dimensions (so `a` can be refilled from `b`).
fn same_shape(a: &Qp, b: &Qp) -> bool {
    a.p.shape() == b.p.shape()
        && a.g.shape() == b.g.shape()
        && a.c.shape() == b.c.shape()
        && a.cone_dims == b.cone_dims
        && a.ls.as_ref().map(|(m, _)| m.shape()) == b.ls.as_ref().map(|(m, _)| m.shape())
}

/// Writes into `out` the problem in scaled unknowns `y = D⁻¹ x`, with `D_j = 1/‖A_ls[:, j]‖₂`
/// (or `1/√P_jj` without least-squares rows): every column of the objective then has unit
/// norm. The argmin is the same point; only the units of the unknowns change. This matters
/// in SI: a prismatic joint's column is 10³ times a revolute one's (m/s against rad/s), and
/// unscaled, Clarabel's answers at the rigid tool's degenerate vertex were off by 1e-6
/// relative, enough to violate the active sphere rows measurably. No allocation once `out`
/// has the right shape.
///
/// The held rows of higher priority levels ([`Qp::held_pairs`]) count as objective rows
/// here: they are the objectives of the levels above, now held. Scaled by the level's own
/// rows alone, a lower level whose objective is small (minimal motion, 10⁻³ s/rad) got
/// unknowns of order 10⁻⁶, and Clarabel's absolute tolerances then let the held suture rows
/// drift by 10⁻⁴ of their size (`levels_2_clarabel`: every tick refused by the row check);
/// with them the held rows hold to 10⁻¹⁶.
fn scale_columns(qp: &Qp, out: &mut Qp, d: &mut DVector<f64>) {
    let n = qp.n();
    let (m_free, held) = split_rows(qp);
    for j in 0..n {
        let own = match &qp.ls {
            Some((a, _)) => a.column(j).norm_squared(),
            None => qp.p[(j, j)].max(0.0),
        };
        let above: f64 = (0..held).map(|k| qp.g[(m_free + 2 * k, j)].powi(2)).sum();
        let norm = (own + above).sqrt();
        d[j] = if norm > 0.0 && norm.is_finite() {
            1.0 / norm
        } else {
            1.0
        };
    }
    for j in 0..n {
        for i in 0..n {
            out.p[(i, j)] = d[i] * qp.p[(i, j)] * d[j];
        }
        out.q[j] = d[j] * qp.q[j];
        out.lb[j] = qp.lb[j] / d[j];
        out.ub[j] = qp.ub[j] / d[j];
        for i in 0..qp.m() {
            out.g[(i, j)] = qp.g[(i, j)] * d[j];
        }
        for i in 0..qp.c.nrows() {
            out.c[(i, j)] = qp.c[(i, j)] * d[j];
        }
    }
    out.h.copy_from(&qp.h);
    out.held_pairs = qp.held_pairs;
    out.d.copy_from(&qp.d);
    if let (Some((a, b)), Some((ao, bo))) = (&qp.ls, &mut out.ls) {
        for j in 0..n {
            for i in 0..a.nrows() {
                ao[(i, j)] = a[(i, j)] * d[j];
            }
        }
        bo.copy_from(b);
    }
}

impl ClarabelSolver {
    fn solve_scaled(&mut self, qp: &Qp, x: &mut DVector<f64>) -> SolveInfo {
        let r = self.lifted_rows(qp);
        // Validated data should never make Clarabel panic; should it still, the panic is turned
        // into `Failed` and the half-updated Clarabel object is dropped (rebuilt next solve).
        let run = catch_unwind(AssertUnwindSafe(|| {
            if self.key_matches(qp, r) {
                self.update(qp, r)?;
            } else {
                self.setup(qp, r)?;
            }
            let pr = self.prepared.as_mut().expect("prepared above");
            let t0 = Instant::now();
            pr.solver.solve();
            self.stats.last_solve = t0.elapsed();
            Ok::<_, String>(())
        }));
        let msg = match run {
            Ok(Ok(())) => None,
            Ok(Err(msg)) => Some(msg),
            Err(panic) => Some(format!(
                "clarabel panicked: {}",
                panic
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| panic.downcast_ref::<String>().cloned())
                    .unwrap_or_default()
            )),
        };
        if let Some(msg) = msg {
            self.prepared = None;
            return failed(msg);
        }
        let sol = &self
            .prepared
            .as_ref()
            .expect("prepared above")
            .solver
            .solution;
        let detail = status_name(sol.status);
        let status = match sol.status {
            SolverStatus::Solved => SolveStatus::Solved,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                SolveStatus::Infeasible
            }
            _ => SolveStatus::Failed(detail.to_string()),
        };
        if status == SolveStatus::Solved {
            x.copy_from_slice(&sol.x[..qp.n()]);
        }
        SolveInfo {
            status,
            iterations: sol.iterations as usize,
            detail,
        }
    }
}

/// Clarabel's status as a static name (so that a solve's report does not allocate).
fn status_name(s: SolverStatus) -> std::borrow::Cow<'static, str> {
    match s {
        SolverStatus::Solved => "Solved".into(),
        SolverStatus::PrimalInfeasible => "PrimalInfeasible".into(),
        SolverStatus::DualInfeasible => "DualInfeasible".into(),
        SolverStatus::AlmostSolved => "AlmostSolved".into(),
        SolverStatus::AlmostPrimalInfeasible => "AlmostPrimalInfeasible".into(),
        SolverStatus::AlmostDualInfeasible => "AlmostDualInfeasible".into(),
        SolverStatus::MaxIterations => "MaxIterations".into(),
        SolverStatus::MaxTime => "MaxTime".into(),
        SolverStatus::NumericalError => "NumericalError".into(),
        SolverStatus::InsufficientProgress => "InsufficientProgress".into(),
        other => format!("{other:?}").into(),
    }
}
