//! Unit physics of the Hookean-Coulomb contact (DESIGN §6): elastic collision, restitution
//! with damping, the Coulomb limit with tangential history across rebuilds, Newton's
//! third law.

use esker_core::grains::{GrainFlags, GrainSet};
use esker_core::plugin::{BoundaryCondition, World};
use esker_core::rng::Rng;
use esker_core::scenario::{GrainSource, IntegrationParameters, RandomSpec};
use esker_hookean_coulomb::HookeanCoulombParams;
use esker_tests::*;
use glam::DVec3;

const R: f64 = 0.01;
const RHO: f64 = 2600.0;
const E: f64 = 7e8;
/// ε for the elastic-collision test. The Taylor scheme's energy error per collision is
/// close to first order in ε (measured: 4.7e-6 at ε = 0.004, 2.5e-6 at 0.002, 1.4e-6 at
/// 0.001): the backward-difference jerk lags the force switching on and off. ε = 5e-4
/// (about 4,400 steps per contact) brings it below the 1e-6 the check asks for.
const EPS_COLLISION: f64 = 0.0005;

fn k_pair() -> f64 {
    std::f64::consts::PI * E * (2.0 * R) / 4.0
}

fn mass() -> f64 {
    RHO * 4.0 / 3.0 * std::f64::consts::PI * R.powi(3)
}

/// Two equal spheres approach head-on; returns (scene, steps in contact, dt).
fn collide(law: HookeanCoulombParams, eps: f64, v0: f64) -> (esker_core::dem::DemScene, u64, f64) {
    let mut g = GrainSet::new();
    g.push(DVec3::new(0.1, 0.1, 0.1), R, RHO);
    g.push(DVec3::new(0.1 + 2.0 * R + 1e-4, 0.1, 0.1), R, RHO);
    g.velocity[0] = DVec3::new(v0, 0.0, 0.0);
    g.velocity[1] = DVec3::new(-v0, 0.0, 0.0);
    let params = IntegrationParameters { safety_factor: eps, ..Default::default() };
    let mut s = scene(g, open_box(DVec3::ZERO, DVec3::splat(0.3)), law, vec![], params);
    let dt = s.world.dt;
    let mut in_contact = 0u64;
    let mut touched = false;
    for _ in 0..200_000 {
        s.step().expect("stable");
        let g = &s.world.grains;
        let overlap = 2.0 * R - (g.position[1] - g.position[0]).length();
        if overlap > 0.0 {
            in_contact += 1;
            touched = true;
        } else if touched {
            break;
        }
    }
    assert!(touched, "the spheres never met");
    (s, in_contact, dt)
}

#[test]
fn elastic_collision_conserves_momentum_energy_and_has_hertz_free_duration() {
    let v0 = 0.1;
    let (s, steps, dt) = collide(HookeanCoulombParams::default(), EPS_COLLISION, v0);
    let g = &s.world.grains;
    let m = mass();
    let p: DVec3 = g.velocity.iter().zip(&g.mass).map(|(v, m)| *v * *m).sum();
    let ke: f64 = g.velocity.iter().zip(&g.mass).map(|(v, m)| 0.5 * m * v.length_squared()).sum();
    let ke0 = 2.0 * 0.5 * m * v0 * v0;
    let p_scale = 2.0 * m * v0;
    assert!(p.length() / p_scale < 1e-6, "momentum not conserved: |p| = {:e}", p.length());
    assert!(((ke - ke0) / ke0).abs() < 1e-6, "kinetic energy changed by {:e} (relative)", (ke - ke0) / ke0);
    let m_eff = m / 2.0;
    let expected = std::f64::consts::PI * (m_eff / k_pair()).sqrt();
    let measured = steps as f64 * dt;
    let rel = (measured - expected).abs() / expected;
    assert!(rel < 0.02, "contact duration {measured:e} s vs π sqrt(m_eff/k) = {expected:e} s ({:.2} %)", 100.0 * rel);
    // The velocities reversed.
    assert!(g.velocity[super_index(g, 0)].x < -0.99 * v0);
}

fn super_index(g: &GrainSet, id: u32) -> usize {
    index_of(g, id)
}

