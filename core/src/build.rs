//! Turns a loaded scenario into a runnable [`Model`]: builds exactly the modules the
//! scene declares and assembles the grain scene (or returns the model module).

use crate::dem::{decode_checkpoint, DemScene, ScheduledBoundary, ScheduledFluid};
use crate::error::ModelError;
use crate::geometry::Domain;
use crate::model::Model;
use crate::packing;
use crate::plugin::{BuildContext, ContactLaw, ModuleInstance, World};
use crate::error::{ScenarioError, SourceLocation};
use crate::scenario::{DomainSpec, ExplicitSpec, Expectation, GrainSource, GrainSpec, LoadedScenario};
use glam::DVec3;
use std::path::{Path, PathBuf};

/// Builds the model a scenario describes.
pub fn build_model(loaded: &LoadedScenario) -> Result<Box<dyn Model>, ModelError> {
    // Admission before anything is allocated: a scene larger than the machine is refused
    // with the numbers instead of running until the allocator aborts.
    crate::admission::admit(loaded).map_err(|e| ModelError::Setup(e.to_string()))?;
    let s = &loaded.scenario;
    let ctx = BuildContext {
        scenario_dir: loaded.dir(),
        seed: s.seed,
        stage_names: s.stages.iter().map(|st| st.name.clone()).collect(),
    };
    let mut contact: Option<Box<dyn ContactLaw>> = None;
    let mut boundaries = Vec::new();
    let mut fluids = Vec::new();
    let mut model: Option<Box<dyn Model>> = None;
    for m in &s.modules {
        match m.params.build(&ctx)? {
            ModuleInstance::Contact(c) => {
                if let Some(prev) = &contact {
                    return Err(ModelError::Setup(format!(
                        "two contact laws (`{}` and `{}`); a scene has one",
                        prev.name(),
                        m.plugin
                    )));
                }
                contact = Some(c);
            }
            ModuleInstance::Boundary(b) => boundaries.push(ScheduledBoundary { stages: m.stages.clone(), module: b, active: false }),
            ModuleInstance::Fluid(f) => fluids.push(ScheduledFluid { stages: m.stages.clone(), module: f, active: false }),
            ModuleInstance::Model(md) => {
                if model.is_some() {
                    return Err(ModelError::Setup("two model modules; a scene has one".into()));
                }
                model = Some(md);
            }
        }
    }
    if let Some(md) = model {
        if s.grains.is_some() || contact.is_some() || !boundaries.is_empty() || !fluids.is_empty() {
            return Err(ModelError::Setup(format!(
                "module `{}` is a whole model; it cannot be combined with grains or grain modules",
                md.kind()
            )));
        }
        return Ok(md);
    }
    let Some(source) = &s.grains else {
        return Err(ModelError::Setup("the scene has neither grains nor a model module".into()));
    };
    let (grains, derived_domain) = match source {
        GrainSource::File(path) => {
            let p = ctx.scenario_dir.join(path);
            let bytes = std::fs::read(&p).map_err(|source| ModelError::Io { path: p.clone(), source })?;
            (load_grains(&bytes).map_err(|e| ModelError::Setup(format!("grain file {}: {e}", p.display())))?, None)
        }
        GrainSource::Prepared(spec) => {
            let w = prepared_world(&ctx.scenario_dir.join(&spec.scenario), &loaded.registry)?;
            let mut g = reset_grains(w.grains);
            if let Some(cut) = &spec.cut {
                let keep: Vec<u32> = (0..g.len() as u32)
                    .filter(|&i| cut.keeps(g.position[i as usize].x, g.position[i as usize].z))
                    .collect();
                g.permute(&keep);
            }
            (g, Some(w.domain))
        }
        GrainSource::Tiled(t) => {
            let w = prepared_world(&ctx.scenario_dir.join(&t.tile), &loaded.registry)?;
            let (g, d) = tile(&w, t)?;
            (g, Some(d))
        }
        GrainSource::LammpsData(_) | GrainSource::Csv(_) => {
            let domain = s.domain.as_ref().map(|d| Domain { lo: d.lo, hi: d.hi, periodic: [d.periodic.0, d.periodic.1, d.periodic.2] });
            let imported = crate::interop::import(source, &ctx.scenario_dir, domain.as_ref())
                .expect("an imported source")
                .map_err(|e| ModelError::Setup(e.to_string()))?;
            (imported.grains, imported.domain)
        }
        other => (packing::generate(other, s.seed)?, None),
    };
    if grains.is_empty() {
        return Err(ModelError::Setup("the scene has no grains".into()));
    }
    let Some(contact) = contact else {
        return Err(ModelError::Setup(
            "grains need a contact law: add a module such as `(plugin: \"hookean-coulomb\")`".into(),
        ));
    };
    let domain = match (&s.domain, derived_domain) {
        (Some(d), _) => Domain { lo: d.lo, hi: d.hi, periodic: [d.periodic.0, d.periodic.1, d.periodic.2] },
        (None, Some(d)) => d,
        (None, None) => return Err(ModelError::Setup("a scene with grains needs a domain".into())),
    };
    if crate::stop::stop_all_requested() {
        return Err(ModelError::Stopped(format!("building the scene ({} grains made)", grains.len())));
    }
    let world = World { grains, domain, ..Default::default() };
    Ok(Box::new(DemScene::new(world, contact, boundaries, fluids, s.integration.clone())))
}

