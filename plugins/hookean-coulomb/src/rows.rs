//! The Hookean-Coulomb block loop in three phases, the same bits as
//! [`hookean_coulomb_pair_select`](crate::hookean_coulomb_pair_select) pair by pair.
//!
//! Written as one loop body, the law keeps about thirty vectors live at once (normal,
//! relative velocity, spring, forces, masks); AVX2 has sixteen registers, so LLVM spills
//! about two hundred values per four pairs, and the chain of square roots and divisions
//! (normal, spring rotation, Coulomb cap) runs end to end inside one iteration. Split
//! into phases over chunks of [`CHUNK`] pairs, each loop is short and keeps few values
//! live, and the core overlaps the chains of consecutive iterations:
//!
//! 1. **contact**: gather the two grains, separation (minimum image), normal, overlap,
//!    relative velocity, tangential velocity, normal force (Eq 9) and the overlap
//!    fraction the core watches;
//! 2. **rotation**: the spring rotated onto the current tangent plane, length kept, and
//!    extended by v_t Δt (Eq 10), written back in place;
//! 3. **friction**: the elastic tangential force capped at μ f_n, the spring reset to the
//!    Coulomb length when sliding, and the pair's force and torques.
//!
//! The intermediate values pass through per-chunk arrays on the stack (14 × [`CHUNK`]
//! doubles, in L1). The phases are three functions ([`contact`], [`rotate_spring`],
//! [`friction`]) that the per-pair law
//! ([`hookean_coulomb_pair_select`](crate::hookean_coulomb_pair_select)) is made of too,
//! so both do the same operations in the same order and give the same bits (tests
//! compare them on every vector path).

use esker_core::kernel::pairs::{overlap_fraction_bits, MinImageBox, PairRows};
use esker_core::plugin::PairInput;
use glam::DVec3;

/// Pairs per chunk: the scratch (14 arrays) stays in L1 and each loop runs long enough
/// to amortise its set-up.
pub const CHUNK: usize = 64;

#[inline(always)]
fn select(c: bool, a: f64, b: f64) -> f64 {
    if c {
        a
    } else {
        b
    }
}

#[inline(always)]
fn select3(c: bool, a: DVec3, b: DVec3) -> DVec3 {
    DVec3::new(
        select(c, a.x, b.x),
        select(c, a.y, b.y),
        select(c, a.z, b.z),
    )
}

/// What the contact phase finds for one pair.
#[derive(Clone, Copy)]
pub(crate) struct Contact {
    /// Unit normal from `i` to `j`.
    pub n: DVec3,
    /// Tangential relative velocity, m/s.
    pub vt: DVec3,
    /// Normal force magnitude (Eq 9, ≥ 0), N; meaningful when touching.
    pub normal_force: f64,
    /// Whether the grains touch.
    pub touching: bool,
    /// Overlap δ_n = r_i + r_j − |d|, m (≤ 0 when apart).
    pub overlap: f64,
}

/// Phase 1 of one pair: normal, overlap, relative velocity and normal force (Eq 9);
/// [`geometry`] then [`motion`].
#[inline(always)]
pub(crate) fn contact(k: f64, gamma_n: f64, p: &PairInput) -> Contact {
    let g = geometry(p.d, p.ri, p.rj);
    let (vt, normal_force) = motion(k, gamma_n, g.n, g.overlap, p.ri, p.rj, [p.vi, p.vj, p.wi, p.wj]);
    Contact { n: g.n, vt, normal_force, touching: g.touching, overlap: g.overlap }
}

/// What the separation alone tells of one pair.
#[derive(Clone, Copy)]
pub(crate) struct Geometry {
    /// Unit normal from `i` to `j`.
    pub n: DVec3,
    /// Whether the grains touch.
    pub touching: bool,
    /// Overlap δ_n = r_i + r_j − |d|, m (≤ 0 when apart).
    pub overlap: f64,
}

/// The first half of phase 1: normal and overlap from the separation `d` (m) and the
/// radii (m).
#[inline(always)]
pub(crate) fn geometry(d: DVec3, ri: f64, rj: f64) -> Geometry {
    let dist2 = d.length_squared();
    let reach = ri + rj;
    let touching = dist2 < reach * reach;
    let dist = dist2.sqrt();
    let n = d * (1.0 / dist);
    let overlap = reach - dist;
    Geometry { n, touching, overlap }
}

