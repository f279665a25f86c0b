//! Issue 16: a LAMMPS / LIGGGHTS user brings a scene over. Grain sources `LammpsData`
//! and `Csv` (with file:line errors), `Explicit` grains with ω, density and type, the
//! export that reads back bit for bit (and that LAMMPS reads, where it is installed),
//! hookean-coulomb's constant stiffness and modulus conventions, and the damped ice wall.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use esker_core::assemble::build_model;
use esker_core::dem::DemScene;
use esker_core::grains::{GrainFlags, GrainSet};
use esker_core::plugin::{PluginConfig, World};
use esker_core::runner::{Executor, Observer, RunStatus, Sample};
use esker_hookean_coulomb::{HookeanCoulomb, HookeanCoulombParams, ModulusConvention};
use glam::DVec3;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/interop")
}

/// A fresh folder for one test's files.
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("esker-interop-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn load(path: &Path, overrides: &[&str]) -> Result<esker_core::scenario::LoadedScenario, String> {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    esker_core::scenario::load(path, &esker_tests::registry(), &o).map_err(|e| e.to_string())
}

/// The grains a scenario builds (before any step).
fn built_grains(path: &Path) -> Result<(GrainSet, esker_core::geometry::Domain), String> {
    let loaded = load(path, &[])?;
    let model = build_model(&loaded).map_err(|e| e.to_string())?;
    let scene = model.as_any().and_then(|a| a.downcast_ref::<DemScene>()).expect("a DEM scene");
    Ok((scene.world.grains.clone(), scene.world.domain))
}

/// Observables of a run against time: (time, stage, values by name).
struct Collect(Arc<Mutex<Vec<(f64, String, Vec<f64>)>>>, Arc<Mutex<Vec<String>>>);

impl Observer for Collect {
    fn on_start(&mut self, info: &esker_core::runner::RunInfo) -> std::io::Result<()> {
        *self.1.lock().unwrap() = info.observables.iter().map(|o| o.name.clone()).collect();
        Ok(())
    }
    fn on_sample(&mut self, s: &Sample<'_>) -> std::io::Result<()> {
        self.0.lock().unwrap().push((s.time, s.stage.to_string(), s.values.to_vec()));
        Ok(())
    }
}

struct Run {
    world: World,
    names: Vec<String>,
    samples: Vec<(f64, String, Vec<f64>)>,
}

impl Run {
    fn series(&self, name: &str, stage: &str) -> Vec<(f64, f64)> {
        let k = self.names.iter().position(|n| n == name).unwrap_or_else(|| panic!("no observable {name}"));
        self.samples.iter().filter(|s| s.1 == stage).map(|s| (s.0, s.2[k])).collect()
    }
}

/// Runs a scenario to the end; its final state (as a checkpoint holds it) and samples.
fn run(path: &Path, overrides: &[&str]) -> Run {
    let loaded = load(path, overrides).expect("scenario loads");
    let model = build_model(&loaded).expect("builds");
    let samples = Arc::new(Mutex::new(Vec::new()));
    let names = Arc::new(Mutex::new(Vec::new()));
    let mut ex = Executor::new(model, loaded.scenario.clone(), None);
    ex.observe(Box::new(Collect(samples.clone(), names.clone())));
    let out = ex.run();
    assert_eq!(out.status, RunStatus::Completed, "{}", path.display());
    let bytes = ex.model().checkpoint().expect("checkpoint");
    let world = esker_core::prepare::load_world(&bytes).expect("reads back");
    let samples = samples.lock().unwrap().clone();
    let names = names.lock().unwrap().clone();
    Run { world, names, samples }
}

/// A scenario that reads `source` (a grain source in RON) in the LAMMPS bed's box and
/// settings, with the ice wall's damping `c`.
fn bed_scenario(dir: &Path, name: &str, source: &str, damping: f64, stages: &str) -> PathBuf {
    let text = format!(
        r#"(
    name: "{name}",
    grains: Some({source}),
    domain: Some((lo: (0.0, 0.0, 0.0), hi: (0.1, 0.1, 0.3), periodic: (true, true, false))),
    modules: [
        (plugin: "hookean-coulomb", params: (normal_stiffness: Some(1.1e6), friction: 0.5, normal_damping: 1.36)),
        (plugin: "gravity"),
        (plugin: "lateral-walls", params: (faces: ["z-"])),
        (plugin: "ice-wall", stages: Some(["load"]), params: (normal_stress: 10e3, damping: {damping:?})),
    ],
    stages: [{stages}],
    output: (interval: 0.0002, fields: false),
)"#
    );
    let p = dir.join(format!("{name}.ron"));
    std::fs::write(&p, text).unwrap();
    p
}

