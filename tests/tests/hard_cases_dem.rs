//! Hard grain scenes that must stay numerically stable (issue 8), and the guards that
//! stop a scene that cannot be: each test runs a small scene from tests/scenarios/hard/
//! through the runner and checks that it finishes (or stops with an error that names the
//! cause and the fix), that no observable becomes NaN or infinite, that the kinetic energy
//! stays below the energy the scene can release, that no grain leaves the box, and that
//! the ice wall's stress settles in a stated band of N.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use esker_core::assemble::build_model;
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
    /// What the scene can release, from its own stiffness, load and geometry (see
    /// [`EnergyBudget`]).
    budget: EnergyBudget,
    /// Final positions inside the box (with one radius of margin).
    inside: bool,
    all_finite: bool,
    dt: f64,
    stable_dt: f64,
}

/// The energy the grains can gain, term by term. The mechanical energy balance of the
/// grains and the ice wall is KE(t) + KE_wall(t) + E_elastic(t) + D(t) = E_elastic(0) +
/// W_N(t) + W_g(t) + W_fluid(t), with dissipation D ≥ 0, so the grains' kinetic energy
/// at each sample is at most
/// - the elastic energy of the initial overlaps, Σ ½ k_max δ² over the pairs and the
///   grain-face overlaps, k_max = m_min / Δt_stable² the scene's largest contact
///   stiffness (Eq 13);
/// - the ice wall's work to that sample, max N · A · (z_w(0) − z_w(t)), from the sampled
///   `wall_position` and `wall_load`;
/// - gravity's work: each grain falls at most to the floor, Σ m g (z_0 − r − z_lo);
/// - with pore water, the pressure force's work, max |∇p| · Σ V · L, a grain crossing the
///   box diagonal L once under the largest gradient sampled so far.
struct EnergyBudget {
    elastic0: f64,
    gravity: f64,
    /// Wall area A, m².
    wall_area: f64,
    /// Σ V L, m⁴ (multiplies |∇p|).
    fluid_lever: f64,
}

impl EnergyBudget {
    fn of(scene: &DemScene) -> Self {
        let g = &scene.world.grains;
        let d = &scene.world.domain;
        let m_min = g.mass.iter().cloned().fold(f64::INFINITY, f64::min);
        let k_max = m_min / scene.stable_time_step().powi(2);
        let size = d.hi - d.lo;
        let mut elastic0 = 0.0;
        for i in 0..g.len() {
            for j in i + 1..g.len() {
                let mut dx = g.position[j] - g.position[i];
                for a in 0..3 {
                    if d.periodic[a] {
                        dx[a] -= size[a] * (dx[a] / size[a]).round();
                    }
                }
                let delta = g.radius[i] + g.radius[j] - dx.length();
                if delta > 0.0 {
                    elastic0 += 0.5 * k_max * delta * delta;
                }
            }
            for a in (0..3).filter(|&a| !d.periodic[a]) {
                for gap in [g.position[i][a] - d.lo[a], d.hi[a] - g.position[i][a]] {
                    let delta = g.radius[i] - gap;
                    if delta > 0.0 {
                        elastic0 += 0.5 * k_max * delta * delta;
                    }
                }
            }
        }
        let gravity = (0..g.len()).map(|i| g.mass[i] * 9.81 * (g.position[i].z - g.radius[i] - d.lo.z).max(0.0)).sum();
        let volume: f64 = g.radius.iter().map(|r| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3)).sum();
        Self { elastic0, gravity, wall_area: size.x * size.y, fluid_lever: volume * size.length() }
    }
}

