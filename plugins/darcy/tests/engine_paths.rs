//! The two ways the engine steps a fluid give the same bits.
//!
//! `darcy` keeps its Eq 12 force as a field that the kernel adds after each grain's wall
//! contacts (`FluidCoupling::prepare_grain_forces`), and reads the grains' positions and
//! velocities from the kernel's arrays (`FluidCoupling::reads_kernel_motion`), so the
//! view is neither cleared, filled nor copied into each step. A module that offers
//! neither goes the general way: the view's accumulators are cleared, filled with the
//! wall contacts, the module adds its force (`apply_forces`), the kernel starts from
//! them, and the view's motion is copied before each fluid step. The truth here is
//! `darcy` behind a wrapper that hides the two new methods: the same scene (grains
//! falling onto walls in pore water, rebuilding their neighbour lists as they go) must
//! reach the same bits both ways, stepped many steps per `advance` call so that the
//! view lags the kernel between looks.

use esker_core::dem::DemScene;
use esker_core::error::ModelError;
use esker_core::geometry::{Domain, Wall};
use esker_core::kernel::step::StepMode;
use esker_core::grains::GrainSet;
use esker_core::model::{Model, ObservableInfo};
use esker_core::plugin::{FluidCoupling, World};
use esker_core::rng::Rng;
use glam::DVec3;

mod common;

/// A fluid module seen only through the methods every fluid has (the engine's general
/// way).
struct Legacy(Box<dyn FluidCoupling>);

impl FluidCoupling for Legacy {
    fn name(&self) -> &str {
        self.0.name()
    }
    fn begin_stage(&mut self, world: &mut World) -> Result<(), ModelError> {
        self.0.begin_stage(world)
    }
    fn step(&mut self, world: &World) -> Result<(), ModelError> {
        self.0.step(world)
    }
    fn apply_forces(&mut self, world: &mut World) {
        self.0.apply_forces(world)
    }
    fn reads_angular_velocity(&self) -> bool {
        self.0.reads_angular_velocity()
    }
    fn max_time_step(&self, world: &World) -> Option<f64> {
        self.0.max_time_step(world)
    }
    fn observables(&self) -> Vec<ObservableInfo> {
        self.0.observables()
    }
    fn sample(&self, world: &World, out: &mut Vec<f64>) {
        self.0.sample(world, out)
    }
}

/// 576 grains (r = 8-12 mm) on a jittered lattice in a 0.3 × 0.1 × 0.4 m box, with
/// random velocities, above walls at x = 0, x = 0.3 m and z = 0, in water at
/// −1 kPa/m; `legacy`: the fluid behind [`Legacy`].
fn scene(legacy: bool) -> DemScene {
    let mut g = GrainSet::new();
    let mut rng = Rng::new(5);
    for k in 0..12 {
        for j in 0..4 {
            for i in 0..12 {
                // The outer columns and the lowest row a little closer to the walls than
                // the larger radii: contacts from the first step.
                let jitter = DVec3::new(rng.uniform() - 0.5, rng.uniform() - 0.5, rng.uniform()) * 0.002;
                let x = DVec3::new(0.0105 + 0.02536 * i as f64, 0.0125 + 0.025 * j as f64, 0.0095 + 0.025 * k as f64) + jitter;
                let q = g.push(x, 0.008 + 0.004 * rng.uniform(), 2600.0);
                g.velocity[q] = DVec3::new(rng.uniform() - 0.5, rng.uniform() - 0.5, rng.uniform() - 0.5) * 0.2;
            }
        }
    }
    let domain = Domain { lo: DVec3::ZERO, hi: DVec3::new(0.3, 0.1, 0.4), periodic: [false, true, false] };
    let mut w = World { grains: g, domain, gravity: DVec3::new(0.0, 0.0, -9.81), ..Default::default() };
    w.walls.add(Wall::fixed("x-", DVec3::X, DVec3::ZERO, 0.04));
    w.walls.add(Wall::fixed("x+", -DVec3::X, DVec3::new(0.3, 0.0, 0.0), 0.04));
    w.walls.add(Wall::fixed("z-", DVec3::Z, DVec3::ZERO, 0.03));
    common::wet_scene(w, |fluid| if legacy { Box::new(Legacy(fluid)) } else { fluid })
}

/// Every grain's position, velocity and spin by id, as bits, and the observables' bits.
fn state(s: &mut DemScene) -> (Vec<(u32, [u64; 9])>, Vec<u64>) {
    let mut obs = Vec::new();
    s.observables(&mut obs);
    let g = &s.world.grains;
    let mut grains: Vec<(u32, [u64; 9])> = (0..g.len())
        .map(|k| {
            let mut b = [0u64; 9];
            for a in 0..3 {
                b[a] = g.position[k][a].to_bits();
                b[3 + a] = g.velocity[k][a].to_bits();
                b[6 + a] = g.angular_velocity[k][a].to_bits();
            }
            (g.id[k], b)
        })
        .collect();
    grains.sort_unstable_by_key(|e| e.0);
    (grains, obs.iter().map(|v| v.to_bits()).collect())
}

#[test]
fn the_fluid_field_and_kernel_motion_give_the_bits_of_the_general_way() {
    compare(StepMode::Fused);
}

/// The two-pass reference step adds the field in its own per-grain start.
#[test]
fn the_same_holds_for_the_two_pass_step() {
    compare(StepMode::TwoPass);
}

fn compare(mode: StepMode) {
    let (mut fast, mut general) = (scene(false), scene(true));
    fast.step_mode = mode;
    general.step_mode = mode;
    let mut rebuilds = 0;
    let mut touched = std::collections::BTreeSet::new();
    for round in 0..6 {
        let until = fast.world.time + 1.0;
        let a = fast.advance(until, 150).unwrap();
        let b = general.advance(until, 150).unwrap();
        assert_eq!((a.steps, b.steps), (150, 150), "round {round}");
        let (sa, sb) = (state(&mut fast), state(&mut general));
        assert!(sa.0 == sb.0, "round {round}: grain states differ");
        assert!(sa.1 == sb.1, "round {round}: observables differ");
        rebuilds = fast.neighbor_builds();
        touched.extend(fast.world.walls.walls.iter().filter(|w| w.grain_force > 0.0).map(|w| w.name.clone()));
    }
    // The grains moved enough to be reordered (the force's stencils taken anew), and
    // touched walls (the field added after wall contacts) at the ends of rounds.
    assert!(rebuilds >= 2, "only {rebuilds} neighbour-list builds");
    assert!(touched.len() >= 2, "walls touched: {touched:?}");
}
