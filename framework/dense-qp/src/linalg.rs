//! Small dense kernels used by the solver. Everything works on caller-provided
//! slices so that the solver's fixed workspace is the only storage.
//!
//! Layout conventions (n = number of unknowns, the "stride"):
//! - `l` is the lower-triangular factor with P = L Lᵀ, row-major with stride n,
//!   so row i of L (entries 0..=i) is contiguous — that is what forward
//!   substitution and the Cholesky recurrence read.
//! - Matrices that the active-set updates rotate (J and the active-set R) are
//!   stored column by column, again so that a Givens rotation touches two
//!   contiguous slices.

/// Runs `$body` for `$k` = 0, 1, …, n − 1, each `$k` below 16 a literal
/// (beyond that, a loop). Inlined where n is a constant (the solver's fixed
/// sizes), every pass then has constant inner loop bounds, so its inner
/// loops unroll and vectorise; LLVM does not unroll the outer loop of these
/// triangular nests by itself (measured: the scalar inner loops were the
/// largest line items of the solve). `$body` must not `break`/`continue`
/// the outer loop.
macro_rules! for_index {
    ($k:ident in 0..$n:expr => $body:block) => {{
        let n_ = $n;
        for_index!(@lit $k, n_, $body, 0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15);
        for $k in 16..n_ $body
    }};
    (@lit $k:ident, $n:ident, $body:block, $($v:literal)*) => {
        $( if $v < $n { let $k: usize = $v; $body } )*
    };
}

/// Dot product of two slices (over the shorter length).
///
/// Summation order, fixed so that every build gives the same bits: four
/// lane sums over chunks of four, a trailing pair folded into lanes 0 and 1,
/// then (l₀ + l₂) + (l₁ + l₃), then a last odd element. On x86-64 this runs
/// as two-wide SSE2 along the row (SSE2 is part of the x86-64 baseline, so
/// no feature detection and no FMA rounding differences between machines);
/// left to itself LLVM vectorises the feasibility scan across pairs of rows
/// instead, gathering each operand with a shuffle, which measured ~1.5×
/// slower. Elsewhere the scalar version computes the same sums in the same
/// order.
#[inline(always)]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    if n < 4 {
        let mut s = 0.0;
        for (x, y) in a.iter().zip(b) {
            s += x * y;
        }
        return s;
    }
    #[cfg(target_arch = "x86_64")]
    {
        dot_sse2(a, b)
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        dot_scalar(a, b)
    }
}

/// [`dot`] for n ≥ 4 in portable code; the order of [`dot_sse2`].
#[cfg_attr(target_arch = "x86_64", allow(dead_code))]
#[inline(always)]
fn dot_scalar(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len();
    let mut acc = [a[0] * b[0], a[1] * b[1], a[2] * b[2], a[3] * b[3]];
    let mut i = 4;
    while i + 4 <= n {
        for k in 0..4 {
            acc[k] += a[i + k] * b[i + k];
        }
        i += 4;
    }
    if i + 2 <= n {
        acc[0] += a[i] * b[i];
        acc[1] += a[i + 1] * b[i + 1];
        i += 2;
    }
    let mut s = (acc[0] + acc[2]) + (acc[1] + acc[3]);
    if i < n {
        s += a[i] * b[i];
    }
    s
}

