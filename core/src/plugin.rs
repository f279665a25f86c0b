//! Plugin interfaces and the registry of named factories.
//!
//! esker's physics lives in modules that a scenario lists by name. Three batch-level
//! traits cover the grain scene:
//!
//! - [`ContactLaw`]: forces of a chunk of grain pairs and of grain-wall contacts. The
//!   core calls it once per chunk of pairs (a few thousand), never once per contact, so
//!   the law's inner loop stays monomorphic and the dispatch cost vanishes.
//! - [`BoundaryCondition`]: walls, body forces and constraints (gravity, the ice wall,
//!   lateral walls, frozen layers): one call per step per hook.
//! - [`FluidCoupling`]: a pore-fluid solver that advances with the grains and adds its
//!   forces to them (the Darcy solver).
//!
//! A fourth kind of module is a whole [`Model`] (the continuum channel model), which the
//! runner drives instead of the grain scene.
//!
//! Plugins register [`PluginFactory`]s into a [`Registry`] from a bevy-style
//! [`Plugin::build`]; a scenario module `(plugin: "ice-wall", params: (...))` is parsed by
//! the factory of that name into a typed configuration, validated, and built into a
//! [`ModuleInstance`]. A module the scene does not list is never built and costs nothing.

use std::collections::BTreeMap;
use std::fmt::Debug;
use std::path::PathBuf;
use std::sync::Arc;

use glam::DVec3;
use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::error::{ModelError, ParamError};
use crate::geometry::{Domain, WallSet};
use crate::grains::GrainSet;
use crate::model::{Model, ObservableInfo};

/// The mutable state of a grain scene that modules see.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct World {
    /// The grains.
    pub grains: GrainSet,
    /// The walls.
    pub walls: WallSet,
    /// The box.
    pub domain: Domain,
    /// Simulation time, s.
    pub time: f64,
    /// Time step Δt, s.
    pub dt: f64,
    /// Steps taken.
    pub step: u64,
    /// Uniform gravitational acceleration g, set by the gravity module (zero without it);
    /// the core applies m g to every grain in its integration sweep, m/s².
    pub gravity: DVec3,
    /// Name of the current stage.
    pub stage: String,
    /// Pore-fluid boundary conditions, set by a module such as `channel-bc` and read by
    /// the fluid solver (None: the solver's default, see [`crate::fluid`]).
    #[serde(default)]
    pub fluid_boundary: Option<crate::fluid::FluidBoundary>,
}

impl Default for Domain {
    fn default() -> Self {
        Domain { lo: DVec3::ZERO, hi: DVec3::ONE, periodic: [false; 3] }
    }
}

/// The grain state a contact law reads, one slice per vector component (the DEM
/// kernel's hot arrays, [`crate::kernel`]); every slice has one entry per grain, in the
/// kernel's current (cell) order.
#[derive(Clone, Copy)]
pub struct GrainArrays<'a> {
    /// Centre position x, y, z, m.
    pub position: [&'a [f64]; 3],
    /// Velocity, m/s.
    pub velocity: [&'a [f64]; 3],
    /// Angular velocity ω, rad/s.
    pub angular_velocity: [&'a [f64]; 3],
    /// Radius, m.
    pub radius: &'a [f64],
    /// Mass, kg.
    pub mass: &'a [f64],
}

impl GrainArrays<'_> {
    /// Number of grains.
    #[inline]
    pub fn len(&self) -> usize {
        self.radius.len()
    }
    /// Whether there are no grains.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.radius.is_empty()
    }
    /// Position of grain `k`, m.
    #[inline]
    pub fn position_of(&self, k: usize) -> DVec3 {
        DVec3::new(self.position[0][k], self.position[1][k], self.position[2][k])
    }
    /// Velocity of grain `k`, m/s.
    #[inline]
    pub fn velocity_of(&self, k: usize) -> DVec3 {
        DVec3::new(self.velocity[0][k], self.velocity[1][k], self.velocity[2][k])
    }
    /// Angular velocity of grain `k`, rad/s.
    #[inline]
    pub fn angular_velocity_of(&self, k: usize) -> DVec3 {
        DVec3::new(self.angular_velocity[0][k], self.angular_velocity[1][k], self.angular_velocity[2][k])
    }
}

/// Read-only inputs of a contact-law block call.
#[derive(Clone, Copy)]
pub struct PairContext<'a> {
    /// Grain state (positions, velocities, radii, masses), per component.
    pub grains: GrainArrays<'a>,
    /// The box (for minimum-image separations along periodic axes).
    pub domain: &'a Domain,
    /// Time step, s.
    pub dt: f64,
}

