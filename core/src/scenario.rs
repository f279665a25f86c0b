//! Scenario files: the RON schema, loading with precise errors, `--set` overrides and
//! up-front validation.
//!
//! A scenario names its grains (generated or loaded), its box, the modules it needs with
//! their parameters, its stages and its outputs:
//!
//! ```ron
//! (
//!     name: "settled-box-quick",
//!     description: "A box of grains settled under the ice wall at N = 10 kPa",
//!     seed: 1,
//!     grains: Some(Lattice((lo: (0.0, 0.0, 0.0), counts: (10, 4, 12), spacing: 0.026,
//!                           radius: (0.008, 0.012), density: 2600.0, jitter: 0.2))),
//!     domain: Some((lo: (0.0, 0.0, 0.0), hi: (0.26, 0.104, 0.6), periodic: (false, true, false))),
//!     integration: (safety_factor: 0.07),
//!     modules: [
//!         (plugin: "hookean-coulomb", params: (youngs_modulus: 7e8, friction: 0.5)),
//!         (plugin: "gravity"),
//!         (plugin: "lateral-walls"),
//!         (plugin: "ice-wall", stages: Some(["load"]), params: (normal_stress: 10e3)),
//!     ],
//!     stages: [(name: "settle", duration: 0.3), (name: "load", duration: 0.5)],
//!     output: (interval: 0.005, fields_interval: Some(0.1)),
//!     expect: [Final(observable: "wall_stress", min: 9.5e3, max: 10.5e3)],
//! )
//! ```
//!
//! Every struct refuses unknown fields. Errors name the file, the line:column and the
//! field path (`modules[3].params.normal_stress`); an unknown plugin lists the registered
//! ones; unphysical values are refused by [`Scenario::validate`] before anything runs.
//!
//! Module parameters are parsed by the factory the module names, found in the
//! [`Registry`] that [`load_str`] makes current for the duration of the parse.

use std::cell::RefCell;
use std::fmt;
use std::path::{Path, PathBuf};

use glam::DVec3;
use serde::de::{self, MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::error::{ParamError, ScenarioError, SourceLocation};
use crate::plugin::{ModuleConfig, Registry};

/// A whole scenario.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name used in outputs and listings.
    pub name: String,
    /// One paragraph on what the scene shows.
    #[serde(default)]
    pub description: String,
    /// Seed of every random choice (grain radii, jitter).
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Plugin libraries (cdylibs built against `esker-plugin-abi`) whose plugins the
    /// modules use, paths relative to this file. They are loaded before the modules are
    /// parsed (see [`crate::dynamic`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub plugins: Vec<String>,
    /// Where the grains come from (grain scenes only).
    #[serde(default)]
    pub grains: Option<GrainSource>,
    /// The box (grain scenes only).
    #[serde(default)]
    pub domain: Option<DomainSpec>,
    /// Time stepping and neighbour-search settings.
    #[serde(default)]
    pub integration: IntegrationParameters,
    /// The modules of the scene, by plugin name, in schedule order.
    pub modules: Vec<ModuleSpec>,
    /// Stages, run in order.
    pub stages: Vec<StageSpec>,
    /// What to write and how often.
    #[serde(default)]
    pub output: OutputSpec,
    /// Assertions checked by `esker test` (and reported by `esker run`).
    #[serde(default)]
    pub expect: Vec<Expectation>,
}

fn default_seed() -> u64 {
    1
}

/// Where the grains come from.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum GrainSource {
    /// A jittered simple-cubic lattice.
    Lattice(LatticeSpec),
    /// Random placement without overlap inside a region.
    Random(RandomSpec),
    /// Grains listed one by one.
    Explicit(ExplicitSpec),
    /// Grains loaded from a checkpoint or grain file written by esker (path relative to
    /// the scenario file).
    File(String),
    /// Grains read from a LAMMPS / LIGGGHTS data file (`read_data` format, `atom_style
    /// sphere`: id type diameter density x y z, optional `Velocities` with v and ω; SI
    /// units), path relative to the scenario file: `LammpsData("bed.data")`, or
    /// `LammpsData((file: "bed.data", fixed_types: [2]))`. Without a `domain`, the box
    /// is the file's (`xlo xhi` ...), with no periodic axis. See [`crate::interop`].
    LammpsData(ImportSpec),
    /// Grains read from a CSV table with a header naming its columns (x, y, z, radius
    /// required; id, type, density, fixed, vx vy vz, wx wy wz optional; SI units), path
    /// relative to the scenario file: `Csv("grains.csv")`, or `Csv((file: "grains.csv",
    /// density: 2500.0))`. Needs a `domain`. See [`crate::interop::csv`].
    Csv(ImportSpec),
    /// The final grains (and box) of another scenario, run once and cached (see
    /// [`crate::build`]): preparation stages that sweeps and reruns share.
    Prepared(PreparedSpec),
    /// The authors' channel packing (DESIGN §3): a prepared tile repeated `columns` × `rows`
    /// times, the top `flank_rows` rows only over the first `flank_columns` columns; the
    /// rest is the open channel on the +x side.
    Tiled(TiledSpec),
}

/// A grain file of another code ([`GrainSource::LammpsData`], [`GrainSource::Csv`]).
///
/// Written as the path alone (`Csv("grains.csv")`) or as a struct with the options
/// (`Csv((file: "grains.csv", density: 2500.0, fixed_types: [2]))`).
#[derive(Debug, Clone, PartialEq)]
pub struct ImportSpec {
    /// The file, relative to the scenario file.
    pub file: String,
    /// Density ρ_g of grains whose row gives none (a CSV table without a `density`
    /// column), kg/m³; a LAMMPS data file gives every grain's density.
    pub density: f64,
    /// Grain types (the file's `type` column, 1, 2, ...) whose grains are fixed: they
    /// never move or rotate, as LAMMPS `fix freeze` on `group base type 2` holds them.
    pub fixed_types: Vec<u32>,
}

impl ImportSpec {
    /// The options written out, as the struct form lists them.
    const FIELDS: &'static [&'static str] = &["file", "density", "fixed_types"];
}

impl Serialize for ImportSpec {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        if self.density == default_density() && self.fixed_types.is_empty() {
            return serializer.serialize_str(&self.file);
        }
        let mut m = serializer.serialize_map(Some(3))?;
        m.serialize_entry("file", &self.file)?;
        m.serialize_entry("density", &self.density)?;
        m.serialize_entry("fixed_types", &self.fixed_types)?;
        m.end()
    }
}

