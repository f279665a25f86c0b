//! What the integration tests of `darcy` share: the build context and module factories.
#![allow(dead_code)] // each test file uses a part

use esker_core::plugin::{BoundaryCondition, BuildContext, FluidCoupling, ModuleInstance, PluginConfig};

/// A build context for one stage named `main`.
pub fn ctx() -> BuildContext {
    BuildContext { scenario_dir: ".".into(), seed: 1, stage_names: vec!["main".into()] }
}

/// The boundary module `cfg` builds.
pub fn boundary(cfg: &impl PluginConfig) -> Box<dyn BoundaryCondition> {
    match cfg.build(&ctx()).unwrap() {
        ModuleInstance::Boundary(b) => b,
        _ => panic!("not a boundary module"),
    }
}

/// The fluid module `cfg` builds.
pub fn fluid(cfg: &impl PluginConfig) -> Box<dyn FluidCoupling> {
    match cfg.build(&ctx()).unwrap() {
        ModuleInstance::Fluid(f) => f,
        _ => panic!("not a fluid module"),
    }
}

/// `world` with `channel-bc` at −1 kPa/m, `darcy` on 0.05 m cells under the box top (the
/// fluid through `wrap`) and the default Hookean-Coulomb law, its stage `main` begun.
pub fn wet_scene(world: esker_core::plugin::World, wrap: impl FnOnce(Box<dyn FluidCoupling>) -> Box<dyn FluidCoupling>) -> esker_core::dem::DemScene {
    use esker_core::dem::{DemScene, ScheduledBoundary, ScheduledFluid};
    use esker_core::model::Model;
    use esker_core::scenario::{IntegrationParameters, StageSpec};
    let cbc = boundary(&esker_channel_bc::ChannelBcParams { gradient: glam::DVec3::new(-1e3, 0.0, 0.0), ..Default::default() });
    let fluid = wrap(fluid(&esker_darcy::DarcyParams { cell_size: Some(0.05), follow_wall: None, ..Default::default() }));
    let law = esker_hookean_coulomb::HookeanCoulomb::new(esker_hookean_coulomb::HookeanCoulombParams::default());
    let mut s = DemScene::new(
        world,
        Box::new(law),
        vec![ScheduledBoundary { stages: None, module: cbc, active: false }],
        vec![ScheduledFluid { stages: None, module: fluid, active: false }],
        IntegrationParameters::default(),
    );
    s.begin_stage(&StageSpec { name: "main".into(), duration: 1.0, steady: None }, 0).unwrap();
    s
}
