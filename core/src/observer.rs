//! What a run tells the outside while it goes: [`RunInfo`] at the start, a [`Sample`] of
//! the observables at every output interval, field files, and the [`RunOutcome`] at the
//! end, each through an [`Observer`] hook. The executor ([`crate::runner`]) sends them;
//! the file writers ([`crate::output`]), the progress bar, the terminal UI and the
//! preparation log receive them. Neither side imports the other: both import this.

use std::io;
use std::path::PathBuf;

use crate::model::{Model, ObservableInfo};
use crate::scenario::StageSpec;

/// What observers learn when a run starts.
#[derive(Debug, Clone)]
pub struct RunInfo {
    /// Scenario name.
    pub scenario: String,
    /// Model kind.
    pub model: String,
    /// Observables, in the order of [`Sample::values`].
    pub observables: Vec<ObservableInfo>,
    /// Number of grains (0 for continuum models).
    pub grains: usize,
    /// The stages.
    pub stages: Vec<StageSpec>,
    /// Sum of stage durations, s.
    pub total_duration: f64,
    /// Simulation time of the checkpoint this run continues from (None: a fresh run).
    /// Writers keep what they wrote up to that time and append.
    pub resumed_at: Option<f64>,
}

/// One sample of the observables.
#[derive(Debug, Clone)]
pub struct Sample<'a> {
    /// Simulation time, s.
    pub time: f64,
    /// Stage name.
    pub stage: &'a str,
    /// Stage index.
    pub stage_index: usize,
    /// Values, in the order of [`RunInfo::observables`].
    pub values: &'a [f64],
    /// Wall-clock seconds since the run started.
    pub wall_s: f64,
    /// Time steps so far.
    pub steps: u64,
    /// Grain-steps so far.
    pub particle_steps: u64,
    /// Fraction of the planned simulated time done, 0..1.
    pub progress: f64,
    /// Current Δt, s.
    pub time_step: f64,
}

/// How a stage ended.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StageReport {
    /// Stage name.
    pub name: String,
    /// Simulation time at its start, s.
    pub start_time: f64,
    /// Simulation time at its end, s.
    pub end_time: f64,
    /// Why it ended early, if it became steady.
    pub steady: Option<String>,
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum RunStatus {
    /// Every stage ran to its end (or became steady).
    Completed,
    /// Stopped on request.
    Stopped,
    /// An error ended the run; the message says why.
    Failed(String),
}

/// One checked expectation.
#[derive(Debug, Clone, PartialEq)]
pub struct ExpectationResult {
    /// Human-readable statement of the expectation.
    pub description: String,
    /// Whether it held.
    pub passed: bool,
    /// What was measured.
    pub detail: String,
}

/// The end of a run.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    /// How it ended.
    pub status: RunStatus,
    /// Time steps taken.
    pub steps: u64,
    /// Grain-steps taken.
    pub particle_steps: u64,
    /// Wall-clock duration, s.
    pub wall_time_s: f64,
    /// Simulation time reached, s.
    pub time: f64,
    /// Final value of every observable.
    pub final_values: Vec<(String, f64)>,
    /// Per-stage reports.
    pub stages: Vec<StageReport>,
    /// Expectation results.
    pub expectations: Vec<ExpectationResult>,
}

impl RunOutcome {
    /// The final value of an observable.
    pub fn final_value(&self, name: &str) -> Option<f64> {
        self.final_values.iter().find(|(n, _)| n == name).map(|(_, v)| *v)
    }
}

/// Receives the run's events. Every hook has a default that does nothing.
pub trait Observer: Send {
    /// The run starts.
    fn on_start(&mut self, _info: &RunInfo) -> io::Result<()> {
        Ok(())
    }
    /// A stage starts.
    fn on_stage(&mut self, _index: usize, _stage: &StageSpec, _time: f64) -> io::Result<()> {
        Ok(())
    }
    /// A sample of the observables.
    fn on_sample(&mut self, _sample: &Sample<'_>) -> io::Result<()> {
        Ok(())
    }
    /// Field files were written (paths relative to the output folder).
    fn on_fields(&mut self, _time: f64, _files: &[PathBuf]) -> io::Result<()> {
        Ok(())
    }
    /// Live model views for displays; called at each sample with the model.
    fn on_model(&mut self, _model: &dyn Model) {}
    /// The run ended.
    fn on_finish(&mut self, _outcome: &RunOutcome) -> io::Result<()> {
        Ok(())
    }
}
