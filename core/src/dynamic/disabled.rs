//! The stand-in for the plugin loader in an esker built without the `dynamic` feature:
//! the same entry points, each refusing the library.

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;

pub use esker_plugin_abi::{ABI_VERSION, ABI_VERSION_V1, SUPPORTED_ABI_VERSIONS};

use crate::plugin::{PluginFactory, Registry};

/// Why a plugin library was not loaded.
#[derive(Debug)]
pub enum DynamicError {
    /// This build has no plugin loader.
    Disabled(PathBuf),
}

impl fmt::Display for DynamicError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DynamicError::Disabled(p) => write!(
                f,
                "cannot load the plugin library {}: this esker was built without the `dynamic` feature of esker-core",
                p.display()
            ),
        }
    }
}

impl std::error::Error for DynamicError {}

/// A loaded plugin library (never made in this build).
pub struct PluginLibrary {
    /// Path the library was loaded from.
    pub path: PathBuf,
    /// Name the library declares.
    pub name: String,
    /// Version the library declares.
    pub version: String,
    /// The esker plugin ABI version it speaks.
    pub abi_version: u32,
    /// Its factories.
    pub factories: Vec<Arc<dyn PluginFactory>>,
}

/// The libraries loaded so far: none.
pub fn loaded_libraries() -> Vec<Arc<PluginLibrary>> {
    Vec::new()
}

/// Refuses: this build has no plugin loader.
pub fn load_library(path: &Path) -> Result<Arc<PluginLibrary>, DynamicError> {
    Err(DynamicError::Disabled(path.to_path_buf()))
}

/// Refuses: this build has no plugin loader.
pub fn register_library(_registry: &mut Registry, path: &Path) -> Result<Arc<PluginLibrary>, DynamicError> {
    Err(DynamicError::Disabled(path.to_path_buf()))
}

/// `registry` itself when `paths` is empty; otherwise refused.
pub fn registry_with_libraries(registry: &Registry, paths: &[PathBuf]) -> Result<Registry, DynamicError> {
    match paths.first() {
        None => Ok(registry.clone()),
        Some(p) => Err(DynamicError::Disabled(p.clone())),
    }
}
