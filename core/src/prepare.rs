//! The preparation cache: the keys that name a scenario's final state (a hash of its
//! text, overrides, libraries, input files and the preparations it builds on), the cache
//! entries under `.esker-cache/`, the shipped packings under `packings/`, adopting a
//! finished run as an entry, and reading the grains of a checkpoint or packing back.
//!
//! It stores and finds prepared states; running a preparation that is not stored is
//! [`crate::assemble::prepared_world`]'s job (it builds and runs the scene). May import
//! the scenario layer, the DEM scene's checkpoint format and the layers below; not
//! `assemble` or the front end.

use std::path::{Path, PathBuf};

use crate::dem::decode_checkpoint;
use crate::error::ModelError;
use crate::geometry::Domain;
use crate::plugin::{Registry, World};
use crate::scenario::{GrainSource, LoadedScenario};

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

/// A preparation scenario, loaded with `registry` (errors say it is a preparation).
pub(crate) fn load_prep(path: &Path, registry: &crate::plugin::Registry) -> Result<LoadedScenario, ModelError> {
    crate::scenario::load(path, registry, &[])
        .map_err(|e| ModelError::Setup(format!("preparation scenario: {e}")))
}

/// The path a preparation's final state is cached at.
pub fn cache_path(path: &Path, registry: &crate::plugin::Registry) -> Result<PathBuf, ModelError> {
    let loaded = load_prep(path, registry)?;
    let key = cache_key(&loaded)?;
    Ok(cache_file(path, &loaded.scenario.name, key))
}

/// The cache entry of preparation `name` with key `key`.
pub(crate) fn cache_file(path: &Path, name: &str, key: u64) -> PathBuf {
    cache_dir(path).join(format!("{name}-{key:016x}.esk"))
}

/// Writes a cache entry through a temporary file, so a crash never leaves half of one.
pub(crate) fn write_cache_entry(file: &Path, bytes: &[u8]) -> Result<(), ModelError> {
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

/// A preparation's final world if it is stored: read from the cache entry `file` when it
/// decodes, else from a shipped packing with the preparation's key ([`packing_dir`]).
/// None when neither holds it (the preparation must run); an unreadable entry is
/// reported and passed over.
pub(crate) fn stored_world(loaded: &LoadedScenario, path: &Path, file: &Path, registry: &Registry) -> Result<Option<World>, ModelError> {
    if let Ok(bytes) = std::fs::read(file) {
        match decode_checkpoint("dem", &bytes).and_then(crate::dem::world_from_checkpoint) {
            Ok(w) => return Ok(Some(w)),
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
                return Ok(Some(w));
            }
            Err(e) => crate::log::message(&format!(
                "esker: ignoring unreadable shipped packing {} ({e}); preparing again",
                shipped.display()
            )),
        }
    }
    Ok(None)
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

/// `g` with the state every consumer of a prepared bed resets: accelerations, forces,
/// torques, displacements and the vertical-only flag.
pub(crate) fn reset_grains(mut g: crate::grains::GrainSet) -> crate::grains::GrainSet {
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
