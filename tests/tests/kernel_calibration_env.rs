//! `ESKER_VECTOR_PATH` names the pair-loop path and skips the timing (its own binary:
//! the environment and the choice are the process's).

use esker_core::kernel::pairs::{calibration, run_block, vector_path, VectorPath, CALIBRATION_PAIRS};
use esker_core::plugin::{GrainArrays, PairBlock, PairContext, PairResults};
use esker_hookean_coulomb::{HookeanCoulomb, HookeanCoulombParams};

#[test]
fn the_environment_forces_the_path() {
    // SAFETY: set before any other thread of this binary reads the environment.
    unsafe { std::env::set_var("ESKER_VECTOR_PATH", "scalar") };
    assert_eq!(VectorPath::from_name(" AVX2 "), Some(VectorPath::Avx2));
    assert_eq!(VectorPath::from_name("sse9"), None);
    let n = CALIBRATION_PAIRS;
    let ng = n + 1;
    let x: Vec<f64> = (0..ng).map(|k| 0.019 * k as f64).collect();
    let zero = vec![0.0; ng];
    let radius = vec![0.01; ng];
    let mass = vec![1e-2; ng];
    let i: Vec<u32> = (0..n as u32).collect();
    let j: Vec<u32> = (1..=n as u32).collect();
    let mut res: [Vec<f64>; 12] = std::array::from_fn(|_| vec![0.0; n]);
    let [h0, h1, h2, fx, fy, fz, a, b, c, d, e, f] = &mut res;
    let law = HookeanCoulomb::new(HookeanCoulombParams::default());
    let domain = esker_core::geometry::Domain { lo: glam::DVec3::splat(-1.0), hi: glam::DVec3::splat(100.0), periodic: [false; 3] };
    let ctx = PairContext {
        dt: 1e-6,
        domain: &domain,
        grains: GrainArrays { position: [&x, &zero, &zero], velocity: [&zero, &zero, &zero], angular_velocity: [&zero, &zero, &zero], radius: &radius, mass: &mass },
    };
    let mut block = PairBlock {
        i: &i,
        j: &j,
        history: [h0, h1, h2],
        result: PairResults { force: [fx, fy, fz], torque_i: [a, b, c], torque_j: [d, e, f] },
        normal_force: &mut [],
        overlap: &mut [],
    };
    let max_overlap = run_block(&law, &ctx, &mut block);
    assert!(max_overlap > 0.0, "the grains overlap by 1 mm");
    assert!(block.result.force[0].iter().all(|&f| f < 0.0), "each i is pushed away from its j");
    let c = calibration().expect("the first large block decided the path");
    assert!(c.forced);
    assert_eq!(c.chosen, VectorPath::Scalar);
    assert!(c.ns_per_pair.iter().all(Option::is_none), "nothing was timed");
    assert_eq!(vector_path(), VectorPath::Scalar);
}
