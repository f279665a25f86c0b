//! `esker bench`: particle-steps per second on a dense packing with the paper's
//! parameters (Table 1), for several thread counts, where the step's time goes (per
//! phase, in ns per grain-step) and bytes of memory per grain.

use std::time::Instant;

use anyhow::{anyhow, Result};
use esker_core::dem::{DemScene, PhaseTimes};
use esker_core::geometry::Wall;
use esker_core::kernel::pairs::{set_vector_path, VectorPath};
use esker_core::kernel::step::StepMode;
use esker_core::model::Model;
use esker_core::plugin::{ModuleInstance, PluginConfig, World};
use esker_core::scenario::{IntegrationParameters, LatticeSpec, StageSpec};
use glam::DVec3;

use crate::CmdResult;

/// A dense packing in a closed box: a simple-cubic lattice with spacing 0.0205 m (about
/// the mean diameter of r = 8-12 mm grains, so neighbours overlap as in a pack under
/// load), inside six static walls half a spacing outside the lattice, so the grains that
/// the overlaps push apart stay in the box for any grain count.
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
    // Walls half a spacing outside the outermost lattice sites.
    let lo = g2.position.iter().fold(DVec3::splat(f64::INFINITY), |a, &x| a.min(x)) - DVec3::splat(0.5 * spacing);
    let hi = g2.position.iter().fold(DVec3::splat(f64::NEG_INFINITY), |a, &x| a.max(x)) + DVec3::splat(0.5 * spacing);
    let domain = esker_core::geometry::Domain { lo: lo - DVec3::splat(0.05), hi: hi + DVec3::splat(0.05), periodic: [false; 3] };
    let mut world = World { grains: g2, domain, ..Default::default() };
    let size = hi - lo;
    for (name, normal, point, area) in [
        ("x-", DVec3::X, lo, size.y * size.z),
        ("x+", -DVec3::X, hi, size.y * size.z),
        ("y-", DVec3::Y, lo, size.x * size.z),
        ("y+", -DVec3::Y, hi, size.x * size.z),
        ("z-", DVec3::Z, lo, size.x * size.y),
        ("z+", -DVec3::Z, hi, size.x * size.y),
    ] {
        world.walls.add(Wall::fixed(name, normal, point, area));
    }
    let ModuleInstance::Contact(law) = esker_hookean_coulomb::HookeanCoulombParams::default()
        .build(&esker_core::plugin::BuildContext { scenario_dir: ".".into(), seed: 1, stage_names: vec![] })
        .map_err(|e| anyhow!("{e}"))?
    else {
        return Err(anyhow!("hookean-coulomb did not build a contact law"));
    };
    let params = IntegrationParameters { max_overlap: 1.0, ..Default::default() };
    Ok(DemScene::new(world, law, Vec::new(), Vec::new(), params))
}

/// The CPU's model name (from /proc/cpuinfo), for the report.
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| t.lines().find(|l| l.starts_with("model name")).and_then(|l| l.split(':').nth(1)).map(|s| s.trim().to_string()))
        .unwrap_or_else(|| "unknown CPU".into())
}

/// What one timed repetition measured.
struct Sample {
    rate: f64,
    phases: PhaseTimes,
}

/// Times `steps` steps of `scene` (after 20 warm-up steps): particle-steps/s with the
/// phase clock off, then the phase breakdown from a second, shorter timed run with it on.
fn time_scene(scene: &mut DemScene, steps: u64) -> Result<Sample> {
    scene.advance(f64::INFINITY, 20).map_err(|e| anyhow!("{e}"))?;
    let t0 = Instant::now();
    let r = scene.advance(f64::INFINITY, steps).map_err(|e| anyhow!("{e}"))?;
    let rate = r.particle_steps as f64 / t0.elapsed().as_secs_f64();
    scene.phase_times = PhaseTimes::default();
    scene.time_phases = true;
    scene.advance(f64::INFINITY, (steps / 4).max(10)).map_err(|e| anyhow!("{e}"))?;
    scene.time_phases = false;
    Ok(Sample { rate, phases: scene.phase_times })
}

