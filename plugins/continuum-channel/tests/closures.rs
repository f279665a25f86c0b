//! Plastic and viscous closures on the same glacier reach different equilibria.

use esker_continuum_channel::params::{Closure, ContinuumChannelParams, IceGeometry, MeltInput};
use esker_continuum_channel::ChannelSolver;

const DAY: f64 = 86400.0;

/// Runs to `days` and returns (solver, channel volume 10 days before the end).
fn run(p: ContinuumChannelParams, days: f64) -> (ChannelSolver, f64) {
    assert!(p.check().is_empty());
    let mut s = ChannelSolver::new(&p, p.closure_law(std::path::Path::new(".")).unwrap());
    let mut before = 0.0;
    let mut t = 0.0;
    while t < days * DAY {
        t += DAY;
        s.advance(t, u64::MAX).unwrap();
        if (t - (days - 10.0) * DAY).abs() < 1.0 {
            before = s.channel_volume();
        }
    }
    (s, before)
}

fn viscous(viscosity: f64) -> Closure {
    Closure::Viscous { viscosity, exponent: 1.0, reference_stress: 1e4, max_area: 10.0 }
}

/// The Fig 12 glacier with little water and coarse grains (no bedload).
#[test]
fn plastic_and_viscous_equilibria_differ() {
    let fig12 = |closure| ContinuumChannelParams {
        nodes: 200,
        melt: MeltInput { head: 0.0, terminus: 2e-6 },
        grain_diameter: 1e-3,
        closure,
        ..Default::default()
    };
    let (plastic, p_before) = run(fig12(Closure::default()), 60.0);
    let (viscous, v_before) = run(fig12(viscous(2e8)), 60.0);
    // Both are in equilibrium: the channel volume no longer changes.
    for (name, s, before) in [("plastic", &plastic, p_before), ("viscous", &viscous, v_before)] {
        let v = s.channel_volume();
        assert!((v - before).abs() <= 1e-3 * v, "{name}: V went {before} → {v} m³ over the last 10 days");
    }
    // The plastic bed keeps the channel near the terminus, where S ≤ S_max(N): below the
    // yield limit the flanks stand. The viscous bed creeps shut wherever N > 0 and the
    // water is too slow to erode: only the terminus node (N = 0) keeps its channel.
    let (lp, lv) = (plastic.channel_length(), viscous.channel_length());
    println!("channel length: plastic {lp:.1} m, viscous {lv:.1} m; volume {:.3} vs {:.3} m³", plastic.channel_volume(), viscous.channel_volume());
    assert!(lp > 50.0, "plastic channel length {lp} m");
    assert!(lv < 0.2 * lp, "viscous channel length {lv} m vs plastic {lp} m");
    let excess = |s: &ChannelSolver| s.channel_volume() - s.min_area() * 1000.0;
    assert!(excess(&viscous) < 0.2 * excess(&plastic), "volume above the floor: viscous {} vs plastic {} m³", excess(&viscous), excess(&plastic));
    // Where both closures allow it the plastic channel is at or below S_max; the viscous one
    // is far below the plastic size everywhere a channel remains in the plastic run.
    let n = plastic.area().len();
    for i in 0..n - 1 {
        if plastic.channel_exists(i) {
            assert!(viscous.area()[i] < 0.5 * plastic.area()[i], "node {i}: viscous {} vs plastic {}", viscous.area()[i], plastic.area()[i]);
        }
    }
}

/// With active erosion both closures relax towards the size at which friction balances ψ
/// (the water flow law sets S); the sizes are close but the effective pressure that holds
/// them is not: the plastic channel sits at S_max(N) with N just below the closing pressure
/// b/|a|, the viscous one at the small N where creep balances erosion.
#[test]
fn with_erosion_sizes_are_close_but_effective_pressures_differ() {
    let case = |closure| ContinuumChannelParams {
        nodes: 200,
        ice: IceGeometry::Linear { head_thickness: 60.0, terminus_thickness: 10.0 },
        melt: MeltInput { head: 2e-5, terminus: 2e-5 },
        initial_area: 0.05,
        grain_diameter: 1e-3,
        closure,
        ..Default::default()
    };
    let (plastic, p_before) = run(case(Closure::default()), 40.0);
    let (viscous, v_before) = run(case(viscous(1e9)), 40.0);
    for (name, s, before) in [("plastic", &plastic, p_before), ("viscous", &viscous, v_before)] {
        let v = s.channel_volume();
        assert!((v - before).abs() <= 2e-3 * v, "{name}: V went {before} → {v} m³ over the last 10 days");
    }
    let (vp, vv) = (plastic.channel_volume(), viscous.channel_volume());
    // Close (measured 37.1 and 35.2 m³, 5 % apart) but not the same: within 10 %, more
    // than 2 % apart.
    assert!((vp - vv).abs() > 0.02 * vp && (vp - vv).abs() < 0.10 * vp, "volumes {vp} and {vv} m³: not within 2-10 % of each other");
    let mean = |s: &ChannelSolver| s.effective_pressure().iter().sum::<f64>() / s.area().len() as f64;
    let (np, nv) = (mean(&plastic), mean(&viscous));
    println!("with erosion: V plastic {vp:.2} m³, viscous {vv:.2} m³; mean P_c {np:.0} vs {nv:.0} Pa");
    assert!(np > 5.0 * nv.abs() && np > 2e4, "mean P_c: plastic {np} Pa, viscous {nv} Pa");
}
