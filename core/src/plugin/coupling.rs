//! The [`FluidCoupling`] trait: a pore-fluid solver (the Darcy solver) that advances with
//! the grains, adds its forces to them, may limit the grain time step, and writes fields
//! of its own beside the grain snapshots.

use std::path::PathBuf;

use super::World;
use crate::error::ModelError;
use crate::model::ObservableInfo;

/// The grains' positions (m) and velocities (m/s) as the kernel holds them, one array per
/// component, in the order of `world.grains` (a view without a copy; see
/// [`FluidCoupling::reads_kernel_motion`]).
#[derive(Clone, Copy, Debug)]
pub struct GrainMotion<'a> {
    /// x, y and z of the positions, m.
    pub position: [&'a [f64]; 3],
    /// x, y and z of the velocities, m/s.
    pub velocity: [&'a [f64]; 3],
}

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
    /// Computes this step's fluid force on each grain (N, in the order of
    /// `world.grains`) into a field the module owns ([`FluidCoupling::grain_forces`])
    /// and answers `true`; the engine then adds the field to each grain's force after the
    /// grain's wall contacts and does not call [`FluidCoupling::apply_forces`] this step,
    /// so the view's force and torque accumulators are neither cleared, filled nor read.
    /// The field must hold what `apply_forces` would add onto zeroed accumulators (then
    /// both ways give the same bits). Asked only when this is the one active fluid and no
    /// boundary module touches the grains each step. The grains' positions and
    /// velocities are in `motion`; those of `world.grains` are current only for a module
    /// that does not [read the kernel's motion](FluidCoupling::reads_kernel_motion)
    /// (ids, radii and masses always are). Default `false`: `apply_forces` is called.
    fn prepare_grain_forces(&mut self, _world: &World, _motion: GrainMotion<'_>) -> bool {
        false
    }
    /// The field of [`FluidCoupling::prepare_grain_forces`], N per grain.
    fn grain_forces(&self) -> &[glam::DVec3] {
        &[]
    }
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
    /// Whether the module reads the grains' positions and velocities during the step from
    /// the kernel's arrays ([`GrainMotion`], given to [`FluidCoupling::step_with_motion`]
    /// and [`FluidCoupling::prepare_grain_forces`]) rather than from `world.grains`; the
    /// engine then does not copy them into the view each step (between steps, whoever
    /// looks at the view still sees it current). Default `false`.
    fn reads_kernel_motion(&self) -> bool {
        false
    }
    /// [`FluidCoupling::step`] for a module that [reads the kernel's
    /// motion](FluidCoupling::reads_kernel_motion): the positions and velocities after
    /// the grain step are in `motion`, while those of `world.grains` may lag (its ids,
    /// radii and masses are current). Called instead of `step` for such a module. The
    /// default calls `step` (right only for a module that reads no motion).
    fn step_with_motion(&mut self, world: &World, _motion: GrainMotion<'_>) -> Result<(), ModelError> {
        self.step(world)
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
