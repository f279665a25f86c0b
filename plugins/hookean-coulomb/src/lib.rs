//! # `hookean-coulomb`: linear elastic contacts with Coulomb friction (Eqs 9-11)
//!
//! Normal force f_n = k_n δ_n (+ optional dashpot γ_n v_n), repulsive only (Eq 9).
//! Tangential force from an elastic spring δ_t kept per contact (Eq 10): each step the
//! spring is rotated onto the current tangent plane (length preserved), then extended by
//! v_t Δt; f_t = −k_t δ_t − γ_t v_t, capped at μ|f_n|; when capped, the spring is reset
//! to the Coulomb length μ|f_n|/k_t (Luding 2008).
//!
//! Stiffness k_n, by default π E (r_i + r_j) / 4 as in the authors' code (DESIGN §3:
//! this reproduces the paper's Δt = 1.44e-6 s with Table 1; the printed Eq 11 is off by a
//! factor 2), and k_t = k_n unless `tangential_stiffness` is given. Grain-wall contacts
//! have the stiffness of a pair of two equal grains, π E r_i / 2.
//!
//! Walls are frictionless unless `wall_friction: μ_w` (every wall) or
//! `wall_friction_by_name: {"z-": 0.5}` (single walls) gives them friction, as LAMMPS
//! `fix wall/gran ... xmu`: each contact on such a wall then keeps a tangential spring in
//! the wall's plane from step to step (the core carries it, and saves it in restart
//! files), with k_t as above (the wall stiffness, or `tangential_stiffness`) and γ_t,
//! capped at μ_w f_n ([`wall_friction_force`]). The torque (−r n) × f_t spins the grain.
//!
//! Other codes' stiffness settings ([`HookeanCoulombParams`]):
//!
//! - `normal_stiffness: Some(k_n)`: one constant k_n in N/m for every pair and wall
//!   contact, as LAMMPS `pair_style gran/hooke/history kn ...` (`units si`) and LIGGGHTS
//!   `model hooke/stiffness` take it. `youngs_modulus` is then not used.
//! - `modulus_convention: HalfSum`: k = π E (r_i + r_j) / 2 (wall: π E r_i), the form in
//!   which the same E gives twice the stiffness of the authors' (default `QuarterSum`,
//!   also accepted as `Authors`).
//!
//! - `tangential_stiffness: Some(k_t)`: one constant k_t in N/m for the tangential spring
//!   of every pair (LAMMPS `kt`; its `kt NULL` is 2/7 k_n), with either form of k_n.
//!   Without it k_t = k_n pair by pair, bit for bit as before.
//!
//! Damping, either absolute or mass-scaled:
//!
//! - `normal_damping: γ_n`: one dashpot in N s/m for every pair and wall contact (0 in
//!   the paper's runs);
//! - `normal_damping_rate: Some(γ)` and `tangential_damping_rate: Some(γ_t)`, in 1/s:
//!   LAMMPS `gran/hooke/history`'s `gamma_n` and `gamma_t`, the dashpots
//!   γ m_eff and γ_t m_eff of each contact (a wall: the grain's mass), instead of
//!   `normal_damping` and `tangential_damping`;
//! - `restitution: Some(e)` (grain pairs) and `wall_restitution: Some(e_w)` (grain-wall
//!   contacts; `restitution` when not given): the dashpot of each contact is
//!   γ_n = 2 ζ √(k_n m_eff), m_eff = m_i m_j / (m_i + m_j) (a wall: m_eff = m_i), with
//!   the damping ratio ζ that gives a head-on collision the coefficient of restitution e
//!   *for this repulsive-only force* (f_n = max(0, k_n δ_n + γ_n v_n) ends the contact
//!   before δ_n returns to 0). Schwager & Pöschel (2007, Phys. Rev. E 75, 051304) give
//!   e(ζ) = exp(−ζ/√(1−ζ²) · atan2(2ζ√(1−ζ²), 2ζ² − 1)) for ζ < 1, from 1 down to
//!   e⁻² ≈ 0.135 ([`damping_ratio_for_restitution`] inverts it). The textbook
//!   ζ = −ln e / √(π² + ln² e) assumes an attractive dashpot at the end of the contact
//!   and gives 10 % too much bounce at e = 0.5 here. A fixed grain counts with its mass.
//!
//! The law implements [`PairLaw`]: one branch-free function per pair
//! ([`HookeanCoulomb::pair`]), which gives the same bits as the branching reference
//! [`hookean_coulomb_pair`] (tested), which the dynamic-plugin example shares. Its block
//! loop is its own ([`PairLaw::pair_rows`], module `rows`): the same operations split
//! into three phases (contact, spring rotation, friction) over chunks of 64 pairs, so
//! that AVX2's sixteen registers hold what each phase needs; 1.18× the core's one-pass
//! loop on AVX2 (`cargo bench -p esker-hookean-coulomb --bench pair_block`), the same bits
//! on every vector path (tests/tests/kernel_rows.rs).