#[test]
fn damped_collision_restitution_matches_exp_minus_beta_pi_over_omega() {
    let v0 = 0.1;
    let m_eff = mass() / 2.0;
    let omega0 = (k_pair() / m_eff).sqrt();
    for zeta in [0.02, 0.05] {
        // γ_n = 2 ζ sqrt(k m_eff): β = γ/(2 m_eff) = ζ ω0.
        let gamma = 2.0 * zeta * (k_pair() * m_eff).sqrt();
        let law = HookeanCoulombParams { normal_damping: gamma, ..Default::default() };
        let (s, _, _) = collide(law, 0.002, v0);
        let g = &s.world.grains;
        let e_measured = (g.velocity[1].x - g.velocity[0].x).abs() / (2.0 * v0);
        let beta = gamma / (2.0 * m_eff);
        let omega = (omega0 * omega0 - beta * beta).sqrt();
        let e_expected = (-beta * std::f64::consts::PI / omega).exp();
        let rel = (e_measured - e_expected).abs() / e_expected;
        assert!(rel < 0.02, "ζ = {zeta}: restitution {e_measured} vs exp(-βπ/ω) = {e_expected} ({:.2} %)", 100.0 * rel);
        assert!(e_measured < 0.999, "damping had no effect");
    }
}

/// `restitution: Some(e)` gives a head-on collision of two unequal grains (m_eff from
/// both masses) the requested coefficient of restitution within 2 %, from e = 0.3 to
/// 0.95, and `wall_restitution: Some(e_w)` a grain striking a wall its own e_w: the
/// mass-scaled dashpot with the damping ratio of the repulsive-only contact.
#[test]
fn restitution_gives_the_requested_bounce_for_pairs_and_walls() {
    use esker_boundaries::LateralWallsParams;
    let v0 = 0.1;
    for (e, e_wall) in [(0.3, 0.8), (0.5, 0.5), (0.7, 0.95), (0.9, 0.3), (0.95, 0.6)] {
        let law = HookeanCoulombParams { restitution: Some(e), wall_restitution: Some(e_wall), ..Default::default() };
        // Two grains of radii R and R/2 (masses 8:1) head-on, no gravity, no walls.
        let mut g = GrainSet::new();
        g.push(DVec3::new(0.1, 0.1, 0.1), R, RHO);
        g.push(DVec3::new(0.1 + 1.5 * R + 1e-4, 0.1, 0.1), 0.5 * R, RHO);
        g.velocity[0] = DVec3::new(v0, 0.0, 0.0);
        g.velocity[1] = DVec3::new(-v0, 0.0, 0.0);
        let params = IntegrationParameters { safety_factor: 0.002, ..Default::default() };
        let mut s = scene(g, open_box(DVec3::ZERO, DVec3::splat(0.3)), law.clone(), vec![], params.clone());
        let mut touched = false;
        for _ in 0..400_000 {
            s.step().expect("stable");
            let g = &s.world.grains;
            let (a, b) = (index_of(g, 0), index_of(g, 1));
            let gap = (g.position[b] - g.position[a]).length() - 1.5 * R;
            if gap < 0.0 {
                touched = true;
            } else if touched && gap > 1e-5 {
                break;
            }
        }
        assert!(touched, "e = {e}: the grains never met");
        let g = &s.world.grains;
        let (a, b) = (index_of(g, 0), index_of(g, 1));
        let e_measured = (g.velocity[b].x - g.velocity[a].x) / (2.0 * v0);
        let rel = (e_measured - e).abs() / e;
        eprintln!("grain pair: e = {e}, measured {e_measured:.4}");
        assert!(rel < 0.02, "grain pair, e = {e}: measured {e_measured:.4} ({:.2} %)", 100.0 * rel);

        // One grain flying at the x- wall.
        let mut g = GrainSet::new();
        g.push(DVec3::new(R + 1e-4, 0.1, 0.1), R, RHO);
        g.velocity[0] = DVec3::new(-v0, 0.0, 0.0);
        let walls = vec![boundary(&LateralWallsParams { faces: vec!["x-".into()] })];
        let mut s = scene(g, open_box(DVec3::ZERO, DVec3::splat(0.3)), law, walls, params);
        let mut touched = false;
        for _ in 0..400_000 {
            s.step().expect("stable");
            let x = s.world.grains.position[0].x;
            if x < R {
                touched = true;
            } else if touched && x > R + 1e-5 {
                break;
            }
        }
        assert!(touched, "e_w = {e_wall}: the grain never reached the wall");
        let e_measured = s.world.grains.velocity[0].x / v0;
        let rel = (e_measured - e_wall).abs() / e_wall;
        eprintln!("grain-wall: e_w = {e_wall}, measured {e_measured:.4}");
        assert!(rel < 0.02, "grain-wall, e_w = {e_wall}: measured {e_measured:.4} ({:.2} %)", 100.0 * rel);
    }
}