/// One block of candidate pairs `(i[k], j[k])` with their tangential springs and the
/// slots for their results, all per component. The core hands a law a few hundred to a
/// few thousand pairs per call.
pub struct PairBlock<'a> {
    /// First grain of each pair (lower index), indices into [`GrainArrays`].
    pub i: &'a [u32],
    /// Second grain of each pair.
    pub j: &'a [u32],
    /// Tangential spring δ_t of each pair as seen from grain `i`, m (x, y, z); updated in
    /// place.
    pub history: [&'a mut [f64]; 3],
    /// Output: each pair's force and torques, per component (so that a vectorised law
    /// stores whole vectors).
    pub result: PairResults<'a>,
    /// Output, only on sampled steps (empty slices otherwise): magnitude of the normal
    /// force, N (0 when not touching), for the contact pressure of Fig 9.
    pub normal_force: &'a mut [f64],
    /// Output, only on sampled steps (empty otherwise): overlap δ_n = r_i + r_j − |x_j −
    /// x_i|, m (≤ 0 when not touching), for the contact count.
    pub overlap: &'a mut [f64],
}

impl PairBlock<'_> {
    /// Number of pairs in the block.
    #[inline]
    pub fn len(&self) -> usize {
        self.i.len()
    }
    /// Whether the block is empty.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.i.is_empty()
    }
    /// Whether this step is sampled (the diagnostic outputs are to be written).
    #[inline]
    pub fn diagnostics(&self) -> bool {
        !self.normal_force.is_empty()
    }
}

/// The per-component output slots of a [`PairBlock`]: force on `i` (N), torque on `i`
/// and torque on `j` (N m), one slice per component, each as long as the block.
pub struct PairResults<'a> {
    /// Force on grain `i` (x, y, z), N.
    pub force: [&'a mut [f64]; 3],
    /// Torque on grain `i` (x, y, z), N m.
    pub torque_i: [&'a mut [f64]; 3],
    /// Torque on grain `j` (x, y, z), N m.
    pub torque_j: [&'a mut [f64]; 3],
}

impl PairResults<'_> {
    /// Number of slots.
    #[inline]
    pub fn len(&self) -> usize {
        self.force[0].len()
    }
    /// Whether there are none.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Whether all nine slices have `n` entries.
    pub fn all_len(&self, n: usize) -> bool {
        self.force.iter().chain(&self.torque_i).chain(&self.torque_j).all(|s| s.len() == n)
    }
    /// Writes pair `k`'s result.
    #[inline]
    pub fn set(&mut self, k: usize, r: PairResult) {
        for a in 0..3 {
            self.force[a][k] = r.force[a];
            self.torque_i[a][k] = r.torque_i[a];
            self.torque_j[a][k] = r.torque_j[a];
        }
    }
    /// Pair `k`'s result.
    #[inline]
    pub fn get(&self, k: usize) -> PairResult {
        PairResult {
            force: [self.force[0][k], self.force[1][k], self.force[2][k]],
            torque_i: [self.torque_i[0][k], self.torque_i[1][k], self.torque_i[2][k]],
            torque_j: [self.torque_j[0][k], self.torque_j[1][k], self.torque_j[2][k]],
        }
    }
    /// Sets every slot to zero.
    pub fn fill_zero(&mut self) {
        for s in self.force.iter_mut().chain(self.torque_i.iter_mut()).chain(self.torque_j.iter_mut()) {
            s.fill(0.0);
        }
    }
}

/// What a pair passes on to its grains each step.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PairResult {
    /// Force on grain `i` (grain `j` gets the opposite), N.
    pub force: [f64; 3],
    /// Torque on grain `i`, N m.
    pub torque_i: [f64; 3],
    /// Torque on grain `j`, N m.
    pub torque_j: [f64; 3],
}

/// Inputs of one grain pair, for [`PairLaw::pair`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PairInput {
    /// Separation x_j − x_i (minimum image), m.
    pub d: DVec3,
    /// Radius of grain i, m.
    pub ri: f64,
    /// Radius of grain j, m.
    pub rj: f64,
    /// Velocity of grain i, m/s.
    pub vi: DVec3,
    /// Velocity of grain j, m/s.
    pub vj: DVec3,
    /// Angular velocity of grain i, rad/s.
    pub wi: DVec3,
    /// Angular velocity of grain j, rad/s.
    pub wj: DVec3,
    /// Mass of grain i, kg (for mass-scaled damping).
    pub mi: f64,
    /// Mass of grain j, kg.
    pub mj: f64,
}

