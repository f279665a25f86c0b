//! Scene geometry: the simulation box ([`Domain`]) with optional periodic axes, and
//! planar walls ([`Wall`], [`WallSet`]).
//!
//! A wall is a plane with a unit normal `n` pointing into the grains; a grain centre at
//! `x` lies at signed distance `n·x − offset` from it and touches it when that distance is
//! below its radius. Static walls never move; dynamic walls move along their normal under
//! the grains' push and a prescribed external load (the ice wall).

use glam::DVec3;
use serde::{Deserialize, Serialize};

/// Minimum image of one component `d` along a periodic axis of length `l` (> 0).
#[inline(always)]
fn min_image_1d(d: f64, l: f64) -> f64 {
    let half = 0.5 * l;
    if d > half {
        if d <= 1.5 * l {
            d - l
        } else {
            d - l * (d / l).round()
        }
    } else if d < -half {
        if d >= -1.5 * l {
            d + l
        } else {
            d - l * (d / l).round()
        }
    } else {
        d
    }
}

/// `x` wrapped into `[lo, hi)` along a periodic axis of length `l = hi − lo`.
#[inline(always)]
fn wrap_1d(x: f64, lo: f64, hi: f64, l: f64) -> f64 {
    if x >= lo && x < hi {
        x
    } else {
        let shifted = if x >= hi { x - l } else { x + l };
        if shifted >= lo && shifted < hi {
            shifted
        } else {
            lo + (x - lo).rem_euclid(l)
        }
    }
}

/// The box the grains live in, with periodic axes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Domain {
    /// Lower corner, m.
    pub lo: DVec3,
    /// Upper corner, m.
    pub hi: DVec3,
    /// Whether x, y, z are periodic.
    pub periodic: [bool; 3],
}

impl Domain {
    /// Edge lengths, m.
    #[inline]
    pub fn size(&self) -> DVec3 {
        self.hi - self.lo
    }

    /// The minimum-image form of a separation vector along periodic axes.
    ///
    /// Separations within 1.5 box lengths (every pair and skin test) take a compare and
    /// one add; larger ones fall back to rounding.
    #[inline(always)]
    pub fn min_image(&self, mut d: DVec3) -> DVec3 {
        let l = self.size();
        if self.periodic[0] {
            d.x = min_image_1d(d.x, l.x);
        }
        if self.periodic[1] {
            d.y = min_image_1d(d.y, l.y);
        }
        if self.periodic[2] {
            d.z = min_image_1d(d.z, l.z);
        }
        d
    }

    /// Wraps a position into the box along periodic axes.
    ///
    /// A grain that crossed a face by less than a box length (every step: grains move
    /// less than half a radius) is shifted by one length; farther ones fall back to the
    /// Euclidean remainder.
    #[inline(always)]
    pub fn wrap(&self, mut x: DVec3) -> DVec3 {
        let l = self.size();
        if self.periodic[0] {
            x.x = wrap_1d(x.x, self.lo.x, self.hi.x, l.x);
        }
        if self.periodic[1] {
            x.y = wrap_1d(x.y, self.lo.y, self.hi.y, l.y);
        }
        if self.periodic[2] {
            x.z = wrap_1d(x.z, self.lo.z, self.hi.z, l.z);
        }
        x
    }

    /// [`Domain::wrap`] of one coordinate along axis `a` (0, 1, 2), with the same bits.
    #[inline(always)]
    pub fn wrap_axis(&self, a: usize, x: f64) -> f64 {
        if self.periodic[a] {
            wrap_1d(x, self.lo[a], self.hi[a], self.hi[a] - self.lo[a])
        } else {
            x
        }
    }

    /// Whether a position is inside the box, allowing `margin` outside along
    /// non-periodic axes.
    #[inline]
    pub fn contains(&self, x: DVec3, margin: f64) -> bool {
        (0..3).all(|a| self.periodic[a] || (x[a] >= self.lo[a] - margin && x[a] <= self.hi[a] + margin))
    }
}

/// How a wall moves.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum WallMotion {
    /// Never moves.
    Static,
    /// Moves along its normal with the given mass (kg) under the grains' push and
    /// [`Wall::external_force`].
    Dynamic {
        /// Wall mass, kg.
        mass: f64,
    },
}

/// A frictionless plane.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Wall {
    /// Name for observables and messages (`ice`, `x-`, ...).
    pub name: String,
    /// Unit normal pointing into the grains.
    pub normal: DVec3,
    /// Plane offset: points `p` on the wall satisfy `n·p = offset`, m.
    pub offset: f64,
    /// Velocity along the normal, m/s.
    pub velocity: f64,
    /// Acceleration along the normal, m/s².
    pub acceleration: f64,
    /// Previous acceleration (Taylor jerk), m/s².
    pub prev_acceleration: f64,
    /// How the wall moves.
    pub motion: WallMotion,
    /// Prescribed external force along the normal (towards the grains when positive), N.
    pub external_force: f64,
    /// Total normal force the grains exert on the wall in the last step, N (≥ 0, pushing
    /// the wall against its normal).
    pub grain_force: f64,
    /// Area over which `grain_force` is spread for the stress observable, m².
    pub area: f64,
}

impl Wall {
    /// A static wall through `point` with inward normal `normal`.
    pub fn fixed(name: &str, normal: DVec3, point: DVec3, area: f64) -> Self {
        let normal = normal.normalize();
        Self {
            name: name.to_string(),
            normal,
            offset: normal.dot(point),
            velocity: 0.0,
            acceleration: 0.0,
            prev_acceleration: 0.0,
            motion: WallMotion::Static,
            external_force: 0.0,
            grain_force: 0.0,
            area,
        }
    }

    /// Signed distance of `x` from the wall along its normal, m.
    #[inline]
    pub fn distance(&self, x: DVec3) -> f64 {
        self.normal.dot(x) - self.offset
    }

    /// Normal stress the grains put on the wall, Pa.
    pub fn grain_stress(&self) -> f64 {
        if self.area > 0.0 {
            self.grain_force / self.area
        } else {
            0.0
        }
    }
}

/// The walls of a scene.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct WallSet {
    /// The walls, in the order they were added.
    pub walls: Vec<Wall>,
}

impl WallSet {
    /// Adds a wall and returns its index.
    pub fn add(&mut self, wall: Wall) -> usize {
        self.walls.push(wall);
        self.walls.len() - 1
    }

    /// Index of the wall with this name.
    pub fn find(&self, name: &str) -> Option<usize> {
        self.walls.iter().position(|w| w.name == name)
    }
}