fn reset_grains(mut g: crate::grains::GrainSet) -> crate::grains::GrainSet {
    for v in [
        &mut g.acceleration,
        &mut g.angular_acceleration,
        &mut g.force,
        &mut g.torque,
        &mut g.displacement,
    ] {
        v.iter_mut().for_each(|x| *x = glam::DVec3::ZERO);
    }
    for f in g.flags.iter_mut() {
        f.clear(crate::grains::GrainFlags::VERTICAL_ONLY);
    }
    g
}

/// The folder where prepared states are cached: `$ESKER_CACHE_DIR`, or `.esker-cache/`
/// next to the preparation scenario.
pub fn cache_dir(scenario: &Path) -> PathBuf {
    match std::env::var_os("ESKER_CACHE_DIR") {
        Some(d) => PathBuf::from(d),
        None => scenario.parent().unwrap_or(Path::new(".")).join(".esker-cache"),
    }
}

/// The cache key of a scenario's final state: a hash of its text, its overrides, the
/// bytes of the plugin libraries it loads, the keys of the preparations it depends on, and
/// the esker version. Any change to the
/// preparation (or to what it builds on) changes the key and so invalidates the cache.
pub fn cache_key(loaded: &LoadedScenario) -> Result<u64, ModelError> {
    key_of(loaded, &loaded.overrides)
}

/// The key a run's checkpoints carry (`restart.json`): [`cache_key`] without the `--set`
/// assignments that change only where the run stops
/// ([`crate::scenario::is_stop_rule`]), so a stopped run resumes with another duration
/// or steady test. Anything else that differs is refused on resume.
pub fn run_key(loaded: &LoadedScenario) -> Result<u64, ModelError> {
    let kept: Vec<String> = loaded.overrides.iter().filter(|o| !crate::scenario::is_stop_rule(o)).cloned().collect();
    key_of(loaded, &kept)
}

