//! SIGINT and SIGTERM as a request to stop, not an exit: the handler only records the
//! signal, and the run loops see it within one cycle and go through the controlled stop
//! (zero motion, backend deactivated, logs flushed, summary written). A second Ctrl-C
//! during the stop is recorded the same way and changes nothing: deactivation is never
//! skipped.

use std::sync::atomic::{AtomicI32, Ordering};

/// The last stop signal received (0: none).
pub static STOP: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_signal(sig: libc::c_int) {
    // Async-signal-safe: one atomic store.
    STOP.store(sig, Ordering::Release);
}

/// Installs the handler for SIGINT and SIGTERM (for `run`; other commands keep the
/// default, an immediate exit, since they drive nothing).
pub fn install() {
    for sig in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: a zeroed sigaction is valid; the handler only stores to an atomic.
        unsafe {
            let mut sa: libc::sigaction = std::mem::zeroed();
            sa.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as usize;
            // Interrupted reads and sleeps resume; the loops poll STOP every cycle.
            sa.sa_flags = libc::SA_RESTART;
            libc::sigemptyset(&mut sa.sa_mask);
            libc::sigaction(sig, &sa, std::ptr::null_mut());
        }
    }
}
