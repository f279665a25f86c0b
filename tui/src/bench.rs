//! `esker bench`: particle-steps per second on a dense packing with the paper's
//! parameters (Table 1), for several thread counts, and bytes of memory per grain.

use std::time::Instant;

use anyhow::{anyhow, Result};
use esker_core::dem::DemScene;
use esker_core::model::Model;
use esker_core::plugin::{ModuleInstance, PluginConfig, World};
use esker_core::scenario::{IntegrationParameters, LatticeSpec, StageSpec};
use glam::DVec3;

use crate::CmdResult;

/// A dense packing: a simple-cubic lattice with spacing 0.0205 m (below the mean diameter
/// of r = 8-12 mm grains), so neighbours overlap as in a pack under load.
fn scene(grains: usize) -> Result<DemScene> {
    let side = ((grains as f64) / 4.0).cbrt();
    let nx = (side * 2.0).round().max(1.0) as usize;
    let ny = (side).round().max(1.0) as usize;
    let nz = grains.div_ceil(nx * ny);
    let spacing = 0.0205;
    let spec = LatticeSpec { lo: DVec3::ZERO, counts: (nx, ny, nz), spacing, radius: (0.008, 0.012), density: 2600.0, jitter: 0.0 };
    let all = esker_core::packing::generate(&esker_core::scenario::GrainSource::Lattice(spec), 1).map_err(|e| anyhow!("{e}"))?;
    let mut g2 = esker_core::grains::GrainSet::new();
    for i in 0..grains.min(all.len()) {
        g2.push(all.position[i], all.radius[i], 2600.0);
    }
    let hi = DVec3::new(nx as f64, ny as f64, nz as f64) * spacing + DVec3::splat(0.05);
    let domain = esker_core::geometry::Domain { lo: DVec3::splat(-0.05), hi, periodic: [false; 3] };
    let world = World { grains: g2, domain, ..Default::default() };
    let ModuleInstance::Contact(law) = esker_hookean_coulomb::HookeanCoulombParams::default()
        .build(&esker_core::plugin::BuildContext { scenario_dir: ".".into(), seed: 1, stage_names: vec![] })
        .map_err(|e| anyhow!("{e}"))?
    else {
        return Err(anyhow!("hookean-coulomb did not build a contact law"));
    };
    let params = IntegrationParameters { max_overlap: 1.0, ..Default::default() };
    Ok(DemScene::new(world, law, Vec::new(), Vec::new(), params))
}

/// Times `steps` steps of a scenario's grain scene (its first stage's modules), built
/// afresh for each repetition; returns the median particle-steps/s per thread count.
fn bench_scenario(path: &std::path::Path, steps: u64, repeats: usize, threads: &[usize]) -> CmdResult {
    let loaded = crate::headless::load(path, &[])?;
    println!(
        "esker bench: scenario {} (its first stage's modules), {steps} steps × {repeats} repeats",
        path.display()
    );
    println!("machine: {} logical cores available", std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
    let stage = loaded.scenario.stages[0].clone();
    let mut base = None;
    for &t in threads {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(t).build()?;
        let mut rates = Vec::new();
        let (mut mem, mut pairs, mut n) = (0usize, 0usize, 0usize);
        for _ in 0..repeats.max(1) {
            let mut model = pool.install(|| esker_core::build::build_model(&loaded)).map_err(|e| anyhow!("{e}"))?;
            let rate = pool.install(|| -> Result<f64> {
                model.begin_stage(&stage, 0).map_err(|e| anyhow!("{e}"))?;
                model.advance(f64::INFINITY, 20).map_err(|e| anyhow!("{e}"))?;
                let t0 = Instant::now();
                let r = model.advance(f64::INFINITY, steps).map_err(|e| anyhow!("{e}"))?;
                Ok(r.particle_steps as f64 / t0.elapsed().as_secs_f64())
            })?;
            if let Some(s) = model.as_any().and_then(|a| a.downcast_ref::<DemScene>()) {
                mem = s.memory_bytes();
                pairs = s.pair_count();
                n = s.world.grains.len();
            }
            rates.push(rate);
        }
        report(t, &mut rates, &mut base, pairs, mem, n);
    }
    Ok(0)
}

fn report(t: usize, rates: &mut [f64], base: &mut Option<f64>, pairs: usize, mem: usize, grains: usize) {
    rates.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
    let median = rates[rates.len() / 2];
    let speedup = base.map(|b: f64| median / b).unwrap_or(1.0);
    if base.is_none() {
        *base = Some(median);
    }
    let n = grains.max(1) as f64;
    println!(
        "threads {t}: median {median:.3e} particle-steps/s (min {:.3e}, max {:.3e}), speed-up {speedup:.2}×; {grains} grains, {:.2} pairs/grain in the half list; {:.0} bytes/grain",
        rates[0],
        rates[rates.len() - 1],
        pairs as f64 / n,
        mem as f64 / n
    );
}

/// Runs the benchmark and prints a table.
pub fn bench(grains: usize, steps: u64, repeats: usize, threads: &[usize], scenario: Option<std::path::PathBuf>) -> CmdResult {
    if let Some(path) = scenario {
        return bench_scenario(&path, steps, repeats, threads);
    }
    println!("esker bench: {grains} grains, Hookean-Coulomb (Table 1: E = 7e8 Pa, μ = 0.5), ε = 0.07, {steps} steps × {repeats} repeats");
    println!("machine: {} logical cores available", std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
    let mut base = None;
    for &t in threads {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(t).build()?;
        let mut rates = Vec::new();
        let mut mem = 0usize;
        let mut pairs = 0usize;
        for _ in 0..repeats.max(1) {
            let mut s = scene(grains)?;
            let stage = StageSpec { name: "bench".into(), duration: 1.0, steady: None };
            let rate = pool.install(|| -> Result<f64> {
                s.begin_stage(&stage, 0).map_err(|e| anyhow!("{e}"))?;
                // Warm up (first rebuild, caches).
                s.advance(f64::INFINITY, 20).map_err(|e| anyhow!("{e}"))?;
                let t0 = Instant::now();
                let r = s.advance(f64::INFINITY, steps).map_err(|e| anyhow!("{e}"))?;
                Ok(r.particle_steps as f64 / t0.elapsed().as_secs_f64())
            })?;
            mem = s.memory_bytes();
            pairs = s.pair_count();
            rates.push(rate);
        }
        report(t, &mut rates, &mut base, pairs, mem, grains);
    }
    Ok(0)
}