/// Both keys leave out the checkpoint settings (wall-clock and simulated-time intervals,
/// in the text or as `--set`): they change when a run saves its state, never the state,
/// so a run checkpointed more often resumes and is adopted as the default one. A text
/// without them hashes as before, so the keys of shipped packings stay.
fn key_of(loaded: &LoadedScenario, overrides: &[String]) -> Result<u64, ModelError> {
    let overrides: Vec<String> = overrides.iter().filter(|o| !crate::scenario::is_checkpoint_setting(o)).cloned().collect();
    let mut text =
        format!("esker-prepared-v3|{}|{}|", env!("CARGO_PKG_VERSION"), crate::scenario::without_checkpoint_settings(&loaded.text));
    text.push_str(&overrides.join("\u{1f}"));
    let dir = loaded.dir();
    // A rebuilt plugin library changes the physics: its bytes are part of the key.
    for lib in &loaded.scenario.plugins {
        let bytes = std::fs::read(dir.join(lib)).unwrap_or_default();
        text.push_str(&format!("|lib:{lib}:{:016x}", crate::dem::fnv1a(&bytes)));
    }
    let dep = match &loaded.scenario.grains {
        Some(GrainSource::Prepared(p)) => Some(dir.join(&p.scenario)),
        Some(GrainSource::Tiled(t)) => Some(dir.join(&t.tile)),
        Some(GrainSource::File(f)) => {
            let bytes = std::fs::read(dir.join(f)).unwrap_or_default();
            text.push_str(&format!("|file:{:016x}", crate::dem::fnv1a(&bytes)));
            None
        }
        Some(GrainSource::LammpsData(spec)) | Some(GrainSource::Csv(spec)) => {
            let bytes = crate::interop::file_bytes(&dir.join(&spec.file)).unwrap_or_default();
            text.push_str(&format!("|import:{:016x}", crate::dem::fnv1a(&bytes)));
            None
        }
        _ => None,
    };
    if let Some(dep) = dep {
        let l = load_prep(&dep, &loaded.registry)?;
        text.push_str(&format!("|dep:{:016x}", cache_key(&l)?));
    }
    Ok(crate::dem::fnv1a(text.as_bytes()))
}

fn load_prep(path: &Path, registry: &crate::plugin::Registry) -> Result<LoadedScenario, ModelError> {
    crate::scenario::load(path, registry, &[])
        .map_err(|e| ModelError::Setup(format!("preparation scenario: {e}")))
}

/// The path a preparation's final state is cached at.
pub fn cache_path(path: &Path, registry: &crate::plugin::Registry) -> Result<PathBuf, ModelError> {
    let loaded = load_prep(path, registry)?;
    let key = cache_key(&loaded)?;
    Ok(cache_file(path, &loaded.scenario.name, key))
}

fn cache_file(path: &Path, name: &str, key: u64) -> PathBuf {
    cache_dir(path).join(format!("{name}-{key:016x}.esk"))
}

