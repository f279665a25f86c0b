//! # esker-plugin-abi: the C ABI between esker and dynamically loaded plugins
//!
//! A dynamic plugin is a `cdylib` that exports one C symbol, [`ENTRY_SYMBOL`]
//! (`esker_plugin_entry`), returning a pointer to a static [`PluginDeclaration`]. The
//! declaration starts with an [`AbiBlock`] — magic number, [`ABI_VERSION`], the sizes and
//! alignments of every shared struct and a hash of their layout — which esker checks
//! before it reads or calls anything else. Then esker registers each declared factory
//! under its name, in the same registry the built-in plugins use.
//!
//! Everything that crosses the boundary is `#[repr(C)]` plain data and `extern "C"`
//! functions: pointers and lengths into the host's arrays (positions, velocities,
//! radii, the pair list, the tangential history, the output arrays), parameters as RON
//! text, and messages pushed back through a host callback ([`MessageSink`]). Rust trait
//! objects, `TypeId`s and allocations never cross it: the host owns every buffer, and a
//! plugin frees only what it allocated itself (its law instances, through `destroy`).
//!
//! The interface is batch-level: esker calls `pair_forces` once per chunk of pairs (1024),
//! so a dynamic law costs one indirect call per chunk, not one per contact. esker calls
//! it from its own worker threads, in parallel on disjoint chunks; a plugin must be
//! thread-safe and must not start thread pools of its own.
//!
//! Plugin authors do not write the `extern "C"` functions themselves: implement
//! [`ContactPlugin`] (parameters, validation, build) and [`ContactLaw`] (the batch
//! kernels) and declare the library with [`declare_plugin!`]. The generated functions
//! catch panics at the boundary and turn them into error messages: a panicking plugin
//! stops the run with its message instead of aborting esker.
//!
//! ```ignore
//! esker_plugin_abi::declare_plugin! {
//!     name: "my-contacts",
//!     contact_laws: [MyLawPlugin],
//! }
//! ```
//!
//! # Modules
//! - `types`: everything that crosses the boundary: the `#[repr(C)]` structs (grains,
//!   box, pairs, results, wall contacts, the call records, the message sink, the factory
//!   and plugin declarations), the `extern "C"` function types, the entry symbol and the
//!   status codes.
//! - `version`: the ABI version block ([`AbiBlock`]) and how it is checked: the magic
//!   number, [`ABI_VERSION`], the sizes and alignments of the shared structs and the
//!   layout hash (FNV-1a, [`fnv1a`]).
//! - `author`: the plugin author's side: safe views of the host's data ([`Grains`],
//!   [`Domain`], [`Context`]) and the traits to implement ([`ContactLaw`],
//!   [`ContactPlugin`]).
//! - `export`: the generated `extern "C"` functions behind [`declare_plugin!`], which
//!   parse and validate parameters and catch panics at the boundary.
//!
//! Everything is re-exported here, at the crate root, which is the only path plugins and
//! the host use.

#![warn(missing_docs)]

mod author;
mod export;
mod types;
mod version;

pub use glam::DVec3;

pub use author::{panic_message, parse_params, ContactLaw, ContactPlugin, Context, Domain, Grains};
pub use export::{contact_factory, declaration};
pub use types::{
    ContactCall, CreateFn, DefaultParamsFn, DestroyFn, DomainC, EntryFn, FactoryDecl, GrainArrays, MaxStiffnessFn,
    MessageSink, PairC, PairForceC, PairForcesFn, PluginDeclaration, StrRef, ValidateFn, WallCall, WallContactC,
    WallForcesFn, ENTRY_SYMBOL, ENTRY_SYMBOL_NUL, KIND_CONTACT, STATUS_ERROR, STATUS_OK, STATUS_PANIC,
    STATUS_PARSE_ERROR,
};
pub use version::{
    fnv1a, fnv1a_from, AbiBlock, AbiPrefix, ABI_VERSION, FNV1A_OFFSET, LAYOUT_DESCRIPTION, LAYOUT_HASH, MAGIC,
    STRUCT_COUNT, STRUCT_NAMES,
};

/// Declares a plugin library's entry symbol, `esker_plugin_entry`.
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
        /// The esker plugin entry point (see esker-plugin-abi).
        #[no_mangle]
        pub extern "C" fn esker_plugin_entry() -> *const $crate::PluginDeclaration {
            const FACTORIES: &[$crate::FactoryDecl] = &[$($crate::contact_factory::<$law>()),*];
            static DECLARATION: $crate::PluginDeclaration =
                $crate::declaration($name, env!("CARGO_PKG_VERSION"), FACTORIES);
            &DECLARATION
        }
    };
}
