//! Error reporting, input validation and the smaller API promises.
mod common;

use fulcrum_dense_qp::{Constraint, DenseQp, Problem, QpError, Settings};

const P2: [f64; 4] = [2.0, 0.5, 0.5, 1.0];
const Q2: [f64; 2] = [-1.0, -1.0];

#[test]
fn not_convex_is_reported_with_the_pivot() {
    let mut s = DenseQp::new(2, 0, 2);
    let mut x = [0.0; 2];
    for p in [
        [1.0, 2.0, 2.0, 1.0],
        [1.0, 1.0, 1.0, 1.0],
        [-1.0, 0.0, 0.0, 1.0],
    ] {
        let prob = Problem::new(2, 0, &p, &Q2, &[], &[]);
        assert!(
            matches!(s.solve(&prob, &mut x), Err(QpError::NotConvex { .. })),
            "{p:?}"
        );
    }
    // Rank-deficient A in the least-squares form.
    let a = [1.0, 2.0, 2.0, 4.0];
    let prob = Problem::new(2, 0, &[], &[], &[], &[]).with_least_squares(&a, &[1.0, 1.0], 2);
    match s.solve(&prob, &mut x) {
        Err(QpError::NotConvex { pivot, value }) => assert!(pivot == 1 && value.abs() < 1e-12),
        other => panic!("{other:?}"),
    }
}

#[test]
fn capacity_and_shape_errors_carry_their_numbers() {
    let mut s = DenseQp::new(2, 1, 0);
    let mut x = [0.0; 3];
    let p3 = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    let prob = Problem::new(3, 0, &p3, &[0.0; 3], &[], &[]);
    assert_eq!(
        s.solve(&prob, &mut x),
        Err(QpError::Capacity {
            what: "n",
            needed: 3,
            capacity: 2
        })
    );
    let mut x = [0.0; 2];
    let prob = Problem::new(2, 2, &P2, &Q2, &[0.0; 4], &[0.0; 2]);
    assert_eq!(
        s.solve(&prob, &mut x),
        Err(QpError::Capacity {
            what: "m",
            needed: 2,
            capacity: 1
        })
    );
    let prob = Problem::new(2, 0, &P2, &Q2, &[], &[]).with_least_squares(&[1.0; 6], &[0.0; 3], 3);
    assert_eq!(
        s.solve(&prob, &mut x),
        Err(QpError::Capacity {
            what: "ls.r",
            needed: 3,
            capacity: 0
        })
    );
    let prob = Problem::new(2, 1, &P2, &Q2, &[1.0], &[0.0]);
    assert_eq!(
        s.solve(&prob, &mut x),
        Err(QpError::InvalidInput {
            what: "g",
            expected: 2,
            got: 1
        })
    );
    let prob = Problem::new(2, 0, &P2, &Q2, &[], &[]).with_bounds(&[0.0], &[]);
    assert_eq!(
        s.solve(&prob, &mut x),
        Err(QpError::InvalidInput {
            what: "lb",
            expected: 2,
            got: 1
        })
    );
    let prob = Problem::new(0, 0, &[], &[], &[], &[]);
    assert!(matches!(
        s.solve(&prob, &mut []),
        Err(QpError::InvalidInput { what: "n", .. })
    ));
    let prob = Problem::new(2, 0, &P2, &Q2, &[], &[]);
    assert_eq!(
        s.solve(&prob, &mut [0.0; 1]),
        Err(QpError::InvalidInput {
            what: "x",
            expected: 2,
            got: 1
        })
    );
}

#[test]
fn non_finite_input_is_named() {
    let mut s = DenseQp::new(2, 1, 0);
    let mut x = [0.0; 2];
    const NAN: f64 = f64::NAN;
    let nan = NAN;
    let prob = Problem::new(2, 0, &P2, &[0.0, NAN], &[], &[]);
    assert_eq!(
        s.solve(&prob, &mut x),
        Err(QpError::NonFinite {
            what: "q",
            index: 1
        })
    );
    let p = [2.0, 0.5, nan, 1.0];
    let prob = Problem::new(2, 0, &p, &Q2, &[], &[]);
    assert_eq!(
        s.solve(&prob, &mut x),
        Err(QpError::NonFinite {
            what: "p",
            index: 2
        })
    );
    let prob = Problem::new(2, 1, &P2, &Q2, &[1.0, 1.0], &[NAN]);
    assert_eq!(
        s.solve(&prob, &mut x),
        Err(QpError::NonFinite {
            what: "h",
            index: 0
        })
    );
    let prob = Problem::new(2, 1, &P2, &Q2, &[NAN, 1.0], &[0.0]);
    assert_eq!(
        s.solve(&prob, &mut x),
        Err(QpError::NonFinite {
            what: "g",
            index: 0
        })
    );
    let prob = Problem::new(2, 0, &P2, &Q2, &[], &[]).with_bounds(&[0.0, NAN], &[]);
    assert_eq!(
        s.solve(&prob, &mut x),
        Err(QpError::NonFinite {
            what: "lb",
            index: 1
        })
    );
}

