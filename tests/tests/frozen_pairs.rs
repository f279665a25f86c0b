//! Pairs of two fixed grains are left out of the half pair list (issue 16): a fixed grain
//! never moves, so such a pair acts on nothing that moves. The list still holds every
//! pair a free grain is in, the free grains move with the same bits as with the pairs
//! listed, and a grain set free at a stage start gets its pairs with the fixed grains
//! back.

use std::collections::{BTreeMap, HashMap};

use esker_core::dem::{DemScene, ScheduledBoundary};
use esker_core::error::ModelError;
use esker_core::geometry::Domain;
use esker_core::grains::{GrainFlags, GrainSet};
use esker_core::kernel::step::StepMode;
use esker_core::kernel::sweep::{ForceStart, SweepParams};
use esker_core::kernel::{build, step, HotGrains, HotPairs, Vec3s};
use esker_core::model::Model;
use esker_core::neighbors::NeighborList;
use esker_core::plugin::{BoundaryCondition, ContactLaw, World};
use esker_core::rng::Rng;
use esker_core::scenario::{IntegrationParameters, StageSpec};
use esker_hookean_coulomb::{HookeanCoulomb, HookeanCoulombParams};
use glam::DVec3;

/// Radius of the fixed grains and of the free layer on them, m.
const R: f64 = 0.01;
/// Lattice spacing of the fixed block: lattice neighbours overlap by 0.1 mm.
const S: f64 = 0.0199;
/// Fixed grains per row (the box is periodic in x and y over NX spacings).
const NX: usize = 8;
/// Layers of fixed grains.
const LAYERS: usize = 2;

const GRAVITY: DVec3 = DVec3::new(0.0, 0.0, -9.81);

fn domain() -> Domain {
    let l = NX as f64 * S;
    Domain { lo: DVec3::ZERO, hi: DVec3::new(l, l, 0.3), periodic: [true, true, false] }
}

/// Damped near 0.7 of critical for two grains of the bed, so that the falling grains
/// stay on it.
fn law() -> HookeanCoulombParams {
    HookeanCoulombParams { normal_damping: 350.0, ..Default::default() }
}

fn params() -> IntegrationParameters {
    IntegrationParameters { safety_factor: 0.2, ..Default::default() }
}

/// A block of NX × NX × LAYERS fixed grains (r = 1 cm, each touching its six lattice
/// neighbours, periodic in x and y), a layer of free grains of about the same size
/// seated in the hollows of its top (each touching four fixed grains and its four
/// neighbours in the layer) and `falling` free grains (r = 8-12 mm) just above, thrown down at
/// 0.5-1.5 m/s with a random sideways velocity and spin (seed 4).
fn bed(falling: usize) -> GrainSet {
    let mut g = GrainSet::new();
    for k in 0..LAYERS {
        for j in 0..NX {
            for i in 0..NX {
                let x = DVec3::new((i as f64 + 0.5) * S, (j as f64 + 0.5) * S, R + k as f64 * S);
                let n = g.push(x, R, 2600.0);
                g.flags[n] = GrainFlags(GrainFlags::FIXED | GrainFlags::NO_ROTATION);
            }
        }
    }
    // Seated in the hollows, overlapping the four fixed grains below and the four
    // neighbours in the layer by 20 nm (a push of about twice its weight).
    let r = 0.5 * S + 1e-8;
    let top = R + (LAYERS - 1) as f64 * S;
    let seat = top + ((R + r - 2e-8).powi(2) - 0.5 * S * S).sqrt();
    for j in 0..NX {
        for i in 0..NX {
            g.push(DVec3::new(i as f64 * S, j as f64 * S, seat), r, 2600.0);
        }
    }
    let mut rng = Rng::new(4);
    let per_layer = 5 * 5;
    let spacing = NX as f64 * S / 5.0;
    for f in 0..falling {
        let (i, j, k) = (f % 5, (f / 5) % 5, f / per_layer);
        let r = rng.range(0.008, 0.012);
        let jitter = DVec3::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), 0.0) * (0.5 * spacing - r) * 0.8;
        let x = DVec3::new((i as f64 + 0.5) * spacing, (j as f64 + 0.5) * spacing, seat + 0.024 + k as f64 * 0.025) + jitter;
        let n = g.push(x, r, 2600.0);
        g.velocity[n] = DVec3::new(rng.range(-0.5, 0.5), rng.range(-0.5, 0.5), -rng.range(0.5, 1.5));
        g.angular_velocity[n] = DVec3::new(rng.range(-20.0, 20.0), rng.range(-20.0, 20.0), rng.range(-20.0, 20.0));
    }
    g
}

