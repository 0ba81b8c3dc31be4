//! The Goldfarb–Idnani dual active-set method with a warm start.
//!
//! Notation (as in Goldfarb & Idnani 1983): constraints are nₖᵀx ≥ bₖ; the
//! working set W has normals N (n×q). With P = L Lᵀ and the QR factorisation
//! L⁻¹N = Q [R; 0], the solver keeps J = L⁻ᵀQ (n×n, by columns) and R (q×q,
//! upper triangular, by columns). Then for the equality-constrained problem on
//! W: P⁻¹N = J₁R, NᵀP⁻¹N = RᵀR, and for a new constraint p with d = Jᵀnₚ the
//! primal step direction is z = J₂d₂ and the multipliers of W change by
//! −t·R⁻¹d₁. Every working-set change costs O(n²); a feasibility scan of all
//! rows costs O(m·n) and is what the warm start saves.
//!
//! Warm start: the previous solve's working set is rebuilt for the new data
//! by one Householder QR of L⁻¹N (J is formed from it only if needed), its
//! equality-constrained problem is solved, members with negative multipliers
//! are dropped (the dual method needs a dual-feasible start), and the usual
//! iteration continues from there. On a tick where the old set is still
//! optimal that is the whole solve: factor, rebuild, one scan, KKT check.
//!
//! Constraint indices are unified: 0..m are the rows of G, m..m+n the lower
//! bounds (normal eⱼ, right-hand side lbⱼ), m+n..m+2n the upper bounds
//! (normal −eⱼ, right-hand side −ubⱼ).

use crate::linalg::{
    apply_qt, axpy, cholesky, dot, givens, householder_qr, invert_l, rotate, slacks, solve_l,
    solve_lt, FactorError,
};
use crate::{Constraint, Problem, QpError, Settings, SolveInfo};

/// The number of unknowns, either known at compile time or not.
///
/// The solver's inner loops are all short (length n ≤ 10 or so for the
/// robots this serves), so loop and bounds-check overhead, not arithmetic,
/// dominates them; with n a constant LLVM unrolls them (measured: 12–21 %
/// of the solve time on the corpus). `solve` dispatches common sizes to
/// [`Fixed`] instantiations and everything else to [`Dynamic`]; both run the
/// same code in the same floating-point order.
trait Dim: Copy {
    fn n(self) -> usize;
}

#[derive(Clone, Copy)]
struct Fixed<const N: usize>;

impl<const N: usize> Dim for Fixed<N> {
    #[inline(always)]
    fn n(self) -> usize {
        N
    }
}

#[derive(Clone, Copy)]
struct Dynamic(usize);

impl Dim for Dynamic {
    #[inline(always)]
    fn n(self) -> usize {
        self.0
    }
}

/// A blocked violated constraint p (dependent on the working set, no
/// multiplier to release) gives the Farkas combination ρ = nₚ − Σ rⱼnⱼ with
/// rⱼ ≤ 0: every feasible point x′ has ρᵀ(x′ − x) ≥ −sₚ, so lies at least
/// −sₚ/‖ρ‖₁ away (∞-norm). Infeasibility is declared when that distance
/// exceeds FAR·(1 + ‖x‖∞), or when ρ is at rounding level (relative to the
/// magnitudes it is made of); otherwise the dependence was only a near one
/// and the (long) primal step is taken, which is what exact arithmetic does.
const FAR: f64 = 1e9;
const CERTIFICATE_NOISE: f64 = 1e-12;

/// Identifies a problem shape for which a stored working set means something.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct ShapeKey {
    n: usize,
    m: usize,
    lower: bool,
    upper: bool,
}

/// Identifies the matrix the current factor came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct FactorKey {
    ls: bool,
    n: usize,
    r: usize,
}

/// A reusable solver workspace: everything a solve needs is allocated by
/// [`DenseQp::new`], and the working set of the last successful solve is kept
/// as the next solve's warm start.
#[derive(Debug, Clone)]
pub struct DenseQp {
    n_max: usize,
    m_max: usize,
    r_max: usize,
    settings: Settings,

    // Shape of the problem being solved.
    n: usize,
    m: usize,

    // Factor of the Hessian: L (row-major lower), 1/Lᵢᵢ, and for the
    // least-squares form the Householder data so a new b can reuse it.
    l: Vec<f64>,
    inv_diag: Vec<f64>,
    qr_work: Vec<f64>,
    tau: Vec<f64>,
    qtb: Vec<f64>,
    /// Copy of the P or A that `l` is the factor of (bit-compared next time).
    fact_src: Vec<f64>,
    fact_key: Option<FactorKey>,
    /// Unconstrained minimiser −P⁻¹q, and its 2-norm.
    x0: Vec<f64>,
    x0norm: f64,

    // Working set.
    /// J by columns: column c is `jt[c*n..(c+1)*n]`.
    jt: Vec<f64>,
    /// J is valid for the current working set.
    j_ready: bool,
    /// The warm start's Q is held as Householder reflectors (column c of
    /// `hv` below the diagonal, scale `htau[c]`) and J is not formed yet:
    /// if the old working set is still optimal it never will be.
    hh_pending: bool,
    hv: Vec<f64>,
    htau: Vec<f64>,
    /// The warm start's V = L⁻¹N, column c for working-set entry c (kept
    /// while `hh_pending`): with V = Q₁R, J₁w = L⁻ᵀQ₁w = L⁻ᵀV(R⁻¹w) =
    /// L⁻ᵀVu, one matrix-vector product where applying the reflectors is a
    /// chain of q dependent steps.
    vcols: Vec<f64>,
    /// R by columns: column c is `rr[c*n..c*n+c+1]`.
    rr: Vec<f64>,
    /// 1/R_cc: the triangular solves with R are serial chains, and a
    /// multiply is a third of a divide's latency.
    rinv: Vec<f64>,
    nact: usize,
    act: Vec<usize>,
    mult: Vec<f64>,
    /// bₖ − nₖᵀx0 for the working set, for the equality-constrained solve.
    bx0: Vec<f64>,
    is_active: Vec<bool>,

    // Iterate and scratch.
    x: Vec<f64>,
    /// Slacks of the general rows from the last scan.
    slk: Vec<f64>,
    d: Vec<f64>,
    r: Vec<f64>,
    w: Vec<f64>,
    s1: Vec<f64>,
    s2: Vec<f64>,

    // Row norms of G, computed only for rows that come out negative in a
    // scan; `norm_gen[i] == gen` marks a value computed in this solve.
    norm: Vec<f64>,
    norm_gen: Vec<u32>,
    gen: u32,

    // Warm start: the last successful working set and the shape it is for.
    warm: Vec<usize>,
    warm_len: usize,
    warm_key: Option<ShapeKey>,

    // Scratch of the multipliers' re-solve (`resolve_multipliers`), allocated once.
    ms_n: Vec<f64>,
    ms_work: Vec<f64>,
    ms_tau: Vec<f64>,
    ms_b: Vec<f64>,
    ms_l: Vec<f64>,
    ms_inv: Vec<f64>,

    // Per-solve counters.
    iterations: usize,
    full_scans: usize,
    /// The last KKT check found the multipliers' terms above [`CANCELLATION`] times the
    /// gradient's: stationarity held only by large multipliers cancelling.
    cancelled: bool,
}

/// Right-hand side bₖ of constraint k.
#[inline(always)]
fn rhs(prob: &Problem, n: usize, k: usize) -> f64 {
    let m = prob.m;
    if k < m {
        prob.h[k]
    } else if k < m + n {
        prob.lb[k - m]
    } else {
        -prob.ub[k - m - n]
    }
}

/// nₖᵀv.
#[inline(always)]
fn normal_dot(prob: &Problem, n: usize, k: usize, v: &[f64]) -> f64 {
    let m = prob.m;
    if k < m {
        dot(&prob.g[k * n..(k + 1) * n], &v[..n])
    } else if k < m + n {
        v[k - m]
    } else {
        -v[k - m - n]
    }
}

