//! # `hertz-mindlin`: an example esker dynamic plugin
//!
//! Hertz–Mindlin contacts between elastic spheres of one material (Young's modulus E,
//! Poisson's ratio ν), built as a `cdylib` that esker loads at run time:
//!
//! - normal force (Hertz): f_n = 4/3 E* √R* δ^{3/2}, with E* = E / (2(1 − ν²)) and
//!   R* = r_i r_j / (r_i + r_j); repulsive only;
//! - tangential stiffness (Mindlin, no-slip): k_t = 8 G* √(R* δ), G = E / (2(1 + ν)),
//!   G* = G / (2(2 − ν)); the spring δ_t is kept per contact, rotated onto the tangent
//!   plane each step and extended by v_t Δt, f_t = −k_t δ_t;
//! - Coulomb cap |f_t| ≤ μ f_n; when capped the spring is reset to |f_t|/k_t (Luding 2008);
//! - grain-wall contacts: a rigid frictionless plane, f = 4/3 E/(1 − ν²) √r δ^{3/2}.
//!
//! The law is nonlinear, so the stiffness that sets esker's time step (Eq 13) is the
//! tangent stiffness 2 E* √(R* δ) at a reference overlap, `reference_overlap` × r_max.
//!
//! It speaks plugin ABI version 2 and writes one function per pair
//! ([`ContactLaw::pair`]); the block loop over esker's per-component arrays is the
//! default one of `esker-plugin-abi`.
//!
//! Build with `cargo build --release --manifest-path plugins/examples/Cargo.toml`, list
//! with `esker plugins --load plugins/examples/target/release/libesker_hertz_mindlin.so`,
//! run `esker run plugins/examples/hertz-mindlin/hertz-collision.ron`.

use esker_plugin_abi::{declare_plugin, ContactLaw, ContactPlugin, Context, DVec3, GrainColumns, PairForce, PairInput, WallContactC};
use serde::{Deserialize, Serialize};

/// Parameters (a module's `params`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct HertzMindlinParams {
    /// Young's modulus E, Pa.
    pub youngs_modulus: f64,
    /// Poisson's ratio ν.
    pub poisson_ratio: f64,
    /// Coulomb friction coefficient μ.
    pub friction: f64,
    /// Overlap, as a fraction of the largest radius, at which the tangent stiffness for
    /// the time step is taken.
    pub reference_overlap: f64,
}

impl Default for HertzMindlinParams {
    fn default() -> Self {
        Self { youngs_modulus: 7.0e8, poisson_ratio: 0.3, friction: 0.5, reference_overlap: 0.01 }
    }
}

/// The law with its derived constants.
#[derive(Debug, Clone)]
pub struct HertzMindlin {
    /// E* = E / (2(1 − ν²)) of two grains, Pa.
    pub e_star: f64,
    /// E* of a grain on a rigid wall, E / (1 − ν²), Pa.
    pub e_star_wall: f64,
    /// G* = G / (2(2 − ν)) of two grains, Pa.
    pub g_star: f64,
    /// μ.
    pub friction: f64,
    /// Reference overlap fraction.
    pub reference_overlap: f64,
}

impl HertzMindlin {
    /// The law for these parameters.
    pub fn new(p: &HertzMindlinParams) -> Self {
        let nu = p.poisson_ratio;
        let e = p.youngs_modulus;
        let g = e / (2.0 * (1.0 + nu));
        Self {
            e_star: e / (2.0 * (1.0 - nu * nu)),
            e_star_wall: e / (1.0 - nu * nu),
            g_star: g / (2.0 * (2.0 - nu)),
            friction: p.friction,
            reference_overlap: p.reference_overlap,
        }
    }