/// Grains compared by id, bit for bit: radius, mass, inertia, position, velocity,
/// angular velocity and flags.
fn assert_same_grains(a: &GrainSet, b: &GrainSet, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: grain counts");
    let order = |g: &GrainSet| {
        let mut o: Vec<usize> = (0..g.len()).collect();
        o.sort_by_key(|&k| g.id[k]);
        o
    };
    let bits = |v: DVec3| [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()];
    for (i, j) in order(a).into_iter().zip(order(b)) {
        let id = a.id[i];
        assert_eq!(id, b.id[j], "{what}: ids");
        assert_eq!(a.radius[i].to_bits(), b.radius[j].to_bits(), "{what}: radius of grain {id}");
        assert_eq!(a.mass[i].to_bits(), b.mass[j].to_bits(), "{what}: mass of grain {id}");
        assert_eq!(a.inertia[i].to_bits(), b.inertia[j].to_bits(), "{what}: inertia of grain {id}");
        assert_eq!(bits(a.position[i]), bits(b.position[j]), "{what}: position of grain {id}");
        assert_eq!(bits(a.velocity[i]), bits(b.velocity[j]), "{what}: velocity of grain {id}");
        assert_eq!(bits(a.angular_velocity[i]), bits(b.angular_velocity[j]), "{what}: angular velocity of grain {id}");
        assert_eq!(a.flags[i], b.flags[j], "{what}: flags of grain {id}");
    }
}

/// The shipped LAMMPS-written bed reads as the file says: 320 grains, radius half the
/// diameter, mass ρ π d³/6, the frozen type-2 base fixed, velocities from `Velocities`.
#[test]
fn a_lammps_written_data_file_reads_as_lammps_wrote_it() {
    let (g, domain) = built_grains(&fixtures().join("lammps-bed.ron")).expect("builds");
    assert_eq!(g.len(), 320);
    assert_eq!(domain.periodic, [true, true, false]);
    // Atom 1 of bed.data: `1 2 0.009455713748931885 2600 0.006443021223132043 ...`.
    let text = std::fs::read_to_string(fixtures().join("bed.data")).unwrap();
    let atoms = text.split("Atoms # sphere").nth(1).unwrap().split("Velocities").next().unwrap();
    let mut fixed = 0;
    let mut checked = 0;
    for line in atoms.lines().filter(|l| !l.trim().is_empty()) {
        let t: Vec<f64> = line.split_whitespace().map(|x| x.parse().unwrap()).collect();
        let k = esker_tests::index_of(&g, t[0] as u32 - 1);
        assert_eq!(g.radius[k], 0.5 * t[2]);
        let mass = t[3] * std::f64::consts::PI * t[2].powi(3) / 6.0;
        assert!((g.mass[k] - mass).abs() <= 1e-14 * mass, "mass {} vs ρπd³/6 = {mass}", g.mass[k]);
        assert_eq!(g.position[k], DVec3::new(t[4], t[5], t[6]));
        assert_eq!(g.flags[k].has(GrainFlags::FIXED), t[1] == 2.0, "atom {}", t[0]);
        fixed += (t[1] == 2.0) as usize;
        checked += 1;
    }
    assert_eq!(checked, 320);
    assert_eq!(fixed, 64, "the frozen base is the bottom layer of 8 × 8");
}