/// The damping ratio for a coefficient of restitution inverts e(ζ) of the
/// repulsive-only linear contact, and refuses what no under-damped contact gives.
#[test]
fn damping_ratio_inverts_the_restitution_of_the_repulsive_only_contact() {
    use esker_core::plugin::PluginConfig;
    use esker_hookean_coulomb::{damping_ratio_for_restitution, restitution_for_damping_ratio};
    for e in [0.14, 0.2, 0.5, 0.9, 0.999] {
        let z = damping_ratio_for_restitution(e);
        assert!(z > 0.0 && z < 1.0, "e = {e}: ζ = {z}");
        assert!((restitution_for_damping_ratio(z) - e).abs() < 1e-12, "e = {e}: e(ζ(e)) = {}", restitution_for_damping_ratio(z));
    }
    assert_eq!(damping_ratio_for_restitution(1.0), 0.0);
    // Small ζ: the textbook limit e ≈ exp(−πζ).
    assert!((restitution_for_damping_ratio(1e-4) - (-std::f64::consts::PI * 1e-4f64).exp()).abs() < 1e-7);
    for (bad, field) in [(0.1, "restitution"), (1.2, "restitution"), (f64::NAN, "wall_restitution")] {
        let params = if field == "restitution" {
            HookeanCoulombParams { restitution: Some(bad), ..Default::default() }
        } else {
            HookeanCoulombParams { wall_restitution: Some(bad), ..Default::default() }
        };
        let errs = params.validate();
        assert!(errs.iter().any(|x| x.field == field && x.message.contains("[0.14, 1]")), "{bad}: {errs:?}");
    }
    let both = HookeanCoulombParams { restitution: Some(0.5), normal_damping: 1.0, ..Default::default() }.validate();
    assert!(both.iter().any(|x| x.field == "normal_damping" && x.message.contains("give one")), "{both:?}");
}

/// Presses grain `id 1` onto fixed grain `id 0` with a normal force and pushes it sideways.
struct Press {
    normal: f64,
    push: f64,
}

impl BoundaryCondition for Press {
    fn name(&self) -> &str {
        "press"
    }
    fn apply_forces(&mut self, world: &mut World) {
        let k = index_of(&world.grains, 1);
        world.grains.force[k] += DVec3::new(self.push, 0.0, -self.normal);
    }
}

fn pressed_pair(push_fraction: f64) -> (esker_core::dem::DemScene, f64, f64) {
    let mu = 0.5;
    let f_n = 1.0; // N
    let k = k_pair();
    let mut g = GrainSet::new();
    let a = g.push(DVec3::new(0.1, 0.1, 0.1), R, RHO);
    g.flags[a] = GrainFlags(GrainFlags::FIXED);
    let delta = f_n / k;
    let b = g.push(DVec3::new(0.1, 0.1, 0.1 + 2.0 * R - delta), R, RHO);
    g.flags[b] = GrainFlags(GrainFlags::NO_ROTATION);
    let law = HookeanCoulombParams { friction: mu, ..Default::default() };
    let press: Box<dyn BoundaryCondition> = Box::new(Press { normal: f_n, push: push_fraction * mu * f_n });
    let params = IntegrationParameters { safety_factor: 0.02, ..Default::default() };
    let s = scene(g, open_box(DVec3::ZERO, DVec3::splat(0.3)), law, vec![press], params);
    (s, mu, f_n)
}

#[test]
fn coulomb_contact_sticks_below_the_limit_within_the_elastic_length() {
    // Starting from rest, the undamped spring overshoots to twice the static stretch:
    // 0.4 μ f_n of push loads it to at most 0.8 μ f_n.
    let (mut s, mu, f_n) = pressed_pair(0.4);
    let k_t = k_pair();
    let x0 = s.world.grains.position[index_of(&s.world.grains, 1)].x;
    let mut max_travel: f64 = 0.0;
    for _ in 0..20_000 {
        s.step().expect("stable");
        let x = s.world.grains.position[index_of(&s.world.grains, 1)].x;
        max_travel = max_travel.max((x - x0).abs());
    }
    let elastic = mu * f_n / k_t;
    assert!(max_travel > 0.1 * elastic, "the push did not load the spring ({max_travel:e} m)");
    assert!(max_travel <= elastic, "the grain slid: travel {max_travel:e} m > μ f_n / k_t = {elastic:e} m");
}