/// Σᵢ |nₖ,ᵢ vᵢ|: the terms of nₖᵀv.
#[inline(always)]
fn normal_dot_abs(prob: &Problem, n: usize, k: usize, v: &[f64]) -> f64 {
    let m = prob.m;
    if k < m {
        dot_abs(&prob.g[k * n..(k + 1) * n], &v[..n])
    } else {
        v[(k - m) % n].abs()
    }
}

/// Entry i of the normal nₖ.
#[inline(always)]
fn normal_entry(prob: &Problem, n: usize, k: usize, i: usize) -> f64 {
    let m = prob.m;
    if k < m {
        prob.g[k * n + i]
    } else if k < m + n {
        f64::from(u8::from(k - m == i))
    } else {
        -f64::from(u8::from(k - m - n == i))
    }
}

/// Slack nₖᵀx − bₖ (written so that a bound's slack is computed exactly).
#[inline(always)]
fn slack(prob: &Problem, n: usize, k: usize, x: &[f64]) -> f64 {
    let m = prob.m;
    if k < m {
        dot(&prob.g[k * n..(k + 1) * n], &x[..n]) - prob.h[k]
    } else if k < m + n {
        x[k - m] - prob.lb[k - m]
    } else {
        prob.ub[k - m - n] - x[k - m - n]
    }
}

impl DenseQp {
    /// A workspace for problems with up to `n_max` unknowns, `m_max` general
    /// rows and (least-squares form) `r_max` rows of A; bounds need no
    /// capacity of their own. All memory the solver will ever use is
    /// allocated here.
    pub fn new(n_max: usize, m_max: usize, r_max: usize) -> Self {
        Self::with_settings(n_max, m_max, r_max, Settings::default())
    }

    /// As [`DenseQp::new`], with non-default tolerances.
    pub fn with_settings(n_max: usize, m_max: usize, r_max: usize, settings: Settings) -> Self {
        let nn = n_max * n_max;
        let total = m_max + 2 * n_max;
        DenseQp {
            n_max,
            m_max,
            r_max,
            settings,
            n: 0,
            m: 0,
            l: vec![0.0; nn],
            inv_diag: vec![0.0; n_max],
            qr_work: vec![0.0; r_max * n_max],
            tau: vec![0.0; n_max],
            qtb: vec![0.0; r_max],
            fact_src: vec![0.0; nn.max(r_max * n_max)],
            fact_key: None,
            x0: vec![0.0; n_max],
            x0norm: 0.0,
            jt: vec![0.0; nn],
            j_ready: false,
            hh_pending: false,
            hv: vec![0.0; nn],
            htau: vec![0.0; n_max],
            vcols: vec![0.0; nn],
            rr: vec![0.0; nn],
            rinv: vec![0.0; n_max],
            nact: 0,
            act: vec![0; n_max],
            mult: vec![0.0; n_max],
            bx0: vec![0.0; n_max],
            is_active: vec![false; total],
            x: vec![0.0; n_max],
            slk: vec![0.0; m_max],
            d: vec![0.0; n_max],
            r: vec![0.0; n_max],
            w: vec![0.0; n_max],
            s1: vec![0.0; n_max],
            s2: vec![0.0; n_max],
            norm: vec![0.0; m_max],
            norm_gen: vec![0; m_max],
            gen: 0,
            warm: vec![0; n_max],
            warm_len: 0,
            warm_key: None,
            ms_n: vec![0.0; nn],
            ms_work: vec![0.0; nn],
            ms_tau: vec![0.0; n_max],
            ms_b: vec![0.0; n_max],
            ms_l: vec![0.0; nn],
            ms_inv: vec![0.0; n_max],
            iterations: 0,
            full_scans: 0,
            cancelled: false,
        }
    }

    /// The tolerances in use.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// Change tolerances; takes effect at the next solve.
    pub fn settings_mut(&mut self) -> &mut Settings {
        &mut self.settings
    }

    /// Forget the stored working set: the next solve starts cold. (The
    /// Hessian factor cache stays; it is only ever reused for bit-identical
    /// data.)
    pub fn reset_warm_start(&mut self) {
        self.warm_key = None;
        self.warm_len = 0;
    }

