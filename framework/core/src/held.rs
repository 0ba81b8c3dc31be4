//! The optimum of the higher priority levels as an affine set of the unknowns: the held
//! rows `E y = f` (one per objective row above, many of them dependent) turned into
//! `y = y_p + Z z` with `Z` an orthonormal basis of what the levels above leave free.
//!
//! A lower level then solves its QP in `z` (n − rank unknowns) with the held rows gone:
//! holding them is exact (their centres, not a band), it costs one rank-revealing
//! factorization of the held rows instead of two inequality rows per held row that the
//! active-set method would have to work its way onto, and a level the levels above pin
//! completely (rank n) has nothing left to solve.
//!
//! The factorization is modified Gram–Schmidt with re-orthogonalization ("twice is
//! enough") and pivoting on the relative residual: each step takes the held row least
//! explained by the directions already chosen, and stops when every row left is within
//! [`DEPENDENT`] of their span (relative to its own norm). A dependent row's centre is the
//! combination of the others' by construction (`f = E y*` for the one `y*` that the level
//! above answered), so dropping it changes the set by at most its residual.

/// A held row counts as dependent on the directions chosen when what is left of it is
/// below this fraction of its norm.
pub const DEPENDENT: f64 = 1e-9;

/// Whether the bounds `lo ≤ y ≤ hi` fix their unknown (a rate the joint's limits or the
/// scene fix): such a joint is held with the held rows, and put exactly on its bound.
pub fn fixed_by_bounds(lo: f64, hi: f64) -> bool {
    lo == hi && lo.is_finite()
}

/// The affine set `{y : E y = f}` as `y_p + Z z`; buffers sized once.
#[derive(Clone, Debug)]
pub struct HeldSpace {
    n: usize,
    /// The held rows being reduced (row-major, `rows × n`), then their residuals.
    work: Vec<f64>,
    /// Per held row: its right-hand side, reduced along with the row.
    rhs: Vec<f64>,
    /// Per held row: its norm, and whether it is taken or dependent.
    norm: Vec<f64>,
    done: Vec<bool>,
    /// Orthonormal rows spanning the held rows (`rank × n`, row-major).
    basis: Vec<f64>,
    /// The free directions: `n − rank` orthonormal columns, column `c` at `z[c·n..]`.
    z: Vec<f64>,
    /// The least-norm point of the set.
    y_p: Vec<f64>,
    rank: usize,
    /// Per unit vector e_j, its squared norm outside the directions found so far.
    left: Vec<f64>,
}

impl HeldSpace {
    /// Sized for `n` unknowns and up to `rows` held rows.
    pub fn new(n: usize, rows: usize) -> Self {
        HeldSpace {
            n,
            work: vec![0.0; rows * n],
            rhs: vec![0.0; rows],
            norm: vec![0.0; rows],
            done: vec![false; rows],
            basis: vec![0.0; n * n],
            z: vec![0.0; n * n],
            y_p: vec![0.0; n],
            rank: 0,
            left: vec![0.0; n],
        }
    }

    /// Works on the first `n` unknowns from now on (at most the `n` it was made for).
    pub fn set_dimension(&mut self, n: usize) {
        assert!(
            n <= self.y_p.len(),
            "HeldSpace made for {} unknowns",
            self.y_p.len()
        );
        self.n = n;
    }

    /// Whether held row `i` of the last [`HeldSpace::factor`] gave a direction of the
    /// basis (false: it depended on the rows taken, or was zero), so that the point meets
    /// it by construction, to the factorization's rounding.
    pub fn taken(&self, i: usize) -> bool {
        self.done[i] && self.norm[i] > 0.0
    }

    /// Rank of the held rows (the number of directions they fix).
    pub fn rank(&self) -> usize {
        self.rank
    }

    /// Number of free directions, `n − rank`.
    pub fn free(&self) -> usize {
        self.n - self.rank
    }

    /// Free direction `c` (n entries, unit norm, orthogonal to the held rows).
    pub fn direction(&self, c: usize) -> &[f64] {
        &self.z[c * self.n..(c + 1) * self.n]
    }

