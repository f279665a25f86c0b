//! The model abstraction the runner drives.
//!
//! Everything esker simulates — the grain-scale DEM scene and the 1D continuum channel
//! model alike — implements [`Model`]. The [`crate::runner::Executor`] advances a model
//! stage by stage, samples its observables at the scenario's interval and hands them to
//! observers (the terminal UI, CSV/VTK/summary writers, expectation checks). Models never
//! talk to a terminal or a file on their own, except through
//! [`Model::write_fields`], which the VTK/profile writer calls at output times.

use std::path::{Path, PathBuf};

use crate::error::ModelError;
use crate::stage::StageSpec;

/// A named scalar time series a model reports (e.g. `kinetic_energy` in J).
///
/// Names are stable for the life of a model: the list returned by
/// [`Model::observable_names`] is the CSV header and the keys of `summary.json`.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservableInfo {
    /// Column name, snake_case, e.g. `channel_width`.
    pub name: String,
    /// SI unit, e.g. `m`, `Pa`, `J`, `1` for dimensionless.
    pub unit: &'static str,
    /// One-line description for `esker plugins` and the docs.
    pub description: &'static str,
}

impl ObservableInfo {
    /// Describes an observable.
    pub fn new(name: impl Into<String>, unit: &'static str, description: &'static str) -> Self {
        Self { name: name.into(), unit, description }
    }
}

/// What a call to [`Model::advance`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AdvanceReport {
    /// Time steps taken.
    pub steps: u64,
    /// Grain-steps taken (steps × grains), 0 for models without grains.
    pub particle_steps: u64,
}

/// Point data for a snapshot of the grains (the TUI's cross-section view uses it).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GrainView {
    /// Grain centres, m (x, z only: the cross-section plane).
    pub xz: Vec<[f64; 2]>,
    /// Grain radii, m.
    pub radius: Vec<f64>,
    /// Cumulative vertical displacement since the start of the current stage, m.
    pub vertical_displacement: Vec<f64>,
    /// Height of the ice wall, m, if the scene has one.
    pub wall_height: Option<f64>,
    /// Domain extent in x and z: `[x_lo, x_hi, z_lo, z_hi]`, m.
    pub extent: [f64; 4],
}

/// Profiles along a 1D coordinate (continuum models).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ProfileView {
    /// Coordinate of each node, m.
    pub s: Vec<f64>,
    /// Named profiles, each as long as `s`.
    pub series: Vec<(String, Vec<f64>)>,
}

/// Anything the runner can advance in time.
///
/// Contract:
/// - [`Model::begin_stage`] is called once per stage before any `advance`.
/// - [`Model::advance`] runs until `time() >= until` (it may overshoot by less than one
///   step) or until `max_steps` steps were taken, whichever comes first.
/// - [`Model::observables`] writes one value per entry of [`Model::observable_names`],
///   in the same order.
/// - [`Model::checkpoint`]/[`Model::restore`] round-trip the full state bit for bit, so a
///   restart is a continuation.
pub trait Model: Send {
    /// Short name of the model kind, e.g. `dem` or `continuum-channel`.
    fn kind(&self) -> &str;
    /// Current simulation time, s.
    fn time(&self) -> f64;
    /// Current time step, s.
    fn time_step(&self) -> f64;
    /// Number of grains (0 for continuum models); used for particle-steps/s.
    fn grain_count(&self) -> usize {
        0
    }
    /// Prepares the model for a stage (activates the modules listed for it, places walls...).
    fn begin_stage(&mut self, stage: &StageSpec, index: usize) -> Result<(), ModelError>;
    /// Advances the model; see the trait docs for the contract.
    fn advance(&mut self, until: f64, max_steps: u64) -> Result<AdvanceReport, ModelError>;
    /// Names, units and descriptions of the observables, in output order.
    fn observable_names(&self) -> Vec<ObservableInfo>;
    /// Current observable values, same order as [`Model::observable_names`].
    fn observables(&mut self, out: &mut Vec<f64>);
    /// Writes field output for frame `frame` into `dir`; returns the files written
    /// (relative to `dir`) so a writer can index them (ParaView `.pvd`).
    fn write_fields(&self, dir: &Path, frame: usize) -> Result<Vec<PathBuf>, ModelError>;
    /// Called once after the last stage (or after a stop) with the output folder, so the
    /// model can write end-of-run products (figures, final profiles). Returns the files
    /// written, relative to `dir`.
    fn finish(&mut self, _dir: &Path) -> Result<Vec<PathBuf>, ModelError> {
        Ok(Vec::new())
    }
    /// A light view of the grains for live display, if the model has grains.
    fn grain_view(&self) -> Option<GrainView> {
        None
    }
    /// Profiles along s for live display, if the model is 1D.
    fn profile_view(&self) -> Option<ProfileView> {
        None
    }
    /// The concrete model, for tests and tools that need more than the trait (e.g.
    /// `downcast_ref::<esker_core::dem::DemScene>()`).
    fn as_any(&self) -> Option<&dyn std::any::Any> {
        None
    }
    /// The concrete model, mutably (benchmarks switch on the DEM scene's phase clock).
    fn as_any_mut(&mut self) -> Option<&mut dyn std::any::Any> {
        None
    }
    /// Serialises the full state (restart file body).
    fn checkpoint(&self) -> Result<Vec<u8>, ModelError>;
    /// Restores a state written by [`Model::checkpoint`] of the same scenario.
    fn restore(&mut self, bytes: &[u8]) -> Result<(), ModelError>;
    /// After [`Model::restore`] of a checkpoint taken inside stage `index`: make that
    /// stage current again without its start-of-stage actions (walls are not placed
    /// again, displacements not reset), so the run continues where it was interrupted.
    fn resume_stage(&mut self, _stage: &StageSpec, _index: usize) -> Result<(), ModelError> {
        Err(ModelError::Setup(format!("a `{}` model cannot resume an interrupted run; start it again", self.kind())))
    }
}
