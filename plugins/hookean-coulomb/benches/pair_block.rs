//! The Hookean-Coulomb pair law on one in-cache block, per vector path: the part of the
//! grain step that the law owns, without the memory traffic of a whole scene (for that,
//! `esker bench --scenario benches/lammps/esker-box.ron`).
//!
//! The block: grains on a jittered cubic lattice (r = 8-12 mm, spacing 19.5 mm, so most
//! neighbours touch, as in a settled bed), each lattice neighbour along +x, +y, +z a pair,
//! springs seeded as after a few steps of shear. Run with
//! `cargo bench -p esker-hookean-coulomb --bench pair_block`; divan prints ns per block of
//! 4,752 pairs and, as a throughput, pairs per second.

use esker_core::geometry::Domain;
use esker_core::grains::GrainSet;
use esker_core::kernel::pairs::{run_block_on, VectorPath};
use esker_core::plugin::{
    GrainArrays, PairBlock, PairContext, PairForce, PairInput, PairLaw, PairResults, WallContact,
    WallContext,
};
use esker_core::rng::Rng;
use esker_hookean_coulomb::{HookeanCoulomb, HookeanCoulombParams};
use glam::DVec3;

/// Lattice edge (grains per axis); 12³ grains give 3 × 12² × 11 = 4,752 pairs.
const EDGE: usize = 12;

fn main() {
    divan::main();
}

struct Scene {
    position: [Vec<f64>; 3],
    velocity: [Vec<f64>; 3],
    angular_velocity: [Vec<f64>; 3],
    radius: Vec<f64>,
    mass: Vec<f64>,
    i: Vec<u32>,
    j: Vec<u32>,
    history: [Vec<f64>; 3],
    domain: Domain,
}

fn scene() -> Scene {
    let mut rng = Rng::new(7);
    let spacing = 0.0195;
    let mut s = Scene {
        position: Default::default(),
        velocity: Default::default(),
        angular_velocity: Default::default(),
        radius: vec![],
        mass: vec![],
        i: vec![],
        j: vec![],
        history: Default::default(),
        domain: Domain {
            lo: DVec3::ZERO,
            hi: DVec3::splat(spacing * EDGE as f64),
            periodic: [false; 3],
        },
    };
    let index = |x: usize, y: usize, z: usize| ((z * EDGE + y) * EDGE + x) as u32;
    for z in 0..EDGE {
        for y in 0..EDGE {
            for x in 0..EDGE {
                for (a, c) in [x, y, z].into_iter().enumerate() {
                    s.position[a].push((c as f64 + 0.5) * spacing + rng.range(-0.5e-3, 0.5e-3));
                    s.velocity[a].push(rng.range(-0.01, 0.01));
                    s.angular_velocity[a].push(rng.range(-1.0, 1.0));
                }
                let r = rng.range(0.008, 0.012);
                s.radius.push(r);
                s.mass
                    .push(2600.0 * 4.0 / 3.0 * std::f64::consts::PI * r * r * r);
                let me = index(x, y, z);
                for (dx, dy, dz) in [(1, 0, 0), (0, 1, 0), (0, 0, 1)] {
                    if x + dx < EDGE && y + dy < EDGE && z + dz < EDGE {
                        s.i.push(me);
                        s.j.push(index(x + dx, y + dy, z + dz));
                        for h in &mut s.history {
                            h.push(rng.range(-2e-5, 2e-5));
                        }
                    }
                }
            }
        }
    }
    s
}

/// The law with only its per-pair function: the core's default block loop, for
/// comparison with the law's own three-phase loop.
struct PerPair(HookeanCoulomb);

impl PairLaw for PerPair {
    fn name(&self) -> &str {
        "hookean-coulomb (per pair)"
    }
    fn max_stiffness(&self, grains: &GrainSet) -> f64 {
        PairLaw::max_stiffness(&self.0, grains)
    }
    #[inline(always)]
    fn pair(&self, dt: f64, input: &PairInput, history: &mut DVec3) -> PairForce {
        self.0.pair(dt, input, history)
    }
    fn wall_forces(&self, ctx: &WallContext<'_>, contacts: &mut [WallContact]) {
        PairLaw::wall_forces(&self.0, ctx, contacts)
    }
}

/// Hookean-Coulomb's own block loop (three phases).
#[divan::bench(args = ["scalar", "avx2", "avx512"])]
fn hookean_coulomb_block(bencher: divan::Bencher, path: &str) {
    block(
        bencher,
        path,
        &HookeanCoulomb::new(HookeanCoulombParams::default()),
    );
}

/// The same law through the core's default loop ([`PairLaw::pair`] pair by pair).
#[divan::bench(args = ["scalar", "avx2", "avx512"])]
fn per_pair_block(bencher: divan::Bencher, path: &str) {
    block(
        bencher,
        path,
        &PerPair(HookeanCoulomb::new(HookeanCoulombParams::default())),
    );
}

fn block<L: PairLaw>(bencher: divan::Bencher, path: &str, law: &L) {
    let path = match path {
        "avx2" => VectorPath::Avx2,
        "avx512" => VectorPath::Avx512,
        _ => VectorPath::Scalar,
    };
    if !path.supported() {
        eprintln!("{} is not supported by this CPU; skipped", path.name());
        return;
    }
    let mut s = scene();
    let n = s.i.len();
    let start = s.history.clone();
    let mut out: [Vec<f64>; 9] = std::array::from_fn(|_| vec![0.0; n]);
    bencher
        .counter(divan::counter::ItemsCount::new(n))
        .bench_local(|| {
            // The same springs every call, so each call does the same work.
            for (h, h0) in s.history.iter_mut().zip(&start) {
                h.copy_from_slice(h0);
            }
            let ctx = PairContext {
                grains: GrainArrays {
                    position: [&s.position[0], &s.position[1], &s.position[2]],
                    velocity: [&s.velocity[0], &s.velocity[1], &s.velocity[2]],
                    angular_velocity: [
                        &s.angular_velocity[0],
                        &s.angular_velocity[1],
                        &s.angular_velocity[2],
                    ],
                    radius: &s.radius,
                    mass: &s.mass,
                },
                domain: &s.domain,
                dt: 1e-6,
            };
            let [hx, hy, hz] = &mut s.history;
            let [fx, fy, fz, tix, tiy, tiz, tjx, tjy, tjz] = &mut out;
            let mut block = PairBlock {
                i: &s.i,
                j: &s.j,
                history: [hx, hy, hz],
                result: PairResults {
                    force: [fx, fy, fz],
                    torque_i: [tix, tiy, tiz],
                    torque_j: [tjx, tjy, tjz],
                },
                normal_force: &mut [],
                overlap: &mut [],
            };
            divan::black_box(run_block_on(path, law, &ctx, &mut block))
        });
}
