//! The [`BoundaryCondition`] trait: walls, body forces and constraints (gravity, the ice
//! wall, lateral walls, frozen layers), with hooks called at stage starts and ends and
//! once per step, observables of their own, and state for checkpoints.

use super::World;
use crate::error::ModelError;
use crate::model::ObservableInfo;

/// Walls, body forces and constraints. Each hook is called once per step.
pub trait BoundaryCondition: Send + Sync {
    /// The module name.
    fn name(&self) -> &str;
    /// A stage in which the module is active begins (place walls, mark grains...).
    fn begin_stage(&mut self, _world: &mut World) -> Result<(), ModelError> {
        Ok(())
    }
    /// A stage in which the module was active ends (remove walls, release grains...).
    fn end_stage(&mut self, _world: &mut World) {}
    /// Adds forces (body forces, wall loads) to `world.grains.force` and `torque`, or sets
    /// a wall's `external_force`. Called once per step after the grain-wall contacts and
    /// before the contact forces are gathered, the accelerations taken and the grains
    /// moved in one fused sweep; grain-grain contact forces are not in the accumulators
    /// yet. Uniform gravity is not a force to add here: set `world.gravity` in
    /// [`BoundaryCondition::begin_stage`] and the core applies m g in that sweep.
    /// Constrain motion through the grains' `flags` ([`crate::grains::GrainFlags`]).
    fn apply_forces(&mut self, _world: &mut World) {}
    /// Whether [`BoundaryCondition::apply_forces`] reads or writes `world.grains`.
    ///
    /// The DEM kernel keeps the hot grain state in arrays of its own and brings
    /// `world.grains` up to date only when someone looks (samples, frames, checkpoints,
    /// stage starts). For a module that answers `true` (the default, always correct) the
    /// kernel also brings positions, velocities and the force accumulators into
    /// `world.grains` around each call, which costs a copy of the hot state per step;
    /// modules whose per-step hook touches only walls, `world.gravity` or their own state
    /// answer `false` and cost nothing.
    fn touches_grains_each_step(&self) -> bool {
        true
    }
    /// Observables this module adds.
    fn observables(&self) -> Vec<ObservableInfo> {
        Vec::new()
    }
    /// Values of [`BoundaryCondition::observables`], in order.
    fn sample(&self, _world: &World, _out: &mut Vec<f64>) {}
    /// Module state for checkpoints (most modules keep theirs in the [`World`]).
    fn save_state(&self) -> Vec<u8> {
        Vec::new()
    }
    /// Restores [`BoundaryCondition::save_state`].
    fn load_state(&mut self, _bytes: &[u8]) -> Result<(), ModelError> {
        Ok(())
    }
}
