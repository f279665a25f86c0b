//! Sediment volume is conserved by the Exner update: the change of the channel volume
//! equals what crossed the boundaries plus what the limiter and the closure moved.

use esker_continuum_channel::params::{Closure, ContinuumChannelParams, IceGeometry, MeltInput};
use esker_continuum_channel::ChannelSolver;

fn run(p: &ContinuumChannelParams, until: f64) -> ChannelSolver {
    assert!(p.check().is_empty(), "{:?}", p.check());
    let mut s = ChannelSolver::new(p, p.closure_law(std::path::Path::new(".")).unwrap());
    let mut t = 0.0;
    while t < until {
        t = (t + 3600.0).min(until);
        s.advance(t, u64::MAX).unwrap();
    }
    s
}

/// The budget closes to round-off, and the Newton residuals booked in `solver_defect` are
/// themselves round-off: budget_error includes the defect, so without this the check
/// would only test the flux telescoping.
fn assert_closes(name: &str, s: &ChannelSolver) {
    let b = *s.budget();
    let gross = b.exported.abs() + b.imported.abs() + b.flank_collapse.abs() + b.floor_fill.abs() + b.creep_inflow.abs();
    eprintln!("{name}: budget error {:.3e} m³, solver defect {:.3e} m³, of {gross:.3e} m³", s.budget_error(), b.solver_defect);
    assert!(s.budget_error().abs() <= 1e-11 * gross, "{name}: budget error {} m³ of {gross} m³", s.budget_error());
    assert!(b.solver_defect.abs() <= 1e-12 * gross, "{name}: the Newton residuals add up to {} m³ of {gross} m³", b.solver_defect);
    // The defect-free comparison: (1 − Φ)ΔV against the boundary and limiter terms alone.
    let dv = s.solid_fraction() * (s.channel_volume() - s.initial_volume());
    let booked = b.exported - b.imported - b.creep_inflow - b.flank_collapse + b.floor_fill;
    assert!((dv - booked).abs() <= 2e-11 * gross, "{name}: (1−Φ)ΔV = {dv} m³ vs the booked {booked} m³");
}

/// A strongly eroding channel whose bounds never bind: what leaves the terminus (minus what
/// enters the head) is exactly the volume eroded.
#[test]
fn exner_update_conserves_sediment_without_limiter() {
    let p = ContinuumChannelParams {
        nodes: 300,
        ice: IceGeometry::Linear { head_thickness: 100.0, terminus_thickness: 10.0 },
        melt: MeltInput { head: 1e-4, terminus: 3e-4 },
        head_discharge: 0.05,
        head_sediment_flux: 2e-5,
        initial_area: 0.05,
        grain_diameter: 1e-3,
        // Viscous closure with a negligible creep rate and a distant guard: a pure Exner run.
        closure: Closure::Viscous { viscosity: 1e30, exponent: 1.0, reference_stress: 1e4, max_area: 1e6 },
        ..Default::default()
    };
    let s = run(&p, 2.0 * 86400.0);
    assert_closes("no limiter", &s);
    let b = *s.budget();
    let dv = s.solid_fraction() * (s.channel_volume() - s.initial_volume());
    assert!(b.exported > 1.0, "a meaningful export: {} m³", b.exported);
    assert!(b.imported > 1.0, "sediment entered at the head: {} m³", b.imported);
    assert!(dv > 1.0, "the channel grew by erosion: {dv} m³");
    assert_eq!(b.flank_collapse, 0.0);
    assert_eq!(b.floor_fill, 0.0);
    assert!(b.creep_inflow.abs() < 1e-12);
    let expect = b.exported - b.imported;
    assert!((dv - expect).abs() <= 1e-10 * expect.abs(), "(1−Φ)ΔV = {dv} m³ vs exported − imported = {expect} m³");
    // The export is the terminus flux integrated in time: at steady transport it is close to
    // Q_s(L) × t (checks the booking is the flux, not an artefact of the identity).
    let n = s.area().len();
    let rate_end = s.sediment_flux()[n - 1];
    assert!(b.exported > 0.2 * rate_end * 2.0 * 86400.0 && b.exported < 5.0 * rate_end * 2.0 * 86400.0);
}

/// With the plastic limit collapsing and the floor filling, the budget still closes to
/// round-off.
#[test]
fn budget_closes_with_limiter_active() {
    let p = ContinuumChannelParams {
        nodes: 300,
        melt: MeltInput { head: 0.0, terminus: 1e-4 },
        initial_area: 1.0,
        grain_diameter: 1e-4,
        ..Default::default()
    };
    let s = run(&p, 2.0 * 86400.0);
    let b = *s.budget();
    assert!(b.flank_collapse > 1.0, "the flanks failed: {} m³", b.flank_collapse);
    assert_closes("limiter", &s);
}

/// Viscous creep is booked too.
#[test]
fn budget_closes_with_viscous_creep() {
    let p = ContinuumChannelParams {
        nodes: 200,
        melt: MeltInput { head: 0.0, terminus: 5e-5 },
        initial_area: 0.5,
        closure: Closure::Viscous { viscosity: 1e9, exponent: 1.0, reference_stress: 1e4, max_area: 10.0 },
        ..Default::default()
    };
    let s = run(&p, 86400.0);
    let b = *s.budget();
    assert!(b.creep_inflow.abs() > 1.0, "creep moved till: {} m³", b.creep_inflow);
    assert_closes("viscous creep", &s);
}
