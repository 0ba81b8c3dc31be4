//! Our dense active-set solver (`fulcrum-dense-qp`) behind the [`Solver`] trait: linear rows
//! and bounds only (no cones), warm-started from the previous tick's working set, and
//! allocation-free after the first solve.
//!
//! The unknowns are scaled so that every column of the objective has unit norm
//! (`x = D y`, `D_j = 1/√P_jj`), which changes nothing of the argmin but makes the solver's
//! absolute tolerances (primal 1e-9) mean the same thing whatever the units of the joints:
//! in SI a prismatic column is 10³ times a revolute one.

use fulcrum_dense_qp::{DenseQp, Problem, QpError};
use nalgebra::DVector;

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
}

impl DenseSolver {
    /// A solver sized for problems shaped like `qp`.
    pub fn new(qp: &Qp, form: DenseForm) -> Self {
        let (n, m) = (qp.n(), qp.m());
        let r = qp.ls.as_ref().map_or(0, |(a, _)| a.nrows());
        DenseSolver {
            solver: DenseQp::new(n.max(1), m, r.max(n)),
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
            self.lb[i] = qp.lb[i] / d[i];
            self.ub[i] = qp.ub[i] / d[i];
        }
        let m = qp.m();
        scale_transpose(&mut self.g, qp.g.as_slice(), d, m, n);
        self.h.copy_from_slice(qp.h.as_slice());
        // The least-squares rows only when the solver factors them.
        if self.form == DenseForm::LeastSquares {
            if let Some((a, b)) = &qp.ls {
                scale_transpose(&mut self.a, a.as_slice(), d, a.nrows(), n);
                self.b.copy_from_slice(b.as_slice());
            }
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
        let n = self.n;
        // A level with fewer objective rows than joints (a higher priority level with a
        // 6-row task on an 8-joint chain) has a singular Hessian, which a primal Cholesky
        // cannot factor. Such levels are regularized with λI (λ = REGULARIZATION, relative
        // to the unit diagonal of the scaled Hessian): the task values A ṡ they hold for the
        // levels below stay optimal to O(λ), and the tie between equally good ṡ is broken
        // towards the smallest scaled step. A full-rank level is solved exactly, and is
        // regularized only if it proves numerically singular (its factorization or its
        // final KKT check fails).
        let rows = qp.ls.as_ref().map_or(n, |(a, _)| a.nrows());
        let mut regularized = rows < n;
        if regularized {
            self.add_regularization();
        }
        let mut result = self.solve_filled(qp, x);
        // Numerically singular shows either as a failed pivot or, when the Cholesky
        // factor survives with a tiny pivot, as a final KKT check that cannot be met
        // (an almost empty level under held rows: the differential harness's finding).
        if !regularized
            && matches!(
                result,
                Err(QpError::NotConvex { .. } | QpError::KktCheckFailed { .. })
            )
        {
            self.add_regularization();
            regularized = true;
            result = self.solve_filled(qp, x);
        }
        match result {
            Ok(info) => SolveInfo {
                status: SolveStatus::Solved,
                iterations: info.iterations,
                detail: match (info.warm, regularized) {
                    (true, false) => "Solved (warm)",
                    (false, false) => "Solved (cold)",
                    (true, true) => "Solved (warm, regularized)",
                    (false, true) => "Solved (cold, regularized)",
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
}

/// λ of the regularization of singular levels, relative to the scaled Hessian's unit
/// diagonal.
pub const REGULARIZATION: f64 = 1e-10;

impl DenseSolver {
    fn add_regularization(&mut self) {
        let n = self.n;
        for j in 0..n {
            self.p[j * n + j] += REGULARIZATION;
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