fn stage(name: &str) -> StageSpec {
    StageSpec { name: name.into(), duration: 1.0, steady: None }
}

/// A scene of `grains` under gravity (set on the world: no module runs each step) with
/// the boundaries given, not begun.
fn scene(grains: GrainSet, boundaries: Vec<ScheduledBoundary>) -> DemScene {
    let world = World { grains, domain: domain(), gravity: GRAVITY, ..Default::default() };
    DemScene::new(world, Box::new(HookeanCoulomb::new(law())), boundaries, Vec::new(), params())
}

fn fixed(g: &GrainSet, k: usize) -> bool {
    g.flags[k].has(GrainFlags::FIXED)
}

/// Checks the scene's list against a brute-force search of its grains (in the kernel's
/// order, as the view holds them after a build): no pair has two fixed grains, and every
/// other pair closer than r_i + r_j + skin is listed. Returns the touching pairs found
/// (free-free, free-fixed, fixed-fixed), so that callers can see the cases are there.
fn check_list(s: &DemScene, what: &str) -> [usize; 3] {
    let nl = s.neighbor_list();
    let g = &s.world.grains;
    let d = &s.world.domain;
    let skin = s.skin();
    for p in &nl.pairs {
        let (i, j) = (p.i as usize, p.j as usize);
        assert!(!(fixed(g, i) && fixed(g, j)), "{what}: pair of fixed grains {} and {} is listed", g.id[i], g.id[j]);
    }
    let listed: std::collections::HashSet<(u32, u32)> = nl.pairs.iter().map(|p| (p.i, p.j)).collect();
    let mut touching = [0usize; 3];
    for i in 0..g.len() {
        for j in i + 1..g.len() {
            let dist = d.min_image(g.position[j] - g.position[i]).length();
            let both = fixed(g, i) as usize + fixed(g, j) as usize;
            if dist < g.radius[i] + g.radius[j] {
                touching[both] += 1;
            }
            let reach = g.radius[i] + g.radius[j] + skin;
            if both < 2 && dist < reach {
                assert!(
                    listed.contains(&(i as u32, j as u32)),
                    "{what}: grains {} and {} ({} fixed) are {dist:.5} m apart (reach {reach:.5} m) but not listed",
                    g.id[i],
                    g.id[j],
                    both
                );
            }
        }
    }
    touching
}

/// (1) After a build no listed pair has two fixed grains, and every pair of a free grain
/// within reach is listed: at the start (the first build) and after the grains fell
/// onto the bed (builds that reorder).
#[test]
fn the_list_leaves_out_pairs_of_two_fixed_grains_and_keeps_every_other() {
    let mut s = scene(bed(75), Vec::new());
    s.begin_stage(&stage("main"), 0).expect("stage begins");
    let [ff, fx, xx] = check_list(&s, "first build");
    assert!(ff > 50 && fx > 200 && xx > 300, "touching pairs free-free {ff}, free-fixed {fx}, fixed-fixed {xx}");
    // The fixed-fixed contacts the list leaves out are most of the block's pairs.
    let n_fixed = NX * NX * LAYERS;
    s.advance(f64::INFINITY, 3000).expect("stable");
    assert!(s.neighbor_builds() > 2, "the run should cross builds ({})", s.neighbor_builds());
    s.rebuild_neighbors();
    let [ff, fx, xx] = check_list(&s, "after 3000 steps");
    assert!(ff > 20 && fx > 10 && xx > 3 * n_fixed / 2, "touching pairs free-free {ff}, free-fixed {fx}, fixed-fixed {xx}");
}

/// A copy of the scene's step for a scene without walls and modules (gravity on the
/// world), driving the kernel directly: the build, the skin test on the last step's
/// drift and the fused step, as [`DemScene`] does. With `keep_fixed_pairs` it replaces
/// the list after each build by every pair in reach, found by brute force (springs
/// carried by identity): the list the kernel built before it left out the pairs of two
/// fixed grains.
struct Kernel {
    grains: HotGrains,
    pairs: HotPairs,
    law: HookeanCoulomb,
    domain: Domain,
    params: IntegrationParameters,
    dt: f64,
    first: bool,
    drift: Option<(u64, f64)>,
    keep_fixed_pairs: bool,
}