fn header(what: &str, steps: u64, repeats: usize, path: Option<VectorPath>, mode: StepMode) {
    println!("esker bench: {what}, {steps} steps × {repeats} repeats, {mode:?} step");
    println!(
        "machine: {} ({} logical cores available); pair loop: {}",
        cpu_model(),
        std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        path.map(|p| format!("{} (set)", p.name())).unwrap_or_else(|| "the fastest at the first step (see below)".into())
    );
}

/// One line on the pair-loop path that ran: what the calibration measured, or that the
/// path was set.
fn path_line() {
    match esker_core::kernel::pairs::calibration() {
        Some(c) if !c.forced => {
            let t: Vec<String> = VectorPath::ALL
                .iter()
                .zip(c.ns_per_pair)
                .filter_map(|(p, t)| t.map(|t| format!("{} {t:.1}", p.name())))
                .collect();
            println!("pair loop: {} (timed on {} pairs at the first step: {} ns/pair)", c.chosen.name(), c.pairs, t.join(", "));
        }
        Some(c) => println!("pair loop: {} (from ESKER_VECTOR_PATH)", c.chosen.name()),
        None => println!("pair loop: {}", esker_core::kernel::pairs::vector_path().name()),
    }
}

/// How a scenario's bed is resized before it is timed (the cost per grain-step against
/// the size of the same bed).
#[derive(Debug, Clone, Copy)]
pub struct Resize {
    /// Copies of the bed along its periodic axis (1: as it is).
    pub replicate: usize,
    /// Keep the grains wholly within this length (m) of the low x face; the box and a
    /// wall at x+ come in to it.
    pub crop_x: Option<f64>,
}

impl Default for Resize {
    fn default() -> Self {
        Self { replicate: 1, crop_x: None }
    }
}

impl Resize {
    fn is_identity(&self) -> bool {
        self.replicate == 1 && self.crop_x.is_none()
    }

    /// Resizes the bed of `w` (grains and box) before its first stage; an error when the
    /// bed has no periodic axis to repeat along or the crop leaves nothing.
    fn apply(&self, w: &mut World, path: &std::path::Path) -> Result<()> {
        if self.replicate == 0 {
            return Err(anyhow!("--replicate must be at least 1"));
        }
        if let Some(len) = self.crop_x {
            if !(len.is_finite() && len > 0.0) {
                return Err(anyhow!("--crop-x must be a positive length in m, not {len}"));
            }
            let cut = w.domain.lo.x + len;
            if cut < w.domain.hi.x {
                let keep: Vec<usize> = (0..w.grains.len()).filter(|&i| w.grains.position[i].x + w.grains.radius[i] <= cut).collect();
                if keep.is_empty() {
                    return Err(anyhow!("--crop-x {len}: no grain of {} lies wholly within {len} m of x = {}", path.display(), w.domain.lo.x));
                }
                w.grains = select(&w.grains, &keep, DVec3::ZERO, 0);
                w.domain.hi.x = cut;
            }
        }
        if self.replicate > 1 {
            let axis = (0..3).rev().find(|&a| w.domain.periodic[a]).ok_or_else(|| {
                anyhow!("--replicate: {} has no periodic axis to repeat its bed along (domain.periodic)", path.display())
            })?;
            let mut shift = DVec3::ZERO;
            shift[axis] = w.domain.size()[axis];
            let all: Vec<usize> = (0..w.grains.len()).collect();
            let base = w.grains.clone();
            for k in 1..self.replicate {
                let copy = select(&base, &all, shift * k as f64, k * base.len());
                append(&mut w.grains, copy);
            }
            w.domain.hi[axis] = w.domain.lo[axis] + shift[axis] * self.replicate as f64;
        }
        Ok(())
    }
}

