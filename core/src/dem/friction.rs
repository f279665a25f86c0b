//! Wall friction between steps: the tangential part of each grain-wall contact on a wall
//! whose contact law gives it friction ([`ContactLaw::wall_friction`]), and the springs
//! those contacts carry from one step to the next.
//!
//! Each step, after the law's normal forces, [`WallFrictionState::prepare`] makes one
//! [`WallFriction`] per wall contact (in the contacts' order): the wall's μ_w and normal,
//! the tangential velocity of the grain's contact point, and the spring the same grain
//! had on the same wall in the last step (zero for a new contact). The law writes the
//! spring and the friction force ([`ContactLaw::wall_friction_forces`]); the sweep adds the
//! force and the torque (−r n) × f_t to the grain. [`WallFrictionState::keep`] stores the
//! springs by grain id and wall index, so they survive the reordering of a neighbour
//! rebuild; restart files hold them (the checkpoint's extras).
//!
//! When every wall is frictionless (the default, the paper's walls) nothing here runs
//! beyond one question to the law per wall and step, and no value changes.

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::geometry::Wall;
use crate::kernel::HotGrains;
use crate::plugin::{ContactLaw, WallContact, WallFriction};

/// The tangential spring of one grain-wall contact, kept between steps.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub(crate) struct WallSpring {
    /// The grain's id (stable across reorders).
    pub(crate) id: u32,
    /// The wall's index in `world.walls`.
    pub(crate) wall: u32,
    /// The spring, m.
    pub(crate) spring: [f64; 3],
}

/// The wall-friction state of the grain scene.
#[derive(Default)]
pub(super) struct WallFrictionState {
    /// This step's tangential parts, one per wall contact; empty when no wall has
    /// friction.
    pub(super) entries: Vec<WallFriction>,
    /// The springs of the last step's contacts on walls with friction, sorted by
    /// (grain id, wall).
    pub(super) springs: Vec<WallSpring>,
    /// μ_w of each wall this step (scratch).
    mu: Vec<f64>,
    /// The walls' names when the springs were kept (a stage that adds or removes walls
    /// renumbers them: the springs are then forgotten).
    names: Vec<String>,
}

impl WallFrictionState {
    /// Forgets every contact (no walls, or the walls changed).
    pub(super) fn clear(&mut self) {
        self.entries.clear();
        self.springs.clear();
    }

    /// Fills [`WallFrictionState::entries`] for this step's `contacts`; returns whether
    /// some wall has friction (then the law's friction call and [`Self::keep`] follow).
    pub(super) fn prepare(&mut self, law: &dyn ContactLaw, walls: &[Wall], g: &HotGrains, contacts: &[WallContact]) -> bool {
        self.mu.clear();
        self.mu.extend(walls.iter().map(|w| law.wall_friction(&w.name)));
        self.entries.clear();
        if !self.mu.iter().any(|&m| m > 0.0) {
            self.springs.clear();
            return false;
        }
        if self.names.len() != walls.len() || self.names.iter().zip(walls).any(|(a, w)| *a != w.name) {
            // Springs restored from a restart file were kept under these walls (the
            // checkpoint holds the walls too); otherwise the walls changed.
            if !self.names.is_empty() {
                self.springs.clear();
            }
            self.names = walls.iter().map(|w| w.name.clone()).collect();
        }
        self.entries.extend(contacts.iter().map(|c| {
            let mu = self.mu[c.wall as usize];
            if !(mu > 0.0) {
                return WallFriction::default();
            }
            let i = c.grain as usize;
            let n = walls[c.wall as usize].normal;
            let point = g.velocity.get(i) + g.angular_velocity.get(i).cross(n * -g.radius[i]);
            let tangential_velocity = point - n * point.dot(n);
            let key = (g.id[i], c.wall);
            let spring = match self.springs.binary_search_by_key(&key, |s| (s.id, s.wall)) {
                Ok(k) => DVec3::from_array(self.springs[k].spring),
                Err(_) => DVec3::ZERO,
            };
            WallFriction { friction: mu, normal: n, tangential_velocity, spring, force: DVec3::ZERO }
        }));
        true
    }

    /// Keeps this step's springs for the next step (after the law wrote them).
    pub(super) fn keep(&mut self, g: &HotGrains, contacts: &[WallContact]) {
        self.springs.clear();
        for (c, e) in contacts.iter().zip(&self.entries) {
            if e.friction > 0.0 {
                self.springs.push(WallSpring { id: g.id[c.grain as usize], wall: c.wall, spring: e.spring.to_array() });
            }
        }
        self.springs.sort_unstable_by_key(|s| (s.id, s.wall));
    }
}