/// The second half of phase 1: the tangential relative velocity (m/s) and the normal
/// force (Eq 9, ≥ 0, N) from the grains' velocities and spins `[v_i, v_j, ω_i, ω_j]`.
#[inline(always)]
pub(crate) fn motion(k: f64, gamma_n: f64, n: DVec3, overlap: f64, ri: f64, rj: f64, [vi, vj, wi, wj]: [DVec3; 4]) -> (DVec3, f64) {
    let v_rel = vi - vj + (wi * ri + wj * rj).cross(n);
    let vn = v_rel.dot(n);
    let vt = v_rel - n * vn;
    let normal_force = (k * overlap + gamma_n * vn).max(0.0);
    (vt, normal_force)
}

/// Phase 2 of one pair: the spring rotated onto the tangent plane keeping its length (a
/// zero spring stays as it is; a spring along n is only projected), then extended by
/// v_t Δt (Eq 10).
#[inline(always)]
pub(crate) fn rotate_spring(s0: DVec3, n: DVec3, vt: DVec3, dt: f64) -> DVec3 {
    let len2 = s0.length_squared();
    let projected = s0 - n * s0.dot(n);
    let l2 = projected.length_squared();
    let scaled = projected * (len2 / l2).sqrt();
    let rotated = select3(l2 > 0.0, scaled, projected);
    select3(len2 > 0.0, rotated, s0) + vt * dt
}

/// What the friction phase gives for one pair (all zero when the grains do not touch).
#[derive(Clone, Copy)]
pub(crate) struct Friction {
    /// The spring's new state, m.
    pub spring: DVec3,
    /// Force on `i`, N.
    pub force: DVec3,
    /// Torque on `i`, N m.
    pub torque_i: DVec3,
    /// Torque on `j`, N m.
    pub torque_j: DVec3,
}

/// Phase 3 of one pair: the elastic tangential force capped at μ f_n, the spring reset
/// to the Coulomb length when sliding (Luding 2008), the force and the torques.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn friction(
    mu: f64,
    gamma_t: f64,
    kt: f64,
    normal_force: f64,
    touching: bool,
    n: DVec3,
    vt: DVec3,
    s1: DVec3,
    ri: f64,
    rj: f64,
) -> Friction {
    let ft_elastic = -(s1 * kt) - vt * gamma_t;
    let ft2 = ft_elastic.length_squared();
    let cap = mu * normal_force;
    let sliding = ft2 > cap * cap;
    let ft_len = ft2.sqrt();
    let ft_capped = select3(ft_len > 0.0, ft_elastic * (cap / ft_len), ft_elastic);
    let ft = select3(sliding, ft_capped, ft_elastic);
    let s_coulomb = -(ft + vt * gamma_t) * (1.0 / kt);
    let s2 = select3(sliding, s_coulomb, s1);
    let force = -n * normal_force + ft;
    let torque_i = (n * ri).cross(ft);
    let torque_j = (n * rj).cross(ft);
    Friction {
        spring: select3(touching, s2, DVec3::ZERO),
        force: select3(touching, force, DVec3::ZERO),
        torque_i: select3(touching, torque_i, DVec3::ZERO),
        torque_j: select3(touching, torque_j, DVec3::ZERO),
    }
}

/// The law's constants for one block.
#[derive(Clone, Copy)]
pub(crate) struct Constants {
    /// N/m per m of r_i + r_j.
    pub stiffness_factor: f64,
    /// Constant part of the stiffness, N/m.
    pub stiffness_constant: f64,
    /// The same two for the tangential stiffness k_t.
    pub tangential_factor: f64,
    pub tangential_constant: f64,
    /// μ.
    pub friction: f64,
    /// γ_n, N s/m.
    pub normal_damping: f64,
    /// 2 ζ of mass-scaled damping, 0 for `normal_damping` (read when the loop's
    /// `SCALED`: the instance for an own k_t or mass-scaled damping; the default loop
    /// takes k_t = k_n and γ_n = `normal_damping` without computing either).
    pub damping_factor: f64,
    /// γ_t, N s/m.
    pub tangential_damping: f64,
    /// Mass-scaled normal dashpot rate (1/s): γ_n = rate · m_eff when > 0 and no
    /// restitution (read when `SCALED`).
    pub normal_rate: f64,
    /// Mass-scaled tangential dashpot rate (1/s): γ_t = rate · m_eff when > 0 (read when
    /// `SCALED`).
    pub tangential_rate: f64,
}

/// Mass-scaled normal dashpot 2 ζ √(k m_eff), m_eff = m_i m_j / (m_i + m_j), N s/m;
/// `factor` is 2 ζ.
#[inline(always)]
pub(crate) fn mass_scaled_damping(factor: f64, k: f64, mi: f64, mj: f64) -> f64 {
    factor * (k * (mi * mj / (mi + mj))).sqrt()
}

