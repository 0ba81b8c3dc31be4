//! The suturing-scene corpus (`tests/qp-corpus/`): every instance, solved
//! warm along each file's sequence, must agree with the certified optimum
//! `x_ref` to 1e-6 relative, in every way of feeding it to the solver, and the
//! worst over a file to ten times the figure docs/dense-qp.md gives for it.
mod common;

use common::{load_corpus, Feed, FEEDS};
use fulcrum_dense_qp::DenseQp;

/// The corpus's acceptance, per instance.
const TOL: f64 = 1e-6;

/// The worst relative error over `file` fed as `feed`, as docs/dense-qp.md ("Accuracy on
/// the corpus") gives it: the same warm and cold, and whether the bounds come as rows or
/// as lb/ub. The least-squares form on the SLU file is 4.2e-10 from `x_ref`, the distance
/// between the two problems (fl(AᵀA) is not AᵀA), not an error of the solve.
fn documented(file: &str, feed: Feed) -> f64 {
    match (file, feed.least_squares) {
        ("slu_instances.json", false) => 1.3e-12,
        ("slu_instances.json", true) => 4.2e-10,
        ("rigid_instances.json", false) => 7.2e-12,
        ("rigid_instances.json", true) => 7.7e-12,
        _ => panic!("no documented figure for {file}"),
    }
}

/// The worst of a file and feed against its documented figure.
fn within_documented(file: &str, feed: Feed, worst: f64, how: &str) {
    let doc = documented(file, feed);
    assert!(
        worst <= 10.0 * doc,
        "{file} {feed:?} {how}: worst relative error {worst:.3e}, docs/dense-qp.md says {doc:e}"
    );
}

fn check_file(file: &str) {
    let insts = load_corpus(file);
    let n = insts[0].n;
    let m = insts[0].m;
    let r = insts[0].r_ls;
    for feed in FEEDS {
        let mut qp = DenseQp::new(n, m, r);
        let mut x = vec![0.0; n];
        let mut worst = 0.0f64;
        let mut worst_at = 0;
        let mut iters = 0;
        let mut max_iters = 0;
        let mut warm_count = 0;
        let mut fallbacks = 0;
        let mut worst_stat = 0.0f64;
        for (t, inst) in insts.iter().enumerate() {
            let info = qp
                .solve(&inst.problem(feed), &mut x)
                .unwrap_or_else(|e| panic!("{file} {feed:?} instance {t}: {e}"));
            let e = inst.rel_err(&x);
            if e > worst {
                worst = e;
                worst_at = t;
            }
            iters += info.iterations;
            max_iters = max_iters.max(info.iterations);
            warm_count += info.warm as usize;
            fallbacks += info.cold_fallback as usize;
            worst_stat = worst_stat.max(info.stationarity);
            assert!(
                e <= TOL,
                "{file} {feed:?} instance {t}: relative error {e:.3e} > {TOL:e}"
            );
            // The warm start is used on every tick after the first.
            assert_eq!(info.warm, t > 0, "{file} {feed:?} instance {t}");
        }
        println!(
            "{file} {feed:?}: worst rel err {worst:.3e} (instance {worst_at}), \
             iterations total {iters} max {max_iters}, warm {warm_count}, \
             cold fallbacks {fallbacks}, worst stationarity {worst_stat:.1e}"
        );
        assert_eq!(fallbacks, 0, "{file} {feed:?}: warm attempts failed");
        within_documented(file, feed, worst, "warm");
    }
}

#[test]
fn slu_corpus_warm_sequence_matches_x_ref() {
    check_file("slu_instances.json");
}

#[test]
fn rigid_corpus_warm_sequence_matches_x_ref() {
    check_file("rigid_instances.json");
}

/// Cold solves (warm start reset before each) reach the same accuracy: the
/// warm start is an optimisation, not a crutch.
#[test]
fn corpus_cold_solves_match_x_ref() {
    for file in ["slu_instances.json", "rigid_instances.json"] {
        let insts = load_corpus(file);
        let (n, m, r) = (insts[0].n, insts[0].m, insts[0].r_ls);
        for feed in FEEDS {
            let mut qp = DenseQp::new(n, m, r);
            let mut x = vec![0.0; n];
            let mut worst = 0.0f64;
            for (t, inst) in insts.iter().enumerate() {
                qp.reset_warm_start();
                let info = qp.solve(&inst.problem(feed), &mut x).unwrap();
                assert!(!info.warm);
                let e = inst.rel_err(&x);
                worst = worst.max(e);
                assert!(e <= TOL, "{file} {feed:?} cold instance {t}: {e:.3e}");
            }
            println!("{file} {feed:?} cold: worst rel err {worst:.3e}");
            within_documented(file, feed, worst, "cold");
        }
    }
}