/// Result of one pair: forces and torques (N, N m) and diagnostics.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PairForce {
    /// Force on grain `i` (grain `j` gets the opposite), N.
    pub force: DVec3,
    /// Torque on grain `i`, N m.
    pub torque_i: DVec3,
    /// Torque on grain `j`, N m.
    pub torque_j: DVec3,
    /// Magnitude of the normal force, N (0 when not touching).
    pub normal_force: f64,
    /// Overlap δ_n = r_i + r_j − |x_j − x_i|, m (≤ 0 when not touching).
    pub overlap: f64,
}

/// One grain touching one wall, filled by the core; the law writes `force`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WallContact {
    /// Grain index.
    pub grain: u32,
    /// Wall index.
    pub wall: u32,
    /// Overlap r − distance, m (> 0).
    pub overlap: f64,
    /// Approach speed along the wall normal (positive when closing), m/s.
    pub approach_speed: f64,
    /// Output: normal force magnitude pushing the grain away from the wall, N (≥ 0).
    pub force: f64,
}

/// Inputs of a grain-wall contact call.
#[derive(Clone, Copy)]
pub struct WallContext<'a> {
    /// Grain state, per component.
    pub grains: GrainArrays<'a>,
    /// The box.
    pub domain: &'a Domain,
    /// Time step, s.
    pub dt: f64,
}

