//! The grain update of the fused step as one branch-free loop over the per-component
//! arrays, so that it vectorises like the pair loop.
//!
//! Each grain starts from its sums (force and torque, complete when the fused step
//! calls this; see [`super::step`]), adds gravity, takes the accelerations under its
//! flags and makes the third-order Taylor update of [`super::sweep`], operation for
//! operation: the flags, the first step and the periodic wrap are selects instead of
//! branches, and every lane does the IEEE operations of the scalar pass, so the bits
//! are the same (tested against the two-pass reference, which runs the scalar pass).
//!
//! One thing stays scalar because it never happens in a stable run: a grain that
//! crossed a periodic face by more than one box length (the wrap falls back to
//! `rem_euclid`). The loop leaves such a position outside the box, and [`update`] wraps
//! it with the scalar function and takes the block's drift again. (The minimum image of
//! the drift needs no fallback: a wrapped position and its wrapped reference are less
//! than a box length apart.)
//!
//! The loop is compiled for AVX-512, AVX2 and the baseline, like the pair loop, and
//! runs on the path [`super::pairs::vector_path`] chose.

use glam::DVec3;

use super::pairs::VectorPath;
use super::sweep::GrainSum;
use crate::geometry::Domain;
use crate::grains::GrainFlags;

/// The constants of one update.
#[derive(Clone, Copy)]
pub(crate) struct UpdateParams {
    /// Time step, s.
    pub dt: f64,
    /// Uniform gravity, m/s².
    pub gravity: DVec3,
    /// No previous acceleration yet: the jerk is zero.
    pub first: bool,
    /// Integrate rotation.
    pub rotation: bool,
    /// The box (periodic axes).
    pub domain: Domain,
}