    /// The least-norm point of the set.
    pub fn point(&self) -> &[f64] {
        &self.y_p[..self.n]
    }

    /// Factors the held rows: `rows` row-major (`k × n`), `rhs` their k right-hand sides.
    pub fn factor(&mut self, rows: &[f64], rhs: &[f64]) {
        let (n, k) = (self.n, rhs.len());
        self.work[..k * n].copy_from_slice(&rows[..k * n]);
        self.rhs[..k].copy_from_slice(rhs);
        for i in 0..k {
            self.norm[i] = norm(&self.work[i * n..(i + 1) * n]);
            self.done[i] = self.norm[i] == 0.0;
        }
        self.rank = 0;
        self.y_p.fill(0.0);
        while self.rank < n {
            let Some(i) = self.pivot(k) else { break };
            self.take(i, k);
        }
        self.complete();
    }

    /// The held row least explained by the basis so far, if any is not dependent.
    fn pivot(&self, k: usize) -> Option<usize> {
        let n = self.n;
        let mut best = None;
        let mut best_ratio = DEPENDENT;
        for i in (0..k).filter(|&i| !self.done[i]) {
            let ratio = norm(&self.work[i * n..(i + 1) * n]) / self.norm[i];
            if ratio > best_ratio {
                best_ratio = ratio;
                best = Some(i);
            }
        }
        best
    }

    /// Row `i` becomes the next basis direction: re-orthogonalized against the basis,
    /// normalized, and projected out of every row not yet taken.
    fn take(&mut self, i: usize, k: usize) {
        let n = self.n;
        let r = self.rank;
        let HeldSpace {
            work,
            rhs,
            done,
            basis,
            y_p,
            ..
        } = self;
        let (known, rest) = basis.split_at_mut(r * n);
        let row = &mut work[i * n..(i + 1) * n];
        // The residual already has the basis projected out once (as the basis grew);
        // a second pass removes what rounding left.
        for q in known.chunks_exact(n) {
            let c = dot(q, row);
            axpy(-c, q, row);
            rhs[i] -= c * dot(q, y_p);
        }
        let len = norm(row);
        let value = rhs[i] / len;
        let q = &mut rest[..n];
        for (qj, wj) in q.iter_mut().zip(row.iter()) {
            *qj = wj / len;
        }
        // Direction q with q·y = value on the set: y_p gains that component.
        axpy(value, q, y_p);
        done[i] = true;
        for j in (0..k).filter(|&j| !done[j]) {
            let w = &mut work[j * n..(j + 1) * n];
            let c = dot(q, w);
            axpy(-c, q, w);
            rhs[j] -= c * value;
        }
        self.rank += 1;
    }

    /// The free directions: unit vectors with the basis (and the directions already
    /// found) projected out twice, the most independent first. What is left of unit
    /// vector e_j after projecting out orthonormal directions is 1 − Σ q[j]² of its
    /// squared norm, so the choice costs O(n) per direction, not a projection per
    /// candidate.
    fn complete(&mut self) {
        let n = self.n;
        let HeldSpace {
            basis,
            z,
            left,
            rank,
            ..
        } = self;
        if *rank == 0 {
            // Nothing held: the free directions are the unit vectors.
            z[..n * n].fill(0.0);
            for j in 0..n {
                z[j * n + j] = 1.0;
            }
            return;
        }
        let (rank, basis) = (*rank, &basis[..*rank * n]);
        let left = &mut left[..n];
        for (j, r) in left.iter_mut().enumerate() {
            *r = 1.0 - basis.chunks_exact(n).map(|q| q[j] * q[j]).sum::<f64>();
        }
        for c in 0..n - rank {
            let mut best = (f64::NEG_INFINITY, 0);
            for (j, &r) in left.iter().enumerate() {
                if r > best.0 {
                    best = (r, j);
                }
            }
            let (found, rest) = z.split_at_mut(c * n);
            let v = &mut rest[..n];
            v.fill(0.0);
            v[best.1] = 1.0;
            for _ in 0..2 {
                for q in basis.chunks_exact(n).chain(found.chunks_exact(n)) {
                    axpy(-dot(q, v), q, v);
                }
            }
            let len = norm(v);
            v.iter_mut().for_each(|x| *x /= len);
            for (r, vj) in left.iter_mut().zip(v.iter()) {
                *r -= vj * vj;
            }
        }
    }
}

