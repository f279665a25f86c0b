//! The batch types of a contact-law call: what the core hands a [`ContactLaw`] for a
//! block of grain pairs and for a chunk of grain-wall contacts, and what the law writes
//! back.
//!
//! - [`GrainArrays`]: the grain state, one slice per vector component (the DEM kernel's
//!   hot arrays), read by the law;
//! - [`PairContext`] and [`PairBlock`]: a block of candidate pairs with their tangential
//!   springs and result slots ([`PairResults`], one [`PairResult`] per pair);
//! - [`PairInput`] and [`PairForce`]: one pair's inputs and result, for a law written one
//!   pair at a time ([`PairLaw`]);
//! - [`WallContext`] and [`WallContact`]: the grain-wall contacts and their normal
//!   force; [`WallFriction`]: the tangential part of a contact on a wall with friction
//!   (μ_w > 0, a law's own parameter), with its tangential spring.
//!
//! All quantities are SI: positions and overlaps in m, velocities in m/s, angular
//! velocities in rad/s, forces in N, torques in N m.
//!
//! [`ContactLaw`]: super::ContactLaw
//! [`PairLaw`]: super::PairLaw

use glam::DVec3;

use crate::geometry::Domain;

/// The grain state a contact law reads, one slice per vector component (the DEM
/// kernel's hot arrays, [`crate::kernel`]); every slice has one entry per grain, in the
/// kernel's current (cell) order.
#[derive(Clone, Copy)]
pub struct GrainArrays<'a> {
    /// Centre position x, y, z, m.
    pub position: [&'a [f64]; 3],
    /// Velocity, m/s.
    pub velocity: [&'a [f64]; 3],
    /// Angular velocity ω, rad/s.
    pub angular_velocity: [&'a [f64]; 3],
    /// Radius, m.
    pub radius: &'a [f64],
    /// Mass, kg.
    pub mass: &'a [f64],
}

impl GrainArrays<'_> {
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
    /// Position of grain `k`, m.
    #[inline]
    pub fn position_of(&self, k: usize) -> DVec3 {
        DVec3::new(self.position[0][k], self.position[1][k], self.position[2][k])
    }
    /// Velocity of grain `k`, m/s.
    #[inline]
    pub fn velocity_of(&self, k: usize) -> DVec3 {
        DVec3::new(self.velocity[0][k], self.velocity[1][k], self.velocity[2][k])
    }
    /// Angular velocity of grain `k`, rad/s.
    #[inline]
    pub fn angular_velocity_of(&self, k: usize) -> DVec3 {
        DVec3::new(self.angular_velocity[0][k], self.angular_velocity[1][k], self.angular_velocity[2][k])
    }
}

/// Read-only inputs of a contact-law block call.
#[derive(Clone, Copy)]
pub struct PairContext<'a> {
    /// Grain state (positions, velocities, radii, masses), per component.
    pub grains: GrainArrays<'a>,
    /// The box (for minimum-image separations along periodic axes).
    pub domain: &'a Domain,
    /// Time step, s.
    pub dt: f64,
}

/// One block of candidate pairs `(i[k], j[k])` with their tangential springs and the
/// slots for their results, all per component. The core hands a law a few hundred to a
/// few thousand pairs per call.
pub struct PairBlock<'a> {
    /// First grain of each pair (lower index), indices into [`GrainArrays`].
    pub i: &'a [u32],
    /// Second grain of each pair.
    pub j: &'a [u32],
    /// Tangential spring δ_t of each pair as seen from grain `i`, m (x, y, z); updated in
    /// place.
    pub history: [&'a mut [f64]; 3],
    /// Output: each pair's force and torques, per component (so that a vectorised law
    /// stores whole vectors).
    pub result: PairResults<'a>,
    /// Output, only on sampled steps (empty slices otherwise): magnitude of the normal
    /// force, N (0 when not touching), for the contact pressure of Fig 9.
    pub normal_force: &'a mut [f64],
    /// Output, only on sampled steps (empty otherwise): overlap δ_n = r_i + r_j − |x_j −
    /// x_i|, m (≤ 0 when not touching), for the contact count.
    pub overlap: &'a mut [f64],
}

impl PairBlock<'_> {
    /// Number of pairs in the block.
    #[inline]
    pub fn len(&self) -> usize {
        self.i.len()
    }
    /// Whether the block is empty.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.i.is_empty()
    }
    /// Whether this step is sampled (the diagnostic outputs are to be written).
    #[inline]
    pub fn diagnostics(&self) -> bool {
        !self.normal_force.is_empty()
    }
}

