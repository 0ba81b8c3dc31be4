//! The exact optimum of a singular least-squares level from the working set of its
//! regularized solve.
//!
//! The dense solver (Goldfarb–Idnani) needs a positive definite Hessian, so a level whose
//! objective leaves directions free is solved with `λ‖y − c‖²` added ([`crate::dense`]).
//! That answer is off the level's optimum by O(λ/σ) along every direction of curvature σ;
//! proximal steps shrink the error by λ/(σ + λ) per step, which is slow where σ is near λ
//! and, with a constraint active along such a direction, leaves task values 10⁻⁸ off (the
//! random hierarchies of issue 23). The regularized solve's working set is, however,
//! almost always the level's: on it the level is an equality-constrained least-squares
//! problem, which this module solves without λ and with a rank-revealing factorization —
//! the working set's rows eliminated by [`HeldSpace`] (`y = y_p + Z w`), then `A Z` by a
//! one-sided Jacobi SVD, singular values below [`RANK_CUT`] of the largest taken as zero
//! and the free part of `w` kept at the regularized answer (the same tie-break, towards
//! the least scaled step; after a retry below, at the point a member left). The point is taken only if it is a KKT point of the level:
//! every row and bound holds to the solver's primal tolerance and every working-set
//! multiplier is non-negative. Where one is not, the member with the most negative
//! multiplier leaves, or the most violated row joins, and the equality problem is solved
//! again, for at most [`PASSES`] passes (a primal active-set method started at the
//! regularized working set); past them the regularized answer stands. A member that left
//! and is then missed has the optimum without it taken again nearest the point it left
//! (`Polish::retry_from_left_point`; a pass of its own), and so do the later passes.

use fulcrum_dense_qp::{Constraint, Problem};

use crate::held::{dot, fixed_by_bounds, HeldSpace};
use crate::svd::jacobi;

/// `y += a·x`.
fn axpy(a: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += a * xi;
    }
}

/// Singular values of `A Z` below this fraction of the largest count as zero — the largest
/// of `A Z` or, where that is larger, the largest column norm of the polished problem's own
/// least-squares matrix (the level's A, or for a level with held rows its A in their free
/// directions; a single-level problem's regularized polish too): where the working set
/// leaves only directions A does not weigh, `A Z` is the rounding of a zero (10⁻¹⁷) and,
/// judged against itself, looked of full rank (the random hierarchies' seed 37443, found at
/// 10⁵: an answer of 3·10¹⁶ along a direction the level does not see). Exact rank
/// deficiency reads ≈ 10⁻¹⁶ in the unit-diagonal scaling, the shipped scenes'
/// weakest directions 10⁻⁶ (dof_24, a pivot of 10⁻¹² of P), both on the right side.
pub const RANK_CUT: f64 = 1e-10;

/// Working-set changes tried before the regularized answer is kept. Most levels need one
/// or two; where two joints sit in narrow rate intervals with multipliers of 10⁻⁶ against
/// 6 for the task's row, the changes wander between their bounds for 9–20 passes
/// (two_slu_two_operators, ticks 153 and 159: with 8 the regularized answer stood, level
/// 0's value 1.2–1.4× its optimum's). A pass costs one equality solve of the level.
pub const PASSES: usize = 32;

/// Buffers of the polish, sized once for `n` unknowns and `r` objective rows.
pub(crate) struct Polish {
    /// The unknowns of the problem being polished (at most `n_max`).
    n: usize,
    n_max: usize,
    space: HeldSpace,
    /// The working set: members and their rows (`q × n`) and right-hand sides.
    members: Vec<Constraint>,
    /// The member added by the last change, if the last change added one.
    fresh: Option<Constraint>,
    /// The member removed by the last change, if the last change removed one (or retried
    /// its removal, [`Polish::retry_from_left_point`]).
    dropped: Option<Constraint>,
    /// The point `dropped` was a member at.
    previous: Vec<f64>,
    /// The last pass retried `dropped`'s removal from `previous`.
    retried: bool,
    /// The point the equality optima are taken nearest to: the regularized answer, or,
    /// after a retry, the point the member last retried left.
    reference: Vec<f64>,
    rows: Vec<f64>,
    rhs: Vec<f64>,
    /// `A Z` by columns (`free` columns of `r`), then `A Z V`; and V (`free × free`).
    az: Vec<f64>,
    v: Vec<f64>,
    /// `b − A y_p − A Z w_ref`, then scratch of the objective's residual.
    t: Vec<f64>,
    w: Vec<f64>,
    /// `Mᵀ` for the wide case's QR or SVD, and the QR steps' solution.
    mt: Vec<f64>,
    d: Vec<f64>,
    /// The wide case's reflectors: their scales and R's diagonal.
    tau: Vec<f64>,
    beta: Vec<f64>,
    /// `az` and `t` kept for the SVD when the QR step finds M rank-deficient.
    az_copy: Vec<f64>,
    t_copy: Vec<f64>,
    y: Vec<f64>,
    /// The objective's gradient at y, and the multipliers' normal equations.
    grad: Vec<f64>,
    gram: Vec<f64>,
    u: Vec<f64>,
    /// The largest column norm of the polished problem's least-squares matrix: the scale the
    /// rank cuts of `A Z` are taken against (see [`RANK_CUT`]).
    a_scale: f64,
}

