//! Plugin ABI versions 1 and 2, end to end through the core API: the example libraries
//! under `plugins/examples/` are built as cdylibs (their own workspace, with `--locked
//! --offline` so the build never rewrites their `Cargo.lock`, into a target folder under
//! CARGO_TARGET_TMPDIR), loaded and run.
//!
//! - the Hookean-Coulomb law through ABI 2 gives the built-in law's bits, both with the
//!   built-in block loop behind `pair_block` (`hookean-coulomb-dynamic`) and with only
//!   `pair` written and the ABI crate's default block loop
//!   (`hookean-coulomb-dynamic-pairs`), on 1 and 2 threads;
//! - the same law as a library of ABI 1 (`fixtures/hookean-coulomb-v1`, through the
//!   host's adapter) still loads and gives the same bits;
//! - a library of an unknown ABI version, or of version 2 with another layout hash, is
//!   refused with the file name and both versions in the message.
//!
//! An ignored benchmark times the three dynamic forms against the built-in law:
//! `cargo test --release -p esker-tests --test dynamic_abi -- --ignored --nocapture`.
//! The first run compiles the examples (a few minutes on 2 cores); later runs reuse them.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::time::Instant;

use esker_core::assemble::build_model;
use esker_core::dem::{DemScene, GRAIN_CHUNK, PAIR_CHUNK};
use esker_core::model::Model;
use esker_core::plugin::{BuildContext, ContactLaw, ModuleInstance, World};
use esker_core::scenario::{self, IntegrationParameters, LatticeSpec, StageSpec};
use glam::DVec3;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("repo root").to_path_buf()
}

/// Builds the example plugins once per test binary; returns their release folder.
fn examples() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let target = Path::new(env!("CARGO_TARGET_TMPDIR")).join("plugin-examples");
        let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
        let out = Command::new(cargo)
            .args(["build", "--release", "--quiet", "--locked", "--offline", "--manifest-path"])
            .arg(repo().join("plugins/examples/Cargo.toml"))
            .arg("--target-dir")
            .arg(&target)
            .env_remove("CARGO_TARGET_DIR")
            .output()
            .expect("cargo runs");
        assert!(
            out.status.success(),
            "building the example plugins failed (if cargo says the lock file needs updating, run \
             `cargo update --workspace --manifest-path plugins/examples/Cargo.toml` and commit plugins/examples/Cargo.lock):\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        target.join("release")
    })
}

/// The built library of crate `name` (e.g. `esker_hertz_mindlin`).
fn lib(name: &str) -> PathBuf {
    let p = examples().join(format!("{}{name}{}", std::env::consts::DLL_PREFIX, std::env::consts::DLL_SUFFIX));
    assert!(p.exists(), "{} was not built", p.display());
    p
}

fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("dynamic-abi").join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// A small frictional packing: n³ grains in a dense cubic stack (overlaps of a few tens
/// of µm) with random velocities, settling under gravity in a walled box, with sliding
/// and sticking contacts and wall contacts (the scene of `tui/tests/dynamic_plugins.rs`).
fn packing_scenario(plugin_line: &str, law: &str, n: usize) -> String {
    let mut rng = esker_core::rng::Rng::new(3);
    let s = 0.01998;
    let mut grains = Vec::new();
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                let x = [i, j, k].map(|c| 0.0101 + c as f64 * s);
                let r = rng.range(0.00999, 0.01001);
                let v = [0; 3].map(|_| rng.range(-0.05, 0.05));
                grains.push(format!(
                    "(position: ({:?}, {:?}, {:?}), radius: {r:?}, velocity: ({:?}, {:?}, {:?}))",
                    x[0], x[1], x[2], v[0], v[1], v[2]
                ));
            }
        }
    }
    let l = 0.0202 + (n - 1) as f64 * s;
    format!(
        r#"(
    name: "abi-bit-identity",
    {plugin_line}
    grains: Some(Explicit((grains: [{}]))),
    domain: Some((lo: (0.0, 0.0, 0.0), hi: ({l:?}, {l:?}, 0.3))),
    modules: [
        (plugin: "{law}", params: (youngs_modulus: 7e6, friction: 0.5, normal_damping: 0.5)),
        (plugin: "gravity"),
        (plugin: "lateral-walls"),
    ],
    stages: [(name: "main", duration: 0.03)],
)"#,
        grains.join(", ")
    )
}