impl<'de> Deserialize<'de> for ImportSpec {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct SpecVisitor;
        impl<'de> Visitor<'de> for SpecVisitor {
            type Value = ImportSpec;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a file name (\"grains.csv\") or `(file: \"grains.csv\", density: 2600.0, fixed_types: [2])`")
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<ImportSpec, E> {
                Ok(ImportSpec { file: v.to_string(), density: default_density(), fixed_types: Vec::new() })
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<ImportSpec, A::Error> {
                let mut file: Option<String> = None;
                let mut density: Option<f64> = None;
                let mut fixed_types: Option<Vec<u32>> = None;
                while let Some(key) = map.next_key_seed(KeySeed)? {
                    match key.as_str() {
                        "file" if file.is_none() => file = Some(map.next_value()?),
                        "density" if density.is_none() => density = Some(map.next_value()?),
                        "fixed_types" if fixed_types.is_none() => fixed_types = Some(map.next_value()?),
                        "file" | "density" | "fixed_types" => {
                            return Err(de::Error::custom(format!("field `{key}` is given twice")));
                        }
                        other => return Err(de::Error::unknown_field(other, ImportSpec::FIELDS)),
                    }
                }
                Ok(ImportSpec {
                    file: file.ok_or_else(|| de::Error::missing_field("file"))?,
                    density: density.unwrap_or_else(default_density),
                    fixed_types: fixed_types.unwrap_or_default(),
                })
            }
        }
        deserializer.deserialize_any(SpecVisitor)
    }
}

/// A preparation scenario whose final state seeds this one.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PreparedSpec {
    /// The preparation scenario (path relative to this file).
    pub scenario: String,
    /// Carve a flank out of the prepared bed: keep grains below z = foot_z and, above it,
    /// those left of a face through (foot_x, foot_z) rising at `angle` degrees.
    #[serde(default)]
    pub cut: Option<FlankCut>,
}

/// A flank face cut into a bed (see [`PreparedSpec::cut`]).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlankCut {
    /// x of the flank's foot, m.
    pub foot_x: f64,
    /// Height of the flank's foot (the channel floor), m.
    pub foot_z: f64,
    /// Angle of the face from the horizontal, degrees, in (0, 90].
    pub angle: f64,
}

impl FlankCut {
    /// Whether a grain centre at (x, z) stays.
    pub fn keeps(&self, x: f64, z: f64) -> bool {
        if z <= self.foot_z {
            return true;
        }
        if self.angle >= 90.0 {
            return x <= self.foot_x;
        }
        x <= self.foot_x - (z - self.foot_z) / self.angle.to_radians().tan()
    }
}

/// A tiled packing.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TiledSpec {
    /// The scenario that settles one tile (periodic in x and y; path relative to this file).
    pub tile: String,
    /// Tiles along x.
    pub columns: usize,
    /// Tiles along z.
    pub rows: usize,
    /// Columns (from x = 0) that the top rows span: the channel flank.
    pub flank_columns: usize,
    /// How many of the top rows are limited to the flank.
    pub flank_rows: usize,
    /// Height of the box above the packing, as a multiple of the tile height.
    #[serde(default = "default_headroom")]
    pub headroom: f64,
    /// Angle of the flank face from the horizontal, degrees (90: the vertical cut of the
    /// authors' setup). Below 90 the face is cut as a plane through the flank's foot, so
    /// the crest moves towards −x.
    #[serde(default = "default_flank_angle")]
    pub flank_angle: f64,
}

fn default_flank_angle() -> f64 {
    90.0
}

fn default_headroom() -> f64 {
    1.0
}

/// A jittered simple-cubic lattice of grains.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LatticeSpec {
    /// Corner of the lattice, m.
    pub lo: DVec3,
    /// Grains along x, y, z.
    pub counts: (usize, usize, usize),
    /// Lattice spacing, m (at least the largest diameter).
    pub spacing: f64,
    /// Radius range (uniform), m.
    pub radius: (f64, f64),
    /// Grain density ρ_g, kg/m³.
    #[serde(default = "default_density")]
    pub density: f64,
    /// Random offset as a fraction of the free gap (0..1).
    #[serde(default)]
    pub jitter: f64,
}

/// Random non-overlapping placement.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomSpec {
    /// Number of grains.
    pub count: usize,
    /// Lower corner of the region (grain centres stay a radius inside), m.
    pub lo: DVec3,
    /// Upper corner of the region, m.
    pub hi: DVec3,
    /// Radius range (uniform), m.
    pub radius: (f64, f64),
    /// Grain density ρ_g, kg/m³.
    #[serde(default = "default_density")]
    pub density: f64,
    /// Largest allowed initial overlap as a fraction of the smaller radius (0: none).
    #[serde(default)]
    pub allowed_overlap: f64,
}

/// Grains listed one by one.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExplicitSpec {
    /// Grain density ρ_g, kg/m³.
    #[serde(default = "default_density")]
    pub density: f64,
    /// The grains.
    pub grains: Vec<GrainSpec>,
}

/// One listed grain.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GrainSpec {
    /// Centre, m.
    pub position: DVec3,
    /// Radius, m.
    pub radius: f64,
    /// Initial velocity, m/s.
    #[serde(default)]
    pub velocity: DVec3,
    /// Initial angular velocity ω, rad/s.
    #[serde(default)]
    pub angular_velocity: DVec3,
    /// Density ρ_g of this grain, kg/m³ (None: the list's `density`).
    #[serde(default)]
    pub density: Option<f64>,
    /// Type (1, 2, ...; default 1), as LAMMPS numbers its atom types: checked, and kept
    /// for the user's bookkeeping only; esker's grains have no type (one contact law for
    /// all).
    #[serde(default = "default_type", rename = "type")]
    pub kind: u32,
    /// Whether the grain never moves (nor rotates).
    #[serde(default)]
    pub fixed: bool,
}


fn default_density() -> f64 {
    2600.0
}

fn default_type() -> u32 {
    1
}

impl Default for GrainSpec {
    fn default() -> Self {
        Self {
            position: DVec3::ZERO,
            radius: 0.0,
            velocity: DVec3::ZERO,
            angular_velocity: DVec3::ZERO,
            density: None,
            kind: default_type(),
            fixed: false,
        }
    }
}

/// The simulation box.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DomainSpec {
    /// Lower corner, m.
    pub lo: DVec3,
    /// Upper corner, m.
    pub hi: DVec3,
    /// Periodic axes (x, y, z).
    #[serde(default)]
    pub periodic: (bool, bool, bool),
}