/// [`dot`] for n ≥ 4 (equal lengths) with SSE2: lanes (0, 1) and (2, 3).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn dot_sse2(a: &[f64], b: &[f64]) -> f64 {
    use std::arch::x86_64::{
        __m128d, _mm_add_pd, _mm_cvtsd_f64, _mm_loadu_pd, _mm_mul_pd, _mm_unpackhi_pd,
    };
    let n = a.len();
    // Two f64 from a slice that the caller's indexing has shown to hold them.
    #[inline(always)]
    fn pair(s: &[f64]) -> __m128d {
        let s = &s[..2];
        // SAFETY: `s` has two elements; unaligned loads are allowed.
        unsafe { _mm_loadu_pd(s.as_ptr()) }
    }
    // SAFETY: these intrinsics only need SSE2, which every x86-64 target
    // has enabled; they touch no memory (the loads are in `pair`).
    let (v01, v23) = unsafe {
        let mut v01 = _mm_mul_pd(pair(a), pair(b));
        let mut v23 = _mm_mul_pd(pair(&a[2..]), pair(&b[2..]));
        let mut i = 4;
        while i + 4 <= n {
            v01 = _mm_add_pd(v01, _mm_mul_pd(pair(&a[i..]), pair(&b[i..])));
            v23 = _mm_add_pd(v23, _mm_mul_pd(pair(&a[i + 2..]), pair(&b[i + 2..])));
            i += 4;
        }
        if i + 2 <= n {
            v01 = _mm_add_pd(v01, _mm_mul_pd(pair(&a[i..]), pair(&b[i..])));
        }
        (v01, v23)
    };
    // Index of the odd last element, if any.
    let i = n - n % 2;
    // SAFETY: as above.
    let mut s = unsafe {
        let t = _mm_add_pd(v01, v23);
        _mm_cvtsd_f64(t) + _mm_cvtsd_f64(_mm_unpackhi_pd(t, t))
    };
    if i < n {
        s += a[i] * b[i];
    }
    s
}

/// The feasibility scan's kernel: `out[i] = gᵢ·x − h[i]` for the rows gᵢ of
/// `g` (n each), with each dot product summed exactly as [`dot`] sums it.
/// Returns whether any slack fails `s ≥ −tol·|hᵢ|` (NaN fails it), the
/// cheap sufficient test for "row holds" that lets the caller skip its
/// per-row pass.
///
/// On x86-64 with 4 ≤ n ≤ 16, x is loaded into registers once: written as
/// a loop of [`dot`] calls, LLVM reloads it for every row (it cannot see
/// that `out` does not alias x once everything is inlined), which makes the
/// scan load-bound.
#[inline(always)]
pub(crate) fn slacks(g: &[f64], h: &[f64], x: &[f64], tol: f64, out: &mut [f64]) -> bool {
    let n = x.len();
    let m = h.len();
    let (g, out) = (&g[..m * n], &mut out[..m]);
    #[cfg(target_arch = "x86_64")]
    if (4..=16).contains(&n) {
        return slacks_sse2(g, h, x, tol, out);
    }
    let mut doubtful = false;
    for ((gi, &hi), si) in g.chunks_exact(n).zip(h).zip(out.iter_mut()) {
        let s = dot(gi, x) - hi;
        *si = s;
        doubtful |= fails(s, hi, tol);
    }
    doubtful
}

/// The scan's test: slack `s` of a row with right-hand side `h` fails
/// `s ≥ −tol·|h|` (NaN fails it).
#[inline(always)]
fn fails(s: f64, h: f64, tol: f64) -> bool {
    s.is_nan() | (s < -tol * h.abs())
}

