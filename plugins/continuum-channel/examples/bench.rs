//! Cost of the Fig 12 run (2 days of forcing, landing on hourly samples as the runner
//! does) against the number of nodes, single thread: median wall time of several runs,
//! steps (rejected), and the cost per node and accepted step.
//!
//! `cargo run --release -p esker-continuum-channel --example bench [runs] [nodes,nodes,...]`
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
    let args: Vec<String> = std::env::args().collect();
    let runs: usize = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(7);
    let sizes: Vec<usize> = args
        .get(2)
        .map(|a| a.split(',').map(|x| x.parse().expect("nodes")).collect())
        .unwrap_or_else(|| vec![1000, 2000, 5000, 10_000, 20_000, 100_000]);
    let d = ContinuumChannelParams::default();
    assert_eq!((d.nodes, d.length, d.min_area, d.initial_area, d.melt.terminus), (1000, 1000.0, 0.01, 1.0, 1e-5));
    println!("Fig 12 run, 2 days, hourly samples; median of {runs} runs (min, max), one thread");
    println!("| nodes | median wall (s) | min | max | steps | rejected | ns per node and step | channel start (m) |");
    println!("| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |");
    for nodes in sizes {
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
        let med = times[times.len() / 2];
        println!(
            "| {nodes} | {med:.4} | {:.4} | {:.4} | {} | {} | {:.0} | {:.2} |",
            times[0],
            times[times.len() - 1],
            st.steps,
            st.rejected_steps,
            med * 1e9 / (nodes as f64 * st.steps as f64),
            s.channel_start()
        );
    }
}