/// `a·b`, summed in order (the dense adapter's reductions use it too).
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

fn axpy(a: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += a * xi;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rows (1, 1, 0), (2, 2, 0) (dependent), (0, 1, 1) with right-hand sides from
    /// y* = (1, 2, 3): rank 2, one free direction orthogonal to both, and every point of
    /// the set meets every row.
    #[test]
    fn dependent_rows_are_dropped_and_the_set_is_exact() {
        let rows = [1.0, 1.0, 0.0, 2.0, 2.0, 0.0, 0.0, 1.0, 1.0];
        let y_star = [1.0, 2.0, 3.0];
        let rhs: Vec<f64> = rows.chunks(3).map(|r| dot(r, &y_star)).collect();
        let mut s = HeldSpace::new(3, 3);
        s.factor(&rows, &rhs);
        assert_eq!(s.rank(), 2);
        assert_eq!(s.free(), 1);
        let z = s.direction(0).to_vec();
        assert!((norm(&z) - 1.0).abs() < 1e-15);
        for (r, f) in rows.chunks(3).zip(&rhs) {
            assert!(dot(r, &z).abs() < 1e-15, "free direction not free: {z:?}");
            for t in [-3.0, 0.0, 2.5] {
                let y: Vec<f64> = s.point().iter().zip(&z).map(|(p, d)| p + t * d).collect();
                assert!((dot(r, &y) - f).abs() < 1e-14, "row {r:?} at t = {t}");
            }
        }
        // The least-norm point is orthogonal to the free direction.
        assert!(dot(s.point(), &z).abs() < 1e-15);
        // Of the two parallel rows one gave the direction, the other depended on it.
        let taken: Vec<bool> = (0..3).map(|i| s.taken(i)).collect();
        assert_eq!(taken.iter().filter(|t| **t).count(), 2, "{taken:?}");
        assert!(taken[2] && taken[0] != taken[1], "{taken:?}");
    }

    /// A zero row is not taken: it fixes no direction (and its right-hand side is for the
    /// caller to judge).
    #[test]
    fn a_zero_row_is_not_taken() {
        let mut s = HeldSpace::new(2, 2);
        s.factor(&[0.0, 0.0, 1.0, 0.0], &[1.0, 2.0]);
        assert_eq!((s.taken(0), s.taken(1), s.rank()), (false, true, 1));
    }

    #[test]
    fn full_rank_rows_leave_nothing_free_and_recover_the_point() {
        let rows = [2.0, 0.0, 1.0, 1.0, 3.0, 0.0, 0.0, 1.0, 4.0, 1.0, 1.0, 1.0];
        let y_star = [0.5, -1.0, 2.0];
        let rhs: Vec<f64> = rows.chunks(3).map(|r| dot(r, &y_star)).collect();
        let mut s = HeldSpace::new(3, 4);
        s.factor(&rows, &rhs);
        assert_eq!((s.rank(), s.free()), (3, 0));
        for (p, want) in s.point().iter().zip(y_star) {
            assert!((p - want).abs() < 1e-14, "{:?}", s.point());
        }
    }

    #[test]
    fn no_rows_leave_every_direction_free() {
        let mut s = HeldSpace::new(2, 0);
        s.factor(&[], &[]);
        assert_eq!((s.rank(), s.free()), (0, 2));
        assert_eq!(s.point(), &[0.0, 0.0]);
        let (a, b) = (s.direction(0).to_vec(), s.direction(1).to_vec());
        assert!(dot(&a, &b).abs() < 1e-15);
    }
}
