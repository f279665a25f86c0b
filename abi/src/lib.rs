//! # esker-plugin-abi: the C ABI between esker and dynamically loaded plugins
//!
//! A dynamic plugin is a `cdylib` that exports one C symbol, [`ENTRY_SYMBOL`]
//! (`esker_plugin_entry`), returning a pointer to a static declaration. Every
//! declaration starts with an ABI version block whose first 16 bytes never change
//! ([`AbiPrefix`]: magic number, ABI version, block size); esker reads and checks them
//! before anything else, and the version says what follows:
//!
//! - **version 2** ([`ABI_VERSION`], what [`declare_plugin!`] declares): a
//!   [`PluginDeclarationV2`] — the block [`AbiBlockV2`] (its own list of shared structs,
//!   their sizes and alignments, and its layout hash [`LAYOUT_HASH_V2`]) and a table of
//!   [`FactoryDeclV2`]. Its contact call has the shape of the core's kernel: one block of
//!   pairs ([`PairBlockC`]) with the pair indices `i`, `j`, the grain state one column per
//!   component ([`GrainColumnsC`]: position, velocity, angular velocity x/y/z, radius,
//!   mass), the box and Δt, the tangential springs per component (in and out), the
//!   per-pair result per component (force on `i`, torque on `i`, torque on `j`), the
//!   normal force and overlap on sampled steps only, and the block's largest relative
//!   overlap returned through an out pointer. esker passes its own arrays: no copies.
//! - **version 1** ([`ABI_VERSION_V1`], [`declare_plugin_v1!`], the traits of [`v1`]): a
//!   [`PluginDeclaration`] — the block [`AbiBlock`] and a table of [`FactoryDecl`], one
//!   record per grain and per pair ([`PairC`], [`PairForceC`]). esker still loads it,
//!   through an adapter that copies every block into records and back (slower, same bits).
//!
//! Any other version, or a block whose sizes, alignments or layout hash differ from this
//! build's for that version, is refused with a message naming the library file and both
//! versions. Then esker registers each declared factory under its name, in the same
//! registry the built-in plugins use.
//!
//! Everything that crosses the boundary is `#[repr(C)]` plain data and `extern "C"`
//! functions: pointers and lengths into the host's arrays, parameters as RON text, and
//! messages pushed back through a host callback ([`MessageSink`]). Rust trait objects,
//! `TypeId`s and allocations never cross it: the host owns every buffer, and a plugin
//! frees only what it allocated itself (its law instances, through `destroy`).
//!
//! The interface is batch-level: esker calls the plugin once per block of pairs, so a
//! dynamic law costs one indirect call per block, not one per contact. esker calls it
//! from its own worker threads, in parallel on disjoint blocks; a plugin must be
//! thread-safe and must not start thread pools of its own.
//!
//! Plugin authors do not write the `extern "C"` functions themselves: implement
//! [`ContactPlugin`] (parameters, validation, build) and [`ContactLaw`] — one function
//! per pair, [`ContactLaw::pair`], and the block loop comes free (the default
//! [`ContactLaw::pair_block`], [`pair_block_each`]), or override `pair_block` with a
//! vector loop of your own — and declare the library with [`declare_plugin!`]. The
//! generated functions catch panics at the boundary and turn them into error messages: a
//! panicking plugin stops the run with its message instead of aborting esker.
//!
//! ```ignore
//! esker_plugin_abi::declare_plugin! {
//!     name: "my-contacts",
//!     contact_laws: [MyLawPlugin],
//! }
//! ```
//!
//! # Modules
//! - `types`: what version 1 and every version share: the `#[repr(C)]` structs of
//!   version 1 (grains, pairs, results, call records, declarations), the text, the box,
//!   the wall contacts, the message sink, the `extern "C"` function types of the
//!   parameter functions, the entry symbol and the status codes.
//! - `v2types`: the structs and function types of version 2 (columns, the pair block,
//!   the wall call, the factory and plugin declarations).
//! - `version`: the ABI version blocks ([`AbiBlockOf`]) and how they are checked: the
//!   magic number, the versions, the sizes and alignments of the shared structs and the
//!   layout hashes (FNV-1a, [`fnv1a`]).
//! - `author`: the author's side of version 2: safe views of the host's data
//!   ([`GrainColumns`], [`PairBlock`], [`Domain`], [`Context`]), the traits to implement
//!   ([`ContactLaw`], [`ContactPlugin`]) and the default block loop.
//! - [`v1`]: the author's side of version 1 and its generated functions.
//! - `export`: the generated `extern "C"` functions behind [`declare_plugin!`], which
//!   parse and validate parameters and catch panics at the boundary.
//!
//! Everything but [`v1`] is re-exported here, at the crate root, which is the path plugins
//! and the host use.