/// Time stepping and neighbour search (rapier's `IntegrationParameters`).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IntegrationParameters {
    /// Safety factor ε of Eq 13: Δt = ε / sqrt(max k / min m). Must lie in (0, 1); the
    /// paper uses 0.07.
    pub safety_factor: f64,
    /// Fixed time step, s, instead of Eq 13 (refused if above the Eq 13 limit with ε = 1).
    pub time_step: Option<f64>,
    /// Verlet skin as a fraction of the mean grain radius.
    pub skin: f64,
    /// Keep grains sorted in cell order at each neighbour-list rebuild (faster sweeps).
    pub reorder: bool,
    /// Integrate rotation (grain spin); off skips the angular update.
    pub rotation: bool,
    /// Largest overlap, as a fraction of the smaller radius, before the run is stopped as
    /// unstable.
    pub max_overlap: f64,
    /// Order of the cells in memory when grains are reordered (see
    /// [`crate::neighbors::CellOrder`]): `LongestSlowest` (default, fastest) or
    /// `ZSlowest` (the order of esker before the DEM kernel, to reproduce its bits).
    pub cell_order: crate::neighbors::CellOrder,
}

impl Default for IntegrationParameters {
    fn default() -> Self {
        Self {
            safety_factor: 0.07,
            time_step: None,
            skin: 0.2,
            reorder: true,
            rotation: true,
            max_overlap: 0.5,
            cell_order: crate::neighbors::CellOrder::default(),
        }
    }
}

/// One stage of a run.
#[derive(Debug, Clone, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct StageSpec {
    /// Name (modules may be limited to stages by it).
    pub name: String,
    /// Simulated duration, s.
    pub duration: f64,
    /// Stop the stage early when it is steady.
    #[serde(default)]
    pub steady: Option<SteadySpec>,
}

/// Stop a stage when observables stop changing: every listed observable changes by less
/// than its tolerance over the trailing `window` (s), checked at each sample after
/// `min_time` into the stage.
#[derive(Debug, Clone, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SteadySpec {
    /// Trailing window, s.
    pub window: f64,
    /// Earliest stop, s after the stage began.
    #[serde(default)]
    pub min_time: f64,
    /// Observables and their absolute tolerances over the window (max − min).
    pub tolerances: Vec<(String, f64)>,
}

/// What to write.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSpec {
    /// Observable sampling interval, s.
    pub interval: f64,
    /// Field output interval (VTK / profiles), s; None writes only the first and last frame.
    pub fields_interval: Option<f64>,
    /// Write field output at all.
    pub fields: bool,
    /// Wall-clock seconds between periodic checkpoints (`restart.esk` + `restart.json`
    /// in the output folder, or next to a preparation's cache entry), from which `esker
    /// run --resume` (or the next use of the preparation) continues an interrupted run.
    /// None: only the final restart file.
    pub checkpoint_interval: Option<f64>,
    /// Periodic checkpoints by simulated time as well: this many over the planned
    /// duration (the sum of the stages), each right after a sample, so a run of any
    /// length that is killed outright has something to resume. 0: by wall time only.
    /// Neither setting changes the trajectory, so neither is part of the run's key.
    pub checkpoint_count: u32,
}

impl Default for OutputSpec {
    fn default() -> Self {
        Self { interval: 0.01, fields_interval: None, fields: true, checkpoint_interval: Some(600.0), checkpoint_count: 20 }
    }
}

/// An assertion on an observable, checked after the run.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Expectation {
    /// The final value lies in [min, max].
    Final {
        /// Observable name.
        observable: String,
        /// Lower bound.
        min: f64,
        /// Upper bound.
        max: f64,
    },
    /// The mean over the last `window` seconds of the run lies in [min, max].
    FinalMean {
        /// Observable name.
        observable: String,
        /// Trailing window, s.
        window: f64,
        /// Lower bound.
        min: f64,
        /// Upper bound.
        max: f64,
    },
    /// Every sample (optionally only in one stage) lies in [min, max].
    Always {
        /// Observable name.
        observable: String,
        /// Lower bound.
        min: f64,
        /// Upper bound.
        max: f64,
        /// Only samples of this stage.
        #[serde(default)]
        stage: Option<String>,
    },
    /// No observable is ever NaN or infinite.
    Finite,
    /// The run completes every stage without an error.
    Completes,
}

/// A module of the scene: which plugin, when it is active, and its parameters.
#[derive(Debug, Clone)]
pub struct ModuleSpec {
    /// Plugin name in the registry.
    pub plugin: String,
    /// Stages in which the module is active (None: all).
    pub stages: Option<Vec<String>>,
    /// Typed parameters parsed by the plugin's factory.
    pub params: Box<dyn ModuleConfig>,
}

thread_local! {
    static CURRENT_REGISTRY: RefCell<Option<Registry>> = const { RefCell::new(None) };
}

/// Marker that starts the message of an unknown-plugin parse error.
const UNKNOWN_PLUGIN: &str = "unknown plugin `";

struct RegistryGuard;
impl RegistryGuard {
    fn set(registry: &Registry) -> Self {
        CURRENT_REGISTRY.with(|r| *r.borrow_mut() = Some(registry.clone()));
        RegistryGuard
    }
}
impl Drop for RegistryGuard {
    fn drop(&mut self) {
        CURRENT_REGISTRY.with(|r| *r.borrow_mut() = None);
    }
}

impl<'de> Deserialize<'de> for ModuleSpec {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct ModuleVisitor;
        impl<'de> Visitor<'de> for ModuleVisitor {
            type Value = ModuleSpec;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a module `(plugin: \"name\", stages: Some([...]), params: (...))`")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<ModuleSpec, A::Error> {
                let mut plugin: Option<String> = None;
                let mut stages: Option<Option<Vec<String>>> = None;
                let mut params: Option<Box<dyn ModuleConfig>> = None;
                while let Some(key) = map.next_key_seed(KeySeed)? {
                    match key.as_str() {
                        "plugin" => {
                            if plugin.is_some() {
                                return Err(de::Error::duplicate_field("plugin"));
                            }
                            let name: String = map.next_value()?;
                            let known = CURRENT_REGISTRY.with(|r| {
                                r.borrow().as_ref().map(|reg| (reg.get(&name).is_some(), reg.names()))
                            });
                            match known {
                                Some((true, _)) => {}
                                Some((false, names)) => {
                                    return Err(de::Error::custom(format!(
                                        "{UNKNOWN_PLUGIN}{name}`; registered plugins: {names}"
                                    )))
                                }
                                None => return Err(de::Error::custom("no plugin registry is active")),
                            }
                            plugin = Some(name);
                        }
                        "stages" => {
                            if stages.is_some() {
                                return Err(de::Error::duplicate_field("stages"));
                            }
                            stages = Some(map.next_value()?);
                        }
                        "params" => {
                            let Some(name) = plugin.as_ref() else {
                                return Err(de::Error::custom("`plugin` must come before `params`"));
                            };
                            let factory = CURRENT_REGISTRY
                                .with(|r| r.borrow().as_ref().and_then(|reg| reg.get(name).cloned()))
                                .ok_or_else(|| de::Error::custom("no plugin registry is active"))?;
                            params = Some(map.next_value_seed(ParamsSeed(factory))?);
                        }
                        other => {
                            return Err(de::Error::unknown_field(other, &["plugin", "stages", "params"]));
                        }
                    }
                }
                let plugin = plugin.ok_or_else(|| de::Error::missing_field("plugin"))?;
                let params = match params {
                    Some(p) => p,
                    None => CURRENT_REGISTRY
                        .with(|r| r.borrow().as_ref().and_then(|reg| reg.get(&plugin).map(|f| f.default_config())))
                        .ok_or_else(|| de::Error::custom("no plugin registry is active"))?,
                };
                Ok(ModuleSpec { plugin, stages: stages.unwrap_or(None), params })
            }
        }
        deserializer.deserialize_struct("Module", &["plugin", "stages", "params"], ModuleVisitor)
    }
}