#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn slacks_sse2(g: &[f64], h: &[f64], x: &[f64], tol: f64, out: &mut [f64]) -> bool {
    use std::arch::x86_64::{
        __m128d, _mm_add_pd, _mm_and_pd, _mm_castsi128_pd, _mm_cmpnge_pd, _mm_cvtsd_f64,
        _mm_loadu_pd, _mm_movemask_pd, _mm_mul_pd, _mm_or_pd, _mm_set1_epi64x, _mm_set1_pd,
        _mm_set_pd, _mm_setzero_pd, _mm_storeu_pd, _mm_sub_pd, _mm_unpackhi_pd, _mm_unpacklo_pd,
    };
    let n = x.len();
    let pairs = n / 2;
    #[inline(always)]
    fn pair(s: &[f64]) -> __m128d {
        let s = &s[..2];
        // SAFETY: `s` has two elements; unaligned loads are allowed.
        unsafe { _mm_loadu_pd(s.as_ptr()) }
    }
    // Lanes (0,1) and (2,3) of `dot` for one row: pair k goes to (0,1) for
    // even k and (2,3) for odd k (chunks of four, then a trailing pair in
    // 0,1), and the two are added lane-wise: (l₀ + l₂, l₁ + l₃).
    #[inline(always)]
    fn lanes(gi: &[f64], xp: &[__m128d; 8], pairs: usize) -> __m128d {
        // SAFETY: SSE2 arithmetic only; the loads are in `pair`.
        unsafe {
            let mut v01 = _mm_mul_pd(pair(gi), xp[0]);
            let mut v23 = _mm_mul_pd(pair(&gi[2..]), xp[1]);
            for k in 2..pairs {
                let p = _mm_mul_pd(pair(&gi[2 * k..]), xp[k]);
                if k % 2 == 0 {
                    v01 = _mm_add_pd(v01, p);
                } else {
                    v23 = _mm_add_pd(v23, p);
                }
            }
            _mm_add_pd(v01, v23)
        }
    }
    // SAFETY (this and the blocks below): SSE2 is enabled on every x86-64
    // target; the intrinsics touch no memory (the loads are in `pair`).
    let mut xp = [unsafe { _mm_setzero_pd() }; 8];
    for (k, v) in xp.iter_mut().enumerate().take(pairs) {
        *v = pair(&x[2 * k..]);
    }
    let odd = n % 2 == 1;
    let x_last = x[n - 1];
    let (abs_mask, neg_tol, x_last2) = unsafe {
        (
            _mm_castsi128_pd(_mm_set1_epi64x(i64::MAX)),
            _mm_set1_pd(-tol),
            _mm_set1_pd(x_last),
        )
    };
    // Two rows at a time: their lane sums are finished together (one
    // unpack-and-add gives both l₀+l₂ + l₁+l₃, the same order as `dot`),
    // and the test s ≥ −tol·|h| is one compare for both (`cmpnge` is also
    // true for NaN). Row by row, the horizontal sum and the scalar test
    // were two thirds of the scan's instructions.
    let mut flags = unsafe { _mm_setzero_pd() };
    let mut rows = g.chunks_exact(2 * n);
    let mut hs = h.chunks_exact(2);
    let mut outs = out.chunks_exact_mut(2);
    for ((g2, h2), o2) in (&mut rows).zip(&mut hs).zip(&mut outs) {
        let (ga, gb) = g2.split_at(n);
        let (ta, tb) = (lanes(ga, &xp, pairs), lanes(gb, &xp, pairs));
        unsafe {
            let mut t = _mm_add_pd(_mm_unpacklo_pd(ta, tb), _mm_unpackhi_pd(ta, tb));
            if odd {
                let last = _mm_set_pd(gb[n - 1], ga[n - 1]);
                t = _mm_add_pd(t, _mm_mul_pd(last, x_last2));
            }
            let hv = pair(h2);
            let sv = _mm_sub_pd(t, hv);
            _mm_storeu_pd(o2.as_mut_ptr(), sv);
            let thr = _mm_mul_pd(neg_tol, _mm_and_pd(hv, abs_mask));
            flags = _mm_or_pd(flags, _mm_cmpnge_pd(sv, thr));
        }
    }
    // SAFETY: as above.
    let mut doubtful = unsafe { _mm_movemask_pd(flags) } != 0;
    if let (Some(&hi), Some(si)) = (hs.remainder().first(), outs.into_remainder().first_mut()) {
        let gi = rows.remainder();
        let t = lanes(gi, &xp, pairs);
        let t = unsafe { _mm_cvtsd_f64(t) + _mm_cvtsd_f64(_mm_unpackhi_pd(t, t)) };
        let dotv = if odd { t + gi[n - 1] * x_last } else { t };
        let s = dotv - hi;
        *si = s;
        doubtful |= fails(s, hi, tol);
    }
    doubtful
}

