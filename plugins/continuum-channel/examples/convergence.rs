//! Grid ladder of the Fig 12 case: P_c(0), P_c at the channel start, S(L) and the channel
//! start at 2 days on n = 101 … 6401 nodes, with the observed order from successive
//! triples (ratio 2) and the Richardson-extrapolated limit.
//!
//! `cargo run --release -p esker-continuum-channel --example convergence -- [initial_area] [dt_max] [scheme]`
//!
//! `initial_area` (m², default 1 = the shipped start), `dt_max` (s, default the plugin's
//! 6 h; a fixed step when given as `fixed:SECONDS`), `scheme` (`second` default, `first`).
use esker_continuum_channel::params::{ContinuumChannelParams, FluxScheme};
use esker_continuum_channel::ChannelSolver;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let area: f64 = args.get(1).map(|a| a.parse().unwrap()).unwrap_or(1.0);
    let dt = args.get(2).cloned().unwrap_or_default();
    let scheme = match args.get(3).map(String::as_str) {
        Some("first") => FluxScheme::FirstOrderFace,
        _ => FluxScheme::SecondOrderUpwind,
    };
    let nodes_list: Vec<usize> = std::env::var("NODES")
        .map(|v| v.split(',').map(|x| x.parse().unwrap()).collect())
        .unwrap_or_else(|_| vec![101, 201, 401, 801, 1601, 3201, 6401]);
    println!("{:>6} {:>12} {:>12} {:>12} {:>10} {:>6} {:>5} {:>7}", "nodes", "P_c(0) Pa", "P_c(start)", "S(L) m2", "start m", "steps", "rej", "wall s");
    let mut rows = Vec::new();
    for &n in &nodes_list {
        let smooth = std::env::var("CASE").as_deref() == Ok("smooth");
        let mut p = if smooth { smooth_case(n) } else { ContinuumChannelParams { nodes: n, initial_area: area, ..Default::default() } };
        p.numerics.flux_scheme = scheme;
        if let Some(f) = dt.strip_prefix("fixed:") {
            let f: f64 = f.parse().unwrap();
            p.numerics.initial_time_step = f;
            p.numerics.max_time_step = f;
            p.numerics.max_relative_change = 10.0;
        } else if !dt.is_empty() {
            p.numerics.max_time_step = dt.parse().unwrap();
        }
        let t0 = std::time::Instant::now();
        if smooth {
            // A head inflow in balance with the initial head area: no boundary layer.
            let probe = ChannelSolver::new(&p, p.closure_law(std::path::Path::new(".")).unwrap());
            p.head_sediment_flux = probe.bedload().flux(p.head_discharge, smooth_area(0.0));
        }
        let mut s = ChannelSolver::new(&p, p.closure_law(std::path::Path::new(".")).unwrap());
        if smooth {
            let a: Vec<f64> = s.coordinates().iter().map(|&x| smooth_area(x)).collect();
            s.set_area(&a);
        }
        let end = 2.0 * 86400.0;
        let mut t: f64 = 0.0;
        while t < end {
            t = (t + 3600.0).min(end);
            s.advance(t, u64::MAX).unwrap();
        }
        let wall = t0.elapsed().as_secs_f64();
        let start = s.channel_start();
        let pcs = s.effective_pressure_at(start);
        let r = [s.effective_pressure()[0], pcs, *s.area().last().unwrap(), start];
        println!("{n:>6} {:>12.3} {:>12.3} {:>12.6} {:>10.4} {:>6} {:>5} {:>7.3}", r[0], r[1], r[2], r[3], s.stats().steps, s.stats().rejected_steps, wall);
        rows.push(r);
    }
    println!("observed order p = log2(|e_h - e_h/2| / |e_h/2 - e_h/4|) and Richardson limit (last triple)");
    for k in 2..rows.len() {
        let mut line = format!("{:>6}", nodes_list[k]);
        for ((a, b), c) in rows[k - 2].iter().zip(&rows[k - 1]).zip(&rows[k]) {
            let (a, b, c) = (*a, *b, *c);
            let p = ((a - b) / (b - c)).abs().log2();
            let lim = c + (c - b) / (2f64.powf(p) - 1.0);
            line += &format!("  p={p:5.2} lim={lim:.5}");
        }
        println!("{line}");
    }
}

fn smooth_area(x: f64) -> f64 {
    let r = x / 1000.0;
    0.002 + 0.05 * r * r
}

/// Smooth: bounds never bind, erosion everywhere downstream, mild viscous creep.
fn smooth_case(n: usize) -> ContinuumChannelParams {
    use esker_continuum_channel::params::{Closure, IceGeometry, MeltInput};
    ContinuumChannelParams {
        nodes: n,
        ice: IceGeometry::Linear { head_thickness: 100.0, terminus_thickness: 10.0 },
        melt: MeltInput { head: 1e-5, terminus: 4e-5 },
        head_discharge: 1e-3,
        min_area: 1e-3,
        existence_factor: 10.0,
        critical_shields: std::env::var("TAUC").map(|v| v.parse().unwrap()).unwrap_or(0.0),
        closure: Closure::Viscous { viscosity: 1e12, exponent: 1.0, reference_stress: 1e4, max_area: 1e3 },
        ..Default::default()
    }
}
