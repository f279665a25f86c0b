//! The [`World`]: the mutable state of a grain scene that the modules see and change
//! (grains, walls, the box, the clock, gravity, the current stage and the pore-fluid
//! boundary conditions).
//!
//! The DEM kernel ([`crate::kernel`]) keeps the hot grain state in arrays of its own and
//! brings `world.grains` up to date when a module or a writer looks (see
//! [`BoundaryCondition::touches_grains_each_step`]). The box's `Default` (the unit cube,
//! no periodic axis) lives here beside the world that defaults to it.
//!
//! [`BoundaryCondition::touches_grains_each_step`]: super::BoundaryCondition::touches_grains_each_step

use glam::DVec3;

use crate::geometry::{Domain, WallSet};
use crate::grains::GrainSet;

/// The mutable state of a grain scene that modules see.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct World {
    /// The grains.
    pub grains: GrainSet,
    /// The walls.
    pub walls: WallSet,
    /// The box.
    pub domain: Domain,
    /// Simulation time, s.
    pub time: f64,
    /// Time step Δt, s.
    pub dt: f64,
    /// Steps taken.
    pub step: u64,
    /// Uniform gravitational acceleration g, set by the gravity module (zero without it);
    /// the core applies m g to every grain in its integration sweep, m/s².
    pub gravity: DVec3,
    /// Name of the current stage.
    pub stage: String,
    /// Pore-fluid boundary conditions, set by a module such as `channel-bc` and read by
    /// the fluid solver (None: the solver's default, see [`crate::fluid`]).
    #[serde(default)]
    pub fluid_boundary: Option<crate::fluid::FluidBoundary>,
}

impl Default for Domain {
    fn default() -> Self {
        Domain { lo: DVec3::ZERO, hi: DVec3::ONE, periodic: [false; 3] }
    }
}
