//! # esker-core
//!
//! The engine of esker, a framework for simulating the sediment around subglacial
//! channels (Damsgaard et al. 2017, "Sediment behavior controls equilibrium width of
//! subglacial channels"): a grain-scale discrete-element model of till under an ice wall,
//! coupled to pore water, and the 1D continuum channel model the grain results feed.
//!
//! Modules by concept:
//! - [`grains`]: grain state as a structure of arrays ([`grains::GrainSet`]).
//! - [`geometry`]: the box with periodic axes and planar walls.
//! - [`neighbors`]: cell grid + Verlet skin pair list with tangential history.
//! - [`plugin`]: the batch-level traits ([`plugin::ContactLaw`],
//!   [`plugin::BoundaryCondition`], [`plugin::FluidCoupling`]), the [`plugin::Registry`]
//!   of named factories and the bevy-style [`plugin::Plugin`].
//! - [`kernel`]: the DEM kernel's hot state (per-component arrays of grains and pairs)
//!   and the step's passes: the vectorised pair loop and the grain sweep.
//! - [`dem`]: the grain scene, a [`model::Model`] with the third-order Taylor integrator.
//! - [`model`]: the trait every model implements (DEM, continuum channel).
//! - [`stage`]: a stage of a run (name, duration, steady test), shared by the model trait
//!   and the scenario schema.
//! - [`scenario`]: RON scenario schema, loading with errors at file:line:column and field
//!   path, `--set` overrides, validation. Parsing loads no library.
//! - [`assemble`]: scenario → model, building only what the scene declares (and running
//!   the preparations its grains come from); [`prepare`]: the preparation cache (keys,
//!   entries, shipped packings).
//! - [`interop`]: grains from and to LAMMPS / LIGGGHTS data files and CSV tables.
//! - [`dynamic`]: contact laws from plugin libraries loaded at run time (C ABI of
//!   `esker-plugin-abi`), listed in a scenario's `plugins` and registered by the front
//!   end before the scenario is parsed.
//! - [`admission`]: what a scene will need (grains, memory) checked against the machine
//!   before any work; [`lock`]: one writer per output folder.
//! - [`observer`]: the events of a run ([`observer::Observer`]); [`output`]: the CSV and
//!   VTK writers, observers attached by the front end.
//! - [`runner`]: the [`runner::Executor`] with observers, steady-state stops,
//!   expectations and checkpoints; [`stop`]: the process-wide stop request.
//!
//! Determinism: every parallel sweep writes disjoint outputs, and every reduction sums
//! fixed-size chunks in a fixed order, so a scene gives the same bits with any number of
//! threads.

pub mod admission;
pub mod assemble;
pub mod dem;
pub mod dynamic;
pub mod error;
pub mod finite;
pub mod fluid;
pub mod geometry;
pub mod interop;
pub mod lock;
pub mod log;
pub mod grains;
pub mod kernel;
pub mod model;
pub mod neighbors;
pub mod observer;
pub mod output;
pub mod packing;
pub mod plugin;
pub mod prepare;
pub mod rng;
pub mod runner;
pub mod scenario;
pub mod stage;
pub mod stop;
pub mod vtk;

pub use glam::DVec3;

/// The scene builder's old path: `build.rs` was split into [`assemble`] (scene assembly)
/// and [`prepare`] (the preparation cache). Kept so that code written against
/// `esker_core::build::...` still compiles.
#[deprecated(note = "use `esker_core::assemble` (build_model, check_build, prepared_world, tile) or `esker_core::prepare` (keys, cache, packings)")]
pub mod build {
    pub use crate::assemble::{build_model, check_build, prepared_world, tile};
    pub use crate::prepare::{
        adopt_run, cache_dir, cache_key, cache_path, decode_packing, encode_packing, load_grains, load_world, packing_dir,
        packing_path, run_key,
    };
}