/// What the polish found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Polished {
    /// An exact KKT point of the level, in the caller's `y`.
    Optimal,
    /// None within [`PASSES`] working-set changes: `y` untouched.
    Kept,
}

impl Polish {
    pub(crate) fn new(n: usize, r: usize) -> Self {
        Polish {
            n,
            n_max: n,
            space: HeldSpace::new(n, n),
            members: Vec::with_capacity(n + 1),
            fresh: None,
            dropped: None,
            previous: vec![0.0; n],
            retried: false,
            reference: vec![0.0; n],
            rows: vec![0.0; (n + 1) * n],
            rhs: vec![0.0; n + 1],
            az: vec![0.0; r.max(1) * n],
            v: vec![0.0; n * n],
            t: vec![0.0; r.max(n)],
            w: vec![0.0; n],
            mt: vec![0.0; n * n],
            d: vec![0.0; n],
            tau: vec![0.0; n],
            beta: vec![0.0; n],
            az_copy: vec![0.0; r.max(1) * n],
            t_copy: vec![0.0; r.max(n)],
            y: vec![0.0; n],
            grad: vec![0.0; n],
            gram: vec![0.0; (n + 1) * (n + 1)],
            u: vec![0.0; n + 1],
            a_scale: 0.0,
        }
    }

    /// Polishes `y` (the regularized answer of `prob`, which must be in least-squares
    /// form) on the working set `active`, to the primal tolerance `tol`.
    pub(crate) fn run(
        &mut self,
        prob: &Problem,
        active: impl Iterator<Item = Constraint>,
        tol: f64,
        y: &mut [f64],
    ) -> Polished {
        let Some(ls) = prob.ls else {
            return Polished::Kept;
        };
        if prob.n > self.n_max || ls.r * prob.n > self.az.len() || ls.r > self.t.len() {
            return Polished::Kept;
        }
        self.n = prob.n;
        self.space.set_dimension(prob.n);
        // The problem's own, the same on every pass.
        let (n, r) = (prob.n, ls.r);
        self.a_scale = (0..n)
            .map(|j| (0..r).map(|k| ls.a[k * n + j].powi(2)).sum::<f64>().sqrt())
            .fold(0.0, f64::max);
        self.members.clear();
        self.members.extend(active.take(self.n));
        self.fresh = None;
        self.dropped = None;
        self.retried = false;
        self.reference[..n].copy_from_slice(y);
        for _ in 0..PASSES {
            let set = match self.equality_optimum(prob) {
                Equalities::Contradictory => self.make_room(prob),
                other => other,
            };
            if set != Equalities::Met {
                return Polished::Kept;
            }
            let verdict = self.check(prob, tol);
            self.fresh = None;
            let dropped = self.dropped.take();
            let retried = std::mem::take(&mut self.retried);
            match verdict {
                Verdict::Optimal => {
                    y.copy_from_slice(&self.y[..self.n]);
                    return Polished::Optimal;
                }
                Verdict::Drop(k) => {
                    self.dropped = Some(self.members.remove(k));
                    self.previous[..n].copy_from_slice(&self.y[..n]);
                }
                Verdict::Add(c) if dropped == Some(c) && !retried => {
                    self.retry_from_left_point(c);
                }
                // A member read as missed is its own rounding: adding it again changes
                // nothing, so the polish gives up rather than loop.
                Verdict::Add(c) if self.members.contains(&c) => return Polished::Kept,
                Verdict::Add(c) if self.members.len() < self.n => {
                    self.members.push(c);
                    self.fresh = Some(c);
                }
                Verdict::Add(_) | Verdict::Unsure => return Polished::Kept,
            }
        }
        Polished::Kept
    }