impl Run {
    /// The budget's bound at each sample: (t, KE, bound).
    fn energy_check(&self) -> Vec<(f64, f64, f64)> {
        let col = |n: &str| self.record.names.iter().position(|x| x == n);
        let (ke, zw, load, grad) = (col("kinetic_energy").expect("kinetic_energy"), col("wall_position"), col("wall_load"), col("fluid_max_gradient"));
        let b = &self.budget;
        let z0 = zw.and_then(|c| self.record.samples.iter().map(|s| s.1[c]).find(|z| z.is_finite())).unwrap_or(f64::NAN);
        let (mut n_max, mut g_max, mut travel) = (0.0f64, 0.0f64, 0.0f64);
        let mut out = Vec::new();
        for (t, v) in &self.record.samples {
            if let (Some(zc), Some(lc)) = (zw, load) {
                if v[zc].is_finite() && v[lc].is_finite() {
                    n_max = n_max.max(v[lc]);
                    travel = travel.max(z0 - v[zc]);
                }
            }
            if let Some(c) = grad {
                if v[c].is_finite() {
                    g_max = g_max.max(v[c].abs());
                }
            }
            let bound = b.elastic0 + n_max * b.wall_area * travel + b.gravity + g_max * b.fluid_lever;
            out.push((*t, v[ke], bound));
        }
        out
    }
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
    run_with(file, sets, |_| ()).0
}

/// [`run`], and `probe` applied to the scene at the end.
fn run_with<T>(file: &str, sets: &[&str], probe: impl FnOnce(&DemScene) -> T) -> (Run, T) {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let loaded = esker_core::scenario::load(&hard(file), &esker_tests::registry(), &sets).expect("loads");
    let model = build_model(&loaded).expect("builds");
    let (budget, dt0) = {
        let scene = model.as_any().and_then(|a| a.downcast_ref::<DemScene>()).expect("a grain scene");
        (EnergyBudget::of(scene), scene.stable_time_step())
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
    let probed = probe(scene);
    (Run { outcome, record, budget, inside, all_finite, dt, stable_dt: dt0 }, probed)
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
    let check = r.energy_check();
    let (ke_max, worst) = check.iter().fold((0.0f64, 0.0f64), |(k, w), c| (k.max(c.1), w.max(c.1 / c.2)));
    eprintln!(
        "{name}: peak kinetic energy {ke_max:.3e} J; peak KE / releasable {worst:.3e} (initial elastic {:.3e} J, gravity {:.3e} J)",
        r.budget.elastic0, r.budget.gravity
    );
    for (t, ke, bound) in &check {
        assert!(ke <= bound, "{name}: kinetic energy {ke:.3e} J at t = {t} above the {bound:.3e} J the scene can have released by then");
    }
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
        // The bed covers the whole floor: no bin lies a grain diameter below the ice wall,
        // so there is no channel at any sample.
        let (w, area, closed) = (r.series("channel_width"), r.series("channel_area"), r.series("channel_closed"));
        assert!(!w.is_empty() && w.len() == area.len() && w.len() == closed.len(), "{name}: channel observables missing");
        for k in 0..w.len() {
            assert!(w[k].1 == 0.0 && area[k].1.abs() < 1e-12 && closed[k].1 == 1.0, "{name}: a channel at t = {}: W = {} m, area = {} m², closed = {}", w[k].0, w[k].1, area[k].1, closed[k].1);
        }
    }
}

#[test]
fn strong_pressure_gradients_towards_the_channel() {
    for g in [-10e3f64, -40e3] {
        let set = format!("modules.channel-bc.gradient[0]={g:e}");
        let name = format!("dp/dx = {g:e} Pa/m");
        let r = run("wet-gradient.ron", &[&set]);
        match r.error() {
            // At −40 kPa/m liquefied grains may be flushed faster than the step allows:
            // then the run must stop with the cause and the fix, never produce garbage.
            // −10 kPa/m must complete.
            Some(e) if g < -20e3 => {
                assert!(e.contains("numerical instability") && e.contains("safety_factor"), "{name}: unclear error: {e}");
                eprintln!("{name}: stopped: {e}");
            }
            _ => {
                assert_stable(&name, &r);
                for obs in ["fluid_residual", "fluid_max_pressure", "fluid_max_gradient"] {
                    assert!(r.series(obs).iter().all(|p| p.1.is_finite()), "{name}: {obs} not finite");
                }
                assert_wall_band(&name, &r, 10e3, 0.03, 0.5, 1.5);
            }
        }
    }
}

