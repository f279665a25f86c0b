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
use crate::plugin::WallContact;

/// Where each grain's force starts before the pair forces are added.
pub enum ForceStart<'a> {
    /// The wall contacts only (sorted by grain, then wall).
    Walls,
    /// Accumulators the modules filled (wall contacts included), per grain: force (N)
    /// and torque (N m).
    Accumulators(&'a [DVec3], &'a [DVec3]),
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

/// Runs the pass over all grains.
pub fn integrate(
    g: &mut HotGrains,
    p: &HotPairs,
    s: &SweepParams<'_>,
    start: ForceStart<'_>,
    sampled: Option<Sampled<'_>>,
) -> SweepMaxima {
    let n = g.len();
    let diag = p.normal_force.len() == p.len() && sampled.is_some();
    let mut sampled = sampled;
    if let Some(o) = sampled.as_mut() {
        o.force.resize(n, DVec3::ZERO);
        o.torque.resize(n, DVec3::ZERO);
        o.normal_force_sum.resize(n, 0.0);
    }
    let out_f = sampled.as_mut().map(|o| SharedMut(o.force.as_mut_ptr()));
    let out_t = sampled.as_mut().map(|o| SharedMut(o.torque.as_mut_ptr()));
    let out_n = sampled.as_mut().map(|o| SharedMut(o.normal_force_sum.as_mut_ptr()));
    if let ForceStart::Accumulators(f, t) = &start {
        assert!(f.len() == n && t.len() == n, "force accumulators of another length");
    }
    let has_ref = g.reference.len() == n;

    // Shared read-only inputs.
    let (radius, mass, inv_m, inv_i, flags) = (&g.radius, &g.mass, &g.inv_mass, &g.inv_inertia, &g.flags);
    let (rx, ry, rz) = (&g.reference.x, &g.reference.y, &g.reference.z);
    // Written per block (disjoint ranges).
    let ptr = |v: &mut Vec<f64>| SharedMut(v.as_mut_ptr());
    let (px, py, pz) = (ptr(&mut g.position.x), ptr(&mut g.position.y), ptr(&mut g.position.z));
    let (vx, vy, vz) = (ptr(&mut g.velocity.x), ptr(&mut g.velocity.y), ptr(&mut g.velocity.z));
    let (wx, wy, wz) = (ptr(&mut g.angular_velocity.x), ptr(&mut g.angular_velocity.y), ptr(&mut g.angular_velocity.z));
    let (ax, ay, az) = (ptr(&mut g.acceleration.x), ptr(&mut g.acceleration.y), ptr(&mut g.acceleration.z));
    let (alx, aly, alz) =
        (ptr(&mut g.angular_acceleration.x), ptr(&mut g.angular_acceleration.y), ptr(&mut g.angular_acceleration.z));
    let (dx_, dy_, dz_) = (ptr(&mut g.displacement.x), ptr(&mut g.displacement.y), ptr(&mut g.displacement.z));

    let dt = s.dt;
    let inv_dt = 1.0 / dt;
    let (dt2, dt3) = (dt * dt / 2.0, dt * dt * dt / 6.0);
    let gravity = s.gravity;
    let domain = s.domain;
    let first = s.first;
    let rotation = s.rotation;
    let contacts = s.wall_contacts;
    let walls = s.walls;
    let (row, ajs, aj) = (&p.row, &p.as_j_start, &p.as_j);
    let (fx, fy, fz) = (&p.force.x, &p.force.y, &p.force.z);
    let (tix, tiy, tiz) = (&p.torque_i.x, &p.torque_i.y, &p.torque_i.z);
    let (tjx, tjy, tjz) = (&p.torque_j.x, &p.torque_j.y, &p.torque_j.z);
    let nf = &p.normal_force;
    assert!(row.len() == n + 1 && ajs.len() == n + 1, "pair incidence made for another grain count");

    let blocks = n.div_ceil(GRAIN_CHUNK);
    (0..blocks)
        .into_par_iter()
        .map(|b| {
            let lo = b * GRAIN_CHUNK;
            let hi = (lo + GRAIN_CHUNK).min(n);
            // SAFETY: blocks cover disjoint ranges `lo..hi` of every written array.
            let (px, py, pz) = unsafe { (px.slice(lo, hi), py.slice(lo, hi), pz.slice(lo, hi)) };
            let (vx, vy, vz) = unsafe { (vx.slice(lo, hi), vy.slice(lo, hi), vz.slice(lo, hi)) };
            let (wx, wy, wz) = unsafe { (wx.slice(lo, hi), wy.slice(lo, hi), wz.slice(lo, hi)) };
            let (ax, ay, az) = unsafe { (ax.slice(lo, hi), ay.slice(lo, hi), az.slice(lo, hi)) };
            let (alx, aly, alz) = unsafe { (alx.slice(lo, hi), aly.slice(lo, hi), alz.slice(lo, hi)) };
            let (ddx, ddy, ddz) = unsafe { (dx_.slice(lo, hi), dy_.slice(lo, hi), dz_.slice(lo, hi)) };
            let mut out = out_f.map(|f| unsafe {
                (
                    f.slice(lo, hi),
                    out_t.expect("with force").slice(lo, hi),
                    out_n.expect("with force").slice(lo, hi),
                )
            });
            let mut wc = contacts.partition_point(|c| (c.grain as usize) < lo);
            let (mut max_mv, mut max_dr) = (0.0f64, 0.0f64);
            for k in 0..hi - lo {
                let i = lo + k;
                let r = radius[i];
                let (mut f, mut t) = match &start {
                    ForceStart::Walls => (DVec3::ZERO, DVec3::ZERO),
                    ForceStart::Accumulators(f, t) => (f[i], t[i]),
                };
                let mut nsum = 0.0f64;
                while wc < contacts.len() && contacts[wc].grain as usize == i {
                    let c = &contacts[wc];
                    if let ForceStart::Walls = start {
                        f += walls[c.wall as usize].normal * c.force;
                    }
                    nsum += c.force;
                    wc += 1;
                }
                // The pairs the grain is `j` of, then its row: the pair order.
                for &e in &aj[ajs[i] as usize..ajs[i + 1] as usize] {
                    let e = e as usize;
                    f -= DVec3::new(fx[e], fy[e], fz[e]);
                    t += DVec3::new(tjx[e], tjy[e], tjz[e]);
                    if diag {
                        nsum += nf[e];
                    }
                }
                for e in row[i] as usize..row[i + 1] as usize {
                    f += DVec3::new(fx[e], fy[e], fz[e]);
                    t += DVec3::new(tix[e], tiy[e], tiz[e]);
                    if diag {
                        nsum += nf[e];
                    }
                }
                let inv_r = 1.0 / r;
                f += gravity * mass[i];
                if let Some((of, ot, on)) = out.as_mut() {
                    of[k] = f;
                    ot[k] = t;
                    on[k] = nsum;
                }

                let fl = GrainFlags(flags[i]);
                let mut acc = f * inv_m[i];
                let mut ang = if rotation { t * inv_i[i] } else { DVec3::ZERO };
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
                let prev = if first { acc } else { DVec3::new(ax[k], ay[k], az[k]) };
                let jerk = (acc - prev) * inv_dt;
                let v = DVec3::new(vx[k], vy[k], vz[k]);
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
                    let ajerk = (ang - aprev) * inv_dt;
                    let mut w = DVec3::new(wx[k], wy[k], wz[k]);
                    w += ang * dt + ajerk * dt2;
                    if fl.has(GrainFlags::FIXED | GrainFlags::VERTICAL_ONLY | GrainFlags::NO_ROTATION) {
                        w = DVec3::ZERO;
                    }
                    wx[k] = w.x;
                    wy[k] = w.y;
                    wz[k] = w.z;
                }
                alx[k] = ang.x;
                aly[k] = ang.y;
                alz[k] = ang.z;
                let moved = dx.length_squared() * (inv_r * inv_r);
                max_mv = max_mv.max(if moved.is_nan() { f64::INFINITY } else { moved });
                if has_ref {
                    let d = domain.min_image(x - DVec3::new(rx[i], ry[i], rz[i])).length_squared();
                    max_dr = max_dr.max(if d.is_nan() { f64::INFINITY } else { d });
                } else {
                    max_dr = f64::INFINITY;
                }
            }
            (max_mv, max_dr)
        })
        .reduce(|| (0.0, 0.0), |a, b| (a.0.max(b.0), a.1.max(b.1)))
        .into()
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
