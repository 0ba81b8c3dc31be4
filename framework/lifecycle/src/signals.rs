//! Every catchable signal that would end the process is a request to stop, not an exit:
//! the handler only records the signal, and the run loops see it within one cycle and go
//! through the controlled stop (zero motion, backend deactivated, logs flushed, summary
//! written). A second signal during the stop is recorded the same way and changes
//! nothing: deactivation is never skipped.
//!
//! The signals: SIGHUP (the terminal closed), SIGINT, SIGQUIT, SIGTERM, SIGUSR1, SIGUSR2,
//! SIGPIPE, SIGALRM, SIGXCPU, SIGXFSZ, SIGVTALRM, SIGPROF, SIGIO and SIGPWR: all whose
//! default action ends the process and that are not the process's own fault (SIGSEGV,
//! SIGBUS, SIGILL, SIGFPE, SIGTRAP, SIGSYS come from the faulting instruction; SIGABRT from
//! `abort`, after which nothing of the process can be trusted). SIGKILL and SIGSTOP
//! cannot be caught; docs/runtime.md says what survives them.
//!
//! SIGPIPE is special: the kernel sends it to the process itself when it writes to a pipe
//! whose reader is gone (`fulcrum run | head`, a closed console). That one is ignored (the
//! write fails with EPIPE, which every write of a run handles); a SIGPIPE sent by another
//! process (`kill -PIPE`) stops the run like the others.

use std::sync::atomic::{AtomicI32, Ordering};

/// The last stop signal received (0: none).
pub static STOP: AtomicI32 = AtomicI32::new(0);

/// The signals that stop a run (see the module's documentation).
pub const STOP_SIGNALS: [libc::c_int; 14] = [
    libc::SIGHUP,
    libc::SIGINT,
    libc::SIGQUIT,
    libc::SIGTERM,
    libc::SIGUSR1,
    libc::SIGUSR2,
    libc::SIGPIPE,
    libc::SIGALRM,
    libc::SIGXCPU,
    libc::SIGXFSZ,
    libc::SIGVTALRM,
    libc::SIGPROF,
    libc::SIGIO,
    libc::SIGPWR,
];

extern "C" fn on_signal(sig: libc::c_int, info: *mut libc::siginfo_t, _: *mut libc::c_void) {
    // Async-signal-safe: getpid, a read of the siginfo the kernel filled, one atomic store.
    if sig == libc::SIGPIPE && !info.is_null() {
        // SAFETY: the kernel passes a valid siginfo_t with SA_SIGINFO.
        let from = unsafe { (*info).si_pid() };
        // SAFETY: getpid has no preconditions.
        if from == unsafe { libc::getpid() } {
            return; // our own write to a closed pipe: EPIPE handles it
        }
    }
    STOP.store(sig, Ordering::Release);
}

/// Installs the handler for every signal of [`STOP_SIGNALS`] (for `run` and `teleop`;
/// other commands keep the defaults, since they drive nothing).
pub fn install() {
    for sig in STOP_SIGNALS {
        install_one(sig);
    }
}

fn install_one(sig: libc::c_int) {
    // SAFETY: a zeroed sigaction is valid; the handler is async-signal-safe.
    unsafe {
        let mut sa: libc::sigaction = std::mem::zeroed();
        sa.sa_sigaction = on_signal
            as extern "C" fn(libc::c_int, *mut libc::siginfo_t, *mut libc::c_void)
            as usize;
        // Interrupted reads and sleeps resume; the loops poll STOP every cycle.
        sa.sa_flags = libc::SA_RESTART | libc::SA_SIGINFO;
        libc::sigemptyset(&mut sa.sa_mask);
        libc::sigaction(sig, &sa, std::ptr::null_mut());
    }
}

/// The dispositions [`install_where_default`] replaced, for [`restore`].
pub struct Saved(Vec<(libc::c_int, libc::sigaction)>);

/// Installs the handler for each signal of [`STOP_SIGNALS`] that has its default
/// disposition and is not in `except`, for the length of one run inside a host process
/// that owns its signals (a Python interpreter: its SIGINT is `KeyboardInterrupt`, and a
/// handler the user set stays theirs). Returns what it replaced.
pub fn install_where_default(except: &[libc::c_int]) -> Saved {
    let mut saved = Vec::new();
    for sig in STOP_SIGNALS.into_iter().filter(|s| !except.contains(s)) {
        // SAFETY: sigaction with a null new action only reads the current one into `old`,
        // a zeroed sigaction being a valid buffer.
        let old = unsafe {
            let mut old: libc::sigaction = std::mem::zeroed();
            libc::sigaction(sig, std::ptr::null(), &mut old);
            old
        };
        if old.sa_sigaction == libc::SIG_DFL {
            install_one(sig);
            saved.push((sig, old));
        }
    }
    Saved(saved)
}

/// Puts back the dispositions [`install_where_default`] replaced.
pub fn restore(saved: Saved) {
    for (sig, old) in saved.0 {
        // SAFETY: `old` is the disposition sigaction returned for `sig`.
        unsafe {
            libc::sigaction(sig, &old, std::ptr::null_mut());
        }
    }
}