/// The per-component output slots of a [`PairBlock`]: force on `i` (N), torque on `i`
/// and torque on `j` (N m), one slice per component, each as long as the block.
pub struct PairResults<'a> {
    /// Force on grain `i` (x, y, z), N.
    pub force: [&'a mut [f64]; 3],
    /// Torque on grain `i` (x, y, z), N m.
    pub torque_i: [&'a mut [f64]; 3],
    /// Torque on grain `j` (x, y, z), N m.
    pub torque_j: [&'a mut [f64]; 3],
}

impl PairResults<'_> {
    /// Number of slots.
    #[inline]
    pub fn len(&self) -> usize {
        self.force[0].len()
    }
    /// Whether there are none.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Whether all nine slices have `n` entries.
    pub fn all_len(&self, n: usize) -> bool {
        self.force.iter().chain(&self.torque_i).chain(&self.torque_j).all(|s| s.len() == n)
    }
    /// Writes pair `k`'s result.
    #[inline]
    pub fn set(&mut self, k: usize, r: PairResult) {
        for a in 0..3 {
            self.force[a][k] = r.force[a];
            self.torque_i[a][k] = r.torque_i[a];
            self.torque_j[a][k] = r.torque_j[a];
        }
    }
    /// Pair `k`'s result.
    #[inline]
    pub fn get(&self, k: usize) -> PairResult {
        PairResult {
            force: [self.force[0][k], self.force[1][k], self.force[2][k]],
            torque_i: [self.torque_i[0][k], self.torque_i[1][k], self.torque_i[2][k]],
            torque_j: [self.torque_j[0][k], self.torque_j[1][k], self.torque_j[2][k]],
        }
    }
    /// Sets every slot to zero.
    pub fn fill_zero(&mut self) {
        for s in self.force.iter_mut().chain(self.torque_i.iter_mut()).chain(self.torque_j.iter_mut()) {
            s.fill(0.0);
        }
    }
}

/// What a pair passes on to its grains each step.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PairResult {
    /// Force on grain `i` (grain `j` gets the opposite), N.
    pub force: [f64; 3],
    /// Torque on grain `i`, N m.
    pub torque_i: [f64; 3],
    /// Torque on grain `j`, N m.
    pub torque_j: [f64; 3],
}

/// Inputs of one grain pair, for [`PairLaw::pair`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PairInput {
    /// Separation x_j − x_i (minimum image), m.
    pub d: DVec3,
    /// Radius of grain i, m.
    pub ri: f64,
    /// Radius of grain j, m.
    pub rj: f64,
    /// Velocity of grain i, m/s.
    pub vi: DVec3,
    /// Velocity of grain j, m/s.
    pub vj: DVec3,
    /// Angular velocity of grain i, rad/s.
    pub wi: DVec3,
    /// Angular velocity of grain j, rad/s.
    pub wj: DVec3,
    /// Mass of grain i, kg (for mass-scaled damping).
    pub mi: f64,
    /// Mass of grain j, kg.
    pub mj: f64,
}

/// Result of one pair: forces and torques (N, N m) and diagnostics.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PairForce {
    /// Force on grain `i` (grain `j` gets the opposite), N.
    pub force: DVec3,
    /// Torque on grain `i`, N m.
    pub torque_i: DVec3,
    /// Torque on grain `j`, N m.
    pub torque_j: DVec3,
    /// Magnitude of the normal force, N (0 when not touching).
    pub normal_force: f64,
    /// Overlap δ_n = r_i + r_j − |x_j − x_i|, m (≤ 0 when not touching).
    pub overlap: f64,
}

/// One grain touching one wall, filled by the core; the law writes `force`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WallContact {
    /// Grain index.
    pub grain: u32,
    /// Wall index.
    pub wall: u32,
    /// Overlap r − distance, m (> 0).
    pub overlap: f64,
    /// Approach speed along the wall normal (positive when closing), m/s.
    pub approach_speed: f64,
    /// Output: normal force magnitude pushing the grain away from the wall, N (≥ 0).
    pub force: f64,
}

/// The tangential part of one grain-wall contact on a wall with friction (μ_w > 0),
/// one per [`WallContact`] of the step and in its order; the core fills the inputs and
/// carries `spring` from step to step while the grain touches the wall (a contact that
/// opens forgets it, as a pair's does), the law writes `spring` and `force`. The core
/// adds `force` to the grain and the torque (−r n) × `force`, r the grain's radius.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WallFriction {
    /// Coulomb friction coefficient μ_w of the wall (0: the law leaves the entry alone).
    pub friction: f64,
    /// The wall's unit normal, pointing into the grains.
    pub normal: DVec3,
    /// Velocity of the grain's contact point relative to the wall, tangential part,
    /// v_t = v + ω × (−r n) − ((v + ω × (−r n))·n) n, m/s (walls move along their normal
    /// only).
    pub tangential_velocity: DVec3,
    /// In: the tangential spring (elastic tangential displacement) of the last step, m;
    /// out: this step's, in the wall's plane.
    pub spring: DVec3,
    /// Output: the tangential (friction) force on the grain, N (|force| ≤ μ_w times the
    /// contact's normal force).
    pub force: DVec3,
}

impl WallFriction {
    /// The torque of the friction force on a grain of radius `r` (m) about its centre,
    /// (−r n) × force, N m.
    #[inline]
    pub fn torque(&self, r: f64) -> DVec3 {
        (self.normal * -r).cross(self.force)
    }
}

/// Inputs of a grain-wall contact call.
#[derive(Clone, Copy)]
pub struct WallContext<'a> {
    /// Grain state, per component.
    pub grains: GrainArrays<'a>,
    /// The box.
    pub domain: &'a Domain,
    /// Time step, s.
    pub dt: f64,
}