/// The exact steady pore pressure of a uniform bed of length `l` and height `h` under
/// this scene's conditions: p = g (x − l) held at x = 0 and along the top, no flow
/// through +x and the floor. p = g (x − l) + Σ a_n sinh(λ_n x) cos(λ_n z), λ_n =
/// (n + ½) π/h, a_n = −2 g (−1)ⁿ/(h λ_n² cosh(λ_n l)) (plugins/darcy/tests/channel_bcs.rs
/// checks the solver against it). Water turns up towards the top before the closed +x
/// face, so the bed's mean slope is below the imposed g: −9.16 kPa/m at g = −10 kPa/m for
/// this scene's rested bed (l = 0.302 m, h = 0.075 m).
fn steady_exact(x: f64, z: f64, l: f64, h: f64, g: f64) -> f64 {
    let mut q = 0.0;
    for n in 0..2000 {
        let lam = (n as f64 + 0.5) * std::f64::consts::PI / h;
        let sign = if n % 2 == 0 { 1.0 } else { -1.0 };
        let ratio = (lam * (x - l)).exp() * (1.0 - (-2.0 * lam * x).exp()) / (1.0 + (-2.0 * lam * l).exp());
        q += -2.0 * g * sign / (h * lam * lam) * ratio * (lam * z).cos();
    }
    g * (x - l) + q
}

/// The bed's pore pressure at the grains against the exact steady field of its geometry
/// (the grid's height: floor to ice wall).
struct BedPressure {
    /// Least-squares slope of p at the grains against their x, Pa/m.
    slope: f64,
    /// The same of [`steady_exact`] at the grains, Pa/m.
    slope_exact: f64,
    /// Mean p at the grains and of the exact field there, Pa.
    mean: f64,
    mean_exact: f64,
}

fn bed_pressure(scene: &DemScene, g_imposed: f64) -> BedPressure {
    let g = &scene.world.grains;
    let f = scene.fluids.iter().find(|f| f.active).map(|f| f.module.grain_fields(&scene.world)).unwrap_or_default();
    let p = &f.iter().find(|(n, _)| n == "fluid_pressure").expect("darcy reports fluid_pressure at the grains").1;
    let d = &scene.world.domain;
    let wall = &scene.world.walls.walls[scene.world.walls.find("ice").expect("the ice wall")];
    let (l, h) = (d.hi.x - d.lo.x, wall.offset / wall.normal.z - d.lo.z);
    let exact: Vec<f64> = g.position.iter().map(|x| steady_exact(x.x - d.lo.x, x.z - d.lo.z, l, h, g_imposed)).collect();
    let n = g.len() as f64;
    let mx = g.position.iter().map(|x| x.x).sum::<f64>() / n;
    let sxx: f64 = g.position.iter().map(|x| (x.x - mx).powi(2)).sum();
    let slope_of = |v: &[f64]| {
        let mv = v.iter().sum::<f64>() / n;
        ((0..g.len()).map(|i| (g.position[i].x - mx) * (v[i] - mv)).sum::<f64>() / sxx, mv)
    };
    let ((slope, mean), (slope_exact, mean_exact)) = (slope_of(p), slope_of(&exact));
    BedPressure { slope, slope_exact, mean, mean_exact }
}