/// Grains `keep` of `g`, moved by `shift`, with ids counted from `first_id`.
fn select(g: &esker_core::grains::GrainSet, keep: &[usize], shift: DVec3, first_id: usize) -> esker_core::grains::GrainSet {
    fn pick<T: Copy>(v: &[T], keep: &[usize]) -> Vec<T> {
        keep.iter().map(|&i| v[i]).collect()
    }
    let mut out = g.clone();
    out.id = (0..keep.len()).map(|k| (first_id + k) as u32).collect();
    out.radius = pick(&g.radius, keep);
    out.mass = pick(&g.mass, keep);
    out.inertia = pick(&g.inertia, keep);
    out.position = keep.iter().map(|&i| g.position[i] + shift).collect();
    out.velocity = pick(&g.velocity, keep);
    out.acceleration = pick(&g.acceleration, keep);
    out.angular_velocity = pick(&g.angular_velocity, keep);
    out.angular_acceleration = pick(&g.angular_acceleration, keep);
    out.force = pick(&g.force, keep);
    out.torque = pick(&g.torque, keep);
    out.displacement = pick(&g.displacement, keep);
    out.normal_force_sum = pick(&g.normal_force_sum, keep);
    out.flags = pick(&g.flags, keep);
    out
}

/// Appends the grains of `b` to `a`.
fn append(a: &mut esker_core::grains::GrainSet, b: esker_core::grains::GrainSet) {
    a.id.extend(b.id);
    a.radius.extend(b.radius);
    a.mass.extend(b.mass);
    a.inertia.extend(b.inertia);
    a.position.extend(b.position);
    a.velocity.extend(b.velocity);
    a.acceleration.extend(b.acceleration);
    a.angular_velocity.extend(b.angular_velocity);
    a.angular_acceleration.extend(b.angular_acceleration);
    a.force.extend(b.force);
    a.torque.extend(b.torque);
    a.displacement.extend(b.displacement);
    a.normal_force_sum.extend(b.normal_force_sum);
    a.flags.extend(b.flags);
}

/// Times `steps` steps of a scenario's grain scene (its first stage's modules, its bed
/// resized by `resize`), built afresh for each repetition; returns the median
/// particle-steps/s per thread count.
#[allow(clippy::too_many_arguments)]
fn bench_scenario(
    path: &std::path::Path,
    steps: u64,
    repeats: usize,
    threads: &[usize],
    vpath: Option<VectorPath>,
    (mode, all_pairs): (StepMode, bool),
    resize: Resize,
) -> CmdResult {
    let loaded = crate::headless::load(path, &[])?;
    let what = if resize.is_identity() { String::new() } else { format!(", resized ({resize:?})") };
    header(&format!("scenario {} (its first stage's modules){what}", path.display()), steps, repeats, vpath, mode);
    let stage = loaded.scenario.stages[0].clone();
    let mut base = None;
    for &t in threads {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(t).build()?;
        let mut samples = Vec::new();
        let mut facts = Facts::default();
        for _ in 0..repeats.max(1) {
            let mut model = pool.install(|| esker_core::assemble::build_model(&loaded)).map_err(|e| anyhow!("{e}"))?;
            let rate = pool.install(|| -> Result<Sample> {
                if !resize.is_identity() {
                    let scene = dem_mut(model.as_mut()).ok_or_else(|| anyhow!("{} is not a grain scene", path.display()))?;
                    resize.apply(&mut scene.world, path)?;
                }
                model.begin_stage(&stage, 0).map_err(|e| anyhow!("{e}"))?;
                let scene = dem_mut(model.as_mut()).ok_or_else(|| anyhow!("{} is not a grain scene", path.display()))?;
                scene.step_mode = mode;
                scene.active_pairs = !all_pairs;
                let sample = time_scene(scene, steps)?;
                facts = Facts::of(scene);
                Ok(sample)
            })?;
            samples.push(rate);
        }
        report(t, &mut samples, &mut base, &facts);
    }
    path_line();
    Ok(0)
}

/// The grain scene behind a model, mutably.
fn dem_mut(model: &mut dyn Model) -> Option<&mut DemScene> {
    model.as_any_mut().and_then(|a| a.downcast_mut::<DemScene>())
}

/// Sizes of the measured scene.
#[derive(Default)]
struct Facts {
    grains: usize,
    pairs: usize,
    active: usize,
    bytes: usize,
    kernel_bytes: usize,
}

