//! Same scene, same bits, whatever the thread count.

use esker_boundaries::{GravityParams, LateralWallsParams};
use esker_core::model::Model;
use esker_core::scenario::{GrainSource, IntegrationParameters, RandomSpec};
use esker_hookean_coulomb::HookeanCoulombParams;
use esker_tests::*;
use glam::DVec3;

fn run(threads: usize) -> Vec<u8> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let spec = RandomSpec {
            count: 2000,
            lo: DVec3::ZERO,
            hi: DVec3::new(0.4, 0.2, 0.5),
            radius: (0.008, 0.012),
            density: 2600.0,
            allowed_overlap: 0.05,
        };
        let g = esker_core::packing::generate(&GrainSource::Random(spec), 11).unwrap();
        let mut s = scene(
            g,
            open_box(DVec3::ZERO, DVec3::new(0.4, 0.2, 0.5)),
            HookeanCoulombParams::default(),
            vec![boundary(&GravityParams::default()), boundary(&LateralWallsParams::default())],
            IntegrationParameters { safety_factor: 0.2, ..Default::default() },
        );
        for _ in 0..1000 {
            s.step().expect("stable");
        }
        assert!(s.neighbor_builds() > 1, "the test should cross neighbour-list rebuilds");
        s.checkpoint().unwrap()
    })
}

#[test]
fn two_thousand_grains_thousand_steps_bit_identical_for_one_and_two_threads() {
    let a = run(1);
    let b = run(2);
    assert_eq!(a.len(), b.len());
    assert!(a == b, "state differs between 1 and 2 threads");
}

/// The coupled wet scene (grains, ice wall, Darcy fluid, channel pressure faces) of
/// tests/scenarios/hard/wet-gradient.ron, widened to 576 grains (two grain chunks), run
/// for 3 ms on `threads` worker threads: the final checkpoint and the step count.
fn wet_run(threads: usize) -> (Vec<u8>, u64) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/hard/wet-gradient.ron");
        let sets: Vec<String> = ["grains.counts=[12, 6, 8]", "domain.hi[1]=0.1512", "stages[0].duration=0.003", "modules.channel-bc.gradient[0]=-10e3"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let loaded = esker_core::scenario::load(&path, &registry(), &sets).expect("loads");
        let model = esker_core::assemble::build_model(&loaded).expect("builds");
        let mut ex = esker_core::runner::Executor::new(model, loaded.scenario.clone(), None);
        let out = ex.run();
        assert_eq!(out.status, esker_core::runner::RunStatus::Completed, "{threads} thread(s)");
        let steps = out.final_value("step").unwrap_or(f64::NAN) as u64;
        let fluid_steps = out.final_value("fluid_steps").unwrap_or(0.0);
        assert!(fluid_steps > 100.0, "the fluid took {fluid_steps} steps");
        let scene = ex.model().as_any().and_then(|a| a.downcast_ref::<esker_core::dem::DemScene>()).expect("a grain scene");
        assert!(scene.world.grains.len() > esker_core::dem::GRAIN_CHUNK, "{} grains: one chunk", scene.world.grains.len());
        (ex.model().checkpoint().unwrap(), steps)
    })
}

#[test]
fn a_coupled_wet_scene_is_bit_identical_for_one_two_and_three_threads() {
    let (a, steps) = wet_run(1);
    eprintln!("wet scene: {steps} steps, checkpoint {} bytes", a.len());
    assert!(steps > 200, "{steps} steps");
    for threads in [2, 3] {
        let (b, s) = wet_run(threads);
        assert_eq!(s, steps, "{threads} threads took another number of steps");
        assert!(a == b, "the coupled wet state differs between 1 and {threads} threads");
    }
}