/// Reads a struct key as an identifier (RON field names are identifiers, not strings).
struct KeySeed;

impl<'de> de::DeserializeSeed<'de> for KeySeed {
    type Value = String;
    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<String, D::Error> {
        struct KeyVisitor;
        impl Visitor<'_> for KeyVisitor {
            type Value = String;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a field name")
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<String, E> {
                Ok(v.to_string())
            }
        }
        deserializer.deserialize_identifier(KeyVisitor)
    }
}

struct ParamsSeed(std::sync::Arc<dyn crate::plugin::PluginFactory>);

impl<'de> de::DeserializeSeed<'de> for ParamsSeed {
    type Value = Box<dyn ModuleConfig>;
    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<Self::Value, D::Error> {
        let mut erased = <dyn erased_serde::Deserializer>::erase(deserializer);
        self.0.parse(&mut erased).map_err(de::Error::custom)
    }
}

impl Serialize for ModuleSpec {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut m = serializer.serialize_map(Some(3))?;
        m.serialize_entry("plugin", &self.plugin)?;
        m.serialize_entry("stages", &self.stages)?;
        m.serialize_entry("params", &self.params)?;
        m.end()
    }
}

/// A parsed scenario and where it came from.
#[derive(Debug, Clone)]
pub struct LoadedScenario {
    /// The scenario.
    pub scenario: Scenario,
    /// The file it was read from.
    pub path: PathBuf,
    /// The file's text (for locating fields in messages).
    pub text: String,
    /// The registry it was parsed with (preparation scenarios are parsed with it too).
    pub registry: Registry,
    /// The `--set` overrides applied.
    pub overrides: Vec<String>,
}

impl LoadedScenario {
    /// Folder of the scenario file.
    pub fn dir(&self) -> PathBuf {
        self.path.parent().map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from("."))
    }
}

/// Reads, parses and validates a scenario file, then applies `--set` overrides
/// (`path=value`, e.g. `modules.ice-wall.normal_stress=5e3` or `stages[1].duration=2`).
pub fn load(path: &Path, registry: &Registry, overrides: &[String]) -> Result<LoadedScenario, ScenarioError> {
    let text = read_text(path)?;
    load_str(&text, path, registry, overrides)
}

/// The largest scenario (or sweep or study) file esker reads, bytes: 64 MiB, far above
/// any scenario (the shipped ones are a few kB; a list of a hundred thousand `Explicit`
/// grains is about 10 MB) and far below what would exhaust a machine.
pub const MAX_SCENARIO_BYTES: u64 = 64 << 20;

/// Reads a scenario (or sweep or study) file as text, at most [`MAX_SCENARIO_BYTES`]:
/// a larger file, or one that never ends (`/dev/zero`, a pipe that keeps writing), is
/// refused after reading that much, not read until memory runs out. Text that is not
/// UTF-8 is refused with the line:column of the first bad byte.
pub fn read_text(path: &Path) -> Result<String, ScenarioError> {
    use std::io::Read;
    let io = |source| ScenarioError::Io { path: path.to_path_buf(), source };
    let file = std::fs::File::open(path).map_err(io)?;
    if let Ok(meta) = file.metadata() {
        if meta.is_dir() {
            return Err(ScenarioError::Unreadable { path: path.to_path_buf(), message: "it is a folder, not a scenario file".into() });
        }
        if meta.is_file() && meta.len() > MAX_SCENARIO_BYTES {
            return Err(too_large(path, meta.len()));
        }
    }
    let mut bytes = Vec::new();
    file.take(MAX_SCENARIO_BYTES + 1).read_to_end(&mut bytes).map_err(io)?;
    if bytes.len() as u64 > MAX_SCENARIO_BYTES {
        return Err(too_large(path, bytes.len() as u64));
    }
    String::from_utf8(bytes).map_err(|e| {
        let good = e.utf8_error().valid_up_to();
        let text = String::from_utf8_lossy(&e.as_bytes()[..good]).into_owned();
        let (line, col) = line_col(&text, good);
        ScenarioError::Unreadable { path: path.to_path_buf(), message: format!("{line}:{col}: not UTF-8 text (byte {good})") }
    })
}

fn too_large(path: &Path, len: u64) -> ScenarioError {
    ScenarioError::Unreadable {
        path: path.to_path_buf(),
        message: format!(
            "more than {} MiB{} (the limit of a scenario file); is it a scenario?",
            MAX_SCENARIO_BYTES >> 20,
            if len > MAX_SCENARIO_BYTES + 1 { format!(" ({:.1} MiB)", len as f64 / (1u64 << 20) as f64) } else { String::new() }
        ),
    }
}

/// Like [`load`] from text already read; `path` names it in messages.
pub fn load_str(text: &str, path: &Path, registry: &Registry, overrides: &[String]) -> Result<LoadedScenario, ScenarioError> {
    let with_plugins = registry_with_scenario_plugins(text, path, registry)?;
    let registry = with_plugins.as_ref().unwrap_or(registry);
    let _guard = RegistryGuard::set(registry);
    let mut scenario = parse_ron(text, path)?;
    if !overrides.is_empty() {
        scenario = apply_overrides(&scenario, overrides)?;
    }
    let loaded = LoadedScenario {
        scenario,
        path: path.to_path_buf(),
        text: text.to_string(),
        registry: registry.clone(),
        overrides: overrides.to_vec(),
    };
    loaded.validate()?;
    Ok(loaded)
}

/// The `plugins` field alone, read in a first lightweight pass: the libraries must be
/// registered before the modules (which may name their plugins) are parsed.
#[derive(Deserialize)]
struct PluginsOnly {
    #[serde(default)]
    plugins: Vec<String>,
}

