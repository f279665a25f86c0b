//! The wet channel's boundary conditions (DESIGN §4, paper Fig 4, the authors' script):
//! pressure held at x = 0 and along the whole top (the ice-bed interface and the channel
//! roof) at the prescribed linear profile p = dp/dx (x − L), no flow through +x (the
//! channel's symmetry plane), the bottom and the y faces. These tests check that the
//! steady state keeps the imposed gradient instead of relaxing it: a held top at any
//! other value (0, or a constant) or a closed top would let the bed's x gradient
//! collapse, and the tests would fail.

use esker_core::fluid::{FaceCondition, FluidBoundary, InitialPressure, LinearPressure};
use esker_core::geometry::Domain;
use esker_core::grains::{GrainFlags, GrainSet};
use esker_core::plugin::{FluidCoupling, World};
use esker_darcy::{Darcy, DarcyParams, Forcing};
use glam::DVec3;

const P: FaceCondition = FaceCondition::Pressure;
const NF: FaceCondition = FaceCondition::NoFlow;
/// x_lo, x_hi, y_lo, y_hi, z_lo, z_hi of the wet runs.
const CHANNEL_FACES: [FaceCondition; 6] = [P, NF, NF, NF, NF, P];

/// The quick channel's proportions: L_x = 0.9 m, sediment 0.25 m thick.
const LX: f64 = 0.9;
const LZ: f64 = 0.25;
/// dp/dx = −10 kPa/m, the sweep's largest value.
const DPDX: f64 = -10e3;

fn field() -> LinearPressure {
    LinearPressure { value: 0.0, gradient: DVec3::new(DPDX, 0.0, 0.0), origin: DVec3::new(LX, 0.0, LZ) }
}

/// A world of fixed grains in an open box, with the channel boundary conditions.
fn world(grains: &[(DVec3, f64)], faces: [FaceCondition; 6]) -> World {
    let mut g = GrainSet::new();
    for &(x, r) in grains {
        let k = g.push(x, r, 2600.0);
        g.flags[k].set(GrainFlags::FIXED);
    }
    let domain = Domain { lo: DVec3::ZERO, hi: DVec3::new(LX, 0.1, LZ), periodic: [false; 3] };
    let mut w = World { grains: g, domain, dt: 1e-6, ..Default::default() };
    w.fluid_boundary = Some(FluidBoundary { faces, pressure: field(), initial: InitialPressure::Prescribed });
    w
}

/// Runs the fluid to its steady state: `steps` fluid steps of `dt` each.
fn steady(w: &mut World, cell: f64, dt: f64, steps: usize) -> Darcy {
    w.dt = dt;
    let mut d = Darcy::new(DarcyParams {
        cell_size: Some(cell),
        follow_wall: None,
        tolerance: 1e-10,
        forcing: Forcing::Off,
        ..Default::default()
    });
    d.begin_stage(w).expect("fluid stage begins");
    for _ in 0..steps {
        d.step(w).expect("fluid step");
        w.time += w.dt;
        w.step += 1;
    }
    d
}

/// Exact steady pressure of a uniform block with these conditions: p = g (x − L) + q with
/// ∇²q = 0, q = 0 at x = 0 and at the top, ∂q/∂z = 0 at the bottom and ∂q/∂x = −g at
/// x = L (no flow): q = Σ a_n sinh(λ_n x) cos(λ_n z), λ_n = (n + ½) π/H,
/// a_n = −2 g (−1)ⁿ/(H λ_n² cosh(λ_n L)).
fn exact(x: f64, z: f64) -> f64 {
    let mut q = 0.0;
    for n in 0..4000 {
        let lam = (n as f64 + 0.5) * std::f64::consts::PI / LZ;
        let sign = if n % 2 == 0 { 1.0 } else { -1.0 };
        // sinh(λx)/cosh(λL) without overflow
        let ratio = (lam * (x - LX)).exp() * (1.0 - (-2.0 * lam * x).exp()) / (1.0 + (-2.0 * lam * LX).exp());
        q += -2.0 * DPDX * sign / (LZ * lam * lam) * ratio * (lam * z).cos();
    }
    DPDX * (x - LX) + q
}