/// Per-chunk intermediate values of the contact phase.
struct Scratch {
    n: [[f64; CHUNK]; 3],
    vt: [[f64; CHUNK]; 3],
    normal_force: [f64; CHUNK],
    overlap: [f64; CHUNK],
    stiffness: [f64; CHUNK],
    tangential: [f64; CHUNK],
    damping: [f64; CHUNK],
    tangential_damping: [f64; CHUNK],
    touching: [f64; CHUNK],
    ri: [f64; CHUNK],
    rj: [f64; CHUNK],
}

/// The three phases over `rows`, chunk by chunk.
///
/// # Safety
/// The [`PairRows`] contract.
#[inline(always)]
pub(crate) unsafe fn pair_rows<const DIAG: bool, const SCALED: bool>(c: Constants, rows: PairRows<'_>) -> f64 {
    let PairRows {
        dt,
        min_image,
        i,
        j,
        position,
        velocity,
        angular_velocity,
        radius,
        mass,
        history: [hx, hy, hz],
        force: [fx, fy, fz],
        torque_i: [tix, tiy, tiz],
        torque_j: [tjx, tjy, tjz],
        normal_force,
        overlap,
    } = rows;
    let n = i.len();
    let mut s = Scratch {
        n: [[0.0; CHUNK]; 3],
        vt: [[0.0; CHUNK]; 3],
        normal_force: [0.0; CHUNK],
        overlap: [0.0; CHUNK],
        stiffness: [0.0; CHUNK],
        tangential: [0.0; CHUNK],
        damping: [0.0; CHUNK],
        tangential_damping: [0.0; CHUNK],
        touching: [0.0; CHUNK],
        ri: [0.0; CHUNK],
        rj: [0.0; CHUNK],
    };
    let mut top = 0u64;
    let mut lo = 0;
    while lo < n {
        let hi = n.min(lo + CHUNK);
        let m = hi - lo;
        let Scratch {
            n: [nx, ny, nz],
            vt: [vtx, vty, vtz],
            normal_force: fnm,
            overlap: oo,
            stiffness: kk,
            tangential: kkt,
            damping: gg,
            tangential_damping: ggt,
            touching: tt,
            ri,
            rj,
        } = &mut s;
        let (nf, ov): (&mut [f64], &mut [f64]) = if DIAG {
            (&mut normal_force[lo..hi], &mut overlap[lo..hi])
        } else {
            (&mut [], &mut [])
        };
        // SAFETY: the caller's contract (indices below the grain count, lengths equal).
        let t = unsafe {
            contact_phase::<DIAG, SCALED>(
                c,
                &min_image,
                &i[lo..hi],
                &j[lo..hi],
                position[0],
                position[1],
                position[2],
                velocity[0],
                velocity[1],
                velocity[2],
                angular_velocity[0],
                angular_velocity[1],
                angular_velocity[2],
                radius,
                mass,
                &mut nx[..m],
                &mut ny[..m],
                &mut nz[..m],
                &mut vtx[..m],
                &mut vty[..m],
                &mut vtz[..m],
                &mut fnm[..m],
                &mut oo[..m],
                &mut kk[..m],
                &mut kkt[..m],
                &mut gg[..m],
                &mut ggt[..m],
                &mut tt[..m],
                &mut ri[..m],
                &mut rj[..m],
                nf,
                ov,
            )
        };
        top = top.max(t);
        rotation_phase(
            dt,
            &nx[..m],
            &ny[..m],
            &nz[..m],
            &vtx[..m],
            &vty[..m],
            &vtz[..m],
            &mut hx[lo..hi],
            &mut hy[lo..hi],
            &mut hz[lo..hi],
        );
        friction_phase::<SCALED>(
            c,
            &nx[..m],
            &ny[..m],
            &nz[..m],
            &vtx[..m],
            &vty[..m],
            &vtz[..m],
            &fnm[..m],
            if SCALED { &kkt[..m] } else { &kk[..m] },
            &ggt[..m],
            &tt[..m],
            &ri[..m],
            &rj[..m],
            &mut hx[lo..hi],
            &mut hy[lo..hi],
            &mut hz[lo..hi],
            &mut fx[lo..hi],
            &mut fy[lo..hi],
            &mut fz[lo..hi],
            &mut tix[lo..hi],
            &mut tiy[lo..hi],
            &mut tiz[lo..hi],
            &mut tjx[lo..hi],
            &mut tjy[lo..hi],
            &mut tjz[lo..hi],
        );
        lo = hi;
    }
    f64::from_bits(top)
}