/// `registry` plus the plugin libraries the scenario lists (None when it lists none).
/// A file that does not parse here is left to the full parse to report.
fn registry_with_scenario_plugins(text: &str, path: &Path, registry: &Registry) -> Result<Option<Registry>, ScenarioError> {
    let plugins = match ron::from_str::<PluginsOnly>(text) {
        Ok(p) if !p.plugins.is_empty() => p.plugins,
        _ => return Ok(None),
    };
    let dir = path.parent().unwrap_or(Path::new(""));
    let mut reg = registry.clone();
    for (k, lib) in plugins.iter().enumerate() {
        crate::dynamic::register_library(&mut reg, &dir.join(lib)).map_err(|e| ScenarioError::Invalid {
            location: SourceLocation {
                file: path.to_path_buf(),
                line_col: find_key(text, "plugins", 0).map(|p| line_col(text, p)),
                field: Some(format!("plugins[{k}]")),
            },
            message: e.to_string(),
        })?;
    }
    Ok(Some(reg))
}

fn parse_ron(text: &str, path: &Path) -> Result<Scenario, ScenarioError> {
    parse_ron_text(text, path)
}

/// Parses any RON document with the scenario loader's error reporting (file,
/// line:column, field path). Used for sweep and study files too.
pub fn parse_ron_text<T: serde::de::DeserializeOwned>(text: &str, path: &Path) -> Result<T, ScenarioError> {
    let mut de = ron::Deserializer::from_str(text).map_err(|e| ScenarioError::Parse {
        location: SourceLocation {
            file: path.to_path_buf(),
            line_col: Some((e.position.line, e.position.col)),
            field: None,
        },
        message: tidy_ron_message(e.code.to_string()),
    })?;
    let result: Result<T, serde_path_to_error::Error<ron::Error>> = serde_path_to_error::deserialize(&mut de);
    match result {
        Ok(s) => {
            de.end().map_err(|e| {
                let sp = de.span_error(e);
                ScenarioError::Parse {
                    location: SourceLocation {
                        file: path.to_path_buf(),
                        line_col: Some((sp.position.line, sp.position.col)),
                        field: None,
                    },
                    message: tidy_ron_message(format!("{} (trailing characters after the scenario)", sp.code)),
                }
            })?;
            Ok(s)
        }
        Err(err) => {
            let field = err.path().to_string();
            let field = field.trim_end_matches(".?").trim_end_matches('?').to_string();
            let field = if field == "." || field.is_empty() { None } else { Some(field) };
            let inner = err.into_inner();
            let sp = de.span_error(inner);
            let location = SourceLocation {
                file: path.to_path_buf(),
                line_col: Some((sp.position.line, sp.position.col)),
                field,
            };
            Err(classify(location, sp.code.to_string()))
        }
    }
}

/// ron 0.8 writes "Unexpected field named `x`in `Y`": the missing space is put back.
fn tidy_ron_message(message: String) -> String {
    message.replace("`in `", "` in `")
}

fn classify(location: SourceLocation, message: String) -> ScenarioError {
    let message = tidy_ron_message(message);
    if let Some(rest) = message.find(UNKNOWN_PLUGIN).map(|k| &message[k + UNKNOWN_PLUGIN.len()..]) {
        if let Some((name, tail)) = rest.split_once('`') {
            let known = tail.trim_start_matches("; registered plugins: ").trim_end_matches('"').to_string();
            return ScenarioError::UnknownPlugin { location, name: name.to_string(), known };
        }
    }
    ScenarioError::Parse { location, message }
}

/// Applies `path=value` assignments through a JSON tree of the scenario and parses it
/// back, so overrides get the same checks as the file.
fn apply_overrides(scenario: &Scenario, overrides: &[String]) -> Result<Scenario, ScenarioError> {
    let mut tree = serde_json::to_value(scenario)
        .map_err(|e| ScenarioError::Override { assignment: String::new(), message: e.to_string() })?;
    for assignment in overrides {
        let fail = |message: String| ScenarioError::Override { assignment: assignment.clone(), message };
        let (path, value) = assignment.split_once('=').ok_or_else(|| fail("expected `path=value`".into()))?;
        let value = override_value(value.trim()).map_err(|m| fail(format!("field `{}`: {m}", path.trim())))?;
        let slot = locate_json(&mut tree, path.trim()).map_err(fail)?;
        *slot = value;
    }
    let result: Result<Scenario, _> = serde_path_to_error::deserialize(tree);
    result.map_err(|e| {
        let field = e.path().to_string();
        let message = e.into_inner().to_string();
        ScenarioError::Override { assignment: overrides.join(" "), message: format!("field `{field}`: {message}") }
    })
}

/// The value of a `--set` assignment: JSON, else a RON number, else the text as a string.
/// A number that is not finite (`NaN`, `inf`, `1e400`, which JSON cannot hold and which
/// would reach the scenario as `null`) is refused with that reason.
fn override_value(text: &str) -> Result<serde_json::Value, String> {
    let number = |t: &str| ron::from_str::<f64>(t).ok().or_else(|| t.parse::<f64>().ok());
    match serde_json::from_str::<serde_json::Value>(text) {
        Ok(v) => Ok(v),
        Err(_) => match number(text) {
            Some(x) if x.is_finite() => Ok(serde_json::Value::from(x)),
            Some(x) => Err(format!(
                "`{text}` is not a finite number ({x}); every number in a scenario must be finite (write a string as \"{text}\" with the quotes)"
            )),
            None => Ok(serde_json::Value::String(text.to_string())),
        },
    }
}

/// Whether a `--set` assignment changes only where a run stops: a stage's `duration` or
/// its `steady` test (`stages[i].duration=...`, `stages[i].steady...`). Such changes
/// leave the trajectory up to any point the run has reached as it was, so a stopped run
/// may resume with them ([`crate::build::run_key`]), e.g. to run longer or to stop on a
/// test that tolerates one bin of an observable's resolution.
pub fn is_stop_rule(assignment: &str) -> bool {
    let path = assignment.split_once('=').map_or(assignment, |(p, _)| p).trim();
    let seg = split_path(path);
    seg.len() >= 3
        && seg[0] == "stages"
        && seg[1].starts_with('[')
        && (seg[2] == "steady" || (seg[2] == "duration" && seg.len() == 3))
}

/// Whether a `--set` assignment changes only when checkpoints are taken
/// (`output.checkpoint_interval`, `output.checkpoint_count`): it leaves the trajectory
/// and every output as they were, so it is not part of a run's key
/// ([`crate::build::run_key`], [`crate::build::cache_key`]).
pub fn is_checkpoint_setting(assignment: &str) -> bool {
    let path = assignment.split_once('=').map_or(assignment, |(p, _)| p).trim();
    matches!(path, "output.checkpoint_interval" | "output.checkpoint_count")
}

