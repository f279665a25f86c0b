//! The per-step copy of the grains' motion into `world.grains` leaves the angular
//! velocities out when no per-step module reads them
//! (`BoundaryCondition::reads_angular_velocity`, `FluidCoupling::reads_angular_velocity`),
//! and copies them when one does.
//!
//! The truth is the same scene stepped one step per `advance` call, which brings the
//! whole view up to date after every step. A module that reads the spins must see, at
//! each step, exactly the spins the grains had after the step before; whoever looks
//! after `advance` must see current spins either way.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

use esker_core::dem::{DemScene, ScheduledBoundary};
use esker_core::geometry::Domain;
use esker_core::grains::GrainSet;
use esker_core::model::Model;
use esker_core::plugin::{BoundaryCondition, World};
use esker_core::rng::Rng;
use esker_core::scenario::{IntegrationParameters, StageSpec};
use esker_hookean_coulomb::{HookeanCoulomb, HookeanCoulombParams};
use glam::DVec3;

/// Spins by grain id, as bits.
type Spins = BTreeMap<u32, [u64; 3]>;

fn spins(g: &GrainSet) -> Spins {
    (0..g.len()).map(|k| (g.id[k], g.angular_velocity[k].to_array().map(f64::to_bits))).collect()
}

/// Records the spins it is handed at each step.
struct Spy {
    reads: bool,
    seen: Arc<Mutex<Vec<Spins>>>,
}

impl BoundaryCondition for Spy {
    fn name(&self) -> &str {
        if self.reads {
            "spy-reads-spin"
        } else {
            "spy-no-spin"
        }
    }
    fn apply_forces(&mut self, world: &mut World) {
        self.seen.lock().unwrap().push(spins(&world.grains));
    }
    fn reads_angular_velocity(&self) -> bool {
        self.reads
    }
}

const L: f64 = 0.2;

/// A periodic box of grains (r = 8-12 mm) on a jittered lattice, some overlapping, with
/// random velocities and spins: the contacts' friction changes every spin.
fn grains() -> GrainSet {
    let mut g = GrainSet::new();
    let mut rng = Rng::new(11);
    let n = 9;
    let s = L / n as f64;
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let x = DVec3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5) * s;
                let r = 0.008 + 0.004 * rng.uniform();
                let q = g.push(x, r, 2600.0);
                g.velocity[q] = DVec3::new(rng.uniform() - 0.5, rng.uniform() - 0.5, rng.uniform() - 0.5);
                g.angular_velocity[q] = DVec3::new(rng.uniform() - 0.5, rng.uniform() - 0.5, rng.uniform() - 0.5) * 50.0;
            }
        }
    }
    g
}

fn scene(spies: Vec<(bool, Arc<Mutex<Vec<Spins>>>)>) -> DemScene {
    let world = World {
        grains: grains(),
        domain: Domain { lo: DVec3::ZERO, hi: DVec3::splat(L), periodic: [true; 3] },
        ..Default::default()
    };
    let boundaries = spies
        .into_iter()
        .map(|(reads, seen)| ScheduledBoundary { stages: None, module: Box::new(Spy { reads, seen }), active: false })
        .collect();
    let law = HookeanCoulomb::new(HookeanCoulombParams { normal_damping: 50.0, ..Default::default() });
    let mut s = DemScene::new(world, Box::new(law), boundaries, Vec::new(), IntegrationParameters::default());
    s.begin_stage(&StageSpec { name: "main".into(), duration: 1.0, steady: None }, 0).expect("stage begins");
    s
}

const STEPS: u64 = 300;

/// The view's spins after each of `STEPS` steps, one step per `advance`.
fn truth() -> Vec<Spins> {
    let mut s = scene(Vec::new());
    (0..STEPS)
        .map(|_| {
            s.advance(f64::INFINITY, 1).expect("a stable step");
            spins(&s.world.grains)
        })
        .collect()
}

#[test]
fn a_module_that_reads_spins_sees_current_ones_and_one_that_does_not_is_spared_the_copy() {
    let truth = truth();
    // The spins change from step to step, or this test would show nothing.
    let changed = truth.windows(2).filter(|w| w[0] != w[1]).count();
    assert!(changed as u64 >= STEPS - 2, "spins changed in {changed} of {STEPS} steps");

    // Both kinds of module at once: the reader sees the spins of the step before.
    let (reader, other) = (Arc::new(Mutex::new(Vec::new())), Arc::new(Mutex::new(Vec::new())));
    let mut s = scene(vec![(false, other.clone()), (true, reader.clone())]);
    s.advance(f64::INFINITY, STEPS).expect("stable steps");
    let seen = reader.lock().unwrap();
    assert_eq!(seen.len() as u64, STEPS);
    for k in 1..STEPS as usize {
        assert!(seen[k] == truth[k - 1], "step {k}: the spin-reading module saw other spins than the grains had");
        assert!(other.lock().unwrap()[k] == truth[k - 1], "step {k}: the copy was made for the reader, so both see it");
    }
    assert!(spins(&s.world.grains) == truth[STEPS as usize - 1], "the view after advance holds the current spins");

    // Only a module that does not read them: the copy leaves the spins out during the
    // run (it sees the ones of the last full copy: a neighbour-list rebuild that
    // reorders the grains makes one), and the view is whole afterwards.
    let alone = Arc::new(Mutex::new(Vec::new()));
    let mut s = scene(vec![(false, alone.clone())]);
    s.advance(f64::INFINITY, STEPS).expect("stable steps");
    let seen = alone.lock().unwrap();
    let stale = (1..STEPS as usize).filter(|&k| seen[k] != truth[k - 1]).count();
    assert!(stale as u64 >= STEPS / 2, "only {stale} of {STEPS} steps handed stale spins: the copy still includes them");
    assert!(spins(&s.world.grains) == truth[STEPS as usize - 1], "the view after advance holds the current spins");
}
