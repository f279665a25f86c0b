//! Eq 14's discretisation against analytic solutions (issue: the wet bed "does not carry
//! the imposed gradient"). Each test drives the `darcy` module directly on a hand-built
//! [`World`] whose grains move as prescribed, so the exact answer is known:
//!
//! - steady Darcy flow through a static, heterogeneous bed between two held faces: the
//!   series-resistance solution (linear in each cell, flux continuous), and no porosity
//!   source at all when nothing moves;
//! - a bed compacted at a known strain rate under a wall that the grid follows: the
//!   source equals the rate of pore-volume loss, and the steady overpressure is the
//!   parabola p = ε̇ μ (H² − z²)/(2k) (plus the cell-centred scheme's known h² offset);
//! - the response to a pressure step on a face: p₀ erfc(d / 2√(D t));
//! - a discontinuous jump of the grid top between stages (the ice wall placed again) with
//!   static grains: no source, the pressure stays at its steady state.

use esker_core::fluid::{FaceCondition, FluidBoundary, InitialPressure, LinearPressure};
use esker_core::geometry::{Domain, Wall};
use esker_core::grains::{GrainFlags, GrainSet};
use esker_core::plugin::{FluidCoupling, World};
use esker_darcy::{Darcy, DarcyParams, FluidProperties, Forcing};
use glam::DVec3;

const NF: FaceCondition = FaceCondition::NoFlow;
const PAPER: FluidProperties = FluidProperties::PAPER;

fn world(hi: DVec3, grains: &[(DVec3, f64)], faces: [FaceCondition; 6], initial: InitialPressure) -> World {
    let mut g = GrainSet::new();
    for &(x, r) in grains {
        let k = g.push(x, r, 2600.0);
        g.flags[k].set(GrainFlags::FIXED);
    }
    World {
        grains: g,
        domain: Domain { lo: DVec3::ZERO, hi, periodic: [false; 3] },
        dt: 1e-4,
        fluid_boundary: Some(FluidBoundary { faces, pressure: LinearPressure::default(), initial }),
        ..Default::default()
    }
}

fn step(d: &mut Darcy, w: &mut World) {
    d.step(w).expect("fluid step");
    w.time += w.dt;
    w.step += 1;
}

/// Radius of a sphere that leaves porosity `phi` in a cube of side `h`.
fn radius_for(phi: f64, h: f64) -> f64 {
    ((1.0 - phi) * h * h * h * 3.0 / (4.0 * std::f64::consts::PI)).cbrt()
}