/// `text` without its checkpoint settings (`checkpoint_interval: ...`,
/// `checkpoint_count: ...`, with a comma that follows): what a run's key hashes, so
/// that these settings, which do not change the trajectory, do not change the key.
/// A text without them is returned as it is (the keys of existing scenarios stay).
pub fn without_checkpoint_settings(text: &str) -> String {
    let mut out = text.to_string();
    for key in ["checkpoint_interval", "checkpoint_count"] {
        while let Some(at) = find_key(&out, key, 0) {
            let bytes = out.as_bytes();
            let colon = at + out[at..].find(':').expect("find_key saw the colon");
            let mut depth = 0i32;
            let mut end = colon + 1;
            let mut comma = false;
            while end < bytes.len() {
                match bytes[end] {
                    b'(' | b'[' => depth += 1,
                    b')' | b']' if depth == 0 => break,
                    b')' | b']' => depth -= 1,
                    b',' if depth == 0 => {
                        end += 1;
                        comma = true;
                        break;
                    }
                    _ => {}
                }
                end += 1;
            }
            let mut start = at;
            if comma {
                // `a, checkpoint_interval: x, b` → `a, b`
                while end < bytes.len() && bytes[end].is_ascii_whitespace() {
                    end += 1;
                }
            } else {
                // `a, checkpoint_interval: x)` → `a)`
                while end > 0 && bytes[end - 1].is_ascii_whitespace() {
                    end -= 1;
                }
                while start > 0 && bytes[start - 1].is_ascii_whitespace() {
                    start -= 1;
                }
                if start > 0 && bytes[start - 1] == b',' {
                    start -= 1;
                }
            }
            out.replace_range(start..end, "");
        }
    }
    out
}

/// Splits `a.b[2].c` into segments `a`, `b`, `[2]`, `c`.
fn split_path(path: &str) -> Vec<String> {
    let mut out = Vec::new();
    for part in path.split('.') {
        let mut rest = part;
        while let Some(k) = rest.find('[') {
            if k > 0 {
                out.push(rest[..k].to_string());
            }
            let end = rest[k..].find(']').map(|e| e + k).unwrap_or(rest.len() - 1);
            out.push(rest[k..=end].to_string());
            rest = &rest[end + 1..];
        }
        if !rest.is_empty() {
            out.push(rest.to_string());
        }
    }
    out
}

fn locate_json<'a>(tree: &'a mut serde_json::Value, path: &str) -> Result<&'a mut serde_json::Value, String> {
    let mut node = tree;
    let segments = split_path(path);
    if segments.is_empty() {
        return Err("empty path".into());
    }
    for seg in &segments {
        // Enum variants serialise as one-key objects ({"Lattice": {...}}, {"Some": ...}
        // does not occur in JSON); step through a lone variant key transparently.
        let variant = match &*node {
            serde_json::Value::Object(map) if map.len() == 1 && !map.contains_key(seg.as_str()) => {
                map.keys().next().filter(|k| k.chars().next().is_some_and(|c| c.is_ascii_uppercase())).cloned()
            }
            _ => None,
        };
        if let Some(k) = variant {
            node = node.get_mut(&k).expect("key exists");
        }
        node = if let Some(idx) = seg.strip_prefix('[').and_then(|s| s.strip_suffix(']')) {
            let k: usize = idx.parse().map_err(|_| format!("`{seg}` is not an index"))?;
            match node {
                serde_json::Value::Array(a) => {
                    let len = a.len();
                    a.get_mut(k).ok_or_else(|| format!("index {k} out of range (length {len})"))?
                }
                _ => return Err(format!("`{seg}` indexes something that is not a list")),
            }
        } else {
            match node {
                serde_json::Value::Object(map) => {
                    if !map.contains_key(seg.as_str()) {
                        let keys: Vec<_> = map.keys().cloned().collect();
                        return Err(format!("no field `{seg}`; fields here: {}", keys.join(", ")));
                    }
                    map.get_mut(seg.as_str()).expect("checked")
                }
                serde_json::Value::Array(list) => {
                    // `modules.ice-wall` picks the module of that plugin and steps into its params.
                    let pos = list
                        .iter()
                        .position(|m| m.get("plugin").and_then(|p| p.as_str()) == Some(seg.as_str()))
                        .ok_or_else(|| format!("no module with plugin `{seg}`"))?;
                    list[pos].get_mut("params").ok_or_else(|| format!("module `{seg}` has no params"))?
                }
                serde_json::Value::Null => return Err(format!("`{seg}`: the value here is None; set the whole field")),
                _ => return Err(format!("`{seg}` does not exist here")),
            }
        };
    }
    Ok(node)
}

impl LoadedScenario {
    /// Locates a field path in the file's text, best effort (1-based line, column).
    pub fn locate(&self, field: &str) -> Option<(usize, usize)> {
        let text = &self.text;
        let mut cursor = 0usize;
        let mut last: Option<usize> = None;
        let mut parent = String::new();
        for seg in split_path(field) {
            if let Some(idx) = seg.strip_prefix('[').and_then(|s| s.strip_suffix(']')) {
                let k: usize = idx.parse().ok()?;
                let marker = match parent.as_str() {
                    "modules" => "plugin",
                    "stages" => "name",
                    _ => return last.map(|p| line_col(text, p)),
                };
                for _ in 0..=k {
                    let p = find_key(text, marker, cursor)?;
                    cursor = p + marker.len();
                    last = Some(p);
                }
            } else {
                let p = find_key(text, &seg, cursor)?;
                cursor = p + seg.len();
                last = Some(p);
            }
            parent = seg;
        }
        last.map(|p| line_col(text, p))
    }

    /// Where a field is, or else where the nearest enclosing field that the text writes
    /// is (a parameter left at its default is named by its module's entry).
    fn location(&self, field: &str) -> SourceLocation {
        let mut path = field.to_string();
        let line_col = loop {
            if let Some(lc) = self.locate(&path) {
                break Some(lc);
            }
            match path.rfind(['.', '[']) {
                Some(k) if k > 0 => path.truncate(k),
                _ => break None,
            }
        };
        SourceLocation { file: self.path.clone(), line_col, field: Some(field.to_string()) }
    }

    /// Refuses unphysical or inconsistent values before the run starts.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let s = &self.scenario;
        let mut errs: Vec<(String, String)> = Vec::new();
        let mut bad = |field: &str, msg: String| errs.push((field.to_string(), msg));