    /// The member `c` just dropped on a negative multiplier reads as missed by the optimum
    /// without it. In exact arithmetic that optimum, taken nearest the point `c` left (an
    /// optimum on the set with `c`), lies strictly inside `c`: the step from that point is
    /// the least-norm one, `p = −u_c Z H⁺ Zᵀn_c` (Z the free directions without `c`,
    /// H = ZᵀAᵀAZ), so `n_c·p = −u_c gᵀH⁺g` with `g = Zᵀn_c`, which is positive: g ≠ 0 (the
    /// members are independent) and lies in the range of H (it is `Zᵀ∇f / u_c`). Taken
    /// nearest the regularized answer, the optimum can lie past `c` along the directions
    /// the level leaves free. So the pass is made again with the optimum taken nearest the
    /// point `c` left, and so are the later passes' optima, until another such retry; if it
    /// misses `c` too, `c` rejoins as any missed row. Measured: random hierarchy seed
    /// 563093 (found at 10⁶), two nearly parallel hard rows, multipliers of −3·10⁻¹⁴ and
    /// −6·10⁻¹⁴ on a gradient of 1.6·10⁻¹⁴ of its terms: each row left in turn, the optimum
    /// without it (nearest the regularized answer) missed it by 10⁻⁶, it rejoined, and the
    /// polish cycled with period 4 until the passes ran out; the regularized answer stood,
    /// a row missed by 2·10⁻⁸ and the levels below 2·10⁻⁸ off their optima. Taken nearest
    /// the point the row left, the optimum met it.
    fn retry_from_left_point(&mut self, c: Constraint) {
        let n = self.n;
        self.reference[..n].copy_from_slice(&self.previous[..n]);
        self.dropped = Some(c);
        self.retried = true;
    }

    /// The members contradict each other (one depends on the others, and the point they
    /// fix misses it): one must leave, as in a dual step. The latest first, except the
    /// member that just joined (it is why the set changed), the first removal that leaves a
    /// consistent set is kept; `Contradictory` (the set as it was) if none does. Measured on
    /// two_slu_two_operators: a general row joining at tick 171 depended on the members,
    /// and at tick 207 the regularized solve's working set held two dependent rows whose
    /// right-hand sides differ by rounding; the polish gave up on both, and level 0 kept
    /// its regularized answer (2.2× its optimum's value; 1.7·10⁻⁴ where 10⁻²⁴ is
    /// reachable).
    fn make_room(&mut self, prob: &Problem) -> Equalities {
        let keep = usize::from(self.fresh.is_some());
        for k in (0..self.members.len().saturating_sub(keep)).rev() {
            let out = self.members.remove(k);
            match self.equality_optimum(prob) {
                Equalities::Met => {
                    // The newcomer's multiplier is ≥ 0 only against the set it joined; on
                    // the set without `out` it is judged like the others.
                    self.fresh = None;
                    return Equalities::Met;
                }
                Equalities::Unsettled => return Equalities::Unsettled,
                Equalities::Contradictory => self.members.insert(k, out),
            }
        }
        Equalities::Contradictory
    }

    /// The least-squares optimum with the working set's rows as equalities, nearest to
    /// `reference` among the optima, into `self.y`.
    fn equality_optimum(&mut self, prob: &Problem) -> Equalities {
        let n = self.n;
        let q = self.members.len();
        for (k, &c) in self.members.iter().enumerate() {
            let (row, rhs) = (&mut self.rows[k * n..(k + 1) * n], &mut self.rhs[k]);
            *rhs = member_row(prob, c, row);
        }
        self.space.factor(&self.rows[..q * n], &self.rhs[..q]);
        // Dependent members must agree with the others at the point. Only they: a member
        // the factorization took is met by construction, to its rounding, which against
        // the row's own terms can read as a contradiction (a bound at 0 whose component
        // of the point comes out at 10⁻²¹, on terms of 3·10⁻¹⁶: the polish cycled on it,
        // two_slu_two_operators tick 205 warm from 204).
        let y_p = self.space.point();
        for k in (0..q).filter(|&k| !self.space.taken(k)) {
            let row = &self.rows[k * n..(k + 1) * n];
            let terms =
                self.rhs[k].abs() + row.iter().zip(y_p).map(|(a, b)| (a * b).abs()).sum::<f64>();
            if (dot(row, y_p) - self.rhs[k]).abs() > 1e-12 * terms.max(f64::MIN_POSITIVE) {
                return Equalities::Contradictory;
            }
        }
        let free = self.space.free();
        let ls = prob.ls.expect("checked by run");
        let r = ls.r;
        // w_ref: the reference's coordinates in the free directions.
        for c in 0..free {
            let z = self.space.direction(c);
            self.w[c] = (0..n).map(|j| z[j] * (self.reference[j] - y_p[j])).sum();
        }
        // A Z by columns, and t = b − A(y_p + Z w_ref).
        if q == 0 {
            // Z = I (HeldSpace's unit vectors in order).
            for c in 0..free {
                for k in 0..r {
                    self.az[c * r + k] = ls.a[k * n + c];
                }
            }
        } else {
            for c in 0..free {
                let z = self.space.direction(c);
                for k in 0..r {
                    self.az[c * r + k] = dot(&ls.a[k * n..(k + 1) * n], z);
                }
            }
        }
        for k in 0..r {
            let ak = &ls.a[k * n..(k + 1) * n];
            let at_ref: f64 = (0..free).map(|c| self.az[c * r + k] * self.w[c]).sum();
            self.t[k] = ls.b[k] - dot(ak, y_p) - at_ref;
        }
        if !self.least_squares_step(r, free) {
            return Equalities::Unsettled;
        }
        let y_p = self.space.point();
        for j in 0..n {
            self.y[j] = y_p[j]
                + (0..free)
                    .map(|c| self.space.direction(c)[j] * self.w[c])
                    .sum::<f64>();
        }
        self.snap_fixed_members(prob);
        if self.y[..n].iter().all(|v| v.is_finite()) {
            Equalities::Met
        } else {
            Equalities::Contradictory
        }
    }