/// The checkpoint, the observables and (grains, pairs) after 0.03 s on a pool of
/// `threads` worker threads.
fn final_state(text: &str, dir: &Path, threads: usize) -> (Vec<u8>, Vec<f64>, (usize, usize)) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let path = dir.join("scenario.ron");
        let mut registry = esker_plugins::builtin_registry();
        esker_core::dynamic::register_scenario_libraries(&mut registry, text, &path).unwrap_or_else(|e| panic!("{e}"));
        let loaded = scenario::load_str(text, &path, &registry, &[]).unwrap_or_else(|e| panic!("{e}"));
        let mut model = build_model(&loaded).unwrap_or_else(|e| panic!("{e}"));
        model.begin_stage(&StageSpec { name: "main".into(), duration: 0.03, steady: None }, 0).unwrap();
        model.advance(0.03, u64::MAX).unwrap();
        let mut obs = Vec::new();
        model.observables(&mut obs);
        let scene = model.as_any().and_then(|a| a.downcast_ref::<DemScene>()).expect("a grain scene");
        let sizes = (scene.world.grains.len(), scene.pair_count());
        (model.checkpoint().unwrap(), obs, sizes)
    })
}

#[test]
fn abi_2_and_abi_1_give_the_built_in_laws_bits() {
    let dir = tmp("bit-identity");
    let v2 = lib("esker_hookean_coulomb_dynamic");
    let v1 = lib("esker_fixture_hookean_coulomb_v1");
    assert_eq!(esker_core::dynamic::load_library(&v2).unwrap().abi_version, 2);
    assert_eq!(esker_core::dynamic::load_library(&v1).unwrap().abi_version, 1);
    let line = |p: &Path| format!("plugins: [{p:?}],");
    // 12³ grains: more than three grain chunks and three pair chunks, so the block calls
    // of the plugin interface are split over several blocks.
    let n = 12;
    for threads in [1, 2] {
        let (builtin, obs_b, (grains, pairs)) = final_state(&packing_scenario("", "hookean-coulomb", n), &dir, threads);
        assert!(grains > 3 * GRAIN_CHUNK && pairs > 3 * PAIR_CHUNK, "{grains} grains, {pairs} pairs: fewer than three chunks");
        assert!(obs_b[6] > 100.0, "the packing has contacts ({} at the end)", obs_b[6]);
        assert!(obs_b[0] > 1000.0 && obs_b[3] > 5e-5, "grains moved over many steps");
        for (lib_path, law, what) in [
            (&v2, "hookean-coulomb-dynamic", "ABI 2, the built-in block loop"),
            (&v2, "hookean-coulomb-dynamic-pairs", "ABI 2, the default block loop"),
            (&v1, "hookean-coulomb-dynamic-v1", "ABI 1 through the adapter"),
        ] {
            let (state, obs, _) = final_state(&packing_scenario(&line(lib_path), law, n), &dir, threads);
            assert_eq!(obs, obs_b, "{what}, {threads} thread(s): observables");
            assert!(state == builtin, "{what}, {threads} thread(s): the checkpoints (grain states, pair list, springs) differ");
        }
    }
}

#[test]
fn an_unknown_abi_version_is_refused_with_the_file_and_both_versions() {
    let path = lib("esker_fixture_wrong_abi");
    let e = esker_core::dynamic::load_library(&path).unwrap_err().to_string();
    for needle in [
        "libesker_fixture_wrong_abi",
        "incompatible plugin",
        "built for esker plugin ABI version 999",
        "this esker speaks version 1",
        "and version 2",
    ] {
        assert!(e.contains(needle), "missing `{needle}` in: {e}");
    }
}

