//! Bounds that bind where a joint at its limit puts them: exactly at zero
//! (a rate bound of a joint that sits on its position limit), lower equal to
//! upper (a joint that may not move), and a zero bound active together with
//! rows through the same point. The random suites of `random.rs` never put a
//! bound at zero; this is the case that broke the solver on every run that
//! reached a joint limit (docs/dense-qp.md, "Binding bounds").
mod common;

use common::{brute_force, kkt_residual, max_rel_diff, random_qp, OwnedQp, Rng};
use fulcrum_dense_qp::DenseQp;

/// Move some bounds to exactly 0 (lower, upper or both), shifting the rows'
/// feasible point so that the problem stays feasible, and push the
/// unconstrained minimiser through them.
fn zero_bounds(rng: &mut Rng, qp: &mut OwnedQp) {
    let n = qp.n;
    for j in 0..n {
        match rng.below(4) {
            0 => {
                qp.ub[j] = 0.0;
                qp.lb[j] = qp.lb[j].min(-rng.uniform(0.0, 1.0));
            }
            1 => {
                qp.lb[j] = 0.0;
                qp.ub[j] = qp.ub[j].max(rng.uniform(0.0, 1.0));
            }
            2 => {
                qp.lb[j] = 0.0;
                qp.ub[j] = 0.0;
            }
            _ => {
                qp.lb[j] = -rng.uniform(0.0, 1.0);
                qp.ub[j] = rng.uniform(0.0, 1.0);
            }
        }
    }
    // Rows hold at x = 0 projected on the bounds: make them hold at the
    // origin (some exactly), which every bound above admits.
    for i in 0..qp.m {
        let slack = if rng.below(3) == 0 {
            0.0
        } else {
            rng.uniform(0.0, 0.5)
        };
        qp.h[i] = -slack;
    }
    // Gradient pointing out through the zero bounds, scaled large so the
    // minimiser is far outside (as a task asking for motion past a limit).
    let scale = 10f64.powf(rng.uniform(-3.0, 3.0));
    for v in qp.q.iter_mut() {
        *v *= scale;
    }
}

fn bounded_qp(rng: &mut Rng, n: usize, m: usize) -> OwnedQp {
    let mut qp = random_qp(rng, n, m, true);
    for j in 0..n {
        if !qp.lb[j].is_finite() {
            qp.lb[j] = -1.0;
        }
        if !qp.ub[j].is_finite() {
            qp.ub[j] = 1.0;
        }
    }
    zero_bounds(rng, &mut qp);
    qp
}

/// Tiny problems against brute force: every one is feasible (the origin is
/// feasible), so every one must be solved, and agree.
#[test]
fn zero_bounds_match_brute_force() {
    let mut rng = Rng(0xB1D1_0001);
    let mut solver = DenseQp::new(4, 6, 0);
    for case in 0..4000 {
        let n = 1 + rng.below(4);
        let m = rng.below(7);
        let qp = bounded_qp(&mut rng, n, m);
        if case % 2 == 0 {
            solver.reset_warm_start();
        }
        let mut x = vec![0.0; n];
        let info = solver
            .solve(&qp.problem(), &mut x)
            .unwrap_or_else(|e| panic!("case {case}: feasible QP refused: {e}\n{qp:?}"));
        let reference = brute_force(&qp, 1e-9).expect("the origin is feasible");
        let d = max_rel_diff(&x, &reference);
        assert!(
            d < 1e-7,
            "case {case}: |x - x_bf| = {d:.2e} ({info:?})\n{qp:?}\nx = {x:?}\nbf = {reference:?}"
        );
        for j in 0..n {
            assert!(
                x[j] >= qp.lb[j] && x[j] <= qp.ub[j],
                "case {case}: x[{j}] = {:e} outside [{:e}, {:e}]: a bound must hold exactly",
                x[j],
                qp.lb[j],
                qp.ub[j]
            );
        }
    }
}

/// The robot's sizes (n = 6..10, tens of rows): an independent KKT check,
/// warm along sequences in which a bound reaches zero and stays there while
/// the gradient keeps turning (the joint at its limit, the task going on).
#[test]
fn warm_sequences_into_a_zero_bound_satisfy_kkt() {
    let mut rng = Rng(0xB1D1_0002);
    let mut solver = DenseQp::new(10, 60, 0);
    let mut worst = 0.0f64;
    for seq in 0..60 {
        let n = 6 + rng.below(5);
        let m = 10 + rng.below(50);
        let base = bounded_qp(&mut rng, n, m);
        solver.reset_warm_start();
        for step in 0..50 {
            let mut qp = base.clone();
            let a = step as f64 * 0.05;
            for (j, v) in qp.q.iter_mut().enumerate() {
                *v *= 1.0 + 0.3 * (a + j as f64).sin();
            }
            let mut x = vec![0.0; n];
            solver.solve(&qp.problem(), &mut x).unwrap_or_else(|e| {
                panic!("sequence {seq} step {step}: feasible QP refused: {e}\n{qp:?}")
            });
            let active: Vec<_> = solver.active_set().collect();
            let r = kkt_residual(&qp, &x, &active);
            worst = worst.max(r);
            assert!(r < 1e-8, "sequence {seq} step {step}: KKT residual {r:e}");
            for j in 0..n {
                assert!(x[j] >= qp.lb[j] && x[j] <= qp.ub[j]);
            }
        }
    }
    println!("worst KKT residual {worst:.2e}");
}

/// An unconstrained minimizer far out along a direction that a tiny row stops (the
/// differential harness's channel_slu findings of issue 23: a gradient of 2.5·10⁷ in the
/// scaled variables against a bound of 2·10⁻⁷, written as a general row). The iterate is
/// x0 plus a correction of x0's size, so without the working set's refinement the active
/// row came out missed by ε‖x0‖ ≈ 4·10⁻⁹, 2 % of its own value, and the multiplier then
/// failed to balance the gradient by as much.
#[test]
fn an_active_row_far_from_the_unconstrained_minimizer_holds_to_rounding() {
    use fulcrum_dense_qp::{DenseQp, Problem};
    let (p, q) = ([1.0, 0.0, 0.0, 1.0], [1963.0, -2.46e7]);
    // −x₁ ≥ −1.97·10⁻⁷ and x₀ + x₁ ≥ −1963 (inactive at the optimum x₀ = −1963 + ...).
    let g = [0.0, -1.0, 1.0, 1.0];
    let h = [-1.97e-7, -1e4];
    let prob = Problem::new(2, 2, &p, &q, &g, &h);
    let mut qp = DenseQp::new(2, 2, 0);
    let mut x = [0.0; 2];
    qp.solve(&prob, &mut x).unwrap();
    let miss = (x[1] - 1.97e-7).abs() / 1.97e-7;
    assert!(
        miss <= 4.0 * f64::EPSILON,
        "x₁ = {:e}, off its row by {miss:.1e} of it",
        x[1]
    );
    assert_eq!(x[0], -1963.0);
    let u: Vec<_> = qp.active_set().collect();
    assert_eq!(u.len(), 1, "{u:?}");
    // Stationarity along x₁: the multiplier balances the gradient x₁ − 2.46·10⁷.
    let grad = x[1] - 2.46e7;
    assert!(
        (u[0].1 + grad).abs() <= 4.0 * f64::EPSILON * grad.abs(),
        "{u:?} against {grad:e}"
    );
}