/// Writes a cache entry through a temporary file, so a crash never leaves half of one.
fn write_cache_entry(file: &Path, bytes: &[u8]) -> Result<(), ModelError> {
    if let Some(d) = file.parent() {
        std::fs::create_dir_all(d).map_err(|source| ModelError::Io { path: d.to_path_buf(), source })?;
    }
    let tmp = file.with_extension("esk.tmp");
    // A failed write (a full disk) leaves no half-written temporary file behind.
    let written = std::fs::write(&tmp, bytes)
        .map_err(|source| ModelError::Io { path: tmp.clone(), source })
        .and_then(|()| std::fs::rename(&tmp, file).map_err(|source| ModelError::Io { path: file.to_path_buf(), source }));
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

/// The folder of shipped packings next to a preparation scenario: `packings/`. A shipped
/// packing is a preparation's final grains committed with the sources, so a fresh clone
/// skips a long preparation (the paper's relaxation takes about 1.5 h on 2 cores). It is
/// named by the same key as the cache, so any change to the preparation ignores it.
pub fn packing_dir(scenario: &Path) -> PathBuf {
    scenario.parent().unwrap_or(Path::new(".")).join("packings")
}

/// The path of a preparation's shipped packing (whether or not it exists).
pub fn packing_path(path: &Path, registry: &crate::plugin::Registry) -> Result<PathBuf, ModelError> {
    let loaded = load_prep(path, registry)?;
    let key = cache_key(&loaded)?;
    Ok(packing_dir(path).join(format!("{}-{key:016x}.packing", loaded.scenario.name)))
}

/// What a shipped packing holds: the grain arrays a later scene starts from (the
/// accelerations, forces, torques and displacements that every consumer resets are left
/// out) and the box.
#[derive(serde::Serialize, serde::Deserialize)]
struct PackingFile {
    domain: Domain,
    id: Vec<u32>,
    radius: Vec<f64>,
    mass: Vec<f64>,
    inertia: Vec<f64>,
    position: Vec<glam::DVec3>,
    velocity: Vec<glam::DVec3>,
    angular_velocity: Vec<glam::DVec3>,
    normal_force_sum: Vec<f64>,
    flags: Vec<crate::grains::GrainFlags>,
}

/// The bytes of a shipped packing of `world` (checksummed like a checkpoint). Loading it
/// gives the grains as [`Prepared`](crate::scenario::GrainSource::Prepared) and
/// [`Tiled`](crate::scenario::GrainSource::Tiled) scenes use them, bit for bit.
pub fn encode_packing(world: &World) -> Result<Vec<u8>, ModelError> {
    let g = reset_grains(world.grains.clone());
    let p = PackingFile {
        domain: world.domain,
        id: g.id,
        radius: g.radius,
        mass: g.mass,
        inertia: g.inertia,
        position: g.position,
        velocity: g.velocity,
        angular_velocity: g.angular_velocity,
        normal_force_sum: g.normal_force_sum,
        flags: g.flags,
    };
    let payload = postcard::to_allocvec(&p).map_err(|e| ModelError::Checkpoint(e.to_string()))?;
    Ok(crate::dem::encode_checkpoint("packing", &payload))
}

/// Reads a shipped packing into a world (grains and box; the rest default).
pub fn decode_packing(bytes: &[u8]) -> Result<World, ModelError> {
    let payload = decode_checkpoint("packing", bytes)?;
    let p: PackingFile = postcard::from_bytes(payload).map_err(|e| ModelError::Checkpoint(e.to_string()))?;
    let n = p.id.len();
    let lens = [
        p.radius.len(),
        p.mass.len(),
        p.inertia.len(),
        p.position.len(),
        p.velocity.len(),
        p.angular_velocity.len(),
        p.normal_force_sum.len(),
        p.flags.len(),
    ];
    if lens.iter().any(|&l| l != n) {
        return Err(ModelError::Checkpoint(format!("packing arrays of unequal lengths ({n} ids, {lens:?})")));
    }
    let zero = vec![glam::DVec3::ZERO; n];
    let grains = crate::grains::GrainSet {
        id: p.id,
        radius: p.radius,
        mass: p.mass,
        inertia: p.inertia,
        position: p.position,
        velocity: p.velocity,
        acceleration: zero.clone(),
        angular_velocity: p.angular_velocity,
        angular_acceleration: zero.clone(),
        force: zero.clone(),
        torque: zero.clone(),
        displacement: zero,
        normal_force_sum: p.normal_force_sum,
        flags: p.flags,
    };
    Ok(World { grains, domain: p.domain, ..Default::default() })
}

/// The final world of a preparation scenario: read from the cache when its key matches,
/// else from a shipped packing with that key ([`packing_dir`]), otherwise run (every
/// stage) and cache it.
pub fn prepared_world(path: &Path, registry: &crate::plugin::Registry) -> Result<World, ModelError> {
    let loaded = load_prep(path, registry)?;
    let file = cache_path(path, registry)?;
    if let Ok(bytes) = std::fs::read(&file) {
        match decode_checkpoint("dem", &bytes).and_then(crate::dem::world_from_checkpoint) {
            Ok(w) => return Ok(w),
            Err(e) => crate::log::message(&format!("esker: ignoring unreadable cache {} ({e}); preparing again", file.display())),
        }
    }
    let shipped = packing_path(path, registry)?;
    if let Ok(bytes) = std::fs::read(&shipped) {
        match decode_packing(&bytes) {
            Ok(w) => {
                crate::log::message(&format!(
                    "esker: `{}` read from the shipped packing {}",
                    loaded.scenario.name,
                    shipped.display()
                ));
                return Ok(w);
            }
            Err(e) => crate::log::message(&format!(
                "esker: ignoring unreadable shipped packing {} ({e}); preparing again",
                shipped.display()
            )),
        }
    }
    // One process prepares an entry at a time: another that needs it waits, then reads
    // what the first cached (fifty scenarios on a scheduler sharing one preparation run
    // it once, and never write its checkpoints over each other).
    if let Some(d) = file.parent() {
        std::fs::create_dir_all(d).map_err(|source| ModelError::Io { path: d.to_path_buf(), source })?;
    }
    let _lock = crate::lock::Lock::acquire_waiting(&file.with_extension("lock"), &format!("the preparation of `{}`", loaded.scenario.name), |pid| {
        crate::log::message(&format!(
            "esker: `{}` is being prepared by another esker (pid {}); waiting for it to finish ...",
            loaded.scenario.name,
            pid.map_or("unknown".to_string(), |p| p.to_string())
        ))
    })?;
    if let Ok(bytes) = std::fs::read(&file) {
        if let Ok(w) = decode_checkpoint("dem", &bytes).and_then(crate::dem::world_from_checkpoint) {
            return Ok(w);
        }
    }
    // An interrupted preparation left a checkpoint next to the cache entry: go on from it.
    let partial = file.with_extension("partial");
    let resume = partial.join("restart.json").exists();
    crate::log::message(&format!(
        "esker: preparing `{}` from {} ({}) ...",
        loaded.scenario.name,
        path.display(),
        if resume { "resuming the interrupted preparation" } else { "not cached yet" }
    ));
    let started = std::time::Instant::now();
    let model = build_model(&loaded)?;
    let key = cache_key(&loaded)?;
    let spec = crate::runner::CheckpointSpec {
        dir: partial.clone(),
        interval_s: loaded.scenario.output.checkpoint_interval,
        resume,
        key,
        scenario_key: key,
    };
    let mut ex = crate::runner::Executor::new(model, loaded.scenario.clone(), None).with_checkpoints(spec);
    ex.observe(Box::new(PrepProgress::new(&loaded.scenario.name)));
    let out = ex.run();
    if out.status != crate::runner::RunStatus::Completed {
        let kept = if partial.join("restart.json").exists() {
            format!("; its checkpoint in {} is resumed the next time it is needed", partial.display())
        } else {
            String::new()
        };
        return Err(match &out.status {
            crate::runner::RunStatus::Failed(m) => ModelError::Setup(format!("preparation `{}` failed: {m}", loaded.scenario.name)),
            crate::runner::RunStatus::Stopped => ModelError::Stopped(format!("preparing `{}`{kept}", loaded.scenario.name)),
            s => ModelError::Setup(format!("preparation `{}` did not complete: {s:?}{kept}", loaded.scenario.name)),
        });
    }
    let bytes = ex.model().checkpoint()?;
    write_cache_entry(&file, &bytes)?;
    let _ = std::fs::remove_dir_all(&partial);
    crate::log::message(&format!(
        "esker: prepared `{}` in {:.1} s ({} steps), cached at {}",
        loaded.scenario.name,
        started.elapsed().as_secs_f64(),
        out.steps,
        file.display()
    ));
    let payload = decode_checkpoint("dem", &bytes)?;
    crate::dem::world_from_checkpoint(payload)
}

/// Adopts the final state of a finished `esker run` of the preparation scenario `path`
/// as that preparation's cache entry, so that scenes which read it (`Prepared`) start at
/// once instead of running it again. The run folder must hold a `summary.json` of a
/// completed run of the same scenario, with the same key (text, overrides, preparations
/// and esker version; see [`cache_key`]), and its final `restart.esk`. Returns the cache
/// file written. Nothing is written when any check fails.
///
/// A run's final checkpoint is the state a preparation caches (both are the model's
/// checkpoint after the last stage), so the adopted entry holds the same bits as
/// preparing.
pub fn adopt_run(path: &Path, run_dir: &Path, registry: &crate::plugin::Registry) -> Result<PathBuf, ModelError> {
    let loaded = load_prep(path, registry)?;
    let key = cache_key(&loaded)?;
    let summary_path = run_dir.join("summary.json");
    let text = std::fs::read_to_string(&summary_path)
        .map_err(|source| ModelError::Read { path: summary_path.clone(), source })?;
    let bad = |field: &str, why: String| ModelError::Adopt(format!("{}: `{field}`: {why}", summary_path.display()));
    let summary: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| ModelError::Adopt(format!("{}: not JSON ({e})", summary_path.display())))?;
    let name = summary.get("scenario").and_then(|v| v.as_str()).unwrap_or("");
    if name != loaded.scenario.name {
        return Err(bad("scenario", format!("the run is of `{name}`, not of `{}` ({})", loaded.scenario.name, path.display())));
    }
    let status = summary.get("status").and_then(|v| v.as_str()).unwrap_or("");
    if status != "completed" {
        let t = summary.get("time").and_then(|v| v.as_f64()).unwrap_or(f64::NAN);
        return Err(bad(
            "status",
            format!(
                "the run is `{status}` at t = {t} s; only a completed run can be adopted (continue it with `esker run {} --out {} --resume`)",
                path.display(),
                run_dir.display()
            ),
        ));
    }
    match summary.get("key").and_then(|v| v.as_str()) {
        Some(k) if k == format!("{key:016x}") => {}
        Some(k) => {
            return Err(bad(
                "key",
                format!(
                    "the run's key {k} is not {}'s key {key:016x}: the scenario, its overrides, its preparation or esker changed since the run",
                    path.display()
                ),
            ))
        }
        None => {
            return Err(bad(
                "key",
                "missing (written by an esker older than `esker prepare --adopt`): which scenario text the run used cannot be checked".into(),
            ))
        }
    }
    let esk = run_dir.join("restart.esk");
    let bytes = std::fs::read(&esk).map_err(|source| ModelError::Read { path: esk.clone(), source })?;
    let world = decode_checkpoint("dem", &bytes)
        .and_then(crate::dem::world_from_checkpoint)
        .map_err(|e| ModelError::Adopt(format!("{}: {e}", esk.display())))?;
    if let Some(t) = summary.get("time").and_then(|v| v.as_f64()) {
        if world.time != t {
            return Err(ModelError::Adopt(format!(
                "{}: its state is at t = {} s, but {} ends at t = {t} s (the files are from different runs)",
                esk.display(),
                world.time,
                summary_path.display()
            )));
        }
    }
    let file = cache_file(path, &loaded.scenario.name, key);
    write_cache_entry(&file, &bytes)?;
    Ok(file)
}

