//! Hard grain scenes that must stay numerically stable (issue 8), and the guards that
//! stop a scene that cannot be: each test runs a small scene from tests/scenarios/hard/
//! through the runner and checks that it finishes (or stops with an error that names the
//! cause and the fix), that no observable becomes NaN or infinite, that the kinetic energy
//! stays below the energy the scene can release, that no grain leaves the box, and that
//! the ice wall's stress settles in a stated band of N.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use esker_core::build::build_model;
use esker_core::dem::DemScene;
use esker_core::runner::{Executor, Observer, RunInfo, RunOutcome, RunStatus, Sample};

fn hard(file: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join("hard").join(file)
}

#[derive(Default)]
struct Record {
    names: Vec<String>,
    samples: Vec<(f64, Vec<f64>)>,
}

struct Recorder(Arc<Mutex<Record>>);

impl Observer for Recorder {
    fn on_start(&mut self, info: &RunInfo) -> std::io::Result<()> {
        self.0.lock().unwrap().names = info.observables.iter().map(|o| o.name.clone()).collect();
        Ok(())
    }
    fn on_sample(&mut self, s: &Sample<'_>) -> std::io::Result<()> {
        self.0.lock().unwrap().samples.push((s.time, s.values.to_vec()));
        Ok(())
    }
}

struct Run {
    outcome: RunOutcome,
    record: Record,
    /// Energy scale the scene can release: potential energy of the grains over the box
    /// height, the ice wall's work over it, and the elastic energy of the initial
    /// overlaps (bounded by max_overlap · r at every contact).
    energy_bound: f64,
    /// Final positions inside the box (with one radius of margin).
    inside: bool,
    all_finite: bool,
    dt: f64,
    stable_dt: f64,
}

impl Run {
    fn series(&self, name: &str) -> Vec<(f64, f64)> {
        let c = self.record.names.iter().position(|n| n == name).unwrap_or_else(|| panic!("no observable {name}"));
        self.record.samples.iter().map(|(t, v)| (*t, v[c])).filter(|p| !p.1.is_nan()).collect()
    }
    fn error(&self) -> Option<&str> {
        match &self.outcome.status {
            RunStatus::Failed(e) => Some(e),
            _ => None,
        }
    }
}

fn run(file: &str, sets: &[&str]) -> Run {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let loaded = esker_core::scenario::load(&hard(file), &esker_tests::registry(), &sets).expect("loads");
    let model = build_model(&loaded).expect("builds");
    let (energy_bound, dt0) = {
        let scene = model.as_any().and_then(|a| a.downcast_ref::<DemScene>()).expect("a grain scene");
        let g = &scene.world.grains;
        let d = &scene.world.domain;
        let h = d.hi.z - d.lo.z;
        let area = (d.hi.x - d.lo.x) * (d.hi.y - d.lo.y);
        let n_max = sets
            .iter()
            .find_map(|s| s.strip_prefix("modules.ice-wall.normal_stress="))
            .map(|v| v.parse::<f64>().unwrap())
            .unwrap_or(10e3);
        let mass: f64 = g.mass.iter().sum();
        let e = 7e10f64; // an upper bound of every E used here
        let r_max = g.radius.iter().cloned().fold(0.0, f64::max);
        let k = std::f64::consts::PI * e * r_max / 2.0;
        let elastic = 6.0 * g.len() as f64 * 0.5 * k * (0.2 * r_max).powi(2);
        (mass * 9.81 * h + n_max * area * h + elastic, scene.stable_time_step())
    };
    let record = Arc::new(Mutex::new(Record::default()));
    let mut ex = Executor::new(model, loaded.scenario.clone(), None);
    ex.observe(Box::new(Recorder(record.clone())));
    let outcome = ex.run();
    let scene = ex.model().as_any().and_then(|a| a.downcast_ref::<DemScene>()).expect("a grain scene");
    let g = &scene.world.grains;
    let d = &scene.world.domain;
    let inside = (0..g.len()).all(|i| d.contains(g.position[i], g.radius[i]));
    let all_finite = g.position.iter().chain(g.velocity.iter()).all(|v| v.is_finite());
    let record = std::mem::take(&mut *record.lock().unwrap());
    let dt = scene.world.dt;
    Run { outcome, record, energy_bound, inside, all_finite, dt, stable_dt: dt0 }
}