/// Phase 1, in two loops of ten gathered values each (positions and radii, then
/// velocities and spins), so that neither keeps all twenty live at once. Safety: `ii`,
/// `jj` and every output have one length (the diagnostics too when `DIAG`); the indices
/// are below the grain slices' common length.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn contact_phase<const DIAG: bool, const SCALED: bool>(
    c: Constants,
    bx: &MinImageBox,
    ii: &[u32],
    jj: &[u32],
    px: &[f64],
    py: &[f64],
    pz: &[f64],
    vx: &[f64],
    vy: &[f64],
    vz: &[f64],
    wx: &[f64],
    wy: &[f64],
    wz: &[f64],
    r: &[f64],
    mass: &[f64],
    onx: &mut [f64],
    ony: &mut [f64],
    onz: &mut [f64],
    ovtx: &mut [f64],
    ovty: &mut [f64],
    ovtz: &mut [f64],
    ofn: &mut [f64],
    oov: &mut [f64],
    ok: &mut [f64],
    okt: &mut [f64],
    og: &mut [f64],
    ogt: &mut [f64],
    ot: &mut [f64],
    ori: &mut [f64],
    orj: &mut [f64],
    nf: &mut [f64],
    ov: &mut [f64],
) -> u64 {
    let mut top = 0u64;
    for q in 0..ii.len() {
        // SAFETY: the function's contract.
        unsafe {
            let a = *ii.get_unchecked(q) as usize;
            let b = *jj.get_unchecked(q) as usize;
            let d = DVec3::new(
                bx.apply(0, *px.get_unchecked(b) - *px.get_unchecked(a)),
                bx.apply(1, *py.get_unchecked(b) - *py.get_unchecked(a)),
                bx.apply(2, *pz.get_unchecked(b) - *pz.get_unchecked(a)),
            );
            let (ri, rj) = (*r.get_unchecked(a), *r.get_unchecked(b));
            let k = c.stiffness_factor * (ri + rj) + c.stiffness_constant;
            let Geometry { n, touching, overlap } = geometry(d, ri, rj);
            *onx.get_unchecked_mut(q) = n.x;
            *ony.get_unchecked_mut(q) = n.y;
            *onz.get_unchecked_mut(q) = n.z;
            *oov.get_unchecked_mut(q) = overlap;
            *ok.get_unchecked_mut(q) = k;
            if SCALED {
                *okt.get_unchecked_mut(q) = c.tangential_factor * (ri + rj) + c.tangential_constant;
                let (mi, mj) = (*mass.get_unchecked(a), *mass.get_unchecked(b));
                let scaled = mass_scaled_damping(c.damping_factor, k, mi, mj);
                let m_eff = mi * mj / (mi + mj);
                let absolute = select(c.normal_rate > 0.0, c.normal_rate * m_eff, c.normal_damping);
                *og.get_unchecked_mut(q) = select(c.damping_factor > 0.0, scaled, absolute);
                *ogt.get_unchecked_mut(q) = select(c.tangential_rate > 0.0, c.tangential_rate * m_eff, c.tangential_damping);
            }
            *ot.get_unchecked_mut(q) = select(touching, 1.0, 0.0);
            *ori.get_unchecked_mut(q) = ri;
            *orj.get_unchecked_mut(q) = rj;
            if DIAG {
                *ov.get_unchecked_mut(q) = overlap;
            }
            top = top.max(overlap_fraction_bits(overlap, ri, rj));
        }
    }
    for q in 0..ii.len() {
        // SAFETY: the function's contract; the scratch entries were written above.
        unsafe {
            let a = *ii.get_unchecked(q) as usize;
            let b = *jj.get_unchecked(q) as usize;
            let grains = [
                DVec3::new(*vx.get_unchecked(a), *vy.get_unchecked(a), *vz.get_unchecked(a)),
                DVec3::new(*vx.get_unchecked(b), *vy.get_unchecked(b), *vz.get_unchecked(b)),
                DVec3::new(*wx.get_unchecked(a), *wy.get_unchecked(a), *wz.get_unchecked(a)),
                DVec3::new(*wx.get_unchecked(b), *wy.get_unchecked(b), *wz.get_unchecked(b)),
            ];
            let n = DVec3::new(*onx.get_unchecked(q), *ony.get_unchecked(q), *onz.get_unchecked(q));
            let (ri, rj) = (*ori.get_unchecked(q), *orj.get_unchecked(q));
            let gamma_n = if SCALED { *og.get_unchecked(q) } else { c.normal_damping };
            let (vt, fn_mag) = motion(*ok.get_unchecked(q), gamma_n, n, *oov.get_unchecked(q), ri, rj, grains);
            *ovtx.get_unchecked_mut(q) = vt.x;
            *ovty.get_unchecked_mut(q) = vt.y;
            *ovtz.get_unchecked_mut(q) = vt.z;
            *ofn.get_unchecked_mut(q) = fn_mag;
            if DIAG {
                *nf.get_unchecked_mut(q) = select(*ot.get_unchecked(q) != 0.0, fn_mag, 0.0);
            }
        }
    }
    top
}