    /// A member bound whose pair meets it (`lb = ub`, a fixed rate) holds exactly: its
    /// unknown is put on it. The equality solve meets it to its rounding only (a component
    /// of 2·10⁻¹⁷ where the bound is 0), and the other bound of the pair then reads as
    /// missed: with every direction taken by members the polish could not add it and gave
    /// up (seed 632548 of the random hierarchies, found at 10⁶: the regularized answer
    /// stood, a row missed by 5.9·10⁻¹⁰ and level 0 9·10⁻⁹ below its optimum). The members'
    /// rows move by that rounding, which their feasibility test allows ([`MEMBER_FLOOR`]).
    /// Only such bounds: snapping every member bound moved the point of a degenerate
    /// vertex enough that a row through it read as missed, and the polish cycled between
    /// them (panda_port tick 520, 1.1·10⁻³ above the optimum it had found).
    fn snap_fixed_members(&mut self, prob: &Problem) {
        for &c in &self.members {
            if let Constraint::Lower(j) | Constraint::Upper(j) = c {
                if let (Some(&lo), Some(&hi)) = (prob.lb.get(j), prob.ub.get(j)) {
                    if fixed_by_bounds(lo, hi) {
                        self.y[j] = lo;
                    }
                }
            }
        }
    }

    /// `w += M⁺ t` for `M = A Z` (`az`, `free` columns of length `r`): the least-squares
    /// step of least norm, i.e. from `w_ref` the nearest optimum. `M` of full rank by
    /// Householder QR: of `M` where it is tall (a level made singular only by the working
    /// set's count), of `Mᵀ` where it is wide (a level with fewer rows than free
    /// directions: the brief's suture alone at level 0); otherwise by a one-sided Jacobi
    /// SVD of `M`, or of `Mᵀ` when that has fewer columns, singular values below
    /// [`RANK_CUT`] of the larger of `M`'s largest and `a_scale` taken as zero.
    fn least_squares_step(&mut self, r: usize, free: usize) -> bool {
        if free == 0 {
            return true;
        }
        if free <= r {
            self.az_copy[..free * r].copy_from_slice(&self.az[..free * r]);
            self.t_copy[..r].copy_from_slice(&self.t[..r]);
            if self.qr_step(r, free) {
                return true;
            }
            self.az[..free * r].copy_from_slice(&self.az_copy[..free * r]);
            self.t[..r].copy_from_slice(&self.t_copy[..r]);
        }
        if free <= r {
            let settled = jacobi(
                &mut self.az[..free * r],
                &mut self.v[..free * free],
                r,
                free,
            );
            if !settled {
                return false;
            }
            for (c, col, s2) in kept_columns(&self.az[..free * r], r, free, self.a_scale) {
                let coef = dot(col, &self.t[..r]) / s2;
                axpy(coef, &self.v[c * free..(c + 1) * free], &mut self.w[..free]);
            }
            return true;
        }
        // Mᵀ by columns (r columns of length free): Mᵀ W = Ũ Σ, so M⁺ t =
        // Σ_j (MᵀW)_j (W_jᵀ t) / σ_j².
        self.transpose_m(r, free);
        if self.lq_step(r, free) {
            return true;
        }
        self.transpose_m(r, free);
        if !jacobi(&mut self.mt[..r * free], &mut self.v[..r * r], free, r) {
            return false;
        }
        for (k, col, s2) in kept_columns(&self.mt[..r * free], free, r, self.a_scale) {
            let coef = dot(&self.v[k * r..(k + 1) * r], &self.t[..r]) / s2;
            axpy(coef, col, &mut self.w[..free]);
        }
        true
    }

