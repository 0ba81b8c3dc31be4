//! Dense, warm-started, dual active-set QP solver for Fulcrum's per-tick
//! constrained motion problems.
//!
//! Each control tick (10 ms) the framework solves one small strictly convex QP
//!
//! ```text
//!   minimize ½ xᵀPx + qᵀx   subject to   G x ≥ h,   lb ≤ x ≤ ub
//! ```
//!
//! with a handful of unknowns (joint/tool velocities, n ≈ 6–10) and some tens
//! to a few hundred rows, and consecutive QPs differ only slightly. The crate
//! is built for exactly that: a Goldfarb–Idnani dual active-set method on
//! dense data, in a workspace allocated once ([`DenseQp::new`]) so that
//! [`DenseQp::solve`] never touches the heap, warm-started from the previous
//! tick's working set, and accurate on the badly conditioned Hessians of the
//! weighted task objectives (cond(P) ≈ 10¹⁰): the Hessian may be given as the
//! least-squares form ½‖Ax − b‖², which is factored by QR of A instead of
//! Cholesky of AᵀA ([`LeastSquares`]).
//!
//! What it is not: a sparse or large-scale solver (everything is O(n²) per
//! active-set change and O(m·n) per feasibility scan, with n×n dense
//! factors), a solver for semidefinite or nonconvex problems (P must be
//! positive definite; a singular P is reported as [`QpError::NotConvex`]), or
//! a general LP/QP modelling layer. Equality constraints are not a separate
//! kind: give them as a pair of opposite rows or as equal bounds.
//!
//! Results are only returned after a KKT check: primal feasibility of every
//! row to [`Settings::primal_tol`] (scaled, see there), non-negative
//! multipliers, and stationarity to [`Settings::stationarity_tol`]. An
//! infeasible problem is reported as [`QpError::Infeasible`], never as a
//! point.
//!
//! Design, measured accuracy and timing (against daqp and other peers) are
//! in `docs/dense-qp.md` at the repository root.
//!
//! ```
//! use fulcrum_dense_qp::{DenseQp, Problem};
//! // min ½‖x‖² − x₀ − x₁  s.t.  x₀ + x₁ ≤ 1, i.e. −x₀ − x₁ ≥ −1
//! let (p, q) = ([1.0, 0.0, 0.0, 1.0], [-1.0, -1.0]);
//! let (g, h) = ([-1.0, -1.0], [-1.0]);
//! let prob = Problem::new(2, 1, &p, &q, &g, &h);
//! let mut qp = DenseQp::new(2, 1, 0);
//! let mut x = [0.0; 2];
//! let info = qp.solve(&prob, &mut x).unwrap();
//! assert!((x[0] - 0.5).abs() < 1e-12 && (x[1] - 0.5).abs() < 1e-12);
//! assert_eq!(info.active_set_size, 1);
//! ```

mod linalg;
mod solver;

use std::fmt;

pub use solver::DenseQp;

/// The least-squares form of the objective: ½‖A x − b‖², A r×n row-major with
/// r ≥ n and full column rank. Equivalent to P = AᵀA, q = −Aᵀb (up to the
/// constant ½‖b‖²), but factored by Householder QR of A, whose accuracy
/// depends on cond(A) rather than cond(A)² = cond(P).
///
/// Note that a P computed in floating point as fl(AᵀA) is a *different*
/// problem from this one: its optimum can lie up to about cond(P)·ε
/// (relative) away. On the corpus (cond(P) ≈ 2·10¹⁰) that gap is 4·10⁻¹⁰,
/// and it is all of the difference between the two forms' answers there.
#[derive(Debug, Clone, Copy)]
pub struct LeastSquares<'a> {
    /// r×n, row-major: row k is `a[k*n..(k+1)*n]`.
    pub a: &'a [f64],
    /// r entries.
    pub b: &'a [f64],
    /// Number of rows of A.
    pub r: usize,
}

