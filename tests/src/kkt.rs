//! An independent KKT certificate for an answer of a Fulcrum QP
//! (`minimize ½xᵀPx + qᵀx  s.t.  Gx ≥ h,  lb ≤ x ≤ ub`, [`fulcrum_core::Qp`]), trusting
//! neither solver: it reads only the QP as given (unscaled) and the point, and recovers the
//! multipliers itself.
//!
//! 1. Primal feasibility, every row and bound, unit-free as in docs/engine.md's independent
//!    row check: rows `(h − g·x)/(|h| + ‖g‖₁‖x‖∞)`, bounds `(lb − x)/(|lb| + ‖x‖∞)` and
//!    `(x − ub)/(|ub| + ‖x‖∞)` (a zero scale counts as 1), with ‖x‖∞ floored by the largest
//!    finite bound magnitude (the problem's own scale of x).
//! 2. The constraints active at x: scaled slack at most [`Tolerances::active`]. The two
//!    rows of a held pair (the band `|a·x − y| ≤ τ` holding a higher level's optimum,
//!    [`fulcrum_core::Qp::held_pairs`]) are both active anywhere inside their band: the
//!    band's width 2τ is the priority tolerance, not a feature of the optimum, and clarabel
//!    holds a pair at its centre (an equality) while the dense solver ends on one edge;
//!    both are optimal to that tolerance, so the pair is certified as an equality with a
//!    multiplier of either sign (`u₁a − u₂a`).
//! 3. Multipliers `u ≥ 0` of the active constraints by non-negative least squares
//!    (Lawson–Hanson, [`nnls`]) of `Px + q = Σ uᵢ nᵢ`, `nᵢ` the constraint normals
//!    (`g` for a row, `e_j` for a lower bound, `−e_j` for an upper one).
//! 4. The stationarity residual `r = Px + q − Σ uᵢnᵢ`, normwise relative to the sums of
//!    the absolute values of its terms: `‖D r‖∞ / max_j D_j(Σ_k|P_jk x_k| + |q_j| +
//!    Σ_i uᵢ|n_ij|)`, in the variables scaled to a unit-diagonal Hessian (`D_j = 1/√P_jj`),
//!    each sum floored by the same terms at the scale of the box (`Σ_k |P_jk|·w_k`, `w_k`
//!    the larger finite bound of `x_k`), so that an answer near 0 of a level that asks for
//!    ≈ nothing is not judged against rounding-sized terms.
//!
//! Why this measure of stationarity: cond(P) ≈ 10¹⁰ on these problems (P = AᵀA with
//! cond(A) ≈ 10⁵), so at the exact optimum of the stored data, merely evaluating `Px + q`
//! in floating point leaves a residual of order ε·Σ|terms| — up to 10⁻⁸ of |q| — and any
//! component-wise or |q|-relative test would refuse correct answers (docs/dense-qp.md, "KKT
//! check before Ok"). Relative to Σ|terms| the rounding of the evaluation itself is
//! ε·(n + m), whatever the conditioning, and the residual of a wrong answer is not. The
//! unit-diagonal scaling makes the measure independent of the joints' units: in SI a
//! prismatic column of P is 10⁶ times a revolute one, and unscaled, the revolute
//! components' residuals would be compared with the prismatic components' terms and
//! vanish. Passing the certificate bounds the answer's suboptimality: for every feasible z,
//! `f(z) − f(x) ≥ −Σ uᵢ sᵢ − ‖r‖·‖z − x‖`, with the slacks sᵢ of the active constraints
//! below the activity tolerance; it does not bound ‖x − x*‖, which cond(P) may amplify.

use fulcrum_core::Qp;
use nalgebra::{DMatrix, DVector};

/// A constraint of the QP.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Constraint {
    /// General row `i`: `g_i·x ≥ h_i`.
    Row(usize),
    /// `x_j ≥ lb_j`.
    Lower(usize),
    /// `x_j ≤ ub_j`.
    Upper(usize),
}

/// Tolerances of the certificate, all relative (unit-free).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerances {
    /// Largest scaled violation of a row or bound that counts as feasible.
    pub primal: f64,
    /// Largest scaled slack of a constraint that counts as active.
    pub active: f64,
    /// Largest relative stationarity residual that counts as optimal.
    pub stationarity: f64,
}