/// The checks every hard case that must stay stable passes.
fn assert_stable(name: &str, r: &Run) {
    assert_eq!(r.outcome.status, RunStatus::Completed, "{name}: {:?}", r.outcome.status);
    assert!(r.all_finite, "{name}: non-finite grain state");
    for (t, v) in &r.record.samples {
        for (k, x) in v.iter().enumerate() {
            assert!(!x.is_infinite(), "{name}: {} infinite at t = {t}", r.record.names[k]);
        }
    }
    for name_obs in ["kinetic_energy", "mean_displacement", "max_overlap", "contacts"] {
        let s = r.series(name_obs);
        assert!(!s.is_empty() && s.iter().all(|p| p.1.is_finite()), "{name}: {name_obs} not finite");
    }
    let ke = r.series("kinetic_energy").iter().map(|p| p.1).fold(0.0, f64::max);
    assert!(ke < r.energy_bound, "{name}: kinetic energy {ke:.3e} J above the releasable {:.3e} J", r.energy_bound);
    assert!(r.inside, "{name}: a grain left the box");
    let ov = r.series("max_overlap").iter().map(|p| p.1).fold(0.0, f64::max);
    assert!(ov < 0.5, "{name}: overlap {ov} reached the guard");
}

/// Mean of `wall_stress` over the last `window` s, checked in [lo, hi] · N.
fn assert_wall_band(name: &str, r: &Run, n: f64, window: f64, lo: f64, hi: f64) {
    let s = r.series("wall_stress");
    let t_end = s.last().unwrap().0;
    let w: Vec<f64> = s.iter().filter(|p| p.0 >= t_end - window).map(|p| p.1).collect();
    let mean = w.iter().sum::<f64>() / w.len() as f64;
    eprintln!("{name}: wall stress {mean:.4e} Pa over the last {window} s (N = {n:e})");
    assert!(mean >= lo * n && mean <= hi * n, "{name}: wall stress {mean:.4e} Pa outside [{lo}, {hi}] N = [{}, {}]", lo * n, hi * n);
    let peak = s.iter().map(|p| p.1.abs()).fold(0.0, f64::max);
    assert!(peak.is_finite() && peak < 20.0 * n, "{name}: wall stress peaked at {peak:.3e} Pa");
}

#[test]
fn high_normal_stress_40_and_100_kpa() {
    for n in [40e3, 100e3] {
        let set = format!("modules.ice-wall.normal_stress={n:e}");
        let r = run("box.ron", &[&set]);
        assert_stable(&format!("N = {n:e}"), &r);
        assert_wall_band(&format!("N = {n:e}"), &r, n, 0.05, 0.8, 1.2);
    }
}

#[test]
fn initial_overlaps_of_20_percent_of_the_radius() {
    let r = run("overlapping.ron", &[]);
    // The overlaps are measured at the first step (the sample at t = 0 precedes it).
    let ov0 = r.series("max_overlap").iter().take(3).map(|p| p.1).fold(0.0, f64::max);
    eprintln!("initial max overlap {ov0}");
    assert!(ov0 > 0.05 && ov0 <= 0.2 + 1e-9, "the packing starts with overlaps up to 20 % (got {ov0})");
    assert_stable("20 % overlaps", &r);
    assert_wall_band("20 % overlaps", &r, 10e3, 0.03, 0.7, 1.3);
}

#[test]
fn safety_factor_near_the_stability_limit() {
    let r = run("box.ron", &["integration.safety_factor=0.3"]);
    assert_stable("ε = 0.3", &r);
    assert!((r.dt - 0.3 * r.stable_dt).abs() < 1e-12 * r.dt.max(1e-300), "Δt = ε sqrt(m/k)");
    assert_wall_band("ε = 0.3", &r, 10e3, 0.05, 0.8, 1.2);
}

#[test]
fn a_safety_factor_of_one_or_more_is_refused_with_a_clear_error() {
    for eps in ["1.0", "1.5"] {
        let set = format!("integration.safety_factor={eps}");
        let e = esker_core::scenario::load(&hard("box.ron"), &esker_tests::registry(), &[set])
            .err()
            .unwrap_or_else(|| panic!("ε = {eps} was accepted"))
            .to_string();
        assert!(e.contains("safety_factor") && e.contains("(0, 1)"), "ε = {eps}: {e}");
    }
}

#[test]
fn very_stiff_contacts_with_the_time_step_they_imply() {
    let r = run("box.ron", &["modules.hookean-coulomb.youngs_modulus=7e10", "stages[0].duration=0.004"]);
    assert_stable("E = 7e10", &r);
    // Eq 13: Δt = ε sqrt(m_min / k_max), k_max = π E r_max / 2: about 1.4e-7 s here.
    assert!((r.dt - 0.07 * r.stable_dt).abs() < 1e-12 * r.dt, "Δt {} vs ε·{}", r.dt, r.stable_dt);
    assert!(r.dt > 1.0e-7 && r.dt < 2.0e-7, "Δt = {:.3e} s", r.dt);
    let ov = r.series("max_overlap").iter().map(|p| p.1).fold(0.0, f64::max);
    assert!(ov < 0.01, "stiff contacts overlap little: {ov}");
}

