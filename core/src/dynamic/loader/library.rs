//! Opening plugin libraries and registering their factories.
//!
//! [`load_library`] resolves the path (a bare name gets the platform's file name),
//! canonicalises it and opens the library at most once per process: the libraries are
//! kept in a process-wide table and never unloaded, since a plugin's code and statics may
//! be referenced until exit. The declaration its entry symbol returns is read and checked
//! before anything else is called (see `declaration`). [`register_library`] adds the
//! factories to a [`Registry`] next to the built-in plugins: registering the same
//! library twice is a no-op, and a name another plugin holds is refused before anything
//! is registered.

use std::collections::HashMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

use esker_plugin_abi as abi;

use crate::plugin::{PluginFactory, Registry};

use super::declaration;
use super::{DynamicError, DynamicFactory};

/// A loaded plugin library (kept for the life of the process).
pub struct PluginLibrary {
    /// Canonical path of the file.
    pub path: PathBuf,
    /// The library's declared name.
    pub name: String,
    /// The library's declared version.
    pub version: String,
    /// The esker plugin ABI version it speaks (1: through the adapter; 2: direct).
    pub abi_version: u32,
    /// Its factories, in declaration order.
    pub factories: Vec<Arc<DynamicFactory>>,
}

impl fmt::Debug for PluginLibrary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("PluginLibrary")
            .field("path", &self.path)
            .field("name", &self.name)
            .field("version", &self.version)
            .field("abi_version", &self.abi_version)
            .field("factories", &self.factories.iter().map(|x| x.core.name.clone()).collect::<Vec<_>>())
            .finish()
    }
}

fn libraries() -> &'static Mutex<HashMap<PathBuf, Arc<PluginLibrary>>> {
    static LIBS: OnceLock<Mutex<HashMap<PathBuf, Arc<PluginLibrary>>>> = OnceLock::new();
    LIBS.get_or_init(|| Mutex::new(HashMap::new()))
}

/// The libraries loaded so far.
pub fn loaded_libraries() -> Vec<Arc<PluginLibrary>> {
    let mut v: Vec<_> = libraries().lock().unwrap_or_else(|e| e.into_inner()).values().cloned().collect();
    v.sort_by(|a, b| a.path.cmp(&b.path));
    v
}

/// The file a library path names: the path itself, or — for a bare name without an
/// extension such as `plugins/libfoo` or `plugins/foo` — the platform's file name
/// (`libfoo.so`, `libfoo.dylib`, `foo.dll`).
pub fn resolve_library_path(path: &Path) -> PathBuf {
    if path.exists() || path.extension().is_some() {
        return path.to_path_buf();
    }
    let Some(stem) = path.file_name().and_then(|s| s.to_str()) else {
        return path.to_path_buf();
    };
    let dir = path.parent().unwrap_or(Path::new(""));
    let prefix = std::env::consts::DLL_PREFIX;
    let suffix = std::env::consts::DLL_SUFFIX;
    for name in [format!("{stem}{suffix}"), format!("{prefix}{stem}{suffix}")] {
        let candidate = dir.join(name);
        if candidate.exists() {
            return candidate;
        }
    }
    path.to_path_buf()
}

/// Loads a plugin library (once per process; later calls return the same library) and
/// checks its ABI block.
pub fn load_library(path: &Path) -> Result<Arc<PluginLibrary>, DynamicError> {
    let resolved = resolve_library_path(path);
    let canonical = std::fs::canonicalize(&resolved)
        .map_err(|e| DynamicError::NotFound { path: resolved.clone(), message: e.to_string() })?;
    let mut libs = libraries().lock().unwrap_or_else(|e| e.into_inner());
    if let Some(lib) = libs.get(&canonical) {
        return Ok(lib.clone());
    }
    let lib = open(&canonical)?;
    libs.insert(canonical, lib.clone());
    Ok(lib)
}

/// Opens the library at `path` (canonical) for good and reads its declaration.
fn open(path: &Path) -> Result<Arc<PluginLibrary>, DynamicError> {
    let p = path.to_path_buf();
    // SAFETY: loading a library runs its initialisers; that is the point of a plugin.
    let library = unsafe { libloading::Library::new(path) }
        .map_err(|e| DynamicError::NotALibrary { path: p.clone(), message: e.to_string() })?;
    // Never unloaded: code and statics of a plugin may be referenced until exit.
    let library: &'static libloading::Library = Box::leak(Box::new(library));
    // SAFETY: the symbol's type is the ABI's entry signature; nothing else is read yet.
    let entry: abi::EntryFn = unsafe {
        *library.get::<abi::EntryFn>(abi::ENTRY_SYMBOL_NUL).map_err(|_| DynamicError::NoEntry { path: p.clone() })?
    };
    declaration::read(entry, p)
}

/// Loads a library and registers its factories. Registering the same library's
/// factories twice (a scenario and its preparation both list it) is a no-op; a name that
/// another plugin holds is refused, and then nothing is registered.
pub fn register_library(registry: &mut Registry, path: &Path) -> Result<Arc<PluginLibrary>, DynamicError> {
    let lib = load_library(path)?;
    let mut pending = Vec::new();
    for f in &lib.factories {
        match registry.get(&f.core.name) {
            Some(existing) if Arc::as_ptr(existing).cast::<()>() == Arc::as_ptr(f).cast::<()>() => {}
            Some(_) => return Err(DynamicError::NameClash { path: lib.path.clone(), name: f.core.name.clone() }),
            None => pending.push(f.clone()),
        }
    }
    for f in pending {
        let name = f.core.name.clone();
        registry
            .register_arc(f as Arc<dyn PluginFactory>)
            .map_err(|_| DynamicError::NameClash { path: lib.path.clone(), name })?;
    }
    Ok(lib)
}

/// `registry` plus the factories of `paths`.
pub fn registry_with_libraries(registry: &Registry, paths: &[PathBuf]) -> Result<Registry, DynamicError> {
    let mut r = registry.clone();
    for p in paths {
        register_library(&mut r, p)?;
    }
    Ok(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_and_non_library_files_are_refused() {
        let dir = std::env::temp_dir().join(format!("esker-dyn-unit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let e = load_library(&dir.join("libnothing-here.so")).unwrap_err();
        assert!(matches!(e, DynamicError::NotFound { .. }), "{e}");
        let fake = dir.join("libfake.so");
        std::fs::write(&fake, "not a library").unwrap();
        let e = load_library(&fake).unwrap_err();
        assert!(e.to_string().contains("is not a loadable shared library"), "{e}");
    }
}