impl Default for Tolerances {
    /// The harness's tolerances, and why:
    /// - `primal` 1e-7: the dense solver holds its rows to 1e-9 of `|h| + ‖g‖‖x‖` in its
    ///   column-scaled variables, clarabel to its 1e-8 feasibility tolerance in its own
    ///   scaling (rows divided by their largest coefficient, columns to unit norm), which
    ///   differ from this measure by the ratio of the norms (≤ n = 8); 1e-7 admits both
    ///   with a margin and is 10× tighter than the engine's refusal threshold (1e-6).
    /// - `active` 1e-7: an interior-point answer approaches an active constraint from
    ///   inside; clarabel's slacks on active rows end at ≈ 1e-10..1e-9 of the row's scale
    ///   (measured by the bench). A looser threshold would let an inactive constraint soak
    ///   up a wrong gradient; this one admits at most 1e-7 of complementarity per
    ///   constraint, which is within what the primal tolerance already allows.
    /// - `stationarity` 1e-8: the rounding floor of the measure is ε(n + m) ≈ 10⁻¹⁴;
    ///   the dense solver's own check is 1e-9 on the same normwise measure; clarabel's
    ///   residual at its stopping point, translated to this measure, is ≈ 1e-9 (its dual
    ///   tolerance 1e-8 against max(1, ‖q‖∞ + ‖x‖ + ‖z‖), which is larger than Σ|terms|
    ///   in the lifted form). A wrong active set (a bound at 0 released or a facet
    ///   missed) leaves a residual of order 1 on this measure, so the threshold is not
    ///   near the boundary of either population.
    fn default() -> Self {
        Tolerances {
            primal: 1e-7,
            active: 1e-7,
            stationarity: 1e-8,
        }
    }
}

/// The verdict on one answer.
#[derive(Clone, Debug, PartialEq)]
pub struct Certificate {
    /// Worst scaled violation over rows and bounds (≤ 0 when every one holds).
    pub primal: f64,
    /// Where it is.
    pub worst: Option<Constraint>,
    /// `primal ≤ tol.primal`.
    pub feasible: bool,
    /// The active constraints and their recovered multipliers (in the QP's units).
    pub multipliers: Vec<(Constraint, f64)>,
    /// Relative stationarity residual (see the module docs).
    pub stationarity: f64,
    /// The component of the worst residual.
    pub stationarity_at: usize,
    /// `½xᵀPx + qᵀx`.
    pub objective: f64,
    /// `|½xᵀPx| + |qᵀx|`: the scale on which two objective values are compared.
    pub objective_scale: f64,
    /// Feasible, and stationarity within tolerance.
    pub passes: bool,
}

fn nonzero(s: f64) -> f64 {
    if s > 0.0 && s.is_finite() {
        s
    } else {
        1.0
    }
}

/// Whether row `i` belongs to a held pair, and its partner and band width if so.
fn held_partner(qp: &Qp, i: usize) -> Option<(usize, f64)> {
    let m = qp.m();
    let first = m - 2 * qp.held_pairs.min(m / 2);
    if i < first {
        return None;
    }
    let k = (i - first) / 2;
    let (a, b) = (first + 2 * k, first + 2 * k + 1);
    // h = (y − τ, −(y + τ)): width 2τ = −h_b − h_a.
    let width = (-qp.h[b] - qp.h[a]).max(0.0);
    Some((if i == a { b } else { a }, width))
}

/// The slack of constraint `c` at `x` (≥ 0 when it holds), in the QP's units.
pub fn slack(qp: &Qp, c: Constraint, x: &DVector<f64>) -> f64 {
    match c {
        Constraint::Row(i) => qp.g.row(i).transpose().dot(x) - qp.h[i],
        Constraint::Lower(j) => x[j] - qp.lb[j],
        Constraint::Upper(j) => qp.ub[j] - x[j],
    }
}