/// The arrays of grains `lo..hi` that the update reads and writes (each its own slice,
/// so that the compiler knows they do not alias).
pub(crate) struct UpdateArrays<'a> {
    pub sums: &'a [GrainSum],
    pub radius: &'a [f64],
    pub mass: &'a [f64],
    pub inv_m: &'a [f64],
    pub inv_i: &'a [f64],
    pub flags: &'a [u8],
    pub reference: Option<[&'a [f64]; 3]>,
    pub position: [&'a mut [f64]; 3],
    pub velocity: [&'a mut [f64]; 3],
    pub angular_velocity: [&'a mut [f64]; 3],
    pub acceleration: [&'a mut [f64]; 3],
    pub angular_acceleration: [&'a mut [f64]; 3],
    pub displacement: [&'a mut [f64]; 3],
}

/// Per axis: the box for the wrap (`lo`, `hi`, length) and whether it is periodic.
#[derive(Clone, Copy)]
struct Axis {
    periodic: bool,
    lo: f64,
    hi: f64,
    len: f64,
}

/// Updates the grains; returns the largest move (squared, in radii) and the largest
/// drift since the last build (squared, m²; ∞ without reference positions), as the
/// scalar pass does.
///
/// # Panics
/// When the arrays differ in length (a bug of the caller).
pub(crate) fn update(path: VectorPath, p: &UpdateParams, mut a: UpdateArrays<'_>) -> (f64, f64) {
    let n = a.radius.len();
    let lens_ok = a.sums.len() == n
        && a.mass.len() == n
        && a.inv_m.len() == n
        && a.inv_i.len() == n
        && a.flags.len() == n
        && a.reference.as_ref().is_none_or(|r| r.iter().all(|s| s.len() == n))
        && [&a.position, &a.velocity, &a.angular_velocity, &a.acceleration, &a.angular_acceleration, &a.displacement]
            .iter()
            .all(|v| v.iter().all(|s| s.len() == n));
    assert!(lens_ok, "grain update: arrays of different lengths");
    if n == 0 {
        return (0.0, 0.0);
    }
    let d = &p.domain;
    let axis = |k: usize| Axis { periodic: d.periodic[k], lo: d.lo[k], hi: d.hi[k], len: d.hi[k] - d.lo[k] };
    let axes = [axis(0), axis(1), axis(2)];
    let path = if path.supported() { path } else { VectorPath::Scalar };
    let has_ref = a.reference.is_some();
    // SAFETY: lengths checked above; the target-feature versions run only where the
    // CPU has the feature.
    let (mv, dr) = unsafe {
        match (path, p.first, p.rotation, has_ref) {
            #[cfg(target_arch = "x86_64")]
            (VectorPath::Avx512, f, r, h) => dispatch_avx512(f, r, h, p, &axes, &mut a),
            #[cfg(target_arch = "x86_64")]
            (VectorPath::Avx2, f, r, h) => dispatch_avx2(f, r, h, p, &axes, &mut a),
            (_, f, r, h) => dispatch(f, r, h, p, &axes, &mut a),
        }
    };
    let mv = f64::from_bits(mv);
    let mut dr = if has_ref { f64::from_bits(dr) } else { f64::INFINITY };
    // A grain beyond the fast wrap (more than a box length outside, or not finite): the
    // loop left it unwrapped; wrap it with the scalar function and take the drift again.
    let [px, py, pz] = a.position;
    let outside = |x: &[f64], ax: &Axis| ax.periodic && x.iter().fold(false, |o, &x| o | !(x >= ax.lo && x < ax.hi));
    if outside(px, &axes[0]) || outside(py, &axes[1]) || outside(pz, &axes[2]) {
        for k in 0..n {
            for (ax, x) in [(0, &mut px[k]), (1, &mut py[k]), (2, &mut pz[k])] {
                if axes[ax].periodic && !(*x >= axes[ax].lo && *x < axes[ax].hi) {
                    *x = d.wrap_axis(ax, *x);
                }
            }
        }
        if let Some([rx, ry, rz]) = a.reference {
            dr = 0.0;
            for k in 0..n {
                let x = DVec3::new(px[k], py[k], pz[k]);
                let s = d.min_image(x - DVec3::new(rx[k], ry[k], rz[k])).length_squared();
                dr = dr.max(if s.is_nan() { f64::INFINITY } else { s });
            }
        }
    }
    (mv, dr)
}

macro_rules! dispatcher {
    ($name:ident $(, $feat:literal)?) => {
        $(#[target_feature(enable = $feat)])?
        #[allow(unused_unsafe)]
        unsafe fn $name(first: bool, rot: bool, has_ref: bool, p: &UpdateParams, axes: &[Axis; 3], a: &mut UpdateArrays<'_>) -> (u64, u64) {
            // SAFETY: the caller's contract (equal lengths).
            unsafe {
                match (first, rot, has_ref) {
                    (false, true, true) => update_loop::<false, true, true>(p, axes, a),
                    (false, true, false) => update_loop::<false, true, false>(p, axes, a),
                    (false, false, true) => update_loop::<false, false, true>(p, axes, a),
                    (false, false, false) => update_loop::<false, false, false>(p, axes, a),
                    (true, true, true) => update_loop::<true, true, true>(p, axes, a),
                    (true, true, false) => update_loop::<true, true, false>(p, axes, a),
                    (true, false, true) => update_loop::<true, false, true>(p, axes, a),
                    (true, false, false) => update_loop::<true, false, false>(p, axes, a),
                }
            }
        }
    };
}

dispatcher!(dispatch);
#[cfg(target_arch = "x86_64")]
dispatcher!(dispatch_avx2, "avx2,avx");
#[cfg(target_arch = "x86_64")]
dispatcher!(dispatch_avx512, "avx512f,avx2,avx");

/// The fast periodic wrap of [`crate::geometry::Domain::wrap_axis`] (its first two
/// cases) as selects; where they do not apply the value is left as is, outside the box
/// (then [`update`] wraps it with the scalar function).
#[inline(always)]
fn wrap_select(x: f64, ax: &Axis) -> f64 {
    let inside = x >= ax.lo && x < ax.hi;
    let shifted = if x >= ax.hi { x - ax.len } else { x + ax.len };
    let back = shifted >= ax.lo && shifted < ax.hi;
    let w = if back { shifted } else { x };
    let w = if inside { x } else { w };
    if ax.periodic {
        w
    } else {
        x
    }
}

/// The minimum image of [`crate::geometry::Domain::min_image`] as selects, exact for
/// |d| ≤ 1.5 L, which holds for a wrapped position and its wrapped reference (|d| < L).
#[inline(always)]
fn min_image_select(d: f64, ax: &Axis) -> f64 {
    let l = ax.len;
    let half = if ax.periodic { 0.5 * l } else { f64::INFINITY };
    let a = if d > half { d - l } else { d };
    if d < -half {
        d + l
    } else {
        a
    }
}

#[inline(always)]
fn sel(c: bool, a: f64, b: f64) -> f64 {
    if c {
        a
    } else {
        b
    }
}

#[inline(always)]
fn sel3(c: bool, a: DVec3, b: DVec3) -> DVec3 {
    DVec3::new(sel(c, a.x, b.x), sel(c, a.y, b.y), sel(c, a.z, b.z))
}

/// The Taylor step of [`update_kernel`] with selects: displacement (m) and new velocity
/// (m/s), x and y zero when `xy0` (fixed or vertical-only), z zero when `fixed`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn taylor_select(xy0: bool, fixed: bool, v: DVec3, acc: DVec3, jerk: DVec3, dt: f64, dt2: f64, dt3: f64) -> (DVec3, DVec3) {
    let dx0 = v * dt + acc * dt2 + jerk * dt3;
    let nv0 = v + acc * dt + jerk * dt2;
    let dx = DVec3::new(sel(xy0, 0.0, dx0.x), sel(xy0, 0.0, dx0.y), sel(fixed, 0.0, dx0.z));
    let nv = DVec3::new(sel(xy0, 0.0, nv0.x), sel(xy0, 0.0, nv0.y), sel(fixed, 0.0, nv0.z));
    (dx, nv)
}

/// The squared drift (m²) of position `x` from reference `r`, minimum image on periodic
/// axes, branch-free.
#[inline(always)]
fn drift_select(x: DVec3, r: DVec3, axes: &[Axis; 3]) -> f64 {
    let d = DVec3::new(
        min_image_select(x.x - r.x, &axes[0]),
        min_image_select(x.y - r.y, &axes[1]),
        min_image_select(x.z - r.z, &axes[2]),
    );
    d.length_squared()
}

/// Non-negative (or NaN → ∞) value as ordered bits, for an integer maximum that
/// vectorises.
#[inline(always)]
fn max_bits(v: f64) -> u64 {
    sel(v.is_nan(), f64::INFINITY, v).to_bits()
}

/// The loop. Safety: every slice of `a` has `a.radius.len()` entries.
#[inline(always)]
unsafe fn update_loop<const FIRST: bool, const ROT: bool, const REF: bool>(
    p: &UpdateParams,
    axes: &[Axis; 3],
    a: &mut UpdateArrays<'_>,
) -> (u64, u64) {
    let UpdateArrays {
        sums,
        radius,
        mass,
        inv_m,
        inv_i,
        flags,
        reference,
        position: [px, py, pz],
        velocity: [vx, vy, vz],
        angular_velocity: [wx, wy, wz],
        acceleration: [ax, ay, az],
        angular_acceleration: [alx, aly, alz],
        displacement: [ddx, ddy, ddz],
    } = a;
    let empty: [&[f64]; 3] = [&[], &[], &[]];
    let r = reference.unwrap_or(empty);
    // SAFETY: the caller's contract. Each array is its own parameter, so the compiler
    // knows they do not alias.
    unsafe {
        update_kernel::<FIRST, ROT, REF>(
            p,
            axes,
            sums,
            radius,
            mass,
            inv_m,
            inv_i,
            flags,
            r[0],
            r[1],
            r[2],
            px,
            py,
            pz,
            vx,
            vy,
            vz,
            wx,
            wy,
            wz,
            ax,
            ay,
            az,
            alx,
            aly,
            alz,
            ddx,
            ddy,
            ddz,
        )
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn update_kernel<const FIRST: bool, const ROT: bool, const REF: bool>(
    p: &UpdateParams,
    axes: &[Axis; 3],
    sums: &[GrainSum],
    radius: &[f64],
    mass: &[f64],
    inv_m: &[f64],
    inv_i: &[f64],
    flags: &[u8],
    rx: &[f64],
    ry: &[f64],
    rz: &[f64],
    px: &mut [f64],
    py: &mut [f64],
    pz: &mut [f64],
    vx: &mut [f64],
    vy: &mut [f64],
    vz: &mut [f64],
    wx: &mut [f64],
    wy: &mut [f64],
    wz: &mut [f64],
    ax: &mut [f64],
    ay: &mut [f64],
    az: &mut [f64],
    alx: &mut [f64],
    aly: &mut [f64],
    alz: &mut [f64],
    ddx: &mut [f64],
    ddy: &mut [f64],
    ddz: &mut [f64],
) -> (u64, u64) {
    let n = radius.len();
    let dt = p.dt;
    let inv_dt = 1.0 / dt;
    let (dt2, dt3) = (dt * dt / 2.0, dt * dt * dt / 6.0);
    let gravity = p.gravity;
    let [a0, a1, a2] = *axes;
    let (mut top_mv, mut top_dr) = (0u64, 0u64);
    for k in 0..n {
        // SAFETY: the function's contract (every slice has n entries).
        unsafe {
            let s = sums.get_unchecked(k);
            let f = DVec3::new(s.f[0], s.f[1], s.f[2]) + gravity * *mass.get_unchecked(k);
            let t = DVec3::new(s.t[0], s.t[1], s.t[2]);
            let fl = *flags.get_unchecked(k);
            let fixed = fl & GrainFlags::FIXED != 0;
            let vertical = fl & GrainFlags::VERTICAL_ONLY != 0;
            let no_rot = fl & (GrainFlags::FIXED | GrainFlags::VERTICAL_ONLY | GrainFlags::NO_ROTATION) != 0;
            let acc0 = f * *inv_m.get_unchecked(k);
            // FIXED: all zero; VERTICAL_ONLY: x and y zero.
            let xy0 = fixed | vertical;
            let acc = DVec3::new(sel(xy0, 0.0, acc0.x), sel(xy0, 0.0, acc0.y), sel(fixed, 0.0, acc0.z));
            let ang = if ROT { sel3(no_rot, DVec3::ZERO, t * *inv_i.get_unchecked(k)) } else { DVec3::ZERO };
            let prev = if FIRST { acc } else { DVec3::new(*ax.get_unchecked(k), *ay.get_unchecked(k), *az.get_unchecked(k)) };
            let v = DVec3::new(*vx.get_unchecked(k), *vy.get_unchecked(k), *vz.get_unchecked(k));
            let (dx, nv) = taylor_select(xy0, fixed, v, acc, (acc - prev) * inv_dt, dt, dt2, dt3);
            let x = DVec3::new(
                wrap_select(*px.get_unchecked(k) + dx.x, &a0),
                wrap_select(*py.get_unchecked(k) + dx.y, &a1),
                wrap_select(*pz.get_unchecked(k) + dx.z, &a2),
            );
            *px.get_unchecked_mut(k) = x.x;
            *py.get_unchecked_mut(k) = x.y;
            *pz.get_unchecked_mut(k) = x.z;
            *vx.get_unchecked_mut(k) = nv.x;
            *vy.get_unchecked_mut(k) = nv.y;
            *vz.get_unchecked_mut(k) = nv.z;
            *ddx.get_unchecked_mut(k) += dx.x;
            *ddy.get_unchecked_mut(k) += dx.y;
            *ddz.get_unchecked_mut(k) += dx.z;
            *ax.get_unchecked_mut(k) = acc.x;
            *ay.get_unchecked_mut(k) = acc.y;
            *az.get_unchecked_mut(k) = acc.z;
            if ROT {
                let aprev =
                    if FIRST { ang } else { DVec3::new(*alx.get_unchecked(k), *aly.get_unchecked(k), *alz.get_unchecked(k)) };
                let ajerk = (ang - aprev) * inv_dt;
                let mut w = DVec3::new(*wx.get_unchecked(k), *wy.get_unchecked(k), *wz.get_unchecked(k));
                w += ang * dt + ajerk * dt2;
                let w = sel3(no_rot, DVec3::ZERO, w);
                *wx.get_unchecked_mut(k) = w.x;
                *wy.get_unchecked_mut(k) = w.y;
                *wz.get_unchecked_mut(k) = w.z;
            }
            *alx.get_unchecked_mut(k) = ang.x;
            *aly.get_unchecked_mut(k) = ang.y;
            *alz.get_unchecked_mut(k) = ang.z;
            let inv_r = 1.0 / *radius.get_unchecked(k);
            let moved = dx.length_squared() * (inv_r * inv_r);
            top_mv = top_mv.max(max_bits(moved));
            if REF {
                let r = DVec3::new(*rx.get_unchecked(k), *ry.get_unchecked(k), *rz.get_unchecked(k));
                top_dr = top_dr.max(max_bits(drift_select(x, r, &[a0, a1, a2])));
            }
        }
    }
    (top_mv, top_dr)
}
