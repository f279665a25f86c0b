//! A law's own block loop gives the bits of its per-pair function: Hookean-Coulomb's
//! three-phase loop ([`PairLaw::pair_rows`]) against [`PairLaw::pair`] called pair by
//! pair, on every vector path this CPU has, with and without the sampled diagnostics,
//! in a box with a periodic axis (minimum image), with damping, zero springs, springs
//! along the normal and springs beyond the Coulomb cap.

use esker_core::geometry::Domain;
use esker_core::kernel::pairs::{run_block_on, VectorPath};
use esker_core::plugin::{GrainArrays, PairBlock, PairContext, PairInput, PairLaw, PairResults};
use esker_core::rng::Rng;
use esker_hookean_coulomb::{HookeanCoulomb, HookeanCoulombParams};
use glam::DVec3;

struct Case {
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

/// Grains in a 0.2 m box periodic along y; pairs of near neighbours (some across the
/// periodic face), 1,000 pairs so that chunks and a partial last chunk run.
fn case(seed: u64) -> Case {
    let mut rng = Rng::new(seed);
    let domain = Domain { lo: DVec3::ZERO, hi: DVec3::splat(0.2), periodic: [false, true, false] };
    let mut c = Case {
        position: Default::default(),
        velocity: Default::default(),
        angular_velocity: Default::default(),
        radius: vec![],
        mass: vec![],
        i: vec![],
        j: vec![],
        history: Default::default(),
        domain,
    };
    let pairs = 1000;
    for p in 0..pairs {
        let ri = rng.range(0.008, 0.012);
        let rj = rng.range(0.008, 0.012);
        let dir = DVec3::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), rng.range(-1.0, 1.0)).normalize_or(DVec3::X);
        let xi = DVec3::new(rng.range(0.03, 0.17), rng.range(0.0, 0.2), rng.range(0.03, 0.17));
        // From deep overlap to just apart; wrapped along y (so some pairs meet across it).
        let xj = domain.wrap(xi + dir * (ri + rj) * rng.range(0.9, 1.05));
        for (x, r) in [(xi, ri), (xj, rj)] {
            for a in 0..3 {
                c.position[a].push(x[a]);
                c.velocity[a].push(rng.range(-0.5, 0.5));
                c.angular_velocity[a].push(rng.range(-20.0, 20.0));
            }
            c.radius.push(r);
            c.mass.push(2600.0 * 4.0 / 3.0 * std::f64::consts::PI * r * r * r);
        }
        c.i.push(2 * p as u32);
        c.j.push(2 * p as u32 + 1);
        let h = match p % 4 {
            0 => DVec3::ZERO,
            1 => dir * 1e-5,
            2 => DVec3::new(rng.range(-1e-6, 1e-6), rng.range(-1e-6, 1e-6), rng.range(-1e-6, 1e-6)),
            _ => DVec3::new(rng.range(-1e-3, 1e-3), rng.range(-1e-3, 1e-3), rng.range(-1e-3, 1e-3)),
        };
        for a in 0..3 {
            c.history[a].push(h[a]);
        }
    }
    c
}