/// Certifies `x` as an answer of `qp` (no cones: the generated QPs have none).
pub fn certify(qp: &Qp, x: &DVector<f64>, tol: &Tolerances) -> Certificate {
    let (n, m) = (qp.n(), qp.m());
    // ‖x‖∞ floored by the box's scale (the largest finite bound magnitude): a point near 0
    // of a QP whose bounds are 10⁻³ is judged on the problem's scale, not on its own
    // rounding-sized one (where a residue of 10⁻¹⁸ against an x of 10⁻¹² reads 10⁻⁶).
    let box_scale = qp
        .lb
        .iter()
        .chain(qp.ub.iter())
        .filter(|b| b.is_finite())
        .fold(0.0f64, |a, b| a.max(b.abs()));
    let xmax = x.amax().max(box_scale);
    let mut worst = f64::NEG_INFINITY;
    let mut worst_at = None;
    // (constraint, normal as a dense vector, scaled slack)
    let mut active: Vec<(Constraint, DVector<f64>)> = Vec::new();
    for i in 0..m {
        let g = qp.g.row(i);
        if qp.h[i] == f64::NEG_INFINITY {
            continue;
        }
        let gx: f64 = g.iter().zip(x.iter()).map(|(a, b)| a * b).sum();
        let g1: f64 = g.iter().map(|a| a.abs()).sum();
        let scale = nonzero(qp.h[i].abs() + g1 * xmax);
        let slack = gx - qp.h[i];
        let v = -slack / scale;
        if v > worst {
            worst = v;
            worst_at = Some(Constraint::Row(i));
        }
        let is_active = match held_partner(qp, i) {
            Some((_, width)) if std::env::var_os("DIFF_STRICT").is_none() => {
                slack <= width + tol.active * scale
            }
            _ => slack <= tol.active * scale,
        };
        if is_active {
            active.push((Constraint::Row(i), g.transpose().into_owned()));
        }
    }
    for j in 0..n {
        for (bound, sign, c) in [
            (qp.lb[j], 1.0, Constraint::Lower(j)),
            (qp.ub[j], -1.0, Constraint::Upper(j)),
        ] {
            if !bound.is_finite() {
                continue;
            }
            let scale = nonzero(bound.abs() + xmax);
            // sign·(x − bound) ≥ 0 is the constraint; its slack:
            let slack = sign * (x[j] - bound);
            let v = -slack / scale;
            if v > worst {
                worst = v;
                worst_at = Some(c);
            }
            if slack <= tol.active * scale {
                let mut e = DVector::zeros(n);
                e[j] = sign;
                active.push((c, e));
            }
        }
    }
    let primal = if worst.is_finite() { worst } else { 0.0 };
    let feasible = primal <= tol.primal && x.iter().all(|v| v.is_finite());

    // The gradient and the sums of the absolute values of its terms.
    let px = &qp.p * x;
    let grad = &px + &qp.q;
    let mut terms = DVector::zeros(n);
    for j in 0..n {
        terms[j] = (0..n).map(|k| (qp.p[(j, k)] * x[k]).abs()).sum::<f64>() + qp.q[j].abs();
    }
    let d = DVector::from_fn(n, |j, _| {
        let pjj = qp.p[(j, j)];
        if pjj > 0.0 && pjj.is_finite() {
            1.0 / pjj.sqrt()
        } else {
            1.0
        }
    });
    // NNLS in the scaled variables, columns normalised (so that the fit weighs every
    // constraint alike): D g ≈ Σ vᵢ (D nᵢ / ‖D nᵢ‖), uᵢ = vᵢ / ‖D nᵢ‖.
    let k = active.len();
    let mut norms = vec![1.0; k];
    let mut a = DMatrix::zeros(n, k);
    for (c, (_, nv)) in active.iter().enumerate() {
        let scaled = nv.component_mul(&d);
        norms[c] = nonzero(scaled.norm());
        a.set_column(c, &(scaled / norms[c]));
    }
    let b = grad.component_mul(&d);
    let v = multipliers(qp, &active, &a, &b);
    let u: Vec<f64> = v.iter().zip(&norms).map(|(v, s)| v / s).collect();
    let mut resid = grad.clone();
    let mut denom = terms.clone();
    for (c, (_, nv)) in active.iter().enumerate() {
        resid.axpy(-u[c], nv, 1.0);
        for j in 0..n {
            denom[j] += (u[c] * nv[j]).abs();
        }
    }
    // The floor of the scale: the gradient's terms at the scale of the box, Σ_k |P_jk|·w_k
    // with w_k the larger magnitude of x_k's finite bounds. Where x and q are both ≈ 0
    // (a level whose rows ask for nothing, x ≈ 10⁻⁹ against bounds of 10⁻³), Σ|terms| at x
    // is itself rounding-sized and the ratio would read a regularizing solver's δ·x as a
    // residual of order 1; against the floor the measure bounds the suboptimality by
    // ≈ tol of the objective's range over the box, whatever x is.
    for j in 0..n {
        let floor: f64 = (0..n)
            .map(|k| {
                let w = qp.lb[k].abs().max(qp.ub[k].abs());
                qp.p[(j, k)].abs() * if w.is_finite() { w } else { 0.0 }
            })
            .sum();
        denom[j] = denom[j].max(floor);
    }
    let scaled_r = resid.component_mul(&d);
    let scaled_den = denom.component_mul(&d);
    let (at, rmax) = scaled_r
        .iter()
        .enumerate()
        .map(|(j, r)| (j, r.abs()))
        .fold((0, 0.0), |acc, e| if e.1 > acc.1 { e } else { acc });
    let stationarity = if rmax == 0.0 {
        0.0
    } else {
        rmax / nonzero(scaled_den.amax())
    };
    let quad = 0.5 * x.dot(&px);
    let lin = qp.q.dot(x);
    Certificate {
        primal,
        worst: worst_at,
        feasible,
        multipliers: active.iter().zip(&u).map(|((c, _), u)| (*c, *u)).collect(),
        stationarity,
        stationarity_at: at,
        objective: quad + lin,
        objective_scale: quad.abs() + lin.abs(),
        passes: feasible && stationarity.is_finite() && stationarity <= tol.stationarity,
    }
}

