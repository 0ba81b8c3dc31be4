//! Degenerate vertices: many (redundant) constraints active at one point,
//! where an active-set method can cycle. The solver must reach the vertex
//! in a bounded number of working-set changes, cold and along warm
//! sequences whose certifying subset changes tick to tick.
mod common;

use common::{brute_force, kkt_residual, max_rel_diff, OwnedQp, Rng};
use fulcrum_dense_qp::DenseQp;

/// K planes through the apex p of a cone around −z: aₖᵀ(x − p) ≥ 0 with
/// aₖ = (sinφ cosθₖ, sinφ sinθₖ, −cosφ). Every plane is active at p, only 3
/// are needed. `dups` extra copies of each plane are added, alternately
/// identical and scaled by 2.
fn cone(k: usize, dups: usize, target: [f64; 3]) -> OwnedQp {
    let apex = [0.3, -0.2, 1.0];
    let phi: f64 = 0.6;
    let mut g = Vec::new();
    let mut h = Vec::new();
    for c in 0..=dups {
        let s = if c % 2 == 1 { 2.0 } else { 1.0 };
        for i in 0..k {
            let th = 2.0 * std::f64::consts::PI * i as f64 / k as f64;
            let a = [
                s * phi.sin() * th.cos(),
                s * phi.sin() * th.sin(),
                -s * phi.cos(),
            ];
            h.push(a[0] * apex[0] + a[1] * apex[1] + a[2] * apex[2]);
            g.extend_from_slice(&a);
        }
    }
    // min ½‖x − target‖²
    OwnedQp {
        n: 3,
        m: h.len(),
        p: vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        q: target.iter().map(|t| -t).collect(),
        g,
        h,
        lb: vec![],
        ub: vec![],
    }
}

const APEX: [f64; 3] = [0.3, -0.2, 1.0];

#[test]
fn cone_apex_with_redundant_planes_is_reached_without_cycling() {
    for (k, dups) in [(8, 0), (16, 1), (64, 3)] {
        let qp = cone(k, dups, [APEX[0], APEX[1], APEX[2] + 2.0]);
        let mut s = DenseQp::new(3, qp.m, 0);
        let mut x = [0.0; 3];
        let info = s.solve(&qp.problem(), &mut x).unwrap();
        assert!(max_rel_diff(&x, &APEX) < 1e-12, "k={k}: {x:?}");
        // At most three planes certify the apex (two opposite ones do when
        // the target is on the axis); dependent copies never enter.
        assert!(info.active_set_size <= 3, "k={k}");
        assert!(
            info.iterations <= 12,
            "k={k}: {} iterations",
            info.iterations
        );
        let active: Vec<_> = s.active_set().collect();
        assert!(kkt_residual(&qp, &x, &active) < 1e-12);
    }
}

/// The target circles the cone axis, so the multipliers of the active
/// planes shift every tick and the certifying triple keeps changing (as on
/// the rigid-tool corpus): every tick is right, no warm attempt fails, and
/// the work per tick stays bounded.
#[test]
fn warm_sequence_at_degenerate_vertex_stays_bounded() {
    let k = 32;
    let mut s = DenseQp::new(3, 2 * k, 0);
    let mut max_iters = 0;
    let mut total = 0;
    for tick in 0..500 {
        let w = tick as f64 * 0.05;
        let target = [
            APEX[0] + 0.4 * w.cos(),
            APEX[1] + 0.4 * w.sin(),
            APEX[2] + 2.0,
        ];
        let qp = cone(k, 1, target);
        let mut x = [0.0; 3];
        let info = s.solve(&qp.problem(), &mut x).unwrap();
        assert!(max_rel_diff(&x, &APEX) < 1e-12, "tick {tick}: {x:?}");
        assert!(!info.cold_fallback, "tick {tick}");
        assert!(info.warm == (tick > 0));
        max_iters = max_iters.max(info.iterations);
        total += info.iterations;
        let active: Vec<_> = s.active_set().collect();
        assert!(kkt_residual(&qp, &x, &active) < 1e-12, "tick {tick}");
    }
    println!("max iterations per tick {max_iters}, total {total}");
    assert!(max_iters <= 9, "max iterations per tick {max_iters}");
}

/// Equal bounds, a row repeating one of them, and its opposite row: four
/// constraints pinning one variable, all active.
#[test]
fn pinned_variable_with_redundant_rows_and_bounds() {
    // min ½‖x − (2, 2)‖², x₀ ∈ [1, 1], x₀ ≥ 1 (row), −x₀ ≥ −1 (row), x₀ + x₁ ≤ 2.
    let qp = OwnedQp {
        n: 2,
        m: 3,
        p: vec![1.0, 0.0, 0.0, 1.0],
        q: vec![-2.0, -2.0],
        g: vec![1.0, 0.0, -1.0, 0.0, -1.0, -1.0],
        h: vec![1.0, -1.0, -2.0],
        lb: vec![1.0, f64::NEG_INFINITY],
        ub: vec![1.0, f64::INFINITY],
    };
    let mut s = DenseQp::new(2, 3, 0);
    let mut x = [0.0; 2];
    let info = s.solve(&qp.problem(), &mut x).unwrap();
    assert!(max_rel_diff(&x, &[1.0, 1.0]) < 1e-14, "{x:?}");
    assert!(info.iterations <= 6);
    let active: Vec<_> = s.active_set().collect();
    assert!(kkt_residual(&qp, &x, &active) < 1e-14);
}