    /// One pair: `d` from i to j (minimum image), `history` its tangential spring.
    #[inline]
    #[allow(clippy::too_many_arguments)]
    pub fn contact(&self, dt: f64, d: DVec3, ri: f64, rj: f64, vi: DVec3, vj: DVec3, wi: DVec3, wj: DVec3, history: &mut DVec3) -> PairForce {
        let dist2 = d.length_squared();
        let reach = ri + rj;
        if dist2 >= reach * reach {
            *history = DVec3::ZERO;
            return PairForce { overlap: reach - dist2.sqrt(), ..Default::default() };
        }
        let dist = dist2.sqrt();
        let n = d / dist;
        let overlap = reach - dist;
        let r_star = ri * rj / reach;
        let a = (r_star * overlap).sqrt(); // contact radius
        let fn_mag = 4.0 / 3.0 * self.e_star * a * overlap;
        let kt = 8.0 * self.g_star * a;
        let v_rel = vi - vj + (wi * ri + wj * rj).cross(n);
        let vt = v_rel - n * v_rel.dot(n);
        let mut s = *history;
        let len = s.length();
        if len > 0.0 {
            s -= n * s.dot(n);
            let l2 = s.length();
            if l2 > 0.0 {
                s *= len / l2;
            }
        }
        s += vt * dt;
        let mut ft = -(s * kt);
        let ft_len = ft.length();
        let cap = self.friction * fn_mag;
        if ft_len > cap {
            ft *= cap / ft_len;
            s = -ft / kt;
        }
        *history = s;
        PairForce {
            force: -n * fn_mag + ft,
            torque_i: (n * ri).cross(ft),
            torque_j: (n * rj).cross(ft),
            normal_force: fn_mag,
            overlap,
        }
    }
}

impl ContactLaw for HertzMindlin {
    fn max_stiffness(&self, grains: &GrainColumns<'_>) -> f64 {
        let r = grains.radius.iter().cloned().fold(0.0, f64::max);
        let delta = self.reference_overlap * r;
        let pair_n = 2.0 * self.e_star * (0.5 * r * delta).sqrt();
        let pair_t = 8.0 * self.g_star * (0.5 * r * delta).sqrt();
        let wall = 2.0 * self.e_star_wall * (r * delta).sqrt();
        pair_n.max(pair_t).max(wall)
    }

    #[inline]
    fn pair(&self, dt: f64, p: &PairInput, history: &mut DVec3) -> PairForce {
        self.contact(dt, p.d, p.ri, p.rj, p.vi, p.vj, p.wi, p.wj, history)
    }

    fn wall_forces(&self, ctx: &Context<'_>, contacts: &mut [WallContactC]) {
        for c in contacts.iter_mut() {
            let r = ctx.grains.radius[c.grain as usize];
            let d = c.overlap.max(0.0);
            c.force = 4.0 / 3.0 * self.e_star_wall * (r * d).sqrt() * d;
        }
    }
}

/// The factory registered as `hertz-mindlin`.
pub struct HertzMindlinPlugin;

impl ContactPlugin for HertzMindlinPlugin {
    const NAME: &'static str = "hertz-mindlin";
    const SUMMARY: &'static str = "Hertz-Mindlin contacts: f_n = 4/3 E* sqrt(R*) δ^1.5, Mindlin k_t = 8 G* sqrt(R* δ), Coulomb cap (dynamic plugin example)";
    const PARAMETER_DOCS: &'static str = "youngs_modulus: Pa, Young's modulus E of the grains (E* = E/(2(1-ν²)))\n\
         poisson_ratio: 1, Poisson's ratio ν in [0, 0.5)\n\
         friction: 1, Coulomb coefficient μ\n\
         reference_overlap: 1, overlap / r_max at which the tangent stiffness sets Δt";
    type Params = HertzMindlinParams;
    type Law = HertzMindlin;

    fn validate(p: &HertzMindlinParams) -> Vec<(String, String)> {
        let mut e = Vec::new();
        if !(p.youngs_modulus > 0.0 && p.youngs_modulus.is_finite()) {
            e.push(("youngs_modulus".into(), format!("Young's modulus {} Pa must be positive", p.youngs_modulus)));
        }
        if !(0.0..0.5).contains(&p.poisson_ratio) {
            e.push(("poisson_ratio".into(), format!("Poisson's ratio {} must lie in [0, 0.5)", p.poisson_ratio)));
        }
        if !(p.friction >= 0.0 && p.friction.is_finite()) {
            e.push(("friction".into(), format!("friction coefficient {} must be ≥ 0", p.friction)));
        }
        if !(p.reference_overlap > 0.0 && p.reference_overlap <= 1.0) {
            e.push(("reference_overlap".into(), format!("reference overlap {} must lie in (0, 1]", p.reference_overlap)));
        }
        e
    }

