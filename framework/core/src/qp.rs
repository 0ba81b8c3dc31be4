//! One quadratic program as the solvers see it, and the solver trait.
//!
//! ```text
//! minimize    ½ xᵀ P x + qᵀ x
//! subject to  G x ≥ h                     (general inequality rows)
//!             lb ≤ x ≤ ub                 (bounds; ±∞ where absent)
//!             C_k x + d_k ∈ SOC(dim_k)    (second-order cones: t ≥ ‖v‖ for (t, v))
//! ```
//!
//! When the objective comes from least-squares rows (`½‖A x − b‖²`, as every Fulcrum
//! objective does), `ls` carries `A` and `b` as well, so that a solver can work with `A`
//! directly: `P = AᵀA` squares the conditioning (≈ 2·10¹⁰ on the paper's problem).
//!
//! The data is dense and sized once; each tick overwrites the values in place and
//! leaves the shape (and so every solver's set-up) unchanged.

use nalgebra::{DMatrix, DVector};

/// A QP in dense form with fixed dimensions.
#[derive(Clone, Debug)]
pub struct Qp {
    /// Hessian, n × n, symmetric positive (semi)definite.
    pub p: DMatrix<f64>,
    /// Linear term, n.
    pub q: DVector<f64>,
    /// Least-squares form of the objective, if the objective is `½‖A x − b‖²`.
    pub ls: Option<(DMatrix<f64>, DVector<f64>)>,
    /// General rows, m × n: `G x ≥ h`.
    pub g: DMatrix<f64>,
    /// Right-hand sides, m.
    pub h: DVector<f64>,
    /// Lower bounds, n (−∞ for none).
    pub lb: DVector<f64>,
    /// Upper bounds, n (+∞ for none).
    pub ub: DVector<f64>,
    /// Cone rows, (Σ dims) × n.
    pub c: DMatrix<f64>,
    /// Cone offsets, Σ dims.
    pub d: DVector<f64>,
    /// Dimension of each cone, in row order of `c`.
    pub cone_dims: Vec<usize>,
    /// The last `2·held_pairs` rows of `G` are pairs `(a, −a)` with right-hand sides
    /// `(y − τ, −(y + τ))`: the band `|a·x − y| ≤ τ` that holds a higher priority level's
    /// optimal task value `y`. A solver with equality constraints may hold such a pair at
    /// its centre, `a·x = y` (clarabel does: an interior-point method cannot live inside a
    /// band 10⁻⁸ wide); one without takes the two rows as they are.
    pub held_pairs: usize,
    /// A point that meets the held rows: the answer of the level above (zeros when there
    /// is none, or when the QP was read from a file without `held_point`). A solver that
    /// eliminates the held rows starts from it, so that every row the level above met is
    /// met where the level's free directions start (it is projected onto the held rows
    /// first).
    pub held_point: DVector<f64>,
}

impl Qp {
    /// A zero QP with `n` unknowns, `m` general rows, `r` least-squares rows (0 for none)
    /// and the given cones.
    pub fn zeros(n: usize, m: usize, r: usize, cone_dims: Vec<usize>) -> Self {
        let k: usize = cone_dims.iter().sum();
        Qp {
            p: DMatrix::zeros(n, n),
            q: DVector::zeros(n),
            ls: (r > 0).then(|| (DMatrix::zeros(r, n), DVector::zeros(r))),
            g: DMatrix::zeros(m, n),
            h: DVector::zeros(m),
            lb: DVector::from_element(n, f64::NEG_INFINITY),
            ub: DVector::from_element(n, f64::INFINITY),
            c: DMatrix::zeros(k, n),
            d: DVector::zeros(k),
            cone_dims,
            held_pairs: 0,
            held_point: DVector::zeros(n),
        }
    }
    /// Number of unknowns.
    pub fn n(&self) -> usize {
        self.q.len()
    }
    /// Number of general rows.
    pub fn m(&self) -> usize {
        self.h.len()
    }
    /// True when the problem has second-order cones.
    pub fn has_cones(&self) -> bool {
        !self.cone_dims.is_empty()
    }
    /// Rebuilds `P` and `q` from the least-squares rows (no allocation).
    pub fn update_from_ls(&mut self) {
        if let Some((a, b)) = &self.ls {
            a.tr_mul_to(a, &mut self.p);
            a.tr_mul_to(b, &mut self.q);
            self.q.neg_mut();
        }
    }
    /// Objective value at `x`.
    pub fn objective(&self, x: &DVector<f64>) -> f64 {
        0.5 * x.dot(&(&self.p * x)) + self.q.dot(x)
    }
}

/// How a solve ended.
#[derive(Clone, Debug, PartialEq)]
pub enum SolveStatus {
    /// An optimum was found.
    Solved,
    /// The constraints cannot all be met.
    Infeasible,
    /// The solver stopped without an answer it can vouch for.
    Failed(String),
    /// The solve (every level, the fallback included) took longer than its wall-time
    /// budget (`[optimizer] max_solve_time`): whatever it answered, the tick holds.
    OverBudget(String),
}

impl SolveStatus {
    /// Short name for summaries (`solved`, `infeasible`, `failed`).
    pub fn name(&self) -> &'static str {
        match self {
            SolveStatus::Solved => "solved",
            SolveStatus::Infeasible => "infeasible",
            SolveStatus::Failed(_) => "failed",
            SolveStatus::OverBudget(_) => "over_budget",
        }
    }
}

/// What a solver reports besides the answer.
#[derive(Clone, Debug, PartialEq)]
pub struct SolveInfo {
    /// Final status; `x` is meaningful only when `Solved`.
    pub status: SolveStatus,
    /// Iterations of the solver.
    pub iterations: usize,
    /// The solver's own status text (e.g. clarabel's `PrimalInfeasible`); borrowed from a
    /// static string on the common paths, so that a solve need not allocate.
    pub detail: std::borrow::Cow<'static, str>,
}

/// A QP solver behind one interface. A solver is built for one problem shape, set up on
/// its first solve and updated in place afterwards; it may keep a warm start.
pub trait Solver: Send {
    /// Name used in scenes and reports (`clarabel`, `dense`).
    fn name(&self) -> &'static str;
    /// Whether it accepts second-order cones.
    fn supports_cones(&self) -> bool;
    /// Solves `qp`, writing the answer to `x` (length n).
    fn solve(&mut self, qp: &Qp, x: &mut DVector<f64>) -> SolveInfo;
    /// Asks the solver to give up after `seconds` of wall time (an interior-point method
    /// can stop itself; an active-set solver is bounded by its iteration cap instead, and
    /// ignores this). The controller measures the budget either way.
    fn set_time_limit(&mut self, _seconds: f64) {}
    /// Caps the solver's iterations per solve (working-set changes for an active-set
    /// method, interior-point steps for clarabel); past it the solve fails.
    fn set_iteration_limit(&mut self, _iterations: usize) {}
    /// Tells the solver that levels below hold this level's optimum (its task values become
    /// their held rows, so its rounding becomes theirs): a solver that can buy accuracy
    /// at some cost spends it then. Off by default.
    fn set_held_below(&mut self, _held: bool) {}
    /// Whether the last solve's answer is its level's only optimum: the objective is
    /// strictly convex on what the held rows of the levels above leave free, so a level
    /// below has nothing left to choose and the controller does not solve it. `false`
    /// where the solver cannot tell. `qp` is the problem just solved.
    fn answer_is_unique(&mut self, qp: &Qp) -> bool {
        let _ = qp;
        false
    }
}
