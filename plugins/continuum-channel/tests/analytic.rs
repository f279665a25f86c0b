//! Eqs 5-6 against their analytic solutions, with S fixed, and the order of convergence.

use esker_continuum_channel::params::{Closure, ContinuumChannelParams, IceGeometry, MeltInput, PressureGradient};
use esker_continuum_channel::ChannelSolver;

const L: f64 = 1000.0;

/// Uniform S, uniform ṁ, constant ψ (linear ice), S never limited (viscous closure with a
/// large guard and no time stepping).
fn case(nodes: usize, q0: f64, melt: f64, area: f64, sign: PressureGradient) -> ChannelSolver {
    let p = ContinuumChannelParams {
        nodes,
        length: L,
        ice: IceGeometry::Linear { head_thickness: 200.0, terminus_thickness: 20.0 },
        melt: MeltInput { head: melt, terminus: melt },
        head_discharge: q0,
        initial_area: area,
        pressure_gradient: sign,
        closure: Closure::Viscous { viscosity: 1e10, exponent: 1.0, reference_stress: 1e4, max_area: 1e6 },
        evolve_area: false,
        ..Default::default()
    };
    assert!(p.check().is_empty(), "{:?}", p.check());
    let closure = p.closure_law(std::path::Path::new(".")).unwrap();
    ChannelSolver::new(&p, closure)
}

/// Analytic P_c(s) for the derived sign: ∂P_c/∂s = F Q²/S^(8/3) − ψ, Q = q0 + ṁ s, P_c(L) = 0:
/// P_c(s) = ψ (L − s) − F/(3 ṁ S^(8/3)) [(q0 + ṁ L)³ − (q0 + ṁ s)³].
fn exact_pressure(solver: &ChannelSolver, s: f64, q0: f64, melt: f64, area: f64) -> f64 {
    let psi = solver.topographic_gradient()[0];
    let f = solver.friction();
    let k = f / area.powf(8.0 / 3.0);
    let cube = |x: f64| x * x * x;
    psi * (L - s) - k / (3.0 * melt) * (cube(q0 + melt * L) - cube(q0 + melt * s))
}

fn max_pressure_error(nodes: usize, q0: f64, melt: f64, area: f64) -> (f64, f64) {
    let solver = case(nodes, q0, melt, area, PressureGradient::Derived);
    let mut err: f64 = 0.0;
    let mut scale: f64 = 0.0;
    for (i, &s) in solver.coordinates().iter().enumerate() {
        let exact = exact_pressure(&solver, s, q0, melt, area);
        err = err.max((solver.effective_pressure()[i] - exact).abs());
        scale = scale.max(exact.abs());
    }
    (err, scale)
}

#[test]
fn topographic_gradient_is_eq_4() {
    let s = case(11, 0.0, 1e-4, 1.0, PressureGradient::Derived);
    // ψ = −ρ_i g ∂H/∂s with ∂H/∂s = −180/1000.
    let expect = 917.0 * 9.81 * 0.18;
    for &psi in s.topographic_gradient() {
        assert!((psi - expect).abs() < 1e-9 * expect, "{psi} vs {expect}");
    }
}

#[test]
fn discharge_matches_eq_6_exactly() {
    for &(q0, melt) in &[(0.0, 1e-4), (0.3, 2e-3), (0.0, 0.0), (1.0, -5e-4)] {
        let s = case(101, q0, melt, 1.0, PressureGradient::Derived);
        for (i, &x) in s.coordinates().iter().enumerate() {
            let exact = q0 + melt * x;
            assert!((s.discharge()[i] - exact).abs() <= 1e-12 * (1.0 + exact.abs()), "Q({x}) = {} vs {exact}", s.discharge()[i]);
        }
    }
    // Linearly varying ṁ (the Fig 12 forcing): Q = ṁ_h s + (ṁ_t − ṁ_h) s²/(2L), exact too.
    let p = ContinuumChannelParams { nodes: 57, melt: MeltInput { head: 1e-6, terminus: 3e-5 }, ..Default::default() };
    let s = ChannelSolver::new(&p, p.closure_law(std::path::Path::new(".")).unwrap());
    for (i, &x) in s.coordinates().iter().enumerate() {
        let exact = 1e-6 * x + (3e-5 - 1e-6) * x * x / (2.0 * 1000.0);
        assert!((s.discharge()[i] - exact).abs() <= 1e-14 + 1e-12 * exact, "Q({x})");
    }
}

