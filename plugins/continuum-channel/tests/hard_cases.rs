//! The hard cases of the issue: each runs to the end with finite values inside
//! [S_min, max(S_min, S_max)].

use esker_continuum_channel::closure::Overpressure;
use esker_continuum_channel::params::{Closure, ContinuumChannelParams, IceGeometry, MeltInput, PressureGradient};
use esker_continuum_channel::ChannelSolver;

const END: f64 = 2.0 * 86400.0;

fn check_case(name: &str, p: ContinuumChannelParams) -> ChannelSolver {
    check_case_with(name, p, true)
}

fn check_case_with(name: &str, p: ContinuumChannelParams, must_converge: bool) -> ChannelSolver {
    assert!(p.check().is_empty(), "{name}: {:?}", p.check());
    let mut s = ChannelSolver::new(&p, p.closure_law(std::path::Path::new(".")).unwrap());
    let mut t = 0.0;
    while t < END {
        t = (t + 7200.0).min(END);
        s.advance(t, u64::MAX).unwrap_or_else(|e| panic!("{name}: {e}"));
        let tol = if p.pressure_gradient == PressureGradient::AsPrinted { 1e-9 } else { 0.0 };
        assert!(s.bound_violation() <= tol, "{name}: S outside its bounds by {} at t = {t}", s.bound_violation());
    }
    assert_eq!(s.time(), END, "{name}: ran to the end");
    let all = [s.area(), s.effective_pressure(), s.max_area(), s.sediment_flux(), s.area_rate(), s.discharge()];
    for v in all {
        assert!(v.iter().all(|x| x.is_finite()), "{name}: non-finite values");
    }
    for (i, &a) in s.area().iter().enumerate() {
        assert!(a >= p.min_area, "{name}: S below S_min at node {i}");
        assert!(a <= s.max_area()[i].max(p.min_area) * (1.0 + 1e-9), "{name}: S above S_max at node {i}");
    }
    let b = s.budget();
    let gross = 1.0 + b.exported.abs() + b.imported.abs() + b.flank_collapse.abs() + b.floor_fill.abs() + b.creep_inflow.abs();
    assert!(s.budget_error().abs() < 1e-10 * gross, "{name}: budget error {}", s.budget_error());
    // budget_error includes the Newton residuals (solver_defect): they must be round-off
    // themselves, else the closure above tests only the flux telescoping.
    if must_converge {
        assert!(b.solver_defect.abs() < 1e-12 * gross, "{name}: the Newton residuals add up to {} m³ of {gross} m³", b.solver_defect);
    }
    if must_converge {
        assert_eq!(s.stats().unconverged_steps, 0, "{name}: unconverged steps");
    }
    s
}

fn base() -> ContinuumChannelParams {
    ContinuumChannelParams { nodes: 200, ..Default::default() }
}

#[test]
fn zero_discharge_at_the_head() {
    let s = check_case("Q(0) = 0", ContinuumChannelParams { head_discharge: 0.0, ..base() });
    assert_eq!(s.discharge()[0], 0.0);
    assert_eq!(s.sediment_flux()[0], 0.0);
}

#[test]
fn zero_melt_everywhere() {
    let s = check_case("no water", ContinuumChannelParams { melt: MeltInput { head: 0.0, terminus: 0.0 }, ..base() });
    assert!(s.discharge().iter().all(|&q| q == 0.0));
    assert!(s.sediment_flux().iter().all(|&q| q == 0.0));
    // Without water P_c = ∫ψ: the channel survives only where S_max allows it.
    assert!(s.channel_start() > 800.0);
}

#[test]
fn reversed_flow_and_adverse_slope() {
    // Water is lost downstream (ṁ < 0) so Q changes sign: flow towards the head near the
    // terminus; the ice thickens downstream so ψ < 0 (ψ − ∂P_c/∂s ≤ 0 in the paper's notation).
    check_case(
        "Q changes sign",
        ContinuumChannelParams { melt: MeltInput { head: 4e-4, terminus: -8e-4 }, initial_area: 0.05, grain_diameter: 1e-3, ..base() },
    );
    let s = check_case(
        "adverse slope",
        ContinuumChannelParams {
            ice: IceGeometry::Linear { head_thickness: 5.0, terminus_thickness: 60.0 },
            melt: MeltInput { head: 1e-4, terminus: 1e-4 },
            ..base()
        },
    );
    assert!(s.topographic_gradient().iter().all(|&p| p < 0.0));
}

#[test]
fn overpressure_both_rules() {
    for rule in [Overpressure::Clamp, Overpressure::Extrapolate] {
        let p = ContinuumChannelParams {
            melt: MeltInput { head: 1e-3, terminus: 2e-3 },
            initial_area: 0.01,
            grain_diameter: 1e-3,
            closure: Closure::Plastic { a: -0.118, b: 4.60, fit_file: None, overpressure: rule },
            ..base()
        };
        // The small initial channel cannot carry the water: strongly overpressured at t = 0.
        let s0 = ChannelSolver::new(&p, p.closure_law(std::path::Path::new(".")).unwrap());
        let pmin = s0.effective_pressure().iter().copied().fold(f64::INFINITY, f64::min);
        assert!(pmin < -1e7, "overpressured: min P_c = {pmin} Pa");
        // Erosion then opens it (S_max is large under overpressure) until P_c recovers.
        let s = check_case("N < 0", p);
        assert!(s.channel_volume() > 10.0 * s0.channel_volume());
    }
}

#[test]
fn channels_at_both_limits() {
    // Starts far above every S_max (collapses to S_max or S_min at once) and at S_min.
    let s = check_case("S(0) ≫ S_max", ContinuumChannelParams { initial_area: 100.0, ..base() });
    let n = s.area().len();
    assert!(s.area()[0] == s.min_area(), "upstream at the floor");
    assert!((s.area()[n - 1] - s.max_area()[n - 1]).abs() < 1e-12, "terminus at S_max");
    check_case("S(0) = S_min", ContinuumChannelParams { initial_area: 0.01, ..base() });
}

#[test]
fn printed_sign_and_strong_erosion() {
    let s = check_case(
        "printed Eq 5",
        ContinuumChannelParams {
            pressure_gradient: PressureGradient::AsPrinted,
            melt: MeltInput { head: 0.0, terminus: 1e-3 },
            initial_area: 0.01,
            ..base()
        },
    );
    let pmax = s.effective_pressure().iter().copied().fold(f64::NEG_INFINITY, f64::max);
    assert!(pmax > 1e6, "printed sign: P_c grows upstream under a small channel ({pmax} Pa)");
    check_case(
        "strong erosion",
        ContinuumChannelParams { melt: MeltInput { head: 1e-3, terminus: 1e-3 }, head_discharge: 0.5, initial_area: 0.02, grain_diameter: 5e-4, ..base() },
    );
}

#[test]
fn viscous_closure_under_overpressure_stays_bounded() {
    // Creep opening at |N|³ under ~1 GPa of overpressure is violent: the step control goes to
    // the minimum Δt and accepts unconverged steps (counted); the run must still end bounded.
    let s = check_case_with(
        "viscous, N < 0",
        ContinuumChannelParams {
            melt: MeltInput { head: 1e-3, terminus: 2e-3 },
            initial_area: 0.01,
            closure: Closure::Viscous { viscosity: 1e9, exponent: 3.0, reference_stress: 1e4, max_area: 5.0 },
            ..base()
        },
        false,
    );
    println!("viscous N < 0: {:?}", s.stats());
}