/// Steady 1-D flow between p_L (x = 0) and p_R (x = L) through cells of different
/// porosity (one grain at each cell centre, so each cell's porosity is exactly
/// 1 − V_grain/V_cell). Exact: the flux is q = (p_L − p_R)/(μ Σ h/k_i), the pressure is
/// linear inside each cell and continuous in flux; at cell i's centre
/// p_i = p_L − q μ (Σ_{j<i} h/k_j + h/(2 k_i)). The bed does not move, so Eq 14's
/// porosity source must be exactly zero (Consistent forcing on).
#[test]
fn static_heterogeneous_bed_gives_the_series_resistance_profile_exactly() {
    let h = 0.05;
    let phis = [0.40, 0.55, 0.35, 0.70, 0.45, 0.60, 0.38, 0.50];
    let n = phis.len();
    let grains: Vec<(DVec3, f64)> =
        phis.iter().enumerate().map(|(i, &phi)| (DVec3::new((i as f64 + 0.5) * h, 0.5 * h, 0.5 * h), radius_for(phi, h))).collect();
    let (pl, pr) = (3.0e3, -1.0e3);
    let faces = [FaceCondition::FixedPressure(pl), FaceCondition::FixedPressure(pr), NF, NF, NF, NF];
    let mut w = world(DVec3::new(n as f64 * h, h, h), &grains, faces, InitialPressure::Hydrostatic);
    w.dt = 1.0; // ~1e5 diffusion times per step: each implicit step is the steady state
    let mut d = Darcy::new(DarcyParams { cell_size: Some(h), follow_wall: None, tolerance: 1e-13, ..Default::default() });
    d.begin_stage(&mut w).unwrap();
    assert_eq!(d.grid().unwrap().n, [n, 1, 1]);
    for (c, &phi) in phis.iter().enumerate() {
        assert!((d.porosity()[c] - phi).abs() < 1e-12, "cell {c}: porosity {} vs {phi}", d.porosity()[c]);
    }
    for _ in 0..5 {
        step(&mut d, &mut w);
        assert_eq!(d.last_report().source_rate, 0.0, "a static bed has no porosity source");
    }
    let k: Vec<f64> = phis.iter().map(|&phi| PAPER.permeability(phi)).collect();
    let resistance: f64 = k.iter().map(|k| h / k).sum();
    let q_mu = (pl - pr) / resistance;
    let mut before = 0.0;
    let mut worst = 0.0f64;
    for i in 0..n {
        let exact = pl - q_mu * (before + 0.5 * h / k[i]);
        before += h / k[i];
        worst = worst.max((d.pressure()[i] - exact).abs() / (pl - pr));
    }
    eprintln!("series resistance: max |p − exact| / Δp = {worst:.2e}");
    assert!(worst < 1e-9, "max |p − exact|/Δp = {worst:e}");
    // The flux through the held faces is the exact one: q A in at x = 0, out at x = L.
    let r = d.last_report();
    assert!(r.boundary_inflow.abs() < 1e-9 * q_mu / PAPER.viscosity * h * h, "net inflow {}", r.boundary_inflow);
}