/// The multipliers of the active constraints (columns of `a`, scaled and normalised) that
/// fit `b` best, non-negative but for the held pairs: a pair (both rows active anywhere in
/// its band, module docs step 2) is one column of free sign, taken out first by projecting
/// `b` and the other columns on the complement of the pairs' span, then fitted by least
/// squares to what the others leave. Fed to [`nnls`] as two opposite columns (`u₁a −
/// u₂a`), the pairs make the passive set's least squares rank-deficient by construction,
/// and where the held rows are ill-conditioned (cond 10⁵ in the scaled variables) its
/// cut-off left 10⁻⁸–10⁻⁷ of a gradient that an exact KKT point balances to 10⁻¹⁶ (issue
/// 23's channel_slu findings, checked by enumerating the active sets). The pair's free
/// multiplier μ is reported on its first row if μ ≥ 0, on the second as −μ otherwise.
fn multipliers(
    qp: &Qp,
    active: &[(Constraint, DVector<f64>)],
    a: &DMatrix<f64>,
    b: &DVector<f64>,
) -> DVector<f64> {
    let is_pair_first = |c: &Constraint| match c {
        Constraint::Row(i) => held_partner(qp, *i).is_some_and(|(partner, _)| {
            partner > *i && active.iter().any(|(c, _)| *c == Constraint::Row(partner))
        }),
        _ => false,
    };
    let is_pair_second = |c: &Constraint| match c {
        Constraint::Row(i) => held_partner(qp, *i).is_some_and(|(partner, _)| {
            partner < *i && active.iter().any(|(c, _)| *c == Constraint::Row(partner))
        }),
        _ => false,
    };
    let free: Vec<usize> = (0..active.len())
        .filter(|&c| is_pair_first(&active[c].0))
        .collect();
    if free.is_empty() || std::env::var_os("DIFF_STRICT").is_some() {
        return nnls(a, b);
    }
    let signed: Vec<usize> = (0..active.len())
        .filter(|&c| !is_pair_first(&active[c].0) && !is_pair_second(&active[c].0))
        .collect();
    let f = DMatrix::from_fn(a.nrows(), free.len(), |r, c| a[(r, free[c])]);
    let svd = crate::settled_svd(&f);
    let cut = 1e-12 * svd.singular_values.max();
    let u_full = &svd.u;
    let rank = svd.singular_values.iter().filter(|&&s| s > cut).count();
    let basis = u_full.columns(0, rank).into_owned();
    let project = |v: &DVector<f64>| v - &basis * (basis.tr_mul(v));
    let an = DMatrix::from_fn(a.nrows(), signed.len(), |r, c| a[(r, signed[c])]);
    let mut an_proj = an.clone();
    for c in 0..signed.len() {
        let col = project(&an.column(c).into_owned());
        an_proj.set_column(c, &col);
    }
    let vn = nnls(&an_proj, &project(b));
    let rest = b - &an * &vn;
    let mu = svd.solve(&rest, cut);
    let mut v = DVector::zeros(active.len());
    for (k, &c) in signed.iter().enumerate() {
        v[c] = vn[k];
    }
    for (k, &c) in free.iter().enumerate() {
        if mu[k] >= 0.0 {
            v[c] = mu[k];
        } else {
            let Constraint::Row(i) = active[c].0 else {
                unreachable!("a held pair is a row")
            };
            let partner = held_partner(qp, i).expect("a held row").0;
            let second = active
                .iter()
                .position(|(c, _)| *c == Constraint::Row(partner))
                .expect("the partner is active");
            v[second] = -mu[k];
        }
    }
    v
}

