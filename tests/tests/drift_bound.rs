//! The drift bound (`DriftBound` in core/src/dem/drift.rs): the scene measures how far
//! the grains drifted since the last neighbour build only when the sum of the steps'
//! largest moves passes half the skin, not at every step. The rebuild test must then
//! fire at the same steps as a measurement at every step, and so give the same bits:
//! grains falling into a box with walls (many rebuilds) and grains falling through a
//! box periodic in x and y (drifts across the periodic faces), on 1 and 2 threads.

use esker_boundaries::{GravityParams, LateralWallsParams};
use esker_core::dem::DemScene;
use esker_core::model::Model;
use esker_core::scenario::{GrainSource, IntegrationParameters, RandomSpec};
use esker_hookean_coulomb::HookeanCoulombParams;
use esker_tests::*;
use glam::DVec3;

/// 2,000 grains dropped at random into a 0.4 × 0.2 × 0.5 m box, periodic in x and y
/// when `periodic` (walls on the other faces), damped.
fn dropped(periodic: bool) -> DemScene {
    let (lo, hi) = (DVec3::ZERO, DVec3::new(0.4, 0.2, 0.5));
    let spec = RandomSpec { count: 2000, lo, hi, radius: (0.008, 0.012), density: 2600.0, allowed_overlap: 0.05 };
    let g = esker_core::packing::generate(&GrainSource::Random(spec), 11).unwrap();
    let mut domain = open_box(lo, hi);
    let walls = if periodic {
        domain.periodic = [true, true, false];
        LateralWallsParams { faces: vec!["z-".into(), "z+".into()] }
    } else {
        LateralWallsParams::default()
    };
    scene(
        g,
        domain,
        HookeanCoulombParams { normal_damping: 50.0, ..Default::default() },
        vec![boundary(&GravityParams::default()), boundary(&walls)],
        IntegrationParameters { safety_factor: 0.2, ..Default::default() },
    )
}

/// Runs `steps` steps, one `advance` call of `chunk` steps at a time; returns the
/// neighbour builds after each call and the final checkpoint.
fn run(periodic: bool, exact: bool, threads: usize, steps: u64, chunk: u64) -> (Vec<u64>, Vec<u8>) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let mut s = dropped(periodic);
        s.set_exact_drift_each_step(exact);
        let mut builds = Vec::new();
        let mut done = 0;
        while done < steps {
            let r = s.advance(f64::INFINITY, chunk.min(steps - done)).expect("stable");
            assert!(r.steps > 0, "no progress");
            done += r.steps;
            builds.push(s.neighbor_builds());
        }
        (builds, s.checkpoint().expect("checkpoint"))
    })
}

fn same_rebuilds_and_bits(periodic: bool) {
    // One step per call for the first 600 steps (the fall: a rebuild every few steps),
    // so that a rebuild one step early or late shows in the counts.
    let (exact_builds, exact) = run(periodic, true, 1, 600, 1);
    let last = *exact_builds.last().unwrap();
    assert!(last > 20, "the fall should rebuild often ({last} builds)");
    let (bound_builds, bound) = run(periodic, false, 1, 600, 1);
    assert_eq!(bound_builds, exact_builds, "the bound rebuilt at other steps");
    assert!(bound == exact, "the bound changed the bits");
    // Further on, in longer calls, and on 2 threads.
    let (_, exact) = run(periodic, true, 1, 2500, 250);
    let (_, two) = run(periodic, false, 2, 2500, 250);
    assert!(two == exact, "the bound on 2 threads changed the bits");
}

#[test]
fn the_drift_bound_rebuilds_at_the_steps_of_a_measurement_every_step() {
    same_rebuilds_and_bits(false);
}

#[test]
fn the_drift_bound_holds_across_periodic_faces() {
    same_rebuilds_and_bits(true);
}
