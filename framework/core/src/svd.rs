//! Singular value decomposition by one-sided Jacobi (Hestenes) rotations, for the small
//! dense matrices of the engine's explanations and of the tests' references.
//!
//! Why not nalgebra's: its `svd(true, true)` (0.35) returns wrong singular values on some
//! small rank-deficient matrices (nalgebra issue #1172: U and V orthonormal, U Σ Vᵀ off A
//! by 10⁻² — measured here on a 3 × 4 objective of the random hierarchies, seed 14608,
//! whose reference then found no point). One-sided Jacobi is accurate to ε relative to
//! each σ, is short, and is what the polish of singular levels already used
//! ([`jacobi`], on slices, allocation-free); [`Svd`] wraps it for nalgebra matrices.

use nalgebra::{DMatrix, DVector};

use crate::held::dot;

/// Sweeps before the rotations stop (Jacobi converges quadratically: 6–10 on these
/// sizes).
const SWEEPS: usize = 30;

/// One-sided Jacobi SVD in place: rotates the columns of `a` (`k` columns of length `r`)
/// until they are orthogonal, `a ← A V`, accumulating `v` (`k × k`, by columns). Column c
/// of the result is σ_c u_c; accurate to ε relative to each σ, which is what a rank
/// decision at 10⁻¹⁰ needs. False if [`SWEEPS`] sweeps did not settle the columns (not
/// seen since the orthogonality test is at r·ε; the caller must not use the result as a
/// decomposition then).
#[must_use]
pub(crate) fn jacobi(a: &mut [f64], v: &mut [f64], r: usize, k: usize) -> bool {
    jacobi_sweeps(a, v, r, k, SWEEPS)
}

/// [`jacobi`] with at most `sweeps` sweeps.
fn jacobi_sweeps(a: &mut [f64], v: &mut [f64], r: usize, k: usize, sweeps: usize) -> bool {
    v.fill(0.0);
    for c in 0..k {
        v[c * k + c] = 1.0;
    }
    // A column of rounding size (a zero singular value) is left alone: against it the
    // orthogonality test never settles, and rotating it changes nothing that matters.
    let frob2: f64 = a[..r * k].iter().map(|v| v * v).sum();
    let negligible = (f64::EPSILON * f64::EPSILON) * frob2;
    // Columns count as orthogonal when their cosine is below the rounding of their inner
    // product, r·ε: at ε itself a pair can stay above it for ever, each rotation turning
    // it by a rounding-size angle (a 4 × 4 reference of the random hierarchies, its
    // cosine 2.4·10⁻¹⁶ every sweep, so that the rotations never settled).
    let orthogonal = r as f64 * f64::EPSILON;
    for _sweep in 0..sweeps {
        let mut rotated = false;
        for p in 0..k {
            for q in p + 1..k {
                let (alpha, beta, gamma) = {
                    let (cp, cq) = (&a[p * r..(p + 1) * r], &a[q * r..(q + 1) * r]);
                    (dot(cp, cp), dot(cq, cq), dot(cp, cq))
                };
                if gamma == 0.0
                    || alpha <= negligible
                    || beta <= negligible
                    || gamma.abs() <= orthogonal * (alpha * beta).sqrt()
                {
                    continue;
                }
                rotated = true;
                let zeta = (beta - alpha) / (2.0 * gamma);
                let t = zeta.signum() / (zeta.abs() + (1.0 + zeta * zeta).sqrt());
                let c = 1.0 / (1.0 + t * t).sqrt();
                let s = c * t;
                rotate_columns(a, r, p, q, c, s);
                rotate_columns(v, k, p, q, c, s);
            }
        }
        if !rotated {
            return true;
        }
    }
    false
}

/// Columns p, q of `a` (length `r`) ← (c·a_p − s·a_q, s·a_p + c·a_q).
fn rotate_columns(a: &mut [f64], r: usize, p: usize, q: usize, c: f64, s: f64) {
    for i in 0..r {
        let (x, y) = (a[p * r + i], a[q * r + i]);
        a[p * r + i] = c * x - s * y;
        a[q * r + i] = s * x + c * y;
    }
}

/// The thin SVD `A = U Σ Vᵀ` of an m × n matrix, k = min(m, n): `u` m × k,
/// `singular_values` k, largest first, `v_t` k × n; the vectors of the σ above ε‖A‖_F are
/// orthonormal (a column of rounding size is left unrotated by [`jacobi`]), those of a
/// zero σ are zero on the side the rotations did not accumulate (U's column when m ≥ n,
/// Vᵀ's row otherwise).
#[derive(Clone, Debug)]
pub struct Svd {
    pub u: DMatrix<f64>,
    pub singular_values: DVector<f64>,
    pub v_t: DMatrix<f64>,
    /// Whether the rotations settled (see [`jacobi`]); a decomposition that did not is
    /// U Σ Vᵀ of a matrix near `a`, its vectors orthonormal, but not to ε.
    pub converged: bool,
}

impl Svd {
    /// The decomposition of `a`.
    pub fn new(a: &DMatrix<f64>) -> Self {
        if a.nrows() < a.ncols() {
            // Aᵀ = U' Σ V'ᵀ, so A = V' Σ U'ᵀ.
            let t = Svd::new(&a.transpose());
            return Svd {
                u: t.v_t.transpose(),
                singular_values: t.singular_values,
                v_t: t.u.transpose(),
                converged: t.converged,
            };
        }
        let (r, k) = (a.nrows(), a.ncols());
        let mut work = a.as_slice().to_vec();
        let mut v = vec![0.0; k * k];
        let converged = jacobi(&mut work, &mut v, r, k);
        let sigma: Vec<f64> = (0..k)
            .map(|c| dot(&work[c * r..(c + 1) * r], &work[c * r..(c + 1) * r]).sqrt())
            .collect();
        let mut order: Vec<usize> = (0..k).collect();
        order.sort_by(|&x, &y| sigma[y].total_cmp(&sigma[x]));
        let u = DMatrix::from_fn(r, k, |i, c| {
            let s = sigma[order[c]];
            if s > 0.0 {
                work[order[c] * r + i] / s
            } else {
                0.0
            }
        });
        Svd {
            u,
            singular_values: DVector::from_iterator(k, order.iter().map(|&c| sigma[c])),
            v_t: DMatrix::from_fn(k, k, |c, j| v[order[c] * k + j]),
            converged,
        }
    }