/// −10 kPa/m held on the x− and top faces: once the bed is consolidated and the wall
/// rests, the bed's pore pressure is the steady Darcy field of its geometry: its mean
/// slope within 10 % of the exact field's, its mean within 10 % of the imposed drop
/// |g| L of the exact mean (no overpressure left).
///
/// The scene's bed starts as a loose lattice (porosity 0.72) that the wall compacts to
/// 0.44. Wet from the start, that is drainage-limited consolidation: the water the
/// collapse expels must leave through the top at Darcy speed, so the wall sinks at
/// 2 cm/s at 0.3 s (0.1 m bed: 20 %/s) with the pore water carrying the load
/// (15-20 kPa ≈ N/(1 − φ) under Eq 12's −V∇p), and it rests only after 3.2 s
/// ([`the_wet_consolidating_bed_rests_after_3_s_and_then_carries_the_gradient`]).
/// The consolidation coefficient is c_v = k/(μ_f m_v) with the skeleton's
/// compressibility m_v ≈ 25 % strain / 10 kPa = 2.5e-5 1/Pa, 3500 times β_f φ: c_v ≈
/// 4e-3 m²/s, H²/c_v ≈ 2 s, not the L²/D ≈ 0.015 s of the water's own storage. Here the
/// bed is consolidated dry first (0.4 s; it collapses in 0.15 s), then the water is
/// added and the wall rests.
#[test]
fn the_bed_carries_the_imposed_pressure_gradient_once_the_wall_rests() {
    let g = -10e3f64;
    let set = format!("modules.channel-bc.gradient[0]={g:e}");
    let loaded = esker_core::scenario::load(&hard("wet-gradient.ron"), &esker_tests::registry(), &[]).expect("loads");
    let names: Vec<&str> = loaded.scenario.modules.iter().map(|m| m.plugin.as_str()).collect();
    assert_eq!((names[5], names[6]), ("channel-bc", "darcy"), "the stage sets below name modules by index: {names:?}");
    let sets = [
        set.as_str(),
        r#"stages=[{"name":"dry","duration":0.4},{"name":"wet","duration":0.3}]"#,
        r#"modules[5].stages=["wet"]"#,
        r#"modules[6].stages=["wet"]"#,
    ];
    let (r, bed) = run_with("wet-gradient.ron", &sets, |s| bed_pressure(s, g));
    assert_stable("dp/dx = -1e4 Pa/m after a dry consolidation", &r);
    assert_rested_and_carries(&r, &bed, g, 0.5);
}

/// The same scene wet from the start: the bed consolidates through its pore water for
/// 3.2 s (the mean overpressure falls from ~15 kPa at 0.3 s to ~6 kPa at 2.8 s while
/// the wall sinks at 2 → 0.6 cm/s), then the wall rests and the bed carries the steady
/// field (slope −8.57 vs exact −9.19 kPa/m, mean 1.62 vs 1.55 kPa at 3.5 s).
#[test]
#[ignore = "a minute or more of CPU; run with --ignored"]
fn the_wet_consolidating_bed_rests_after_3_s_and_then_carries_the_gradient() {
    let g = -10e3f64;
    let set = format!("modules.channel-bc.gradient[0]={g:e}");
    let (r, bed) = run_with("wet-gradient.ron", &[&set, "stages[0].duration=3.5"], |s| bed_pressure(s, g));
    assert_stable("dp/dx = -1e4 Pa/m, 3.5 s", &r);
    assert_rested_and_carries(&r, &bed, g, 3.3);
}

fn assert_rested_and_carries(r: &Run, bed: &BedPressure, g: f64, rest_from: f64) {
    let v_max = r.series("wall_velocity").iter().filter(|p| p.0 >= rest_from).map(|p| p.1.abs()).fold(0.0, f64::max);
    eprintln!(
        "wall |v| ≤ {v_max:.2e} m/s from t = {rest_from} s; bed slope {:.4e} Pa/m (exact {:.4e}, imposed {g:e}); mean p {:.1} Pa (exact {:.1})",
        bed.slope, bed.slope_exact, bed.mean, bed.mean_exact
    );
    // The premise: the wall rests (a compaction rate of 1e-3 m/s would leave ~1 kPa).
    assert!(v_max < 1e-3, "the wall has not come to rest: |v| up to {v_max:e} m/s after {rest_from} s");
    assert!(
        (bed.slope - bed.slope_exact).abs() <= 0.1 * bed.slope_exact.abs(),
        "the bed's mean dp/dx {:.4e} Pa/m is not within 10 % of the steady field's {:.4e} (imposed {g:e})",
        bed.slope,
        bed.slope_exact
    );
    let drop = g.abs() * 0.3024;
    assert!((bed.mean - bed.mean_exact).abs() <= 0.1 * drop, "mean pore pressure {:.1} Pa vs the steady field's {:.1} Pa", bed.mean, bed.mean_exact);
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
