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

/// 2,500 grains placed at random (seed 9) in a 0.4 × 0.2 × 0.5 m box with walls,
/// falling under gravity for `steps` steps (ε = 0.2); returns the checkpoint bytes, so
/// that tests compare whole states bit for bit (the kernel's vector paths, the path
/// calibration).
pub fn falling_box_checkpoint(steps: u64) -> Vec<u8> {
    let mut s = falling_box();
    s.advance(f64::INFINITY, steps).expect("stable");
    s.checkpoint().expect("checkpoint")
}

/// The scene of [`falling_box_checkpoint`], its stage begun.
pub fn falling_box() -> DemScene {
    use esker_boundaries::{GravityParams, LateralWallsParams};
    use esker_core::scenario::{GrainSource, RandomSpec};
    let spec = RandomSpec {
        count: 2500,
        lo: DVec3::ZERO,
        hi: DVec3::new(0.4, 0.2, 0.5),
        radius: (0.008, 0.012),
        density: 2600.0,
        allowed_overlap: 0.05,
    };
    let g = esker_core::packing::generate(&GrainSource::Random(spec), 9).expect("the grains fit");
    scene(
        g,
        open_box(DVec3::ZERO, DVec3::new(0.4, 0.2, 0.5)),
        HookeanCoulombParams::default(),
        vec![boundary(&GravityParams::default()), boundary(&LateralWallsParams::default())],
        IntegrationParameters { safety_factor: 0.2, ..Default::default() },
    )
}
