//! The suturing-scene corpus (`tests/qp-corpus/`): all 200 instances of each file, solved in
//! sequence by ONE solver object (so every solve after the first is an in-place update), must
//! be `Solved` and within 1e-6 relative of the certified optimum `x_ref`. Both objective forms
//! are held to it: the lifted least squares (the default) and the plain Hessian (what a caller
//! without `qp.ls` gets). The test also times set-up against update, and prints the median
//! solve time per file for comparison with `framework/bench/peers.py`.

use std::path::Path;
use std::time::{Duration, Instant};

use fulcrum_clarabel::{ClarabelSolver, Objective};
use fulcrum_core::qpfile::{self, Instance};
use fulcrum_core::{SolveStatus, Solver};
use nalgebra::DVector;

/// The corpus's acceptance: every instance within 1e-6 of its certified optimum.
const TOL: f64 = 1e-6;

/// The worst relative error over a file as docs/engine.md gives it, per objective form;
/// each run is held to ten times its figure (and every instance to [`TOL`]).
fn documented(file: &str, objective: Objective) -> f64 {
    match (file, objective) {
        ("slu_instances.json", Objective::LiftedLeastSquares) => 9.3e-9,
        ("rigid_instances.json", Objective::LiftedLeastSquares) => 1.3e-10,
        ("slu_instances.json", Objective::Hessian) => 5.3e-7,
        ("rigid_instances.json", Objective::Hessian) => 1.3e-8,
        _ => panic!("no documented figure for {file} {objective:?}"),
    }
}
const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/qp-corpus/");

/// The corpus file's instances: it is part of the repository, so a missing file fails.
fn load(file: &str) -> Vec<Instance> {
    let path = format!("{DIR}{file}");
    let (_, insts) = qpfile::read(Path::new(&path)).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(insts.len(), 200, "{file}");
    insts
}

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

struct Run {
    xs: Vec<DVector<f64>>,
    worst: f64,
    worst_at: usize,
    solve_times: Vec<Duration>,
    update_times: Vec<Duration>,
    iterations: usize,
}

/// Solves the whole sequence with one solver, asserting status and accuracy of every instance.
fn run_sequence(file: &str, insts: &[Instance], objective: Objective) -> Run {
    let mut solver = ClarabelSolver::with_settings(ClarabelSolver::default_settings(), objective);
    let mut run = Run {
        xs: Vec::new(),
        worst: 0.0,
        worst_at: 0,
        solve_times: Vec::new(),
        update_times: Vec::new(),
        iterations: 0,
    };
    for (t, inst) in insts.iter().enumerate() {
        let mut qp = inst.qp.clone();
        if objective == Objective::Hessian {
            // What a caller without the least-squares form hands over.
            qp.ls = None;
        }
        let mut x = DVector::zeros(qp.n());
        let t0 = Instant::now();
        let info = solver.solve(&qp, &mut x);
        run.solve_times.push(t0.elapsed());
        assert_eq!(
            info.status,
            SolveStatus::Solved,
            "{file} {objective:?} instance {t}: {info:?}"
        );
        let e = qpfile::relative_error(x.as_slice(), inst.x_ref.as_ref().expect("x_ref"));
        assert!(
            e <= TOL,
            "{file} {objective:?} instance {t}: relative error {e:.3e} > {TOL:e}"
        );
        if e > run.worst {
            run.worst = e;
            run.worst_at = t;
        }
        run.iterations += info.iterations;
        if t > 0 {
            run.update_times.push(solver.stats().last_update);
        }
        run.xs.push(x);
    }
    // One set-up, then updates only: the structure of the corpus never changes.
    assert_eq!(solver.stats().setups, 1, "{file} {objective:?}");
    assert_eq!(
        solver.stats().updates,
        insts.len() - 1,
        "{file} {objective:?}"
    );
    run
}

fn check_file(file: &str) {
    let insts = load(file);
    for objective in [Objective::LiftedLeastSquares, Objective::Hessian] {
        let run = run_sequence(file, &insts, objective);
        println!(
            "{file} {objective:?}: worst rel err {:.3e} (instance {}), median solve {:?}, \
             median update {:?}, iterations {:.1}/solve",
            run.worst,
            run.worst_at,
            median(run.solve_times.clone()),
            median(run.update_times.clone()),
            run.iterations as f64 / insts.len() as f64,
        );
        let doc = documented(file, objective);
        assert!(
            run.worst <= (10.0 * doc).min(TOL),
            "{file} {objective:?}: worst relative error {:.3e}, docs/engine.md says {doc:e}",
            run.worst
        );
        // Set-up cost: a fresh solver per instance. Its answers must be those of the updated
        // solver (Clarabel starts every solve from its default point, so in-place data is all
        // that could differ).
        let (mut setup, mut cold) = (Vec::new(), Vec::new());
        let mut worst_fresh = 0.0f64;
        for (t, inst) in insts.iter().enumerate() {
            let mut qp = inst.qp.clone();
            if objective == Objective::Hessian {
                qp.ls = None;
            }
            let mut fresh =
                ClarabelSolver::with_settings(ClarabelSolver::default_settings(), objective);
            let mut x = DVector::zeros(qp.n());
            let t0 = Instant::now();
            let info = fresh.solve(&qp, &mut x);
            cold.push(t0.elapsed());
            setup.push(fresh.stats().last_setup);
            assert_eq!(
                info.status,
                SolveStatus::Solved,
                "{file} {objective:?} fresh {t}"
            );
            let d = qpfile::relative_error(x.as_slice(), run.xs[t].as_slice());
            worst_fresh = worst_fresh.max(d);
            // To the bit (measured: 0): the same data in place as in a fresh set-up.
            assert!(
                d == 0.0,
                "{file} {objective:?} instance {t}: fresh and updated differ by {d:.1e}"
            );
        }
        println!("{file} {objective:?}: fresh vs updated, worst {worst_fresh:e}");
        println!(
            "{file} {objective:?}: median set-up {:?} vs update {:?}; median cold solve (set-up \
             included) {:?} vs updated solve {:?}",
            median(setup),
            median(run.update_times),
            median(cold),
            median(run.solve_times),
        );
    }
}

#[test]
fn slu_corpus_every_instance_within_1e6() {
    check_file("slu_instances.json");
}

#[test]
fn rigid_corpus_every_instance_within_1e6() {
    check_file("rigid_instances.json");
}

/// The evidence for `equilibrate_enable = false` (run with `--ignored`): with Clarabel's
/// default equilibration and the Hessian form, SLU instances come back `Solved` but wrong by
/// ~2e-3 relative. Only a record of Clarabel's behaviour, so not part of the normal run.
#[test]
#[ignore = "a record of clarabel's behaviour with equilibration on (the evidence for turning it off), not a property of Fulcrum"]
fn equilibration_on_is_wrong_on_slu() {
    let insts = load("slu_instances.json");
    let mut st = ClarabelSolver::default_settings();
    st.equilibrate_enable = true;
    let mut solver = ClarabelSolver::with_settings(st, Objective::Hessian);
    let mut worst = 0.0f64;
    for inst in &insts {
        let mut qp = inst.qp.clone();
        qp.ls = None;
        let mut x = DVector::zeros(qp.n());
        if solver.solve(&qp, &mut x).status == SolveStatus::Solved {
            worst = worst.max(qpfile::relative_error(
                x.as_slice(),
                inst.x_ref.as_ref().unwrap(),
            ));
        }
    }
    println!("slu, Hessian form, equilibration on: worst rel err {worst:.3e}");
    assert!(
        worst > TOL,
        "equilibration is harmless now ({worst:.1e}): revisit the settings"
    );
}