/// A column of cells, one grain at each cell centre, compacted affinely at the strain
/// rate ε̇ under a wall that the grid's top follows (the grains stay at the cell
/// centres, so the porosity stays uniform). Then ∇·v_s = −ε̇ everywhere: the porosity
/// source of each cell is V ε̇ (its pore volume lost per second) and, once the transient
/// has decayed (many diffusion times H²/D), the overpressure is the solution of
/// (k/μ) p'' = −ε̇ with p(H) = 0 and p'(0) = 0: p = ε̇ μ (H² − z²)/(2k). The cell-centred
/// scheme holds the top at half a cell from the last centre, which adds the constant
/// ε̇ μ h²/(8k) exactly (its discrete solution is that shifted parabola).
#[test]
fn a_bed_compacted_at_a_known_rate_gives_the_analytic_overpressure() {
    let (h, nz, phi0) = (0.05, 8usize, 0.5);
    let h0 = nz as f64 * h;
    let r = radius_for(phi0, h);
    let rate = 0.02; // ε̇, 1/s (the hard wet scene's wall compacts its bed at ~0.2/s)
    let base: Vec<(DVec3, f64)> = (0..nz).map(|k| (DVec3::new(0.5 * h, 0.5 * h, (k as f64 + 0.5) * h), r)).collect();
    let faces = [NF, NF, NF, NF, NF, FaceCondition::Pressure];
    let mut w = world(DVec3::new(h, h, 2.0 * h0), &base, faces, InitialPressure::Hydrostatic);
    let area = h * h;
    w.walls.add(Wall::fixed("ice", DVec3::new(0.0, 0.0, -1.0), DVec3::new(0.0, 0.0, h0), area));
    w.dt = 2e-5;
    let mut d = Darcy::new(DarcyParams { cell_size: Some(h), tolerance: 1e-13, ..Default::default() });
    d.begin_stage(&mut w).unwrap();
    assert_eq!(d.grid().unwrap().n, [1, 1, nz]);
    // Scale of the overpressure and the diffusion time.
    let k0 = PAPER.permeability(phi0);
    let tau = h0 * h0 / PAPER.diffusivity(phi0);
    let steps = (10.0 * tau / w.dt).ceil() as usize;
    let mut cumulative_source = 0.0;
    for _ in 0..steps {
        // Affine compaction: z(t) = z(0) (1 − ε̇ t), the wall with it.
        let s = 1.0 - rate * (w.time + w.dt);
        for (i, &(x0, _)) in base.iter().enumerate() {
            w.grains.position[i] = DVec3::new(x0.x, x0.y, x0.z * s);
            w.grains.velocity[i] = DVec3::new(0.0, 0.0, -rate * x0.z);
        }
        w.walls.walls[0].offset = -h0 * s;
        w.walls.walls[0].velocity = rate * h0; // along the inward normal (down)
        step(&mut d, &mut w);
        cumulative_source += d.last_report().source_rate * w.dt;
    }
    let s = 1.0 - rate * w.time;
    let height = h0 * s;
    let hz = height / nz as f64;
    // The source: the pore volume lost, A (H(0) − H(t)) (the grains are incompressible).
    let lost = area * (h0 - height);
    eprintln!("compaction: Σ Q dt = {cumulative_source:.6e} m³, pore volume lost {lost:.6e} m³ ({} steps)", steps);
    assert!((cumulative_source / lost - 1.0).abs() < 1e-3, "Σ Q dt = {cumulative_source:e} vs lost pore volume {lost:e}");
    // The overpressure at the current porosity (the strain rate is ε̇/s of the current state).
    let phi = d.porosity()[0];
    let k = PAPER.permeability(phi);
    let eps = rate / s;
    let scale = eps * PAPER.viscosity * height * height / (2.0 * k);
    let mut worst_discrete = 0.0f64;
    let mut worst_continuum = 0.0f64;
    for c in 0..nz {
        let z = (c as f64 + 0.5) * hz;
        let parabola = eps * PAPER.viscosity * (height * height - z * z) / (2.0 * k);
        let discrete = parabola + eps * PAPER.viscosity * hz * hz / (8.0 * k);
        worst_discrete = worst_discrete.max((d.pressure()[c] - discrete).abs() / scale);
        worst_continuum = worst_continuum.max((d.pressure()[c] - parabola).abs() / scale);
    }
    eprintln!(
        "compaction: p(bottom) = {:.1} Pa (scale {scale:.1} Pa, k/k0 = {:.4}); max error vs the discrete solution {worst_discrete:.2e}, vs the parabola {worst_continuum:.2e} (h²/(4H²) = {:.2e})",
        d.pressure()[0],
        k / k0,
        hz * hz / (4.0 * height * height)
    );
    assert!(worst_discrete < 1e-3, "max |p − discrete exact|/scale = {worst_discrete:e}");
    assert!(worst_continuum < 1.01 * hz * hz / (4.0 * height * height) + 1e-3, "max |p − parabola|/scale = {worst_continuum:e}");
}

/// erfc(x) for x ≥ 0 (Numerical Recipes' Chebyshev fit, relative error < 1.2e-7).
fn erfc(x: f64) -> f64 {
    let t = 1.0 / (1.0 + 0.5 * x.abs());
    let y = t
        * (-x * x - 1.26551223
            + t * (1.00002368
                + t * (0.37409196
                    + t * (0.09678418
                        + t * (-0.18628806
                            + t * (0.27886807 + t * (-1.13520398 + t * (1.48851587 + t * (-0.82215223 + t * 0.17087277)))))))))
            .exp();
    if x >= 0.0 {
        y
    } else {
        2.0 - y
    }
}

