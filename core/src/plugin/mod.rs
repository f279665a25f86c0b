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
//! A fourth kind of module is a whole [`Model`](crate::model::Model) (the continuum
//! channel model), which the runner drives instead of the grain scene.
//!
//! Plugins register [`PluginFactory`]s into a [`Registry`] from a bevy-style
//! [`Plugin::build`]; a scenario module `(plugin: "ice-wall", params: (...))` is parsed by
//! the factory of that name into a typed configuration, validated, and built into a
//! [`ModuleInstance`]. A module the scene does not list is never built and costs nothing.
//!
//! The module, by concept:
//!
//! - [`world`]: the [`World`], the grain scene's state that modules see;
//! - [`batch`]: the per-block inputs and outputs of a contact-law call ([`GrainArrays`],
//!   [`PairBlock`], [`WallContact`], ...);
//! - [`contact`]: [`ContactLaw`] and [`PairLaw`];
//! - [`boundary`]: [`BoundaryCondition`];
//! - [`coupling`]: [`FluidCoupling`];
//! - [`module`]: what a factory builds ([`ModuleInstance`], [`ModuleKind`]) and from what
//!   ([`BuildContext`], [`ModuleConfig`], [`PluginConfig`]);
//! - [`registry`]: [`PluginFactory`], [`TypedFactory`], [`Plugin`] and the [`Registry`].
//!
//! Every public item is re-exported here, so `crate::plugin::X` names it wherever it lives.

pub mod batch;
pub mod boundary;
pub mod contact;
pub mod coupling;
pub mod module;
pub mod registry;
pub mod world;

pub use batch::{GrainArrays, PairBlock, PairContext, PairForce, PairInput, PairResult, PairResults, WallContact, WallContext, WallFriction};
pub use boundary::BoundaryCondition;
pub use contact::{ContactLaw, PairLaw};
pub use coupling::{FluidCoupling, GrainMotion};
pub use module::{BuildContext, ModuleConfig, ModuleInstance, ModuleKind, PluginConfig};
pub use registry::{Plugin, PluginFactory, Registry, RegistryError, TypedFactory};
pub use world::World;