    /// The tall case by Householder QR of `M` in place; false (and `az`, `t` spoiled) if
    /// a diagonal of R is below [`RANK_CUT`] of the largest column norm (of `M`, or
    /// `a_scale` where larger).
    fn qr_step(&mut self, r: usize, free: usize) -> bool {
        let biggest = (0..free)
            .map(|c| column_norm(&self.az, r, c))
            .fold(self.a_scale, f64::max);
        let (a, t) = (&mut self.az[..free * r], &mut self.t[..r]);
        for j in 0..free {
            let Some((beta, scale)) = reflect(a, r, free, j, RANK_CUT * biggest) else {
                return false;
            };
            let col = &mut a[j * r..(j + 1) * r];
            let v = &col[j..];
            let s = dot(v, &t[j..]) * scale;
            axpy(-s, v, &mut t[j..]);
            col[j] = beta;
        }
        // R δ = (Qᵀ t)[..free], R's column c at a[c·r..c·r + c + 1].
        for i in (0..free).rev() {
            let mut v = t[i];
            for c in i + 1..free {
                v -= a[c * r + i] * self.d[c];
            }
            self.d[i] = v / a[i * r + i];
        }
        for c in 0..free {
            self.w[c] += self.d[c];
        }
        true
    }

    /// `mt ← Mᵀ` by columns (r columns of length `free`) from `az`.
    fn transpose_m(&mut self, r: usize, free: usize) {
        for c in 0..free {
            for k in 0..r {
                self.mt[k * free + c] = self.az[c * r + k];
            }
        }
    }

    /// The wide case (`r < free`) by Householder QR of `Mᵀ` in place (`mt`): `Mᵀ = Q R`,
    /// so `M = Rᵀ Qᵀ` and the least-norm `δ` with `M δ = t` is `Q R⁻ᵀ t` — `r` reflectors
    /// of length `free` where the SVD rotates until `Mᵀ`'s columns are orthogonal (six to
    /// ten sweeps of `r(r − 1)/2` pairs). False (and `mt` spoiled) under the rank test of
    /// [`Polish::qr_step`]: a diagonal of R below [`RANK_CUT`] of the largest row norm of
    /// `M` (or `a_scale` where larger).
    fn lq_step(&mut self, r: usize, free: usize) -> bool {
        let biggest = (0..r)
            .map(|k| column_norm(&self.mt, free, k))
            .fold(self.a_scale, f64::max);
        let a = &mut self.mt[..r * free];
        for j in 0..r {
            // The reflector stays in place (v's first entry in column j's diagonal slot):
            // δ needs it after the triangular solve.
            let Some((beta, scale)) = reflect(a, free, r, j, RANK_CUT * biggest) else {
                return false;
            };
            self.tau[j] = scale;
            self.beta[j] = beta;
        }
        // Rᵀ y = t (R's column i above its diagonal at a[i·free..i·free + i]), y into d.
        let u = &mut self.d[..free];
        for i in 0..r {
            let mut v = self.t[i];
            for c in 0..i {
                v -= a[i * free + c] * u[c];
            }
            u[i] = v / self.beta[i];
        }
        u[r..].fill(0.0);
        // δ = Q (y, 0) = H₀ ⋯ H_{r−1} (y, 0).
        for j in (0..r).rev() {
            let v = &a[j * free + j..(j + 1) * free];
            let s = dot(v, &u[j..]) * self.tau[j];
            axpy(-s, v, &mut u[j..]);
        }
        for c in 0..free {
            self.w[c] += u[c];
        }
        true
    }

    /// Whether `self.y` is a KKT point of `prob`, or which working-set change to try.
    fn check(&mut self, prob: &Problem, tol: f64) -> Verdict {
        // A row missed by more than rounding joins, although the solver's tolerance would
        // let it pass: the exact optimum is on it, and the level below would otherwise
        // take the missed part as room (10⁻⁹ of a row buys 10⁻⁸ of the next level's
        // objective in the random hierarchies).
        let tol = tol.min(FEASIBLE);
        if let Some(c) = most_violated(prob, &self.y[..self.n], tol, &self.members) {
            return Verdict::Add(c);
        }
        match self.most_negative_multiplier(prob) {
            Multipliers::Negative(k) => Verdict::Drop(k),
            Multipliers::NonNegative => Verdict::Optimal,
            Multipliers::Unknown => Verdict::Unsure,
        }
    }

