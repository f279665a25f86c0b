//! The process-wide stop request (Ctrl-C, SIGTERM, SIGHUP) and the count of runs in
//! progress. At the bottom of the crate: the runner, the grain placement, the
//! preparation cache and the folder lock all look at it, and it imports nothing.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

pub(crate) static STOP_ALL: AtomicBool = AtomicBool::new(false);

/// Asks every run of this process to stop at its next check, as [`crate::runner::Control::stop`]
/// does for one: outputs, `summary.json` and `restart.esk` are written. For signal handlers
/// (Ctrl-C, SIGTERM, a dropped SSH session's SIGHUP); a preparation that is stopped is
/// not cached.
pub fn stop_all() {
    STOP_ALL.store(true, Ordering::SeqCst);
}

/// Whether [`stop_all`] was called.
pub fn stop_all_requested() -> bool {
    STOP_ALL.load(Ordering::SeqCst)
}

static RUNS_ACTIVE: AtomicU64 = AtomicU64::new(0);

/// Number of [`crate::runner::Executor::run`] calls in progress in this process; a run counts until its
/// outputs, `summary.json` and `restart.esk` are written (for a signal handler that must
/// not end the process before that).
pub fn runs_active() -> u64 {
    RUNS_ACTIVE.load(Ordering::SeqCst)
}

pub(crate) struct ActiveRun;

impl ActiveRun {
    pub(crate) fn start() -> Self {
        RUNS_ACTIVE.fetch_add(1, Ordering::SeqCst);
        ActiveRun
    }
}

impl Drop for ActiveRun {
    fn drop(&mut self) {
        RUNS_ACTIVE.fetch_sub(1, Ordering::SeqCst);
    }
}