        // Numbers that are not finite first: NaN passes every range check below (each
        // comparison is false) and ∞ would be reported as out of range. An expectation's
        // bound may be ±∞ (no bound).
        for nf in crate::finite::non_finite(s) {
            if nf.path.starts_with("expect") && nf.value.is_infinite() {
                continue;
            }
            let how = if nf.value.is_nan() {
                "NaN is not a number".to_string()
            } else {
                format!("{} is not a finite number (a literal beyond ±1.8e308, such as 1e400, reads as ∞)", nf.value)
            };
            bad(&nf.path, format!("{how}; every number in a scenario must be finite"));
        }
        let ip = &s.integration;
        if !(ip.safety_factor > 0.0 && ip.safety_factor < 1.0) {
            bad(
                "integration.safety_factor",
                format!(
                    "safety factor ε = {} must lie in (0, 1); the paper uses 0.07 and ε above ~0.3 is close to the stability limit",
                    ip.safety_factor
                ),
            );
        }
        if let Some(dt) = ip.time_step {
            if !(dt > 0.0 && dt.is_finite()) {
                bad("integration.time_step", format!("time step {dt} s must be positive"));
            }
        }
        if !(ip.skin > 0.0 && ip.skin.is_finite()) {
            bad("integration.skin", format!("skin {} must be positive (fraction of the mean radius)", ip.skin));
        }
        if !(ip.max_overlap > 0.0 && ip.max_overlap <= 1.0) {
            bad("integration.max_overlap", format!("max_overlap {} must lie in (0, 1]", ip.max_overlap));
        }
        if s.stages.is_empty() {
            bad("stages", "a scenario needs at least one stage".into());
        }
        for (k, st) in s.stages.iter().enumerate() {
            if !(st.duration > 0.0 && st.duration.is_finite()) {
                bad(&format!("stages[{k}].duration"), format!("stage duration {} s must be positive", st.duration));
            }
            if let Some(ss) = &st.steady {
                if !(ss.window > 0.0) {
                    bad(&format!("stages[{k}].steady.window"), "window must be positive".into());
                }
            }
            if s.stages[..k].iter().any(|o| o.name == st.name) {
                bad(&format!("stages[{k}].name"), format!("stage name `{}` is used twice", st.name));
            }
        }
        if !(s.output.interval > 0.0 && s.output.interval.is_finite()) {
            bad("output.interval", format!("output interval {} s must be positive", s.output.interval));
        }
        if let Some(ci) = s.output.checkpoint_interval {
            if !(ci > 0.0 && ci.is_finite()) {
                bad("output.checkpoint_interval", format!("checkpoint interval {ci} s (wall clock) must be positive"));
            }
        }
        if let Some(fi) = s.output.fields_interval {
            if !(fi > 0.0) {
                bad("output.fields_interval", format!("fields interval {fi} s must be positive"));
            }
        }
        match &s.grains {
            Some(GrainSource::Lattice(l)) => {
                check_radius(&mut bad, "grains.radius", l.radius);
                check_density(&mut bad, "grains.density", l.density);
                if !(l.spacing >= 2.0 * l.radius.1) {
                    bad("grains.spacing", format!("spacing {} m is below the largest diameter {} m", l.spacing, 2.0 * l.radius.1));
                }
                if !(0.0..=1.0).contains(&l.jitter) {
                    bad("grains.jitter", format!("jitter {} must lie in [0, 1]", l.jitter));
                }
                let (nx, ny, nz) = l.counts;
                if nx == 0 || ny == 0 || nz == 0 {
                    bad("grains.counts", format!("a lattice of {nx} × {ny} × {nz} grains has no grains"));
                }
                if let Some(d) = &s.domain {
                    let n = [nx, ny, nz];
                    for a in 0..3 {
                        let (lo, hi) = (l.lo[a], l.lo[a] + n[a] as f64 * l.spacing);
                        if outside(lo, hi, d.lo[a], d.hi[a]) {
                            bad(
                                "grains.lo",
                                format!(
                                    "the lattice spans {} = [{lo}, {hi}] m ({} grains × spacing {} m from lo), outside the box's [{}, {}] m; move `lo`, lower `counts` or enlarge `domain`",
                                    AXES[a], n[a], l.spacing, d.lo[a], d.hi[a]
                                ),
                            );
                            break;
                        }
                    }
                }
            }
            Some(GrainSource::Random(r)) => {
                check_radius(&mut bad, "grains.radius", r.radius);
                check_density(&mut bad, "grains.density", r.density);
                if !(0.0..1.0).contains(&r.allowed_overlap) {
                    bad("grains.allowed_overlap", format!("allowed_overlap {} must lie in [0, 1)", r.allowed_overlap));
                }
                if (0..3).any(|a| !(r.hi[a] > r.lo[a])) {
                    bad("grains.hi", "region upper corner must be above the lower corner".into());
                } else if (0..3).any(|a| r.hi[a] - r.lo[a] < 2.0 * r.radius.0) {
                    bad("grains.hi", format!("the region is narrower than the smallest grain's diameter {} m on some axis", 2.0 * r.radius.0));
                } else if r.count == 0 {
                    bad("grains.count", "`count: 0` places no grains".into());
                } else {
                    let phi = random_fraction(r);
                    if phi > MAX_RANDOM_FRACTION {
                        bad(
                            "grains.count",
                            format!(
                                "{} grains of radius {}-{} m in the region ({:.4e} m³) fill a volume fraction of {:.3}{}; random placement without overlap jams near 0.38 and cannot place more than {MAX_RANDOM_FRACTION} of the volume: lower `count` (at most about {}), enlarge the region or use a `Lattice`",
                                r.count,
                                r.radius.0,
                                r.radius.1,
                                (0..3).map(|a| r.hi[a] - r.lo[a]).product::<f64>(),
                                phi,
                                if r.allowed_overlap > 0.0 { " (counting the allowed overlap)" } else { "" },
                                (r.count as f64 * 0.38 / phi).floor()
                            ),
                        );
                    }
                }
                if let Some(d) = &s.domain {
                    if (0..3).any(|a| outside(r.lo[a], r.hi[a], d.lo[a], d.hi[a])) {
                        bad("grains.lo", "the placement region reaches outside the box (`domain`); grains would start outside it".into());
                    }
                }
            }
            Some(GrainSource::Explicit(e)) => {
                check_density(&mut bad, "grains.density", e.density);
                if e.grains.is_empty() {
                    bad("grains.grains", "the list of grains is empty".into());
                }
                for (k, g) in e.grains.iter().enumerate() {
                    if !(g.radius > 0.0 && g.radius.is_finite()) {
                        bad(&format!("grains.grains[{k}].radius"), format!("radius {} m must be positive", g.radius));
                    }
                    if let Some(rho) = g.density {
                        check_density(&mut bad, &format!("grains.grains[{k}].density"), rho);
                    }
                    if g.kind == 0 {
                        bad(&format!("grains.grains[{k}].type"), "type 0: types are numbered 1, 2, 3, ... as in LAMMPS".into());
                    }
                }
            }
            Some(GrainSource::Tiled(t)) => {
                if t.columns == 0 || t.rows == 0 {
                    bad("grains.columns", "a tiled packing needs at least one column and one row".into());
                }
                if t.flank_columns > t.columns {
                    bad("grains.flank_columns", format!("flank_columns {} exceeds columns {}", t.flank_columns, t.columns));
                }
                if t.flank_rows > t.rows {
                    bad("grains.flank_rows", format!("flank_rows {} exceeds rows {}", t.flank_rows, t.rows));
                }
                if !(t.flank_angle > 0.0 && t.flank_angle <= 90.0) {
                    bad("grains.flank_angle", format!("flank angle {}° must lie in (0, 90]", t.flank_angle));
                }
                if !(t.headroom >= 0.0) {
                    bad("grains.headroom", "headroom must be ≥ 0".into());
                }
            }
            Some(GrainSource::Prepared(p)) => {
                if let Some(c) = &p.cut {
                    if !(c.angle > 0.0 && c.angle <= 90.0) {
                        bad("grains.cut.angle", format!("flank angle {}° must lie in (0, 90]", c.angle));
                    }
                }
            }
            Some(GrainSource::LammpsData(spec)) | Some(GrainSource::Csv(spec)) => {
                if spec.file.trim().is_empty() {
                    bad("grains.file", "the file name is empty".into());
                }
                check_density(&mut bad, "grains.density", spec.density);
                if spec.fixed_types.contains(&0) {
                    bad("grains.fixed_types", "type 0: types are numbered 1, 2, 3, ... as in LAMMPS".into());
                }
            }
            Some(GrainSource::File(_)) | None => {}
        }
        if let Some(d) = &s.domain {
            if (0..3).any(|a| !(d.hi[a] > d.lo[a])) {
                bad("domain.hi", "the box's upper corner must lie above its lower corner on every axis".into());
            }
        }
        let derives_domain =
            matches!(s.grains, Some(GrainSource::Prepared(_)) | Some(GrainSource::Tiled(_)) | Some(GrainSource::LammpsData(_)));
        if s.grains.is_some() && s.domain.is_none() && !derives_domain {
            let why = if matches!(s.grains, Some(GrainSource::Csv(_))) { " (a CSV table has no box)" } else { "" };
            bad("domain", format!("a scene with grains needs a `domain`{why}"));
        }
        for (k, m) in s.modules.iter().enumerate() {
            if let Some(j) = s.modules[..k].iter().position(|o| o.plugin == m.plugin) {
                bad(
                    &format!("modules[{k}]"),
                    format!(
                        "module `{}` is listed twice (modules[{j}] and modules[{k}]); every module acts once per step, so a second copy would act twice (gravity listed twice doubles gravity): keep one",
                        m.plugin
                    ),
                );
            }
            if let Some(st) = &m.stages {
                for name in st {
                    if !s.stages.iter().any(|x| &x.name == name) {
                        bad(&format!("modules[{k}].stages"), format!("module `{}` names stage `{name}`, which does not exist", m.plugin));
                    }
                }
            }
            for ParamError { field, message } in m.params.validate() {
                bad(&format!("modules[{k}].params.{field}"), format!("{}: {message}", m.plugin));
            }
        }
        if let Some((field, message)) = errs.into_iter().next() {
            return Err(ScenarioError::Invalid { location: self.location(&field), message });
        }
        Ok(())
    }
}

