//! Real-time tests on a machine that is not a real-time machine.
//!
//! A test over the emulated Dynamixel bus runs the servo at 1 kHz on the wall clock, with
//! every watchdog of the shipped scene on. On a shared two-core machine the servo thread
//! can go unscheduled for tens of milliseconds (measured on a CI machine: servo lateness
//! p99 36-40 ms, max 44 ms), which the watchdogs rightly call a fault on a robot. These
//! tests do not switch the watchdogs off: they measure the scheduling jitter the test
//! sees and size the time-outs from it ([`Jitter::timeouts`]), and a run that still faults
//! for timing is accepted only when its own measured lateness explains the fault, in which
//! case it is run again with time-outs sized from that lateness ([`run_sized`]). A fault
//! the jitter does not explain fails the test.

use std::time::{Duration, Instant};

/// The SCHED_FIFO priority the shipped scenes give their servo (`[runtime] servo_priority`).
pub const SERVO_PRIORITY: i32 = 90;

/// The scheduling jitter of a 1 kHz loop on this machine, as the servo sees it.
#[derive(Clone, Copy, Debug)]
pub struct Jitter {
    /// Largest lateness of a wake-up against its deadline.
    pub max: Duration,
    /// Whether the probe ran at SCHED_FIFO [`SERVO_PRIORITY`] (as the servo will).
    pub fifo: bool,
}

/// Time-outs of the servo's watchdogs for a run on a machine with some jitter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Timeouts {
    /// `[servo] silent_timeout`, s.
    pub silent_timeout: f64,
    /// `[servo] overruns_to_fault`.
    pub overruns_to_fault: u64,
}

/// The shipped scene's values, the floor of every sizing.
pub const SCENE_TIMEOUTS: Timeouts = Timeouts {
    silent_timeout: 0.020,
    overruns_to_fault: 25,
};

impl Jitter {
    /// Watchdog time-outs that a stall of this machine's size does not trip: the shipped
    /// values, or three times the worst stall seen (plus the 5 ms read time-out of the
    /// Dynamixel backend for the silence), whichever is larger.
    pub fn timeouts(&self) -> Timeouts {
        timeouts_for(self.max.as_secs_f64())
    }
}

/// [`Jitter::timeouts`] for a worst lateness of `max_late` s.
pub fn timeouts_for(max_late: f64) -> Timeouts {
    let stall = 3.0 * max_late;
    Timeouts {
        silent_timeout: SCENE_TIMEOUTS.silent_timeout.max(stall + 0.005),
        overruns_to_fault: SCENE_TIMEOUTS
            .overruns_to_fault
            .max((stall / 1e-3).ceil() as u64 + 5),
    }
}

/// Measures the jitter for `probe`: a thread at the servo's priority (where the machine
/// grants it) wakes every millisecond on absolute deadlines, sleeping and then spinning
/// the last 100 µs as the servo's clock does, and keeps the worst lateness.
pub fn measure_jitter(probe: Duration) -> Jitter {
    std::thread::spawn(move || {
        let fifo = set_fifo(SERVO_PRIORITY);
        let start = Instant::now();
        let mut worst = Duration::ZERO;
        let mut k = 0u32;
        while start.elapsed() < probe {
            k += 1;
            let target = start + Duration::from_millis(u64::from(k));
            loop {
                let now = Instant::now();
                if now >= target {
                    worst = worst.max(now - target);
                    break;
                }
                let left = target - now;
                if left > Duration::from_micros(150) {
                    std::thread::sleep(left - Duration::from_micros(100));
                } else {
                    std::hint::spin_loop();
                }
            }
            // Re-phase after a stall, as the servo does.
            let behind = start.elapsed().as_millis() as u32;
            k = k.max(behind);
        }
        Jitter { max: worst, fifo }
    })
    .join()
    .expect("jitter probe")
}

fn set_fifo(priority: i32) -> bool {
    // SAFETY: sched_param is plain data; pthread_self is the calling thread.
    unsafe {
        let param = libc::sched_param {
            sched_priority: priority,
        };
        libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) == 0
    }
}

const SILENT_LINE: &str = "silent_timeout = \"20 ms\"";
const OVERRUNS_LINE: &str = "overruns_to_fault = 25";

/// The shipped scene's servo time-outs replaced by `t` (the scene must hold both lines
/// exactly as tasks/suture_slu_dynamixel.toml has them).
pub fn with_timeouts(scene: &str, t: Timeouts) -> String {
    assert!(
        has_setting(scene, SILENT_LINE) && has_setting(scene, OVERRUNS_LINE),
        "the scene's servo time-outs changed"
    );
    with_default_timeouts(scene, t)
}

