//! Shared helpers for esker's integration tests: building small scenes directly through
//! the core API, without scenario files.

use esker_core::dem::{DemScene, ScheduledBoundary};
use esker_core::geometry::Domain;
use esker_core::grains::GrainSet;
use esker_core::model::Model;
use esker_core::plugin::{BoundaryCondition, BuildContext, ModuleInstance, PluginConfig, World};
use esker_core::scenario::{IntegrationParameters, StageSpec};
use esker_hookean_coulomb::{HookeanCoulomb, HookeanCoulombParams};
use glam::DVec3;

/// The built-in registry.
pub fn registry() -> esker_core::plugin::Registry {
    esker_plugins::builtin_registry()
}

/// A build context for tests.
pub fn ctx() -> BuildContext {
    BuildContext { scenario_dir: ".".into(), seed: 1, stage_names: vec!["main".into()] }
}

/// A boundary module built from its config.
pub fn boundary(cfg: &impl PluginConfig) -> Box<dyn BoundaryCondition> {
    match cfg.build(&ctx()).expect("builds") {
        ModuleInstance::Boundary(b) => b,
        _ => panic!("not a boundary condition"),
    }
}

/// A scene of `grains` in `domain` with the Hookean-Coulomb law and the given boundaries,
/// with its single stage `main` begun.
pub fn scene(
    grains: GrainSet,
    domain: Domain,
    law: HookeanCoulombParams,
    boundaries: Vec<Box<dyn BoundaryCondition>>,
    params: IntegrationParameters,
) -> DemScene {
    let world = World { grains, domain, ..Default::default() };
    let b = boundaries.into_iter().map(|module| ScheduledBoundary { stages: None, module, active: false }).collect();
    let mut s = DemScene::new(world, Box::new(HookeanCoulomb::new(law)), b, Vec::new(), params);
    s.begin_stage(&StageSpec { name: "main".into(), duration: 1.0, steady: None }, 0).expect("stage begins");
    s
}

/// An open box (no periodic axes) from `lo` to `hi`.
pub fn open_box(lo: DVec3, hi: DVec3) -> Domain {
    Domain { lo, hi, periodic: [false; 3] }
}

/// Index of the grain with identity `id` (grains may be reordered).
pub fn index_of(g: &GrainSet, id: u32) -> usize {
    g.id.iter().position(|&x| x == id).expect("grain exists")
}
