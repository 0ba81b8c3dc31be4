//! Zero heap allocations per tick in steady state: the optimizer tick of the reference
//! suturing scene with the dense solver (chain through the robot plugins, every task plugin
//! through the ABI, assembly, solve, the independent row check) and the servo tick over the
//! sim_motor backend plugin, counted by a global allocator after a few warm-up ticks.
//!
//! The count is per thread (tests run in parallel) and covers the host's side: a plugin is
//! a separate Rust library with its own standard library, whose allocations go to its own
//! (system) allocator and are not seen here. The shipped plugins allocate only in
//! `create`, `setup`/`configure` and on errors.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use fulcrum_runtime::{Gains, Segment, Servo, ServoConfig};
use fulcrum_tests::{build_text, repo_root};
use nalgebra::DVector;

struct Counting;

thread_local! {
    // Const-initialized: reading it never allocates (no recursion into the allocator).
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

fn allocs() -> u64 {
    ALLOCS.with(|c| c.get())
}

// SAFETY: forwards to the system allocator, only counting.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.with(|c| c.set(c.get() + 1));
        System.alloc(layout)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.with(|c| c.set(c.get() + 1));
        System.realloc(ptr, layout, new_size)
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn scene_text(solver: &str) -> String {
    std::fs::read_to_string(repo_root().join("tasks/suture_slu.toml"))
        .unwrap()
        .replace("solver = \"auto\"", &format!("solver = \"{solver}\""))
}

fn count_ticks(solver: &str, ticks: u64) -> u64 {
    let mut b = build_text(&format!("noalloc_{solver}"), &scene_text(solver)).unwrap();
    let mut q = b.start.clone();
    b.controller.start(&q).unwrap();
    let mut sdot = DVector::zeros(q.len());
    let dt = 0.01;
    let mut step = |k: u64, q: &mut Vec<f64>, sdot: &mut DVector<f64>| {
        let o = b.controller.tick(q, k as f64 * dt, k, sdot).unwrap();
        assert_eq!(o.status, fulcrum_core::SolveStatus::Solved);
        for (qi, v) in q.iter_mut().zip(sdot.iter()) {
            *qi += v * dt;
        }
    };
    for k in 0..10 {
        step(k, &mut q, &mut sdot);
    }
    let before = allocs();
    for k in 10..10 + ticks {
        step(k, &mut q, &mut sdot);
    }
    allocs() - before
}

#[test]
fn the_optimizer_tick_allocates_nothing_with_the_dense_solver() {
    let n = count_ticks("dense", 500);
    assert_eq!(n, 0, "{n} allocations in 500 optimizer ticks");
}

/// Not a promise of zero (clarabel is a third-party interior-point solver), but the figure
/// docs/engine.md gives: one allocation per optimizer tick, clarabel's own (its solve
/// starts a timer, `Timers::start_as_current`, which allocates); everything of ours on
/// that path allocates nothing, as on the dense path. A change either way fails here, to
/// be measured and said in the docs (the test used to print the figure and assert nothing).
#[test]
fn clarabel_allocates_once_per_tick_its_timers() {
    let n = count_ticks("clarabel", 100);
    println!(
        "clarabel path: {} allocations per optimizer tick",
        n as f64 / 100.0
    );
    assert_eq!(
        n, 100,
        "{n} allocations in 100 clarabel ticks (docs/engine.md: one per tick)"
    );
}

#[test]
fn the_servo_tick_allocates_nothing_over_the_sim_motor_plugin() {
    let text = std::fs::read_to_string(repo_root().join("tasks/suture_slu_servo.toml")).unwrap();
    let b = build_text("noalloc_servo", &text).unwrap();
    let chain = b.controller.chain();
    let n = chain.dof();
    let config = ServoConfig {
        dt: 1e-3,
        names: chain.joints().iter().map(|j| j.name.clone()).collect(),
        motions: chain.joints().iter().map(|j| j.motion).collect(),
        gains: vec![
            Gains {
                kp: 470.0,
                ki: 9400.0,
                kd: 2.35,
                kff: 2.35
            };
            n
        ],
        effort_limit: vec![12.0; n],
        lower: chain.joints().iter().map(|j| j.lower).collect(),
        upper: chain.joints().iter().map(|j| j.upper).collect(),
        tracking_tolerance: vec![0.1; n],
        max_jump: vec![0.1; n],
        silent_hold_cycles: 3,
        silent_timeout: 0.02,
        frozen_timeout: 0.05,
    };
    let backend = b
        .backends
        .into_iter()
        .next()
        .and_then(|x| x.backend)
        .unwrap();
    let mut servo = Servo::new(backend, config).unwrap();
    servo.activate(0.0).unwrap();
    let mut seg = Segment::hold(&b.start, 0.0, 10.0);
    seg.sdot[5] = 1f64.to_radians();
    seg.sdot[7] = 1f64.to_radians();
    for k in 0..10 {
        servo.step(k as f64 * 1e-3, &seg);
    }
    let before = allocs();
    for k in 10..2010 {
        servo.step(k as f64 * 1e-3, &seg);
    }
    let n_alloc = allocs() - before;
    assert_eq!(servo.state(), fulcrum_runtime::OperatingState::Enabled);
    assert_eq!(n_alloc, 0, "{n_alloc} allocations in 2000 servo ticks");
}
