//! The runner: the [`Executor`] runs a [`Model`](crate::model::Model) through a
//! scenario's stages, samples observables, writes field frames, stops stages that became
//! steady, checks expectations and tells [`Observer`]s (argmin's executor with observers
//! and checkpoints).
//!
//! - [`executor`]: the stage loop, in phases;
//! - [`control`]: [`Control`], pause / single step / stop from another thread (the
//!   terminal UI runs the executor on its own thread and only ever sends commands and
//!   receives samples); the process-wide stop is [`crate::stop`];
//! - [`checkpoint`]: resumable checkpoints (`restart.json` beside `restart.esk`);
//! - [`criteria`]: steady-state stops and expectations;
//! - [`summary`], which writes `summary.json`.
//!
//! The events observers receive are [`crate::observer`]'s, re-exported here; the file
//! writers ([`crate::output`]) are observers that the front end hands to
//! [`Executor::with_writers`]. [`Executor::new`] is the shorthand that attaches the
//! standard ones ([`crate::output::run_writers`]) for an output folder.

pub mod checkpoint;
pub mod control;
pub mod criteria;
pub mod executor;
pub mod summary;

use std::path::PathBuf;

pub use checkpoint::{write_atomic, CheckpointSpec};
pub use control::Control;
pub use executor::Executor;
pub use summary::write_summary;
pub use crate::observer::{ExpectationResult, Observer, RunInfo, RunOutcome, RunStatus, Sample, StageReport};
pub use crate::stop::{runs_active, stop_all, stop_all_requested};

use crate::model::Model;
use crate::scenario::Scenario;

impl Executor {
    /// An executor for `model` following `scenario`; `out_dir` (if any) receives
    /// `observables.csv` and `series.pvd` (the standard writers,
    /// [`crate::output::run_writers`]), `snapshots/`, `summary.json` and `restart.esk`.
    /// The same as [`Executor::with_writers`] with those writers.
    pub fn new(model: Box<dyn Model>, scenario: Scenario, out_dir: Option<PathBuf>) -> Self {
        let writers = out_dir.as_deref().map(crate::output::run_writers).unwrap_or_default();
        Self::with_writers(model, scenario, out_dir, writers)
    }
}