/// y += a·x
#[inline(always)]
pub(crate) fn axpy(a: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += a * xi;
    }
}

/// Plane rotation of two vectors: (x, y) ← (c·x + s·y, −s·x + c·y).
#[inline(always)]
pub(crate) fn rotate(x: &mut [f64], y: &mut [f64], c: f64, s: f64) {
    for (xi, yi) in x.iter_mut().zip(y.iter_mut()) {
        let t = c * *xi + s * *yi;
        *yi = c * *yi - s * *xi;
        *xi = t;
    }
}

/// Givens pair (c, s, h) with c·a + s·b = h, −s·a + c·b = 0, h = ‖(a, b)‖.
/// Callers only ask for it with b ≠ 0, so h > 0.
#[inline(always)]
pub(crate) fn givens(a: f64, b: f64) -> (f64, f64, f64) {
    // The operands are bounded (entries of J or R of a problem whose data is
    // finite), so the plain formula cannot overflow where hypot would only
    // cost time.
    let h = (a * a + b * b).sqrt();
    let inv = 1.0 / h;
    (a * inv, b * inv, h)
}

/// Why a factorisation failed.
#[derive(Debug, Clone, Copy)]
pub(crate) enum FactorError {
    /// Pivot `index` was `value`: not (numerically) positive definite / full rank.
    Pivot { index: usize, value: f64 },
    /// A NaN or infinity was met in the input at this flat index.
    NonFinite { index: usize },
}

/// Cholesky P = L Lᵀ of the n×n symmetric matrix `p` (row-major; only the
/// lower triangle is read). Writes L (row-major; the strictly upper part is
/// scratch, holding the columns of the successive Schur complements, and no
/// reader of L looks at it) and 1/L_ii, which the triangular solves multiply by instead of dividing.
///
/// Right-looking (outer-product) order: once pivot s_k is known, the
/// trailing triangle is updated with the *unscaled* column c times c/s_k, so
/// the next pivot waits for one division and two flops; the square root (for
/// L itself, L_ik = c_i/√s_k) runs off that chain, as does 1/√s = √s·(1/s).
/// The row-by-row (dot product) order would chain a whole reduction, and a
/// square root, per pivot; on these small matrices that serial chain, not
/// the n³/6 flops, is the cost.
#[inline(always)]
pub(crate) fn cholesky(
    p: &[f64],
    n: usize,
    l: &mut [f64],
    inv_diag: &mut [f64],
) -> Result<(), FactorError> {
    let l = &mut l[..n * n];
    let p = &p[..n * n];
    for i in 0..n {
        l[i * n..i * n + i + 1].copy_from_slice(&p[i * n..i * n + i + 1]);
    }
    // A pivot that has lost all but n·ε of its diagonal is numerically zero:
    // the matrix is semidefinite or indefinite to working precision.
    let rel = n as f64 * f64::EPSILON;
    for_index!(k in 0..n => {
        let s = l[k * n + k];
        if !s.is_finite() {
            // A NaN or infinity anywhere above propagates into this pivot;
            // locate one in the input for the error.
            let bad = p.iter().position(|v| !v.is_finite()).unwrap_or(k * n + k);
            return Err(FactorError::NonFinite { index: bad });
        }
        if s <= rel * p[k * n + k].abs() || s <= 0.0 {
            return Err(FactorError::Pivot { index: k, value: s });
        }
        let rs = 1.0 / s;
        let d = s.sqrt();
        let inv = d * rs;
        l[k * n + k] = d;
        inv_diag[k] = inv;
        // a_ij −= c_i·c_j/s for k < j ≤ i, then c_i → c_i/√s. Column k is
        // first gathered into row k's strictly upper part (scratch) so
        // that each row's update is one contiguous pass; the pass runs over
        // the whole trailing row (j > i too, into that row's own scratch,
        // which its own gather overwrites later), so that every row of a
        // step has the same length and it vectorises: more flops, far fewer
        // instructions than the triangle's ragged rows.
        for j in k + 1..n {
            l[k * n + j] = l[j * n + k];
        }
        let (top, bottom) = l.split_at_mut((k + 1) * n);
        let c = &top[k * n + k + 1..];
        for (row, &ci) in bottom.chunks_exact_mut(n).zip(c) {
            let cis = ci * rs;
            for (a, &cj) in row[k + 1..].iter_mut().zip(c) {
                *a -= cj * cis;
            }
            row[k] = ci * inv;
        }
    });
    Ok(())
}