    /// The least-norm least-squares solution of `A x = b`: `V Σ⁺ Uᵀ b`, singular values
    /// at or below `cut` taken as zero.
    pub fn solve(&self, b: &DVector<f64>, cut: f64) -> DVector<f64> {
        let mut x = DVector::zeros(self.v_t.ncols());
        for (c, &s) in self.singular_values.iter().enumerate() {
            if s > cut {
                let coef = self.u.column(c).dot(b) / s;
                x.axpy(coef, &self.v_t.row(c).transpose(), 1.0);
            }
        }
        x
    }

    /// The number of singular values above `cut`.
    pub fn rank(&self, cut: f64) -> usize {
        self.singular_values.iter().filter(|&&s| s > cut).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(a: &DMatrix<f64>) {
        let s = Svd::new(a);
        assert!(s.converged, "{a}");
        let recon = &s.u * DMatrix::from_diagonal(&s.singular_values) * &s.v_t;
        let scale = a.norm().max(1.0);
        assert!((&recon - a).amax() <= 1e-14 * scale, "U Σ Vᵀ off A: {a}");
        // The vectors of the non-zero σ are orthonormal.
        let k = s.rank(1e-12 * s.singular_values.max());
        let (u, v_t) = (s.u.columns(0, k), s.v_t.rows(0, k));
        let eye = DMatrix::<f64>::identity(k, k);
        assert!((u.transpose() * u - &eye).amax() <= 1e-14);
        assert!((v_t * v_t.transpose() - &eye).amax() <= 1e-14);
        assert!(s
            .singular_values
            .as_slice()
            .windows(2)
            .all(|w| w[0] >= w[1]));
        // Σσ² = ‖A‖²_F, the identity nalgebra's failure breaks.
        let sum2: f64 = s.singular_values.iter().map(|v| v * v).sum();
        assert!((sum2 - a.norm_squared()).abs() <= 1e-13 * a.norm_squared().max(1.0));
    }

    #[test]
    fn matrices_nalgebra_decomposes_wrongly_are_decomposed() {
        // The random hierarchies' seed 14608, level 0: rank 2 (row 3 = −row 1 / 2).
        #[rustfmt::skip]
        let a = DMatrix::from_row_slice(3, 4, &[
            -1.25, 0.625, -0.75, -1.25,
            0.625, -1.875, -0.75, -1.125,
            0.625, -0.3125, 0.375, 0.625,
        ]);
        let nalgebra = a.clone().svd(true, true);
        let recon = nalgebra.u.unwrap()
            * DMatrix::from_diagonal(&nalgebra.singular_values)
            * nalgebra.v_t.unwrap();
        // The defect this module exists for (if nalgebra mends it, this says so).
        assert!((&recon - &a).amax() > 1e-3, "nalgebra's SVD is right now");
        check(&a);
        check(&a.transpose());
        // nalgebra #1172's closed-form case: all ones, 3 × 5, σ₁ = √15.
        let ones = DMatrix::from_element(3, 5, 1.0);
        check(&ones);
        assert!((Svd::new(&ones).singular_values[0] - 15f64.sqrt()).abs() <= 1e-14);
        check(&DMatrix::from_row_slice(
            3,
            3,
            &[1.0, 2.0, 2.0, 2.0, -1.0, -1.0, 2.0, 1.0, -1.0],
        ));
        check(&DMatrix::zeros(2, 3));
    }

    #[test]
    fn the_least_norm_solution_is_returned() {
        // x₁ + x₂ = 2 twice (rank 1): least norm (1, 1).
        let a = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]);
        let b = DVector::from_vec(vec![2.0, 2.0]);
        let s = Svd::new(&a);
        assert_eq!(s.rank(1e-12), 1);
        let x = s.solve(&b, 1e-12);
        assert!((x - DVector::from_vec(vec![1.0, 1.0])).amax() <= 1e-15);
    }

    /// The signal: one sweep does not settle a generic 4 × 4 matrix, thirty do.
    #[test]
    fn a_decomposition_that_did_not_settle_says_so() {
        let a: Vec<f64> = (0..16).map(|i| ((i * 7 + 3) % 11) as f64 - 5.0).collect();
        let (mut w, mut v) = (a.clone(), vec![0.0; 16]);
        assert!(!jacobi_sweeps(&mut w, &mut v, 4, 4, 1));
        let (mut w, mut v) = (a, vec![0.0; 16]);
        assert!(jacobi(&mut w, &mut v, 4, 4));
    }

    /// A rank-3 reference of the random hierarchies whose pair (1, 3) kept a cosine of
    /// 2.4·10⁻¹⁶ for all 30 sweeps against an orthogonality test at ε: it settles now.
    #[test]
    fn a_pair_orthogonal_to_rounding_settles() {
        #[rustfmt::skip]
        let a = DMatrix::from_row_slice(4, 4, &[
            -1.5, 0.875, -0.5, 1.25,
            0.0, 1.0, 0.0, 0.0,
            0.0, 0.0, 0.0, 1.0,
            0.0, 0.0, 0.0, 0.0,
        ]);
        check(&a);
        check(&a.transpose());
    }
}
