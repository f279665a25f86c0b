//! Benchmark (ignored by default): particle-steps/s of the Hookean-Coulomb law built as a
//! dynamic plugin against the built-in one, on the dense packing of `esker bench`,
//! interleaved run by run so that both see the same machine load.
//!
//! ```text
//! cargo test --release -p esker --test dynamic_bench -- --ignored --nocapture
//! ESKER_BENCH_GRAINS=58000 ESKER_BENCH_REPEATS=9 cargo test ...   # paper-size packing
//! ```

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use esker_core::dem::DemScene;
use esker_core::model::Model;
use esker_core::plugin::{BuildContext, ContactLaw, ModuleInstance, World};
use esker_core::scenario::{IntegrationParameters, LatticeSpec, StageSpec};
use glam::DVec3;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("repo root").to_path_buf()
}

fn dynamic_library() -> PathBuf {
    let target = Path::new(env!("CARGO_TARGET_TMPDIR")).join("plugin-examples");
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let out = Command::new(cargo)
        .args(["build", "--release", "--quiet", "-p", "esker-hookean-coulomb-dynamic", "--manifest-path"])
        .arg(repo().join("plugins/examples/Cargo.toml"))
        .arg("--target-dir")
        .arg(&target)
        .env_remove("CARGO_TARGET_DIR")
        .output()
        .expect("cargo runs");
    assert!(out.status.success(), "building the plugin failed:\n{}", String::from_utf8_lossy(&out.stderr));
    target.join("release").join(format!(
        "{}esker_hookean_coulomb_dynamic{}",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    ))
}

fn env_or(name: &str, default: usize) -> usize {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// The packing of `esker bench`: a simple-cubic lattice compressed to spacing 0.0205 m
/// with r in [8, 12] mm, so neighbours overlap as in a settled pack.
fn world(grains: usize) -> World {
    let side = ((grains as f64) / 4.0).cbrt();
    let nx = (side * 2.0).round().max(1.0) as usize;
    let ny = side.round().max(1.0) as usize;
    let nz = grains.div_ceil(nx * ny);
    let spacing = 0.0205;
    let spec = LatticeSpec { lo: DVec3::ZERO, counts: (nx, ny, nz), spacing: 0.024, radius: (0.008, 0.012), density: 2600.0, jitter: 0.0 };
    let g = esker_core::packing::generate(&esker_core::scenario::GrainSource::Lattice(spec), 1).expect("lattice");
    let mut g2 = esker_core::grains::GrainSet::new();
    for i in 0..grains.min(g.len()) {
        g2.push(g.position[i] * (spacing / 0.024), g.radius[i], 2600.0);
    }
    let hi = DVec3::new(nx as f64, ny as f64, nz as f64) * spacing + DVec3::splat(0.05);
    let domain = esker_core::geometry::Domain { lo: DVec3::splat(-0.05), hi, periodic: [false; 3] };
    World { grains: g2, domain, ..Default::default() }
}

fn law(registry: &esker_core::plugin::Registry, name: &str) -> Box<dyn ContactLaw> {
    let ctx = BuildContext { scenario_dir: ".".into(), seed: 1, stage_names: vec![] };
    match registry.get(name).expect("registered").default_config().build(&ctx).expect("builds") {
        ModuleInstance::Contact(c) => c,
        _ => panic!("not a contact law"),
    }
}

/// CPU time of the whole process (all threads), s, from /proc/self/stat (Linux; None
/// elsewhere). Less sensitive than wall time to other jobs on a shared machine.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    // Fields 14 and 15 of stat(5) (utime, stime), counted after the command name.
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// (wall-clock rate, CPU-time rate), particle-steps/s.
fn rate(world: &World, law: Box<dyn ContactLaw>, steps: u64) -> (f64, f64) {
    let params = IntegrationParameters { max_overlap: 1.0, ..Default::default() };
    let mut s = DemScene::new(world.clone(), law, Vec::new(), Vec::new(), params);
    s.begin_stage(&StageSpec { name: "bench".into(), duration: 1.0, steady: None }, 0).expect("stage");
    s.advance(f64::INFINITY, 20).expect("warm-up");
    let c0 = cpu_seconds();
    let t0 = Instant::now();
    let r = s.advance(f64::INFINITY, steps).expect("steps");
    let wall = t0.elapsed().as_secs_f64();
    let cpu = match (c0, cpu_seconds()) {
        (Some(a), Some(b)) if b > a => b - a,
        _ => f64::NAN,
    };
    let ps = r.particle_steps as f64;
    (ps / wall, ps / cpu)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
    v[v.len() / 2]
}

#[test]
#[ignore = "benchmark; run with --ignored --nocapture"]
fn dynamic_vs_builtin_hookean_coulomb() {
    let grains = env_or("ESKER_BENCH_GRAINS", 20_000);
    let steps = env_or("ESKER_BENCH_STEPS", 200) as u64;
    let repeats = env_or("ESKER_BENCH_REPEATS", 7);
    let mut registry = esker_plugins::builtin_registry();
    esker_core::dynamic::register_library(&mut registry, &dynamic_library()).expect("plugin loads");
    let w = world(grains);
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    println!("dynamic vs built-in hookean-coulomb: {grains} grains, {steps} steps × {repeats} interleaved repeats, {cores} logical cores");
    for threads in [1, cores] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool");
        let (mut b, mut d) = (Vec::new(), Vec::new());
        for k in 0..repeats {
            // Alternate which goes first, so neither always runs on a warmer machine.
            let order = if k % 2 == 0 { ["hookean-coulomb", "hookean-coulomb-dynamic"] } else { ["hookean-coulomb-dynamic", "hookean-coulomb"] };
            for name in order {
                let r = pool.install(|| rate(&w, law(&registry, name), steps));
                if name == "hookean-coulomb" { b.push(r) } else { d.push(r) }
            }
        }
        for (metric, pick) in [("wall", 0usize), ("cpu ", 1)] {
            let get = |v: &[(f64, f64)]| -> Vec<f64> { v.iter().map(|r| if pick == 0 { r.0 } else { r.1 }).collect() };
            let (bs, ds) = (get(&b), get(&d));
            let mut ratios: Vec<f64> = ds.iter().zip(&bs).map(|(d, b)| d / b).collect();
            let (mb, md) = (median(&mut bs.clone()), median(&mut ds.clone()));
            println!(
                "threads {threads} {metric}: built-in median {mb:.3e} [{:.3e} .. {:.3e}]; dynamic median {md:.3e} [{:.3e} .. {:.3e}]; ratio of medians {:.3}, median pairwise ratio {:.3}",
                bs.iter().cloned().fold(f64::INFINITY, f64::min),
                bs.iter().cloned().fold(0.0, f64::max),
                ds.iter().cloned().fold(f64::INFINITY, f64::min),
                ds.iter().cloned().fold(0.0, f64::max),
                md / mb,
                median(&mut ratios),
            );
        }
    }
}
