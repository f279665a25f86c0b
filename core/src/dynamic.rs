//! Dynamic plugins: contact laws in shared libraries (`cdylib`s built against the C ABI
//! of `esker-plugin-abi`, the top-level `abi/` crate) loaded at run time and registered
//! next to the built-in plugins; a scenario lists them in its `plugins` field.
//!
//! Parsing a scenario loads nothing: a front end calls [`register_scenario_libraries`]
//! first (it reads the scenario's library list with
//! [`crate::scenario::listed_libraries`] and registers each library), then parses the
//! scenario with the registry. This module sits above the scenario layer and below
//! everything that builds or runs a scene; it may import `plugin`, `scenario` and the
//! foundations.
//!
//! The loader ([`loader`], with `libloading`) is compiled with the `dynamic` cargo
//! feature, on by default. Without it, this module keeps the same names and refuses
//! every library with [`DynamicError::Disabled`], so a scenario that lists one gets a
//! message naming the file and field instead of a build error.

#[cfg(feature = "dynamic")]
pub mod loader;
#[cfg(feature = "dynamic")]
pub use loader::*;

#[cfg(not(feature = "dynamic"))]
mod disabled;
#[cfg(not(feature = "dynamic"))]
pub use disabled::*;

use std::path::Path;

use crate::error::ScenarioError;
use crate::plugin::Registry;

/// Registers into `registry` every plugin library that the scenario `text` (read from
/// `path`) and the preparations it starts from list
/// ([`crate::scenario::listed_libraries`]): what a front end calls before
/// [`crate::scenario::load_str`]. A library that does not load (missing, not a library,
/// another ABI version, a name clash, or this build has no loader) is refused with the
/// scenario file, the line:column of its `plugins` field and the entry (`plugins[k]`).
/// Registering a library twice is no clash.
pub fn register_scenario_libraries(registry: &mut Registry, text: &str, path: &Path) -> Result<(), ScenarioError> {
    for lib in crate::scenario::listed_libraries(text, path) {
        register_library(registry, &lib.path)
            .map_err(|e| ScenarioError::Invalid { location: lib.location, message: e.to_string() })?;
    }
    Ok(())
}