/// Lawson–Hanson non-negative least squares: `argmin ‖A v − b‖₂` over `v ≥ 0`.
///
/// The passive set grows by the column of largest gradient `Aᵀ(b − Av)`; each
/// unconstrained least-squares step on the passive columns (by SVD, so that dependent
/// columns, as at a facet vertex where 8 planes meet and 3 are independent, do not break
/// it) is cut back where it would make a component negative, which leaves the passive set.
/// Stops when no column outside the passive set has a gradient above rounding
/// (1e-13·‖b‖ for unit columns), or after 5·(k + 1) outer steps.
pub fn nnls(a: &DMatrix<f64>, b: &DVector<f64>) -> DVector<f64> {
    let k = a.ncols();
    let mut v = DVector::zeros(k);
    if k == 0 {
        return v;
    }
    let mut passive = vec![false; k];
    let tol = 1e-13 * b.norm().max(f64::MIN_POSITIVE);
    for _ in 0..5 * (k + 1) {
        let w = a.tr_mul(&(b - a * &v));
        let Some((j, wj)) = (0..k)
            .filter(|&j| !passive[j])
            .map(|j| (j, w[j]))
            .max_by(|x, y| x.1.total_cmp(&y.1))
        else {
            break;
        };
        if wj <= tol {
            break;
        }
        passive[j] = true;
        for _ in 0..5 * (k + 1) {
            let z = passive_ls(a, b, &passive);
            if (0..k).all(|i| !passive[i] || z[i] > 0.0) {
                v = z;
                break;
            }
            // Step from v towards z as far as every passive component stays ≥ 0.
            let mut alpha = 1.0f64;
            for i in 0..k {
                if passive[i] && z[i] <= 0.0 {
                    let denom = v[i] - z[i];
                    if denom > 0.0 {
                        alpha = alpha.min(v[i] / denom);
                    } else {
                        alpha = 0.0;
                    }
                }
            }
            v += (z - &v) * alpha;
            for i in 0..k {
                if passive[i] && v[i] <= 1e-15 * v.amax().max(f64::MIN_POSITIVE) {
                    passive[i] = false;
                    v[i] = 0.0;
                }
            }
        }
    }
    v
}