#[test]
fn errors_display_their_data_and_are_std_errors() {
    let e = QpError::Infeasible {
        constraint: Constraint::Row(7),
        violation: 0.25,
        certificate_residual: 1e-15,
        distance_bound: f64::INFINITY,
    };
    let text = e.to_string();
    assert!(
        text.contains("row 7") && text.contains("2.500e-1"),
        "{text}"
    );
    let e: Box<dyn std::error::Error> = Box::new(QpError::IterationLimit {
        iterations: 11,
        limit: 10,
    });
    assert!(e.to_string().contains("11") && e.to_string().contains("10"));
    let e = QpError::Capacity {
        what: "m",
        needed: 90,
        capacity: 80,
    };
    assert!(e.to_string().contains("90") && e.to_string().contains("80"));
    assert!(QpError::NotConvex {
        pivot: 3,
        value: -1.0
    }
    .to_string()
    .contains("pivot 3"));
    assert!(Constraint::Upper(2).to_string().contains("x[2]"));
}

/// A bit-identical Hessian (or A) reuses its factor, with any q (or b).
#[test]
fn factor_is_reused_for_identical_hessian() {
    let mut s = DenseQp::new(2, 1, 3);
    let mut x = [0.0; 2];
    let g = [-1.0, -1.0];
    let h = [-0.5];
    let i1 = s
        .solve(&Problem::new(2, 1, &P2, &Q2, &g, &h), &mut x)
        .unwrap();
    assert!(!i1.factor_reused);
    let q = [-2.0, 0.3];
    let i2 = s
        .solve(&Problem::new(2, 1, &P2, &q, &g, &h), &mut x)
        .unwrap();
    assert!(i2.factor_reused);
    let mut reference = DenseQp::new(2, 1, 3);
    let mut xr = [0.0; 2];
    reference
        .solve(&Problem::new(2, 1, &P2, &q, &g, &h), &mut xr)
        .unwrap();
    // (The reference is a cold solve, `s` a warm one: equal to rounding.)
    assert!(common::max_rel_diff(&x, &xr) < 1e-14, "{x:?} vs {xr:?}");
    // Least-squares form: new b, same A.
    let a = [1.0, 0.0, 0.0, 1.0, 1.0, 1.0];
    let base = Problem::new(2, 1, &[], &[], &g, &h);
    assert!(
        !s.solve(&base.with_least_squares(&a, &[1.0, 2.0, 0.0], 3), &mut x)
            .unwrap()
            .factor_reused
    );
    assert!(
        s.solve(&base.with_least_squares(&a, &[0.0, 1.0, 3.0], 3), &mut x)
            .unwrap()
            .factor_reused
    );
    reference.reset_warm_start();
    reference
        .solve(&base.with_least_squares(&a, &[0.0, 1.0, 3.0], 3), &mut xr)
        .unwrap();
    assert!(common::max_rel_diff(&x, &xr) < 1e-14, "{x:?} vs {xr:?}");
}

/// The warm start is used only for the same shape, and a stored working set
/// that names a bound which has since become infinite is simply skipped.
#[test]
fn warm_start_only_for_the_same_shape() {
    let mut s = DenseQp::new(2, 2, 0);
    let mut x = [0.0; 2];
    let p = [1.0, 0.0, 0.0, 1.0];
    let q = [-3.0, -3.0];
    let i = s
        .solve(
            &Problem::new(2, 0, &p, &q, &[], &[]).with_bounds(&[], &[1.0, 1.0]),
            &mut x,
        )
        .unwrap();
    assert!(!i.warm && i.active_set_size == 2);
    let i = s
        .solve(
            &Problem::new(2, 0, &p, &q, &[], &[]).with_bounds(&[], &[1.0, 2.0]),
            &mut x,
        )
        .unwrap();
    assert!(i.warm && x == [1.0, 2.0]);
    let i = s
        .solve(
            &Problem::new(2, 0, &p, &q, &[], &[]).with_bounds(&[], &[1.0, f64::INFINITY]),
            &mut x,
        )
        .unwrap();
    assert!(i.warm && !i.cold_fallback && x == [1.0, 3.0] && i.active_set_size == 1);
    let i = s
        .solve(&Problem::new(2, 1, &p, &q, &[-1.0, 0.0], &[-0.5]), &mut x)
        .unwrap();
    assert!(!i.warm, "different m");
    assert_eq!(x, [0.5, 3.0]);
    assert_eq!(
        s.active_set().collect::<Vec<_>>(),
        vec![(Constraint::Row(0), 2.5)]
    );
}