/// As [`with_timeouts`] for the lines still at the shipped values: a test that sets a
/// time-out of its own (the silence or overrun test) keeps it.
pub fn with_default_timeouts(scene: &str, t: Timeouts) -> String {
    let silent = format!("silent_timeout = \"{} ms\"", t.silent_timeout * 1e3);
    let overruns = format!("overruns_to_fault = {}", t.overruns_to_fault);
    let lines: Vec<String> = scene
        .lines()
        .map(|line| {
            let (setting, comment) = split_comment(line);
            match setting.trim() {
                SILENT_LINE => format!("{silent}{comment}"),
                OVERRUNS_LINE => format!("{overruns}{comment}"),
                _ => line.to_string(),
            }
        })
        .collect();
    lines.join("\n") + "\n"
}

/// Whether a line of `scene` is `setting`, whatever its comment.
fn has_setting(scene: &str, setting: &str) -> bool {
    scene.lines().any(|l| split_comment(l).0.trim() == setting)
}

/// A TOML line's setting and its comment (` # ...`, with the spaces before it; empty when
/// none). Only the servo's time-out lines are asked, whose values hold no `#`.
fn split_comment(line: &str) -> (&str, &str) {
    match line.find('#') {
        Some(i) => {
            let start = line[..i].trim_end().len();
            (&line[..start], &line[start..])
        }
        None => (line, ""),
    }
}

/// The worst stall of the servo a run reports in its summary.json (`loops`), s: the
/// larger of its wake-up lateness and how far behind its deadline a cycle ended.
pub fn servo_lateness_max(summary: &serde_json::Value) -> Option<f64> {
    let servo = summary["loops"]
        .as_array()?
        .iter()
        .find(|l| l["loop"] == "servo")?;
    let late = servo["lateness_us"]["max"].as_f64()?;
    let behind = servo["behind_max_us"].as_f64()?;
    Some(late.max(behind) * 1e-6)
}

/// The overrun watchdog's streak at its fault ("... overran its 1.0 ms period 25 cycles
/// in a row ..."), if that is the run's fault.
pub fn overrun_streak(summary: &serde_json::Value) -> Option<u64> {
    let msg = summary["fault"]["message"].as_str()?;
    let before = msg
        .split(" cycles in a row")
        .next()
        .filter(|b| b.len() < msg.len())?;
    before.rsplit(' ').next()?.parse().ok()
}

/// Whether a run's fault is one of the two timing watchdogs (silence, overruns).
pub fn is_timing_fault(summary: &serde_json::Value) -> bool {
    let msg = summary["fault"]["message"].as_str().unwrap_or("");
    msg.contains(" silent for ") || msg.contains("the servo loop overran")
}

/// Runs `attempt(timeouts)` with time-outs sized from a 300 ms jitter probe; while it
/// FAULTs for timing and the stalls measured during that run explain it (the time-outs
/// were smaller than what those stalls ask for), runs it again with time-outs sized from
/// them, three attempts in all. `attempt` returns the run's summary and the longest stall
/// measured outside the run (the emulated bus's, s; 0 when there is none); the run's own
/// is its servo's in the summary. Returns the last summary and the time-outs it ran with;
/// a timing fault the stalls do not explain is returned as is, for the test's assertions
/// to report.
pub fn run_sized(
    mut attempt: impl FnMut(Timeouts) -> (serde_json::Value, f64),
) -> (serde_json::Value, Timeouts) {
    let jitter = measure_jitter(Duration::from_millis(300));
    let mut t = jitter.timeouts();
    for _ in 0..2 {
        let (s, outside) = attempt(t);
        if s["ended"] != "fault" || !is_timing_fault(&s) {
            return (s, t);
        }
        let stall = servo_lateness_max(&s).unwrap_or(0.0).max(outside);
        let mut needed = timeouts_for(stall);
        // A run of slow cycles (another process on the cores) re-aligns each missed
        // deadline, so no single lateness shows it; the streak the watchdog counted does.
        if let Some(streak) = overrun_streak(&s) {
            needed.overruns_to_fault = needed.overruns_to_fault.max(2 * streak);
        }
        if needed.silent_timeout <= t.silent_timeout
            && needed.overruns_to_fault <= t.overruns_to_fault
        {
            // The time-outs already covered the stalls this run saw: a real fault.
            return (s, t);
        }
        eprintln!(
            "timing fault on a jittery machine (probe: {:?} max, SCHED_FIFO {}; stalls in \
             the run: {:.1} ms): {}; again with {:?}",
            jitter.max,
            jitter.fifo,
            stall * 1e3,
            s["fault"]["message"],
            needed
        );
        t = Timeouts {
            silent_timeout: needed.silent_timeout.max(t.silent_timeout),
            overruns_to_fault: needed.overruns_to_fault.max(t.overruns_to_fault),
        };
    }
    (attempt(t).0, t)
}

