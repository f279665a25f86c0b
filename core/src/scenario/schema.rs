//! The scenario schema: the types a scenario file is read into, with their defaults and
//! their serde forms (every struct refuses unknown fields). Nothing here reads a file or
//! checks a value: [`super::load`] parses, [`super::validate`] checks.
//!
//! May import the foundations (`crate::error`, `crate::neighbors` for the cell order) and
//! the plugin traits ([`ModuleConfig`], the typed parameters of a module); nothing above.

use std::fmt;

use glam::DVec3;
use serde::de::{self, MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::plugin::ModuleConfig;
pub use crate::stage::{StageSpec, SteadySpec};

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
    /// modules use, paths relative to this file. A front end registers them before the
    /// scenario is parsed (`crate::dynamic::register_scenario_libraries`); parsing itself
    /// loads nothing.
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
    /// [`crate::prepare`]): preparation stages that sweeps and reruns share.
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
    /// Faces of the box that grains may leave through (LAMMPS's `f` boundary with
    /// `thermo_modify lost ignore`): any of `x-`, `x+`, `y-`, `y+`, `z-`, `z+`, each once,
    /// none on a periodic axis; e.g. `open_faces: ["x+", "z+"]`. A grain whose centre has
    /// crossed an open face is removed at the next neighbour-list build and counted in the
    /// `grains_lost` observable (and in `summary.json`); one that leaves through any other
    /// face still stops the run as unstable. Empty (the default): every face is closed,
    /// and the scene reports no `grains_lost` column. (Always serialised, so that
    /// `--set domain.open_faces=[...]` opens faces of a file that lists none.)
    #[serde(default)]
    pub open_faces: Vec<String>,
}

/// The names of the box's faces, in the order [`DomainSpec::open_face_mask`] indexes
/// them: `x-`, `x+`, `y-`, `y+`, `z-`, `z+`.
pub const FACE_NAMES: [&str; 6] = ["x-", "x+", "y-", "y+", "z-", "z+"];

impl DomainSpec {
    /// The open faces as a mask in [`FACE_NAMES`] order (`2 * axis` the lower face,
    /// `2 * axis + 1` the upper); unknown names are left out (validation refuses them).
    pub fn open_face_mask(&self) -> [bool; 6] {
        let mut m = [false; 6];
        for f in &self.open_faces {
            if let Some(k) = FACE_NAMES.iter().position(|n| n == f) {
                m[k] = true;
            }
        }
        m
    }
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

impl Serialize for ModuleSpec {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut m = serializer.serialize_map(Some(3))?;
        m.serialize_entry("plugin", &self.plugin)?;
        m.serialize_entry("stages", &self.stages)?;
        m.serialize_entry("params", &self.params)?;
        m.end()
    }
}

/// Reads a struct key as an identifier (RON field names are identifiers, not strings).
pub(super) struct KeySeed;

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