/// Tiles a prepared tile into the channel packing (DESIGN §3). Grains of the outer
/// columns whose centre lies within a radius of the box's x faces are left out (in the
/// periodic tile they touched their images across the face).
pub fn tile(tile: &World, t: &crate::scenario::TiledSpec) -> Result<(crate::grains::GrainSet, Domain), ModelError> {
    let d = &tile.domain;
    let size = d.size();
    let g = &tile.grains;
    if g.is_empty() {
        return Err(ModelError::Setup("the tile has no grains".into()));
    }
    let height = (0..g.len()).map(|i| g.position[i].z + g.radius[i]).fold(f64::NEG_INFINITY, f64::max) - d.lo.z;
    let mut out = crate::grains::GrainSet::new();
    for row in 0..t.rows {
        for col in 0..t.columns {
            if row >= t.rows - t.flank_rows && col >= t.flank_columns {
                continue;
            }
            let offset = glam::DVec3::new(col as f64 * size.x, 0.0, row as f64 * height);
            for i in 0..g.len() {
                let x = d.wrap(g.position[i]) - d.lo + offset;
                // Grains that straddle the x faces of the channel box would overlap its
                // walls (the tile is periodic in x, the channel box is not): leave them out.
                let lx = t.columns as f64 * size.x;
                if x.x < g.radius[i] || x.x > lx - g.radius[i] {
                    continue;
                }
                // A flank face below 90° is a plane through the flank's foot.
                if t.flank_angle < 90.0 && row >= t.rows - t.flank_rows {
                    let cut = crate::scenario::FlankCut {
                        foot_x: t.flank_columns as f64 * size.x,
                        foot_z: (t.rows - t.flank_rows) as f64 * height,
                        angle: t.flank_angle,
                    };
                    if !cut.keeps(x.x, x.z) {
                        continue;
                    }
                }
                let density = g.mass[i] / (4.0 / 3.0 * std::f64::consts::PI * g.radius[i].powi(3));
                let k = out.push(x, g.radius[i], density);
                out.velocity[k] = glam::DVec3::ZERO;
            }
        }
    }
    let domain = Domain {
        lo: glam::DVec3::ZERO,
        hi: glam::DVec3::new(t.columns as f64 * size.x, size.y, (t.rows as f64 + t.headroom) * height),
        periodic: [false, d.periodic[1], false],
    };
    Ok((out, domain))
}