/// Householder QR of the r×n matrix `a` (row-major), r ≥ n, applied to `b` too.
///
/// `work` receives A column-major (stride r): on return column j holds R's
/// column j in rows 0..=j and the Householder vector below (its leading 1
/// implicit); `tau[j]` is the reflector's scale, so the same reflectors can be
/// re-applied to a new right-hand side ([`apply_qt`]). `b` is overwritten with
/// Qᵀb. The factor is written as L = Rᵀ into `l` (row-major, like
/// [`cholesky`]), so the rest of the solver does not care which form was given:
/// P = AᵀA = RᵀR = L Lᵀ, without ever forming AᵀA (which would square the
/// condition number).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn householder_qr(
    a: &[f64],
    r: usize,
    n: usize,
    work: &mut [f64],
    tau: &mut [f64],
    b: &mut [f64],
    l: &mut [f64],
    inv_diag: &mut [f64],
) -> Result<(), FactorError> {
    for i in 0..r {
        for j in 0..n {
            work[j * r + i] = a[i * n + j];
        }
    }
    // Rank test against the largest column norm of A: a diagonal of R below
    // n·ε of it means A is rank deficient to working precision.
    let mut max_col = 0.0f64;
    for j in 0..n {
        let c = &work[j * r..(j + 1) * r];
        let nrm = dot(c, c).sqrt();
        if !nrm.is_finite() {
            let bad = (0..r).find(|&i| !c[i].is_finite()).unwrap_or(0);
            return Err(FactorError::NonFinite { index: bad * n + j });
        }
        max_col = max_col.max(nrm);
    }
    let rank_tol = n as f64 * f64::EPSILON * max_col;
    for j in 0..n {
        let (left, right) = work.split_at_mut((j + 1) * r);
        let col = &mut left[j * r..];
        let x0 = col[j];
        let tail = dot(&col[j + 1..], &col[j + 1..]);
        let norm = (x0 * x0 + tail).sqrt();
        if norm <= rank_tol {
            return Err(FactorError::Pivot {
                index: j,
                value: norm,
            });
        }
        // β = −sign(x0)·‖x‖ avoids cancellation in x0 − β.
        let beta = if x0 >= 0.0 { -norm } else { norm };
        let t = (beta - x0) / beta;
        let scale = 1.0 / (x0 - beta);
        for v in &mut col[j + 1..] {
            *v *= scale;
        }
        col[j] = beta;
        tau[j] = t;
        let v = &col[j + 1..];
        for k in 0..n - j - 1 {
            let ck = &mut right[k * r + j..(k + 1) * r];
            let s = t * (ck[0] + dot(v, &ck[1..]));
            ck[0] -= s;
            axpy(-s, v, &mut ck[1..]);
        }
        let s = t * (b[j] + dot(v, &b[j + 1..r]));
        b[j] -= s;
        axpy(-s, v, &mut b[j + 1..r]);
    }
    for j in 0..n {
        let row = &mut l[j * n..(j + 1) * n];
        row[..=j].copy_from_slice(&work[j * r..j * r + j + 1]);
        for v in &mut row[j + 1..] {
            *v = 0.0;
        }
        inv_diag[j] = 1.0 / row[j];
    }
    Ok(())
}