impl Kernel {
    fn new(g: &GrainSet, dt: f64, skin: f64, keep_fixed_pairs: bool) -> Self {
        let mut grains = HotGrains::default();
        grains.load(g);
        let mut pairs = HotPairs::default();
        pairs.skin = skin;
        Kernel {
            grains,
            pairs,
            law: HookeanCoulomb::new(law()),
            domain: domain(),
            params: params(),
            dt,
            first: true,
            drift: None,
            keep_fixed_pairs,
        }
    }

    fn is_fixed(&self, k: usize) -> bool {
        self.grains.flags[k] & GrainFlags::FIXED != 0
    }

    fn rebuild(&mut self) {
        // The springs of the listed pairs, by identity (lower id first).
        let mut springs: HashMap<(u32, u32), DVec3> = HashMap::new();
        for k in 0..self.pairs.len() {
            let (i, j) = (self.pairs.i[k] as usize, self.pairs.j[k] as usize);
            let (a, b, h) = (self.grains.id[i], self.grains.id[j], self.pairs.history.get(k));
            springs.insert(if a < b { (a, b) } else { (b, a) }, if a < b { h } else { -h });
        }
        // The build (its cell order, its reference positions and its count).
        build::rebuild(&mut self.grains, &mut self.pairs, &self.domain, self.params.reorder, self.params.cell_order);
        if !self.keep_fixed_pairs {
            return;
        }
        // The list as it was built before: every pair `i < j` closer than
        // r_i + r_j + skin (the build's test, operation for operation), found by brute
        // force so that it does not depend on the build's list, in `(i, j)` order.
        let n = self.grains.len();
        let (pos, rad) = (&self.grains.position, &self.grains.radius);
        let mut all: Vec<(u32, u32, DVec3)> = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                let d = self.domain.min_image(pos.get(j) - pos.get(i));
                let reach = rad[i] + rad[j] + self.pairs.skin;
                if d.length_squared() < reach * reach {
                    let (a, b) = (self.grains.id[i], self.grains.id[j]);
                    let h = if a < b {
                        springs.get(&(a, b)).copied().unwrap_or(DVec3::ZERO)
                    } else {
                        -springs.get(&(b, a)).copied().unwrap_or(DVec3::ZERO)
                    };
                    all.push((i as u32, j as u32, h));
                }
            }
        }
        // It holds the build's list and the pairs of two fixed grains besides.
        let built: Vec<(u32, u32)> = self.pairs.i.iter().copied().zip(self.pairs.j.iter().copied()).collect();
        let others: Vec<(u32, u32)> = all
            .iter()
            .filter(|p| !(self.is_fixed(p.0 as usize) && self.is_fixed(p.1 as usize)))
            .map(|p| (p.0, p.1))
            .collect();
        assert_eq!(built, others, "the build lists every pair in reach but those of two fixed grains");
        self.pairs.i = all.iter().map(|p| p.0).collect();
        self.pairs.j = all.iter().map(|p| p.1).collect();
        let mut history = Vec3s::zeros(all.len());
        for (k, p) in all.iter().enumerate() {
            history.set(k, p.2);
        }
        self.pairs.history = history;
        self.pairs.index(n);
        assert!(self.pairs.well_formed(n));
    }

    fn step(&mut self) {
        let drift_sq = match self.drift {
            Some((builds, d)) if builds == self.pairs.builds => d,
            _ => self.grains.max_drift_sq(&self.domain),
        };
        let half_skin = 0.5 * self.pairs.skin;
        if !(drift_sq <= half_skin * half_skin) {
            self.rebuild();
        }
        self.law.begin_step(&self.grains.arrays());
        let sp = SweepParams {
            drift: true,
            dt: self.dt,
            gravity: GRAVITY,
            rotation: self.params.rotation,
            first: self.first,
            domain: &self.domain,
            walls: &[],
            wall_contacts: &[],
            wall_friction: &[],
        };
        let (_, maxima, _) =
            step::run(StepMode::Fused, &self.law, &self.domain, &mut self.grains, &mut self.pairs, &sp, ForceStart::Walls, None);
        self.drift = Some((self.pairs.builds, maxima.drift_sq));
        self.first = false;
    }

    /// Position, velocity and angular velocity bits of every free grain, by identity.
    fn free_state(&self) -> BTreeMap<u32, [u64; 9]> {
        let g = &self.grains;
        (0..g.len())
            .filter(|&k| !self.is_fixed(k))
            .map(|k| (g.id[k], state_bits(g.position.get(k), g.velocity.get(k), g.angular_velocity.get(k))))
            .collect()
    }
}