/// Reads the grains of a DEM checkpoint (`restart.esk`) or a shipped packing to start a
/// new scene from them. Velocities are kept; displacements, accelerations and forces are
/// reset.
pub fn load_grains(bytes: &[u8]) -> Result<crate::grains::GrainSet, ModelError> {
    Ok(load_world(bytes)?.grains)
}

/// The world of a DEM checkpoint (`restart.esk`) or a shipped packing (`.packing`), with
/// displacements, accelerations and forces reset (velocities kept).
pub fn load_world(bytes: &[u8]) -> Result<World, ModelError> {
    let mut world: World = match decode_checkpoint("packing", bytes) {
        Ok(_) => decode_packing(bytes)?,
        Err(_) => crate::dem::world_from_checkpoint(decode_checkpoint("dem", bytes)?)?,
    };
    let g = &mut world.grains;
    for v in [&mut g.acceleration, &mut g.angular_acceleration, &mut g.force, &mut g.torque, &mut g.displacement] {
        v.iter_mut().for_each(|x| *x = glam::DVec3::ZERO);
    }
    Ok(world)
}

/// Progress of a preparation (which writes no files of its own): one engine message about
/// every `PREP_PROGRESS_S` of wall time with the simulated time, the stage, the rate, the
/// kinetic energy and an estimate of the time left, so a long preparation (the paper's
/// relaxation takes hours on a laptop) is not silent.
struct PrepProgress {
    name: String,
    total: f64,
    last: f64,
    ke: Option<usize>,
}