/// The real-time contract on a machine that may preempt a solve: every one of `ticks`
/// optimizer ticks ran and was solved, except those pushed past the solve budget (held,
/// and counted as `over_budget`); nothing infeasible or failed, and over budget stays the
/// exception (the machine, not the solver).
pub fn assert_every_tick_ran(s: &serde_json::Value, ticks: u64) {
    let c = &s["status_counts"];
    let n = |k: &str| c[k].as_u64().unwrap_or(0);
    assert_eq!(s["ticks_run"], ticks, "{c}");
    assert_eq!(n("solved") + n("over_budget"), ticks, "{c}");
    assert!(n("solved") >= ticks / 2, "{c}");
}

/// [`assert_every_tick_ran`], and the run's trajectory (`csv`, trajectory.csv) agrees with
/// its summary: one row per tick run and the final state, no tick lost or logged twice,
/// and each status counted in the rows as in `status_counts` (an over-budget tick is a
/// held row that says `over_budget`, never a missing one).
pub fn assert_every_tick_logged(s: &serde_json::Value, csv: &str, ticks: u64) {
    assert_every_tick_ran(s, ticks);
    assert_rows_match_the_summary(s, csv, ticks);
}

/// The trajectory of a run that ran `ticks` ticks agrees with its summary (as in
/// [`assert_every_tick_logged`], whatever the statuses).
pub fn assert_rows_match_the_summary(s: &serde_json::Value, csv: &str, ticks: u64) {
    assert_eq!(s["ticks_run"], ticks, "{}", s["status_counts"]);
    let statuses = crate::csv_text_column(csv, "status");
    let (last, rows) = statuses.split_last().expect("trajectory.csv has no rows");
    assert_eq!(last, "final", "the last row is not the final state");
    assert_eq!(rows.len() as u64, ticks, "rows of trajectory.csv");
    let mut counted = std::collections::BTreeMap::<&str, u64>::new();
    for r in rows {
        *counted.entry(r.as_str()).or_default() += 1;
    }
    let c = s["status_counts"].as_object().expect("status_counts");
    for (k, v) in c {
        let n = v.as_u64().unwrap_or(0);
        assert_eq!(
            counted.get(k.as_str()).copied().unwrap_or(0),
            n,
            "`{k}`: {n} in status_counts, rows {counted:?}"
        );
    }
    for (k, n) in &counted {
        assert_eq!(
            c.get(*k).and_then(serde_json::Value::as_u64).unwrap_or(0),
            *n,
            "`{k}`: {n} rows, status_counts {}",
            s["status_counts"]
        );
    }
    // Wall-clock times, one per row, never going back.
    let t = crate::csv_column(csv, "t");
    assert!(t.windows(2).all(|w| w[1] >= w[0]), "t goes back");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_overrun_streak_is_read_from_the_fault_message() {
        let s = serde_json::json!({"fault": {"message": "the servo loop overran its 1.0 ms \
            period 25 cycles in a row (the last ended 2.44 ms after its start)"}});
        assert_eq!(overrun_streak(&s), Some(25));
        let silent = serde_json::json!({"fault": {"message": "joint 3 silent for 23.8 ms"}});
        assert_eq!(overrun_streak(&silent), None);
        assert_eq!(overrun_streak(&serde_json::json!({})), None);
    }

    #[test]
    fn the_time_outs_are_set_with_or_without_a_comment_and_only_at_the_defaults() {
        let t = Timeouts {
            silent_timeout: 0.05,
            overruns_to_fault: 60,
        };
        let scene = "[servo]\nsilent_timeout = \"20 ms\"\noverruns_to_fault = 25      # in a row\n";
        let out = with_timeouts(scene, t);
        assert!(out.contains("silent_timeout = \"50 ms\"\n"), "{out}");
        assert!(
            out.contains("overruns_to_fault = 60      # in a row\n"),
            "{out}"
        );
        let bare = with_timeouts("silent_timeout = \"20 ms\"\noverruns_to_fault = 25", t);
        assert!(bare.contains("overruns_to_fault = 60\n"), "{bare}");
        let own = with_default_timeouts("overruns_to_fault = 250\n", t);
        assert_eq!(own, "overruns_to_fault = 250\n");
    }
}
