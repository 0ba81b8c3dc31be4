//! Warm solve time per instance along each corpus file.
//!
//! `cargo bench -p fulcrum-dense-qp` (plain harness: std::time::Instant, no
//! bench framework, so the crate stays dependency-free). For each file and
//! each way of feeding the problem, the 200-instance sequence is solved
//! `REPS` times from a fresh warm state; instance 0 of each pass is the cold
//! start and is not timed, instances 1..199 are each timed individually (the
//! warm start needs the real sequence, so an instance cannot be repeated in
//! a loop without turning the warm start into "already solved"). Reported:
//! median, p99 and mean over all timed solves, and the lowest of the ten
//! rounds' medians, in µs, including the clock overhead printed first.
#[path = "../tests/common/mod.rs"]
mod common;

use common::{load_corpus, Feed};
use fulcrum_dense_qp::DenseQp;
use std::hint::black_box;
use std::time::Instant;

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i]
}

fn main() {
    let reps: usize = std::env::var("QP_BENCH_REPS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(200);
    // Clock overhead: back-to-back Instant::now().
    let mut ov = Vec::with_capacity(10000);
    for _ in 0..10000 {
        let t0 = Instant::now();
        let t1 = Instant::now();
        ov.push((t1 - t0).as_nanos() as f64 / 1e3);
    }
    ov.sort_by(f64::total_cmp);
    println!(
        "clock overhead median {:.3} us; reps {reps}",
        percentile(&ov, 0.5)
    );
    // (label, feed, cold): a cold row resets the warm start before every
    // timed solve.
    const P_BOUNDS: Feed = Feed {
        bounds_as_rows: false,
        least_squares: false,
    };
    const P_ROWS: Feed = Feed {
        bounds_as_rows: true,
        least_squares: false,
    };
    const LS_BOUNDS: Feed = Feed {
        bounds_as_rows: false,
        least_squares: true,
    };
    let feeds = [
        ("P,q + lb/ub", P_BOUNDS, false),
        ("P,q, bounds as rows", P_ROWS, false),
        ("LS (A,b) + lb/ub", LS_BOUNDS, false),
        ("P,q + lb/ub, COLD", P_BOUNDS, true),
        ("LS (A,b) + lb/ub, COLD", LS_BOUNDS, true),
    ];
    // QP_BENCH_HOT=1: copy each instance into one reused buffer before its
    // (timed) solve, so the data is in cache as when the caller has just
    // built it; by default each solve reads its instance where it was
    // loaded, mostly from L2.
    let hot = std::env::var_os("QP_BENCH_HOT").is_some();
    println!(
        "data: {}",
        if hot {
            "hot (staged in one buffer)"
        } else {
            "as loaded"
        }
    );
    // QP_BENCH_FILE=rigid (say) restricts the run to matching files.
    let only = std::env::var("QP_BENCH_FILE").unwrap_or_default();
    for file in ["slu_instances.json", "rigid_instances.json"] {
        if !file.contains(only.as_str()) {
            continue;
        }
        let insts = load_corpus(file);
        let (n, m, r) = (insts[0].n, insts[0].m, insts[0].r_ls);
        println!("{file}: {} instances, n={n}, m={m}", insts.len());
        println!(
            "  {:<24}{:>10}{:>10}{:>10}{:>12}{:>8}",
            "feed", "median us", "p99 us", "mean us", "best-round", "iters"
        );
        let all: Vec<Vec<_>> = feeds
            .iter()
            .map(|(_, feed, _)| insts.iter().map(|i| i.problem(*feed)).collect())
            .collect();
        let mut qps: Vec<DenseQp> = feeds.iter().map(|_| DenseQp::new(n, m, r)).collect();
        let mut x = vec![0.0; n];
        let mut stage = insts[0].clone();
        let mut times: Vec<Vec<f64>> = vec![Vec::with_capacity(reps * insts.len()); feeds.len()];
        let mut round_medians: Vec<Vec<f64>> = vec![Vec::new(); feeds.len()];
        let mut iters = vec![0usize; feeds.len()];
        // Rounds interleave the feeds so that a slow spell of the (shared,
        // virtualised) machine hits all of them alike; round 0 only warms up
        // caches and clock frequency and is not recorded.
        let rounds = 10;
        for round in 0..=rounds {
            for (f, probs) in all.iter().enumerate() {
                let qp = &mut qps[f];
                let mut this_round = Vec::with_capacity(reps / rounds * probs.len());
                for _ in 0..(reps / rounds).max(1) {
                    qp.reset_warm_start();
                    qp.solve(&probs[0], &mut x).unwrap();
                    for (t, prob) in probs.iter().enumerate().skip(1) {
                        if hot {
                            // The caller has just written this tick's data.
                            stage.fill(&insts[t], feeds[f].1);
                        }
                        let staged;
                        let prob = if hot {
                            staged = stage.problem(feeds[f].1);
                            &staged
                        } else {
                            prob
                        };
                        if feeds[f].2 {
                            qp.reset_warm_start();
                        }
                        let t0 = Instant::now();
                        let info = qp.solve(black_box(prob), black_box(&mut x));
                        let t1 = Instant::now();
                        let it = info.unwrap().iterations;
                        if round > 0 {
                            iters[f] += it;
                            this_round.push((t1 - t0).as_nanos() as f64 / 1e3);
                        }
                    }
                }
                if round > 0 {
                    times[f].extend_from_slice(&this_round);
                    this_round.sort_by(f64::total_cmp);
                    round_medians[f].push(percentile(&this_round, 0.5));
                }
            }
        }
        for (f, (label, _, _)) in feeds.iter().enumerate() {
            let t = &mut times[f];
            let mean = t.iter().sum::<f64>() / t.len() as f64;
            t.sort_by(f64::total_cmp);
            let best = round_medians[f]
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min);
            println!(
                "  {:<24}{:>10.3}{:>10.3}{:>10.3}{:>12.3}{:>8.2}",
                label,
                percentile(t, 0.5),
                percentile(t, 0.99),
                mean,
                best,
                iters[f] as f64 / t.len() as f64
            );
        }
    }
}