/// Wall seconds between progress messages of a preparation.
const PREP_PROGRESS_S: f64 = 60.0;

impl PrepProgress {
    fn new(name: &str) -> Self {
        Self { name: name.to_string(), total: 0.0, last: 0.0, ke: None }
    }
}

impl crate::runner::Observer for PrepProgress {
    fn on_start(&mut self, info: &crate::runner::RunInfo) -> std::io::Result<()> {
        self.total = info.total_duration;
        self.ke = info.observables.iter().position(|o| o.name == "kinetic_energy");
        Ok(())
    }
    fn on_sample(&mut self, s: &crate::runner::Sample<'_>) -> std::io::Result<()> {
        if s.wall_s - self.last < PREP_PROGRESS_S {
            return Ok(());
        }
        self.last = s.wall_s;
        let rate = s.particle_steps as f64 / s.wall_s.max(1e-9);
        let left = if s.progress > 0.0 { s.wall_s * (1.0 - s.progress) / s.progress } else { f64::NAN };
        let ke = self.ke.and_then(|k| s.values.get(k)).map(|v| format!(", kinetic energy {v:.3e} J")).unwrap_or_default();
        crate::log::message(&format!(
            "esker: preparing `{}`: t = {:.4} of {:.4} s (stage `{}`), {:.3e} particle-steps/s{ke}, at most {:.0} min left",
            self.name,
            s.time,
            self.total,
            s.stage,
            rate,
            left / 60.0
        ));
        Ok(())
    }
}


