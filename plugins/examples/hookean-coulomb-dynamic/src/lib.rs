//! # `hookean-coulomb-dynamic`: the built-in Hookean-Coulomb law as a dynamic plugin
//!
//! esker's built-in `hookean-coulomb` law (`esker_hookean_coulomb::HookeanCoulomb`, the
//! same stiffnesses, the same per-pair code) compiled into a `cdylib` of plugin ABI
//! version 2, which gets the kernel's blocks as they are (one array per component). It
//! exists to check that a dynamic law gives bit-identical trajectories and to measure
//! what the dynamic dispatch costs. It declares two factories, one per way of writing a
//! version-2 law:
//!
//! - `hookean-coulomb-dynamic` overrides the block call: `pair_block` hands the block to
//!   the built-in law's own vector loop (`esker_core`'s `ContactLaw::pair_block` of the
//!   `PairLaw`, with its phases and its per-CPU paths), so only the boundary differs
//!   from the built-in law;
//! - `hookean-coulomb-dynamic-pairs` writes only `pair` and gets the block loop of
//!   `esker-plugin-abi` for free. Its `pair` is the per-pair function the version-1
//!   example called (`esker_hookean_coulomb::hookean_coulomb_pair`, which skips the work
//!   of a pair that does not touch), with the built-in law's stiffnesses and damping, so
//!   that against `fixtures/hookean-coulomb-v1` only the boundary differs.
//!
//! The version-1 build of this law, kept so that the host's adapter stays tested, is
//! `fixtures/hookean-coulomb-v1`.

use esker_core::geometry::Domain as CoreDomain;
use esker_core::plugin::{GrainArrays, PairContext, PairLaw, PairResults, PluginConfig};
use esker_hookean_coulomb::{hookean_coulomb_pair, HookeanCoulomb, HookeanCoulombParams};
use esker_plugin_abi::{
    declare_plugin, ContactLaw, ContactPlugin, Context, DVec3, GrainColumns, PairBlock, PairForce, PairInput, WallContactC,
};

/// The largest stiffness of the built-in law (pair, wall, tangential), N/m.
fn max_stiffness(law: &HookeanCoulomb, grains: &GrainColumns<'_>) -> f64 {
    let r_max = grains.radius.iter().cloned().fold(0.0, f64::max);
    law.pair_stiffness(r_max, r_max).max(law.wall_stiffness(r_max)).max(law.pair_tangential_stiffness(r_max, r_max))
}

/// The built-in law's `pair`, on the ABI's per-pair types.
#[inline(always)]
fn pair(law: &HookeanCoulomb, dt: f64, p: &PairInput, history: &mut DVec3) -> PairForce {
    let input = esker_core::plugin::PairInput { d: p.d, ri: p.ri, rj: p.rj, vi: p.vi, vj: p.vj, wi: p.wi, wj: p.wj, mi: p.mi, mj: p.mj };
    let f = PairLaw::pair(law, dt, &input, history);
    PairForce { force: f.force, torque_i: f.torque_i, torque_j: f.torque_j, normal_force: f.normal_force, overlap: f.overlap }
}

/// The built-in law's grain-wall forces.
fn wall_forces(law: &HookeanCoulomb, ctx: &Context<'_>, contacts: &mut [WallContactC]) {
    for c in contacts.iter_mut() {
        let r = ctx.grains.radius[c.grain as usize];
        c.force = (law.wall_stiffness(r) * c.overlap + law.params.normal_damping * c.approach_speed).max(0.0);
    }
}

/// The law with the built-in block loop.
pub struct Law(HookeanCoulomb);

impl ContactLaw for Law {
    fn max_stiffness(&self, grains: &GrainColumns<'_>) -> f64 {
        max_stiffness(&self.0, grains)
    }

    #[inline(always)]
    fn pair(&self, dt: f64, input: &PairInput, history: &mut DVec3) -> PairForce {
        pair(&self.0, dt, input, history)
    }

