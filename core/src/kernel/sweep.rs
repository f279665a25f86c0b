//! The grain pass of the step: gather, accelerations and the third-order Taylor update.
//!
//! For each grain, in fixed blocks of [`GRAIN_CHUNK`] grains run in parallel:
//! 1. the force starts from its wall contacts (in wall order) or, when a module adds
//!    forces of its own, from the accumulators the modules filled; the torque from zero
//!    or those accumulators;
//! 2. its pair results are added in pair order: first the pairs it is `j` of (their `i`
//!    is lower, so their rows come first), subtracting the force, then its own row;
//! 3. gravity m g, the accelerations under the grain's flags (fixed, vertical only, no
//!    rotation) and the explicit third-order Taylor update (Kruggel-Emden et al. 2008)
//!    with the jerk from the backward difference of accelerations.
//!
//! The pass returns the largest move (in radii, squared) and the largest drift since the
//! last neighbour build (squared); maxima are exact in any order. No force array is
//! cleared or written per step: the sums live in registers, and only a sampled step
//! writes the force, torque and contact-force sum of each grain.

use glam::DVec3;
use rayon::prelude::*;

use super::{HotGrains, HotPairs, SharedMut, GRAIN_CHUNK};
use crate::geometry::{Domain, Wall};
use crate::grains::GrainFlags;
use crate::plugin::{WallContact, WallFriction};

/// Where each grain's force starts before the pair forces are added.
pub enum ForceStart<'a> {
    /// The wall contacts only (sorted by grain, then wall).
    Walls,
    /// Accumulators the modules filled (wall contacts included), per grain: force (N)
    /// and torque (N m).
    Accumulators(&'a [DVec3], &'a [DVec3]),
    /// The wall contacts, then one force per grain (N) that a module keeps as a field
    /// of its own (the fluid's Eq 12 force): the sums of `Accumulators` filled with the
    /// wall contacts and then that force, without the accumulators.
    WallsThen(&'a [DVec3]),
}

/// Per-grain outputs of a sampled step.
pub struct Sampled<'a> {
    /// Total force of the step, N.
    pub force: &'a mut Vec<DVec3>,
    /// Total torque of the step, N m.
    pub torque: &'a mut Vec<DVec3>,
    /// Sum of contact normal forces (grains and walls), N.
    pub normal_force_sum: &'a mut Vec<f64>,
}

/// Settings of one pass.
pub struct SweepParams<'a> {
    /// Measure each grain's drift from its reference position (the second of
    /// [`SweepMaxima`]; ∞ when false or without reference positions).
    pub drift: bool,
    /// Time step, s.
    pub dt: f64,
    /// Uniform gravity, m/s².
    pub gravity: DVec3,
    /// Integrate rotation.
    pub rotation: bool,
    /// No previous acceleration yet (first step of a scene): the jerk is zero.
    pub first: bool,
    /// The box (wrapping, drift).
    pub domain: &'a Domain,
    /// Walls (normals of the wall contacts).
    pub walls: &'a [Wall],
    /// The tangential parts of the wall contacts, one per contact in their order, or
    /// empty when no wall has friction.
    pub wall_friction: &'a [WallFriction],
    /// This step's wall contacts, sorted by grain, then wall.
    pub wall_contacts: &'a [WallContact],
}

/// Maxima found by the pass.
#[derive(Debug, Clone, Copy, Default)]
pub struct SweepMaxima {
    /// Largest move of the step in radii, squared (∞ for a non-finite move).
    pub move_sq: f64,
    /// Largest squared drift since the last neighbour build, m² (∞ when unknown).
    pub drift_sq: f64,
}

/// The force, torque and contact normal-force sum of one grain, summed in pair order by
/// the fused step's rows (see [`super::step`]): one 64-byte line per grain.
#[derive(Debug, Clone, Copy, Default)]
#[repr(C, align(64))]
pub(crate) struct GrainSum {
    /// Force, N.
    pub f: [f64; 3],
    /// Sum of contact normal forces, N (sampled steps only).
    pub nsum: f64,
    /// Torque, N m.
    pub t: [f64; 3],
    _pad: f64,
}