#[test]
fn coulomb_contact_slides_above_the_limit_with_friction_mu_fn() {
    let push = 1.5;
    let (mut s, mu, f_n) = pressed_pair(push);
    let push_force = DVec3::new(push * mu * f_n, 0.0, -f_n);
    let mut slid = false;
    for step in 0..3000 {
        // The contact normal of this step's force is the one before the position update.
        let n = {
            let g = &s.world.grains;
            (g.position[index_of(g, 1)] - g.position[index_of(g, 0)]).normalize()
        };
        s.step().expect("stable");
        let g = &s.world.grains;
        let b = index_of(g, 1);
        let contact = g.force[b] - push_force;
        let f_normal = contact.dot(n);
        let f_t = (contact - n * f_normal).length();
        if step > 200 {
            let rel = (f_t - mu * f_normal).abs() / (mu * f_normal);
            assert!(rel < 1e-6, "step {step}: |f_t| = {f_t:e} N, μ f_n = {:e} N", mu * f_normal);
            slid = true;
        }
    }
    let g = &s.world.grains;
    let travel = g.position[index_of(g, 1)].x - 0.1;
    assert!(slid && travel > mu * f_n / k_pair(), "the grain did not slide: travel {travel:e} m");
}

#[test]
fn tangential_history_survives_neighbor_list_rebuilds() {
    // Same stick-phase run twice; the second forces rebuilds (with cell reordering)
    // mid-contact. The trajectories must be bit-identical.
    let run = |rebuild_every: Option<u64>| {
        let (mut s, _, _) = pressed_pair(0.6);
        let mut xs = Vec::new();
        for step in 0..4000u64 {
            if let Some(n) = rebuild_every {
                if step > 0 && step % n == 0 {
                    s.rebuild_neighbors();
                }
            }
            s.step().expect("stable");
            xs.push(s.world.grains.position[index_of(&s.world.grains, 1)]);
        }
        (xs, s.neighbor_builds())
    };
    let (a, builds_a) = run(None);
    let (b, builds_b) = run(Some(97));
    assert!(builds_b > builds_a + 10, "rebuilds were not forced");
    assert_eq!(a, b, "a rebuild changed the trajectory: tangential history was lost");
    // And the spring was loaded (the check is not vacuous).
    assert!((a.last().unwrap().x - 0.1).abs() > 0.0);
}

#[test]
fn newtons_third_law_holds_on_random_packings() {
    for seed in 0..8u64 {
        let mut rng = Rng::new(seed);
        let spec = RandomSpec {
            count: 300,
            lo: DVec3::ZERO,
            hi: DVec3::splat(0.2),
            radius: (0.008, 0.012),
            density: RHO,
            allowed_overlap: 0.3,
        };
        let mut g = esker_core::packing::generate(&GrainSource::Random(spec), seed).expect("packing");
        for k in 0..g.len() {
            g.velocity[k] = DVec3::new(rng.range(-0.1, 0.1), rng.range(-0.1, 0.1), rng.range(-0.1, 0.1));
            g.angular_velocity[k] = DVec3::new(rng.range(-5.0, 5.0), rng.range(-5.0, 5.0), rng.range(-5.0, 5.0));
        }
        let params = IntegrationParameters { max_overlap: 1.0, ..Default::default() };
        let mut s = scene(g, open_box(DVec3::ZERO, DVec3::splat(0.2)), HookeanCoulombParams::default(), vec![], params);
        for _ in 0..3 {
            s.step().expect("one step");
        }
        let g = &s.world.grains;
        let total: DVec3 = g.force.iter().copied().sum();
        let scale: f64 = g.force.iter().map(|f| f.length()).sum();
        assert!(scale > 0.0, "seed {seed}: no contacts");
        assert!(total.length() <= 1e-12 * scale, "seed {seed}: Σ F = {total:?} (Σ|F| = {scale:e})");
    }
}
