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