/// A grain-grain and grain-wall contact law, called on blocks of pairs.
///
/// Most laws implement the simpler [`PairLaw`] (one function per pair) and get this
/// trait from a blanket implementation whose block loop the compiler vectorises for the
/// CPU at hand ([`crate::kernel::pairs`]). Implement `ContactLaw` directly only to own
/// the block loop (a law in a plugin library does, through the C ABI adapter).
pub trait ContactLaw: Send + Sync {
    /// The module name.
    fn name(&self) -> &str;
    /// Largest contact stiffness among the grains, N/m (for Δt, Eq 13).
    fn max_stiffness(&self, grains: &GrainSet) -> f64;
    /// Called once per step, before [`ContactLaw::wall_forces`] and the first
    /// [`ContactLaw::pair_block`], with the step's grain state (a law that needs another
    /// layout copies it here). Default: nothing.
    fn begin_step(&self, _grains: &GrainArrays<'_>) {}
    /// Forces of a block of pairs; returns the largest overlap of the block as a fraction
    /// of the smaller radius, max(0, δ_n / min(r_i, r_j)), so the core can stop a run
    /// whose contacts are too soft.
    fn pair_block(&self, ctx: &PairContext<'_>, block: &mut PairBlock<'_>) -> f64;
    /// Normal forces of a chunk of grain-wall contacts (walls are frictionless).
    fn wall_forces(&self, ctx: &WallContext<'_>, contacts: &mut [WallContact]);
    /// The error that stopped the law, if any (a dynamic plugin that failed or panicked
    /// inside [`ContactLaw::pair_block`] or another call). The scene checks it after each
    /// batch of calls and stops the run with [`ModelError::Module`]. Laws that cannot fail
    /// keep the default.
    fn failure(&self) -> Option<String> {
        None
    }
}

/// A contact law written one pair at a time. The blanket implementation of
/// [`ContactLaw`] runs [`PairLaw::pair`] over each block in a loop that gathers the
/// per-component grain arrays and that the compiler vectorises (AVX-512, AVX2 or
/// scalar, picked at run time), so `pair` should be branch-free: compute both sides of a
/// condition and select (`if c { a } else { b }` on plain values compiles to a select),
/// and mark it `#[inline(always)]`. No fused multiply-add: the bits then do not depend on
/// the vector width.
pub trait PairLaw: Send + Sync + 'static {
    /// The module name.
    fn name(&self) -> &str;
    /// Largest contact stiffness among the grains, N/m (for Δt, Eq 13).
    fn max_stiffness(&self, grains: &GrainSet) -> f64;
    /// Force and torques of one pair at time step `dt` (s); `history` is the pair's
    /// tangential spring (m), updated in place.
    fn pair(&self, dt: f64, input: &PairInput, history: &mut DVec3) -> PairForce;
    /// Normal forces of a chunk of grain-wall contacts (walls are frictionless).
    fn wall_forces(&self, ctx: &WallContext<'_>, contacts: &mut [WallContact]);
    /// The block loop itself; returns the block's largest
    /// [`overlap_fraction_bits`](crate::kernel::pairs::overlap_fraction_bits) as a
    /// double. The default calls [`PairLaw::pair`] pair by pair
    /// ([`pair_rows_each`](crate::kernel::pairs::pair_rows_each)). A law may replace it
    /// with a loop of its own that gives the same bits, for instance split into phases
    /// so that fewer values are live at once (Hookean-Coulomb does). It is inlined into
    /// the core's per-CPU versions of the loop, so mark it `#[inline(always)]` and keep
    /// it branch-free.
    ///
    /// # Safety
    /// The caller keeps the [`PairRows`](crate::kernel::pairs::PairRows) contract
    /// (lengths and indices checked), so the loop may read without bounds checks.
    #[inline(always)]
    unsafe fn pair_rows<const DIAG: bool>(&self, rows: crate::kernel::pairs::PairRows<'_>) -> f64
    where
        Self: Sized,
    {
        // SAFETY: the caller's contract.
        unsafe { crate::kernel::pairs::pair_rows_each::<Self, DIAG>(self, rows) }
    }
}

impl<L: PairLaw> ContactLaw for L {
    fn name(&self) -> &str {
        PairLaw::name(self)
    }
    fn max_stiffness(&self, grains: &GrainSet) -> f64 {
        PairLaw::max_stiffness(self, grains)
    }
    fn pair_block(&self, ctx: &PairContext<'_>, block: &mut PairBlock<'_>) -> f64 {
        crate::kernel::pairs::run_block(self, ctx, block)
    }
    fn wall_forces(&self, ctx: &WallContext<'_>, contacts: &mut [WallContact]) {
        PairLaw::wall_forces(self, ctx, contacts)
    }
}

/// Walls, body forces and constraints. Each hook is called once per step.
pub trait BoundaryCondition: Send + Sync {
    /// The module name.
    fn name(&self) -> &str;
    /// A stage in which the module is active begins (place walls, mark grains...).
    fn begin_stage(&mut self, _world: &mut World) -> Result<(), ModelError> {
        Ok(())
    }
    /// A stage in which the module was active ends (remove walls, release grains...).
    fn end_stage(&mut self, _world: &mut World) {}
    /// Adds forces (body forces, wall loads) to `world.grains.force` and `torque`, or sets
    /// a wall's `external_force`. Called once per step after the grain-wall contacts and
    /// before the contact forces are gathered, the accelerations taken and the grains
    /// moved in one fused sweep; grain-grain contact forces are not in the accumulators
    /// yet. Uniform gravity is not a force to add here: set `world.gravity` in
    /// [`BoundaryCondition::begin_stage`] and the core applies m g in that sweep.
    /// Constrain motion through the grains' `flags` ([`crate::grains::GrainFlags`]).
    fn apply_forces(&mut self, _world: &mut World) {}
    /// Whether [`BoundaryCondition::apply_forces`] reads or writes `world.grains`.
    ///
    /// The DEM kernel keeps the hot grain state in arrays of its own and brings
    /// `world.grains` up to date only when someone looks (samples, frames, checkpoints,
    /// stage starts). For a module that answers `true` (the default, always correct) the
    /// kernel also brings positions, velocities and the force accumulators into
    /// `world.grains` around each call, which costs a copy of the hot state per step;
    /// modules whose per-step hook touches only walls, `world.gravity` or their own state
    /// answer `false` and cost nothing.
    fn touches_grains_each_step(&self) -> bool {
        true
    }
    /// Observables this module adds.
    fn observables(&self) -> Vec<ObservableInfo> {
        Vec::new()
    }
    /// Values of [`BoundaryCondition::observables`], in order.
    fn sample(&self, _world: &World, _out: &mut Vec<f64>) {}
    /// Module state for checkpoints (most modules keep theirs in the [`World`]).
    fn save_state(&self) -> Vec<u8> {
        Vec::new()
    }
    /// Restores [`BoundaryCondition::save_state`].
    fn load_state(&mut self, _bytes: &[u8]) -> Result<(), ModelError> {
        Ok(())
    }
}

/// A pore-fluid solver coupled to the grains.
pub trait FluidCoupling: Send + Sync {
    /// The module name.
    fn name(&self) -> &str;
    /// A stage begins; build the grid from the grains.
    fn begin_stage(&mut self, world: &mut World) -> Result<(), ModelError>;
    /// Advances the fluid over the grain step that was just taken.
    fn step(&mut self, world: &World) -> Result<(), ModelError>;
    /// Adds the fluid forces on the grains (Eq 12) to `world.grains.force`.
    fn apply_forces(&mut self, world: &mut World);
    /// Largest grain time step the coupling allows, s (None: no limit).
    fn max_time_step(&self, _world: &World) -> Option<f64> {
        None
    }
    /// Observables this module adds.
    fn observables(&self) -> Vec<ObservableInfo> {
        Vec::new()
    }
    /// Values of [`FluidCoupling::observables`], in order.
    fn sample(&self, _world: &World, _out: &mut Vec<f64>) {}
    /// Per-grain fields for the VTK output (name, one value per grain).
    fn grain_fields(&self, _world: &World) -> Vec<(String, Vec<f64>)> {
        Vec::new()
    }
    /// Writes the module's own field files of output frame `frame` (e.g. the fluid grid
    /// as `snapshots/fluid_00012.vti`) under the run folder `dir`, next to the grain
    /// snapshot, and returns their paths relative to `dir` (listed in `series.pvd`).
    /// Default: nothing.
    fn write_fields(&self, _world: &World, _dir: &std::path::Path, _frame: usize) -> Result<Vec<PathBuf>, ModelError> {
        Ok(Vec::new())
    }
    /// Module state for checkpoints.
    fn save_state(&self) -> Vec<u8> {
        Vec::new()
    }
    /// Restores [`FluidCoupling::save_state`].
    fn load_state(&mut self, _bytes: &[u8]) -> Result<(), ModelError> {
        Ok(())
    }
}

/// What a module factory builds.
pub enum ModuleInstance {
    /// A contact law.
    Contact(Box<dyn ContactLaw>),
    /// A boundary condition / body force / constraint.
    Boundary(Box<dyn BoundaryCondition>),
    /// A fluid coupling.
    Fluid(Box<dyn FluidCoupling>),
    /// A whole model (replaces the grain scene).
    Model(Box<dyn Model>),
}

/// The kind of module a factory builds (for listings and schedule checks).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModuleKind {
    /// [`ContactLaw`].
    Contact,
    /// [`BoundaryCondition`].
    Boundary,
    /// [`FluidCoupling`].
    Fluid,
    /// [`Model`].
    Model,
}

impl std::fmt::Display for ModuleKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ModuleKind::Contact => "contact law",
            ModuleKind::Boundary => "boundary condition",
            ModuleKind::Fluid => "fluid coupling",
            ModuleKind::Model => "model",
        })
    }
}