/// Least squares on the passive columns (zero elsewhere), by SVD with a relative cut-off.
fn passive_ls(a: &DMatrix<f64>, b: &DVector<f64>, passive: &[bool]) -> DVector<f64> {
    let cols: Vec<usize> = (0..passive.len()).filter(|&i| passive[i]).collect();
    let mut z = DVector::zeros(passive.len());
    if cols.is_empty() {
        return z;
    }
    let sub = DMatrix::from_fn(a.nrows(), cols.len(), |r, c| a[(r, cols[c])]);
    let svd = crate::settled_svd(&sub);
    let cut = 1e-12 * svd.singular_values.max();
    let sol = svd.solve(b, cut);
    for (c, &i) in cols.iter().enumerate() {
        z[i] = sol[c];
    }
    z
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nnls_matches_a_hand_solved_problem() {
        // min ‖v₁(1,0) + v₂(1,1) − (2, −1)‖: unconstrained v = (3, −1); with v ≥ 0 the
        // answer is v = (2, 0), residual (0, −1).
        let a = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 0.0, 1.0]);
        let b = DVector::from_vec(vec![2.0, -1.0]);
        let v = nnls(&a, &b);
        assert!((v[0] - 2.0).abs() < 1e-14 && v[1] == 0.0, "{v}");
    }

    #[test]
    fn nnls_handles_dependent_columns() {
        // Three copies of one direction and its opposite: the fit uses the right sign.
        let a = DMatrix::from_row_slice(1, 4, &[1.0, 2.0, -1.0, 1.0]);
        let b = DVector::from_vec(vec![3.0]);
        let v = nnls(&a, &b);
        assert!(((&a * &v)[0] - 3.0).abs() < 1e-13, "{v}");
        assert!(v.iter().all(|x| *x >= 0.0));
    }

    fn box_qp() -> Qp {
        // min ½‖x − (2, −3)‖² s.t. 0 ≤ x ≤ 1 and x₀ + x₁ ≥ 0.5: optimum (1, 0).
        let mut qp = Qp::zeros(2, 1, 0, vec![]);
        qp.p.fill_with_identity();
        qp.q.copy_from_slice(&[-2.0, 3.0]);
        qp.g.copy_from_slice(&[1.0, 1.0]);
        qp.h[0] = 0.5;
        qp.lb.fill(0.0);
        qp.ub.fill(1.0);
        qp
    }

    #[test]
    fn the_optimum_passes_and_a_wrong_point_does_not() {
        let qp = box_qp();
        let tol = Tolerances::default();
        let good = certify(&qp, &DVector::from_vec(vec![1.0, 0.0]), &tol);
        assert!(good.passes, "{good:?}");
        assert!(good.stationarity < 1e-15);
        // Feasible but not optimal: x₁ away from its bound.
        let off = certify(&qp, &DVector::from_vec(vec![1.0, 0.2]), &tol);
        assert!(off.feasible && !off.passes, "{off:?}");
        // Infeasible.
        let out = certify(&qp, &DVector::from_vec(vec![1.0, -1e-3]), &tol);
        assert!(
            !out.feasible && out.worst == Some(Constraint::Lower(1)),
            "{out:?}"
        );
    }

    #[test]
    fn a_held_pair_is_an_equality_anywhere_in_its_band() {
        // min ½‖x − (1, 1)‖² with x₀ held in [0.3 − τ, 0.3 + τ] as a held pair (τ wide
        // enough that the band's centre is not within the activity tolerance of its edges).
        let tau = 1e-3;
        let mut qp = Qp::zeros(2, 2, 0, vec![]);
        qp.p.fill_with_identity();
        qp.q.copy_from_slice(&[-1.0, -1.0]);
        qp.g.copy_from_slice(&[1.0, -1.0, 0.0, 0.0]);
        qp.h.copy_from_slice(&[0.3 - tau, -(0.3 + tau)]);
        qp.held_pairs = 1;
        let tol = Tolerances::default();
        for x0 in [0.3 + tau, 0.3, 0.3 - 0.5 * tau] {
            let c = certify(&qp, &DVector::from_vec(vec![x0, 1.0]), &tol);
            assert!(c.passes, "{x0}: {c:?}");
        }
        let plain = Qp {
            held_pairs: 0,
            ..qp.clone()
        };
        let c = certify(&plain, &DVector::from_vec(vec![0.3, 1.0]), &tol);
        assert!(!c.passes, "as plain rows the centre is not optimal: {c:?}");
    }

    /// tests/corpus/certificate/README.md: exact KKT points of levels with ill-conditioned
    /// held rows, which the fit with each pair as two non-negative columns read at
    /// 2·10⁻⁸–1.3·10⁻⁷ (the tolerance is 10⁻⁸).
    #[test]
    fn ill_conditioned_held_pairs_are_certified() {
        let dir = crate::repo_root().join("tests/corpus/certificate");
        let mut files: Vec<_> = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "json"))
            .collect();
        files.sort();
        assert_eq!(files.len(), 3, "{files:?}");
        let tol = Tolerances::default();
        for f in &files {
            let (_, insts) = fulcrum_core::qpfile::read(f).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(insts.len(), 1, "{}", f.display());
            let inst = &insts[0];
            assert!(inst.qp.held_pairs > 0, "{}", f.display());
            let x = inst.extra["dense_cold"]["x"]
                .as_array()
                .expect("the dense answer")
                .iter()
                .map(|v| v.as_f64().expect("a number"))
                .collect::<Vec<_>>();
            let c = certify(&inst.qp, &DVector::from_vec(x), &tol);
            assert!(c.passes && c.stationarity < 1e-12, "{}: {c:?}", f.display());
        }
    }
}