#[test]
fn settings_are_adjustable() {
    let st = Settings {
        primal_tol: 1e-7,
        ..Settings::default()
    };
    let mut s = DenseQp::with_settings(2, 0, 0, st);
    assert_eq!(s.settings().primal_tol, 1e-7);
    s.settings_mut().max_iterations = 5;
    assert_eq!(s.settings().max_iterations, 5);
}

/// The final KKT check is real: with a stationarity tolerance no rounded
/// answer can meet, the solve fails with the figures instead of returning a
/// point (after the cold retry, which fails the same way).
#[test]
fn failed_kkt_check_is_an_error_not_a_point() {
    // An awkward Hessian so that the residual is not exactly zero.
    let p = [3.0, 1.0 / 3.0, 1.0 / 3.0, 7.0 / 3.0];
    let q = [-1.0 / 7.0, 2.0 / 3.0];
    let g = [1.0 / 3.0, 1.0];
    let h = [0.1];
    let mut s = DenseQp::new(2, 1, 0);
    let mut x = [0.0; 2];
    s.solve(&Problem::new(2, 1, &p, &q, &g, &h), &mut x)
        .unwrap();
    s.settings_mut().stationarity_tol = 0.0;
    let mut y = [f64::NAN; 2];
    match s.solve(&Problem::new(2, 1, &p, &q, &g, &h), &mut y) {
        Err(QpError::KktCheckFailed {
            stationarity, tol, ..
        }) => {
            assert!(stationarity > 0.0 && stationarity < 1e-15 && tol == 0.0);
        }
        other => panic!("{other:?}"),
    }
    assert!(y.iter().all(|v| v.is_nan()));
}

/// `newton_step` applies the last factorization: `v ← −P⁻¹v` (checked against P itself,
/// `P(−v_out) = v_in` to rounding), and refuses (`false`, v untouched) before any
/// factorization, for a vector of the wrong length, and after a least-squares solve,
/// whose factor is of A, not P.
#[test]
fn newton_step_applies_the_last_factor_of_p() {
    let p = [4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0];
    let q = [1.0, -2.0, 0.5];
    let mut s = DenseQp::new(3, 0, 3);
    let mut v = [1.0, 2.0, 3.0];
    assert!(!s.newton_step(&mut v), "no factorization yet");
    assert_eq!(v, [1.0, 2.0, 3.0]);
    let mut x = [0.0; 3];
    s.solve(&Problem::new(3, 0, &p, &q, &[], &[]), &mut x)
        .expect("unconstrained, positive definite");
    let v_in = [0.3, -1.2, 2.5];
    let mut v = v_in;
    assert!(s.newton_step(&mut v));
    // P is well conditioned (cond ≈ 3): the two triangular solves and the product back
    // round to a few ε of ‖P‖∞‖v‖∞.
    let scale = 5.5 * v.iter().fold(0.0f64, |m, e| m.max(e.abs()));
    for i in 0..3 {
        let pv: f64 = (0..3).map(|j| p[i * 3 + j] * -v[j]).sum();
        assert!(
            (pv - v_in[i]).abs() <= 10.0 * f64::EPSILON * scale,
            "row {i}: {pv} against {}",
            v_in[i]
        );
    }
    let mut short = [1.0, 2.0];
    assert!(!s.newton_step(&mut short), "wrong length");
    assert_eq!(short, [1.0, 2.0]);
    let a = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    let b = [1.0, 1.0, 1.0];
    s.solve(
        &Problem::new(3, 0, &[], &[], &[], &[]).with_least_squares(&a, &b, 3),
        &mut x,
    )
    .expect("least squares");
    let mut v = v_in;
    assert!(!s.newton_step(&mut v), "least-squares form");
    assert_eq!(v, v_in);
}
