//! The DEM kernel gives the same bits whatever its schedule: the branch-free pair law
//! against the branching reference, the fused step against the two-pass reference, and
//! 1, 2 and 3 threads.

use esker_boundaries::{FrozenLayersParams, GravityParams, LateralWallsParams};
use esker_core::grains::GrainFlags;
use esker_core::kernel::step::StepMode;
use esker_core::model::Model;
use esker_core::plugin::PairInput;
use esker_core::rng::Rng;
use esker_core::scenario::{GrainSource, IntegrationParameters, RandomSpec};
use esker_hookean_coulomb::{hookean_coulomb_pair, hookean_coulomb_pair_select, HookeanCoulombParams};
use esker_tests::*;
use glam::DVec3;

fn bits(v: DVec3) -> [u64; 3] {
    [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()]
}

#[test]
fn branch_free_pair_law_gives_the_reference_bits() {
    let mut rng = Rng::new(3);
    let mut touching = 0;
    let mut sliding = 0;
    for case in 0..20_000 {
        let ri = rng.range(0.008, 0.012);
        let rj = rng.range(0.008, 0.012);
        // Separations from deep overlap to just apart.
        let dir = DVec3::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), rng.range(-1.0, 1.0)).normalize_or(DVec3::X);
        let d = dir * (ri + rj) * rng.range(0.9, 1.05);
        let v = |rng: &mut Rng, s: f64| DVec3::new(rng.range(-s, s), rng.range(-s, s), rng.range(-s, s));
        let input = PairInput { d, ri, rj, vi: v(&mut rng, 0.5), vj: v(&mut rng, 0.5), wi: v(&mut rng, 20.0), wj: v(&mut rng, 20.0), mi: 1e-2, mj: 2e-2 };
        // Springs: none, along the normal (projects to zero), small, and far beyond the cap.
        let history = match case % 4 {
            0 => DVec3::ZERO,
            1 => dir * 1e-5,
            2 => v(&mut rng, 1e-6),
            _ => v(&mut rng, 1e-3),
        };
        let (k, mu, gn, gt) = match case % 3 {
            0 => (5.5e5, 0.5, 0.0, 0.0),
            1 => (5.5e5, 0.0, 1.0, 0.5),
            _ => (2.0e6, 0.8, 0.0, 2.0),
        };
        // k_t = k_n, LAMMPS's kt NULL (2/7 k_n), or a stiffer tangential spring.
        let kt = [k, 2.0 / 7.0 * k, 1.5 * k][case % 5 % 3];
        let dt = 1.4e-6;
        let (mut h_ref, mut h_sel) = (history, history);
        let a = hookean_coulomb_pair(k, kt, mu, gn, gt, dt, d, ri, rj, input.vi, input.vj, input.wi, input.wj, &mut h_ref);
        let b = hookean_coulomb_pair_select(k, kt, mu, gn, gt, dt, &input, &mut h_sel);
        assert_eq!(bits(a.force), bits(b.force), "case {case}: force");
        assert_eq!(bits(a.torque_i), bits(b.torque_i), "case {case}: torque on i");
        assert_eq!(bits(a.torque_j), bits(b.torque_j), "case {case}: torque on j");
        assert_eq!(a.normal_force.to_bits(), b.normal_force.to_bits(), "case {case}: normal force");
        assert_eq!(a.overlap.to_bits(), b.overlap.to_bits(), "case {case}: overlap");
        assert_eq!(bits(h_ref), bits(h_sel), "case {case}: spring");
        if a.overlap > 0.0 {
            touching += 1;
            if (a.force + d.normalize() * a.normal_force).length() >= 0.999 * mu * a.normal_force && mu > 0.0 {
                sliding += 1;
            }
        }
    }
    // The cases cover both sides of every select.
    assert!(touching > 5_000 && touching < 19_000, "{touching} touching cases");
    assert!(sliding > 500, "{sliding} sliding cases");
}

/// A settling bed under gravity in a box with lateral walls and a periodic y axis, run
/// for 600 steps (across neighbour rebuilds and reorders), with fixed grains, grains
/// without rotation and a frozen bottom layer (vertical motion only), so that every
/// constraint of the grain update runs; the checkpoint bytes.
fn run(threads: usize, mode: StepMode) -> (Vec<u8>, u64) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let spec = RandomSpec {
            count: 3000,
            lo: DVec3::ZERO,
            hi: DVec3::new(0.5, 0.2, 0.5),
            radius: (0.008, 0.012),
            density: 2600.0,
            allowed_overlap: 0.05,
        };
        let mut g = esker_core::packing::generate(&GrainSource::Random(spec), 5).unwrap();
        for (k, f) in g.flags.iter_mut().enumerate() {
            if k % 37 == 0 {
                f.set(GrainFlags::FIXED);
            }
            if k % 11 == 0 {
                f.set(GrainFlags::NO_ROTATION);
            }
        }
        let mut domain = open_box(DVec3::ZERO, DVec3::new(0.5, 0.2, 0.5));
        domain.periodic = [false, true, false];
        let mut s = scene(
            g,
            domain,
            // Wall friction (the side walls touch free grains; the floor's are frozen),
            // so that the wall springs' forces and torques start the sums too.
            HookeanCoulombParams { normal_damping: 0.5, wall_friction: 0.4, ..Default::default() },
            vec![
                boundary(&GravityParams::default()),
                boundary(&LateralWallsParams { faces: vec!["x-".into(), "x+".into(), "z-".into()] }),
                boundary(&FrozenLayersParams { bottom: 3.0, top: 0.0, wall: "ice".into() }),
            ],
            IntegrationParameters { safety_factor: 0.2, ..Default::default() },
        );
        s.step_mode = mode;
        // Advance in uneven chunks so sampled and unsampled steps mix.
        for chunk in [1u64, 97, 200, 302] {
            s.advance(f64::INFINITY, chunk).expect("stable");
        }
        (s.checkpoint().unwrap(), s.neighbor_builds())
    })
}

#[test]
fn fused_and_two_pass_steps_give_the_same_bits_for_one_two_and_three_threads() {
    let (reference, builds) = run(1, StepMode::TwoPass);
    assert!(builds > 2, "the test should cross neighbour-list rebuilds ({builds})");
    for (threads, mode) in [(2, StepMode::TwoPass), (1, StepMode::Fused), (2, StepMode::Fused), (3, StepMode::Fused)] {
        let (b, _) = run(threads, mode);
        assert!(b == reference, "{mode:?} on {threads} threads differs from the two-pass step on 1 thread");
    }
}
