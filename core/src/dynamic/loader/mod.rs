//! The plugin loader (feature `dynamic`): contact laws in shared libraries loaded at run
//! time (DESIGN §2).
//!
//! A plugin library is a `cdylib` built against [`esker_plugin_abi`]. It exports one C
//! symbol, `esker_plugin_entry`, which returns a static declaration that starts with an
//! ABI version block. [`load_library`] opens the library, checks that block (magic
//! number, ABI version, sizes and alignments of the shared structs, a layout hash)
//! before it reads or calls anything else, and wraps each declared factory in a
//! [`PluginFactory`](crate::plugin::PluginFactory); [`register_library`] adds them to a
//! [`Registry`](crate::plugin::Registry) next to the built-in plugins, refusing names
//! that are taken. A scenario lists the libraries it needs in its `plugins` field (see
//! [`crate::scenario`]) and then uses their names like built-in ones.
//!
//! Rules of the boundary:
//! - Only `extern "C"` functions and `#[repr(C)]` plain data cross it; parameters travel
//!   as RON text that the plugin parses and validates; messages come back through a host
//!   callback that copies them, so the host owns every buffer.
//! - A library is loaded once per process (by canonical path) and never unloaded.
//! - The plugin's side of every call catches panics (the code that
//!   `esker_plugin_abi::declare_plugin!` generates) and returns an error status with the
//!   message; the host turns it into
//!   [`ModelError::Module`](crate::error::ModelError::Module), which stops the run and
//!   keeps the outputs written so far.
//! - The interface is batch-level: one call per block of [`crate::kernel::PAIR_CHUNK`] pairs.
//!   esker's own threads make the calls; plugins start no thread pools.
//!
//! Layout: a library speaks ABI version 2 or 1 ([`PluginLibrary::abi_version`]; any
//! other version is refused with the file, the version found and those supported).
//! Version 2 has the kernel's block shape ([`crate::kernel`], one array per component):
//! each block's pair indices, springs and result slots and the grain columns are passed
//! as pointers, and the plugin returns the block's largest overlap fraction, as a
//! built-in law does; nothing is copied. Version 1 passes one record per grain and per
//! pair (`DVec3` positions, `PairC`, `PairForceC`), so the adapter copies the grain
//! state into records once per step
//! ([`ContactLaw::begin_step`](crate::plugin::ContactLaw::begin_step)) and each block's
//! pairs, springs and results in and out (slower; same results). In both, the wall
//! contacts are passed as they are when `WallContact` has the ABI's layout (checked in
//! `adapter`) and converted otherwise.
//!
//! # Modules
//! - `error`: [`DynamicError`], why a library could not be loaded or registered.
//! - `library`: opening a library once per process ([`load_library`], [`PluginLibrary`])
//!   and registering its factories ([`register_library`]).
//! - `declaration`: reading what the entry symbol returns: the ABI block checks, the
//!   declared text and the factory list.
//! - `messages`: the host callback through which a plugin reports messages.
//! - `factory`: a declared factory as a [`PluginFactory`](crate::plugin::PluginFactory)
//!   ([`DynamicFactory`]) and its configurations ([`DynamicConfig`]).
//! - `ron_text`: parameters as the RON text the plugin parses ([`to_ron`]).
//! - `adapter`: the core's grain and contact arrays against the ABI's structs (version
//!   2's column views; version 1's layout checks and per-step mirror of the grain state).
//! - `law`: the plugin's law as a core [`ContactLaw`](crate::plugin::ContactLaw)
//!   ([`DynamicContactLaw`]).

mod adapter;
mod declaration;
mod error;
mod factory;
mod law;
mod library;
mod messages;
mod ron_text;

pub use esker_plugin_abi::{ABI_VERSION, ABI_VERSION_V1, SUPPORTED_ABI_VERSIONS};

pub use adapter::{PAIR_FORCE_LAYOUT_MATCHES, PAIR_LAYOUT_MATCHES, WALL_LAYOUT_MATCHES};
pub use error::DynamicError;
pub use factory::{DynamicConfig, DynamicFactory, FactoryCore};
pub use law::DynamicContactLaw;
pub use library::{load_library, loaded_libraries, register_library, registry_with_libraries, resolve_library_path, PluginLibrary};
pub use ron_text::to_ron;