/// A long grain-free column (φ = the 0.9 cap) at p = 0 whose top is held at p₀ from
/// t = 0; the bottom is closed but several diffusion lengths away, so until then the
/// column is a half-space: p(d, t) = p₀ erfc(d / (2 √(D t))), d the depth below the top,
/// D = k/(β_f φ μ_f). Backward Euler (first order in Δt) with cells of h: with h = ℓ/40
/// and Δt = t/2000 at ℓ = √(D t), the largest error is below 0.2 % of p₀ (4e-4 measured).
#[test]
fn a_pressure_step_on_a_face_diffuses_as_erfc() {
    let (h, height) = (0.0025, 0.5);
    let p0 = 1.0e4;
    let faces = [NF, NF, NF, NF, NF, FaceCondition::FixedPressure(p0)];
    let mut w = world(DVec3::new(h, h, height), &[(DVec3::new(0.5 * h, 0.5 * h, 0.01), 1e-5)], faces, InitialPressure::Hydrostatic);
    let mut d = Darcy::new(DarcyParams { cell_size: Some(h), follow_wall: None, forcing: Forcing::Off, tolerance: 1e-13, ..Default::default() });
    d.begin_stage(&mut w).unwrap();
    let diff = PAPER.diffusivity(0.9);
    let ell = 0.1; // √(D t): the front has moved 0.1 m into the 0.5 m column
    let t_end = ell * ell / diff;
    let steps = 2000;
    w.dt = t_end / steps as f64;
    for _ in 0..steps {
        step(&mut d, &mut w);
    }
    let n = d.grid().unwrap().n[2];
    let mut worst = 0.0f64;
    for c in 0..n {
        let depth = height - (c as f64 + 0.5) * h;
        let exact = p0 * erfc(depth / (2.0 * (diff * w.time).sqrt()));
        worst = worst.max((d.pressure()[c] - exact).abs() / p0);
    }
    eprintln!("erfc: D = {diff:.1} m²/s, t = {:.3e} s, max |p − p0 erfc| / p0 = {worst:.2e}", w.time);
    assert!(worst < 2e-3, "max |p − p₀ erfc(d/2√(Dt))|/p₀ = {worst:e}");
    // The closed bottom (0.5 m = 5 ℓ down) has barely felt the step: its reflection adds
    // p₀ erfc(2H/2ℓ) = 1.5e-12 p₀ at the top, so the half-space solution holds.
    assert!(d.pressure()[0] < 1e-3 * p0, "bottom p = {}", d.pressure()[0]);
}

/// The ice wall placed again when a new stage begins (the grid's top jumps) while the
/// grains stay where they are: the porosity of the re-sized cells changes in one step,
/// but no grain moved, so Eq 14 has no source and the steady pressure must not move.
#[test]
fn a_jump_of_the_grid_top_between_stages_is_not_a_porosity_change() {
    let h = 0.04;
    let grains: Vec<(DVec3, f64)> = (0..5)
        .flat_map(|i| (0..5).map(move |k| (DVec3::new((i as f64 + 0.5) * h, 0.5 * h, (k as f64 + 0.5) * h * 0.9), radius_for(0.45, h) * (0.9 + 0.02 * (i + k) as f64))))
        .collect();
    let faces = [FaceCondition::Pressure, NF, NF, NF, NF, FaceCondition::Pressure];
    let mut w = world(DVec3::new(5.0 * h, h, 0.4), &grains, faces, InitialPressure::Prescribed);
    w.fluid_boundary.as_mut().unwrap().pressure = LinearPressure { value: 0.0, gradient: DVec3::new(-1e4, 0.0, 0.0), origin: DVec3::new(5.0 * h, 0.0, 0.0) };
    w.walls.add(Wall::fixed("ice", DVec3::new(0.0, 0.0, -1.0), DVec3::new(0.0, 0.0, 0.2), 5.0 * h * h));
    w.dt = 1e-4;
    let mut d = Darcy::new(DarcyParams { cell_size: Some(h), tolerance: 1e-13, ..Default::default() });
    d.begin_stage(&mut w).unwrap();
    for _ in 0..20 {
        step(&mut d, &mut w);
    }
    let before = d.pressure().to_vec();
    // A new stage: the wall is placed 1 cm lower (on the highest grain, say).
    w.walls.walls[0].offset = -0.19;
    d.begin_stage(&mut w).unwrap();
    step(&mut d, &mut w);
    assert_eq!(d.last_report().source_rate, 0.0, "static grains: no porosity source after the jump");
    let change = d.pressure().iter().zip(&before).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    eprintln!("top jump: max pressure change {change:.3e} Pa");
    // The held top face moved, so the steady field moves a little; a spurious source of
    // ΔH/Δt would add kPa.
    assert!(change < 50.0, "the pressure moved by {change} Pa after the top jumped");
}