    /// The squared diagonal of the last factorization (`P = L Lᵀ`, or `Rᵀ` of A's QR in
    /// least-squares form): pivot k is `L_kk²`, which over `P_kk` tells how much of
    /// column k the others leave (1: orthogonal to them; near 0: dependent). Empty before
    /// a factorization. A caller that scaled P to a unit diagonal reads the ratios
    /// directly; the solver refuses only pivots below n·ε of their diagonal, so a Hessian
    /// singular to rounding can pass with a pivot of 10⁻¹⁴.
    pub fn pivots(&self) -> impl Iterator<Item = f64> + '_ {
        let n = self.fact_key.map_or(0, |k| k.n);
        (0..n).map(move |k| self.l[k * n + k] * self.l[k * n + k])
    }

    /// `v ← −P⁻¹v` with the last factorization of P (Hessian form; `false`, v untouched,
    /// if there is none or it was of least-squares form, or v is not n long): the step
    /// from a point with gradient `v` to the unconstrained minimiser, in the same order of
    /// operations as the solver's own `x0 = −P⁻¹q`. For a caller refining an answer at
    /// which no constraint is active, without a second solve.
    pub fn newton_step(&self, v: &mut [f64]) -> bool {
        let Some(key) = self.fact_key.filter(|k| !k.ls) else {
            return false;
        };
        let n = key.n;
        if v.len() != n {
            return false;
        }
        v.iter_mut().for_each(|e| *e = -*e);
        solve_l(&self.l[..n * n], &self.inv_diag[..n], n, v);
        solve_lt(&self.l[..n * n], &self.inv_diag[..n], n, v);
        true
    }

    /// The working set of the last successful solve with its multipliers
    /// (all ≥ 0): these constraints hold with equality at the answer and
    /// certify it. Meaningless after an error.
    pub fn active_set(&self) -> impl Iterator<Item = (Constraint, f64)> + '_ {
        self.act[..self.nact]
            .iter()
            .zip(&self.mult[..self.nact])
            .map(move |(&k, &u)| (self.constraint(k), u))
    }

    fn constraint(&self, k: usize) -> Constraint {
        if k < self.m {
            Constraint::Row(k)
        } else if k < self.m + self.n {
            Constraint::Lower(k - self.m)
        } else {
            Constraint::Upper(k - self.m - self.n)
        }
    }

    /// Solve `prob`, writing the minimiser into `x` (length n).
    ///
    /// Starts from the previous successful solve's working set when the
    /// problem has the same shape (n, m and which bounds are present), and
    /// falls back to a cold start when that attempt fails for any reason.
    /// Performs no heap allocation.
    pub fn solve(&mut self, prob: &Problem, x: &mut [f64]) -> Result<SolveInfo, QpError> {
        let out = self.solve_impl(prob, x);
        if out.is_err() {
            self.warm_key = None;
            self.warm_len = 0;
            self.clear_working_set();
        }
        out
    }

    fn solve_impl(&mut self, prob: &Problem, x: &mut [f64]) -> Result<SolveInfo, QpError> {
        self.check_input(prob, x)?;
        match prob.n {
            3 => self.solve_dim(Fixed::<3>, prob, x),
            4 => self.solve_dim(Fixed::<4>, prob, x),
            5 => self.solve_dim(Fixed::<5>, prob, x),
            6 => self.solve_dim(Fixed::<6>, prob, x),
            7 => self.solve_dim(Fixed::<7>, prob, x),
            8 => self.solve_dim(Fixed::<8>, prob, x),
            9 => self.solve_dim(Fixed::<9>, prob, x),
            10 => self.solve_dim(Fixed::<10>, prob, x),
            n => self.solve_dim(Dynamic(n), prob, x),
        }
    }

    fn solve_dim<D: Dim>(
        &mut self,
        dim: D,
        prob: &Problem,
        x: &mut [f64],
    ) -> Result<SolveInfo, QpError> {
        let n = dim.n();
        self.n = n;
        self.m = prob.m;
        let factor_reused = self.factor(dim, prob)?;

        self.gen = self.gen.wrapping_add(1);
        if self.gen == 0 {
            // Wrapped after 2³² solves: stale marks could now look current.
            self.norm_gen.iter_mut().for_each(|g| *g = 0);
            self.gen = 1;
        }
        self.iterations = 0;
        self.full_scans = 0;

        let key = ShapeKey {
            n,
            m: prob.m,
            lower: !prob.lb.is_empty(),
            upper: !prob.ub.is_empty(),
        };
        let warm = self.warm_key == Some(key);
        let mut cold_fallback = false;
        let stationarity = if warm {
            match self.attempt(dim, prob, true) {
                Ok(s) if !self.cancelled => s,
                _ => {
                    // Whatever went wrong from the old working set (an
                    // iteration limit, a doubtful infeasibility verdict, a
                    // failed KKT check, multipliers that cancel), a cold
                    // start is the arbiter.
                    cold_fallback = true;
                    self.attempt(dim, prob, false)?
                }
            }
        } else {
            self.attempt(dim, prob, false)?
        };

        x[..n].copy_from_slice(&self.x[..n]);
        self.warm[..self.nact].copy_from_slice(&self.act[..self.nact]);
        self.warm_len = self.nact;
        self.warm_key = Some(key);
        Ok(SolveInfo {
            iterations: self.iterations,
            active_set_size: self.nact,
            warm,
            cold_fallback,
            factor_reused,
            full_scans: self.full_scans,
            stationarity,
        })
    }

    /// Sizes, capacities, and the bounds (cheap O(n) checks up front; NaNs in
    /// the big arrays are caught where they surface, at no cost when absent).
    fn check_input(&self, prob: &Problem, x: &[f64]) -> Result<(), QpError> {
        self.check_sizes(prob, x)?;
        check_bounds(prob)
    }

    /// Every slice's length and the workspace's capacity.
    fn check_sizes(&self, prob: &Problem, x: &[f64]) -> Result<(), QpError> {
        let (n, m) = (prob.n, prob.m);
        let len = |what, expected: usize, got: usize| {
            if expected == got {
                Ok(())
            } else {
                Err(QpError::InvalidInput {
                    what,
                    expected,
                    got,
                })
            }
        };
        if n == 0 {
            return Err(QpError::InvalidInput {
                what: "n",
                expected: 1,
                got: 0,
            });
        }
        let cap = |what, needed: usize, capacity: usize| {
            if needed <= capacity {
                Ok(())
            } else {
                Err(QpError::Capacity {
                    what,
                    needed,
                    capacity,
                })
            }
        };
        cap("n", n, self.n_max)?;
        cap("m", m, self.m_max)?;
        match prob.ls {
            Some(ls) => {
                cap("ls.r", ls.r, self.r_max)?;
                if ls.r < n {
                    return Err(QpError::InvalidInput {
                        what: "ls.r (rows of A, must be >= n)",
                        expected: n,
                        got: ls.r,
                    });
                }
                len("ls.a", ls.r * n, ls.a.len())?;
                len("ls.b", ls.r, ls.b.len())?;
            }
            None => {
                len("p", n * n, prob.p.len())?;
                len("q", n, prob.q.len())?;
            }
        }
        len("g", m * n, prob.g.len())?;
        len("h", m, prob.h.len())?;
        len("x", n, x.len())?;
        if !prob.lb.is_empty() {
            len("lb", n, prob.lb.len())?;
        }
        if !prob.ub.is_empty() {
            len("ub", n, prob.ub.len())?;
        }
        Ok(())
    }

    /// Factor the Hessian (or reuse the factor) and compute x0 = −P⁻¹q.
    /// Returns whether the factor was reused.
    fn factor<D: Dim>(&mut self, dim: D, prob: &Problem) -> Result<bool, QpError> {
        let n = dim.n();
        let reused;
        match prob.ls {
            Some(ls) => {
                let r = ls.r;
                let key = FactorKey { ls: true, n, r };
                reused = self.fact_key == Some(key) && same_bits(&self.fact_src[..r * n], ls.a);
                self.qtb[..r].copy_from_slice(ls.b);
                if reused {
                    apply_qt(&self.qr_work, &self.tau, r, n, &mut self.qtb[..r]);
                } else {
                    self.fact_key = None;
                    householder_qr(
                        ls.a,
                        r,
                        n,
                        &mut self.qr_work,
                        &mut self.tau,
                        &mut self.qtb,
                        &mut self.l[..n * n],
                        &mut self.inv_diag[..n],
                    )
                    .map_err(|e| factor_error(e, "ls.a"))?;
                    self.fact_src[..r * n].copy_from_slice(ls.a);
                    self.fact_key = Some(key);
                }
                // x0 = argmin ‖Ax − b‖ = R⁻¹(Qᵀb)₁..ₙ, with R = Lᵀ.
                self.x0[..n].copy_from_slice(&self.qtb[..n]);
                solve_lt(&self.l[..n * n], &self.inv_diag[..n], n, &mut self.x0[..n]);
            }
            None => {
                let key = FactorKey { ls: false, n, r: 0 };
                reused = self.fact_key == Some(key) && same_bits(&self.fact_src[..n * n], prob.p);
                if !reused {
                    self.fact_key = None;
                    cholesky(
                        &prob.p[..n * n],
                        n,
                        &mut self.l[..n * n],
                        &mut self.inv_diag[..n],
                    )
                    .map_err(|e| factor_error(e, "p"))?;
                    self.fact_src[..n * n].copy_from_slice(prob.p);
                    self.fact_key = Some(key);
                }
                for (x0, q) in self.x0[..n].iter_mut().zip(&prob.q[..n]) {
                    *x0 = -q;
                }
                solve_l(&self.l[..n * n], &self.inv_diag[..n], n, &mut self.x0[..n]);
                solve_lt(&self.l[..n * n], &self.inv_diag[..n], n, &mut self.x0[..n]);
            }
        }
        if let Some(j) = self.x0[..n].iter().position(|v| !v.is_finite()) {
            let (what, src) = match prob.ls {
                Some(ls) => ("ls.b", ls.b),
                None => ("q", prob.q),
            };
            let index = src.iter().position(|v| !v.is_finite()).unwrap_or(j);
            return Err(QpError::NonFinite { what, index });
        }
        self.x0norm = dot(&self.x0[..n], &self.x0[..n]).sqrt();
        Ok(reused)
    }

    /// One run of the method (warm or cold) followed by the KKT check.
    /// Returns the relative stationarity residual.
    fn attempt<D: Dim>(&mut self, dim: D, prob: &Problem, warm: bool) -> Result<f64, QpError> {
        self.run(dim, prob, warm)?;
        self.refine(dim, prob);
        self.clamp_to_bounds(dim, prob);
        match self.kkt_check(dim, prob) {
            Err(e @ QpError::KktCheckFailed { .. }) if self.resolve_multipliers(dim, prob) => {
                // The multipliers came from R⁻¹ of L⁻¹N: on a nearly singular level (L⁻¹
                // of 10⁵, normals of 10⁶) they carry a residual far above ε; solved again
                // directly, by Householder QR of N, they are backward stable. The check
                // then judges the same x with them.
                self.kkt_check(dim, prob).map_err(|_| e)
            }
            r => r,
        }
    }

    /// One step of iterative refinement on the working set, where its rows' residuals at
    /// the answer exceed [`REFINE`] of their terms. The iterate is x0 plus corrections, so
    /// it carries an error of ε‖x0‖, which is rounding only while ‖x0‖ is of the answer's
    /// size: where the unconstrained minimizer lies far out (a gradient of 10⁷ along a
    /// direction the objective barely weighs, pushing against a bound of 10⁻⁷; a proximal
    /// centre far from the answer), an active row comes out missed by a fraction of its
    /// own value, the multiplier of a bound never balances the gradient, and the KKT point
    /// is off (the differential harness's channel_slu findings of issue 23). The step
    /// solves the working set's equalities again from the answer's residuals,
    /// `w = R⁻ᵀ(b − Nᵀx)`, `x += J₁w`, `u += R⁻¹w`, whose rounding is that of the
    /// correction. Below the threshold nothing changes (the answers of the shipped scenes
    /// stay bit for bit).
    fn refine<D: Dim>(&mut self, dim: D, prob: &Problem) {
        let n = dim.n();
        let q = self.nact;
        let mut off = false;
        for j in 0..q {
            let k = self.act[j];
            let b = rhs(prob, n, k);
            let terms = b.abs() + normal_dot_abs(prob, n, k, &self.x[..n]);
            let r = b - normal_dot(prob, n, k, &self.x[..n]);
            self.bx0[j] = r;
            off |= r.abs() > REFINE * terms;
        }
        if !off {
            return;
        }
        // eqp computes x0 + J₁w and R⁻¹w: the answer stands in for x0 for one call.
        self.ms_b[..n].copy_from_slice(&self.x0[..n]);
        self.s2[..q].copy_from_slice(&self.mult[..q]);
        self.d[..n].copy_from_slice(&self.x[..n]);
        self.x0[..n].copy_from_slice(&self.x[..n]);
        self.eqp(dim);
        self.x0[..n].copy_from_slice(&self.ms_b[..n]);
        for (u, &u_old) in self.mult[..q].iter_mut().zip(&self.s2[..q]) {
            *u += u_old;
        }
        self.snap_bounds(prob, n);
        // The step moves x by up to its residuals: it is kept only if every multiplier
        // stays non-negative and no row or bound outside the working set is violated
        // (the KKT check that follows tests the working set only).
        let moved_badly = self.mult[..q].iter().any(|&u| u < 0.0 || u.is_nan())
            || !matches!(self.find_violation(dim, prob), Ok(None));
        if moved_badly {
            self.x[..n].copy_from_slice(&self.d[..n]);
            self.mult[..q].copy_from_slice(&self.s2[..q]);
        }
    }

    /// The working set's multipliers solved again from N u = ∇f(x) by Householder QR of
    /// N itself (n × q, column k the normal of working-set member k): least squares when
    /// q < n. Kept (and `true` returned) only if every multiplier is non-negative; the
    /// old ones stay otherwise, and when N is rank deficient to working precision.
    fn resolve_multipliers<D: Dim>(&mut self, dim: D, prob: &Problem) -> bool {
        let n = dim.n();
        let q = self.nact;
        if q == 0 {
            return false;
        }
        let x = &self.x[..n];
        // ∇f(x), as the check computes it.
        let g = &mut self.ms_b[..n];
        match prob.ls {
            Some(ls) => {
                g.iter_mut().for_each(|v| *v = 0.0);
                for (a, &b) in ls.a.chunks_exact(n).zip(ls.b) {
                    axpy(dot(a, x) - b, a, g);
                }
            }
            None => {
                for ((gv, prow), &qi) in g
                    .iter_mut()
                    .zip(prob.p[..n * n].chunks_exact(n))
                    .zip(&prob.q[..n])
                {
                    *gv = dot(prow, x) + qi;
                }
            }
        }
        // N, row-major n × q.
        let nmat = &mut self.ms_n[..n * q];
        for (c, &k) in self.act[..q].iter().enumerate() {
            for i in 0..n {
                nmat[i * q + c] = normal_entry(prob, n, k, i);
            }
        }
        let (work, tau) = (&mut self.ms_work[..n * q], &mut self.ms_tau[..q]);
        let (rt, inv) = (&mut self.ms_l[..q * q], &mut self.ms_inv[..q]);
        if householder_qr(nmat, n, q, work, tau, g, rt, inv).is_err() {
            return false;
        }
        // R u = (Qᵀg)[..q], R upper: R[i][j] = rt[j*q + i].
        let u = &mut self.w[..q];
        for i in (0..q).rev() {
            let mut v = g[i];
            for j in i + 1..q {
                v -= rt[j * q + i] * u[j];
            }
            u[i] = v * inv[i];
        }
        // A NaN is refused too.
        if u.iter().any(|&v| v < 0.0 || v.is_nan()) {
            return false;
        }
        self.mult[..q].copy_from_slice(u);
        true
    }

    /// Bounds hold exactly in the answer: a bound outside the working set
    /// may have been accepted as holding to `primal_tol` (a variable
    /// 10⁻¹⁶ below a lower bound of 0), and a caller that integrates the
    /// answer (a joint rate at its limit) must never see it past the bound.
    /// The move is within the primal tolerance, so every row still holds
    /// to it; the KKT check that follows is made at the clamped point.
    fn clamp_to_bounds<D: Dim>(&mut self, dim: D, prob: &Problem) {
        let n = dim.n();
        let x = &mut self.x[..n];
        if !prob.lb.is_empty() {
            for (xi, &lo) in x.iter_mut().zip(&prob.lb[..n]) {
                // A comparison, not f64::max, so that a NaN stays a NaN
                // for the check to catch.
                if *xi < lo {
                    *xi = lo;
                }
            }
        }
        if !prob.ub.is_empty() {
            for (xi, &hi) in x.iter_mut().zip(&prob.ub[..n]) {
                if *xi > hi {
                    *xi = hi;
                }
            }
        }
    }

    fn clear_working_set(&mut self) {
        for &k in &self.act[..self.nact] {
            self.is_active[k] = false;
        }
        self.nact = 0;
    }

    /// Form J for the current working set if it is not formed yet: J = L⁻ᵀ
    /// for the empty set (the Goldfarb–Idnani starting point), or L⁻ᵀH₀⋯H_{q−1}
    /// after a warm rebuild. Deferred until a working-set change needs it: a
    /// tick on which the unconstrained minimiser, or the old working set's
    /// solution, is already optimal never pays for it.
    fn ensure_j<D: Dim>(&mut self, dim: D) {
        if self.j_ready {
            return;
        }
        let n = dim.n();
        let jt = &mut self.jt[..n * n];
        invert_l(&self.l[..n * n], &self.inv_diag[..n], n, jt);
        if self.hh_pending {
            // J ← J·Hₜ = J − τ(Jv)vᵀ, v = (0,…,0, 1, hv[t+1..n]).
            let y = &mut self.s1[..n];
            for t in 0..self.nact {
                let v = &self.hv[t * n..(t + 1) * n];
                y.copy_from_slice(&jt[t * n..(t + 1) * n]);
                for c in t + 1..n {
                    axpy(v[c], &jt[c * n..(c + 1) * n], y);
                }
                let tau = self.htau[t];
                axpy(-tau, y, &mut jt[t * n..(t + 1) * n]);
                for c in t + 1..n {
                    axpy(-tau * v[c], y, &mut jt[c * n..(c + 1) * n]);
                }
            }
            self.hh_pending = false;
        }
        self.j_ready = true;
    }

    /// Rebuild the previous working set for this tick's data by Householder
    /// QR of V = L⁻¹N (members that vanished or became dependent are
    /// skipped), leaving R in `rr`, the reflectors in `hv`, and bₖ − nₖᵀx0 in
    /// `bx0`. One square root per member, where adding them one by one with
    /// Givens rotations would chain n − q of them per member.
    fn warm_rebuild<D: Dim>(&mut self, dim: D, prob: &Problem) {
        let n = dim.n();
        let m = prob.m;
        let dep2 = self.settings.dependency_tol * self.settings.dependency_tol;
        for t in 0..self.warm_len {
            let k = self.warm[t];
            let q = self.nact;
            if q == n || !self.present(prob, n, k) || self.is_active[k] {
                continue;
            }
            let (done, rest) = self.hv[..n * n].split_at_mut(q * n);
            let col = &mut rest[..n];
            if k < m {
                col.copy_from_slice(&prob.g[k * n..(k + 1) * n]);
            } else {
                col.iter_mut().for_each(|v| *v = 0.0);
                if k < m + n {
                    col[k - m] = 1.0;
                } else {
                    col[k - m - n] = -1.0;
                }
            }
            solve_l(&self.l[..n * n], &self.inv_diag[..n], n, col);
            self.vcols[q * n..(q + 1) * n].copy_from_slice(col);
            for (t2, refl) in done.chunks_exact(n).enumerate() {
                let v = &refl[t2 + 1..];
                let s = self.htau[t2] * (col[t2] + dot(v, &col[t2 + 1..]));
                col[t2] -= s;
                axpy(-s, v, &mut col[t2 + 1..]);
            }
            let top = dot(&col[..q], &col[..q]);
            let tail = dot(&col[q..], &col[q..]);
            if tail <= dep2 * (top + tail) || tail == 0.0 {
                continue;
            }
            let x0 = col[q];
            let norm = tail.sqrt();
            // β = −sign(x0)·‖tail‖ avoids cancellation in x0 − β.
            let beta = if x0 >= 0.0 { -norm } else { norm };
            self.htau[q] = (beta - x0) / beta;
            let scale = 1.0 / (x0 - beta);
            for v in &mut col[q + 1..] {
                *v *= scale;
            }
            col[q] = beta;
            self.rr[q * n..q * n + q + 1].copy_from_slice(&col[..q + 1]);
            self.rinv[q] = 1.0 / beta;
            self.act[q] = k;
            self.mult[q] = 0.0;
            self.is_active[k] = true;
            self.bx0[q] = rhs(prob, n, k) - normal_dot(prob, n, k, &self.x0[..n]);
            self.nact = q + 1;
        }
        self.hh_pending = true;
    }

    /// d = Jᵀnₖ.
    fn transform<D: Dim>(&mut self, dim: D, prob: &Problem, k: usize) {
        let n = dim.n();
        let jt = &self.jt[..n * n];
        let d = &mut self.d[..n];
        let m = prob.m;
        if k < m {
            let g = &prob.g[k * n..(k + 1) * n];
            for (dc, col) in d.iter_mut().zip(jt.chunks_exact(n)) {
                *dc = dot(col, g);
            }
        } else if k < m + n {
            let j = k - m;
            for (dc, col) in d.iter_mut().zip(jt.chunks_exact(n)) {
                *dc = col[j];
            }
        } else {
            let j = k - m - n;
            for (dc, col) in d.iter_mut().zip(jt.chunks_exact(n)) {
                *dc = -col[j];
            }
        }
    }

    /// Add constraint k, whose d = Jᵀnₖ is in `self.d`, to the working set:
    /// rotate d₂ onto its first entry (the same rotations update J) and
    /// append d₁..q+1 as R's new column. The caller has checked ‖d₂‖ > 0.
    fn add<D: Dim>(&mut self, dim: D, k: usize, u: f64) {
        let n = dim.n();
        let q = self.nact;
        let jt = &mut self.jt[..n * n];
        let d = &mut self.d[..n];
        for i in (q + 1..n).rev() {
            let b = d[i];
            if b == 0.0 {
                continue;
            }
            let (c, s, h) = givens(d[i - 1], b);
            d[i - 1] = h;
            d[i] = 0.0;
            let (left, right) = jt.split_at_mut(i * n);
            rotate(&mut left[(i - 1) * n..], &mut right[..n], c, s);
        }
        self.rr[q * n..q * n + q + 1].copy_from_slice(&d[..q + 1]);
        self.rinv[q] = 1.0 / d[q];
        self.act[q] = k;
        self.mult[q] = u;
        self.is_active[k] = true;
        self.nact = q + 1;
    }

    /// Remove working-set entry l: delete R's column l and restore the
    /// triangle with rotations of adjacent rows, applied to J's columns too.
    fn drop<D: Dim>(&mut self, dim: D, l: usize) {
        let n = dim.n();
        let q = self.nact;
        self.is_active[self.act[l]] = false;
        let rr = &mut self.rr[..n * n];
        for c in l..q - 1 {
            self.act[c] = self.act[c + 1];
            self.mult[c] = self.mult[c + 1];
            self.bx0[c] = self.bx0[c + 1];
            // Column c+1 has c+2 entries; it becomes column c (Hessenberg).
            rr.copy_within((c + 1) * n..(c + 1) * n + c + 2, c * n);
        }
        let jt = &mut self.jt[..n * n];
        for c in l..q - 1 {
            let a = rr[c * n + c];
            let b = rr[c * n + c + 1];
            if b == 0.0 {
                continue;
            }
            let (cs, sn, h) = givens(a, b);
            rr[c * n + c] = h;
            rr[c * n + c + 1] = 0.0;
            for cc in c + 1..q - 1 {
                let x = rr[cc * n + c];
                let y = rr[cc * n + c + 1];
                rr[cc * n + c] = cs * x + sn * y;
                rr[cc * n + c + 1] = cs * y - sn * x;
            }
            let (left, right) = jt.split_at_mut((c + 1) * n);
            rotate(&mut left[c * n..], &mut right[..n], cs, sn);
        }
        for c in l..q - 1 {
            self.rinv[c] = 1.0 / rr[c * n + c];
        }
        self.nact = q - 1;
    }

    /// r = R⁻¹ d₁ (back substitution by columns of R).
    fn solve_r<D: Dim>(&mut self, dim: D) {
        let n = dim.n();
        let q = self.nact;
        let rr = &self.rr[..n * n];
        let r = &mut self.r[..q];
        r.copy_from_slice(&self.d[..q]);
        for i in (0..q).rev() {
            let col = &rr[i * n..i * n + i + 1];
            let ri = r[i] * self.rinv[i];
            r[i] = ri;
            axpy(-ri, &col[..i], &mut r[..i]);
        }
    }

    /// Minimiser and multipliers of the problem with the working set as
    /// equalities: w = R⁻ᵀ(b − Nᵀx0), x = x0 + J₁w, u = R⁻¹w.
    fn eqp<D: Dim>(&mut self, dim: D) {
        let n = dim.n();
        let q = self.nact;
        let rr = &self.rr[..n * n];
        let w = &mut self.w[..q];
        for i in 0..q {
            let col = &rr[i * n..i * n + i + 1];
            w[i] = (self.bx0[i] - dot(&col[..i], &w[..i])) * self.rinv[i];
        }
        let u = &mut self.mult[..q];
        u.copy_from_slice(w);
        for i in (0..q).rev() {
            let col = &rr[i * n..i * n + i + 1];
            let ui = u[i] * self.rinv[i];
            u[i] = ui;
            axpy(-ui, &col[..i], &mut u[..i]);
        }
        let x = &mut self.x[..n];
        if self.hh_pending {
            // J₁w = L⁻ᵀV·u (see `vcols`).
            let y = &mut self.s1[..n];
            y.iter_mut().for_each(|v| *v = 0.0);
            for (&uc, col) in u.iter().zip(self.vcols[..q * n].chunks_exact(n)) {
                axpy(uc, col, y);
            }
            solve_lt(&self.l[..n * n], &self.inv_diag[..n], n, y);
            for ((xi, &x0i), &yi) in x.iter_mut().zip(&self.x0[..n]).zip(y.iter()) {
                *xi = x0i + yi;
            }
        } else {
            x.copy_from_slice(&self.x0[..n]);
            for (wi, col) in w.iter().zip(self.jt[..n * n].chunks_exact(n)) {
                axpy(*wi, col, x);
            }
        }
    }

    /// Make (x, u) the equality-constrained solution of the working set and
    /// drop constraints with negative multipliers until u ≥ 0 — the dual
    /// feasible starting point the dual method needs.
    fn make_dual_feasible<D: Dim>(&mut self, dim: D, prob: &Problem) {
        let n = dim.n();
        for j in 0..self.nact {
            let k = self.act[j];
            self.bx0[j] = rhs(prob, n, k) - normal_dot(prob, n, k, &self.x0[..n]);
        }
        loop {
            self.eqp(dim);
            let mut worst = None;
            let mut most = 0.0;
            for (j, &u) in self.mult[..self.nact].iter().enumerate() {
                if u < most {
                    most = u;
                    worst = Some(j);
                }
            }
            match worst {
                Some(l) => {
                    self.ensure_j(dim);
                    self.drop(dim, l);
                    self.iterations += 1;
                }
                None => break,
            }
        }
    }

    /// The most violated constraint (largest violation divided by the row
    /// norm, i.e. distance to the row's hyperplane) among those outside the
    /// working set, or None if every row holds to `primal_tol`.
    fn find_violation<D: Dim>(&mut self, dim: D, prob: &Problem) -> Result<Option<usize>, QpError> {
        self.full_scans += 1;
        let n = dim.n();
        let m = prob.m;
        let tol = self.settings.primal_tol;
        let x = &self.x[..n];
        let g = &prob.g[..m * n];
        let h = &prob.h[..m];
        // Pass 1, branch-free so that it pipelines: all slacks, and whether
        // any might violate. s ≥ −tol·|h| is sufficient for "holds" whatever
        // the row norm, and is what the rows of a degenerate vertex satisfy
        // (slacks of rounding size); NaN fails it. (Measured: compacting the
        // candidate rows' indices here instead doubles the pass's cost.)
        let slk = &mut self.slk[..m];
        let any_negative = slacks(g, h, x, tol, slk);
        // The scale of a row's (bound's) value: Σ|g_j x_j| + |h| (|x_j| + |b|),
        // as for any computed inner product, plus a floor for the rounding
        // error x carries as x0 plus corrections, of order ε(‖x‖ + ‖x0‖) even
        // where it comes out near zero: at a bound or a vertex at 0 the
        // componentwise scale is 0 and would demand exact zeros (the failures
        // of issue 9). The floor is FLOOR·‖g‖(‖x‖ + ‖x0‖) — normwise, but
        // 10⁵ below the tolerance, so that a row whose normwise scale is
        // inflated by another joint's large value is still held to its own
        // componentwise scale (docs/dense-qp.md, "Binding bounds").
        let floor = FLOOR * (dot(x, x).sqrt() + self.x0norm);
        let mut best = None;
        let mut best_score = 0.0;
        // Pass 2, only if some slack is negative: which of them violate.
        for (i, &s) in slk.iter().enumerate() {
            if !any_negative {
                break;
            }
            if s >= -tol * h[i].abs() || self.is_active[i] {
                continue;
            }
            if s.is_nan() {
                let what = if h[i].is_nan() { "h" } else { "g" };
                let index = if what == "h" { i } else { i * n };
                return Err(QpError::NonFinite { what, index });
            }
            let gi = &g[i * n..(i + 1) * n];
            if self.norm_gen[i] != self.gen {
                self.norm[i] = dot(gi, gi).sqrt();
                self.norm_gen[i] = self.gen;
            }
            let nrm = self.norm[i];
            if nrm == 0.0 || s == f64::NEG_INFINITY {
                // 0ᵀx ≥ h > 0, or h = +∞: no point satisfies this row.
                return Err(QpError::Infeasible {
                    constraint: Constraint::Row(i),
                    violation: -s,
                    certificate_residual: 0.0,
                    distance_bound: f64::INFINITY,
                });
            }
            if s < -tol * (dot_abs(gi, x) + nrm * floor + h[i].abs()) {
                let score = -s / nrm;
                if score > best_score {
                    best_score = score;
                    best = Some(i);
                }
            }
        }
        if !prob.lb.is_empty() {
            for (j, (&xj, &lo)) in x.iter().zip(&prob.lb[..n]).enumerate() {
                let s = xj - lo;
                if s < -tol * (xj.abs() + floor + lo.abs())
                    && !self.is_active[m + j]
                    && -s > best_score
                {
                    best_score = -s;
                    best = Some(m + j);
                }
            }
        }
        if !prob.ub.is_empty() {
            for (j, (&xj, &hi)) in x.iter().zip(&prob.ub[..n]).enumerate() {
                let s = hi - xj;
                if s < -tol * (xj.abs() + floor + hi.abs())
                    && !self.is_active[m + n + j]
                    && -s > best_score
                {
                    best_score = -s;
                    best = Some(m + n + j);
                }
            }
        }
        Ok(best)
    }

    /// Whether constraint k exists in `prob` (a bound may be infinite, a row
    /// disabled by h = −∞): a stored working set may name one that no longer
    /// does.
    #[inline(always)]
    fn present(&self, prob: &Problem, n: usize, k: usize) -> bool {
        let m = prob.m;
        if k < m {
            prob.h[k] > f64::NEG_INFINITY
        } else if k < m + n {
            !prob.lb.is_empty() && prob.lb[k - m] > f64::NEG_INFINITY
        } else if k < m + 2 * n {
            !prob.ub.is_empty() && prob.ub[k - m - n] < f64::INFINITY
        } else {
            false
        }
    }

    /// Put x exactly on the bounds in the working set. In exact arithmetic
    /// the iterate satisfies its working set with equality; in floating
    /// point a bound's variable comes out some ε‖x‖ off it (it is x0 plus a
    /// sum of terms of size ‖x‖). For a bound at zero, which is where a
    /// joint at its position limit puts its rate bound, that residue is
    /// larger than any tolerance relative to the bound itself: unsnapped,
    /// the variable sits a few 10⁻¹⁸ past a limit, and the opposite bound
    /// of an lb = ub pair then looks violated and blocked (a false
    /// infeasibility). A bound holds exactly, so the answer's joint never
    /// passes its limit by rounding. O(q), no allocation.
    #[inline(always)]
    fn snap_bounds(&mut self, prob: &Problem, n: usize) {
        let m = prob.m;
        for &k in &self.act[..self.nact] {
            if k >= m + n {
                self.x[k - m - n] = prob.ub[k - m - n];
            } else if k >= m {
                self.x[k - m] = prob.lb[k - m];
            }
        }
    }

    /// ‖d₂‖² and ‖d‖² for the current working-set size.
    fn d_norms<D: Dim>(&self, dim: D) -> (f64, f64) {
        let q = self.nact;
        let d = &self.d[..dim.n()];
        let d1 = dot(&d[..q], &d[..q]);
        let d2 = dot(&d[q..], &d[q..]);
        (d2, d1 + d2)
    }

    /// The Goldfarb–Idnani iteration from the warm working set (or from the
    /// empty set), until no row is violated.
    fn run<D: Dim>(&mut self, dim: D, prob: &Problem, warm: bool) -> Result<(), QpError> {
        let n = dim.n();
        let limit = self.settings.max_iterations;
        let dep2 = self.settings.dependency_tol * self.settings.dependency_tol;
        self.clear_working_set();
        self.j_ready = false;
        self.hh_pending = false;
        self.x[..n].copy_from_slice(&self.x0[..n]);

        if warm && self.warm_len > 0 {
            self.start_from_warm(dim, prob);
        }

        while let Some(p) = self.find_violation(dim, prob)? {
            self.ensure_j(dim);
            // Multiplier of p, accumulated over partial steps.
            let mut up = 0.0;
            loop {
                self.iterations += 1;
                if self.iterations > limit {
                    return Err(QpError::IterationLimit {
                        iterations: self.iterations,
                        limit,
                    });
                }
                self.transform(dim, prob, p);
                let q = self.nact;
                let (d2, dd) = self.d_norms(dim);
                let dependent = d2 <= dep2 * dd || d2 == 0.0;
                self.solve_r(dim);

                let (t1, l) = self.dual_step_bound(q);
                let sp = slack(prob, n, p, &self.x[..n]);
                // Full step: the one that makes p hold with equality. A slack
                // that rounding has pushed to ≥ 0 after partial steps gives a
                // zero step, which still adds p and keeps (x, u) consistent.
                let mut t2 = if dependent {
                    f64::INFINITY
                } else {
                    (-sp).max(0.0) / d2
                };
                if t1.min(t2) == f64::INFINITY {
                    match self.blocked(dim, prob, p, sp, d2)? {
                        Blocked::Rescan => break,
                        Blocked::LongStep(t) => t2 = t,
                    }
                }
                let t = t1.min(t2);
                self.step(n, q, t, t2.is_finite());
                up += t;
                if t2 <= t1 {
                    self.add(dim, p, up);
                    self.snap_bounds(prob, n);
                    break;
                }
                self.drop(dim, l);
                self.snap_bounds(prob, n);
            }
        }
        Ok(())
    }

    /// Rebuilds the old working set for the new data and solves its equality
    /// problem: on a tick where it is still optimal this and one feasibility
    /// scan are the whole solve.
    #[inline(always)]
    fn start_from_warm<D: Dim>(&mut self, dim: D, prob: &Problem) {
        self.warm_rebuild(dim, prob);
        self.eqp(dim);
        if self.mult[..self.nact].iter().any(|&u| u < 0.0) {
            self.make_dual_feasible(dim, prob);
        }
        self.snap_bounds(prob, dim.n());
    }

    /// Dual step bound: the first of the `q` working-set multipliers to hit 0
    /// (its step and position; ∞ and `usize::MAX` when none does).
    #[inline(always)]
    fn dual_step_bound(&self, q: usize) -> (f64, usize) {
        let mut t1 = f64::INFINITY;
        let mut l = usize::MAX;
        for (j, (&rj, &uj)) in self.r[..q].iter().zip(&self.mult[..q]).enumerate() {
            if rj > 0.0 {
                let t = uj / rj;
                if t < t1 {
                    t1 = t;
                    l = j;
                }
            }
        }
        (t1, l)
    }

    /// Constraint `p` (slack `sp`, transformed normal outside the working set
    /// `d2`) cannot be satisfied without violating the working set: with
    /// r = R⁻¹d₁ ≤ 0, nₚ = Σ rⱼnⱼ is a Farkas certificate — if the residual
    /// really is that small. Otherwise only nearly dependent: the long primal
    /// step.
    #[inline(always)]
    fn blocked<D: Dim>(
        &mut self,
        dim: D,
        prob: &Problem,
        p: usize,
        sp: f64,
        d2: f64,
    ) -> Result<Blocked, QpError> {
        let n = dim.n();
        let (res, rho1) = self.certificate_residual(dim, prob, p);
        let xinf = self.x[..n].iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let distance = (-sp).max(0.0) / rho1;
        if d2 == 0.0 || res <= CERTIFICATE_NOISE || distance > FAR * (1.0 + xinf) {
            if sp >= 0.0 {
                // Rounding made p hold after partial steps while it is
                // (numerically) dependent on W: fold back to a consistent
                // point and rescan.
                self.make_dual_feasible(dim, prob);
                self.snap_bounds(prob, n);
                return Ok(Blocked::Rescan);
            }
            return Err(QpError::Infeasible {
                constraint: self.constraint(p),
                violation: -sp,
                certificate_residual: res,
                distance_bound: distance,
            });
        }
        Ok(Blocked::LongStep((-sp).max(0.0) / d2))
    }

    /// A step of length `t`: x += t·z (z = J₂d₂, when the primal step is
    /// finite) and the `q` multipliers along −r, kept ≥ 0.
    #[inline(always)]
    fn step(&mut self, n: usize, q: usize, t: f64, primal: bool) {
        if primal {
            let x = &mut self.x[..n];
            let jt = &self.jt[..n * n];
            for (dc, col) in self.d[q..n].iter().zip(jt[q * n..].chunks_exact(n)) {
                axpy(t * dc, col, x);
            }
        }
        for (uj, &rj) in self.mult[..q].iter_mut().zip(&self.r[..q]) {
            *uj = (*uj - t * rj).max(0.0);
        }
    }

    /// For ρ = nₚ − Σ rⱼnⱼ (r = R⁻¹d₁ in `self.r`): ‖ρ‖∞ relative to the
    /// largest Σ|terms| of a component, and ‖ρ‖₁.
    fn certificate_residual<D: Dim>(&mut self, dim: D, prob: &Problem, p: usize) -> (f64, f64) {
        let n = dim.n();
        let m = prob.m;
        let (res, scale) = (&mut self.s1[..n], &mut self.s2[..n]);
        res.iter_mut().for_each(|v| *v = 0.0);
        scale.iter_mut().for_each(|v| *v = 0.0);
        let mut add = |k: usize, c: f64| {
            if k < m {
                for ((rv, sv), g) in res
                    .iter_mut()
                    .zip(scale.iter_mut())
                    .zip(&prob.g[k * n..(k + 1) * n])
                {
                    *rv += c * g;
                    *sv += (c * g).abs();
                }
            } else if k < m + n {
                res[k - m] += c;
                scale[k - m] += c.abs();
            } else {
                res[k - m - n] -= c;
                scale[k - m - n] += c.abs();
            }
        };
        add(p, 1.0);
        for j in 0..self.nact {
            add(self.act[j], -self.r[j]);
        }
        let rmax = res.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let r1: f64 = res.iter().map(|v| v.abs()).sum();
        let smax = scale.iter().fold(0.0f64, |a, v| a.max(*v));
        let rel = if smax > 0.0 { rmax / smax } else { 0.0 };
        (rel, r1)
    }

    /// Final KKT check: stationarity Px + q − Σ uₖnₖ ≈ 0 relative to the
    /// magnitudes summed (normwise), and the working set's rows at
    /// equality (the inactive rows were checked by the last scan, the
    /// multipliers are ≥ 0 by construction). Returns the stationarity figure.
    fn kkt_check<D: Dim>(&mut self, dim: D, prob: &Problem) -> Result<f64, QpError> {
        let n = dim.n();
        let x = &self.x[..n];
        let (res, scale) = (&mut self.s1[..n], &mut self.s2[..n]);
        objective_gradient(prob, x, res, scale);
        // Normwise, unlike the scan: an active row is held by the equality
        // solve, and its residual is that solve's rounding, of order
        // ε·cond·‖g‖(‖x‖ + ‖x0‖) — componentwise it reads 2·10⁻⁹ on feasible
        // QPs of the differential harness. This check catches breakdowns; the
        // scan's componentwise test is what keeps inactive rows honest.
        let xnorm = dot(x, x).sqrt() + self.x0norm;
        let gradient_scale = scale.iter().fold(0.0f64, |a, v| a.max(*v));
        let working = (&self.act[..self.nact], &self.mult[..self.nact]);
        let primal = subtract_working_set(prob, x, xnorm, working, res, scale);
        // Normwise: the largest residual component against the largest
        // magnitude summed into any component. (Component-wise, a variable
        // whose gradient terms are all tiny can show a relative residual of
        // cond·ε even at a forward-accurate answer — 2·10⁻⁹ on the SLU
        // corpus in least-squares form — while this check is there to
        // catch breakdowns, not to grade the last digits.)
        let tol = self.settings.stationarity_tol;
        let rmax = res.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let smax = scale.iter().fold(0.0f64, |a, v| a.max(*v));
        self.cancelled = smax > CANCELLATION * gradient_scale;
        let mut stat = residual_ratio(rmax, smax);
        if prob.ls.is_none() && (stat.is_nan() || stat > tol) {
            // The cheap scale did not suffice: the full Σ|terms| one.
            stat = residual_ratio(rmax, full_hessian_scale(prob, x, working));
        }
        if stat.is_nan() || stat > tol || primal.is_nan() || primal > self.settings.primal_tol {
            return Err(QpError::KktCheckFailed {
                stationarity: stat,
                primal,
                tol,
            });
        }
        Ok(stat)
    }
}