    fn build(p: &HertzMindlinParams) -> Result<HertzMindlin, String> {
        Ok(HertzMindlin::new(p))
    }
}

declare_plugin! {
    name: "esker-hertz-mindlin",
    contact_laws: [HertzMindlinPlugin],
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hertz_force_and_third_law() {
        let law = HertzMindlin::new(&HertzMindlinParams::default());
        let r = 0.01;
        let delta = 1e-5;
        let mut h = DVec3::ZERO;
        let f = law.contact(1e-6, DVec3::new(2.0 * r - delta, 0.0, 0.0), r, r, DVec3::ZERO, DVec3::ZERO, DVec3::ZERO, DVec3::ZERO, &mut h);
        let expected = 4.0 / 3.0 * law.e_star * (0.5 * r).sqrt() * delta.powf(1.5);
        assert!((f.normal_force - expected).abs() < 1e-9 * expected);
        assert!((f.force.x + expected).abs() < 1e-9 * expected, "pushes i away from j");
        // Sliding far beyond the Coulomb limit caps the tangential force at μ f_n.
        let mut h = DVec3::ZERO;
        let f = law.contact(1e-3, DVec3::new(2.0 * r - delta, 0.0, 0.0), r, r, DVec3::new(0.0, 1.0, 0.0), DVec3::ZERO, DVec3::ZERO, DVec3::ZERO, &mut h);
        assert!((f.force.y.abs() - 0.5 * f.normal_force).abs() < 1e-9 * f.normal_force);
    }

    /// Grain j gets the reaction: the same pair seen from j (d, radii, velocities and spins
    /// swapped) gives the opposite force, the torques exchanged and the opposite spring,
    /// with unequal radii, sliding and spin so that every term counts.
    #[test]
    fn the_reaction_on_j_is_equal_and_opposite() {
        let law = HertzMindlin::new(&HertzMindlinParams::default());
        let (ri, rj) = (0.010, 0.007);
        let d = DVec3::new(0.0165, 0.0012, -0.0007);
        let (vi, vj) = (DVec3::new(0.03, -0.2, 0.1), DVec3::new(-0.05, 0.04, 0.02));
        let (wi, wj) = (DVec3::new(1.0, -3.0, 2.0), DVec3::new(-2.0, 0.5, 4.0));
        let (mut hi, mut hj) = (DVec3::new(1e-7, 2e-7, -3e-7), DVec3::ZERO);
        let n = d.normalize();
        hi -= n * hi.dot(n);
        hj -= hi;
        for dt in [1e-6, 1e-3] {
            let (mut a, mut b) = (hi, hj);
            let fi = law.contact(dt, d, ri, rj, vi, vj, wi, wj, &mut a);
            let fj = law.contact(dt, -d, rj, ri, vj, vi, wj, wi, &mut b);
            let scale = fi.force.length();
            assert!(fi.normal_force > 0.0 && fi.force.dot(d) < 0.0, "pushes i away from j: {fi:?}");
            assert!((fi.force + fj.force).length() <= 1e-12 * scale, "dt {dt}: {:?} on i, {:?} on j", fi.force, fj.force);
            assert!((fi.normal_force - fj.normal_force).abs() <= 1e-12 * scale && fi.overlap == fj.overlap);
            let tq = fi.torque_i.length().max(fi.torque_j.length());
            assert!(tq > 0.0, "dt {dt}: the tangential force makes torques");
            assert!((fi.torque_i - fj.torque_j).length() <= 1e-12 * tq && (fi.torque_j - fj.torque_i).length() <= 1e-12 * tq, "dt {dt}: torques {fi:?} vs {fj:?}");
            assert!((a + b).length() <= 1e-12 * a.length(), "dt {dt}: springs {a} and {b}");
        }
    }

    #[test]
    fn parameters_are_checked() {
        let bad = HertzMindlinParams { poisson_ratio: 0.7, youngs_modulus: -1.0, ..Default::default() };
        let fields: Vec<_> = HertzMindlinPlugin::validate(&bad).into_iter().map(|(f, _)| f).collect();
        assert_eq!(fields, ["youngs_modulus", "poisson_ratio"]);
    }
}