mod params;
mod rows;

pub use params::{HookeanCoulombParams, ModulusConvention};

use esker_core::grains::GrainSet;
use esker_core::plugin::{
    ModuleKind, PairForce, PairInput, PairLaw, Plugin, Registry, RegistryError, TypedFactory, WallContact, WallContext,
    WallFriction,
};
use glam::DVec3;

/// The law.
#[derive(Debug, Clone)]
pub struct HookeanCoulomb {
    /// Its parameters.
    pub params: HookeanCoulombParams,
    /// N/m per m of r_i + r_j (0 with a constant stiffness).
    stiffness_factor: f64,
    /// Constant part of the stiffness, N/m (0 when derived from E).
    stiffness_constant: f64,
    /// The same two for the tangential stiffness k_t (those of k_n unless
    /// `tangential_stiffness` is given).
    tangential_factor: f64,
    tangential_constant: f64,
    /// 2 ζ of grain pairs' mass-scaled damping (0: `normal_damping`).
    pair_damping_factor: f64,
    /// 2 ζ of grain-wall contacts' mass-scaled damping (0: `normal_damping`).
    wall_damping_factor: f64,
}

/// The smallest coefficient of restitution accepted: e(ζ) falls to e⁻² ≈ 0.1353 as the
/// damping ratio ζ → 1 (module docs).
pub const MIN_RESTITUTION: f64 = 0.14;

/// The coefficient of restitution of a head-on collision under
/// f_n = max(0, k δ_n + 2 ζ √(k m_eff) v_n) with damping ratio `zeta` in [0, 1)
/// (Schwager & Pöschel 2007): exp(−ζ/√(1−ζ²) · atan2(2ζ√(1−ζ²), 2ζ² − 1)).
pub fn restitution_for_damping_ratio(zeta: f64) -> f64 {
    let s = (1.0 - zeta * zeta).sqrt();
    (-zeta / s * (2.0 * zeta * s).atan2(2.0 * zeta * zeta - 1.0)).exp()
}

