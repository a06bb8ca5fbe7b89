//! Ctrl-C and SIGTERM during a run: stop between chunks of steps, so that the staged outputs
//! are removed, instead of dying with half-written temporary files left behind.
//!
//! The handlers are installed only while an [`InterruptWatch`] lives (the run of `simulate`);
//! elsewhere the signals keep their default action, so every other command
//! still stops at once.

use std::sync::atomic::{AtomicI32, Ordering::Relaxed};

/// The signal that arrived while a watch was installed (0: none).
static RECEIVED: AtomicI32 = AtomicI32::new(0);

extern "C" fn record(signal: libc::c_int) {
    // Async-signal-safe: one atomic store.
    RECEIVED.store(signal, Relaxed);
}

/// SIGINT and SIGTERM handlers that record the signal, restored to what they were on drop.
pub struct InterruptWatch {
    previous: Vec<(libc::c_int, libc::sighandler_t)>,
}

impl InterruptWatch {
    /// Installs the handlers.
    pub fn install() -> Self {
        RECEIVED.store(0, Relaxed);
        let handler = record as extern "C" fn(libc::c_int) as libc::sighandler_t;
        let mut previous = Vec::with_capacity(2);
        for signal in [libc::SIGINT, libc::SIGTERM] {
            // SAFETY: `record` only stores to an atomic, which is async-signal-safe.
            let old = unsafe { libc::signal(signal, handler) };
            if old == libc::SIG_IGN {
                // A signal the caller ignores (`nohup`, a background job's SIGINT) stays ignored.
                // SAFETY: puts back the disposition that was there.
                unsafe { libc::signal(signal, old) };
            } else {
                previous.push((signal, old));
            }
        }
        InterruptWatch { previous }
    }

    /// The signal received since [`InterruptWatch::install`], if any.
    pub fn received(&self) -> Option<Interrupted> {
        match RECEIVED.load(Relaxed) {
            0 => None,
            signal => Some(Interrupted { signal }),
        }
    }
}

impl Drop for InterruptWatch {
    fn drop(&mut self) {
        for &(signal, handler) in &self.previous {
            // SAFETY: puts back the handler that was there before `install`.
            unsafe { libc::signal(signal, handler) };
        }
    }
}

/// The error of a run stopped by a signal; the process exits with `128 + signal`, the shell's
/// convention.
#[derive(Debug, Clone, Copy, thiserror::Error)]
#[error("interrupted by signal {signal}: stopped between steps; no output file was written")]
pub struct Interrupted {
    /// The signal number (2 for SIGINT, 15 for SIGTERM).
    pub signal: i32,
}

impl Interrupted {
    /// The exit code: 130 for SIGINT, 143 for SIGTERM.
    pub fn exit_code(&self) -> u8 {
        u8::try_from(128 + self.signal).unwrap_or(1)
    }
}