fn state_bits(x: DVec3, v: DVec3, w: DVec3) -> [u64; 9] {
    [x.x, x.y, x.z, v.x, v.y, v.z, w.x, w.y, w.z].map(f64::to_bits)
}

fn scene_free_state(s: &DemScene) -> BTreeMap<u32, [u64; 9]> {
    let g = &s.world.grains;
    (0..g.len())
        .filter(|&k| !fixed(g, k))
        .map(|k| (g.id[k], state_bits(g.position[k], g.velocity[k], g.angular_velocity[k])))
        .collect()
}

/// (2) The free grains move with the same bits as with the pairs of two fixed grains
/// listed. The reference is the kernel driven step by step with the list replaced after
/// every build by every pair in reach (the list as built before they were left out): a
/// free grain's sums gather only its own pairs, in pair order, which leaving other pairs
/// out does not change, and the builds come at the same steps in the same grain order
/// (the fixed grains do not drift). The scene itself ([`DemScene`], which leaves them
/// out) must give the same bits as both.
#[test]
fn free_grains_move_with_the_same_bits_as_with_the_fixed_pairs_listed() {
    const STEPS: usize = 3000;
    let g = bed(75);
    let mut s = scene(g.clone(), Vec::new());
    s.begin_stage(&stage("main"), 0).expect("stage begins");
    let (dt, skin) = (s.world.dt, s.skin());
    let mut with = Kernel::new(&g, dt, skin, true);
    let mut without = Kernel::new(&g, dt, skin, false);
    let start = without.free_state();
    for _ in 0..STEPS {
        with.step();
        without.step();
    }
    s.advance(f64::INFINITY, STEPS as u64).expect("stable");

    // The comparison means something: the lists differ by the block's pairs, the run
    // crosses builds (and reorders), and the free grains moved and hit the bed.
    let n_fixed = NX * NX * LAYERS;
    let n = g.len() as f64;
    eprintln!(
        "{} grains ({n_fixed} fixed): {} pairs ({:.2}/grain) with the fixed pairs, {} ({:.2}/grain) without",
        g.len(),
        with.pairs.len(),
        with.pairs.len() as f64 / n,
        without.pairs.len(),
        without.pairs.len() as f64 / n
    );
    assert!(
        with.pairs.len() >= without.pairs.len() + 2 * n_fixed,
        "pairs with the fixed ones {}, without {}",
        with.pairs.len(),
        without.pairs.len()
    );
    assert_eq!(with.pairs.builds, without.pairs.builds);
    assert!(without.pairs.builds > 2, "the run should cross builds ({})", without.pairs.builds);
    assert_eq!(s.neighbor_builds(), without.pairs.builds);
    assert_eq!(s.pair_count(), without.pairs.len());
    let end = without.free_state();
    let moved = start.iter().filter(|(id, a)| end[id][..3] != a[..3]).count();
    assert_eq!(moved, start.len(), "every free grain moved");
    // Many falling grains hit the bed or each other (their velocity is not that of a
    // free fall any more).
    let w = &s.world.grains;
    let first_falling = (NX * NX * (LAYERS + 1)) as u32;
    let t = STEPS as f64 * dt;
    let hit = (0..w.len())
        .filter(|&k| w.id[k] >= first_falling)
        .filter(|&k| (w.velocity[k] - (g.velocity[w.id[k] as usize] + GRAVITY * t)).length() > 0.1)
        .count();
    assert!(hit > 15, "{hit} falling grains hit something");

    let reference = with.free_state();
    assert_eq!(reference.len(), end.len());
    for (id, a) in &reference {
        assert_eq!(&end[id], a, "free grain {id}: the kernel without the fixed pairs differs from the one with them");
    }
    let scene = scene_free_state(&s);
    for (id, a) in &reference {
        assert_eq!(&scene[id], a, "free grain {id}: the scene differs from the kernel with the fixed pairs listed");
    }
}

/// Clears the fixed flag of the grains `ids` at its stage start (a module that sets a
/// frozen bed free).
struct Release {
    ids: Vec<u32>,
}

