//! (b) Each Fulcrum solver on the two corpus files (`tests/qp-corpus/`), warm along each
//! file's 200-instance sequence, the solve alone.
//!
//! `cargo bench -p fulcrum-bench --bench corpus`. First a table: every instance 1..199
//! timed on its own with `Instant` (instance 0 of each pass is the cold start, untimed),
//! `FULCRUM_BENCH_PASSES` passes (default 200) from a fresh solver, median / p99 µs, and the
//! worst relative error against `x_ref`. Rows:
//! - `dense (Solver trait)`: `fulcrum_core::dense::DenseSolver`, what the controller
//!   calls: column scaling and row-major copies of the `Qp`, then the solve;
//! - `dense-qp (raw)`: `fulcrum_dense_qp::DenseQp::solve` on row-major data prepared
//!   before the pass (the figure of docs/dense-qp.md: P,q + lb/ub, warm);
//! - `clarabel (Solver trait)`: `fulcrum_clarabel::ClarabelSolver` (fewer passes).
//!
//! Then divan: one iteration = the next instance of the sequence (wrapping at the end).

use std::hint::black_box;
use std::time::Instant;

use divan::Bencher;
use fulcrum_bench::{corpus, stat, Stat};
use fulcrum_core::dense::{DenseForm, DenseSolver};
use fulcrum_core::qpfile::{relative_error, Instance};
use fulcrum_core::Solver;
use fulcrum_dense_qp::{DenseQp, Problem};
use nalgebra::DVector;

const FILES: &[&str] = &["slu", "rigid"];

fn load(file: &str) -> Vec<Instance> {
    corpus(&format!("{file}_instances.json")).unwrap_or_else(|e| panic!("{e}"))
}

/// Row-major copies of one instance, for the raw solver.
struct Raw {
    n: usize,
    m: usize,
    p: Vec<f64>,
    q: Vec<f64>,
    g: Vec<f64>,
    h: Vec<f64>,
    lb: Vec<f64>,
    ub: Vec<f64>,
}

fn raw(inst: &Instance) -> Raw {
    let qp = &inst.qp;
    let (n, m) = (qp.n(), qp.m());
    let mut p = vec![0.0; n * n];
    let mut g = vec![0.0; m * n];
    for i in 0..n {
        for j in 0..n {
            p[i * n + j] = qp.p[(i, j)];
        }
    }
    for i in 0..m {
        for j in 0..n {
            g[i * n + j] = qp.g[(i, j)];
        }
    }
    Raw {
        n,
        m,
        p,
        q: qp.q.iter().copied().collect(),
        g,
        h: qp.h.iter().copied().collect(),
        lb: qp.lb.iter().copied().collect(),
        ub: qp.ub.iter().copied().collect(),
    }
}

fn problem(r: &Raw) -> Problem<'_> {
    Problem::new(r.n, r.m, &r.p, &r.q, &r.g, &r.h).with_bounds(&r.lb, &r.ub)
}

fn worst_error(x: &[f64], inst: &Instance) -> f64 {
    inst.x_ref.as_ref().map_or(0.0, |r| relative_error(x, r))
}

fn time_trait(
    insts: &[Instance],
    passes: usize,
    mut make: impl FnMut(&Instance) -> Box<dyn Solver>,
) -> (Stat, f64, f64) {
    let n = insts[0].qp.n();
    let mut iters = 0usize;
    let mut times = Vec::with_capacity(passes * insts.len());
    let mut worst: f64 = 0.0;
    let mut x = DVector::zeros(n);
    for _ in 0..passes {
        let mut s = make(&insts[0]);
        s.solve(&insts[0].qp, &mut x);
        for inst in &insts[1..] {
            let t0 = Instant::now();
            let info = s.solve(black_box(&inst.qp), &mut x);
            times.push(t0.elapsed().as_secs_f64() * 1e6);
            assert_eq!(info.status, fulcrum_core::SolveStatus::Solved);
            iters += info.iterations;
            worst = worst.max(worst_error(x.as_slice(), inst));
        }
    }
    let k = times.len() as f64;
    (stat(&mut times), worst, iters as f64 / k)
}