/// The outputs of one block call: springs, nine result components, diagnostics and the
/// returned overlap fraction, as bits.
fn outputs(c: &Case, law: &HookeanCoulomb, path: Option<VectorPath>, diag: bool) -> Vec<u64> {
    let n = c.i.len();
    let dt = 1.4e-6;
    let mut history = c.history.clone();
    let mut res: [Vec<f64>; 9] = std::array::from_fn(|_| vec![f64::NAN; n]);
    let (mut nf, mut ov) = if diag { (vec![f64::NAN; n], vec![f64::NAN; n]) } else { (vec![], vec![]) };
    let top = match path {
        Some(path) => {
            let ctx = PairContext {
                grains: GrainArrays {
                    position: [&c.position[0], &c.position[1], &c.position[2]],
                    velocity: [&c.velocity[0], &c.velocity[1], &c.velocity[2]],
                    angular_velocity: [&c.angular_velocity[0], &c.angular_velocity[1], &c.angular_velocity[2]],
                    radius: &c.radius,
                    mass: &c.mass,
                },
                domain: &c.domain,
                dt,
            };
            let [hx, hy, hz] = &mut history;
            let [fx, fy, fz, tix, tiy, tiz, tjx, tjy, tjz] = &mut res;
            let mut block = PairBlock {
                i: &c.i,
                j: &c.j,
                history: [hx, hy, hz],
                result: PairResults { force: [fx, fy, fz], torque_i: [tix, tiy, tiz], torque_j: [tjx, tjy, tjz] },
                normal_force: &mut nf,
                overlap: &mut ov,
            };
            run_block_on(path, law, &ctx, &mut block)
        }
        None => {
            // The reference: the per-pair function, one pair at a time.
            let mut top = 0.0f64;
            for k in 0..n {
                let (a, b) = (c.i[k] as usize, c.j[k] as usize);
                let at = |s: &[Vec<f64>; 3], g: usize| DVec3::new(s[0][g], s[1][g], s[2][g]);
                let d = c.domain.min_image(at(&c.position, b) - at(&c.position, a));
                let input = PairInput {
                    d,
                    ri: c.radius[a],
                    rj: c.radius[b],
                    vi: at(&c.velocity, a),
                    vj: at(&c.velocity, b),
                    wi: at(&c.angular_velocity, a),
                    wj: at(&c.angular_velocity, b),
                    mi: c.mass[a],
                    mj: c.mass[b],
                };
                let mut h = at(&history, k);
                let out = law.pair(dt, &input, &mut h);
                for a in 0..3 {
                    history[a][k] = h[a];
                    res[a][k] = out.force[a];
                    res[3 + a][k] = out.torque_i[a];
                    res[6 + a][k] = out.torque_j[a];
                }
                if diag {
                    nf[k] = out.normal_force;
                    ov[k] = out.overlap;
                }
                let rel = out.overlap * (1.0 / input.ri.min(input.rj));
                top = top.max(if rel > 0.0 { rel } else { 0.0 });
            }
            top
        }
    };
    let mut bits: Vec<u64> = history.iter().chain(&res).flatten().chain(&nf).chain(&ov).map(|v| v.to_bits()).collect();
    bits.push(top.to_bits());
    bits
}

#[test]
fn hookean_coulomb_block_loop_gives_the_per_pair_bits_on_every_path() {
    let laws = [
        HookeanCoulombParams::default(),
        HookeanCoulombParams { normal_damping: 1.0, tangential_damping: 0.5, friction: 0.3, ..Default::default() },
        HookeanCoulombParams { normal_stiffness: Some(2.0e6), friction: 0.8, tangential_damping: 2.0, ..Default::default() },
        // k_t ≠ k_n: LAMMPS's kt NULL (2/7 k_n) with a constant k_n, and a constant k_t
        // beside the E-derived k_n.
        HookeanCoulombParams { normal_stiffness: Some(2.0e6), tangential_stiffness: Some(2.0 / 7.0 * 2.0e6), ..Default::default() },
        HookeanCoulombParams { tangential_stiffness: Some(3.0e6), normal_damping: 0.5, ..Default::default() },
        // Mass-scaled damping (the grains' masses differ with their radii).
        HookeanCoulombParams { restitution: Some(0.5), friction: 0.4, ..Default::default() },
        // LAMMPS's mass-scaled gamma_n and gamma_t (1/s).
        HookeanCoulombParams { normal_damping_rate: Some(80.0), tangential_damping_rate: Some(40.0), ..Default::default() },
        HookeanCoulombParams { restitution: Some(0.7), tangential_damping_rate: Some(25.0), friction: 0.3, ..Default::default() },
    ];
    let mut compared = 0;
    for (l, params) in laws.into_iter().enumerate() {
        let law = HookeanCoulomb::new(params);
        let c = case(11 + l as u64);
        for diag in [false, true] {
            let reference = outputs(&c, &law, None, diag);
            for path in [VectorPath::Scalar, VectorPath::Avx2, VectorPath::Avx512] {
                if !path.supported() {
                    continue;
                }
                let got = outputs(&c, &law, Some(path), diag);
                let first = got.iter().zip(&reference).position(|(a, b)| a != b);
                assert!(first.is_none(), "law {l}, {} path, diagnostics {diag}: output {first:?} differs", path.name());
                compared += 1;
            }
        }
    }
    assert!(compared >= 6, "only {compared} comparisons ran");
}