/// b ← Qᵀb with the reflectors stored by [`householder_qr`].
#[inline(always)]
pub(crate) fn apply_qt(work: &[f64], tau: &[f64], r: usize, n: usize, b: &mut [f64]) {
    for j in 0..n {
        let v = &work[j * r + j + 1..(j + 1) * r];
        let s = tau[j] * (b[j] + dot(v, &b[j + 1..r]));
        b[j] -= s;
        axpy(-s, v, &mut b[j + 1..r]);
    }
}

/// Solve L y = rhs in place (forward substitution, column-oriented: each
/// new yₖ is subtracted from the remaining right-hand side at once, so the
/// next unknown waits for one multiply-subtract rather than a dot product).
#[inline(always)]
pub(crate) fn solve_l(l: &[f64], inv_diag: &[f64], n: usize, y: &mut [f64]) {
    let l = &l[..n * n];
    let y = &mut y[..n];
    for k in 0..n {
        let yk = y[k] * inv_diag[k];
        y[k] = yk;
        for i in k + 1..n {
            y[i] -= l[i * n + k] * yk;
        }
    }
}

/// Solve Lᵀ x = rhs in place (backward substitution, column-oriented on the
/// rows of L so that every access is contiguous).
#[inline(always)]
pub(crate) fn solve_lt(l: &[f64], inv_diag: &[f64], n: usize, x: &mut [f64]) {
    for i in (0..n).rev() {
        let xi = x[i] * inv_diag[i];
        x[i] = xi;
        axpy(-xi, &l[i * n..i * n + i], &mut x[..i]);
    }
}

