//! Dynamic plugins end to end: the example plugin crates under `plugins/examples/` are
//! built as cdylibs (their own workspace, their own target dir under CARGO_TARGET_TMPDIR,
//! so the nested cargo never waits on this build's lock), then loaded by the `esker`
//! binary and by the core API.
//!
//! - the Hertz-Mindlin example's collision scenario, through `esker run`, lasts the Hertz
//!   contact time within 2 %;
//! - the built-in Hookean-Coulomb law built as a plugin gives bit-identical states;
//! - every failure of item 4 of the issue gives its message, never a crash: a file that
//!   is not a library, a library without the entry symbol, another ABI version, a name
//!   clash, and a plugin that panics during a run (the outputs written so far are kept).
//!
//! The first run compiles the examples (about a minute and a half on 2 cores); later
//! runs reuse them.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use esker_core::assemble::build_model;
use esker_core::dem::{DemScene, GRAIN_CHUNK, PAIR_CHUNK};
use esker_core::scenario::{self, StageSpec};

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
            .args(["build", "--release", "--quiet", "--manifest-path"])
            .arg(repo().join("plugins/examples/Cargo.toml"))
            .arg("--target-dir")
            .arg(&target)
            .env_remove("CARGO_TARGET_DIR")
            .output()
            .expect("cargo runs");
        assert!(out.status.success(), "building the example plugins failed:\n{}", String::from_utf8_lossy(&out.stderr));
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
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("dynamic-plugins").join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn esker(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_esker")).args(args).output().expect("esker runs")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// Column `name` of a CSV file.
fn column(csv: &str, name: &str) -> Vec<f64> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let k = header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no column {name} in {header:?}"));
    lines.map(|l| l.split(',').nth(k).expect("field").parse().expect("number")).collect()
}

