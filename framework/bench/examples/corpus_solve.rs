//! Solves a corpus file warm along its sequence, `PASSES` times, with the raw
//! `fulcrum_dense_qp` solver (P,q + lb/ub) or the `DenseSolver` of the framework, for
//! profilers (`stats` instead of `raw`: the raw solver, each solve's iterations, working
//! set size and warm start printed):
//!
//! ```sh
//! valgrind --tool=callgrind target/release/examples/corpus_solve slu 100 raw
//! ```

use fulcrum_bench::corpus;
use fulcrum_core::dense::{DenseForm, DenseSolver};
use fulcrum_core::Solver;
use fulcrum_dense_qp::{DenseQp, Problem};
use nalgebra::DVector;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let file = args.get(1).map(String::as_str).unwrap_or("slu");
    let passes: usize = args.get(2).and_then(|v| v.parse().ok()).unwrap_or(100);
    let mode = args.get(3).map(String::as_str).unwrap_or("raw");
    let insts = corpus(&format!("{file}_instances.json")).unwrap_or_else(|e| panic!("{e}"));
    let (n, m) = (insts[0].qp.n(), insts[0].qp.m());
    if mode == "trait" {
        let mut s = DenseSolver::new(&insts[0].qp, DenseForm::Hessian);
        let mut x = DVector::zeros(n);
        for _ in 0..passes {
            for i in &insts {
                s.solve(&i.qp, &mut x);
            }
        }
        println!("{x}");
        return;
    }
    let rows: Vec<_> = insts
        .iter()
        .map(|i| {
            let qp = &i.qp;
            let p: Vec<f64> = (0..n * n).map(|k| qp.p[(k / n, k % n)]).collect();
            let g: Vec<f64> = (0..m * n).map(|k| qp.g[(k / n, k % n)]).collect();
            let v = |d: &DVector<f64>| d.iter().copied().collect::<Vec<f64>>();
            (p, v(&qp.q), g, v(&qp.h), v(&qp.lb), v(&qp.ub))
        })
        .collect();
    let mut s = DenseQp::new(n, m, n);
    let mut x = vec![0.0; n];
    for _ in 0..passes {
        for (p, q, g, h, lb, ub) in &rows {
            let prob = Problem::new(n, m, p, q, g, h).with_bounds(lb, ub);
            let info = s.solve(&prob, &mut x).expect("solve");
            if mode == "stats" {
                println!(
                    "it {} act {} warm {} fb {} scans {}",
                    info.iterations,
                    info.active_set_size,
                    info.warm,
                    info.cold_fallback,
                    info.full_scans
                );
            }
        }
    }
    println!("{x:?}");
}
