//! Wall time of the Fig 12 run (2 days of forcing, sampled hourly as the runner does) at
//! 1,000 and 10,000 nodes, single thread; prints the median of several runs.
//!
//! `cargo run --release -p esker-continuum-channel --example bench [runs]`
//!
//! The parameters are the plugin defaults, which are those of
//! `scenarios/continuum-channel.ron` (the bench checks a few of them).

use std::time::Instant;

use esker_continuum_channel::params::ContinuumChannelParams;
use esker_continuum_channel::ChannelSolver;

fn run(nodes: usize) -> (f64, ChannelSolver) {
    let p = ContinuumChannelParams { nodes, ..Default::default() };
    let t0 = Instant::now();
    let mut s = ChannelSolver::new(&p, p.closure_law(std::path::Path::new(".")).unwrap());
    let end = 2.0 * 86400.0;
    let mut t: f64 = 0.0;
    while t < end {
        t = (t + 3600.0).min(end);
        s.advance(t, u64::MAX).unwrap();
    }
    (t0.elapsed().as_secs_f64(), s)
}

fn main() {
    let runs: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(7);
    let d = ContinuumChannelParams::default();
    assert_eq!((d.nodes, d.length, d.min_area, d.initial_area, d.melt.terminus), (1000, 1000.0, 0.01, 1.0, 1e-5));
    println!("Fig 12 run, 2 days, hourly samples; median of {runs} runs (min, max)");
    for nodes in [1000usize, 10000] {
        let mut times = Vec::new();
        let mut last = None;
        for _ in 0..runs {
            let (t, s) = run(nodes);
            times.push(t);
            last = Some(s);
        }
        times.sort_by(f64::total_cmp);
        let s = last.unwrap();
        let st = s.stats();
        println!(
            "nodes {nodes:>6}: median {:.4} s (min {:.4}, max {:.4}); {} steps, {} rejected; channel from s = {:.1} m",
            times[times.len() / 2],
            times[0],
            times[times.len() - 1],
            st.steps,
            st.rejected_steps,
            s.channel_start()
        );
    }
}