#[test]
fn a_version_2_library_with_another_layout_hash_is_refused_with_the_file() {
    let path = lib("esker_fixture_bad_layout");
    let e = esker_core::dynamic::load_library(&path).unwrap_err().to_string();
    for needle in ["libesker_fixture_bad_layout", "incompatible plugin", "layout hash", "ABI version 2", "rebuild the plugin"] {
        assert!(e.contains(needle), "missing `{needle}` in: {e}");
    }
    // Nothing of the library was registered.
    let mut r = esker_plugins::builtin_registry();
    assert!(esker_core::dynamic::register_library(&mut r, &path).is_err());
}

#[test]
fn the_hertz_example_speaks_abi_2() {
    let lib = esker_core::dynamic::load_library(&lib("esker_hertz_mindlin")).unwrap();
    assert_eq!((lib.abi_version, lib.factories.len()), (2, 1));
    assert_eq!(lib.factories[0].abi_version(), 2);
}

// ---- the benchmark -------------------------------------------------------------------

fn env_or(name: &str, default: usize) -> usize {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// The packing of `esker bench` (and of `tui/tests/dynamic_bench.rs`): a simple-cubic
/// lattice compressed to spacing 0.0205 m with r in [8, 12] mm.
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
/// elsewhere): less sensitive than wall time to other jobs on a shared machine.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    // Fields 14 and 15 of stat(5) (utime, stime), counted after the command name.
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// (wall-clock, CPU-time) particle-steps/s of `steps` steps after a 20-step warm-up.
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

#[test]
#[ignore = "benchmark; run with --ignored --nocapture"]
fn abi_1_adapter_vs_abi_2_blocks() {
    let grains = env_or("ESKER_BENCH_GRAINS", 5_000);
    let steps = env_or("ESKER_BENCH_STEPS", 300) as u64;
    let repeats = env_or("ESKER_BENCH_REPEATS", 3);
    let threads = env_or("ESKER_BENCH_THREADS", 1);
    let mut registry = esker_plugins::builtin_registry();
    esker_core::dynamic::register_library(&mut registry, &lib("esker_hookean_coulomb_dynamic")).expect("v2 loads");
    esker_core::dynamic::register_library(&mut registry, &lib("esker_fixture_hookean_coulomb_v1")).expect("v1 loads");
    let w = world(grains);
    let names = ["hookean-coulomb", "hookean-coulomb-dynamic-v1", "hookean-coulomb-dynamic-pairs", "hookean-coulomb-dynamic"];
    let labels = ["built-in", "ABI 1 (adapter)", "ABI 2 (default loop over pair)", "ABI 2 (built-in loop in pair_block)"];
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool");
    println!(
        "{grains} grains, {steps} steps × {repeats} interleaved repeats, {threads} thread(s), ESKER_VECTOR_PATH={:?}",
        std::env::var("ESKER_VECTOR_PATH").ok()
    );
    let mut rates = vec![Vec::new(); names.len()];
    for k in 0..repeats {
        // Rotate the order, so that none always runs first.
        for m in 0..names.len() {
            let x = (m + k) % names.len();
            let r = pool.install(|| rate(&w, law(&registry, names[x]), steps));
            rates[x].push(r);
        }
    }
    let median = |v: &[f64]| {
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        s[s.len() / 2]
    };
    println!("the host kernel's path: {:?}", esker_core::kernel::pairs::calibration());
    for (metric, pick) in [("wall", 0usize), ("cpu", 1)] {
        let get = |v: &[(f64, f64)]| -> Vec<f64> { v.iter().map(|r| if pick == 0 { r.0 } else { r.1 }).collect() };
        let base = median(&get(&rates[0]));
        for (label, r) in labels.iter().zip(&rates) {
            let r = get(r);
            let m = median(&r);
            println!(
                "{metric:4} {label:38} median {m:.3e} particle-steps/s ({:.3} of built-in); runs {:?}",
                m / base,
                r.iter().map(|x| format!("{x:.3e}")).collect::<Vec<_>>()
            );
        }
    }
}