/// Where the fused step keeps each grain's [`GrainSum`]: the entry `(i - origin) & mask`
/// from `base`. For the whole array (one entry per grain) `origin` is 0 and `mask` all
/// ones; for a thread's ring (see [`super::step`]) `mask` is the ring's length (a power
/// of two, a multiple of the fused step's block) minus one and `origin` the start of
/// the thread's range, so that a block's grains have consecutive entries.
#[derive(Clone, Copy)]
pub(crate) struct Slots {
    base: SharedMut<GrainSum>,
    origin: usize,
    mask: usize,
}

impl Slots {
    /// One entry per grain, at `base[i]`.
    pub(crate) fn whole(base: *mut GrainSum) -> Self {
        Self { base: SharedMut(base), origin: 0, mask: usize::MAX }
    }

    /// A ring of `len` entries (a power of two) for the grains from `origin` on.
    pub(crate) fn ring(base: *mut GrainSum, origin: usize, len: usize) -> Self {
        debug_assert!(len.is_power_of_two());
        Self { base: SharedMut(base), origin, mask: len - 1 }
    }

    /// The entry of grain `i`. Safety: the storage holds it (and `i >= origin`).
    #[inline(always)]
    pub(crate) unsafe fn at(&self, i: usize) -> *mut GrainSum {
        // SAFETY: the caller's contract.
        unsafe { self.base.0.add(i.wrapping_sub(self.origin) & self.mask) }
    }
}