#[test]
fn a_channel_with_no_grains_on_the_flank_and_a_single_grain_layer() {
    for (name, sets) in [("no flank", vec![]), ("single layer", vec!["grains.counts=[12, 3, 1]"])] {
        let r = run("bed-channel.ron", &sets);
        assert_stable(name, &r);
        assert_wall_band(name, &r, 10e3, 0.03, 0.7, 1.3);
        let w = r.series("channel_width");
        assert!(w.iter().all(|p| p.1.is_finite() && p.1 >= 0.0 && p.1 <= 2.0 * 0.3024 + 1e-9), "{name}: W out of range");
    }
}

#[test]
fn strong_pressure_gradients_towards_the_channel() {
    for g in [-10e3f64, -40e3] {
        let set = format!("modules.channel-bc.gradient[0]={g:e}");
        let name = format!("dp/dx = {g:e} Pa/m");
        let r = run("wet-gradient.ron", &[&set]);
        match r.error() {
            // Liquefied grains may be flushed faster than the step allows: then the run
            // must stop with the cause and the fix, never produce garbage.
            Some(e) => {
                assert!(e.contains("numerical instability") && e.contains("safety_factor"), "{name}: unclear error: {e}");
                eprintln!("{name}: stopped: {e}");
            }
            None => {
                assert_stable(&name, &r);
                for obs in ["fluid_residual", "fluid_max_pressure", "fluid_max_gradient"] {
                    assert!(r.series(obs).iter().all(|p| p.1.is_finite()), "{name}: {obs} not finite");
                }
                let grad = r.series("fluid_max_gradient").last().unwrap().1;
                assert!(grad >= 0.5 * g.abs(), "{name}: the imposed gradient is felt ({grad} Pa/m)");
                assert_wall_band(&name, &r, 10e3, 0.03, 0.5, 1.5);
            }
        }
    }
}

// ---- guards: each scene below cannot be integrated; the run must stop with the cause
// and the fix. Each test fails if its guard in core/src/dem.rs is removed.

#[test]
fn guard_a_long_step_on_stiff_contacts_stops_with_the_overlap_or_motion_and_suggests_a_smaller_epsilon() {
    // ε = 0.9 with E = 7e10 Pa under N = 100 kPa: the dynamic wall and grains overshoot.
    let r = run(
        "box.ron",
        &["integration.safety_factor=0.9", "modules.hookean-coulomb.youngs_modulus=7e10", "modules.ice-wall.normal_stress=1e5", "grains.spacing=0.0241", "stages[0].duration=0.05"],
    );
    let e = r.error().unwrap_or_else(|| panic!("ε = 0.9 on stiff contacts ran to the end: {:?}", r.outcome.status));
    assert!(e.contains("numerical instability"), "{e}");
    assert!(e.contains("overlap") || e.contains("moved") || e.contains("non-finite") || e.contains("left the domain"), "names the cause: {e}");
    assert!(e.contains("safety_factor (ε)"), "suggests a smaller ε: {e}");
}

#[test]
fn guard_overlap_beyond_the_limit_stops_and_names_the_overlap() {
    // Very soft contacts (E = 2e5 Pa) under N = 100 kPa: the grains would pass through one
    // another. The overlap guard stops the run at 50 % of a radius.
    let r = run("box.ron", &["modules.hookean-coulomb.youngs_modulus=2e5", "modules.ice-wall.normal_stress=1e5"]);
    let e = r.error().unwrap_or_else(|| panic!("soft contacts under 100 kPa ran to the end"));
    assert!(e.contains("an overlap reached") && e.contains("limit 50 %"), "{e}");
    assert!(e.contains("raise youngs_modulus") && e.contains("safety_factor"), "{e}");
}

#[test]
fn guard_a_grain_moving_more_than_half_its_radius_in_one_step() {
    // One grain launched at 2 km/s: it crosses more than half its radius in one step.
    let r = run("box.ron", &[r#"grains={"Explicit": {"density": 2600.0, "grains": [{"position": [0.07, 0.03, 0.05], "radius": 0.01, "velocity": [0.0, 0.0, 2000.0], "fixed": false}]}}"#, "stages[0].duration=0.001"]);
    let e = r.error().unwrap_or_else(|| panic!("a 2 km/s grain ran to the end"));
    assert!(e.contains("moved") && e.contains("radii in one step"), "{e}");
    assert!(e.contains("lower integration.safety_factor (ε)"), "{e}");
}

#[test]
fn guard_a_grain_leaving_the_box_stops_the_run() {
    // No walls: a grain thrown sideways leaves the (non-periodic) box.
    let r = run(
        "box.ron",
        &[
            r#"grains={"Explicit": {"density": 2600.0, "grains": [{"position": [0.07, 0.03, 0.05], "radius": 0.01, "velocity": [5.0, 0.0, 0.0], "fixed": false}]}}"#,
            "modules.lateral-walls.faces=[\"z-\"]",
            "stages[0].duration=0.1",
        ],
    );
    let e = r.error().unwrap_or_else(|| panic!("a grain left the box without an error"));
    assert!(e.contains("left the domain") && e.contains("close the box with walls"), "{e}");
}