/// The objective's gradient at `x` into `res` and a bound on its rounding into `scale`:
/// in least-squares form ∇ = Aᵀ(Ax − b), with the scale of both products; in Hessian
/// form a first, cheaper scale, max(|(Px)ᵢ|, |qᵢ|) ≤ Σⱼ|Pᵢⱼxⱼ| + |qᵢ| (passing against it
/// implies passing against the full one, which the caller computes only if this does
/// not suffice).
#[inline(always)]
fn objective_gradient(prob: &Problem, x: &[f64], res: &mut [f64], scale: &mut [f64]) {
    let n = x.len();
    match prob.ls {
        Some(ls) => {
            res.iter_mut().for_each(|v| *v = 0.0);
            scale.iter_mut().for_each(|v| *v = 0.0);
            for (a, &b) in ls.a.chunks_exact(n).zip(ls.b) {
                let e = dot(a, x) - b;
                let ea = dot_abs(a, x) + b.abs();
                for ((rv, sv), &aj) in res.iter_mut().zip(scale.iter_mut()).zip(a) {
                    *rv += e * aj;
                    *sv += ea * aj.abs();
                }
            }
        }
        None => {
            for (((rv, sv), prow), &qi) in res
                .iter_mut()
                .zip(scale.iter_mut())
                .zip(prob.p[..n * n].chunks_exact(n))
                .zip(&prob.q[..n])
            {
                let px = dot(prow, x);
                *rv = px + qi;
                *sv = px.abs().max(qi.abs());
            }
        }
    }
}

