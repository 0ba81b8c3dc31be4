//! (a) The optimizer tick of the two reference scenes, along their own trajectories.
//!
//! `cargo bench -p fulcrum-bench --bench tick` (after `cargo build --release --workspace`:
//! the plugins are loaded from `target/release`). First a table of the per-tick parts as
//! `TickOutcome` reports them (kinematics, assembly, solve) and the whole tick timed
//! around `Controller::tick`, median / p99 over `FULCRUM_BENCH_TICKS` ticks (default 5000,
//! after 200 untimed); then divan times the whole tick (one iteration = one tick and one
//! integration step; the scene restarts from its start state after its 90 s).

use divan::Bencher;
use fulcrum_bench::{breakdown, print_header, print_row, scene_path, Sim};

const SCENES: &[&str] = &["suture_slu", "suture_rigid", "panda_port"];

fn ticks() -> usize {
    std::env::var("FULCRUM_BENCH_TICKS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(5000)
}

fn main() {
    print_header("optimizer tick");
    for scene in SCENES {
        for solver in ["dense", "clarabel"] {
            let path = scene_path(&format!("tasks/{scene}.toml"));
            let mut sim = Sim::new(&path, Some(solver)).unwrap_or_else(|e| panic!("{e}"));
            let n = if solver == "dense" {
                ticks()
            } else {
                ticks().min(1000)
            };
            let b = breakdown(&mut sim, 200, n);
            print_row(&format!("{scene} ({solver})"), &b);
        }
    }
    println!();
    divan::main();
}

#[divan::bench(args = SCENES, sample_count = 100, sample_size = 50)]
fn tick_dense(bencher: Bencher, scene: &str) {
    let mut sim = Sim::new(&scene_path(&format!("tasks/{scene}.toml")), Some("dense")).unwrap();
    for _ in 0..200 {
        sim.step();
    }
    bencher.bench_local(|| sim.step());
}

#[divan::bench(args = SCENES, sample_count = 30, sample_size = 10)]
fn tick_clarabel(bencher: Bencher, scene: &str) {
    let mut sim = Sim::new(
        &scene_path(&format!("tasks/{scene}.toml")),
        Some("clarabel"),
    )
    .unwrap();
    for _ in 0..20 {
        sim.step();
    }
    bencher.bench_local(|| sim.step());
}