#[test]
fn hertz_collision_lasts_the_hertz_contact_time() {
    let dir = tmp("hertz");
    let original = std::fs::read_to_string(repo().join("plugins/examples/hertz-mindlin/hertz-collision.ron")).unwrap();
    let relative = "\"../target/release/libesker_hertz_mindlin.so\"";
    assert!(original.contains(relative), "the example scenario names its library as {relative}");
    // The example scenario points at `plugins/examples/target`; this build lives elsewhere.
    let scen = dir.join("hertz-collision.ron");
    std::fs::write(&scen, original.replace(relative, &format!("{:?}", lib("esker_hertz_mindlin")))).unwrap();
    let out = dir.join("out");
    let o = esker(&["run", scen.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "esker run failed:\n{}", text(&o));
    assert!(!text(&o).contains("FAIL"), "{}", text(&o));

    let csv = std::fs::read_to_string(out.join("observables.csv")).unwrap();
    let t = column(&csv, "time");
    let contacts = column(&csv, "contacts");
    let first = contacts.iter().position(|&c| c > 0.0).expect("the spheres touch");
    let last = contacts.iter().rposition(|&c| c > 0.0).unwrap();
    assert!(last + 1 < t.len(), "the spheres separate before the end");
    assert!(contacts[first..=last].iter().all(|&c| c == 1.0), "one uninterrupted contact");
    let measured = t[last + 1] - t[first];

    // Hertz: t_c = 2.87 (m_eff² / (R_eff E_eff² v))^(1/5), E_eff = E / (2(1 − ν²)).
    let (r, rho, e, nu, v) = (0.01f64, 2600.0, 7e8, 0.3, 0.2);
    let m = rho * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    let (m_eff, r_eff, e_eff) = (m / 2.0, r / 2.0, e / (2.0 * (1.0 - nu * nu)));
    let expected = 2.87 * (m_eff * m_eff / (r_eff * e_eff * e_eff * v)).powf(0.2);
    let rel = (measured - expected) / expected;
    eprintln!("Hertz contact: measured {measured:.4e} s, theory {expected:.4e} s ({:+.2} %)", 100.0 * rel);
    assert!(rel.abs() < 0.02, "contact time {measured:e} s vs Hertz {expected:e} s ({:+.2} %)", 100.0 * rel);
}

/// A small frictional packing: 216 grains in a dense cubic stack (overlaps of a few
/// tens of µm) with random velocities, settling under gravity in a walled box; about 150
/// sliding and sticking contacts at any time, with wall contacts.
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
    name: "bit-identity",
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
fn dynamic_hookean_coulomb_is_bit_identical_to_the_built_in_law() {
    let dir = tmp("bit-identity");
    let plugin_line = format!("plugins: [{:?}],", lib("esker_hookean_coulomb_dynamic"));
    // 12³ grains: more than three grain chunks and three pair chunks, so the chunked
    // sums and the block calls of the plugin interface are split over several blocks.
    let n = 12;
    let names = ["step", "time_step", "kinetic_energy", "mean_displacement", "max_displacement", "max_overlap", "contacts"];
    let mut first: Option<Vec<u8>> = None;
    for threads in [1, 2] {
        let (dynamic, obs_d, _) = final_state(&packing_scenario(&plugin_line, "hookean-coulomb-dynamic", n), &dir, threads);
        let (builtin, obs_b, (grains, pairs)) = final_state(&packing_scenario("", "hookean-coulomb", n), &dir, threads);
        eprintln!("{threads} thread(s): {grains} grains, {pairs} pairs; built-in: {:?}", names.iter().zip(&obs_b).collect::<Vec<_>>());
        assert!(grains > 3 * GRAIN_CHUNK && pairs > 3 * PAIR_CHUNK, "{grains} grains, {pairs} pairs: fewer than three chunks");
        assert!(obs_b[6] > 100.0, "the packing has contacts ({} at the end)", obs_b[6]);
        assert!(obs_b[0] > 1000.0 && obs_b[3] > 5e-5, "grains moved over many steps");
        assert_eq!(obs_d, obs_b, "{threads} thread(s)");
        assert!(dynamic == builtin, "{threads} thread(s): the checkpoints (every grain's state, the pair list and its tangential springs) differ");
        match &first {
            None => first = Some(builtin),
            Some(f) => assert!(*f == builtin, "the built-in law's checkpoint differs between 1 and {threads} threads"),
        }
    }
}

#[test]
fn plugins_load_lists_what_a_library_provides() {
    let path = lib("esker_hertz_mindlin");
    let o = esker(&["plugins", "--load", path.to_str().unwrap()]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("library `esker-hertz-mindlin`") && t.contains("esker plugin ABI 2"), "{t}");
    assert!(t.contains("hertz-mindlin (contact law)") && t.contains("poisson_ratio: 0.3"), "{t}");
    assert!(!t.contains("ice-wall"), "lists only the library's plugins: {t}");
}

/// Runs `esker run` on a scenario with `plugins: [lib]` and `module`; returns the output
/// and the output folder.
fn run_with(name: &str, lib: &str, module: &str, duration: f64) -> (Output, PathBuf) {
    let dir = tmp(name);
    let scen = dir.join("scenario.ron");
    std::fs::write(
        &scen,
        format!(
            r#"(
    name: "{name}",
    plugins: [{lib:?}],
    grains: Some(Lattice((lo: (0.02, 0.02, 0.02), counts: (4, 4, 4), spacing: 0.025, radius: (0.008, 0.012), jitter: 0.3))),
    domain: Some((lo: (0.0, 0.0, 0.0), hi: (0.14, 0.14, 0.3))),
    modules: [{module}, (plugin: "gravity"), (plugin: "lateral-walls")],
    stages: [(name: "main", duration: {duration:e})],
    output: (interval: 1e-4, fields: false),
)"#
        ),
    )
    .unwrap();
    let out = dir.join("out");
    (esker(&["run", scen.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"]), out)
}

/// A clean failure: a non-zero exit code from esker (not a signal or abort), message included.
fn assert_fails_with(o: &Output, needles: &[&str]) {
    let t = text(o);
    let code = o.status.code().unwrap_or_else(|| panic!("esker was killed by a signal:\n{t}"));
    assert!(code == 1 || code == 2, "exit code {code}:\n{t}");
    assert!(!t.contains("panicked at") || t.contains("deliberate failure"), "esker itself panicked:\n{t}");
    for n in needles {
        assert!(t.contains(n), "missing `{n}` in:\n{t}");
    }
}

#[test]
fn a_file_that_is_not_a_library_is_refused() {
    let dir = tmp("not-a-library-files");
    let fake = dir.join("libfake.so");
    std::fs::write(&fake, "this is not an ELF file").unwrap();
    let (o, _) = run_with("not-a-library", fake.to_str().unwrap(), "(plugin: \"hertz-mindlin\")", 1e-3);
    assert_fails_with(&o, &["field `plugins[0]`", "libfake.so is not a loadable shared library"]);
    // A relative path resolves against the scenario file; a missing one says so.
    let (o, _) = run_with("missing-library", "nowhere/libmissing.so", "(plugin: \"hertz-mindlin\")", 1e-3);
    assert_fails_with(&o, &["plugin library", "missing-library/nowhere/libmissing.so not found"]);
}

#[test]
fn a_library_without_the_entry_symbol_is_refused() {
    let path = lib("esker_fixture_no_entry");
    let (o, _) = run_with("no-entry", path.to_str().unwrap(), "(plugin: \"hertz-mindlin\")", 1e-3);
    assert_fails_with(&o, &["is a shared library but not an esker plugin", "no `esker_plugin_entry` symbol"]);
    let o = esker(&["plugins", "--load", path.to_str().unwrap()]);
    assert_fails_with(&o, &["no `esker_plugin_entry` symbol"]);
}

#[test]
fn a_different_abi_version_is_refused_before_anything_is_called() {
    let path = lib("esker_fixture_wrong_abi");
    let (o, _) = run_with("wrong-abi", path.to_str().unwrap(), "(plugin: \"hertz-mindlin\")", 1e-3);
    assert_fails_with(&o, &["incompatible plugin", "built for esker plugin ABI version 999, this esker speaks version 1 (through an adapter, slower) and version 2"]);
}

#[test]
fn a_plugin_name_that_clashes_with_a_registered_one_is_refused() {
    let path = lib("esker_fixture_clash");
    let (o, _) = run_with("clash", path.to_str().unwrap(), "(plugin: \"hookean-coulomb\")", 1e-3);
    assert_fails_with(&o, &["plugin `hookean-coulomb` clashes with a plugin already registered under that name"]);
    // Registering the same library twice (a scenario and its preparation) is no clash.
    let mut r = esker_plugins::builtin_registry();
    let hertz = lib("esker_hertz_mindlin");
    esker_core::dynamic::register_library(&mut r, &hertz).unwrap();
    esker_core::dynamic::register_library(&mut r, &hertz).unwrap();
    assert!(r.get("hertz-mindlin").is_some());
}

#[test]
fn a_plugin_that_panics_stops_the_run_with_its_message_and_keeps_the_outputs() {
    let path = lib("esker_fixture_panicky");
    let (o, out) = run_with("panicky", path.to_str().unwrap(), "(plugin: \"panicky-contact\", params: (panic_after_calls: 300))", 0.05);
    assert_fails_with(
        &o,
        &["module `panicky-contact` failed", "the plugin panicked: deliberate failure of the panicky-contact fixture after 300 calls"],
    );
    let csv = std::fs::read_to_string(out.join("observables.csv")).expect("observables kept");
    let t = column(&csv, "time");
    assert!(t.len() > 3 && *t.last().unwrap() > 0.0, "samples before the failure were written: {} rows", t.len());
}

#[test]
fn plugin_parameters_are_parsed_and_validated_by_the_plugin() {
    let path = lib("esker_hertz_mindlin");
    let (o, _) = run_with("bad-param", path.to_str().unwrap(), "(plugin: \"hertz-mindlin\", params: (poisson_ratio: 0.7))", 1e-3);
    assert_fails_with(&o, &["modules[0].params.poisson_ratio", "Poisson's ratio 0.7 must lie in [0, 0.5)"]);
    let (o, _) = run_with("unknown-param", path.to_str().unwrap(), "(plugin: \"hertz-mindlin\", params: (stiffness: 1e6))", 1e-3);
    assert_fails_with(&o, &["modules[0].params", "plugin `hertz-mindlin`", "stiffness"]);
    // `--set` reaches a dynamic module's parameters like a built-in one's.
    let text = format!(
        "(name: \"set\", plugins: [{path:?}], grains: Some(Explicit((grains: [(position: (0.1, 0.1, 0.1), radius: 0.01)]))), \
         domain: Some((lo: (0.0, 0.0, 0.0), hi: (0.2, 0.2, 0.2))), modules: [(plugin: \"hertz-mindlin\")], stages: [(name: \"main\", duration: 0.001)])"
    );
    let path = tmp("set").join("s.ron");
    let mut registry = esker_plugins::builtin_registry();
    esker_core::dynamic::register_scenario_libraries(&mut registry, &text, &path).unwrap_or_else(|e| panic!("{e}"));
    let set = ["modules.hertz-mindlin.youngs_modulus=2.5e9".to_string()];
    let loaded = scenario::load_str(&text, &path, &registry, &set).unwrap_or_else(|e| panic!("{e}"));
    let params = format!("{:?}", loaded.scenario.modules[0].params);
    assert!(params.contains("youngs_modulus: 2500000000.0") && params.contains("poisson_ratio: 0.3"), "{params}");
}