impl BoundaryCondition for Release {
    fn name(&self) -> &str {
        "release"
    }
    fn begin_stage(&mut self, world: &mut World) -> Result<(), ModelError> {
        let g = &mut world.grains;
        for k in 0..g.len() {
            if self.ids.contains(&g.id[k]) {
                g.flags[k] = GrainFlags::FREE;
            }
        }
        Ok(())
    }
    fn touches_grains_each_step(&self) -> bool {
        false
    }
}

/// Springs by identity pair (lower id first, the spring as seen from it).
fn springs(nl: &NeighborList, g: &GrainSet) -> HashMap<(u32, u32), DVec3> {
    nl.pairs
        .iter()
        .zip(&nl.history)
        .map(|(p, &h)| {
            let (a, b) = (g.id[p.i as usize], g.id[p.j as usize]);
            if a < b {
                ((a, b), h)
            } else {
                ((b, a), -h)
            }
        })
        .collect()
}

/// (3) Grains of the fixed block set free at a stage start get their pairs with the
/// fixed grains back at once (the stage start builds the list again), with zero
/// springs; every other pair keeps its spring through that build.
#[test]
fn grains_set_free_at_a_stage_start_get_their_pairs_back() {
    let g = bed(75);
    // Every third grain of the block's top layer.
    let released: Vec<u32> = (0..g.len()).filter(|&k| fixed(&g, k) && g.position[k].z > R + 0.5 * S && k % 3 == 0).map(|k| g.id[k]).collect();
    assert!(released.len() > 15);
    let b = vec![ScheduledBoundary {
        stages: Some(vec!["release".into()]),
        module: Box::new(Release { ids: released.clone() }),
        active: false,
    }];
    let mut s = scene(g, b);
    s.begin_stage(&stage("hold"), 0).expect("stage begins");
    s.advance(f64::INFINITY, 400).expect("stable");
    s.rebuild_neighbors();
    check_list(&s, "hold");
    let before = springs(&s.neighbor_list(), &s.world.grains);
    let builds = s.neighbor_builds();

    s.begin_stage(&stage("release"), 1).expect("stage begins");
    assert_eq!(s.neighbor_builds(), builds + 1, "the stage start builds the list again");
    let g = &s.world.grains;
    for &id in &released {
        assert!(!fixed(g, esker_tests::index_of(g, id)), "grain {id} is free in the kernel's view");
    }
    // The released grains' pairs with fixed grains are listed again (check_list: every
    // pair within reach that is not fixed-fixed), and they touch.
    let [_, free_fixed, _] = check_list(&s, "release");
    let after = springs(&s.neighbor_list(), g);
    let is_released = |id: u32| released.contains(&id);
    let is_fixed_id = |id: u32| fixed(g, esker_tests::index_of(g, id));
    let back: Vec<_> = after.keys().filter(|&&(a, b)| (is_released(a) && is_fixed_id(b)) || (is_released(b) && is_fixed_id(a))).collect();
    assert!(back.len() >= 4 * released.len(), "{} pairs of released grains with fixed ones", back.len());
    assert!(free_fixed > 0);
    for k in &back {
        assert!(!before.contains_key(k), "pair {k:?} of a released and a fixed grain was listed while both were fixed");
        assert_eq!(after[k], DVec3::ZERO, "pair {k:?}: a pair of two fixed grains keeps no spring");
    }
    // Every other pair kept its spring through the build.
    let mut carried = 0;
    for (k, h) in &before {
        if let Some(a) = after.get(k) {
            assert_eq!(state_bits(*a, DVec3::ZERO, DVec3::ZERO), state_bits(*h, DVec3::ZERO, DVec3::ZERO), "pair {k:?}: spring");
            if *h != DVec3::ZERO {
                carried += 1;
            }
        } else {
            assert_eq!(*h, DVec3::ZERO, "pair {k:?} with a spring was dropped");
        }
    }
    assert!(carried > 50, "{carried} springs carried over");

    // The released grains move now (their pairs act on them) and stay in the bed.
    s.advance(f64::INFINITY, 400).expect("stable");
    let g = &s.world.grains;
    let mut moved = 0;
    for &id in &released {
        let k = esker_tests::index_of(g, id);
        if g.displacement[k] != DVec3::ZERO {
            moved += 1;
        }
        assert!(g.displacement[k].length() < 0.1 * R, "grain {id} moved {:?}", g.displacement[k]);
    }
    assert_eq!(moved, released.len());
}