/// The working set's terms `uₖnₖ` subtracted from the gradient (and added to its
/// scale); returns the largest normwise residual of a working-set row, `|slack|` over
/// `‖g‖(‖x‖ + ‖x0‖) + |h|` (`xnorm` is the bracket).
#[inline(always)]
fn subtract_working_set(
    prob: &Problem,
    x: &[f64],
    xnorm: f64,
    (act, mult): (&[usize], &[f64]),
    res: &mut [f64],
    scale: &mut [f64],
) -> f64 {
    let (n, m) = (x.len(), prob.m);
    let mut primal = 0.0f64;
    for (&k, &u) in act.iter().zip(mult) {
        let s = slack(prob, n, k, x);
        let size;
        if k < m {
            let g = &prob.g[k * n..(k + 1) * n];
            for ((rv, sv), &gj) in res.iter_mut().zip(scale.iter_mut()).zip(g) {
                *rv -= u * gj;
                *sv += (u * gj).abs();
            }
            size = dot(g, g).sqrt() * xnorm + prob.h[k].abs();
        } else if k < m + n {
            res[k - m] -= u;
            scale[k - m] += u;
            size = xnorm + prob.lb[k - m].abs();
        } else {
            res[k - m - n] += u;
            scale[k - m - n] += u;
            size = xnorm + prob.ub[k - m - n].abs();
        }
        if size > 0.0 {
            primal = primal.max(s.abs() / size);
        }
    }
    primal
}

