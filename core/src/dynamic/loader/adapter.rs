//! The core's grain and contact arrays against the structs of the ABI.
//!
//! ABI version 2 passes the kernel's per-component arrays as they are: [`columns`] is
//! the pointer view of the core's [`GrainArrays`]; `max_stiffness`, called outside a step
//! on the grain set's records, gets a column copy ([`OwnedColumns`]).
//!
//! ABI version 1 passes one record per grain and per pair (`DVec3` positions, `PairC`,
//! `PairForceC`). The core's kernel keeps one array per component ([`crate::kernel`]), so
//! the grain state is copied into records once per step ([`AbiMirror`], filled by
//! `begin_step`; a caller that did not call it gets a copy made on the spot), and each
//! block's pairs, springs and results are copied in and out (see `law`). The layout
//! checks below say where the core's structs already have the ABI's layout: the wall
//! contacts are then passed as they are, and converted otherwise.

use std::mem::{align_of, offset_of, size_of};

use esker_plugin_abi as abi;
use glam::DVec3;

use crate::geometry::Domain;
use crate::grains::GrainSet;
use crate::neighbors::Pair;
use crate::plugin::{GrainArrays, PairForce, WallContact};

/// Whether the core's `Pair` has the ABI's layout (then chunks are passed without copies).
pub const PAIR_LAYOUT_MATCHES: bool = size_of::<Pair>() == size_of::<abi::PairC>()
    && align_of::<Pair>() == align_of::<abi::PairC>()
    && offset_of!(Pair, i) == offset_of!(abi::PairC, i)
    && offset_of!(Pair, j) == offset_of!(abi::PairC, j);

/// Whether the core's `PairForce` has the ABI's layout.
pub const PAIR_FORCE_LAYOUT_MATCHES: bool = size_of::<PairForce>() == size_of::<abi::PairForceC>()
    && align_of::<PairForce>() == align_of::<abi::PairForceC>()
    && offset_of!(PairForce, force) == offset_of!(abi::PairForceC, force)
    && offset_of!(PairForce, torque_i) == offset_of!(abi::PairForceC, torque_i)
    && offset_of!(PairForce, torque_j) == offset_of!(abi::PairForceC, torque_j)
    && offset_of!(PairForce, normal_force) == offset_of!(abi::PairForceC, normal_force)
    && offset_of!(PairForce, overlap) == offset_of!(abi::PairForceC, overlap);

/// Whether the core's `WallContact` has the ABI's layout.
pub const WALL_LAYOUT_MATCHES: bool = size_of::<WallContact>() == size_of::<abi::WallContactC>()
    && align_of::<WallContact>() == align_of::<abi::WallContactC>()
    && offset_of!(WallContact, grain) == offset_of!(abi::WallContactC, grain)
    && offset_of!(WallContact, wall) == offset_of!(abi::WallContactC, wall)
    && offset_of!(WallContact, overlap) == offset_of!(abi::WallContactC, overlap)
    && offset_of!(WallContact, approach_speed) == offset_of!(abi::WallContactC, approach_speed)
    && offset_of!(WallContact, force) == offset_of!(abi::WallContactC, force);

/// The ABI's view of the core's grain set (for `max_stiffness`, called outside a step).
pub(super) fn grain_arrays(g: &GrainSet) -> abi::GrainArrays {
    abi::GrainArrays {
        count: g.len(),
        position: g.position.as_ptr(),
        velocity: g.velocity.as_ptr(),
        angular_velocity: g.angular_velocity.as_ptr(),
        radius: g.radius.as_ptr(),
        mass: g.mass.as_ptr(),
    }
}

/// The ABI's box.
pub(super) fn domain_c(d: &Domain) -> abi::DomainC {
    let p = d.periodic;
    abi::DomainC { lo: d.lo, hi: d.hi, periodic: p[0] as u32 | (p[1] as u32) << 1 | (p[2] as u32) << 2 }
}

