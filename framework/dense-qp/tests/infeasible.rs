//! Infeasible problems are reported as `Err(Infeasible)` with their data,
//! never answered with a point; problems that are feasible by a hair are
//! solved; and a solver that has reported infeasibility goes on working.
mod common;

use common::{kkt_residual, OwnedQp};
use fulcrum_dense_qp::{Constraint, DenseQp, QpError};

fn eye(n: usize) -> Vec<f64> {
    let mut p = vec![0.0; n * n];
    for i in 0..n {
        p[i * n + i] = 1.0;
    }
    p
}

fn qp2(g: Vec<f64>, h: Vec<f64>, lb: Vec<f64>, ub: Vec<f64>) -> OwnedQp {
    OwnedQp {
        n: 2,
        m: h.len(),
        p: eye(2),
        q: vec![-1.0, 0.5],
        g,
        h,
        lb,
        ub,
    }
}

fn expect_infeasible(qp: &OwnedQp, s: &mut DenseQp) -> (Constraint, f64) {
    let mut x = vec![f64::NAN; qp.n];
    match s.solve(&qp.problem(), &mut x) {
        Err(QpError::Infeasible {
            constraint,
            violation,
            certificate_residual,
            distance_bound,
        }) => {
            assert!(violation > 0.0, "violation {violation}");
            // Either an exact-to-rounding certificate, or one proving that
            // feasible points (if any) are astronomically far away.
            assert!(
                certificate_residual <= 1e-12 || distance_bound > 1e9,
                "certificate {certificate_residual}, distance {distance_bound}"
            );
            // Nothing was written into x.
            assert!(x.iter().all(|v| v.is_nan()));
            (constraint, violation)
        }
        other => panic!("expected Infeasible, got {other:?} with x = {x:?}"),
    }
}

#[test]
fn contradictory_rows() {
    let mut s = DenseQp::new(2, 3, 0);
    // x₀ + x₁ ≥ 1 and −x₀ − x₁ ≥ 0.
    expect_infeasible(
        &qp2(vec![1.0, 1.0, -1.0, -1.0], vec![1.0, 0.0], vec![], vec![]),
        &mut s,
    );
    // Three rows, any two compatible: x₀ ≥ 1, x₁ ≥ 1, x₀ + x₁ ≤ 1.5.
    let qp = qp2(
        vec![1.0, 0.0, 0.0, 1.0, -1.0, -1.0],
        vec![1.0, 1.0, -1.5],
        vec![],
        vec![],
    );
    expect_infeasible(&qp, &mut s);
    // 0ᵀx ≥ 1.
    let (c, _) = expect_infeasible(&qp2(vec![0.0, 0.0], vec![1.0], vec![], vec![]), &mut s);
    assert_eq!(c, Constraint::Row(0));
    // Infeasible by 1e-6: far above the tolerance, so still infeasible.
    let qp = qp2(
        vec![1.0, 0.0, -1.0, 0.0],
        vec![1.0, -(1.0 - 1e-6)],
        vec![],
        vec![],
    );
    let (_, v) = expect_infeasible(&qp, &mut s);
    assert!((v - 1e-6).abs() < 1e-12, "violation {v}");
}

#[test]
fn contradictory_bounds_and_rows_against_bounds() {
    let mut s = DenseQp::new(2, 3, 0);
    // lb > ub: caught before any work, naming the bound.
    let qp = qp2(vec![], vec![], vec![0.0, 2.0], vec![1.0, 1.0]);
    let (c, v) = expect_infeasible(&qp, &mut s);
    assert_eq!(c, Constraint::Upper(1));
    assert_eq!(v, 1.0);
    // lb = +∞.
    let qp = qp2(
        vec![],
        vec![],
        vec![f64::INFINITY, 0.0],
        vec![f64::INFINITY, 1.0],
    );
    assert_eq!(expect_infeasible(&qp, &mut s).0, Constraint::Lower(0));
    // A row against the bounds: x₀ + x₁ ≥ 3 with x ≤ (1, 1).
    let qp = qp2(vec![1.0, 1.0], vec![3.0], vec![], vec![1.0, 1.0]);
    expect_infeasible(&qp, &mut s);
    // The same with the bounds as rows.
    let qp = qp2(
        vec![1.0, 1.0, -1.0, 0.0, 0.0, -1.0],
        vec![3.0, -1.0, -1.0],
        vec![],
        vec![],
    );
    expect_infeasible(&qp, &mut s);
}

/// After a feasible solve whose working set is then reused, an infeasible
/// problem of the same shape is still detected (cold restart confirms it),
/// and the next feasible one is solved correctly.
#[test]
fn infeasibility_from_a_warm_start_and_recovery() {
    let mut s = DenseQp::new(2, 2, 0);
    let mut x = [0.0; 2];
    let feasible = qp2(vec![1.0, 1.0, -1.0, -1.0], vec![1.0, -3.0], vec![], vec![]);
    // Pull towards (−1, −1) so that row 0 is active.
    let mut f2 = feasible.clone();
    f2.q = vec![1.0, 1.0];
    let info = s.solve(&f2.problem(), &mut x).unwrap();
    assert_eq!(info.active_set_size, 1);
    let infeasible = qp2(vec![1.0, 1.0, -1.0, -1.0], vec![1.0, 0.0], vec![], vec![]);
    expect_infeasible(&infeasible, &mut s);
    let info = s.solve(&f2.problem(), &mut x).unwrap();
    assert!(!info.warm, "the warm start is dropped after an error");
    assert!(
        (x[0] - 0.5).abs() < 1e-14 && (x[1] - 0.5).abs() < 1e-14,
        "{x:?}"
    );
}

