//! The writer's memory does not grow with the run: the heap held after a million ticks is
//! the heap held after a thousand (counted by a global allocator that tracks the bytes
//! live; this test is alone in its binary so that nothing else allocates meanwhile).

use std::alloc::{GlobalAlloc, Layout as AllocLayout, System};
use std::path::Path;
use std::sync::atomic::{AtomicIsize, Ordering};

use fulcrum_log::{Layout, RunLog, TickLog};

struct Counting;

static LIVE: AtomicIsize = AtomicIsize::new(0);

// SAFETY: every call is passed on to the system allocator unchanged; only counted.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: AllocLayout) -> *mut u8 {
        LIVE.fetch_add(l.size() as isize, Ordering::Relaxed);
        // SAFETY: the caller's contract, passed on.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: AllocLayout) {
        LIVE.fetch_sub(l.size() as isize, Ordering::Relaxed);
        // SAFETY: the caller's contract, passed on.
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: AllocLayout, new: usize) -> *mut u8 {
        LIVE.fetch_add(new as isize - l.size() as isize, Ordering::Relaxed);
        // SAFETY: the caller's contract, passed on.
        unsafe { System.realloc(p, l, new) }
    }
}

#[global_allocator]
static A: Counting = Counting;

fn live() -> isize {
    LIVE.load(Ordering::Relaxed)
}

/// The heap after `marks` ticks each (7 messages a tick), with the log in `path`.
fn heap_after(marks: &[u64], path: &Path) -> Vec<isize> {
    let layout = Layout {
        joints: (0..8).map(|j| format!("q{j}")).collect(),
        outputs: vec!["suture.drift".into(), "suture.angle".into()],
        active_tasks: vec!["suture".into()],
        joint_units: vec!["m".into(); 8],
        measured: true,
        scene: "heap".into(),
        ticks: 0,
        dt: 0.01,
        suture: None,
        setup: Default::default(),
    };
    // (Allocated before the count starts.)
    let mut at = Vec::with_capacity(4);
    let before = live();
    let mut log = RunLog::create(path, layout).unwrap();
    let q = [0.125; 8];
    let last = *marks.last().unwrap();
    for i in 0..last {
        let t = i as f64 * 0.01;
        log.state(t, if i % 2 == 0 { "ENABLED" } else { "DISABLED" }, "")
            .unwrap();
        log.tick(&TickLog {
            t,
            tick: i,
            commanded: &q,
            rates: &q,
            measured: Some(&q),
            gripper: [t, 0.0, 1.0],
            drift: [1e-9, 0.0, 0.0],
            rotation: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            gripper_measured: Some(([t, 0.0, 1.0], [1e-9, 0.0, 0.0])),
            rotation_measured: Some([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]),
            status: "solved",
            active_rows: 3,
            task_active: &[3],
            solve_us: 12.5,
            levels_reached: 1,
            level_residuals: &[0.25],
            outputs: &[1e-9, 0.5],
            suture: None,
            suture_measured: None,
        })
        .unwrap();
        if i % 1000 == 999 {
            log.input(
                t,
                i,
                &fulcrum_log::Command {
                    twist: &[0.1; 6],
                    frame: "world",
                    clutch: false,
                    deadman: true,
                    tool: None,
                },
            )
            .unwrap();
        }
        if marks.contains(&(i + 1)) {
            at.push(live() - before);
        }
    }
    log.finish().unwrap();
    eprintln!("writer heap after {marks:?} ticks (7 messages a tick): {at:?} bytes");
    at
}

fn log_file(name: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!(
        "fulcrum-log-heap-{}-{name}.mcap",
        std::process::id()
    ))
}

/// 100,000 ticks in the test run (≈ 8 s in a debug build); the million of the figure in
/// docs/runtime.md is `the_writers_heap_is_the_same_after_a_million_ticks` (ignored: 80 s).
#[test]
fn the_writers_heap_is_the_same_after_a_hundred_thousand_ticks_as_after_a_thousand() {
    let path = log_file("1e5");
    let at = heap_after(&[1_000, 10_000, 100_000], &path);
    let _ = std::fs::remove_file(&path);
    assert!(at[0] > 0 && at[0] < 64 * 1024, "{at:?}");
    assert!(at.iter().all(|&b| b == at[0]), "the heap grew: {at:?}");
}

#[test]
#[ignore]
fn the_writers_heap_is_the_same_after_a_million_ticks() {
    let path = log_file("1e6");
    let at = heap_after(&[1_000, 10_000, 100_000, 1_000_000], &path);
    let _ = std::fs::remove_file(&path);
    assert!(at.iter().all(|&b| b == at[0]), "the heap grew: {at:?}");
}