/// `rmax` relative to `smax` (0 over 0 is 0, anything over 0 is ∞).
#[inline(always)]
fn residual_ratio(rmax: f64, smax: f64) -> f64 {
    if smax > 0.0 {
        rmax / smax
    } else if rmax == 0.0 {
        0.0
    } else {
        f64::INFINITY
    }
}

/// The full Σ|terms| scale of the stationarity residual in Hessian form: per component
/// Σⱼ|Pᵢⱼxⱼ| + |qᵢ| + Σₖ uₖ|nₖᵢ|, the largest.
fn full_hessian_scale(prob: &Problem, x: &[f64], (act, mult): (&[usize], &[f64])) -> f64 {
    let n = x.len();
    let mut smax = 0.0f64;
    for (i, prow) in prob.p[..n * n].chunks_exact(n).enumerate() {
        let mut si = dot_abs(prow, x) + prob.q[i].abs();
        for (&k, &u) in act.iter().zip(mult) {
            si += u * normal_entry(prob, n, k, i).abs();
        }
        smax = smax.max(si);
    }
    smax
}

/// What a blocked constraint leaves the iteration ([`DenseQp::blocked`]).
enum Blocked {
    /// Rounding made it hold: rescan from a consistent point.
    Rescan,
    /// Only nearly dependent: the primal step of this length.
    LongStep(f64),
}