/// Raw access to the arrays of the grain pass, so that parallel tasks can integrate
/// disjoint grain ranges while other tasks compute pair rows (see [`super::step`]).
pub(crate) struct GrainPass<'a> {
    radius: &'a [f64],
    mass: &'a [f64],
    inv_m: &'a [f64],
    inv_i: &'a [f64],
    flags: &'a [u8],
    reference: Option<[&'a [f64]; 3]>,
    position: [SharedMut<f64>; 3],
    velocity: [SharedMut<f64>; 3],
    angular_velocity: [SharedMut<f64>; 3],
    acceleration: [SharedMut<f64>; 3],
    angular_acceleration: [SharedMut<f64>; 3],
    displacement: [SharedMut<f64>; 3],
    out: Option<(SharedMut<DVec3>, SharedMut<DVec3>, SharedMut<f64>)>,
    start: ForceStart<'a>,
    s: &'a SweepParams<'a>,
    row: &'a [u32],
    as_j_start: &'a [u32],
    as_j: &'a [u32],
    result: [&'a [f64]; 9],
    normal_force: &'a [f64],
    diag: bool,
    /// The sums the rows scattered (the fused step); None: gather the pair results.
    sums: Option<SharedMut<GrainSum>>,
}

// SAFETY: tasks touch disjoint grain ranges of the written arrays (see `range`).
unsafe impl Send for GrainPass<'_> {}
unsafe impl Sync for GrainPass<'_> {}

impl<'a> GrainPass<'a> {
    /// Sets up the pass. The per-pair arrays are read through raw pointers: `pairs`'
    /// result arrays are written by the pair rows while the pass runs, and
    /// [`GrainPass::range`] reads only the entries of rows that are complete.
    pub(crate) fn new(
        g: &'a mut HotGrains,
        p: &'a HotPairs,
        s: &'a SweepParams<'a>,
        start: ForceStart<'a>,
        sampled: Option<Sampled<'a>>,
    ) -> Self {
        let n = g.len();
        let diag = p.normal_force.len() == p.len() && sampled.is_some();
        let out = sampled.map(|o| {
            o.force.resize(n, DVec3::ZERO);
            o.torque.resize(n, DVec3::ZERO);
            o.normal_force_sum.resize(n, 0.0);
            (SharedMut(o.force.as_mut_ptr()), SharedMut(o.torque.as_mut_ptr()), SharedMut(o.normal_force_sum.as_mut_ptr()))
        });
        match &start {
            ForceStart::Accumulators(f, t) => assert!(f.len() == n && t.len() == n, "force accumulators of another length"),
            ForceStart::WallsThen(f) => assert!(f.len() == n, "a module's grain forces of another length"),
            ForceStart::Walls => {}
        }
        assert!(p.row.len() == n + 1 && p.as_j_start.len() == n + 1, "pair incidence made for another grain count");
        let ptr3 = |v: &mut super::Vec3s| [SharedMut(v.x.as_mut_ptr()), SharedMut(v.y.as_mut_ptr()), SharedMut(v.z.as_mut_ptr())];
        let has_ref = s.drift && g.reference.len() == n;
        let reference = if has_ref {
            // SAFETY: the reference positions are not written during a step.
            Some(unsafe {
                [
                    std::slice::from_raw_parts(g.reference.x.as_ptr(), n),
                    std::slice::from_raw_parts(g.reference.y.as_ptr(), n),
                    std::slice::from_raw_parts(g.reference.z.as_ptr(), n),
                ]
            })
        } else {
            None
        };
        // SAFETY: as `reference`: not written during a step.
        let ro = |v: &Vec<f64>| unsafe { std::slice::from_raw_parts(v.as_ptr(), v.len()) };
        let (radius, mass, inv_m, inv_i) = (ro(&g.radius), ro(&g.mass), ro(&g.inv_mass), ro(&g.inv_inertia));
        // SAFETY: as above.
        let flags = unsafe { std::slice::from_raw_parts(g.flags.as_ptr(), n) };
        GrainPass {
            radius,
            mass,
            inv_m,
            inv_i,
            flags,
            reference,
            position: ptr3(&mut g.position),
            velocity: ptr3(&mut g.velocity),
            angular_velocity: ptr3(&mut g.angular_velocity),
            acceleration: ptr3(&mut g.acceleration),
            angular_acceleration: ptr3(&mut g.angular_acceleration),
            displacement: ptr3(&mut g.displacement),
            out,
            start,
            s,
            row: &p.row,
            as_j_start: &p.as_j_start,
            as_j: &p.as_j,
            // SAFETY: a read-only view of the results that the rows fill in while the
            // pass runs; entries are read only after their row has been written (the
            // order of `super::step`).
            result: std::array::from_fn(|k| unsafe { std::slice::from_raw_parts(p.result.v[k].as_ptr(), p.result.v[k].len()) }),
            // SAFETY: as `view`.
            normal_force: unsafe { std::slice::from_raw_parts(p.normal_force.as_ptr(), p.normal_force.len()) },
            diag,
            sums: None,
        }
    }

    /// Takes each grain's force, torque and normal-force sum from `sums` (filled by
    /// [`GrainPass::init_sums`] and the rows) instead of gathering the pair results.
    /// Safety: `sums` has an entry per grain and outlives the pass.
    pub(crate) unsafe fn use_sums(&mut self, sums: &mut [GrainSum]) {
        assert!(sums.len() == self.radius.len(), "grain sums of another length");
        self.sums = Some(SharedMut(sums.as_mut_ptr()));
    }

    /// The start of grain `i`'s sums: its wall contacts (or the modules' accumulators)
    /// and the normal forces of its wall contacts; `wc` is the cursor into the sorted
    /// wall contacts (at or before `i`'s first one).
    #[inline(always)]
    fn start_of(&self, i: usize, wc: &mut usize) -> (DVec3, DVec3, f64) {
        let (contacts, walls, friction) = (self.s.wall_contacts, self.s.walls, self.s.wall_friction);
        let (mut f, mut t) = match &self.start {
            ForceStart::Walls | ForceStart::WallsThen(_) => (DVec3::ZERO, DVec3::ZERO),
            ForceStart::Accumulators(f, t) => (f[i], t[i]),
        };
        let walls_start = !matches!(self.start, ForceStart::Accumulators(..));
        let mut nsum = 0.0f64;
        while *wc < contacts.len() && contacts[*wc].grain as usize == i {
            let c = &contacts[*wc];
            if walls_start {
                f += walls[c.wall as usize].normal * c.force;
                // A wall with friction (the law's `wall_friction` > 0): its tangential
                // force and torque; frictionless contacts add nothing, not even a zero.
                if let Some(e) = friction.get(*wc).filter(|e| e.friction > 0.0) {
                    f += e.force;
                    t += e.torque(self.radius[i]);
                }
            }
            nsum += c.force;
            *wc += 1;
        }
        if let ForceStart::WallsThen(field) = &self.start {
            f += field[i];
        }
        (f, t, nsum)
    }

    /// Sets the sums of grains `lo..hi` to their start ([`GrainPass::start_of`]).
    /// Safety: [`GrainPass::use_sums`] was called, and no other task touches these sums.
    pub(crate) unsafe fn init_sums(&self, slots: Slots, lo: usize, hi: usize) {
        if self.sums.is_none() || lo >= hi {
            return;
        }
        // Every grain's start without its wall contacts, then the contacts of the range
        // in their order (by grain, then wall): per grain the operations of
        // `start_of` in the same order, so the same bits, without its per-grain test
        // of the contact list and of the kind of start.
        match &self.start {
            ForceStart::Walls | ForceStart::WallsThen(_) => {
                for i in lo..hi {
                    // SAFETY: the caller's contract.
                    unsafe { *slots.at(i) = GrainSum::default() };
                }
            }
            ForceStart::Accumulators(f, t) => {
                for i in lo..hi {
                    // SAFETY: the caller's contract.
                    unsafe { *slots.at(i) = GrainSum { f: f[i].to_array(), nsum: 0.0, t: t[i].to_array(), _pad: 0.0 } };
                }
            }
        }
        let (contacts, walls, friction) = (self.s.wall_contacts, self.s.walls, self.s.wall_friction);
        let walls_start = !matches!(self.start, ForceStart::Accumulators(..));
        let mut wc = contacts.partition_point(|c| (c.grain as usize) < lo);
        while wc < contacts.len() && (contacts[wc].grain as usize) < hi {
            let c = &contacts[wc];
            let i = c.grain as usize;
            // SAFETY: the caller's contract (lo <= i < hi).
            let s = unsafe { &mut *slots.at(i) };
            if walls_start {
                let mut f = DVec3::from_array(s.f);
                f += walls[c.wall as usize].normal * c.force;
                if let Some(e) = friction.get(wc).filter(|e| e.friction > 0.0) {
                    f += e.force;
                    s.t = (DVec3::from_array(s.t) + e.torque(self.radius[i])).to_array();
                }
                s.f = f.to_array();
            }
            s.nsum += c.force;
            wc += 1;
        }
        // The module's field after the wall contacts, as `start_of` adds it.
        if let ForceStart::WallsThen(field) = &self.start {
            for i in lo..hi {
                // SAFETY: the caller's contract.
                let s = unsafe { &mut *slots.at(i) };
                s.f = (DVec3::from_array(s.f) + field[i]).to_array();
            }
        }
    }

    /// Asks the CPU to bring the grain arrays that only the update reads (masses,
    /// flags, previous accelerations, displacements, reference positions) of grains
    /// `lo..hi` into cache, so that they arrive while the block's rows run. (Positions,
    /// velocities and spins the rows read anyway.) A hint: no effect on any value.
    pub(crate) fn prefetch(&self, lo: usize, hi: usize) {
        if lo >= hi {
            return;
        }
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
            let lines = |p: *const f64| {
                let mut k = lo & !7;
                while k < hi {
                    // SAFETY: a prefetch never faults; `k < hi <= len` anyway.
                    unsafe { _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(k).cast()) };
                    k += 8;
                }
            };
            for a in [self.radius, self.mass, self.inv_m, self.inv_i] {
                lines(a.as_ptr());
            }
            for a in [&self.acceleration, &self.angular_acceleration, &self.displacement] {
                for c in a {
                    lines(c.0.cast_const());
                }
            }
            if let Some(r) = self.reference {
                for c in r {
                    lines(c.as_ptr());
                }
            }
            let mut k = lo & !63;
            while k < hi {
                // SAFETY: as above.
                unsafe { _mm_prefetch::<_MM_HINT_T0>(self.flags.as_ptr().wrapping_add(k).cast()) };
                k += 64;
            }
        }
    }

    /// Integrates grains `lo..hi` from their complete sums with the vectorised update
    /// ([`super::update`]), which gives the bits of [`GrainPass::range`]; for steps that
    /// are not sampled. Safety: as [`GrainPass::range`], and [`GrainPass::use_sums`] was
    /// called and the sums of `lo..hi` hold their rows.
    pub(crate) unsafe fn update_block(&self, slots: Slots, lo: usize, hi: usize) -> (f64, f64) {
        if lo >= hi {
            return (0.0, 0.0);
        }
        assert!(self.sums.is_some(), "update_block without sums");
        let s = self.s;
        let sl = |a: &[SharedMut<f64>; 3]| {
            // SAFETY: the caller's contract: `lo..hi` is ours alone.
            unsafe { [a[0].slice(lo, hi), a[1].slice(lo, hi), a[2].slice(lo, hi)] }
        };
        let p = super::update::UpdateParams {
            dt: s.dt,
            gravity: s.gravity,
            first: s.first,
            rotation: s.rotation,
            domain: *s.domain,
        };
        let a = super::update::UpdateArrays {
            // SAFETY: as above.
            // (`lo..hi` lies in one block, so its entries are consecutive.)
            sums: unsafe { std::slice::from_raw_parts(slots.at(lo), hi - lo) },
            radius: &self.radius[lo..hi],
            mass: &self.mass[lo..hi],
            inv_m: &self.inv_m[lo..hi],
            inv_i: &self.inv_i[lo..hi],
            flags: &self.flags[lo..hi],
            reference: self.reference.map(|[x, y, z]| [&x[lo..hi], &y[lo..hi], &z[lo..hi]]),
            position: sl(&self.position),
            velocity: sl(&self.velocity),
            angular_velocity: sl(&self.angular_velocity),
            acceleration: sl(&self.acceleration),
            angular_acceleration: sl(&self.angular_acceleration),
            displacement: sl(&self.displacement),
        };
        super::update::update(super::pairs::vector_path(), &p, a)
    }

    /// Grain `i`'s force, torque and normal-force sum from its pairs' results, in pair
    /// order (the pairs it is `j` of, then its own row), starting from its wall contacts
    /// (`wc`: the cursor into the step's wall contacts, advanced past grain `i`).
    #[inline(always)]
    fn gather(&self, i: usize, wc: &mut usize) -> (DVec3, DVec3, f64) {
        let (row, ajs, aj) = (self.row, self.as_j_start, self.as_j);
        let res = self.result;
        let (nf, diag) = (self.normal_force, self.diag);
        let (mut f, mut t, mut nsum) = self.start_of(i, wc);
        for &e in &aj[ajs[i] as usize..ajs[i + 1] as usize] {
            let e = e as usize;
            f -= DVec3::new(res[0][e], res[1][e], res[2][e]);
            t += DVec3::new(res[6][e], res[7][e], res[8][e]);
            if diag {
                nsum += nf[e];
            }
        }
        for e in row[i] as usize..row[i + 1] as usize {
            f += DVec3::new(res[0][e], res[1][e], res[2][e]);
            t += DVec3::new(res[3][e], res[4][e], res[5][e]);
            if diag {
                nsum += nf[e];
            }
        }
        (f, t, nsum)
    }

    /// Integrates grains `lo..hi`; returns the largest move (squared, in radii) and
    /// drift (squared, m²).
    ///
    /// Safety: no other task integrates an overlapping range at the same time, every
    /// pair row that contains one of these grains is complete, and no pair row still to
    /// be computed reads one of these grains. With [`GrainPass::use_sums`] each grain
    /// takes its force, torque and normal-force sum from its (complete) sums instead of
    /// gathering its pairs.
    pub(crate) unsafe fn range(&self, lo: usize, hi: usize) -> (f64, f64) {
        let slots = self.sums.map(|s| Slots::whole(s.0));
        // SAFETY: the caller's contract.
        unsafe { self.range_in(slots, lo, hi) }
    }

    /// [`GrainPass::range`] with the sums in `slots` (None: gather the pair results).
    /// Safety: as [`GrainPass::range`], and `slots` holds the sums of `lo..hi`.
    pub(crate) unsafe fn range_in(&self, slots: Option<Slots>, lo: usize, hi: usize) -> (f64, f64) {
        if lo >= hi {
            return (0.0, 0.0);
        }
        let s = self.s;
        let sl = |a: &[SharedMut<f64>; 3]| {
            // SAFETY: the caller's contract: `lo..hi` is ours alone.
            unsafe { [a[0].slice(lo, hi), a[1].slice(lo, hi), a[2].slice(lo, hi)] }
        };
        let [px, py, pz] = sl(&self.position);
        let [vx, vy, vz] = sl(&self.velocity);
        let [wx, wy, wz] = sl(&self.angular_velocity);
        let [ax, ay, az] = sl(&self.acceleration);
        let [alx, aly, alz] = sl(&self.angular_acceleration);
        let [ddx, ddy, ddz] = sl(&self.displacement);
        // SAFETY: as above.
        let mut out = self.out.map(|(f, t, n)| unsafe { (f.slice(lo, hi), t.slice(lo, hi), n.slice(lo, hi)) });
        let dt = s.dt;
        let inv_dt = 1.0 / dt;
        let (dt2, dt3) = (dt * dt / 2.0, dt * dt * dt / 6.0);
        let (gravity, domain, first, rotation) = (s.gravity, s.domain, s.first, s.rotation);
        let contacts = s.wall_contacts;
        let mut wc = if slots.is_some() { 0 } else { contacts.partition_point(|c| (c.grain as usize) < lo) };
        let (mut max_mv, mut max_dr) = (0.0f64, 0.0f64);
        for k in 0..hi - lo {
            let i = lo + k;
            let r = self.radius[i];
            let (mut f, t, nsum) = if let Some(sums) = slots {
                // SAFETY: the caller's contract: grain `i` is ours and its rows are done.
                let q = unsafe { &*sums.at(i) };
                let (f, t, nsum) = (DVec3::from_array(q.f), DVec3::from_array(q.t), q.nsum);
                (f, t, nsum)
            } else {
                self.gather(i, &mut wc)
            };
            let inv_r = 1.0 / r;
            f += gravity * self.mass[i];
            if let Some((of, ot, on)) = out.as_mut() {
                of[k] = f;
                ot[k] = t;
                on[k] = nsum;
            }

            let fl = GrainFlags(self.flags[i]);
            let (acc, ang) = constrained(fl, f * self.inv_m[i], if rotation { t * self.inv_i[i] } else { DVec3::ZERO });
            let prev = if first { acc } else { DVec3::new(ax[k], ay[k], az[k]) };
            let (dx, nv) = taylor(fl, DVec3::new(vx[k], vy[k], vz[k]), acc, (acc - prev) * inv_dt, dt, dt2, dt3);
            let x = DVec3::new(
                domain.wrap_axis(0, px[k] + dx.x),
                domain.wrap_axis(1, py[k] + dx.y),
                domain.wrap_axis(2, pz[k] + dx.z),
            );
            px[k] = x.x;
            py[k] = x.y;
            pz[k] = x.z;
            vx[k] = nv.x;
            vy[k] = nv.y;
            vz[k] = nv.z;
            ddx[k] += dx.x;
            ddy[k] += dx.y;
            ddz[k] += dx.z;
            ax[k] = acc.x;
            ay[k] = acc.y;
            az[k] = acc.z;
            if rotation {
                let aprev = if first { ang } else { DVec3::new(alx[k], aly[k], alz[k]) };
                let w = spin(fl, DVec3::new(wx[k], wy[k], wz[k]), ang, (ang - aprev) * inv_dt, dt, dt2);
                wx[k] = w.x;
                wy[k] = w.y;
                wz[k] = w.z;
            }
            alx[k] = ang.x;
            aly[k] = ang.y;
            alz[k] = ang.z;
            let moved = dx.length_squared() * (inv_r * inv_r);
            max_mv = max_mv.max(if moved.is_nan() { f64::INFINITY } else { moved });
            if let Some([rx, ry, rz]) = self.reference {
                let d = domain.min_image(x - DVec3::new(rx[i], ry[i], rz[i])).length_squared();
                max_dr = max_dr.max(if d.is_nan() { f64::INFINITY } else { d });
            } else {
                max_dr = f64::INFINITY;
            }
        }
        (max_mv, max_dr)
    }
}

