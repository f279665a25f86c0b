//! Grain state: [`GrainSet`], a structure of arrays of spheres in f64.
//!
//! Each per-grain quantity is its own `Vec` (positions, velocities, accelerations, ...),
//! so sweeps over one quantity stream through memory and the neighbour search can keep
//! grains in cell order (see [`crate::neighbors`]). A grain's identity across reorderings
//! is its `id`, assigned at creation and never changed.

use glam::DVec3;
use serde::{Deserialize, Serialize};

/// Motion constraints of one grain, as bit flags.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct GrainFlags(pub u8);

impl GrainFlags {
    /// Free grain.
    pub const FREE: GrainFlags = GrainFlags(0);
    /// The grain does not move at all (velocity and acceleration zero).
    pub const FIXED: u8 = 1;
    /// Only vertical motion (frozen layers, DESIGN §3): horizontal acceleration zeroed.
    pub const VERTICAL_ONLY: u8 = 2;
    /// No rotation.
    pub const NO_ROTATION: u8 = 4;

    /// Whether `bit` is set.
    #[inline]
    pub fn has(self, bit: u8) -> bool {
        self.0 & bit != 0
    }
    /// Sets `bit`.
    #[inline]
    pub fn set(&mut self, bit: u8) {
        self.0 |= bit;
    }
    /// Clears `bit`.
    #[inline]
    pub fn clear(&mut self, bit: u8) {
        self.0 &= !bit;
    }
}

/// All grains of a scene, one array per quantity (SI units throughout).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct GrainSet {
    /// Stable identity (creation order).
    pub id: Vec<u32>,
    /// Radius r, m.
    pub radius: Vec<f64>,
    /// Mass m, kg.
    pub mass: Vec<f64>,
    /// Moment of inertia I = 2/5 m r², kg m².
    pub inertia: Vec<f64>,
    /// Centre position x, m (wrapped into the box along periodic axes).
    pub position: Vec<DVec3>,
    /// Velocity v, m/s.
    pub velocity: Vec<DVec3>,
    /// Acceleration of the last step (F/m after the grain's constraints), m/s². The next
    /// step's Taylor update takes its jerk from the difference to this value.
    pub acceleration: Vec<DVec3>,
    /// Angular velocity ω, rad/s.
    pub angular_velocity: Vec<DVec3>,
    /// Angular acceleration of the last step, rad/s².
    pub angular_acceleration: Vec<DVec3>,
    /// Total force on the grain in the last step (contacts, walls, body and fluid
    /// forces), N. During a step, modules add their forces to it before the contact sums.
    pub force: Vec<DVec3>,
    /// Total torque on the grain in the last step, N m.
    pub torque: Vec<DVec3>,
    /// Displacement accumulated since the start of the current stage (unwrapped), m.
    pub displacement: Vec<DVec3>,
    /// Sum of contact normal force magnitudes of the last step, N (for contact pressure).
    pub normal_force_sum: Vec<f64>,
    /// Motion constraints.
    pub flags: Vec<GrainFlags>,
}

impl GrainSet {
    /// An empty set.
    pub fn new() -> Self {
        Self::default()
    }

    /// Number of grains.
    #[inline]
    pub fn len(&self) -> usize {
        self.radius.len()
    }

    /// Whether there are no grains.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.radius.is_empty()
    }

    /// Adds a grain at rest; `density` in kg/m³. Returns its index.
    pub fn push(&mut self, position: DVec3, radius: f64, density: f64) -> usize {
        let mass = density * 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3);
        let idx = self.len();
        self.id.push(idx as u32);
        self.radius.push(radius);
        self.mass.push(mass);
        self.inertia.push(0.4 * mass * radius * radius);
        self.position.push(position);
        for v in [
            &mut self.velocity,
            &mut self.acceleration,
            &mut self.angular_velocity,
            &mut self.angular_acceleration,
            &mut self.force,
            &mut self.torque,
            &mut self.displacement,
        ] {
            v.push(DVec3::ZERO);
        }
        self.normal_force_sum.push(0.0);
        self.flags.push(GrainFlags::FREE);
        idx
    }

    /// Total mass, kg.
    pub fn total_mass(&self) -> f64 {
        self.mass.iter().sum()
    }

    /// Reorders every array so that new index `k` holds old grain `perm[k]`.
    pub fn permute(&mut self, perm: &[u32]) {
        fn apply<T: Copy>(v: &mut Vec<T>, perm: &[u32]) {
            let old = std::mem::take(v);
            *v = perm.iter().map(|&p| old[p as usize]).collect();
        }
        apply(&mut self.id, perm);
        apply(&mut self.radius, perm);
        apply(&mut self.mass, perm);
        apply(&mut self.inertia, perm);
        apply(&mut self.position, perm);
        apply(&mut self.velocity, perm);
        apply(&mut self.acceleration, perm);
        apply(&mut self.angular_velocity, perm);
        apply(&mut self.angular_acceleration, perm);
        apply(&mut self.force, perm);
        apply(&mut self.torque, perm);
        apply(&mut self.displacement, perm);
        apply(&mut self.normal_force_sum, perm);
        apply(&mut self.flags, perm);
    }

    /// Bytes of heap memory held per grain by the arrays (for the memory benchmark).
    pub fn bytes_per_grain() -> usize {
        4 + 3 * 8 + 9 * 24 + 8 + 1
    }
}