/// The normwise floor of the primal scale, relative to the componentwise one: a row
/// `g·x ≥ h` holds when its slack is at least `−tol·(Σ|g_j x_j| + |h| + FLOOR·‖g‖(‖x‖ +
/// ‖x0‖))`. 10⁻⁵ puts the floor at 10⁻¹⁴ of the normwise scale with the default
/// tolerance (≈ 50ε: the rounding of x, not a looser tolerance).
const FLOOR: f64 = 1e-5;

/// How far the working set's terms `Σ|uₖnₖ|` may exceed the gradient's `|Px| + |q|` (their
/// largest components) at an answer taken from a warm start. In exact arithmetic
/// `Σ uₖnₖ` is the gradient; terms 10⁹ times larger are multipliers cancelling, normals
/// of the working set dependent to rounding, and a stationarity that holds only to
/// 10⁹·ε of the gradient (2·10⁻⁷) at best: the KKT check, relative to all terms, passes
/// it. Seen once (the differential harness's channel_slu mixed seed 1 index 2019, a
/// level's free directions with a fixed joint as two rows a slab of width zero apart):
/// warm, two multipliers of 2.2·10¹⁴ against a gradient of 1.7·10³ (2.6·10¹¹), an answer
/// Solved at a value of 1.8·10⁶ where the optimum is −2.35·10⁴; the answers of 3·10⁴
/// harness scenarios and of the shipped scenes reach 1.3·10⁷ at most. The cold start is
/// then the arbiter: its answer is kept whatever the ratio (no better one is at hand),
/// and its error is the solve's (the flagged warm answer is not trusted for a fallback).
/// The gradient's scale is the KKT check's cheap one, max(|(Px)ᵢ|, |qᵢ|) per component
/// in Hessian form.
const CANCELLATION: f64 = 1e9;