/// One QP. All matrices are row-major slices borrowed from the caller.
///
/// Differences from a plain tuple-of-slices API, and why:
/// - the least-squares form is a named struct ([`LeastSquares`]) rather than an
///   `(A, b, r)` tuple, because two same-typed slices in a tuple are easy to
///   swap silently;
/// - `lb` / `ub` may be empty slices, meaning "no bounds of that side", so a
///   caller that already has its bounds as rows of G passes nothing.
#[derive(Debug, Clone, Copy)]
pub struct Problem<'a> {
    /// Number of unknowns (≥ 1).
    pub n: usize,
    /// Number of general rows of G.
    pub m: usize,
    /// n×n Hessian, row-major (symmetric; only the lower triangle is read).
    /// Ignored (may be empty) when `ls` is given.
    pub p: &'a [f64],
    /// Linear term, n entries. Ignored (may be empty) when `ls` is given.
    pub q: &'a [f64],
    /// If given, the objective is ½‖A x − b‖² and `p`, `q` are not read.
    pub ls: Option<LeastSquares<'a>>,
    /// m×n, row-major: row i is `g[i*n..(i+1)*n]`.
    pub g: &'a [f64],
    /// m entries; −∞ disables a row.
    pub h: &'a [f64],
    /// n entries (−∞ for none) or empty for no lower bounds.
    pub lb: &'a [f64],
    /// n entries (+∞ for none) or empty for no upper bounds.
    pub ub: &'a [f64],
}

impl<'a> Problem<'a> {
    /// A problem in Hessian form without bounds; set `lb`, `ub` or `ls`
    /// afterwards (the fields are public) as needed.
    pub fn new(n: usize, m: usize, p: &'a [f64], q: &'a [f64], g: &'a [f64], h: &'a [f64]) -> Self {
        Problem {
            n,
            m,
            p,
            q,
            ls: None,
            g,
            h,
            lb: &[],
            ub: &[],
        }
    }

    /// The same problem with bounds.
    pub fn with_bounds(mut self, lb: &'a [f64], ub: &'a [f64]) -> Self {
        self.lb = lb;
        self.ub = ub;
        self
    }

    /// The same constraints with the objective ½‖A x − b‖² (A r×n).
    pub fn with_least_squares(mut self, a: &'a [f64], b: &'a [f64], r: usize) -> Self {
        self.ls = Some(LeastSquares { a, b, r });
        self
    }
}

/// A constraint of a [`Problem`], as named in errors and in the active set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Constraint {
    /// Row i of G x ≥ h.
    Row(usize),
    /// x_j ≥ lb_j.
    Lower(usize),
    /// x_j ≤ ub_j.
    Upper(usize),
}

impl fmt::Display for Constraint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Constraint::Row(i) => write!(f, "row {i} of G x >= h"),
            Constraint::Lower(j) => write!(f, "lower bound of x[{j}]"),
            Constraint::Upper(j) => write!(f, "upper bound of x[{j}]"),
        }
    }
}

/// Tolerances and limits. The defaults are what the tests and the corpus
/// figures in `docs/dense-qp.md` were measured with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// A row g·x ≥ h outside the working set counts as satisfied when
    /// g·x − h ≥ −primal_tol·(Σ|g_j x_j| + |h| + 10⁻⁵·‖g‖₂(‖x‖₂ + ‖x0‖₂)):
    /// relative to the size of the terms whose difference is the slack (the
    /// rounding error that computing it commits), with a normwise floor 10⁵
    /// below for the rounding x carries from the unconstrained optimum x0, so
    /// that a bound or a vertex at exactly 0 is not held to exact zeros.
    /// (Bounds: |x_j| + |b| + 10⁻⁵(‖x‖₂ + ‖x0‖₂).) The final check holds the
    /// working set's rows normwise, to primal_tol·(‖g‖₂(‖x‖₂ + ‖x0‖₂) + |h|).
    /// All in the column-scaled variables; docs/dense-qp.md, "Binding bounds".
    pub primal_tol: f64,
    /// A new constraint counts as linearly dependent on the working set when
    /// the part of its transformed normal outside the working set's span is
    /// below this fraction of the whole (‖d₂‖ ≤ tol·‖d‖).
    pub dependency_tol: f64,
    /// Final stationarity check: max |(Px + q − Σ uₖnₖ)ᵢ| must be below this
    /// fraction of the largest Σ|terms| of any component, i.e. of the
    /// rounding that evaluating the residual itself commits (normwise; in
    /// least-squares form the gradient is Aᵀ(Ax − b)).
    pub stationarity_tol: f64,
    /// Bound on working-set changes (additions and removals) per solve,
    /// warm and cold attempt each.
    pub max_iterations: usize,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            primal_tol: 1e-9,
            dependency_tol: 1e-10,
            stationarity_tol: 1e-9,
            max_iterations: 1000,
        }
    }
}