/// Random rows through one common point x* (all active there if the
/// objective pulls outside): brute force and the solver agree, cold and warm,
/// within a small iteration budget.
#[test]
fn random_rows_through_a_common_point() {
    let mut rng = Rng(0xDE6E_0001);
    let mut s = DenseQp::new(4, 12, 0);
    for case in 0..400 {
        let n = 2 + rng.below(3);
        let m = n + rng.below(12 - n);
        let xs: Vec<f64> = (0..n).map(|_| rng.uniform(-1.0, 1.0)).collect();
        let mut g = Vec::new();
        let mut h = Vec::new();
        for _ in 0..m {
            let row: Vec<f64> = (0..n).map(|_| rng.uniform(-1.0, 1.0)).collect();
            h.push(row.iter().zip(&xs).map(|(a, b)| a * b).sum());
            g.extend(row);
        }
        let mut p = vec![0.0; n * n];
        for i in 0..n {
            p[i * n + i] = rng.uniform(0.5, 2.0);
        }
        let q = (0..n).map(|_| rng.uniform(-5.0, 5.0)).collect();
        let qp = OwnedQp {
            n,
            m,
            p,
            q,
            g,
            h,
            lb: vec![],
            ub: vec![],
        };
        let xr = brute_force(&qp, 1e-9).expect("feasible by construction");
        let mut x = vec![0.0; n];
        if case % 2 == 0 {
            s.reset_warm_start();
        }
        let info = s
            .solve(&qp.problem(), &mut x)
            .unwrap_or_else(|e| panic!("case {case}: {e}"));
        assert!(max_rel_diff(&x, &xr) < 1e-8, "case {case}: {x:?} vs {xr:?}");
        assert!(
            info.iterations <= 4 * (n + m),
            "case {case}: {}",
            info.iterations
        );
    }
}

/// A tiny iteration limit is reported as an error carrying its numbers,
/// never as a point.
#[test]
fn iteration_limit_is_an_error() {
    let qp = cone(16, 0, [APEX[0], APEX[1], APEX[2] + 2.0]);
    let mut s = DenseQp::new(3, qp.m, 0);
    s.settings_mut().max_iterations = 1;
    let mut x = [0.0; 3];
    match s.solve(&qp.problem(), &mut x) {
        Err(fulcrum_dense_qp::QpError::IterationLimit { iterations, limit }) => {
            assert_eq!(limit, 1);
            assert!(iterations > 1);
        }
        other => panic!("{other:?}"),
    }
}

#[path = "data/cancelling_warm_start.rs"]
mod cancelling;

/// Two ticks of a priority level in its free directions (the differential harness's
/// channel_slu mixed seed 1 index 2019, level 1, as the build before fixed joints were
/// held reduced it; docs/dense-qp.md, "Open findings"): a joint whose bounds meet is two
/// rows `±Z₄ y` whose right-hand sides only a rounding relaxation keeps apart. Warm from
/// tick 1, the solve of tick 2 met one of them to the rounding of its terms, found the
/// other violated and dependent on it to the rounding of `L⁻¹`, and stepped 10¹⁴ along
/// it: both multipliers 2.2·10¹⁴, cancelling against a gradient of 1.7·10³, which the KKT
/// check (relative to all its terms) passed, and a value of 1.8·10⁶ where the optimum is
/// −2.35·10⁴. Multipliers that cancel send a warm answer to the cold start
/// (`CANCELLATION`); without that this fails on the value.
#[test]
fn a_warm_start_whose_multipliers_cancel_is_solved_again_cold() {
    use cancelling::*;
    use fulcrum_dense_qp::Problem;
    let tick1 = Problem::new(TICK1_N, TICK1_M, &TICK1_P, &TICK1_Q, &TICK1_G, &TICK1_H);
    let tick2 = Problem::new(TICK2_N, TICK2_M, &TICK2_P, &TICK2_Q, &TICK2_G, &TICK2_H);
    let value = |x: &[f64]| {
        let n = TICK2_N;
        (0..n)
            .map(|i| {
                let px: f64 = (0..n).map(|j| TICK2_P[i * n + j] * x[j]).sum();
                0.5 * x[i] * px + TICK2_Q[i] * x[i]
            })
            .sum::<f64>()
    };
    let mut warm = DenseQp::new(TICK1_N, TICK1_M, 0);
    let mut x = [0.0; TICK2_N];
    warm.solve(&tick1, &mut x).expect("tick 1 solves");
    let info = warm.solve(&tick2, &mut x).expect("tick 2 solves warm");
    let mut x_cold = [0.0; TICK2_N];
    DenseQp::new(TICK2_N, TICK2_M, 0)
        .solve(&tick2, &mut x_cold)
        .expect("tick 2 solves cold");
    let (f, f_cold) = (value(&x), value(&x_cold));
    println!("warm {f:e} ({info:?}), cold {f_cold:e}");
    assert!(
        (f - f_cold).abs() <= 1e-9 * f_cold.abs(),
        "warm value {f:e} against the cold start's {f_cold:e}"
    );
    assert!(info.warm && info.cold_fallback, "{info:?}");
    let largest = warm.active_set().map(|(_, u)| u).fold(0.0, f64::max);
    assert!(largest < 1e9, "a multiplier of {largest:e}");
}