    /// The block, as it is, into the built-in law's own vector loop.
    fn pair_block(&self, ctx: &Context<'_>, b: &mut PairBlock<'_>) -> f64 {
        let g = &ctx.grains;
        let domain = CoreDomain { lo: ctx.domain.lo, hi: ctx.domain.hi, periodic: ctx.domain.periodic };
        let core_ctx = PairContext {
            grains: GrainArrays {
                position: g.position,
                velocity: g.velocity,
                angular_velocity: g.angular_velocity,
                radius: g.radius,
                mass: g.mass,
            },
            domain: &domain,
            dt: ctx.dt,
        };
        let [h0, h1, h2] = &mut b.history;
        let [f0, f1, f2] = &mut b.force;
        let [a0, a1, a2] = &mut b.torque_i;
        let [c0, c1, c2] = &mut b.torque_j;
        let mut block = esker_core::plugin::PairBlock {
            i: b.i,
            j: b.j,
            history: [h0, h1, h2],
            result: PairResults { force: [f0, f1, f2], torque_i: [a0, a1, a2], torque_j: [c0, c1, c2] },
            normal_force: b.normal_force,
            overlap: b.overlap,
        };
        esker_core::plugin::ContactLaw::pair_block(&self.0, &core_ctx, &mut block)
    }

    fn wall_forces(&self, ctx: &Context<'_>, contacts: &mut [WallContactC]) {
        wall_forces(&self.0, ctx, contacts)
    }
}

/// The law with the block loop of `esker-plugin-abi` (only `pair` written).
pub struct PairsLaw(HookeanCoulomb);

impl ContactLaw for PairsLaw {
    fn max_stiffness(&self, grains: &GrainColumns<'_>) -> f64 {
        max_stiffness(&self.0, grains)
    }

    #[inline(always)]
    fn pair(&self, dt: f64, p: &PairInput, history: &mut DVec3) -> PairForce {
        let law = &self.0;
        let k = law.pair_stiffness(p.ri, p.rj);
        let f = hookean_coulomb_pair(
            k,
            law.pair_tangential_stiffness(p.ri, p.rj),
            law.params.friction,
            law.pair_normal_damping(k, p.mi, p.mj),
            law.pair_tangential_damping(p.mi, p.mj),
            dt,
            p.d,
            p.ri,
            p.rj,
            p.vi,
            p.vj,
            p.wi,
            p.wj,
            history,
        );
        PairForce { force: f.force, torque_i: f.torque_i, torque_j: f.torque_j, normal_force: f.normal_force, overlap: f.overlap }
    }

    fn wall_forces(&self, ctx: &Context<'_>, contacts: &mut [WallContactC]) {
        wall_forces(&self.0, ctx, contacts)
    }
}

fn validate(p: &HookeanCoulombParams) -> Vec<(String, String)> {
    PluginConfig::validate(p).into_iter().map(|e| (e.field, e.message)).collect()
}

/// Registered as `hookean-coulomb-dynamic` (the built-in block loop).
pub struct HookeanCoulombDynamic;

impl ContactPlugin for HookeanCoulombDynamic {
    const NAME: &'static str = "hookean-coulomb-dynamic";
    const SUMMARY: &'static str =
        "the built-in hookean-coulomb law (Eqs 9-11) built as a dynamic plugin (ABI 2, the built-in block loop)";
    const PARAMETER_DOCS: &'static str = "the parameters of hookean-coulomb: youngs_modulus, friction, normal_damping, tangential_damping";
    type Params = HookeanCoulombParams;
    type Law = Law;

    fn validate(p: &HookeanCoulombParams) -> Vec<(String, String)> {
        validate(p)
    }

    fn build(p: &HookeanCoulombParams) -> Result<Law, String> {
        Ok(Law(HookeanCoulomb::new(p.clone())))
    }
}

/// Registered as `hookean-coulomb-dynamic-pairs` (the ABI crate's default block loop).
pub struct HookeanCoulombDynamicPairs;

impl ContactPlugin for HookeanCoulombDynamicPairs {
    const NAME: &'static str = "hookean-coulomb-dynamic-pairs";
    const SUMMARY: &'static str =
        "the built-in hookean-coulomb law (Eqs 9-11) as a dynamic plugin (ABI 2, one function per pair, the default block loop)";
    const PARAMETER_DOCS: &'static str = HookeanCoulombDynamic::PARAMETER_DOCS;
    type Params = HookeanCoulombParams;
    type Law = PairsLaw;

    fn validate(p: &HookeanCoulombParams) -> Vec<(String, String)> {
        validate(p)
    }

    fn build(p: &HookeanCoulombParams) -> Result<PairsLaw, String> {
        Ok(PairsLaw(HookeanCoulomb::new(p.clone())))
    }
}

declare_plugin! {
    name: "esker-hookean-coulomb-dynamic",
    contact_laws: [HookeanCoulombDynamic, HookeanCoulombDynamicPairs],
}