/// The damping ratio ζ that gives coefficient of restitution `e` (in
/// [[`MIN_RESTITUTION`], 1]) under the repulsive-only linear contact: the inverse of
/// [`restitution_for_damping_ratio`], by bisection (e falls monotonically with ζ), to
/// the last bit.
pub fn damping_ratio_for_restitution(e: f64) -> f64 {
    if e >= 1.0 {
        return 0.0;
    }
    let (mut lo, mut hi) = (0.0f64, 1.0f64 - 1e-12);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if restitution_for_damping_ratio(mid) > e {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

impl HookeanCoulomb {
    /// A law with these parameters.
    pub fn new(params: HookeanCoulombParams) -> Self {
        let (stiffness_factor, stiffness_constant) = match params.normal_stiffness {
            Some(k) => (0.0, k),
            None => match params.modulus_convention {
                ModulusConvention::QuarterSum => (std::f64::consts::PI * params.youngs_modulus / 4.0, 0.0),
                ModulusConvention::HalfSum => (std::f64::consts::PI * params.youngs_modulus / 2.0, 0.0),
            },
        };
        let (tangential_factor, tangential_constant) = match params.tangential_stiffness {
            Some(kt) => (0.0, kt),
            None => (stiffness_factor, stiffness_constant),
        };
        let factor = |e: Option<f64>| e.map_or(0.0, |e| 2.0 * damping_ratio_for_restitution(e));
        let pair_damping_factor = factor(params.restitution);
        let wall_damping_factor = factor(params.wall_restitution.or(params.restitution));
        Self {
            params,
            stiffness_factor,
            stiffness_constant,
            tangential_factor,
            tangential_constant,
            pair_damping_factor,
            wall_damping_factor,
        }
    }

    /// The normal dashpot γ_n of a pair of stiffness `k` (N/m) and masses `mi`, `mj`
    /// (kg), N s/m: 2 ζ √(k m_eff) under `restitution`, else `normal_damping`.
    #[inline(always)]
    pub fn pair_normal_damping(&self, k: f64, mi: f64, mj: f64) -> f64 {
        if self.pair_damping_factor > 0.0 {
            rows::mass_scaled_damping(self.pair_damping_factor, k, mi, mj)
        } else if let Some(rate) = self.params.normal_damping_rate.filter(|&r| r > 0.0) {
            rate * (mi * mj / (mi + mj))
        } else {
            self.params.normal_damping
        }
    }

    /// The tangential dashpot γ_t of a pair of masses `mi`, `mj` (kg), N s/m:
    /// `tangential_damping_rate` · m_eff, else `tangential_damping`.
    #[inline(always)]
    pub fn pair_tangential_damping(&self, mi: f64, mj: f64) -> f64 {
        match self.params.tangential_damping_rate.filter(|&r| r > 0.0) {
            Some(rate) => rate * (mi * mj / (mi + mj)),
            None => self.params.tangential_damping,
        }
    }

    /// The tangential dashpot of a contact on a wall with friction, grain mass `m`
    /// (kg), N s/m: `tangential_damping_rate` · m, else `tangential_damping`.
    #[inline]
    pub fn wall_tangential_damping(&self, m: f64) -> f64 {
        match self.params.tangential_damping_rate.filter(|&r| r > 0.0) {
            Some(rate) => rate * m,
            None => self.params.tangential_damping,
        }
    }

    /// The normal dashpot of a grain-wall contact of stiffness `k` (N/m) and grain mass
    /// `m` (kg), N s/m: 2 ζ √(k m) under `wall_restitution` (or `restitution`), else
    /// `normal_damping`.
    #[inline]
    pub fn wall_normal_damping(&self, k: f64, m: f64) -> f64 {
        if self.wall_damping_factor > 0.0 {
            self.wall_damping_factor * (k * m).sqrt()
        } else if let Some(rate) = self.params.normal_damping_rate.filter(|&r| r > 0.0) {
            rate * m
        } else {
            self.params.normal_damping
        }
    }

    /// Pair normal stiffness k_n, N/m: π E (r_i + r_j)/4 by default, π E (r_i + r_j)/2
    /// with `HalfSum`, or the constant `normal_stiffness`. (Adding the zero constant
    /// leaves the derived value's bits as they are: x + 0 = x.)
    #[inline]
    pub fn pair_stiffness(&self, ri: f64, rj: f64) -> f64 {
        self.stiffness_factor * (ri + rj) + self.stiffness_constant
    }

    /// Pair tangential stiffness k_t, N/m: the constant `tangential_stiffness`, or
    /// [`HookeanCoulomb::pair_stiffness`] (the same expression, so the same bits).
    #[inline]
    pub fn pair_tangential_stiffness(&self, ri: f64, rj: f64) -> f64 {
        self.tangential_factor * (ri + rj) + self.tangential_constant
    }

    /// Grain-wall stiffness, N/m: that of a pair of two grains of radius r (π E r / 2 by
    /// default), or the constant `normal_stiffness` (LAMMPS `fix wall/gran` takes the
    /// pair style's `kn`).
    #[inline]
    pub fn wall_stiffness(&self, r: f64) -> f64 {
        2.0 * self.stiffness_factor * r + self.stiffness_constant
    }

    /// Grain-wall tangential stiffness k_t, N/m (walls with friction): the constant
    /// `tangential_stiffness`, or [`HookeanCoulomb::wall_stiffness`].
    #[inline]
    pub fn wall_tangential_stiffness(&self, r: f64) -> f64 {
        match self.params.tangential_stiffness {
            Some(kt) => kt,
            None => self.wall_stiffness(r),
        }
    }
}

/// The tangential force of one contact on a wall with friction μ_w (`e.friction`) and
/// normal force `normal_force` (N), tangential stiffness `kt` (N/m), damping `gamma_t`
/// (N s/m), step `dt` (s): the spring is kept in the wall's plane, grows by v_t Δt, and
/// the force −k_t ξ − γ_t v_t is capped at μ_w f_n, the spring then set to what the
/// capped force holds (as for a pair, Eq 11).
pub fn wall_friction_force(e: &mut WallFriction, normal_force: f64, kt: f64, gamma_t: f64, dt: f64) {
    let n = e.normal;
    let vt = e.tangential_velocity;
    let spring = e.spring - n * e.spring.dot(n) + vt * dt;
    let elastic = -(spring * kt) - vt * gamma_t;
    let cap = e.friction * normal_force;
    let len = elastic.length();
    if len > cap {
        let force = if len > 0.0 { elastic * (cap / len) } else { DVec3::ZERO };
        e.force = force;
        e.spring = -(force + vt * gamma_t) * (1.0 / kt);
    } else {
        e.force = elastic;
        e.spring = spring;
    }
}

/// One pair of the Hookean-Coulomb law, exposed so other builds (e.g. the dynamic-plugin
/// example) compute exactly the same bits.
#[inline]
#[allow(clippy::too_many_arguments)]
pub fn hookean_coulomb_pair(
    k: f64,
    kt: f64,
    mu: f64,
    gamma_n: f64,
    gamma_t: f64,
    dt: f64,
    d: DVec3,
    ri: f64,
    rj: f64,
    vi: DVec3,
    vj: DVec3,
    wi: DVec3,
    wj: DVec3,
    history: &mut DVec3,
) -> PairForce {
    let dist2 = d.length_squared();
    let reach = ri + rj;
    if dist2 >= reach * reach {
        *history = DVec3::ZERO;
        return PairForce { overlap: reach - dist2.sqrt(), ..Default::default() };
    }
    let dist = dist2.sqrt();
    let n = d * (1.0 / dist); // from i to j (one division, not three)
    let overlap = reach - dist;
    let v_rel = vi - vj + (wi * ri + wj * rj).cross(n);
    let vn = v_rel.dot(n); // > 0: closing
    let vt = v_rel - n * vn;
    let fn_mag = (k * overlap + gamma_n * vn).max(0.0);

    // Rotate the spring onto the current tangent plane, keeping its length.
    let mut s = *history;
    let len2 = s.length_squared();
    if len2 > 0.0 {
        s -= n * s.dot(n);
        let l2 = s.length_squared();
        if l2 > 0.0 {
            s *= (len2 / l2).sqrt();
        }
    }
    s += vt * dt;
    let mut ft = -(s * kt) - vt * gamma_t;
    let ft2 = ft.length_squared();
    let cap = mu * fn_mag;
    // Compared squared: the square root is only taken for sliding contacts.
    if ft2 > cap * cap {
        let ft_len = ft2.sqrt();
        if ft_len > 0.0 {
            ft *= cap / ft_len;
        }
        // Spring consistent with the Coulomb condition (Luding 2008).
        s = -(ft + vt * gamma_t) * (1.0 / kt);
    }
    *history = s;
    let force = -n * fn_mag + ft;
    let torque = (n * ri).cross(ft);
    let torque_j = (n * rj).cross(ft);
    PairForce { force, torque_i: torque, torque_j, normal_force: fn_mag, overlap }
}

/// [`hookean_coulomb_pair`] without branches: both sides of each condition are computed
/// and one is selected, so a loop over pairs vectorises. Operation for operation the same
/// arithmetic, so the same bits (non-touching pairs give zero force and spring, and their
/// (negative) overlap, as there).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn hookean_coulomb_pair_select(
    k: f64,
    kt: f64,
    mu: f64,
    gamma_n: f64,
    gamma_t: f64,
    dt: f64,
    p: &PairInput,
    history: &mut DVec3,
) -> PairForce {
    let c = rows::contact(k, gamma_n, p);
    let s1 = rows::rotate_spring(*history, c.n, c.vt, dt);
    let f = rows::friction(mu, gamma_t, kt, c.normal_force, c.touching, c.n, c.vt, s1, p.ri, p.rj);
    *history = f.spring;
    PairForce {
        force: f.force,
        torque_i: f.torque_i,
        torque_j: f.torque_j,
        normal_force: if c.touching { c.normal_force } else { 0.0 },
        overlap: c.overlap,
    }
}

impl PairLaw for HookeanCoulomb {
    fn name(&self) -> &str {
        "hookean-coulomb"
    }

    fn max_stiffness(&self, grains: &GrainSet) -> f64 {
        let r_max = grains.radius.iter().cloned().fold(0.0, f64::max);
        // Largest pair (two largest grains) and largest wall contact coincide: π E r_max / 2;
        // a stiffer tangential spring bounds Δt too.
        self.pair_stiffness(r_max, r_max).max(self.wall_stiffness(r_max)).max(self.pair_tangential_stiffness(r_max, r_max))
    }

    #[inline(always)]
    fn pair(&self, dt: f64, input: &PairInput, history: &mut DVec3) -> PairForce {
        let p = &self.params;
        let k = self.pair_stiffness(input.ri, input.rj);
        hookean_coulomb_pair_select(
            k,
            self.pair_tangential_stiffness(input.ri, input.rj),
            p.friction,
            self.pair_normal_damping(k, input.mi, input.mj),
            self.pair_tangential_damping(input.mi, input.mj),
            dt,
            input,
            history,
        )
    }

    /// The three-phase loop of [`rows`]: the same bits as [`PairLaw::pair`] on each
    /// pair, with fewer values live at once.
    #[inline(always)]
    unsafe fn pair_rows<const DIAG: bool>(&self, rows: esker_core::kernel::pairs::PairRows<'_>) -> f64 {
        let p = &self.params;
        let c = rows::Constants {
            stiffness_factor: self.stiffness_factor,
            stiffness_constant: self.stiffness_constant,
            tangential_factor: self.tangential_factor,
            tangential_constant: self.tangential_constant,
            friction: p.friction,
            normal_damping: p.normal_damping,
            damping_factor: self.pair_damping_factor,
            tangential_damping: p.tangential_damping,
            normal_rate: p.normal_damping_rate.unwrap_or(0.0),
            tangential_rate: p.tangential_damping_rate.unwrap_or(0.0),
        };
        // SAFETY: the caller's contract.
        unsafe {
            if c.damping_factor > 0.0
                || p.tangential_stiffness.is_some()
                || c.normal_rate > 0.0
                || c.tangential_rate > 0.0
            {
                rows::pair_rows::<DIAG, true>(c, rows)
            } else {
                rows::pair_rows::<DIAG, false>(c, rows)
            }
        }
    }

    fn wall_forces(&self, ctx: &WallContext<'_>, contacts: &mut [WallContact]) {
        let (r, m) = (ctx.grains.radius, ctx.grains.mass);
        for c in contacts.iter_mut() {
            let g = c.grain as usize;
            let k = self.wall_stiffness(r[g]);
            c.force = (k * c.overlap + self.wall_normal_damping(k, m[g]) * c.approach_speed).max(0.0);
        }
    }

    fn wall_friction(&self, wall: &str) -> f64 {
        self.params.wall_friction_by_name.get(wall).copied().unwrap_or(self.params.wall_friction)
    }

    /// No force across a gap: a pair that does not touch gets `+0.0` results and a
    /// `+0.0` spring (the selects of its friction phase).
    fn zero_when_apart(&self) -> bool {
        true
    }

    fn wall_friction_forces(&self, ctx: &WallContext<'_>, contacts: &[WallContact], friction: &mut [WallFriction]) {
        let (r, m) = (ctx.grains.radius, ctx.grains.mass);
        for (c, e) in contacts.iter().zip(friction.iter_mut()) {
            if e.friction > 0.0 {
                let kt = self.wall_tangential_stiffness(r[c.grain as usize]);
                let gamma_t = self.wall_tangential_damping(m[c.grain as usize]);
                wall_friction_force(e, c.force, kt, gamma_t, ctx.dt);
            }
        }
    }
}

/// Registers `hookean-coulomb`.
pub struct HookeanCoulombPlugin;

impl Plugin for HookeanCoulombPlugin {
    fn build(&self, registry: &mut Registry) -> Result<(), RegistryError> {
        registry.register(TypedFactory::<HookeanCoulombParams>::new(
            "hookean-coulomb",
            ModuleKind::Contact,
            "linear elastic contacts with Coulomb friction and tangential history (Eqs 9-11)",
            "youngs_modulus: Pa, E in k = πE(ri+rj)/4 (Table 1: 7e8)\n\
             modulus_convention: QuarterSum (= Authors, k = πE(ri+rj)/4, wall πEr/2) or HalfSum (k = πE(ri+rj)/2, wall πEr)\n\
             normal_stiffness: N/m, constant k_n for pairs and walls instead of E, as LAMMPS gran/hooke kn (None)\n\
             tangential_stiffness: N/m, constant k_t of the pairs' tangential springs, as LAMMPS kt (None: = k_n)\n\
             friction: 1, Coulomb coefficient μ (Table 1: 0.5)\n\
             normal_damping: N s/m, dashpot γ_n (0: the paper's runs)\n\
             restitution: 1, coefficient of restitution of grain pairs in [0.14, 1]: mass-scaled γ_n = 2ζ√(k m_eff) (None: normal_damping)\n\
             wall_restitution: 1, the same for grain-wall contacts (None: restitution, else normal_damping)\n\
             tangential_damping: N s/m, dashpot γ_t (0)\n\
             normal_damping_rate: 1/s, mass-scaled γ_n = rate·m_eff as LAMMPS gamma_n (None: normal_damping)\n\
             tangential_damping_rate: 1/s, mass-scaled γ_t = rate·m_eff as LAMMPS gamma_t (None: tangential_damping)\n\
             wall_friction: 1, Coulomb μ_w of grain-wall contacts with a tangential spring, as fix wall/gran xmu (0: frictionless walls)\n\
             wall_friction_by_name: {wall: μ_w}, per wall over wall_friction, e.g. {\"z-\": 0.5}",
        ))
    }
}