const AXES: [&str; 3] = ["x", "y", "z"];

/// Whether [lo, hi] reaches outside [box_lo, box_hi] (beyond rounding).
fn outside(lo: f64, hi: f64, box_lo: f64, box_hi: f64) -> bool {
    let tol = 1e-9 * (box_hi - box_lo).abs().max(1e-12);
    lo < box_lo - tol || hi > box_hi + tol
}

/// The volume fraction above which a `Random` source is refused up front: random
/// sequential placement of equal spheres jams at about 0.38 of the volume, so no number
/// of attempts places more (polydisperse radii gain a little; below the limit, a
/// placement that cannot finish gives up after 200 attempts per grain).
pub const MAX_RANDOM_FRACTION: f64 = 0.40;

/// The volume fraction a `Random` source asks for: `count` grains of the mean volume of
/// radii uniform in the range (shrunk by the allowed overlap) over the region's volume.
pub fn random_fraction(r: &RandomSpec) -> f64 {
    let (a, b) = r.radius;
    let mean_r3 = if b > a { (b.powi(4) - a.powi(4)) / (4.0 * (b - a)) } else { a.powi(3) };
    let shrink = (1.0 - 0.5 * r.allowed_overlap).powi(3);
    let volume: f64 = (0..3).map(|k| r.hi[k] - r.lo[k]).product();
    r.count as f64 * 4.0 / 3.0 * std::f64::consts::PI * mean_r3 * shrink / volume
}

fn check_radius(bad: &mut impl FnMut(&str, String), field: &str, r: (f64, f64)) {
    if !(r.0 > 0.0 && r.0.is_finite()) {
        bad(field, format!("radius {} m must be positive", r.0));
    } else if !(r.1 >= r.0 && r.1.is_finite()) {
        bad(field, format!("radius range ({}, {}) m must be (min, max) with max ≥ min", r.0, r.1));
    }
}

fn check_density(bad: &mut impl FnMut(&str, String), field: &str, rho: f64) {
    if !(rho > 0.0 && rho.is_finite()) {
        bad(field, format!("density {rho} kg/m³ must be positive"));
    }
}

fn find_key(text: &str, key: &str, from: usize) -> Option<usize> {
    let bytes = text.as_bytes();
    let mut start = from;
    while let Some(p) = text.get(start..)?.find(key) {
        let at = start + p;
        let before_ok = at == 0 || !(bytes[at - 1].is_ascii_alphanumeric() || bytes[at - 1] == b'_');
        let after = text[at + key.len()..].trim_start();
        if before_ok && after.starts_with(':') {
            return Some(at);
        }
        start = at + key.len();
    }
    None
}

/// The 1-based line and column of a byte position in `text`.
pub(crate) fn line_col_of(text: &str, pos: usize) -> (usize, usize) {
    line_col(text, pos)
}

fn line_col(text: &str, pos: usize) -> (usize, usize) {
    let before = &text[..pos];
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map(|k| pos - k).unwrap_or(pos + 1);
    (line, col)
}

#[cfg(test)]
mod tests {
    use super::is_stop_rule;

    #[test]
    fn stop_rules_are_a_stage_duration_or_its_steady_test() {
        for a in ["stages[0].duration=20", "stages[1].steady.min_time=3", "stages[0].steady.tolerances[0]=[\"channel_width\", 0.04]", " stages[2].steady = None"] {
            assert!(is_stop_rule(a), "{a}");
        }
        for a in ["seed=3", "stages[0].name=x", "modules[0].params.friction=0.3", "output.interval=0.1", "stages.duration=3", "stages[0].duration.x=1"] {
            assert!(!is_stop_rule(a), "{a}");
        }
    }
}