fn time_raw(insts: &[Instance], passes: usize) -> (Stat, f64, f64) {
    let mut iters = 0usize;
    let raws: Vec<Raw> = insts.iter().map(raw).collect();
    let (n, m) = (raws[0].n, raws[0].m);
    let mut times = Vec::with_capacity(passes * insts.len());
    let mut worst: f64 = 0.0;
    let mut x = vec![0.0; n];
    for _ in 0..passes {
        let mut s = DenseQp::new(n, m, n);
        for (k, r) in raws.iter().enumerate() {
            let prob = problem(r);
            let t0 = Instant::now();
            let info = s.solve(black_box(&prob), &mut x).expect("solve");
            let dt = t0.elapsed().as_secs_f64() * 1e6;
            if k > 0 {
                iters += info.iterations;
                times.push(dt);
                worst = worst.max(worst_error(&x, &insts[k]));
            }
        }
    }
    let k = times.len() as f64;
    (stat(&mut times), worst, iters as f64 / k)
}

fn passes() -> usize {
    std::env::var("FULCRUM_BENCH_PASSES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(200)
}

fn main() {
    let mut ov = Vec::with_capacity(10000);
    for _ in 0..10000 {
        let t0 = Instant::now();
        ov.push(t0.elapsed().as_secs_f64() * 1e6);
    }
    println!(
        "corpus: µs per solve, warm along the file (clock read included: {:.3} µs median)",
        stat(&mut ov).median
    );
    println!(
        "  {:<24} {:>6} {:>8} {:>8} {:>10} {:>6}",
        "solver", "file", "median", "p99", "max relerr", "iters"
    );
    for file in FILES {
        let insts = load(file);
        let rows: Vec<(&str, (Stat, f64, f64))> = vec![
            (
                "dense (Solver trait)",
                time_trait(&insts, passes(), |i| {
                    Box::new(DenseSolver::new(&i.qp, DenseForm::Hessian))
                }),
            ),
            ("dense-qp (raw)", time_raw(&insts, passes())),
            (
                "clarabel (Solver trait)",
                time_trait(&insts, (passes() / 20).max(1), |_| {
                    Box::new(fulcrum_clarabel::ClarabelSolver::new())
                }),
            ),
        ];
        for (name, (s, e, it)) in rows {
            println!(
                "  {:<24} {:>6} {:>8.3} {:>8.3} {:>10.1e} {:>6.2}",
                name, file, s.median, s.p99, e, it
            );
        }
    }
    println!();
    divan::main();
}

fn bench_solver(bencher: Bencher, file: &str, mut s: Box<dyn Solver>) {
    let insts = load(file);
    let mut x = DVector::zeros(insts[0].qp.n());
    for inst in &insts {
        s.solve(&inst.qp, &mut x);
    }
    let mut k = 0;
    bencher.bench_local(|| {
        k = (k + 1) % insts.len();
        s.solve(black_box(&insts[k].qp), &mut x)
    });
}

#[divan::bench(args = FILES, sample_count = 200, sample_size = 100)]
fn dense(bencher: Bencher, file: &str) {
    let qp = load(file)[0].qp.clone();
    bench_solver(
        bencher,
        file,
        Box::new(DenseSolver::new(&qp, DenseForm::Hessian)),
    );
}

#[divan::bench(args = FILES, sample_count = 200, sample_size = 100)]
fn dense_qp_raw(bencher: Bencher, file: &str) {
    let insts = load(file);
    let raws: Vec<Raw> = insts.iter().map(raw).collect();
    let (n, m) = (raws[0].n, raws[0].m);
    let mut s = DenseQp::new(n, m, n);
    let mut x = vec![0.0; n];
    for r in &raws {
        s.solve(&problem(r), &mut x).expect("solve");
    }
    let mut k = 0;
    bencher.bench_local(|| {
        k = (k + 1) % raws.len();
        s.solve(black_box(&problem(&raws[k])), &mut x).is_ok()
    });
}

#[divan::bench(args = FILES, sample_count = 30, sample_size = 10)]
fn clarabel(bencher: Bencher, file: &str) {
    bench_solver(
        bencher,
        file,
        Box::new(fulcrum_clarabel::ClarabelSolver::new()),
    );
}