#![warn(missing_docs)]

mod author;
mod export;
mod types;
mod v2types;
mod version;

pub mod v1;

pub use glam::DVec3;

pub use author::{
    overlap_fraction_bits, pair_block_each, panic_message, parse_params, ContactLaw, ContactPlugin, Context, Domain,
    GrainColumns, MinImage, PairBlock, PairForce, PairInput,
};
pub use export::{contact_factory, declaration};
pub use types::{
    ContactCall, CreateFn, DefaultParamsFn, DestroyFn, DomainC, EntryFn, FactoryDecl, GrainArrays, MaxStiffnessFn,
    MessageSink, PairC, PairForceC, PairForcesFn, PluginDeclaration, StrRef, ValidateFn, WallCall, WallContactC,
    WallForcesFn, ENTRY_SYMBOL, ENTRY_SYMBOL_NUL, KIND_CONTACT, STATUS_ERROR, STATUS_OK, STATUS_PANIC,
    STATUS_PARSE_ERROR,
};
pub use v2types::{
    ColumnsC, ColumnsMutC, FactoryDeclV2, GrainColumnsC, MaxStiffnessV2Fn, PairBlockC, PairBlockFn, PluginDeclarationV2,
    WallCallV2, WallForcesV2Fn,
};
pub use version::{
    fnv1a, fnv1a_from, AbiBlock, AbiBlockOf, AbiBlockV2, AbiPrefix, ABI_VERSION, ABI_VERSION_V1, BLOCK_V1, BLOCK_V2,
    FNV1A_OFFSET, LAYOUT_DESCRIPTION, LAYOUT_DESCRIPTION_V2, LAYOUT_HASH, LAYOUT_HASH_V2, MAGIC, STRUCT_COUNT,
    STRUCT_COUNT_V2, STRUCT_NAMES, STRUCT_NAMES_V2, SUPPORTED_ABI_VERSIONS,
};

/// Declares a plugin library's entry symbol, `esker_plugin_entry`, for ABI version 2.
///
/// ```ignore
/// esker_plugin_abi::declare_plugin! {
///     name: "hertz-mindlin",            // library name, for listings
///     contact_laws: [HertzMindlinPlugin], // types implementing ContactPlugin
/// }
/// ```
/// The library's version is its crate's `CARGO_PKG_VERSION`.
#[macro_export]
macro_rules! declare_plugin {
    (name: $name:expr, contact_laws: [$($law:ty),* $(,)?] $(,)?) => {
        /// The esker plugin entry point (see esker-plugin-abi): ABI version 2.
        #[no_mangle]
        pub extern "C" fn esker_plugin_entry() -> *const $crate::PluginDeclarationV2 {
            const FACTORIES: &[$crate::FactoryDeclV2] = &[$($crate::contact_factory::<$law>()),*];
            static DECLARATION: $crate::PluginDeclarationV2 =
                $crate::declaration($name, env!("CARGO_PKG_VERSION"), FACTORIES);
            &DECLARATION
        }
    };
}

/// Declares a plugin library's entry symbol for ABI version 1, over types implementing
/// [`v1::ContactPlugin`] (esker loads it through its adapter; new plugins use
/// [`declare_plugin!`]).
///
/// ```ignore
/// esker_plugin_abi::declare_plugin_v1! {
///     name: "my-old-contacts",
///     contact_laws: [MyV1LawPlugin],
/// }
/// ```
#[macro_export]
macro_rules! declare_plugin_v1 {
    (name: $name:expr, contact_laws: [$($law:ty),* $(,)?] $(,)?) => {
        /// The esker plugin entry point (see esker-plugin-abi): ABI version 1.
        #[no_mangle]
        pub extern "C" fn esker_plugin_entry() -> *const $crate::PluginDeclaration {
            const FACTORIES: &[$crate::FactoryDecl] = &[$($crate::v1::contact_factory::<$law>()),*];
            static DECLARATION: $crate::PluginDeclaration =
                $crate::v1::declaration($name, env!("CARGO_PKG_VERSION"), FACTORIES);
            &DECLARATION
        }
    };
}