/// The third-order Taylor step of a grain (Kruggel-Emden et al. 2008) from velocity `v`,
/// acceleration `acc` and jerk `jerk` over `dt` (`dt2` = Δt²/2, `dt3` = Δt³/6): its
/// displacement (m) and new velocity (m/s), both zero for a fixed grain and vertical for
/// a `VERTICAL_ONLY` one.
#[inline(always)]
fn taylor(fl: GrainFlags, v: DVec3, acc: DVec3, jerk: DVec3, dt: f64, dt2: f64, dt3: f64) -> (DVec3, DVec3) {
    let mut dx = v * dt + acc * dt2 + jerk * dt3;
    let mut nv = v + acc * dt + jerk * dt2;
    if fl.has(GrainFlags::FIXED) {
        dx = DVec3::ZERO;
        nv = DVec3::ZERO;
    } else if fl.has(GrainFlags::VERTICAL_ONLY) {
        dx.x = 0.0;
        dx.y = 0.0;
        nv.x = 0.0;
        nv.y = 0.0;
    }
    (dx, nv)
}

/// The new angular velocity (rad/s) from `w`, angular acceleration `ang` and its jerk
/// (second-order Taylor step); zero for a grain that may not spin.
#[inline(always)]
fn spin(fl: GrainFlags, w: DVec3, ang: DVec3, ajerk: DVec3, dt: f64, dt2: f64) -> DVec3 {
    let mut w = w;
    w += ang * dt + ajerk * dt2;
    if fl.has(GrainFlags::FIXED | GrainFlags::VERTICAL_ONLY | GrainFlags::NO_ROTATION) {
        w = DVec3::ZERO;
    }
    w
}