/// What a factory gets when it builds a module.
#[derive(Debug, Clone)]
pub struct BuildContext {
    /// Folder of the scenario file (relative paths in parameters resolve against it).
    pub scenario_dir: PathBuf,
    /// The scenario's random seed.
    pub seed: u64,
    /// The scenario's stages (models that run their own stages read them).
    pub stage_names: Vec<String>,
}

/// A module's typed, validated parameters, able to build the module.
pub trait ModuleConfig: erased_serde::Serialize + Debug + Send + Sync {
    /// Physical and consistency checks; each error names the field.
    fn validate(&self) -> Vec<ParamError>;
    /// Builds the module.
    fn build(&self, ctx: &BuildContext) -> Result<ModuleInstance, ModelError>;
    /// A boxed copy.
    fn clone_box(&self) -> Box<dyn ModuleConfig>;
}

erased_serde::serialize_trait_object!(ModuleConfig);

impl Clone for Box<dyn ModuleConfig> {
    fn clone(&self) -> Self {
        self.clone_box()
    }
}

/// The typed parameter struct of a built-in plugin. Implement this and wrap it in a
/// [`TypedFactory`]; the struct's `Default` is what a scenario gets when it omits
/// `params`, and what `esker plugins` prints.
pub trait PluginConfig: Serialize + DeserializeOwned + Default + Debug + Clone + Send + Sync + 'static {
    /// Physical and consistency checks; each error names the field.
    fn validate(&self) -> Vec<ParamError>;
    /// Builds the module.
    fn build(&self, ctx: &BuildContext) -> Result<ModuleInstance, ModelError>;
}

impl<C: PluginConfig> ModuleConfig for C {
    fn validate(&self) -> Vec<ParamError> {
        PluginConfig::validate(self)
    }
    fn build(&self, ctx: &BuildContext) -> Result<ModuleInstance, ModelError> {
        PluginConfig::build(self, ctx)
    }
    fn clone_box(&self) -> Box<dyn ModuleConfig> {
        Box::new(self.clone())
    }
}