/// Phase 2: the spring rotated onto the tangent plane (length kept; a zero spring stays
/// as it is, a spring along n is only projected), then extended by v_t Δt.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn rotation_phase(
    dt: f64,
    nx: &[f64],
    ny: &[f64],
    nz: &[f64],
    vtx: &[f64],
    vty: &[f64],
    vtz: &[f64],
    hx: &mut [f64],
    hy: &mut [f64],
    hz: &mut [f64],
) {
    let m = nx
        .len()
        .min(ny.len())
        .min(nz.len())
        .min(vtx.len())
        .min(vty.len())
        .min(vtz.len());
    let m = m.min(hx.len()).min(hy.len()).min(hz.len());
    for q in 0..m {
        let n = DVec3::new(nx[q], ny[q], nz[q]);
        let vt = DVec3::new(vtx[q], vty[q], vtz[q]);
        let s1 = rotate_spring(DVec3::new(hx[q], hy[q], hz[q]), n, vt, dt);
        hx[q] = s1.x;
        hy[q] = s1.y;
        hz[q] = s1.z;
    }
}

/// Phase 3: Coulomb cap, the spring's final state (zero when the grains do not touch)
/// and the pair's force and torques (zero when they do not touch).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn friction_phase<const SCALED: bool>(
    c: Constants,
    nx: &[f64],
    ny: &[f64],
    nz: &[f64],
    vtx: &[f64],
    vty: &[f64],
    vtz: &[f64],
    fnm: &[f64],
    kt: &[f64],
    gt: &[f64],
    tt: &[f64],
    rri: &[f64],
    rrj: &[f64],
    hx: &mut [f64],
    hy: &mut [f64],
    hz: &mut [f64],
    fx: &mut [f64],
    fy: &mut [f64],
    fz: &mut [f64],
    tix: &mut [f64],
    tiy: &mut [f64],
    tiz: &mut [f64],
    tjx: &mut [f64],
    tjy: &mut [f64],
    tjz: &mut [f64],
) {
    let m = nx
        .len()
        .min(ny.len())
        .min(nz.len())
        .min(vtx.len())
        .min(vty.len())
        .min(vtz.len());
    let m = m
        .min(fnm.len())
        .min(kt.len())
        .min(gt.len())
        .min(tt.len())
        .min(rri.len())
        .min(rrj.len());
    let m = m
        .min(hx.len())
        .min(hy.len())
        .min(hz.len())
        .min(fx.len())
        .min(fy.len())
        .min(fz.len());
    let m = m
        .min(tix.len())
        .min(tiy.len())
        .min(tiz.len())
        .min(tjx.len())
        .min(tjy.len())
        .min(tjz.len());
    let mu = c.friction;
    for q in 0..m {
        let gamma_t = if SCALED { gt[q] } else { c.tangential_damping };
        let n = DVec3::new(nx[q], ny[q], nz[q]);
        let vt = DVec3::new(vtx[q], vty[q], vtz[q]);
        let (fn_mag, k_t, touching, ri, rj) = (fnm[q], kt[q], tt[q] != 0.0, rri[q], rrj[q]);
        let s1 = DVec3::new(hx[q], hy[q], hz[q]);
        let Friction { spring: h, force, torque_i, torque_j } =
            friction(mu, gamma_t, k_t, fn_mag, touching, n, vt, s1, ri, rj);
        hx[q] = h.x;
        hy[q] = h.y;
        hz[q] = h.z;
        fx[q] = force.x;
        fy[q] = force.y;
        fz[q] = force.z;
        tix[q] = torque_i.x;
        tiy[q] = torque_i.y;
        tiz[q] = torque_i.z;
        tjx[q] = torque_j.x;
        tjy[q] = torque_j.y;
        tjz[q] = torque_j.z;
    }
}