/// What a successful solve did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveInfo {
    /// Working-set changes (additions and removals), warm and cold attempt
    /// together.
    pub iterations: usize,
    /// Size of the final working set.
    pub active_set_size: usize,
    /// The solve started from the previous solve's working set.
    pub warm: bool,
    /// The warm attempt failed (or ended in a doubtful verdict, or its
    /// multipliers cancel) and the answer comes from a cold restart.
    pub cold_fallback: bool,
    /// The Hessian (or A) was bit-identical to the previous solve's, so its
    /// factor was reused.
    pub factor_reused: bool,
    /// Full O(m·n) feasibility scans of all rows (the last one is the final
    /// primal check).
    pub full_scans: usize,
    /// Relative (normwise) stationarity residual found by the final check
    /// (in Hessian form measured against a cheaper scale first, so this can
    /// overstate the full figure; it is ≤ `stationarity_tol` either way).
    pub stationarity: f64,
}

/// Why a solve returned no point. Every variant carries what it found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum QpError {
    /// No point satisfies the constraints: `constraint` is violated by
    /// `violation` (its slack is −violation) at a point where it cannot be
    /// reduced without violating the working set. The proof is the Farkas
    /// combination ρ = nₚ − Σ rⱼnⱼ (rⱼ ≤ 0) of it and the working set:
    /// `certificate_residual` is ‖ρ‖ relative to the magnitudes it is made of
    /// (0: exactly contradictory, e.g. lb > ub or a zero row), and every
    /// point satisfying the constraints would lie at least `distance_bound`
    /// (∞-norm) from the solver's last iterate — ∞ or beyond 10⁹·(1 + ‖x‖∞)
    /// when this is reported (see docs/dense-qp.md).
    Infeasible {
        constraint: Constraint,
        violation: f64,
        certificate_residual: f64,
        distance_bound: f64,
    },
    /// The Hessian (or A) is not positive definite (full rank) to working
    /// precision: pivot `pivot` of its factorisation was `value`.
    NotConvex { pivot: usize, value: f64 },
    /// More than `limit` working-set changes without reaching the optimum.
    IterationLimit { iterations: usize, limit: usize },
    /// The problem is larger than the workspace: `what` needs `needed`, the
    /// workspace has `capacity`.
    Capacity {
        what: &'static str,
        needed: usize,
        capacity: usize,
    },
    /// A slice has the wrong length (or n is 0).
    InvalidInput {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    /// A NaN or infinity where a finite number is required: `what[index]`
    /// (flat, row-major index).
    NonFinite { what: &'static str, index: usize },
    /// The final KKT check failed although the active-set iteration ended:
    /// relative stationarity residual `stationarity` (limit `tol`), or an
    /// active row violated by `primal` (relative). A numerical breakdown,
    /// not a property of the problem.
    KktCheckFailed {
        stationarity: f64,
        primal: f64,
        tol: f64,
    },
}

impl fmt::Display for QpError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            QpError::Infeasible {
                constraint,
                violation,
                certificate_residual,
                distance_bound,
            } => write!(
                f,
                "QP infeasible: {constraint} violated by {violation:.3e} and blocked \
                 (certificate residual {certificate_residual:.1e}, feasible points if any \
                 at least {distance_bound:.1e} away)"
            ),
            QpError::NotConvex { pivot, value } => write!(
                f,
                "Hessian not positive definite: pivot {pivot} of its factor is {value:.3e}"
            ),
            QpError::IterationLimit { iterations, limit } => write!(
                f,
                "active-set iteration limit reached ({iterations} > {limit})"
            ),
            QpError::Capacity {
                what,
                needed,
                capacity,
            } => write!(
                f,
                "problem too large for the workspace: {what} needs {needed}, capacity {capacity}"
            ),
            QpError::InvalidInput {
                what,
                expected,
                got,
            } => write!(
                f,
                "invalid input: {what} has length {got}, expected {expected}"
            ),
            QpError::NonFinite { what, index } => {
                write!(f, "invalid input: {what}[{index}] is not finite")
            }
            QpError::KktCheckFailed {
                stationarity,
                primal,
                tol,
            } => write!(
                f,
                "final KKT check failed: stationarity {stationarity:.2e}, active-row \
                 violation {primal:.2e} (tolerance {tol:.1e})"
            ),
        }
    }
}

impl std::error::Error for QpError {}