/// A named factory: parses a module's `params` and builds it.
pub trait PluginFactory: Send + Sync {
    /// The unique name scenarios refer to, e.g. `hookean-coulomb`.
    fn name(&self) -> &str;
    /// What it builds.
    fn kind(&self) -> ModuleKind;
    /// One-line description.
    fn summary(&self) -> &str;
    /// Parameter documentation: one line per parameter (`name: unit, meaning`).
    fn parameter_docs(&self) -> &str;
    /// The default parameters as RON text.
    fn default_params_ron(&self) -> String;
    /// Parses `params` from any serde deserializer (RON text or an override tree).
    fn parse(&self, de: &mut dyn erased_serde::Deserializer<'_>) -> Result<Box<dyn ModuleConfig>, erased_serde::Error>;
    /// The configuration used when a module omits `params`.
    fn default_config(&self) -> Box<dyn ModuleConfig>;
}

/// [`PluginFactory`] for a [`PluginConfig`] type.
pub struct TypedFactory<C> {
    name: String,
    kind: ModuleKind,
    summary: String,
    docs: String,
    _config: std::marker::PhantomData<fn() -> C>,
}

impl<C: PluginConfig> TypedFactory<C> {
    /// A factory named `name` that builds modules of `kind` from `C`.
    pub fn new(name: &str, kind: ModuleKind, summary: &str, docs: &str) -> Self {
        Self {
            name: name.to_string(),
            kind,
            summary: summary.to_string(),
            docs: docs.to_string(),
            _config: std::marker::PhantomData,
        }
    }
}

impl<C: PluginConfig> PluginFactory for TypedFactory<C> {
    fn name(&self) -> &str {
        &self.name
    }
    fn kind(&self) -> ModuleKind {
        self.kind
    }
    fn summary(&self) -> &str {
        &self.summary
    }
    fn parameter_docs(&self) -> &str {
        &self.docs
    }
    fn default_params_ron(&self) -> String {
        ron::ser::to_string_pretty(&C::default(), ron::ser::PrettyConfig::default().struct_names(false))
            .unwrap_or_else(|e| format!("<cannot print defaults: {e}>"))
    }
    fn parse(&self, de: &mut dyn erased_serde::Deserializer<'_>) -> Result<Box<dyn ModuleConfig>, erased_serde::Error> {
        let c: C = erased_serde::deserialize(de)?;
        Ok(Box::new(c))
    }
    fn default_config(&self) -> Box<dyn ModuleConfig> {
        Box::new(C::default())
    }
}

/// Registration failed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum RegistryError {
    /// A factory with this name exists already.
    #[error("plugin name `{0}` is already registered; plugin names must be unique")]
    NameClash(String),
}

/// Something that adds factories to a registry (bevy's `Plugin`).
pub trait Plugin {
    /// Registers this plugin's factories.
    fn build(&self, registry: &mut Registry) -> Result<(), RegistryError>;
}

/// Named module factories that scenarios refer to.
#[derive(Default, Clone)]
pub struct Registry {
    factories: BTreeMap<String, Arc<dyn PluginFactory>>,
}

impl std::fmt::Debug for Registry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Registry").field("plugins", &self.names()).finish()
    }
}

impl Registry {
    /// An empty registry.
    pub fn new() -> Self {
        Self::default()
    }

    /// Registers a factory; names must be unique.
    pub fn register(&mut self, factory: impl PluginFactory + 'static) -> Result<(), RegistryError> {
        self.register_arc(Arc::new(factory))
    }

    /// Registers a shared factory; names must be unique.
    pub fn register_arc(&mut self, factory: Arc<dyn PluginFactory>) -> Result<(), RegistryError> {
        let name = factory.name().to_string();
        if self.factories.contains_key(&name) {
            return Err(RegistryError::NameClash(name));
        }
        self.factories.insert(name, factory);
        Ok(())
    }

    /// Adds a plugin (calls its `build`).
    pub fn add_plugin(&mut self, plugin: &dyn Plugin) -> Result<(), RegistryError> {
        plugin.build(self)
    }

    /// The factory of this name.
    pub fn get(&self, name: &str) -> Option<&Arc<dyn PluginFactory>> {
        self.factories.get(name)
    }

    /// All factories, sorted by name.
    pub fn iter(&self) -> impl Iterator<Item = &Arc<dyn PluginFactory>> {
        self.factories.values()
    }

    /// Registered names, comma-separated (for error messages).
    pub fn names(&self) -> String {
        self.factories.keys().cloned().collect::<Vec<_>>().join(", ")
    }
}
