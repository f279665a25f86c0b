//! Walls with friction (hookean-coulomb `wall_friction`, `wall_friction_by_name`) against
//! the mechanics of a grain on an inclined plane, with gravity tilted by θ instead of the
//! wall:
//!
//! - a block (rotation off) sticks while tan θ < μ_w and slides with
//!   a = g (sin θ − μ_w cos θ) above it;
//! - a free sphere rolls without slipping at a = 5/7 g sin θ while tan θ < 7/2 μ_w, and
//!   slides at g (sin θ − μ_w cos θ) with α = 5 μ_w g cos θ / (2 r) above it;
//! - a frictionless wall (the default, or a wall left out of `wall_friction_by_name`)
//!   lets it slide at g sin θ;
//! - the springs go into restart files: a restored run gives the bits of a straight one.

use esker_boundaries::LateralWallsParams;
use esker_core::dem::DemScene;
use esker_core::grains::GrainSet;
use esker_core::model::Model;
use esker_core::scenario::IntegrationParameters;
use esker_hookean_coulomb::HookeanCoulombParams;
use esker_tests::*;
use glam::DVec3;

const R: f64 = 0.01;
const RHO: f64 = 2600.0;
const G: f64 = 9.81;

/// A grain resting on the `z-` wall (its equilibrium overlap), gravity tilted by `theta`
/// (rad) towards +x, the grain-wall contacts damped (e_w = 0.3) so that the normal
/// force is steady.
fn grain_on_incline(law: HookeanCoulombParams, theta: f64, rotation: bool) -> DemScene {
    let law = HookeanCoulombParams { wall_restitution: Some(0.3), ..law };
    let k_wall = std::f64::consts::PI * law.youngs_modulus * R / 2.0;
    let m = RHO * 4.0 / 3.0 * std::f64::consts::PI * R.powi(3);
    let overlap = m * G * theta.cos() / k_wall;
    let mut g = GrainSet::new();
    g.push(DVec3::new(0.1, 0.1, R - overlap), R, RHO);
    let walls = vec![boundary(&LateralWallsParams { faces: vec!["z-".into()] })];
    let params = IntegrationParameters { safety_factor: 0.05, rotation, ..Default::default() };
    let mut s = scene(g, open_box(DVec3::ZERO, DVec3::new(2.0, 0.2, 0.2)), law, walls, params);
    s.world.gravity = DVec3::new(G * theta.sin(), 0.0, -G * theta.cos());
    s
}

/// Steps for `t` seconds; returns (x velocity, spin about y) at the end.
fn run_for(s: &mut DemScene, t: f64) -> (f64, f64) {
    let steps = (t / s.world.dt).round() as u64;
    for _ in 0..steps {
        s.step().expect("stable");
    }
    (s.world.grains.velocity[0].x, s.world.grains.angular_velocity[0].y)
}

/// The x acceleration between t = 0.01 s and 0.05 s (after the spring has loaded).
fn acceleration(s: &mut DemScene) -> f64 {
    let (v1, _) = run_for(s, 0.01);
    let (v2, _) = run_for(s, 0.04);
    (v2 - v1) / 0.04
}

#[test]
fn a_block_sticks_below_the_wall_friction_and_slides_above_it() {
    let mu = 0.5;
    let law = HookeanCoulombParams { wall_friction: mu, ..Default::default() };
    // Below: tan θ = 0.3 < μ_w. It stays put (the spring takes up g sin θ m / k_t, 1e-9 m).
    let mut s = grain_on_incline(law.clone(), 0.3f64.atan(), false);
    let x0 = s.world.grains.position[0].x;
    let (v, _) = run_for(&mut s, 0.05);
    let dx = s.world.grains.position[0].x - x0;
    eprintln!("tan θ = 0.3, μ_w = {mu}: moved {dx:.3e} m, v = {v:.3e} m/s in 0.05 s");
    assert!(dx.abs() < 1e-7 && v.abs() < 1e-5, "the block slid below μ_w: moved {dx:e} m, v = {v:e} m/s");

    // Above: tan θ = 0.8 > μ_w. a = g (sin θ − μ_w cos θ).
    for tan in [0.8, 1.2] {
        let theta = f64::atan(tan);
        let mut s = grain_on_incline(law.clone(), theta, false);
        let a = acceleration(&mut s);
        let expected = G * (theta.sin() - mu * theta.cos());
        eprintln!("tan θ = {tan}, μ_w = {mu}: a = {a:.5} m/s², expected {expected:.5}");
        assert!((a - expected).abs() < 0.005 * expected, "tan θ = {tan}: a = {a} m/s², expected {expected}");
    }
}

