//! The pair loop's vector paths (scalar, AVX2, AVX-512) give the same bits: the physics
//! uses no fused multiply-add and every lane does the scalar loop's operations. One test
//! in its own binary, since the path is chosen for the whole process.

use esker_boundaries::{GravityParams, LateralWallsParams};
use esker_core::kernel::pairs::{set_vector_path, VectorPath};
use esker_core::model::Model;
use esker_core::scenario::{GrainSource, IntegrationParameters, RandomSpec};
use esker_hookean_coulomb::HookeanCoulombParams;
use esker_tests::*;
use glam::DVec3;

fn run() -> Vec<u8> {
    let spec = RandomSpec {
        count: 2500,
        lo: DVec3::ZERO,
        hi: DVec3::new(0.4, 0.2, 0.5),
        radius: (0.008, 0.012),
        density: 2600.0,
        allowed_overlap: 0.05,
    };
    let g = esker_core::packing::generate(&GrainSource::Random(spec), 9).unwrap();
    let mut s = scene(
        g,
        open_box(DVec3::ZERO, DVec3::new(0.4, 0.2, 0.5)),
        HookeanCoulombParams::default(),
        vec![boundary(&GravityParams::default()), boundary(&LateralWallsParams::default())],
        IntegrationParameters { safety_factor: 0.2, ..Default::default() },
    );
    s.advance(f64::INFINITY, 500).expect("stable");
    s.checkpoint().unwrap()
}

#[test]
fn scalar_and_vector_pair_loops_give_the_same_bits() {
    assert_eq!(set_vector_path(VectorPath::Scalar), VectorPath::Scalar);
    let reference = run();
    let mut compared = Vec::new();
    for path in [VectorPath::Avx2, VectorPath::Avx512] {
        if !path.supported() {
            println!("skipped: this CPU has no {}", path.name());
            continue;
        }
        assert_eq!(set_vector_path(path), path);
        assert!(run() == reference, "the {} pair loop differs from the scalar one", path.name());
        compared.push(path.name());
    }
    println!("compared with scalar: {compared:?}");
    // CI's machines have AVX2 at least; a machine without it compares nothing.
    if std::env::var("CI").is_ok() && cfg!(target_arch = "x86_64") {
        assert!(!compared.is_empty(), "no vector path could be compared on this CI machine");
    }
}
