//! The [`BoundaryCondition`] trait: walls, body forces and constraints (gravity, the ice
//! wall, lateral walls, frozen layers), with hooks called at stage starts and ends and
//! once per step, observables of their own, and state for checkpoints. A module may also
//! add grains to a running scene between steps (the `pour` module, LAMMPS `fix pour`):
//! [`BoundaryCondition::next_insertion`] says when, [`BoundaryCondition::insert_grains`]
//! what.

use super::World;
use crate::error::ModelError;
use crate::grains::GrainSet;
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
    /// Whether [`BoundaryCondition::apply_forces`] reads `world.grains.angular_velocity`
    /// (asked only of modules that touch the grains each step). The default `true` is
    /// always correct; a module that answers `false` is handed stale spins and saves a
    /// third of the per-step copy (see [`BoundaryCondition::touches_grains_each_step`]).
    fn reads_angular_velocity(&self) -> bool {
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
    /// Whether this module adds grains during a run ([`BoundaryCondition::insert_grains`]).
    /// A scene with such a module reports the `grains` observable (the grain count).
    fn inserts_grains(&self) -> bool {
        false
    }
    /// The simulation time, s, at or after which the module wants to add grains
    /// ([`BoundaryCondition::insert_grains`] is called before the first step that starts
    /// at or after it); None: no insertion pending. Asked once per step of the stages the
    /// module is active in, so it must be cheap.
    fn next_insertion(&self) -> Option<f64> {
        None
    }
    /// Adds grains to `new` (with [`GrainSet::push`] or by filling every array), which
    /// starts empty. `world.grains` is up to date; the new grains must not overlap its
    /// grains nor each other. The scene gives them fresh ids (their `id` here is ignored),
    /// the acceleration of gravity (so that the jerk of their first step is zero) and zero
    /// force sums, then rebuilds the neighbour list before the step.
    fn insert_grains(&mut self, _world: &World, _new: &mut GrainSet) -> Result<(), ModelError> {
        Ok(())
    }
    /// Grains that stand for the ones this module may add (its smallest and largest, at
    /// their density), so that the time step chosen when a stage starts (Eq 13) is stable
    /// for them too; None: it adds none.
    fn grains_to_come(&self) -> Option<GrainSet> {
        None
    }
}