/// Feasible by a hair: a slab of width 1e-9, an equality as two opposite
/// rows, equal bounds, nearly parallel rows meeting at the optimum. All are
/// solved, to the stated tolerance.
#[test]
fn near_degenerate_feasible_cases_are_solved() {
    let mut s = DenseQp::new(2, 2, 0);
    let cases = [
        // 1 ≤ x₀ ≤ 1 + 1e-9 (target x₀ = 1 is outside on neither side: q pulls to 1)
        qp2(
            vec![1.0, 0.0, -1.0, 0.0],
            vec![1.0, -(1.0 + 1e-9)],
            vec![],
            vec![],
        ),
        // x₀ + x₁ = 1 as two rows
        qp2(vec![1.0, 1.0, -1.0, -1.0], vec![1.0, -1.0], vec![], vec![]),
        // x₀ = 0.25 by equal bounds
        qp2(
            vec![],
            vec![],
            vec![0.25, f64::NEG_INFINITY],
            vec![0.25, f64::INFINITY],
        ),
        // x₀ + x₁ ≥ 1.6 and x₀ + (1 + 1e-10)·x₁ ≥ 1.6 + 1e-10 (nearly parallel,
        // both through (0.6, 1))
        qp2(
            vec![1.0, 1.0, 1.0, 1.0 + 1e-10],
            vec![1.6, 1.6 + 1e-10],
            vec![],
            vec![],
        ),
        // infeasible by 1e-13 relative: below the 1e-9 tolerance, so treated
        // as an equality and solved
        qp2(
            vec![1.0, 0.0, -1.0, 0.0],
            vec![2.0, -(2.0 - 2e-13)],
            vec![],
            vec![],
        ),
    ];
    for (i, qp) in cases.iter().enumerate() {
        let mut x = [0.0; 2];
        s.reset_warm_start();
        let info = s
            .solve(&qp.problem(), &mut x)
            .unwrap_or_else(|e| panic!("case {i}: {e}"));
        let active: Vec<_> = s.active_set().collect();
        let r = kkt_residual(qp, &x, &active);
        assert!(
            r <= 1e-9,
            "case {i}: KKT residual {r:.2e} at {x:?} ({info:?})"
        );
    }
}

/// Infeasibility is also found on the corpus-sized shape: the rigid-tool
/// sphere facets contradicted by a row pushing through them.
#[test]
fn corpus_instance_made_infeasible() {
    let insts = common::load_corpus("rigid_instances.json");
    let inst = &insts[10];
    let n = inst.n;
    // Append −g₀·x ≥ −h₀ + 1: the opposite side of facet 0, shifted.
    let mut g = inst.g[..inst.m_gen * n].to_vec();
    let mut h = inst.h[..inst.m_gen].to_vec();
    g.extend(inst.g[..n].iter().map(|v| -v));
    h.push(-inst.h[0] + 1.0);
    let prob = fulcrum_dense_qp::Problem::new(n, inst.m_gen + 1, &inst.p, &inst.q, &g, &h)
        .with_bounds(&inst.lb, &inst.ub);
    let mut s = DenseQp::new(n, inst.m_gen + 1, 0);
    let mut x = vec![0.0; n];
    assert!(matches!(
        s.solve(&prob, &mut x),
        Err(QpError::Infeasible { .. })
    ));
    let prob = prob.with_least_squares(&inst.a_ls, &inst.b_ls, inst.r_ls);
    let mut s = DenseQp::new(n, inst.m_gen + 1, inst.r_ls);
    assert!(matches!(
        s.solve(&prob, &mut x),
        Err(QpError::Infeasible { .. })
    ));
}

/// Nearly dependent rows whose feasible region lies far away: x₁ ≥ 1 and
/// −x₁ + δ·x₀ ≥ −1 + ε (feasible iff x₀ ≥ ε/δ). Not infeasible, and the
/// answer is the true optimum, for δ well above rounding; for δ at rounding
/// level the region is astronomically far and the verdict is Infeasible.
#[test]
fn nearly_dependent_rows_with_a_far_feasible_region() {
    let mut s = DenseQp::new(2, 2, 0);
    for (delta, eps) in [(1e-6, 1e-4), (1e-9, 1e-6), (1e-11, 1e-7)] {
        let qp = OwnedQp {
            n: 2,
            m: 2,
            p: eye(2),
            q: vec![0.0, -5.0],
            g: vec![0.0, 1.0, delta, -1.0],
            h: vec![1.0, -1.0 + eps],
            lb: vec![],
            ub: vec![],
        };
        let mut x = [0.0; 2];
        s.reset_warm_start();
        match s.solve(&qp.problem(), &mut x) {
            Ok(_) => {
                let active: Vec<_> = s.active_set().collect();
                let r = kkt_residual(&qp, &x, &active);
                assert!(x[0] >= 0.99 * eps / delta, "δ={delta}: {x:?}");
                assert!(r < 1e-8, "δ={delta}: KKT residual {r:.2e} at {x:?}");
            }
            other => panic!("δ={delta}: {other:?}"),
        }
    }
    // δ = 0 exactly, and δ at rounding level: infeasible.
    for delta in [0.0, 1e-17] {
        let qp = OwnedQp {
            n: 2,
            m: 2,
            p: eye(2),
            q: vec![0.0, -5.0],
            g: vec![0.0, 1.0, delta, -1.0],
            h: vec![1.0, -1.0 + 1e-6],
            lb: vec![],
            ub: vec![],
        };
        s.reset_warm_start();
        expect_infeasible(&qp, &mut s);
    }
}