#[test]
fn effective_pressure_matches_eq_5_at_second_order() {
    // Friction matters (F Q²/S^(8/3) is of the order of ψ near the terminus) and Q → 0 at the head.
    for &(q0, melt, area) in &[(0.0, 2e-3, 1.0), (0.5, 1e-3, 0.8)] {
        let mut errors = Vec::new();
        for &n in &[11usize, 21, 41, 81, 161, 321] {
            let (e, scale) = max_pressure_error(n, q0, melt, area);
            assert!(e.is_finite() && scale > 1e4, "a meaningful case: scale {scale} Pa");
            errors.push((n, e, scale));
        }
        // Discretisation accuracy on the finest grid.
        let (_, e_fine, scale) = errors[errors.len() - 1];
        assert!(e_fine < 1e-4 * scale, "error {e_fine} Pa vs scale {scale} Pa");
        // The error falls at the trapezoid rule's order, 2.
        for w in errors.windows(2) {
            let order = (w[0].1 / w[1].1).ln() / ((w[1].0 - 1) as f64 / (w[0].0 - 1) as f64).ln();
            assert!((1.9..2.1).contains(&order), "observed order {order} between {} and {} nodes ({errors:?})", w[0].0, w[1].0);
        }
    }
}

#[test]
fn printed_sign_mirrors_the_derived_one() {
    let d = case(41, 0.1, 1e-3, 1.0, PressureGradient::Derived);
    let p = case(41, 0.1, 1e-3, 1.0, PressureGradient::AsPrinted);
    for i in 0..41 {
        assert!((d.effective_pressure()[i] + p.effective_pressure()[i]).abs() < 1e-9 * (1.0 + d.effective_pressure()[i].abs()));
    }
    // With a wide-open channel (negligible friction), the derived sign gives P_w → 0 (P_c → P_i − P_i(L)),
    // the printed one P_w = P_i + ψ (L − s) > P_i: the reason for the choice.
    let d = case(41, 0.0, 1e-6, 50.0, PressureGradient::Derived);
    let (pc, pi) = (d.effective_pressure(), d.ice_pressure());
    let pi_l = pi[40];
    for i in 0..41 {
        assert!((pc[i] - (pi[i] - pi_l)).abs() < 1e-3 * pi[0], "P_c = {} vs P_i − P_i(L) = {}", pc[i], pi[i] - pi_l);
    }
}

#[test]
fn square_root_ice_without_friction_gives_overburden_difference() {
    // S huge: P_c(s) = ∫_s^L ψ ds' = ρ_i g (H(s) − H(L)) for the flat bed.
    for &n in &[101usize, 1001] {
        let p = ContinuumChannelParams {
            nodes: n,
            melt: MeltInput { head: 0.0, terminus: 1e-9 },
            initial_area: 1e3,
            closure: Closure::Viscous { viscosity: 1e10, exponent: 1.0, reference_stress: 1e4, max_area: 1e6 },
            evolve_area: false,
            ..Default::default()
        };
        let s = ChannelSolver::new(&p, p.closure_law(std::path::Path::new(".")).unwrap());
        let h = s.ice_thickness();
        let rho_g = 917.0 * 9.81;
        let mut err: f64 = 0.0;
        for i in 0..n {
            err = err.max((s.effective_pressure()[i] - rho_g * (h[i] - h[n - 1])).abs());
        }
        // H(0) = 6(√6000 − √5000) + 1 = 41.53 m.
        assert!((h[0] - (6.0 * (6000f64.sqrt() - 5000f64.sqrt()) + 1.0)).abs() < 1e-9);
        assert!((h[n - 1] - 1.0).abs() < 1e-12);
        let bound = if n == 101 { 5.0 } else { 0.05 };
        assert!(err < bound, "{n} nodes: max |P_c − ρ_i g ΔH| = {err} Pa");
    }
}
