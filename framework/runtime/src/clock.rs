//! One clock trait handed to every loop, and per-loop timing statistics.
//!
//! - [`VirtualClock`]: lockstep mode. Time is a tick counter the runner advances; waiting
//!   returns at once. Runs are deterministic and as fast as the CPU allows.
//! - [`WallClock`]: real-time mode. Absolute deadlines on the monotonic clock (no drift from
//!   accumulated sleeps); lateness is measured against each deadline.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// Time source of the loops. Times are seconds since the start of the run.
pub trait Clock: Send + Sync {
    /// Now, s.
    fn now(&self) -> f64;
    /// Blocks until `deadline` (s); returns how late it woke, s (0 when on time or virtual).
    fn wait_until(&self, deadline: f64) -> f64;
    /// True for virtual (lockstep) time.
    fn is_virtual(&self) -> bool;
}

/// Lockstep time: set by the runner, never sleeps.
#[derive(Default)]
pub struct VirtualClock {
    bits: AtomicU64,
}

impl VirtualClock {
    /// A clock at t = 0.
    pub fn new() -> Self {
        Self::default()
    }
    /// Moves time to `t`.
    pub fn set(&self, t: f64) {
        self.bits.store(t.to_bits(), Ordering::Release);
    }
}

impl Clock for VirtualClock {
    fn now(&self) -> f64 {
        f64::from_bits(self.bits.load(Ordering::Acquire))
    }
    fn wait_until(&self, _deadline: f64) -> f64 {
        0.0
    }
    fn is_virtual(&self) -> bool {
        true
    }
}

/// Wall-clock time with absolute deadlines.
pub struct WallClock {
    start: Instant,
}

impl WallClock {
    /// A clock whose zero is now.
    pub fn new() -> Self {
        WallClock {
            start: Instant::now(),
        }
    }
}

impl Default for WallClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for WallClock {
    fn now(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }
    fn wait_until(&self, deadline: f64) -> f64 {
        let target = self.start + Duration::from_secs_f64(deadline.max(0.0));
        // Sleep to within ~100 µs of the deadline, then spin: thread::sleep alone wakes
        // 50-100 µs late on a stock kernel, too coarse for a 1 kHz loop.
        loop {
            let now = Instant::now();
            if now >= target {
                return (now - target).as_secs_f64();
            }
            let left = target - now;
            if left > Duration::from_micros(150) {
                std::thread::sleep(left - Duration::from_micros(100));
            } else {
                std::hint::spin_loop();
            }
        }
    }
    fn is_virtual(&self) -> bool {
        false
    }
}

/// Timing statistics of one loop: lateness of each wake-up against its deadline, and
/// overruns (a cycle whose work ended after the next deadline). Preallocated; recording
/// does not allocate until the capacity is reached, after which only the counters grow.
#[derive(Clone, Debug)]
pub struct LoopStats {
    /// Loop name.
    pub name: &'static str,
    /// Nominal period, s.
    pub period: f64,
    /// Cycles run.
    pub cycles: u64,
    /// Cycles whose work ended after the next deadline.
    pub overruns: u64,
    /// Deadlines skipped because the loop was already past them (a thread the machine did
    /// not schedule for several periods resumes at the current period instead of running
    /// the missed cycles back to back).
    pub missed: u64,
    /// The most a cycle's work ended after its own deadline, s: a stall in the middle of
    /// a cycle (preempted during a read) shows here, not in the wake-up lateness.
    pub behind_max: f64,
    /// Lateness in fixed memory (a 10 h run keeps what a 10 s run keeps).
    lateness: crate::stats::Histogram,
}

impl LoopStats {
    /// Stats for a loop of `period`.
    pub fn new(name: &'static str, period: f64) -> Self {
        LoopStats {
            name,
            period,
            cycles: 0,
            overruns: 0,
            missed: 0,
            behind_max: 0.0,
            lateness: crate::stats::Histogram::new(),
        }
    }
    /// Records one cycle.
    pub fn record(&mut self, lateness: f64, overran: bool) {
        self.cycles += 1;
        if overran {
            self.overruns += 1;
        }
        self.lateness.add(lateness.max(0.0));
    }
    /// (p50, p99, max) lateness, s (percentiles to 0.5 %, the maximum exact).
    pub fn lateness(&self) -> (f64, f64, f64) {
        (
            self.lateness.quantile(0.5),
            self.lateness.quantile(0.99),
            self.lateness.max(),
        )
    }
}
