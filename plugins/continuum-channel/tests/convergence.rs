//! Measured order of convergence of the coupled model (Eqs 1–6) on a grid ladder
//! (issue 17): P_c(0), S(L) and the channel start must converge at second order where the
//! solution is smooth, and the shipped Fig 12 case must be grid-converged to 1 % at 1,001
//! nodes. The ladder halves Δs: 126, 251, 501, 1,001, 2,001, 4,001 nodes (Δs = 8 … 0.25 m).

use esker_continuum_channel::params::{Closure, ContinuumChannelParams, FluxScheme, IceGeometry, MeltInput};
use esker_continuum_channel::ChannelSolver;

const LADDER: [usize; 6] = [126, 251, 501, 1001, 2001, 4001];
const DAYS: f64 = 2.0;

/// Initial area of the smooth case, m²: rises smoothly from 0.002 m² at the head, crossing
/// the existence level 0.01 m² near s = 400 m.
fn smooth_area(s: f64) -> f64 {
    let r = s / 1000.0;
    0.002 + 0.05 * r * r
}

/// A case whose solution stays smooth for the 2 days: no bound binds (S_min = 1e-3 m²
/// stays below S, the viscous guard is far), transport everywhere (τ*_c = 0, so Eq 2 has
/// no threshold kink), the head inflow of sediment balances the head's transport capacity
/// at t = 0 (no boundary layer), mild viscous creep couples S to P_c.
fn smooth(nodes: usize, scheme: FluxScheme) -> ChannelSolver {
    let mut p = ContinuumChannelParams {
        nodes,
        ice: IceGeometry::Linear { head_thickness: 100.0, terminus_thickness: 10.0 },
        melt: MeltInput { head: 1e-5, terminus: 4e-5 },
        head_discharge: 1e-3,
        min_area: 1e-3,
        existence_factor: 10.0,
        critical_shields: 0.0,
        closure: Closure::Viscous { viscosity: 1e12, exponent: 1.0, reference_stress: 1e4, max_area: 1e3 },
        ..Default::default()
    };
    p.numerics.flux_scheme = scheme;
    assert!(p.check().is_empty(), "{:?}", p.check());
    let probe = ChannelSolver::new(&p, p.closure_law(std::path::Path::new(".")).unwrap());
    p.head_sediment_flux = probe.bedload().flux(p.head_discharge, smooth_area(0.0));
    let mut s = ChannelSolver::new(&p, p.closure_law(std::path::Path::new(".")).unwrap());
    let a: Vec<f64> = s.coordinates().iter().map(|&x| smooth_area(x)).collect();
    s.set_area(&a);
    run(&mut s);
    s
}

/// Hourly landing points, as the runner samples.
fn run(s: &mut ChannelSolver) {
    let end = DAYS * 86400.0;
    let mut t: f64 = 0.0;
    while t < end {
        t = (t + 3600.0).min(end);
        s.advance(t, u64::MAX).unwrap();
    }
}

/// [P_c(0) (Pa), S(L) (m²), channel start (m)].
fn quantities(s: &ChannelSolver) -> [f64; 3] {
    [s.effective_pressure()[0], *s.area().last().unwrap(), s.channel_start()]
}

/// Observed order from three grids with ratio 2.
fn order(a: f64, b: f64, c: f64) -> f64 {
    ((a - b) / (b - c)).abs().log2()
}

fn ladder(nodes: &[usize], scheme: FluxScheme) -> Vec<[f64; 3]> {
    nodes
        .iter()
        .map(|&n| {
            let s = smooth(n, scheme);
            assert_eq!(s.stats().unconverged_steps, 0);
            assert_eq!(s.bound_violation(), 0.0);
            let q = quantities(&s);
            // Smooth means no bound binds: S inside (S_min, guard) everywhere.
            assert!(s.area().iter().all(|&a| a > s.min_area() * 1.5 && a < 10.0), "n = {n}: a bound binds");
            assert!(q[2] > 100.0 && q[2] < 900.0, "n = {n}: the channel starts inside the domain: {}", q[2]);
            q
        })
        .collect()
}

#[test]
fn second_order_where_the_solution_is_smooth() {
    let rows = ladder(&LADDER, FluxScheme::SecondOrderUpwind);
    let names = ["P_c(0)", "S(L)", "channel start"];
    for (k, n) in LADDER.iter().enumerate() {
        println!("{n:>5} nodes: P_c(0) = {:.3} Pa, S(L) = {:.8} m², start = {:.5} m", rows[k][0], rows[k][1], rows[k][2]);
    }
    for q in 0..3 {
        // Every triple from Δs = 8, 4, 2 m on.
        for k in 2..rows.len() {
            let p = order(rows[k - 2][q], rows[k - 1][q], rows[k][q]);
            println!("{} order on {}-{}-{} nodes: {p:.3}", names[q], LADDER[k - 2], LADDER[k - 1], LADDER[k]);
            assert!(p >= 1.8, "{}: observed order {p:.3} < 1.8 on {}-{}-{} nodes", names[q], LADDER[k - 2], LADDER[k - 1], LADDER[k]);
            assert!(p <= 3.0, "{}: order {p:.3} above 3 is not asymptotic", names[q]);
        }
    }
}

/// The test above can fail: the face-discharge flux of before issue 17 is first order on the
/// same ladder, and the same measurement says so.
#[test]
fn the_old_face_flux_is_first_order() {
    let nodes = [501, 1001, 2001];
    let rows = ladder(&nodes, FluxScheme::FirstOrderFace);
    for q in [0, 2] {
        let p = order(rows[0][q], rows[1][q], rows[2][q]);
        println!("first-order scheme, quantity {q}: order {p:.3}");
        assert!(p > 0.8 && p < 1.2, "order {p:.3}");
    }
}

/// The shipped Fig 12 case (plastic limit, S(0) = 1 m², adaptive steps): at 1,001 nodes
/// P_c(0) and P_c at the channel start are within 1 % of the value extrapolated from
/// 2,001 and 4,001 nodes (Richardson, order 2), and the start within 1 m.
#[test]
fn fig12_is_grid_converged_at_1001_nodes() {
    let values: Vec<[f64; 3]> = [1001usize, 2001, 4001]
        .iter()
        .map(|&n| {
            let p = ContinuumChannelParams { nodes: n, ..Default::default() };
            let mut s = ChannelSolver::new(&p, p.closure_law(std::path::Path::new(".")).unwrap());
            run(&mut s);
            // The step control measures a grid-converging quantity: the same steps on every
            // grid, none rejected (with the pointwise control of before issue 17 this case
            // took 127 steps at 1,001 nodes and 161, 40 of them rejected, at 4,001).
            assert_eq!((s.stats().steps, s.stats().rejected_steps), (54, 0), "{n} nodes");
            let start = s.channel_start();
            [s.effective_pressure()[0], s.effective_pressure_at(start), start]
        })
        .collect();
    for (q, name) in ["P_c(0)", "P_c(channel start)", "channel start"].iter().enumerate() {
        let (a, b, c) = (values[0][q], values[1][q], values[2][q]);
        let limit = c + (c - b) / 3.0;
        println!("{name}: 1001 {a:.3}, 2001 {b:.3}, 4001 {c:.3}, extrapolated {limit:.3}");
        if q < 2 {
            assert!((a - limit).abs() < 0.01 * limit.abs(), "{name} at 1,001 nodes {a} vs converged {limit}");
        } else {
            assert!((a - limit).abs() < 1.0, "{name} at 1,001 nodes {a} m vs converged {limit} m");
        }
    }
}
