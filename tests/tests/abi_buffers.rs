//! The host resets the buffers it hands a plugin before each call (docs/plugin-abi.md, "The
//! four kinds"): a robot's Jacobians are zeroed before each `evaluate`; a task's rows are
//! zeroed, its weights set to 1 and its bounds to ±∞ before each `update`. A plugin may
//! then write only its non-zeros. Two fixtures (tests/fixtures) check it from the inside:
//! `panicky` with `panic_in = "zeroed"` refuses a Jacobian that still holds what its last
//! call wrote, and `dirty_task` counts the entries of its rows that were not reset (its
//! output `dirty`), then fills them all with junk for the next call to find.

use fulcrum_core::SolveStatus;
use fulcrum_tests::{build_text, fixture_dir, lib_name};
use nalgebra::DVector;

#[test]
fn every_buffer_a_plugin_is_handed_was_reset_before_the_call() {
    let robot = fixture_dir().join(lib_name("fixture_panicky"));
    let task = fixture_dir().join(lib_name("fulcrum_task_dirty"));
    let text = format!(
        r#"
[[robot]]
plugin = "{}"
parameters = {{ panic_in = "zeroed" }}
[optimizer]
duration = "1 s"
[[task]]
name = "dirty"
plugin = "{}"
[[task]]
plugin = "twist"
parameters = {{ linear = ["10 mm/s", "0 mm/s", "0 mm/s"], weight_angular = 0 }}
[[task]]
plugin = "min_motion"
"#,
        robot.display(),
        task.display()
    );
    let mut b = build_text("abi_buffers", &text).unwrap();
    let mut q = b.start.clone();
    b.controller.start(&q).unwrap();
    let dirty = b
        .controller
        .tasks()
        .iter()
        .position(|t| t.name == "dirty")
        .expect("the dirty task");
    let mut sdot = DVector::zeros(q.len());
    let dt = 0.01;
    for k in 0..20u64 {
        let o = b
            .controller
            .tick(&q, k as f64 * dt, k, &mut sdot)
            .unwrap_or_else(|e| panic!("tick {k}: {e}"));
        // A Jacobian left as the last call wrote it makes the robot's evaluate fail: the
        // tick would not be solved.
        assert_eq!(o.status, SolveStatus::Solved, "tick {k}: {}", o.detail);
        let out = &b.controller.task_rows()[dirty].outputs;
        assert_eq!(
            out[0], 0.0,
            "tick {k}: {} of the dirty task's {} row entries were not reset before its update",
            out[0], out[1]
        );
        // A, G, C: 2 + 2 + 3 rows × 1 joint; b, w, h: 2 each; d: 3; lower, upper: 1 each.
        assert_eq!(out[1], 18.0, "tick {k}: entries checked");
        for (qi, v) in q.iter_mut().zip(sdot.iter()) {
            *qi += v * dt;
        }
    }
    // The junk never bound: the robot went on at the twist's 10 mm/s, 2 mm in 20 ticks
    // (less 1e-6 of it traded to the minimal-motion task's weight: 2.0e-9 m measured).
    assert!((q[0] - 0.2 * 0.01).abs() < 2e-8, "x = {}", q[0]);
}