    /// The working-set member whose multiplier is negative beyond rounding, the most
    /// negative, from `Σ u_k n_k = ∇f(y)` solved by its normal equations (the members
    /// are independent: the dense solver's working set is, and a change keeps it so or
    /// is refused by `equality_optimum`).
    fn most_negative_multiplier(&mut self, prob: &Problem) -> Multipliers {
        let n = self.n;
        let q = self.members.len();
        let ls = prob.ls.expect("checked by run");
        self.grad[..n].fill(0.0);
        // The gradient's terms Σ_k |a_k|·(|a_k·y| + |b_k|), per unknown, for the scale of
        // the stationarity test (in `az`, free after the step).
        let terms = &mut self.az[..n];
        terms.fill(0.0);
        for k in 0..ls.r {
            let ak = &ls.a[k * n..(k + 1) * n];
            let ay = dot(ak, &self.y[..n]);
            let res = ay - ls.b[k];
            let size = ay.abs() + ls.b[k].abs();
            for j in 0..n {
                self.grad[j] += res * ak[j];
                terms[j] += ak[j].abs() * size;
            }
        }
        let scale = terms.iter().fold(0.0f64, |a, v| a.max(*v));
        if q == 0 {
            let off = self.grad[..n].iter().fold(0.0f64, |a, v| a.max(v.abs()));
            return if off <= STATIONARY * scale {
                Multipliers::NonNegative
            } else {
                Multipliers::Unknown
            };
        }
        let rows = &self.rows[..q * n];
        for i in 0..q {
            for k in 0..=i {
                self.gram[i * q + k] = dot(&rows[i * n..(i + 1) * n], &rows[k * n..(k + 1) * n]);
            }
            self.u[i] = dot(&rows[i * n..(i + 1) * n], &self.grad[..n]);
        }
        if !cholesky_solve(&mut self.gram[..q * q], &mut self.u[..q], q) {
            return Multipliers::Unknown;
        }
        // Σ u_k n_k must give back the gradient (the step's optimality on the set).
        for j in 0..n {
            let fit: f64 = (0..q).map(|k| self.u[k] * rows[k * n + j]).sum();
            if (self.grad[j] - fit).abs() > STATIONARY * scale {
                return Multipliers::Unknown;
            }
        }
        let gnorm = self.grad[..n].iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let scale = self.u[..q]
            .iter()
            .enumerate()
            .map(|(k, u)| {
                (u * dot(&rows[k * n..(k + 1) * n], &rows[k * n..(k + 1) * n]).sqrt()).abs()
            })
            .fold(gnorm, f64::max);
        let mut worst = Multipliers::NonNegative;
        let mut most = -DUAL_TOL * scale;
        for k in 0..q {
            let size = self.u[k] * dot(&rows[k * n..(k + 1) * n], &rows[k * n..(k + 1) * n]).sqrt();
            // The member that just joined because the point without it missed its row has a
            // multiplier ≥ 0 in exact arithmetic (f convex: the optimum on the other members
            // lies past the row, so the row binds); read as negative it is rounding. Dropped,
            // the point would miss the row again and the row rejoin, until the passes ran
            // out (two_slu_two_operators' level 0 at ticks 205, 206 and 209, kept with the
            // fixed findings: left at its regularized answer, values 1.6–2.7·10⁻⁴ where
            // 10⁻²⁴ is reachable).
            if size < most && self.fresh != Some(self.members[k]) {
                most = size;
                worst = Multipliers::Negative(k);
            }
        }
        worst
    }
}

/// The normwise floor of a member's terms in the polish's feasibility test: with
/// [`FEASIBLE`], 10⁻¹⁵ of `‖row‖‖y‖` (≈ 5ε, the rounding of the equality solve).
const MEMBER_FLOOR: f64 = 1e-2;

/// A row or bound counts as met by the polished point when it is missed by no more than
/// this fraction of its terms (rounding of a point of ~10 terms).
const FEASIBLE: f64 = 1e-13;

/// A multiplier counts as negative below this fraction of the gradient's scale.
const DUAL_TOL: f64 = 1e-9;

/// What [`Polish::equality_optimum`] found of the working set's rows as equalities.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Equalities {
    /// Consistent: their least-squares optimum is in `y`.
    Met,
    /// They contradict each other (a dependent member missed at the point), or the
    /// point is not finite.
    Contradictory,
    /// The step's SVD did not settle ([`jacobi`]): the polish gives up.
    Unsettled,
}

enum Verdict {
    Optimal,
    Drop(usize),
    Add(Constraint),
    /// The multipliers could not be solved for, or do not balance the gradient.
    Unsure,
}

/// What the working set's multipliers say.
enum Multipliers {
    NonNegative,
    /// The member with the most negative one.
    Negative(usize),
    /// Not solved (a singular Gram matrix), or `Σ u_k n_k` misses `∇f(y)` beyond
    /// [`STATIONARY`] of its scale (an SVD not converged, a step near [`RANK_CUT`]).
    Unknown,
}

/// Stationarity residual `‖∇f − Σ u_k n_k‖∞` allowed, relative to the gradient's terms.
const STATIONARY: f64 = 1e-9;

