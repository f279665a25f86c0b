//! The [`FluidCoupling`] trait: a pore-fluid solver (the Darcy solver) that advances with
//! the grains, adds its forces to them, may limit the grain time step, and writes fields
//! of its own beside the grain snapshots.

use std::path::PathBuf;

use super::World;
use crate::error::ModelError;
use crate::model::ObservableInfo;

/// A pore-fluid solver coupled to the grains.
pub trait FluidCoupling: Send + Sync {
    /// The module name.
    fn name(&self) -> &str;
    /// A stage begins; build the grid from the grains.
    fn begin_stage(&mut self, world: &mut World) -> Result<(), ModelError>;
    /// Advances the fluid over the grain step that was just taken.
    fn step(&mut self, world: &World) -> Result<(), ModelError>;
    /// Adds the fluid forces on the grains (Eq 12) to `world.grains.force`.
    fn apply_forces(&mut self, world: &mut World);
    /// Whether [`FluidCoupling::step`] or [`FluidCoupling::apply_forces`] read
    /// `world.grains.angular_velocity`. The kernel brings positions and velocities into
    /// `world.grains` before these per-step calls, and the spins only for a module that
    /// answers `true` (the default, always correct): a solver that sees the grains as
    /// volumes moving with their centres answers `false` and saves a third of that copy.
    /// Whoever looks at the grains between steps (observers, frames, checkpoints) sees
    /// every field up to date either way.
    fn reads_angular_velocity(&self) -> bool {
        true
    }
    /// Largest grain time step the coupling allows, s (None: no limit).
    fn max_time_step(&self, _world: &World) -> Option<f64> {
        None
    }
    /// Observables this module adds.
    fn observables(&self) -> Vec<ObservableInfo> {
        Vec::new()
    }
    /// Values of [`FluidCoupling::observables`], in order.
    fn sample(&self, _world: &World, _out: &mut Vec<f64>) {}
    /// Per-grain fields for the VTK output (name, one value per grain).
    fn grain_fields(&self, _world: &World) -> Vec<(String, Vec<f64>)> {
        Vec::new()
    }
    /// Writes the module's own field files of output frame `frame` (e.g. the fluid grid
    /// as `snapshots/fluid_00012.vti`) under the run folder `dir`, next to the grain
    /// snapshot, and returns their paths relative to `dir` (listed in `series.pvd`).
    /// Default: nothing.
    fn write_fields(&self, _world: &World, _dir: &std::path::Path, _frame: usize) -> Result<Vec<PathBuf>, ModelError> {
        Ok(Vec::new())
    }
    /// Module state for checkpoints.
    fn save_state(&self) -> Vec<u8> {
        Vec::new()
    }
    /// Restores [`FluidCoupling::save_state`].
    fn load_state(&mut self, _bytes: &[u8]) -> Result<(), ModelError> {
        Ok(())
    }
}