/// A working-set row's residual at the answer, relative to its terms, above which
/// [`DenseQp::refine`] corrects it: 10⁴ε, far above the rounding of an iterate of the
/// answer's own size (≈ nε), far below the primal tolerance (10⁻⁹).
const REFINE: f64 = 1e4 * f64::EPSILON;

/// A bound pair no point meets, or a NaN.
#[inline(always)]
fn bad(lo: f64, hi: f64) -> bool {
    lo > hi || lo.is_nan() || hi.is_nan() || lo == f64::INFINITY || hi == f64::NEG_INFINITY
}

/// The bounds: a NaN, `lb > ub`, `lb = +∞` or `ub = −∞` is refused, naming the unknown.
fn check_bounds(prob: &Problem) -> Result<(), QpError> {
    // One branch-free pass flags any bad bound; only then find which.
    let (n, lb, ub) = (prob.n, prob.lb, prob.ub);
    let any_bad = match (lb.is_empty(), ub.is_empty()) {
        (false, false) => lb
            .iter()
            .zip(ub)
            .fold(false, |a, (&lo, &hi)| a | bad(lo, hi)),
        (false, true) => lb.iter().fold(false, |a, &lo| a | bad(lo, f64::INFINITY)),
        (true, false) => ub
            .iter()
            .fold(false, |a, &hi| a | bad(f64::NEG_INFINITY, hi)),
        (true, true) => false,
    };
    match any_bad.then(|| bound_error(lb, ub, n)).flatten() {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// Which bound of a set that [`check_bounds`] found bad, and why (the first).
fn bound_error(lb: &[f64], ub: &[f64], n: usize) -> Option<QpError> {
    for j in 0..n {
        let lo = lb.get(j).copied().unwrap_or(f64::NEG_INFINITY);
        let hi = ub.get(j).copied().unwrap_or(f64::INFINITY);
        if lo.is_nan() {
            return Some(QpError::NonFinite {
                what: "lb",
                index: j,
            });
        }
        if hi.is_nan() {
            return Some(QpError::NonFinite {
                what: "ub",
                index: j,
            });
        }
        if bad(lo, hi) {
            return Some(QpError::Infeasible {
                constraint: if lo == f64::INFINITY {
                    Constraint::Lower(j)
                } else {
                    Constraint::Upper(j)
                },
                // x ≥ +∞ (or ≤ −∞) is violated by any point, infinitely.
                violation: if lo == f64::INFINITY || hi == f64::NEG_INFINITY {
                    f64::INFINITY
                } else {
                    lo - hi
                },
                certificate_residual: 0.0,
                distance_bound: f64::INFINITY,
            });
        }
    }
    None
}

/// Σ|aᵢ·bᵢ|, with the same four-way split as [`dot`] so it pipelines.
#[inline(always)]
fn dot_abs(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut ca = a.chunks_exact(4);
    let mut cb = b.chunks_exact(4);
    let mut acc = [0.0f64; 4];
    for (x, y) in (&mut ca).zip(&mut cb) {
        acc[0] += (x[0] * y[0]).abs();
        acc[1] += (x[1] * y[1]).abs();
        acc[2] += (x[2] * y[2]).abs();
        acc[3] += (x[3] * y[3]).abs();
    }
    let mut s = (acc[0] + acc[2]) + (acc[1] + acc[3]);
    for (x, y) in ca.remainder().iter().zip(cb.remainder()) {
        s += (x * y).abs();
    }
    s
}

fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

fn factor_error(e: FactorError, what: &'static str) -> QpError {
    match e {
        FactorError::Pivot { index, value } => QpError::NotConvex {
            pivot: index,
            value,
        },
        FactorError::NonFinite { index } => QpError::NonFinite { what, index },
    }
}