/// Row `c` of `prob` as `n · y ≥ rhs` into `row`; returns `rhs`.
fn member_row(prob: &Problem, c: Constraint, row: &mut [f64]) -> f64 {
    let n = prob.n;
    match c {
        Constraint::Row(i) => {
            row.copy_from_slice(&prob.g[i * n..(i + 1) * n]);
            prob.h[i]
        }
        Constraint::Lower(j) => {
            row.fill(0.0);
            row[j] = 1.0;
            prob.lb[j]
        }
        Constraint::Upper(j) => {
            row.fill(0.0);
            row[j] = -1.0;
            -prob.ub[j]
        }
    }
}

/// The row or bound of `prob` that `y` violates most beyond `tol` of its terms; a
/// member's terms include [`MEMBER_FLOOR`]`·‖row‖‖y‖`: it is held by the equality solve,
/// and what it misses is that solve's rounding, of order ε‖row‖‖y‖ (componentwise, a bound
/// at 0 met to 10⁻²¹ read as missed); only that much, so that a member whose normwise
/// scale is inflated by another unknown's large value is still held to its own terms.
fn most_violated(
    prob: &Problem,
    y: &[f64],
    tol: f64,
    members: &[Constraint],
) -> Option<Constraint> {
    let n = prob.n;
    let y_norm = dot(y, y).sqrt();
    let mut worst = None;
    let mut most = 0.0;
    // `miss` over `terms`; a member's floor is added only where it would be a candidate
    // (members are few, and the floor can only lower its figure).
    let mut consider = |c: Constraint, miss: f64, terms: f64, normal: Option<&[f64]>| {
        let mut short = miss / terms.max(f64::MIN_POSITIVE);
        if short > tol && short > most && members.contains(&c) {
            let row_norm = normal.map_or(1.0, |g| dot(g, g).sqrt());
            let held = terms + MEMBER_FLOOR * row_norm * y_norm;
            short = miss / held.max(f64::MIN_POSITIVE);
        }
        if short > tol && short > most {
            most = short;
            worst = Some(c);
        }
    };
    for i in 0..prob.m {
        let h = prob.h[i];
        if h == f64::NEG_INFINITY {
            continue;
        }
        let g = &prob.g[i * n..(i + 1) * n];
        let terms = h.abs() + g.iter().zip(y).map(|(a, b)| (a * b).abs()).sum::<f64>();
        consider(Constraint::Row(i), h - dot(g, y), terms, Some(g));
    }
    for j in 0..n {
        if let Some(&lo) = prob.lb.get(j).filter(|lo| lo.is_finite()) {
            consider(Constraint::Lower(j), lo - y[j], lo.abs() + y[j].abs(), None);
        }
        if let Some(&hi) = prob.ub.get(j).filter(|hi| hi.is_finite()) {
            consider(Constraint::Upper(j), y[j] - hi, hi.abs() + y[j].abs(), None);
        }
    }
    worst
}

/// Householder step `j` of the QR of `a` (`count` columns of length `len`, in place):
/// the reflector `v = (a_jj − β, a_j+1..,j)` of column j's part from row j, written over
/// it, and `H = I − v vᵀ / (β (β − a_jj))` applied to the columns after it. Returns
/// `(β, 1 / (β (β − a_jj)))` (R's diagonal and the reflector's scale), or `None` (nothing
/// changed) where that part's norm is at or below `cut`: rank deficient to the caller.
fn reflect(a: &mut [f64], len: usize, count: usize, j: usize, cut: f64) -> Option<(f64, f64)> {
    let (left, right) = a.split_at_mut((j + 1) * len);
    let col = &mut left[j * len..];
    let norm = dot(&col[j..], &col[j..]).sqrt();
    if norm <= cut || norm == 0.0 {
        return None;
    }
    let beta = if col[j] >= 0.0 { -norm } else { norm };
    col[j] -= beta;
    let scale = 1.0 / (beta * (beta - (col[j] + beta)));
    let v = &col[j..];
    for other in right.chunks_exact_mut(len).take(count - j - 1) {
        let s = dot(v, &other[j..]) * scale;
        axpy(-s, v, &mut other[j..]);
    }
    Some((beta, scale))
}

fn column_norm(a: &[f64], r: usize, c: usize) -> f64 {
    let col = &a[c * r..(c + 1) * r];
    dot(col, col).sqrt()
}

