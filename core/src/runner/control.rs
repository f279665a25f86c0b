//! [`Control`]: pause, single step and stop, sent to a run from another thread.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use crate::stop::STOP_ALL;

/// Commands from another thread: pause, single step, stop.
#[derive(Debug, Default)]
pub struct Control {
    stop: AtomicBool,
    paused: AtomicBool,
    single_steps: AtomicU64,
}

impl Control {
    /// Asks the run to stop at the next check (outputs and a restart file are written).
    pub fn stop(&self) {
        self.stop.store(true, Ordering::SeqCst);
    }
    /// Whether a stop was asked for (for this run, or for all runs by [`crate::stop::stop_all`]).
    pub fn stop_requested(&self) -> bool {
        self.stop.load(Ordering::SeqCst) || STOP_ALL.load(Ordering::SeqCst)
    }
    /// Pauses or resumes.
    pub fn set_paused(&self, paused: bool) {
        self.paused.store(paused, Ordering::SeqCst);
    }
    /// Whether paused.
    pub fn paused(&self) -> bool {
        self.paused.load(Ordering::SeqCst)
    }
    /// While paused, allows one more sample interval to run.
    pub fn step_once(&self) {
        self.single_steps.fetch_add(1, Ordering::SeqCst);
    }
    /// While paused: uses up one allowed single step, if there is one.
    pub(crate) fn take_single_step(&self) -> bool {
        if self.single_steps.load(Ordering::SeqCst) > 0 {
            self.single_steps.fetch_sub(1, Ordering::SeqCst);
            true
        } else {
            false
        }
    }
}
