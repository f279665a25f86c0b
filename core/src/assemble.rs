//! Scene assembly: turns a loaded scenario into a runnable [`Model`], building exactly the
//! modules the scene declares and the grains its source names (generated, read from a
//! file, or the final state of a preparation, run here when [`crate::prepare`] does not
//! hold it); the cheap probe build that admits a scenario ([`check_build`]); tiling a
//! prepared tile into the channel packing.
//!
//! The top of core's application layer: may import every module below it (scenario,
//! plugin registry, DEM scene, runner, admission, preparation cache); nothing in core
//! imports it.

use std::path::Path;

use glam::DVec3;

use crate::dem::{decode_checkpoint, DemScene, ScheduledBoundary, ScheduledFluid};
use crate::error::{ModelError, ScenarioError, SourceLocation};
use crate::geometry::Domain;
use crate::model::Model;
use crate::packing;
use crate::plugin::{BuildContext, ContactLaw, ModuleInstance, World};
use crate::prepare::{self, cache_key, cache_path, load_grains, load_prep, reset_grains, write_cache_entry};
use crate::scenario::{DomainSpec, ExplicitSpec, Expectation, GrainSource, GrainSpec, LoadedScenario};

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
    let open_faces = s.domain.as_ref().map_or([false; 6], DomainSpec::open_face_mask);
    Ok(Box::new(DemScene::new(world, contact, boundaries, fluids, s.integration.clone()).with_open_faces(open_faces)))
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
        let domain = s.domain.clone().unwrap_or(DomainSpec { lo: DVec3::ZERO, hi: DVec3::ONE, periodic: (false, false, false), open_faces: Vec::new() });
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

/// The final world of a preparation scenario: read from the cache when its key matches,
/// else from a shipped packing with that key ([`prepare::packing_dir`]), otherwise run
/// (every stage, built with [`build_model`]) and cache it.
pub fn prepared_world(path: &Path, registry: &crate::plugin::Registry) -> Result<World, ModelError> {
    let loaded = load_prep(path, registry)?;
    let file = cache_path(path, registry)?;
    if let Some(w) = prepare::stored_world(&loaded, path, &file, registry)? {
        return Ok(w);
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