/// The columns of a one-sided Jacobi SVD's `U Σ` (`count` columns of length `len`) whose
/// σ is above [`RANK_CUT`] of the largest, or of `floor` (the level's own scale) where
/// that is larger: (index, column, σ²). The others are taken as zero singular values,
/// outside the pseudo-inverse.
fn kept_columns(
    cols: &[f64],
    len: usize,
    count: usize,
    floor: f64,
) -> impl Iterator<Item = (usize, &[f64], f64)> {
    let sigma_max = (0..count)
        .map(|c| column_norm(cols, len, c))
        .fold(floor, f64::max);
    (0..count).filter_map(move |c| {
        let col = &cols[c * len..(c + 1) * len];
        let s2 = dot(col, col);
        (s2 != 0.0 && s2.sqrt() > RANK_CUT * sigma_max).then_some((c, col, s2))
    })
}

/// Solves `G u = b` in place for the symmetric positive definite `G` (`q × q`, lower
/// triangle filled, row-major); false if a pivot is not positive.
fn cholesky_solve(g: &mut [f64], b: &mut [f64], q: usize) -> bool {
    for j in 0..q {
        let mut d = g[j * q + j];
        for k in 0..j {
            d -= g[j * q + k] * g[j * q + k];
        }
        if d <= 0.0 || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        g[j * q + j] = d;
        for i in j + 1..q {
            let mut s = g[i * q + j];
            for k in 0..j {
                s -= g[i * q + k] * g[j * q + k];
            }
            g[i * q + j] = s / d;
        }
    }
    for i in 0..q {
        let mut s = b[i];
        for k in 0..i {
            s -= g[i * q + k] * b[k];
        }
        b[i] = s / g[i * q + i];
    }
    for i in (0..q).rev() {
        let mut s = b[i];
        for k in i + 1..q {
            s -= g[k * q + i] * b[k];
        }
        b[i] = s / g[i * q + i];
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    /// The least-norm solution of the full-row-rank `M δ = t`, `Mᵀ (M Mᵀ)⁻¹ t`, by nalgebra's
    /// Cholesky: an implementation independent of the polish's QR and SVD.
    fn least_norm(m: &DMatrix<f64>, t: &DVector<f64>) -> DVector<f64> {
        let gram = m * m.transpose();
        m.transpose() * gram.cholesky().expect("full row rank").solve(t)
    }

    /// A polish whose `A Z` is `m` (r × free) and `t` its right-hand side, `w` from 0.
    fn step(m: &DMatrix<f64>, t: &DVector<f64>) -> (Vec<f64>, bool) {
        let (r, free) = m.shape();
        let mut p = Polish::new(free, r);
        for c in 0..free {
            for k in 0..r {
                p.az[c * r + k] = m[(k, c)];
            }
        }
        p.t[..r].copy_from_slice(t.as_slice());
        p.a_scale = 0.0;
        p.transpose_m(r, free);
        let by_qr = p.lq_step(r, free);
        p.w.fill(0.0);
        assert!(p.least_squares_step(r, free));
        (p.w[..free].to_vec(), by_qr)
    }

    #[test]
    fn a_wide_full_rank_step_is_the_least_norm_solution_by_qr() {
        // 3 rows, 7 free directions: the brief's suture-alone level has 6 on 8.
        let m = DMatrix::from_fn(3, 7, |i, j| {
            ((i * 7 + j) as f64 * 0.37).sin() + 0.1 * j as f64
        });
        let t = DVector::from_vec(vec![0.3, -1.2, 2.5]);
        let (w, by_qr) = step(&m, &t);
        assert!(by_qr, "a full-rank wide M is taken by the QR of Mᵀ");
        let reference = least_norm(&m, &t);
        let err = (DVector::from_vec(w.clone()) - &reference).amax() / reference.amax();
        assert!(err <= 1e-14, "QR step {w:?} against {reference}: {err:e}");
        let residual = (&m * DVector::from_vec(w) - &t).amax();
        assert!(residual <= 1e-14 * t.amax(), "M δ − t = {residual:e}");
    }

    #[test]
    fn a_wide_rank_deficient_step_falls_back_to_the_svd() {
        // Row 2 = row 0 + row 1, t consistent: rank 2; the least-norm solution is that of
        // the first two rows.
        let mut m = DMatrix::from_fn(3, 6, |i, j| {
            ((i * 6 + j) as f64 * 0.53).cos() - 0.2 * i as f64
        });
        let sum = m.row(0) + m.row(1);
        m.set_row(2, &sum);
        let t = DVector::from_vec(vec![0.7, -0.4, 0.3]);
        let (w, by_qr) = step(&m, &t);
        assert!(
            !by_qr,
            "a rank-deficient wide M is refused by the QR's rank test"
        );
        let top = m.rows(0, 2).into_owned();
        let reference = least_norm(&top, &t.rows(0, 2).into_owned());
        let err = (DVector::from_vec(w) - &reference).amax() / reference.amax();
        assert!(
            err <= 1e-12,
            "SVD step against the least-norm solution: {err:e}"
        );
    }
}
