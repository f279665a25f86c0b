//! # `hookean-coulomb-dynamic`: the built-in Hookean-Coulomb law as a dynamic plugin
//!
//! The same per-pair code as esker's built-in `hookean-coulomb`
//! (`esker_hookean_coulomb::hookean_coulomb_pair`, the same stiffnesses and the same
//! minimum-image arithmetic), compiled into a `cdylib` and called through the C ABI one
//! chunk of pairs at a time. It exists to check that a dynamic law gives bit-identical
//! trajectories and to measure what the dynamic dispatch costs.

use esker_core::geometry::Domain;
use esker_core::plugin::PluginConfig;
use esker_hookean_coulomb::{hookean_coulomb_pair, HookeanCoulomb, HookeanCoulombParams};
use esker_plugin_abi::{declare_plugin, ContactLaw, ContactPlugin, Context, DVec3, Grains, PairC, PairForceC, WallContactC};

/// The law: esker's own, wrapped.
pub struct Law(HookeanCoulomb);

impl ContactLaw for Law {
    fn max_stiffness(&self, grains: &Grains<'_>) -> f64 {
        let r_max = grains.radius.iter().cloned().fold(0.0, f64::max);
        self.0.pair_stiffness(r_max, r_max).max(self.0.wall_stiffness(r_max)).max(self.0.pair_tangential_stiffness(r_max, r_max))
    }

    fn pair_forces(&self, ctx: &Context<'_>, pairs: &[PairC], history: &mut [DVec3], out: &mut [PairForceC]) {
        let g = &ctx.grains;
        let p = &self.0.params;
        let domain = Domain { lo: ctx.domain.lo, hi: ctx.domain.hi, periodic: ctx.domain.periodic };
        for ((pair, h), o) in pairs.iter().zip(history.iter_mut()).zip(out.iter_mut()) {
            let (i, j) = (pair.i as usize, pair.j as usize);
            let d = domain.min_image(g.position[j] - g.position[i]);
            let f = hookean_coulomb_pair(
                self.0.pair_stiffness(g.radius[i], g.radius[j]),
                self.0.pair_tangential_stiffness(g.radius[i], g.radius[j]),
                p.friction,
                p.normal_damping,
                p.tangential_damping,
                ctx.dt,
                d,
                g.radius[i],
                g.radius[j],
                g.velocity[i],
                g.velocity[j],
                g.angular_velocity[i],
                g.angular_velocity[j],
                h,
            );
            *o = PairForceC {
                force: f.force,
                torque_i: f.torque_i,
                torque_j: f.torque_j,
                normal_force: f.normal_force,
                overlap: f.overlap,
            };
        }
    }

    fn wall_forces(&self, ctx: &Context<'_>, contacts: &mut [WallContactC]) {
        for c in contacts.iter_mut() {
            let r = ctx.grains.radius[c.grain as usize];
            c.force = (self.0.wall_stiffness(r) * c.overlap + self.0.params.normal_damping * c.approach_speed).max(0.0);
        }
    }
}

/// Registered as `hookean-coulomb-dynamic`.
pub struct HookeanCoulombDynamic;

impl ContactPlugin for HookeanCoulombDynamic {
    const NAME: &'static str = "hookean-coulomb-dynamic";
    const SUMMARY: &'static str = "the built-in hookean-coulomb law (Eqs 9-11) built as a dynamic plugin";
    const PARAMETER_DOCS: &'static str = "the parameters of hookean-coulomb: youngs_modulus, friction, normal_damping, tangential_damping";
    type Params = HookeanCoulombParams;
    type Law = Law;

    fn validate(p: &HookeanCoulombParams) -> Vec<(String, String)> {
        PluginConfig::validate(p).into_iter().map(|e| (e.field, e.message)).collect()
    }

    fn build(p: &HookeanCoulombParams) -> Result<Law, String> {
        Ok(Law(HookeanCoulomb::new(p.clone())))
    }
}

declare_plugin! {
    name: "esker-hookean-coulomb-dynamic",
    contact_laws: [HookeanCoulombDynamic],
}