#[test]
fn uniform_block_matches_the_exact_steady_field_and_keeps_the_gradient() {
    // One tiny grain: every cell sits at the porosity cap.
    let mut w = world(&[(DVec3::new(0.01, 0.01, 0.01), 0.001)], CHANNEL_FACES);
    let cell = 0.0125;
    let d = steady(&mut w, cell, 1e-3, 100);
    let grid = d.grid().unwrap().clone();
    assert_eq!(grid.n, [72, 8, 20]);
    let drop = (DPDX * LX).abs();
    let mut err: f64 = 0.0;
    let (mut gsum, mut gexact, mut count) = (0.0, 0.0, 0);
    for (c, p) in d.pressure().iter().enumerate() {
        let x = grid.centre(grid.coords(c));
        err = err.max((p - exact(x.x, x.z)).abs() / drop);
        // The bed more than three sediment thicknesses from the symmetry plane, where
        // the exact field's x gradient is within 1 % of the imposed one (e^(−3π/2)).
        if x.x < LX - 3.0 * LZ {
            gsum += d.gradient()[c].x;
            gexact += (exact(x.x + 1e-5, x.z) - exact(x.x - 1e-5, x.z)) / 2e-5;
            count += 1;
        }
    }
    // Second-order scheme; the corner (x = L, top), where no flow meets the held
    // profile, limits the error near it.
    assert!(err < 2e-3, "steady field vs the series solution: max error {err:e} of the pressure drop");
    let mean = gsum / count as f64;
    let mean_exact = gexact / count as f64;
    eprintln!("uniform block: max error {err:.3e} of the drop; bed ∂p/∂x {mean:.1} Pa/m (exact {mean_exact:.1})");
    assert!((mean / mean_exact - 1.0).abs() < 2e-3, "bed x gradient {mean} Pa/m vs the exact {mean_exact} Pa/m");
    assert!((mean / DPDX - 1.0).abs() < 1e-2, "bed x gradient {mean} Pa/m vs imposed {DPDX} Pa/m");
    // At the symmetry plane the water turns up towards the top: there ∂p/∂x → 0.
    let k = grid.index(grid.n[0] - 1, 0, 0);
    assert!(d.gradient()[k].x.abs() < 0.2 * DPDX.abs(), "no flow at +x: ∂p/∂x = {}", d.gradient()[k].x);
}

/// A jittered lattice of fixed grains over the box except the channel cavity
/// (x > 0.65 m and z > 0.17 m, the quick channel's shape after the dry run).
fn bed_with_channel() -> Vec<(DVec3, f64)> {
    let spacing = 0.02;
    let mut s: u64 = 11;
    let mut rnd = move || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((s >> 11) as f64) / ((1u64 << 53) as f64)
    };
    let mut out = Vec::new();
    let n = (DVec3::new(LX, 0.1, LZ) / spacing).floor();
    for k in 0..n.z as usize {
        for j in 0..n.y as usize {
            for i in 0..n.x as usize {
                let c = (DVec3::new(i as f64, j as f64, k as f64) + 0.5) * spacing;
                let r = spacing * (0.46 + 0.04 * rnd());
                let jit = DVec3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5) * (spacing - 2.0 * r);
                let x = c + jit;
                if x.x > 0.65 && x.z > 0.17 {
                    continue;
                }
                out.push((x, r));
            }
        }
    }
    out
}

fn mean_bed_gradient(d: &Darcy) -> f64 {
    let grid = d.grid().unwrap();
    let (mut sum, mut n) = (0.0, 0);
    for c in 0..grid.len() {
        let x = grid.centre(grid.coords(c));
        if x.x < 0.65 - LZ {
            sum += d.gradient()[c].x;
            n += 1;
        }
    }
    sum / n as f64
}

#[test]
fn frozen_porous_bed_with_a_channel_keeps_the_imposed_gradient() {
    let grains = bed_with_channel();
    // Fluid steps of 0.02 s: the bed's diffusion time over the box L²/D ≈ 0.1 s.
    let mut w = world(&grains, CHANNEL_FACES);
    let d = steady(&mut w, 0.05, 0.02, 100);
    let phi = d.porosity();
    let grid = d.grid().unwrap().clone();
    let top_right = grid.index(grid.n[0] - 1, 0, grid.n[2] - 1);
    let bed = grid.index(grid.n[0] / 2, 1, 1);
    assert!(phi[top_right] >= 0.85 && phi[bed] < 0.6, "the cavity is porous, the bed is not: {} {}", phi[top_right], phi[bed]);
    let g = mean_bed_gradient(&d);
    eprintln!("porous bed, channel BCs: bed ∂p/∂x {g:.1} Pa/m, cavity φ {:.3}, bed φ {:.3}", phi[top_right], phi[bed]);
    assert!((g / DPDX - 1.0).abs() < 0.05, "bed x gradient {g} Pa/m vs imposed {DPDX} Pa/m");
    // The held values themselves: the pressure stays between those of the held faces.
    let (lo, hi) = (0.0, (DPDX * LX).abs());
    assert!(d.pressure().iter().all(|&p| p >= lo - 1e-6 && p <= hi + 1e-6));

    // The same bed with the top held at a constant (the channel's pressure, 0) or closed
    // is a different problem whose bed gradient is not the imposed one: the check above
    // tells them apart.
    for top in [FaceCondition::FixedPressure(0.0), NF] {
        let mut w = world(&grains, [P, NF, NF, NF, NF, top]);
        let d = steady(&mut w, 0.05, 0.02, 100);
        let g = mean_bed_gradient(&d);
        eprintln!("porous bed, top {top:?}: bed ∂p/∂x {g:.1} Pa/m");
        assert!((g / DPDX - 1.0).abs() > 0.2, "top {top:?}: bed x gradient {g} Pa/m");
    }
}