/// ABI version 2's view of the kernel's grain columns.
pub(super) fn columns(g: &GrainArrays<'_>) -> abi::GrainColumnsC {
    let c = |s: [&[f64]; 3]| abi::ColumnsC { x: s[0].as_ptr(), y: s[1].as_ptr(), z: s[2].as_ptr() };
    abi::GrainColumnsC {
        count: g.len(),
        position: c(g.position),
        velocity: c(g.velocity),
        angular_velocity: c(g.angular_velocity),
        radius: g.radius.as_ptr(),
        mass: g.mass.as_ptr(),
    }
}

/// A grain set's state copied into columns (for ABI version 2's `max_stiffness`).
pub(super) struct OwnedColumns {
    vecs: [[Vec<f64>; 3]; 3],
    radius: Vec<f64>,
    mass: Vec<f64>,
}

impl OwnedColumns {
    /// The columns of `g`.
    pub(super) fn from_set(g: &GrainSet) -> Self {
        let split = |v: &[DVec3]| [0, 1, 2].map(|a| v.iter().map(|x| x[a]).collect::<Vec<f64>>());
        OwnedColumns {
            vecs: [split(&g.position), split(&g.velocity), split(&g.angular_velocity)],
            radius: g.radius.clone(),
            mass: g.mass.clone(),
        }
    }

    /// The ABI's view of the columns (valid while `self` lives).
    pub(super) fn columns(&self) -> abi::GrainColumnsC {
        let c = |s: &[Vec<f64>; 3]| abi::ColumnsC { x: s[0].as_ptr(), y: s[1].as_ptr(), z: s[2].as_ptr() };
        abi::GrainColumnsC {
            count: self.radius.len(),
            position: c(&self.vecs[0]),
            velocity: c(&self.vecs[1]),
            angular_velocity: c(&self.vecs[2]),
            radius: self.radius.as_ptr(),
            mass: self.mass.as_ptr(),
        }
    }
}

/// The grain state in the records of ABI version 1, copied from the kernel's
/// per-component arrays once per step.
#[derive(Default)]
pub(super) struct AbiMirror {
    position: Vec<DVec3>,
    velocity: Vec<DVec3>,
    angular_velocity: Vec<DVec3>,
    pub(super) radius: Vec<f64>,
    mass: Vec<f64>,
}

impl AbiMirror {
    /// Copies the grain state into the records.
    pub(super) fn fill(&mut self, g: &GrainArrays<'_>) {
        let n = g.len();
        let vecs = |dst: &mut Vec<DVec3>, src: [&[f64]; 3]| {
            dst.clear();
            dst.extend((0..n).map(|k| DVec3::new(src[0][k], src[1][k], src[2][k])));
        };
        vecs(&mut self.position, g.position);
        vecs(&mut self.velocity, g.velocity);
        vecs(&mut self.angular_velocity, g.angular_velocity);
        self.radius.clear();
        self.radius.extend_from_slice(g.radius);
        self.mass.clear();
        self.mass.extend_from_slice(g.mass);
    }

    /// The ABI's view of the records.
    pub(super) fn arrays(&self) -> abi::GrainArrays {
        abi::GrainArrays {
            count: self.radius.len(),
            position: self.position.as_ptr(),
            velocity: self.velocity.as_ptr(),
            angular_velocity: self.angular_velocity.as_ptr(),
            radius: self.radius.as_ptr(),
            mass: self.mass.as_ptr(),
        }
    }
}

/// The mirror made by `begin_step` when it holds these grains, else a copy made now
/// in `local` (a caller that did not call `begin_step`).
pub(super) fn guard_or_copy<'a>(mirror: &'a AbiMirror, grains: &GrainArrays<'_>, local: &'a mut Option<AbiMirror>) -> &'a AbiMirror {
    if mirror.radius.len() == grains.len() {
        mirror
    } else {
        let mut m = AbiMirror::default();
        m.fill(grains);
        local.insert(m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn core_structs_share_the_abi_layout() {
        // The pair chunks (the hot path) go without copies; if this fails the law still
        // works, but through per-chunk copies. `WallContact` is not `#[repr(C)]` and rustc
        // reorders it today, so wall contacts (a few per step) are converted.
        #[allow(clippy::assertions_on_constants)]
        {
            assert!(PAIR_LAYOUT_MATCHES && PAIR_FORCE_LAYOUT_MATCHES);
        }
        assert_eq!(size_of::<DVec3>(), 24);
    }
}
