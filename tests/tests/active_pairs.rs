//! The active pairs (core/src/dem/active.rs): between two looks the scene runs the
//! contact law only on the pairs of the Verlet list that may touch. Leaving out pairs
//! that are apart and have no spring must give the same bits as the full list, through
//! rebuilds, grains falling onto a bed (pairs closing), a bed settling, and a coupled
//! wet scene (forces that start from the modules' accumulators).

use esker_boundaries::{GravityParams, LateralWallsParams};
use esker_core::dem::DemScene;
use esker_core::model::Model;
use esker_core::scenario::{GrainSource, IntegrationParameters, RandomSpec};
use esker_hookean_coulomb::HookeanCoulombParams;
use esker_tests::*;
use glam::DVec3;

/// 2,000 grains dropped at random into an open box, damped, with the active pairs on
/// or off.
fn dropped_scene(active: bool) -> DemScene {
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
        HookeanCoulombParams { normal_damping: 50.0, ..Default::default() },
        vec![boundary(&GravityParams::default()), boundary(&LateralWallsParams::default())],
        IntegrationParameters { safety_factor: 0.2, ..Default::default() },
    );
    s.active_pairs = active;
    s
}

/// Runs `steps` steps in chunks of `chunk` (only the last step of each is sampled);
/// returns the smallest number of pairs the law ran on between looks and the list's size
/// then.
fn run(s: &mut DemScene, steps: u64, chunk: u64) -> Option<(usize, usize)> {
    let mut fewest: Option<(usize, usize)> = None;
    let mut done = 0;
    while done < steps {
        let r = s.advance(f64::INFINITY, chunk.min(steps - done)).expect("stable");
        done += r.steps;
        let (a, p) = (s.active_pair_count(), s.pair_count());
        if fewest.is_none_or(|(fa, _)| a < fa) {
            fewest = Some((a, p));
        }
    }
    fewest
}

/// [`dropped_scene`] run for `steps` steps on `threads` threads: the checkpoint, the
/// fewest active pairs (and the list's size) and the neighbour builds.
fn dropped(active: bool, threads: usize, steps: u64, chunk: u64) -> (Vec<u8>, Option<(usize, usize)>, u64) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let mut s = dropped_scene(active);
        let fewest = run(&mut s, steps, chunk);
        (s.checkpoint().unwrap(), fewest, s.neighbor_builds())
    })
}

#[test]
fn falling_and_settling_grains_give_the_bits_of_the_full_list() {
    let (full, _, builds) = dropped(false, 1, 3000, 250);
    assert!(builds > 3, "the test should cross neighbour-list rebuilds ({builds})");
    let (active, fewest, _) = dropped(true, 1, 3000, 250);
    let (a, p) = fewest.expect("measured");
    eprintln!("fewest pairs through the law: {a} of {p}; {builds} builds");
    assert!(a < p, "the active pairs were never used ({a} of {p})");
    assert!(full == active, "the active pairs changed the bits");
    let (two, _, _) = dropped(true, 2, 3000, 250);
    assert!(two == full, "the active pairs on 2 threads changed the bits");
}

#[test]
fn sampled_steps_on_the_active_pairs_and_restarts_give_the_bits_of_the_full_list() {
    // Short chunks: a sampled step (per-grain contact-force sums, contact count) every
    // seven steps runs on the active pairs.
    let (full, _, _) = dropped(false, 1, 1500, 7);
    let (active, fewest, _) = dropped(true, 1, 1500, 7);
    let (a, p) = fewest.expect("measured");
    assert!(a < p, "the active pairs were never used ({a} of {p})");
    assert!(full == active, "sampled steps on the active pairs changed the bits");
    // A checkpoint while the active pairs hold the live springs, restored into a fresh
    // scene: the springs must come back merged into the full list.
    let mut first = dropped_scene(true);
    run(&mut first, 800, 7);
    let bytes = first.checkpoint().unwrap();
    let mut restored = dropped_scene(true);
    restored.restore(&bytes).expect("restore");
    run(&mut restored, 700, 7);
    assert!(restored.checkpoint().unwrap() == full, "a restored run left the straight one");
}

/// The coupled wet scene of tests/scenarios/hard/wet-gradient.ron (grains, ice wall,
/// Darcy fluid, channel pressure faces), 576 grains, 3 ms: the final checkpoint.
fn wet(active: bool) -> Vec<u8> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/hard/wet-gradient.ron");
    let sets: Vec<String> = ["grains.counts=[12, 6, 8]", "domain.hi[1]=0.1512", "stages[0].duration=0.003", "modules.channel-bc.gradient[0]=-10e3"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let loaded = esker_core::scenario::load(&path, &registry(), &sets).expect("loads");
    let mut model = esker_core::assemble::build_model(&loaded).expect("builds");
    let scene = model.as_any_mut().and_then(|a| a.downcast_mut::<DemScene>()).expect("a grain scene");
    scene.active_pairs = active;
    let mut ex = esker_core::runner::Executor::new(model, loaded.scenario.clone(), None);
    let out = ex.run();
    assert_eq!(out.status, esker_core::runner::RunStatus::Completed);
    ex.model().checkpoint().unwrap()
}

#[test]
fn a_coupled_wet_scene_gives_the_bits_of_the_full_list() {
    assert!(wet(true) == wet(false), "the active pairs changed the wet scene's bits");
}