impl Facts {
    fn of(s: &DemScene) -> Self {
        Facts { grains: s.world.grains.len(), pairs: s.pair_count(), active: s.active_pair_count(), bytes: s.memory_bytes(), kernel_bytes: s.kernel_bytes() }
    }
}

fn report(t: usize, samples: &mut [Sample], base: &mut Option<f64>, f: &Facts) {
    samples.sort_by(|a, b| a.rate.partial_cmp(&b.rate).expect("finite"));
    let mid = &samples[samples.len() / 2];
    let median = mid.rate;
    let speedup = base.map(|b: f64| median / b).unwrap_or(1.0);
    if base.is_none() {
        *base = Some(median);
    }
    let n = f.grains.max(1) as f64;
    println!(
        "threads {t}: median {median:.3e} particle-steps/s (min {:.3e}, max {:.3e}), {:.1} ns per grain-step, speed-up {speedup:.2}×; {} grains, {:.2} pairs/grain in the half list ({:.2} through the law between looks); {:.0} bytes/grain in all, {:.0} in the kernel",
        samples[0].rate,
        samples[samples.len() - 1].rate,
        1e9 / median,
        f.grains,
        f.pairs as f64 / n,
        f.active as f64 / n,
        f.bytes as f64 / n,
        f.kernel_bytes as f64 / n,
    );
    let p = &mid.phases;
    let per = |s: f64| 1e9 * s / (p.steps.max(1) as f64 * n);
    println!(
        "  phases (ns per grain-step, clocked run): fused pairs+grains {:.1}, pairs {:.1}, gather+update {:.1}, walls+modules {:.1}, rebuild {:.1}, view sync {:.1}, fluid {:.1}",
        per(p.fused),
        per(p.pairs),
        per(p.gather_update),
        per(p.walls_and_modules),
        per(p.rebuild),
        per(p.sync),
        per(p.fluid)
    );
}

/// What `esker bench` measures.
pub struct BenchOptions<'a> {
    /// Grains of the synthetic scene.
    pub grains: usize,
    /// Steps timed per repetition.
    pub steps: u64,
    /// Repetitions (the median is reported).
    pub repeats: usize,
    /// Thread counts.
    pub threads: &'a [usize],
    /// A scenario's grain scene instead of the synthetic one.
    pub scenario: Option<std::path::PathBuf>,
    /// The pair-loop path (None: the widest the CPU has).
    pub vector_path: Option<VectorPath>,
    /// Fused or two-pass step.
    pub mode: StepMode,
    /// Every step on the whole Verlet list (the reference).
    pub all_pairs: bool,
    /// How a scenario's bed is resized (ignored for the synthetic scene).
    pub resize: Resize,
}

/// Runs the benchmark and prints a table.
pub fn bench(o: BenchOptions<'_>) -> CmdResult {
    let BenchOptions { grains, steps, repeats, threads, scenario, vector_path, mode, all_pairs, resize } = o;
    let vpath = vector_path.map(set_vector_path);
    if let Some(path) = scenario {
        return bench_scenario(&path, steps, repeats, threads, vpath, (mode, all_pairs), resize);
    }
    if !resize.is_identity() {
        return Err(anyhow!("--replicate and --crop-x resize a scenario's bed: give --scenario").into());
    }
    header(
        &format!("{grains} grains in a closed box, Hookean-Coulomb (Table 1: E = 7e8 Pa, μ = 0.5), ε = 0.07"),
        steps,
        repeats,
        vpath,
        mode,
    );
    let mut base = None;
    for &t in threads {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(t).build()?;
        let mut samples = Vec::new();
        let mut facts = Facts::default();
        for _ in 0..repeats.max(1) {
            let mut s = scene(grains)?;
            s.step_mode = mode;
            s.active_pairs = !all_pairs;
            let stage = StageSpec { name: "bench".into(), duration: 1.0, steady: None };
            let sample = pool.install(|| -> Result<Sample> {
                s.begin_stage(&stage, 0).map_err(|e| anyhow!("{e}"))?;
                time_scene(&mut s, steps)
            })?;
            facts = Facts::of(&s);
            samples.push(sample);
        }
        report(t, &mut samples, &mut base, &facts);
    }
    path_line();
    Ok(0)
}
