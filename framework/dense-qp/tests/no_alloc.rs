//! `DenseQp::solve` never touches the heap: a counting global allocator
//! (this file's own test binary, so nothing else shares it) sees zero
//! allocations over warm corpus sequences after the first solve — in all
//! four ways of feeding the problems — and over error returns too.
mod common;

use common::{load_corpus, FEEDS};
use fulcrum_dense_qp::{DenseQp, Problem, QpError};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    // Count only on the thread under test: the test harness may allocate on
    // its own threads meanwhile. (A const-initialised Cell needs no
    // destructor and no allocation, so it is safe to use in the allocator.)
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn note() {
    if COUNTING.with(Cell::get) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: forwards to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn counted<R>(f: impl FnOnce() -> R) -> (R, usize) {
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    COUNTING.with(|c| c.set(true));
    let r = f();
    COUNTING.with(|c| c.set(false));
    (r, ALLOCATIONS.load(Ordering::Relaxed) - before)
}

#[test]
fn solve_performs_no_heap_allocation() {
    // The counter itself works.
    let (_, n) = counted(|| std::hint::black_box(vec![1u8; 10]));
    assert_eq!(n, 1, "the counting allocator does not count");

    // The corpus is part of the repository: `load_corpus` fails on a missing file, so
    // this part always runs (it used to print "SKIP" and go on without the corpus).
    for file in ["slu_instances.json", "rigid_instances.json"] {
        let insts = load_corpus(file);
        assert_eq!(insts.len(), 200, "{file}");
        let (n, m, r) = (insts[0].n, insts[0].m, insts[0].r_ls);
        for feed in FEEDS {
            let probs: Vec<Problem> = insts.iter().map(|i| i.problem(feed)).collect();
            let mut qp = DenseQp::new(n, m, r);
            let mut x = vec![0.0; n];
            qp.solve(&probs[0], &mut x).unwrap();
            let (ok, allocs) = counted(|| {
                let mut ok = 0;
                for prob in &probs[1..] {
                    ok += qp.solve(prob, &mut x).is_ok() as usize;
                }
                // A cold restart, and the active-set iterator.
                qp.reset_warm_start();
                ok += qp.solve(&probs[0], &mut x).is_ok() as usize;
                std::hint::black_box(qp.active_set().count());
                ok
            });
            assert_eq!(ok, probs.len(), "{file} {feed:?}");
            assert_eq!(allocs, 0, "{file} {feed:?}: {allocs} allocations in solve");
        }
    }

    // Error returns do not allocate either (an infeasible problem found
    // after iterating, a capacity error, a non-convex Hessian).
    let p = [1.0, 0.0, 0.0, 1.0];
    let q = [-1.0, -1.0];
    let g = [1.0, 1.0, -1.0, -1.0];
    let h = [1.0, 0.0];
    let bad_p = [1.0, 2.0, 2.0, 1.0];
    let mut qp = DenseQp::new(2, 2, 0);
    let mut x = [0.0; 2];
    let (results, allocs) = counted(|| {
        [
            qp.solve(&Problem::new(2, 2, &p, &q, &g, &h), &mut x).err(),
            qp.solve(&Problem::new(2, 2, &p, &q, &g, &[1.0, -3.0]), &mut x)
                .err(),
            qp.solve(
                &Problem::new(3, 0, &[0.0; 9], &[0.0; 3], &[], &[]),
                &mut [0.0; 3],
            )
            .err(),
            qp.solve(&Problem::new(2, 0, &bad_p, &q, &[], &[]), &mut x)
                .err(),
        ]
    });
    assert!(matches!(results[0], Some(QpError::Infeasible { .. })));
    assert!(results[1].is_none());
    assert!(matches!(results[2], Some(QpError::Capacity { .. })));
    assert!(matches!(results[3], Some(QpError::NotConvex { .. })));
    assert_eq!(allocs, 0, "{allocs} allocations on error paths");
}