/// Run → export (LAMMPS data and CSV) → read back as `LammpsData` / `Csv` gives the
/// same grains bit for bit, moving ones included (velocities and spins after a run).
#[test]
fn export_then_import_gives_the_same_grains_bit_for_bit() {
    let dir = scratch("round-trip");
    let r = run(&fixtures().join("lammps-bed.ron"), &["stages[0].duration=0.004", "stages[1].duration=0.004"]);
    let g = &r.world.grains;
    assert!(g.velocity.iter().any(|v| v.length() > 1e-6) && g.angular_velocity.iter().any(|w| w.length() > 1e-6));
    let mut data = Vec::new();
    esker_core::interop::write_lammps_data(&r.world, "the round-trip test", &mut data).unwrap();
    std::fs::write(dir.join("state.data"), &data).unwrap();
    let mut csv = Vec::new();
    esker_core::interop::write_csv(&r.world, &mut csv).unwrap();
    std::fs::write(dir.join("state.csv"), &csv).unwrap();
    for (name, source) in [
        ("from-data", r#"LammpsData((file: "state.data", fixed_types: [2]))"#),
        ("from-csv", r#"Csv("state.csv")"#),
    ] {
        let p = bed_scenario(&dir, name, source, 0.0, r#"(name: "load", duration: 0.001)"#);
        let (back, _) = built_grains(&p).expect("builds");
        assert_same_grains(g, &back, name);
    }
    // The CSV carries the contact count and the fixed flag per grain.
    let csv = String::from_utf8(csv).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let contacts: Vec<u32> = csv.lines().skip(1).map(|l| l.split(',').nth(col("contacts")).unwrap().parse().unwrap()).collect();
    // Against every pair (minimum image across the periodic x and y) and the walls.
    let d = &r.world.domain;
    let order = {
        let mut o: Vec<usize> = (0..g.len()).collect();
        o.sort_by_key(|&k| g.id[k]);
        o
    };
    let mut expected = vec![0u32; g.len()];
    for (a, &i) in order.iter().enumerate() {
        for &j in &order {
            if i != j && d.min_image(g.position[j] - g.position[i]).length() < g.radius[i] + g.radius[j] {
                expected[a] += 1;
            }
        }
        expected[a] += r.world.walls.walls.iter().filter(|w| w.distance(g.position[i]) < g.radius[i]).count() as u32;
    }
    assert_eq!(contacts, expected);
    assert!(contacts.iter().sum::<u32>() > 100, "a bed with hardly any contacts: not a test");
    assert_eq!(csv.lines().skip(1).filter(|l| l.split(',').nth(col("fixed")) == Some("1")).count(), 64);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Checks that loading (and building) `source` with `file` holding `content` fails with
/// a message containing every one of `expected`.
fn refused(name: &str, file: &str, content: &str, source: &str, expected: &[&str]) {
    let dir = scratch(name);
    std::fs::write(dir.join(file), content).unwrap();
    let p = bed_scenario(&dir, name, source, 0.0, r#"(name: "load", duration: 0.001)"#);
    let e = match built_grains(&p) {
        Ok(_) => panic!("{name}: accepted"),
        Err(e) => e,
    };
    for x in expected {
        assert!(e.contains(x), "{name}: `{x}` not in: {e}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_csv_tables_are_refused_with_file_line_and_column() {
    let good = "x,y,z,radius\n0.05,0.05,0.05,0.005\n";
    refused("csv-number", "g.csv", &format!("{good}0.05,0.05,0.07,abc\n"), r#"Csv("g.csv")"#, &["g.csv:3: column `radius`: `abc` is not a number"]);
    refused("csv-negative", "g.csv", &format!("{good}0.05,0.05,0.07,-1\n"), r#"Csv("g.csv")"#, &["g.csv:3: column `radius`: -1 m must be positive"]);
    refused("csv-fields", "g.csv", &format!("{good}0.05,0.05\n"), r#"Csv("g.csv")"#, &["g.csv:3: 2 fields, but the header names 4 columns"]);
    refused("csv-unknown", "g.csv", "x,y,z,radius,densty\n", r#"Csv("g.csv")"#, &["g.csv:1: header: unknown column `densty`"]);
    refused("csv-no-radius", "g.csv", "x,y,z\n1,2,3\n", r#"Csv("g.csv")"#, &["g.csv:1: header: a `radius` (or `diameter`) column is required"]);
    refused("csv-no-header", "g.csv", "0.05,0.05,0.05,0.005\n", r#"Csv("g.csv")"#, &["g.csv:1:", "must be a header"]);
    refused("csv-fixed", "g.csv", "x,y,z,radius,fixed\n0.05,0.05,0.05,0.005,yes\n", r#"Csv("g.csv")"#, &["g.csv:2: column `fixed`: `yes` is not 0, 1"]);
    refused("csv-nan", "g.csv", &format!("{good}0.05,NaN,0.07,0.005\n"), r#"Csv("g.csv")"#, &["g.csv:3: column `y`: `NaN` is not a finite number"]);
    refused("csv-ids", "g.csv", "id,x,y,z,radius\n4,0.05,0.05,0.05,0.005\n4,0.05,0.05,0.07,0.005\n", r#"Csv("g.csv")"#, &["g.csv:3: grain id 4 is used twice (lines 2 and 3)"]);
    refused("csv-outside", "g.csv", &format!("{good}0.05,0.05,0.5,0.005\n"), r#"Csv("g.csv")"#, &["g.csv:3: column `z`", "outside the scenario's `domain`"]);
    refused("csv-missing", "other.csv", good, r#"Csv("g.csv")"#, &["cannot read", "g.csv"]);
    refused("csv-empty", "g.csv", "# nothing\n\n", r#"Csv("g.csv")"#, &["g.csv: empty"]);
}

#[test]
fn bad_lammps_data_files_are_refused_with_file_line_and_column() {
    let head = "title\n\n2 atoms\n1 atom types\n\n0 0.1 xlo xhi\n0 0.1 ylo yhi\n0 0.3 zlo zhi\n\n";
    let src = r#"LammpsData("b.data")"#;
    let ok_atoms = "Atoms # sphere\n\n1 1 0.01 2600 0.05 0.05 0.05\n2 1 0.01 2600 0.05 0.05 0.07\n";
    refused("data-style", "b.data", &format!("{head}Atoms # atomic\n\n1 1 0.05 0.05 0.05\n"), src, &["b.data:10:", "atom_style `atomic`"]);
    refused("data-number", "b.data", &format!("{head}Atoms\n\n1 1 0.01 2600 0.05 0.05 0.05\n2 1 0.01 2600 0.05 zz 0.07\n"), src, &["b.data:13: Atoms: column `y`: `zz` is not a number"]);
    refused("data-columns", "b.data", &format!("{head}Atoms\n\n1 1 0.01 2600 0.05 0.05\n"), src, &["b.data:12:", "expected 7 columns", "found 6"]);
    refused("data-point", "b.data", &format!("{head}Atoms\n\n1 1 0 2600 0.05 0.05 0.05\n"), src, &["b.data:12: Atoms: column `diameter`: 0 (a point particle)"]);
    refused("data-count", "b.data", &format!("{head}Atoms\n\n1 1 0.01 2600 0.05 0.05 0.05\n"), src, &["b.data:3: the header declares 2 atoms, the `Atoms` section lists 1"]);
    refused("data-type", "b.data", &format!("{head}Atoms\n\n1 3 0.01 2600 0.05 0.05 0.05\n2 1 0.01 2600 0.05 0.05 0.07\n"), src, &["b.data:12: Atoms: column `type`: type 3"]);
    refused("data-box", "b.data", &format!("{head}Atoms\n\n1 1 0.01 2600 0.05 0.05 0.05\n2 1 0.01 2600 0.05 0.05 0.7\n"), src, &["b.data:13:", "column `z`", "outside"]);
    refused("data-triclinic", "b.data", &format!("{head}0 0 0 xy xz yz\n{ok_atoms}"), src, &["b.data:10:", "triclinic"]);
    refused("data-velocity", "b.data", &format!("{head}{ok_atoms}\nVelocities\n\n7 0 0 0 0 0 0\n"), src, &["b.data:17: Velocities: column `id`: no atom 7"]);
    refused("data-duplicate", "b.data", &format!("{head}Atoms\n\n1 1 0.01 2600 0.05 0.05 0.05\n1 1 0.01 2600 0.05 0.05 0.07\n"), src, &["b.data:13: grain id 1 is used twice"]);
    refused("data-no-atoms", "b.data", head, src, &["b.data: no `Atoms` section"]);
    // A file that never ends a line (here /dev/zero) is refused after a bounded read.
    if Path::new("/dev/zero").exists() {
        let dir = scratch("data-zero");
        let p = bed_scenario(&dir, "zero", r#"LammpsData("/dev/zero")"#, 0.0, r#"(name: "load", duration: 0.001)"#);
        let e = built_grains(&p).err().expect("refused");
        assert!(e.contains("/dev/zero:1: a line longer than 64 kB"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// `Explicit` grains take ω, their own density and a type; an unknown field is named
/// with the space before `in` (ron writes "`x`in `GrainSpec`").
#[test]
fn explicit_grains_take_angular_velocity_density_type_and_fixed() {
    let dir = scratch("explicit");
    let p = bed_scenario(
        &dir,
        "explicit",
        r#"Explicit((density: 2000.0, grains: [
            (position: (0.05, 0.05, 0.05), radius: 0.005, angular_velocity: (0.0, 0.0, 3.0), type: 2, fixed: true),
            (position: (0.05, 0.05, 0.07), radius: 0.005, velocity: (0.1, 0.0, 0.0), density: Some(2600.0)),
        ]))"#,
        0.0,
        r#"(name: "load", duration: 0.001)"#,
    );
    let (g, _) = built_grains(&p).expect("builds");
    let (a, b) = (esker_tests::index_of(&g, 0), esker_tests::index_of(&g, 1));
    let volume = 4.0 / 3.0 * std::f64::consts::PI * 0.005f64.powi(3);
    assert_eq!(g.angular_velocity[a], DVec3::new(0.0, 0.0, 3.0));
    assert!(g.flags[a].has(GrainFlags::FIXED));
    assert!((g.mass[a] / volume - 2000.0).abs() < 1e-9 && (g.mass[b] / volume - 2600.0).abs() < 1e-9);
    assert_eq!(g.velocity[b], DVec3::new(0.1, 0.0, 0.0));
    let text = std::fs::read_to_string(&p).unwrap().replace("type: 2,", "typ: 2,");
    std::fs::write(&p, text).unwrap();
    let e = load(&p, &[]).err().expect("refused");
    assert!(e.contains("Unexpected field named `typ` in `GrainSpec`"), "{e}");
    let text = std::fs::read_to_string(&p).unwrap().replace("typ: 2,", "type: 0,");
    std::fs::write(&p, text).unwrap();
    let e = load(&p, &[]).err().expect("refused");
    assert!(e.contains("grains.grains[0].type") && e.contains("type 0"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The default stiffness is exactly π E (r_i + r_j)/4 (wall π E r/2), `HalfSum` twice
/// that, a constant `normal_stiffness` the same for every pair and wall, a constant
/// `tangential_stiffness` beside either (k_t = k_n bit for bit without it).
#[test]
fn stiffness_options_give_the_stiffness_they_name() {
    let e = 7e8;
    let law = HookeanCoulomb::new(HookeanCoulombParams::default());
    for (ri, rj) in [(0.008, 0.012), (0.01, 0.01), (0.0123456, 0.0099)] {
        assert_eq!(law.pair_stiffness(ri, rj).to_bits(), (std::f64::consts::PI * e / 4.0 * (ri + rj)).to_bits());
        assert_eq!(law.wall_stiffness(ri).to_bits(), (2.0 * (std::f64::consts::PI * e / 4.0) * ri).to_bits());
    }
    let half = HookeanCoulomb::new(HookeanCoulombParams { modulus_convention: ModulusConvention::HalfSum, ..Default::default() });
    assert_eq!(half.pair_stiffness(0.01, 0.01), 2.0 * law.pair_stiffness(0.01, 0.01));
    assert_eq!(half.wall_stiffness(0.01), 2.0 * law.wall_stiffness(0.01));
    let k = 1.1e6;
    let constant = HookeanCoulomb::new(HookeanCoulombParams { normal_stiffness: Some(k), ..Default::default() });
    assert_eq!(constant.pair_stiffness(0.004, 0.012), k);
    assert_eq!(constant.wall_stiffness(0.02), k);
    // LAMMPS's `kt NULL` (2/7 k_n) and a constant k_t beside an E-derived k_n.
    let kt = 2.0 / 7.0 * k;
    let lammps = HookeanCoulombParams { normal_stiffness: Some(k), tangential_stiffness: Some(kt), ..Default::default() };
    assert!(lammps.validate().is_empty(), "{:?}", lammps.validate());
    let law = HookeanCoulomb::new(lammps);
    assert_eq!((law.pair_stiffness(0.004, 0.012), law.pair_tangential_stiffness(0.004, 0.012)), (k, kt));
    let derived = HookeanCoulomb::new(HookeanCoulombParams { tangential_stiffness: Some(kt), ..Default::default() });
    assert_eq!(derived.pair_tangential_stiffness(0.01, 0.01), kt);
    assert_eq!(derived.pair_stiffness(0.01, 0.01), std::f64::consts::PI * 7e8 / 4.0 * 0.02);
    // Without it, k_t is k_n pair by pair.
    assert_eq!(constant.pair_tangential_stiffness(0.004, 0.012), k);
    let e_law = HookeanCoulomb::new(HookeanCoulombParams::default());
    assert_eq!(e_law.pair_tangential_stiffness(0.008, 0.011).to_bits(), e_law.pair_stiffness(0.008, 0.011).to_bits());
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let errs = HookeanCoulombParams { tangential_stiffness: Some(bad), ..Default::default() }.validate();
        assert!(errs.iter().any(|e| e.field == "tangential_stiffness" && e.message.contains("must be positive")), "{bad}: {errs:?}");
    }
    assert!(!HookeanCoulombParams { normal_stiffness: Some(-1.0), ..Default::default() }.validate().is_empty());
}

/// The tangential spring takes k_t: two grains at a fixed overlap δ sheared at v_t for
/// N steps carry f_t = −k_t N v_t Δt while it stays below μ f_n, and once sliding the
/// force is μ f_n with the spring reset to μ f_n / k_t; the normal force stays k_n δ.
#[test]
fn the_tangential_spring_takes_k_t() {
    use esker_core::plugin::{PairInput, PairLaw};
    let (kn, r, overlap, vt, dt) = (1.1e6, 0.01, 1e-5, 1e-3, 1e-6);
    for kt in [2.0 / 7.0 * kn, kn, 3.0 * kn] {
        // μ large enough that 200 steps stay elastic, then small enough to slide.
        for (mu, steps) in [(10.0, 200), (0.05, 200)] {
            let law = HookeanCoulomb::new(HookeanCoulombParams {
                normal_stiffness: Some(kn),
                tangential_stiffness: Some(kt),
                friction: mu,
                ..Default::default()
            });
            let input = PairInput {
                d: DVec3::new(2.0 * r - overlap, 0.0, 0.0),
                ri: r,
                rj: r,
                vi: DVec3::new(0.0, vt, 0.0),
                vj: DVec3::ZERO,
                wi: DVec3::ZERO,
                wj: DVec3::ZERO,
                mi: 1e-2,
                mj: 1e-2,
            };
            let mut spring = DVec3::ZERO;
            let mut f = law.pair(dt, &input, &mut spring);
            for _ in 1..steps {
                f = law.pair(dt, &input, &mut spring);
            }
            let fn_expected = kn * overlap;
            assert!((f.normal_force - fn_expected).abs() < 1e-9 * fn_expected, "k_t {kt}: f_n {}", f.normal_force);
            let elastic = kt * steps as f64 * vt * dt;
            let cap = mu * fn_expected;
            let rel = |a: f64, b: f64| (a - b).abs() / b.abs();
            if elastic < cap {
                assert!(rel(-f.force.y, elastic) < 1e-9, "k_t {kt}, μ {mu}: f_t {} against k_t N v Δt = {elastic}", -f.force.y);
                assert!(rel(spring.y, steps as f64 * vt * dt) < 1e-9, "spring {}", spring.y);
            } else {
                assert!(rel(-f.force.y, cap) < 1e-9, "k_t {kt}, μ {mu}: sliding f_t {} against μ f_n = {cap}", -f.force.y);
                assert!(rel(spring.y, cap / kt) < 1e-9, "k_t {kt}: sliding spring {} against μ f_n / k_t = {}", spring.y, cap / kt);
            }
            assert!(f.force.z.abs() < 1e-15 && (f.force.x + fn_expected).abs() < 1e-9 * fn_expected, "{:?}", f.force);
        }
    }
}

/// A head-on collision under a constant k_n lasts π √(m_eff / k_n), the analytic
/// duration of a linear contact (independent of the radii, unlike the modulus form).
#[test]
fn a_constant_stiffness_collision_lasts_pi_sqrt_m_eff_over_k() {
    let (r, rho, k, v0) = (0.005, 2600.0, 1.1e6, 0.05);
    let mut g = GrainSet::new();
    g.push(DVec3::new(0.1, 0.1, 0.1), r, rho);
    g.push(DVec3::new(0.1 + 1.5 * r + 1e-5, 0.1, 0.1), 0.5 * r, rho);
    g.velocity[0] = DVec3::new(v0, 0.0, 0.0);
    g.velocity[1] = DVec3::new(-v0, 0.0, 0.0);
    let m_eff = g.mass[0] * g.mass[1] / (g.mass[0] + g.mass[1]);
    let params = esker_core::scenario::IntegrationParameters { safety_factor: 0.002, ..Default::default() };
    let law = HookeanCoulombParams { normal_stiffness: Some(k), ..Default::default() };
    let mut s = esker_tests::scene(g, esker_tests::open_box(DVec3::ZERO, DVec3::splat(0.3)), law, vec![], params);
    let (mut steps, mut touched) = (0u64, false);
    for _ in 0..400_000 {
        s.step().unwrap();
        let g = &s.world.grains;
        let (a, b) = (esker_tests::index_of(g, 0), esker_tests::index_of(g, 1));
        if (g.position[b] - g.position[a]).length() < 1.5 * r {
            steps += 1;
            touched = true;
        } else if touched {
            break;
        }
    }
    let measured = steps as f64 * s.world.dt;
    let expected = std::f64::consts::PI * (m_eff / k).sqrt();
    assert!(((measured - expected) / expected).abs() < 0.01, "contact {measured:e} s vs π√(m_eff/k) = {expected:e} s");
}

/// The ice wall put on the compacted LAMMPS bed under a step load of N = 10 kPa:
/// undamped it overshoots to about 1.8 N and rings; with `damping: 3000.0` N s/m it
/// never exceeds N by more than 2 % and lies within 1 % of N from 30 ms on. Without
/// damping the old wall is kept bit for bit (an explicit `damping: 0.0` is the default).
#[test]
fn a_damped_ice_wall_settles_to_n_without_ringing() {
    let dir = scratch("damper");
    // Compact the LAMMPS bed under the undamped wall, export it, and load it again.
    let r = run(&fixtures().join("lammps-bed.ron"), &["modules.ice-wall.damping=0", "stages[1].duration=0.1"]);
    let mut data = Vec::new();
    esker_core::interop::write_lammps_data(&r.world, "the damper test", &mut data).unwrap();
    std::fs::write(dir.join("compacted.data"), &data).unwrap();
    let source = r#"LammpsData((file: "compacted.data", fixed_types: [2]))"#;
    let stages = r#"(name: "load", duration: 0.04)"#;
    let n = 10e3;
    let undamped = run(&bed_scenario(&dir, "undamped", source, 0.0, stages), &[]);
    let damped = run(&bed_scenario(&dir, "damped", source, 3000.0, stages), &[]);
    let s0 = undamped.series("wall_stress", "load");
    let s1 = damped.series("wall_stress", "load");
    let peak = |s: &[(f64, f64)]| s.iter().map(|x| x.1).fold(0.0, f64::max);
    assert!(peak(&s0) > 1.4 * n, "the undamped wall should overshoot (peak {} Pa): not a test of the damper", peak(&s0));
    assert!(peak(&s1) < 1.02 * n, "the damped wall overshot to {} Pa", peak(&s1));
    let late: Vec<f64> = s1.iter().filter(|x| x.0 >= 0.03).map(|x| x.1).collect();
    assert!(late.len() > 20);
    for v in &late {
        assert!(((v - n) / n).abs() < 0.01, "damped wall stress {v} Pa after 30 ms, not within 1 % of {n}");
    }
    let mean = late.iter().sum::<f64>() / late.len() as f64;
    assert!(((mean - n) / n).abs() < 0.003, "damped wall stress {mean} Pa on average after 30 ms");
    // Default and explicit zero damping are the same wall, bit for bit.
    let text = std::fs::read_to_string(dir.join("undamped.ron")).unwrap().replace(", damping: 0.0", "");
    std::fs::write(dir.join("default.ron"), text).unwrap();
    let default = run(&dir.join("default.ron"), &[]);
    let bits = |r: &Run| r.series("wall_stress", "load").iter().map(|x| x.1.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&default), bits(&undamped));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Where LAMMPS is installed (`lmp`, Debian's `lammps` package): a data file LAMMPS
/// writes is read, the scene runs and is exported, and LAMMPS reads the export back
/// with every atom. Skipped without `lmp`.
#[test]
fn lammps_writes_esker_reads_esker_writes_lammps_reads() {
    let lmp = ["lmp", "lmp_serial", "lmp_stable"].into_iter().find(|b| {
        std::process::Command::new(b).arg("-h").stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null()).status().is_ok()
    });
    let Some(lmp) = lmp else {
        eprintln!("skipped: no LAMMPS binary (lmp) on PATH");
        return;
    };
    let dir = scratch("lammps");
    let script = "units si\natom_style sphere\nboundary p p f\nregion box block 0 0.1 0 0.1 0 0.3 units box\ncreate_box 2 box\n\
                  lattice sc 0.0125 origin 0.5 0.5 0.5\nregion src block 0 0.1 0 0.1 0 0.05 units box\ncreate_atoms 1 region src\n\
                  set type 1 diameter 0.01\nset type 1 density 2500\nvelocity all create 1e-3 4 loop geom\nwrite_data made.data\n";
    std::fs::write(dir.join("in.make"), script).unwrap();
    let ok = std::process::Command::new(lmp).args(["-in", "in.make", "-log", "none", "-screen", "none"]).current_dir(&dir).status();
    assert!(ok.is_ok_and(|s| s.success()), "LAMMPS failed to write the data file");
    let p = bed_scenario(&dir, "made", r#"LammpsData("made.data")"#, 0.0, r#"(name: "load", duration: 0.003)"#);
    let r = run(&p, &[]);
    assert_eq!(r.world.grains.len(), 256);
    assert!((r.world.grains.mass[0] - 2500.0 * std::f64::consts::PI * 1e-6 / 6.0).abs() < 1e-15);
    let mut data = Vec::new();
    esker_core::interop::write_lammps_data(&r.world, "the LAMMPS test", &mut data).unwrap();
    std::fs::write(dir.join("back.data"), &data).unwrap();
    let script = "units si\natom_style sphere\nboundary p p f\nread_data back.data\nrun 0\nprint \"ATOMS $(count(all))\"\nwrite_data again.data\n";
    std::fs::write(dir.join("in.read"), script).unwrap();
    let out = std::process::Command::new(lmp).args(["-in", "in.read", "-log", "none"]).current_dir(&dir).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success() && stdout.contains("ATOMS 256"), "LAMMPS did not read the export back:\n{stdout}");
    // And what LAMMPS writes of it reads back in esker as the same positions and radii.
    let p = bed_scenario(&dir, "again", r#"LammpsData("again.data")"#, 0.0, r#"(name: "load", duration: 0.001)"#);
    let (again, _) = built_grains(&p).expect("builds");
    let g = &r.world.grains;
    for k in 0..g.len() {
        let j = esker_tests::index_of(&again, g.id[k]);
        assert!((again.position[j] - g.position[k]).length() < 1e-12 && again.radius[j] == g.radius[k], "grain {}", g.id[k]);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// LAMMPS's `gamma_n` and `gamma_t` (1/s): `normal_damping_rate` and
/// `tangential_damping_rate` make each pair's dashpots γ m_eff and γ_t m_eff, so a pair
/// of unequal grains damps with its reduced mass. Checked on one step of a pair that
/// approaches at v_n and slides at v_t from a zero spring: f_n = k δ + γ m_eff v_n and
/// f_t = −k_t v_t Δt − γ_t m_eff v_t.
#[test]
fn the_damping_rates_scale_with_the_reduced_mass() {
    use esker_core::plugin::{PairInput, PairLaw};
    let (kn, r, overlap, vn, vt, dt, gn, gt) = (1.1e6, 0.01, 1e-5, 0.02, 1e-3, 1e-6, 80.0, 40.0);
    for (mi, mj) in [(1e-2, 1e-2), (8e-3, 1e-3), (3e-2, 5e-3)] {
        let law = HookeanCoulomb::new(HookeanCoulombParams {
            normal_stiffness: Some(kn),
            normal_damping_rate: Some(gn),
            tangential_damping_rate: Some(gt),
            friction: 10.0,
            ..Default::default()
        });
        let input = PairInput {
            d: DVec3::new(2.0 * r - overlap, 0.0, 0.0),
            ri: r,
            rj: r,
            vi: DVec3::new(vn, vt, 0.0),
            vj: DVec3::ZERO,
            wi: DVec3::ZERO,
            wj: DVec3::ZERO,
            mi,
            mj,
        };
        let mut spring = DVec3::ZERO;
        let f = law.pair(dt, &input, &mut spring);
        let m_eff = mi * mj / (mi + mj);
        let fn_expected = kn * overlap + gn * m_eff * vn;
        let ft_expected = kn * vt * dt + gt * m_eff * vt;
        let rel = |a: f64, b: f64| (a - b).abs() / b.abs();
        assert!(rel(f.normal_force, fn_expected) < 1e-12, "m {mi}, {mj}: f_n {} against {fn_expected}", f.normal_force);
        assert!(rel(-f.force.y, ft_expected) < 1e-12, "m {mi}, {mj}: f_t {} against {ft_expected}", -f.force.y);
    }
    // Both forms of one dashpot, or a rate beside restitution, are refused.
    use esker_core::plugin::PluginConfig;
    let errs = HookeanCoulombParams { tangential_damping_rate: Some(1.0), tangential_damping: 0.1, ..Default::default() }.validate();
    assert!(errs.iter().any(|e| e.field == "tangential_damping_rate" && e.message.contains("give one")), "{errs:?}");
    let errs = HookeanCoulombParams { normal_damping_rate: Some(1.0), restitution: Some(0.5), ..Default::default() }.validate();
    assert!(errs.iter().any(|e| e.field == "normal_damping_rate"), "{errs:?}");
    let errs = HookeanCoulombParams { normal_damping_rate: Some(-1.0), ..Default::default() }.validate();
    assert!(errs.iter().any(|e| e.field == "normal_damping_rate" && e.message.contains("≥ 0")), "{errs:?}");
}

/// CSV tables are split by the `csv` crate: a quoted header field or value reads as its
/// text, CRLF ends, blank and comment lines are skipped with the lines after them still
/// named right (also after a quoted value that holds a newline), and the guards of the
/// line reader stay: a line over 64 kB and a line that is not UTF-8 are refused by line.
#[test]
fn csv_tables_take_quoted_fields_and_refuse_a_line_over_64_kb() {
    let dir = scratch("csv-quoted");
    let table = "# by hand\r\n\"X\", \"y\",\"z\" ,\"radius\"\r\n\r\n  # after spaces\n0.05,\"0.05\",0.05,0.005\n\n0.05,0.05,0.07,0.004";
    std::fs::write(dir.join("q.csv"), table).unwrap();
    let p = bed_scenario(&dir, "quoted", r#"Csv("q.csv")"#, 0.0, r#"(name: "load", duration: 0.001)"#);
    let (g, _) = built_grains(&p).expect("builds");
    assert_eq!(g.len(), 2);
    assert_eq!(g.radius[esker_tests::index_of(&g, 1)], 0.004);
    assert_eq!(g.position[esker_tests::index_of(&g, 0)], DVec3::new(0.05, 0.05, 0.05));
    let _ = std::fs::remove_dir_all(&dir);
    let src = r#"Csv("g.csv")"#;
    refused("csv-after-comments", "g.csv", "x,y,z,radius\n# one\n\n   \n0.05,0.05,0.05,abc\n", src, &["g.csv:5: column `radius`: `abc` is not a number"]);
    refused("csv-crlf", "g.csv", "x,y,z,radius\r\n\r\n0.05,0.05,0.05,0.005\r\n0.05,0.05,0.07,-1\r\n", src, &["g.csv:4: column `radius`: -1 m must be positive"]);
    refused("csv-quoted-newline", "g.csv", "x,y,z,radius\n\"0.05\n\",0.05,0.05,0.005\n0.05,0.05\n", src, &["g.csv:4: 2 fields, but the header names 4 columns"]);
    refused("csv-quoted-header", "g.csv", "\"x\",\"y\",\"z\",\"radius\",\"densty\"\n", src, &["g.csv:1: header: unknown column `densty`"]);
    let long = format!("x,y,z,radius\n0.05,0.05,0.05,0.005\n{}\n", "1".repeat(70_000));
    refused("csv-long-line", "g.csv", &long, src, &["g.csv:3: a line longer than 64 kB"]);
    let dir = scratch("csv-utf8");
    std::fs::write(dir.join("u.csv"), b"x,y,z,radius\n0.05,0.05,\xff0.05,0.005\n").unwrap();
    let p = bed_scenario(&dir, "utf8", r#"Csv("u.csv")"#, 0.0, r#"(name: "load", duration: 0.001)"#);
    let e = built_grains(&p).err().expect("refused");
    assert!(e.contains("u.csv:2: not UTF-8 text (byte 11 of the line)"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