/// Builds the scene's modules around a single grain, so that what building refuses is
/// refused now, without placing grains or running a preparation; then checks that every
/// observable an expectation or a steady test names exists in the scene. Continuum-model
/// scenes are built as they are (after [`crate::admission::admit`]).
pub fn check_build(loaded: &LoadedScenario) -> Result<(), ScenarioError> {
    let s = &loaded.scenario;
    let mut probe = loaded.clone();
    if let Some(source) = &s.grains {
        let radius = match source {
            GrainSource::Lattice(l) => l.radius.0,
            GrainSource::Random(r) => r.radius.0,
            GrainSource::Explicit(e) => e.grains.first().map_or(0.01, |g| g.radius),
            _ => 0.01,
        };
        let domain = s.domain.clone().unwrap_or(DomainSpec { lo: DVec3::ZERO, hi: DVec3::ONE, periodic: (false, false, false) });
        let centre = 0.5 * (domain.lo + domain.hi);
        let size = domain.hi - domain.lo;
        let radius = radius.min(0.25 * size.min_element());
        probe.scenario.grains = Some(GrainSource::Explicit(ExplicitSpec {
            density: 2600.0,
            grains: vec![GrainSpec { position: centre, radius, velocity: DVec3::ZERO, ..Default::default() }],
        }));
        probe.scenario.domain = Some(domain);
    }
    let model = build_model(&probe).map_err(|e| ScenarioError::Invalid {
        location: SourceLocation { file: loaded.path.clone(), line_col: loaded.locate("modules"), field: Some("modules".into()) },
        message: e.to_string(),
    })?;
    let names: Vec<String> = model.observable_names().into_iter().map(|o| o.name).collect();
    let missing = |field: String, name: &str| {
        // The observable's own text in the file, after the section that names it.
        let section = if field.starts_with("expect") { "expect" } else { "stages" };
        let at = loaded.text.find(&format!("{section}:")).unwrap_or(0);
        let pos = loaded.text[at..].find(&format!("\"{name}\"")).map(|p| crate::scenario::line_col_of(&loaded.text, at + p));
        ScenarioError::Invalid {
            location: SourceLocation { file: loaded.path.clone(), line_col: pos.or_else(|| loaded.locate(&field)), field: Some(field) },
            message: format!("no observable `{name}` in this scene; it has: {}", names.join(", ")),
        }
    };
    for (k, e) in s.expect.iter().enumerate() {
        let name = match e {
            Expectation::Final { observable, .. } | Expectation::FinalMean { observable, .. } | Expectation::Always { observable, .. } => observable,
            Expectation::Finite | Expectation::Completes => continue,
        };
        if !names.contains(name) {
            return Err(missing(format!("expect[{k}].observable"), name));
        }
    }
    for (k, st) in s.stages.iter().enumerate() {
        if let Some(ss) = &st.steady {
            for (j, (name, _)) in ss.tolerances.iter().enumerate() {
                if !names.contains(name) {
                    return Err(missing(format!("stages[{k}].steady.tolerances[{j}]"), name));
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 18, defect 11: a failed cache write (here: a full disk, the temporary file
    /// being /dev/full) used to leave its `*.esk.tmp` behind. It is removed, and the entry
    /// is not created; the run's own atomic writes behave the same.
    #[test]
    fn a_failed_write_leaves_no_temporary_file() {
        if !Path::new("/dev/full").exists() {
            eprintln!("skipped: no /dev/full");
            return;
        }
        let dir = std::env::temp_dir().join(format!("esker-full-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("prep-0123456789abcdef.esk");
        let tmp = file.with_extension("esk.tmp");
        std::os::unix::fs::symlink("/dev/full", &tmp).unwrap();
        let e = write_cache_entry(&file, &[7u8; 4096]).unwrap_err();
        assert!(e.to_string().contains("esk.tmp"), "{e}");
        assert!(std::fs::symlink_metadata(&tmp).is_err(), "the temporary file stayed");
        assert!(!file.exists());

        let esk = dir.join("restart.esk");
        std::fs::write(&esk, b"the last good checkpoint").unwrap();
        std::os::unix::fs::symlink("/dev/full", dir.join("restart.tmp")).unwrap();
        assert!(crate::runner::write_atomic(&esk, &[1u8; 4096]).is_err());
        assert!(std::fs::symlink_metadata(dir.join("restart.tmp")).is_err(), "the temporary file stayed");
        assert_eq!(std::fs::read(&esk).unwrap(), b"the last good checkpoint", "a failed write touched the file");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