/// X = L⁻¹ (row-major, lower triangular, full n×n rows written).
///
/// Row k of L⁻¹ is column k of L⁻ᵀ, so the result is directly J = L⁻ᵀ stored
/// column by column, the starting point of the Goldfarb–Idnani recursion.
#[inline(always)]
pub(crate) fn invert_l(l: &[f64], inv_diag: &[f64], n: usize, x: &mut [f64]) {
    for i in 0..n {
        let (done, rest) = x.split_at_mut(i * n);
        let row = &mut rest[..n];
        for v in row.iter_mut() {
            *v = 0.0;
        }
        for k in 0..i {
            let a = l[i * n + k];
            axpy(-a, &done[k * n..k * n + k + 1], &mut row[..=k]);
        }
        let d = inv_diag[i];
        for v in &mut row[..i] {
            *v *= d;
        }
        row[i] = d;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_and_solves_match_a_known_system() {
        // P = [[4,2,0],[2,5,1],[0,1,3]]
        let p = [4.0, 2.0, 0.0, 2.0, 5.0, 1.0, 0.0, 1.0, 3.0];
        let n = 3;
        let mut l = [0.0; 9];
        let mut inv = [0.0; 3];
        cholesky(&p, n, &mut l, &mut inv).unwrap();
        // L Lᵀ == P (the strictly upper part of `l` is scratch)
        for i in 0..n {
            for j in 0..n {
                let s: f64 = (0..=i.min(j)).map(|k| l[i * n + k] * l[j * n + k]).sum();
                assert!((s - p[i * n + j]).abs() < 1e-14);
            }
        }
        let mut y = [1.0, 2.0, 3.0];
        solve_l(&l, &inv, n, &mut y);
        solve_lt(&l, &inv, n, &mut y);
        for i in 0..n {
            let s: f64 = (0..n).map(|k| p[i * n + k] * y[k]).sum();
            assert!((s - [1.0, 2.0, 3.0][i]).abs() < 1e-14);
        }
        let mut x = [0.0; 9];
        invert_l(&l, &inv, n, &mut x);
        for i in 0..n {
            for j in 0..n {
                let s: f64 = (j..=i).map(|k| x[i * n + k] * l[k * n + j]).sum();
                assert!((s - if i == j { 1.0 } else { 0.0 }).abs() < 1e-14);
            }
        }
    }

    #[test]
    fn qr_factor_reproduces_normal_matrix_and_qtb() {
        let a = [1.0, 2.0, 3.0, 4.0, 5.0, 7.0, 1.0, -1.0]; // 4×2
        let b = [1.0, 0.0, 2.0, -1.0];
        let (r, n) = (4, 2);
        let mut work = [0.0; 8];
        let mut tau = [0.0; 2];
        let mut qtb = b;
        let mut l = [0.0; 4];
        let mut inv = [0.0; 2];
        householder_qr(&a, r, n, &mut work, &mut tau, &mut qtb, &mut l, &mut inv).unwrap();
        for i in 0..n {
            for j in 0..n {
                let ata: f64 = (0..r).map(|k| a[k * n + i] * a[k * n + j]).sum();
                let llt: f64 = (0..n).map(|k| l[i * n + k] * l[j * n + k]).sum();
                assert!((ata - llt).abs() < 1e-12);
            }
        }
        // ‖Qᵀb‖ = ‖b‖ and re-applying the reflectors gives the same Qᵀb.
        let nb: f64 = b.iter().map(|v| v * v).sum();
        let nq: f64 = qtb.iter().map(|v| v * v).sum();
        assert!((nb - nq).abs() < 1e-12);
        let mut again = b;
        apply_qt(&work, &tau, r, n, &mut again);
        for k in 0..r {
            assert!((again[k] - qtb[k]).abs() < 1e-14);
        }
    }

    #[test]
    fn dot_order_is_the_same_on_every_path() {
        // Awkward magnitudes so that any change of summation order shows.
        let a: Vec<f64> = (0..23)
            .map(|i| ((i * 7919) as f64).sin() * 10f64.powi(i % 7 - 3))
            .collect();
        let b: Vec<f64> = (0..23)
            .map(|i| ((i * 104729) as f64).cos() * 10f64.powi(3 - i % 5))
            .collect();
        for n in 4..=a.len() {
            assert_eq!(
                dot(&a[..n], &b[..n]).to_bits(),
                dot_scalar(&a[..n], &b[..n]).to_bits(),
                "n = {n}"
            );
        }
        let exact: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
        assert!(
            (dot(&a, &b) - exact).abs()
                <= 1e-12 * a.iter().zip(&b).map(|(x, y)| (x * y).abs()).sum::<f64>()
        );
    }

    #[test]
    fn slack_kernel_matches_dot_bit_for_bit() {
        let m = 7;
        for n in 1..=18 {
            let g: Vec<f64> = (0..m * n)
                .map(|i| ((i * 31) as f64).sin() * 10f64.powi(i as i32 % 9 - 4))
                .collect();
            let h: Vec<f64> = (0..m).map(|i| (i as f64).cos()).collect();
            let x: Vec<f64> = (0..n)
                .map(|i| ((i * 17) as f64).cos() * 10f64.powi(2 - i as i32 % 5))
                .collect();
            let mut out = vec![0.0; m];
            let doubtful = slacks(&g, &h, &x, 1e-9, &mut out);
            let mut expect_doubtful = false;
            for i in 0..m {
                let s = dot(&g[i * n..(i + 1) * n], &x) - h[i];
                assert_eq!(out[i].to_bits(), s.to_bits(), "n = {n}, row {i}");
                expect_doubtful |= s < -1e-9 * h[i].abs();
            }
            assert_eq!(doubtful, expect_doubtful, "n = {n}");
        }
        let mut out = [0.0];
        assert!(slacks(
            &[1.0, f64::NAN, 0.0, 0.0],
            &[0.0],
            &[1.0, 1.0, 1.0, 1.0],
            1e-9,
            &mut out
        ));
    }

    #[test]
    fn semidefinite_matrix_is_rejected() {
        let p = [1.0, 1.0, 1.0, 1.0];
        let mut l = [0.0; 4];
        let mut inv = [0.0; 2];
        assert!(matches!(
            cholesky(&p, 2, &mut l, &mut inv),
            Err(FactorError::Pivot { index: 1, .. })
        ));
    }
}