#[test]
fn a_frictionless_wall_lets_the_block_slide_at_g_sin_theta() {
    let theta = 0.3f64.atan();
    let expected = G * theta.sin();
    // The default, and friction on another wall only.
    let by_name = HookeanCoulombParams { wall_friction_by_name: [("x-".to_string(), 0.9)].into(), ..Default::default() };
    let floor_only = HookeanCoulombParams { wall_friction_by_name: [("z-".to_string(), 0.5)].into(), ..Default::default() };
    for (what, law) in [("default", HookeanCoulombParams::default()), ("friction on x- only", by_name)] {
        let a = acceleration(&mut grain_on_incline(law, theta, false));
        eprintln!("{what}: a = {a:.5} m/s², g sin θ = {expected:.5}");
        assert!((a - expected).abs() < 1e-3 * expected, "{what}: a = {a}, expected {expected}");
    }
    // Naming the floor gives it friction: it sticks.
    let a = acceleration(&mut grain_on_incline(floor_only, theta, false));
    assert!(a.abs() < 1e-3, "friction on z- by name: a = {a}");
}

#[test]
fn a_sphere_rolls_without_slipping_below_seven_halves_mu_and_slides_above() {
    let theta = 0.5f64.atan();
    // μ_w = 0.5: tan θ = 0.5 < 3.5 μ_w, rolling, a = 5/7 g sin θ, ω = −v / r about y.
    let law = HookeanCoulombParams { wall_friction: 0.5, ..Default::default() };
    let mut s = grain_on_incline(law, theta, true);
    let a = acceleration(&mut s);
    let expected = 5.0 / 7.0 * G * theta.sin();
    let (v, w) = (s.world.grains.velocity[0].x, s.world.grains.angular_velocity[0].y);
    eprintln!("rolling: a = {a:.5} m/s² (5/7 g sin θ = {expected:.5}), v = {v:.5}, ω r = {:.5}", w * R);
    assert!((a - expected).abs() < 0.005 * expected, "rolling: a = {a}, expected {expected}");
    // Rolling on a floor below the centre towards +x: ω_y = +v / r (ω × (−r ẑ) = −v x̂).
    assert!((w * R - v).abs() < 0.005 * v, "rolling without slipping: ω r = {}, v = {v}", w * R);

    // μ_w = 0.05: tan θ = 0.5 > 3.5 μ_w, sliding.
    let mu = 0.05;
    let law = HookeanCoulombParams { wall_friction: mu, ..Default::default() };
    let mut s = grain_on_incline(law, theta, true);
    let (v1, w1) = run_for(&mut s, 0.01);
    let (v2, w2) = run_for(&mut s, 0.04);
    let (a, alpha) = ((v2 - v1) / 0.04, (w2 - w1) / 0.04);
    let (a_expected, alpha_expected) = (G * (theta.sin() - mu * theta.cos()), 5.0 * mu * G * theta.cos() / (2.0 * R));
    eprintln!("sliding: a = {a:.5} (expected {a_expected:.5}), α = {alpha:.4} rad/s² (expected {alpha_expected:.4})");
    assert!((a - a_expected).abs() < 0.005 * a_expected, "sliding: a = {a}, expected {a_expected}");
    assert!((alpha - alpha_expected).abs() < 0.005 * alpha_expected, "sliding: α = {alpha}, expected {alpha_expected}");
}

#[test]
fn restart_files_keep_the_wall_springs() {
    // A sticking block holds a loaded spring; a run restored from a checkpoint must go on
    // with it (without it, the spring would restart from zero and the bits differ).
    let law = HookeanCoulombParams { wall_friction: 0.5, ..Default::default() };
    let mut straight = grain_on_incline(law.clone(), 0.3f64.atan(), true);
    run_for(&mut straight, 0.002);
    let bytes = straight.checkpoint().expect("checkpoint");
    let mut restored = grain_on_incline(law.clone(), 0.3f64.atan(), true);
    restored.restore(&bytes).expect("restore");
    run_for(&mut straight, 0.002);
    run_for(&mut restored, 0.002);
    assert_eq!(straight.checkpoint().unwrap(), restored.checkpoint().unwrap(), "a restored run left the straight one");
    // And the section is not written where no wall has friction (the old bytes).
    let mut plain = grain_on_incline(HookeanCoulombParams::default(), 0.0, true);
    run_for(&mut plain, 0.001);
    let plain_bytes = plain.checkpoint().unwrap();
    assert!(!contains(&plain_bytes, b"wall-springs") && contains(&bytes, b"wall-springs"));
}

fn contains(hay: &[u8], needle: &[u8]) -> bool {
    hay.windows(needle.len()).any(|w| w == needle)
}