/// A grain's linear and angular acceleration (m/s², rad/s²) under its constraints: none
/// for a fixed grain, vertical only and no spin for a `VERTICAL_ONLY` one, no spin for
/// a `NO_ROTATION` one.
#[inline(always)]
fn constrained(fl: GrainFlags, mut acc: DVec3, mut ang: DVec3) -> (DVec3, DVec3) {
    if fl.has(GrainFlags::FIXED) {
        acc = DVec3::ZERO;
        ang = DVec3::ZERO;
    } else {
        if fl.has(GrainFlags::VERTICAL_ONLY) {
            acc.x = 0.0;
            acc.y = 0.0;
            ang = DVec3::ZERO;
        }
        if fl.has(GrainFlags::NO_ROTATION) {
            ang = DVec3::ZERO;
        }
    }
    (acc, ang)
}

impl From<(f64, f64)> for SweepMaxima {
    fn from((move_sq, drift_sq): (f64, f64)) -> Self {
        SweepMaxima { move_sq, drift_sq }
    }
}

/// The wall contacts of this step among the candidate grains `candidates` (ascending),
/// sorted by grain, then wall.
pub fn wall_contacts(g: &HotGrains, walls: &[Wall], candidates: &[u32], out: &mut Vec<WallContact>) {
    let lists: Vec<Vec<WallContact>> = candidates
        .par_chunks(GRAIN_CHUNK)
        .map(|chunk| {
            let mut acc = Vec::new();
            for &i in chunk {
                let i = i as usize;
                let (x, r) = (g.position.get(i), g.radius[i]);
                for (w, wall) in walls.iter().enumerate() {
                    let overlap = r - wall.distance(x);
                    if overlap > 0.0 {
                        acc.push(WallContact {
                            grain: i as u32,
                            wall: w as u32,
                            overlap,
                            approach_speed: wall.velocity - wall.normal.dot(g.velocity.get(i)),
                            force: 0.0,
                        });
                    }
                }
            }
            acc
        })
        .collect();
    out.clear();
    for l in lists {
        out.extend(l);
    }
}
