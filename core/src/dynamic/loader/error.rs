//! Why a plugin library could not be loaded or registered: each failure of the loader
//! is one variant of [`DynamicError`], and its message names the file and says what to do
//! (a missing file, a file the dynamic loader refuses, a library that is not an esker
//! plugin, another ABI, a malformed declaration, a name another plugin holds).

use std::path::PathBuf;

use esker_plugin_abi as abi;

/// Why a plugin library could not be loaded or registered.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DynamicError {
    /// No file at the path.
    #[error("plugin library {} not found: {message}", path.display())]
    NotFound {
        /// The path asked for.
        path: PathBuf,
        /// The I/O message.
        message: String,
    },
    /// The file exists but the dynamic loader refused it.
    #[error("{} is not a loadable shared library: {message}", path.display())]
    NotALibrary {
        /// The file.
        path: PathBuf,
        /// The loader's message.
        message: String,
    },
    /// A shared library without the entry symbol.
    #[error(
        "{} is a shared library but not an esker plugin: it exports no `{}` symbol (declare one with esker_plugin_abi::declare_plugin!)",
        path.display(),
        abi::ENTRY_SYMBOL
    )]
    NoEntry {
        /// The file.
        path: PathBuf,
    },
    /// The ABI version block does not match this esker.
    #[error("{}: incompatible plugin: {message}", path.display())]
    Abi {
        /// The file.
        path: PathBuf,
        /// What differs.
        message: String,
    },
    /// The declaration is malformed (null pointers, bad text, unknown kind).
    #[error("{}: malformed plugin declaration: {message}", path.display())]
    BadDeclaration {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A factory's name is already registered by another plugin.
    #[error(
        "{}: plugin `{name}` clashes with a plugin already registered under that name; plugin names must be unique, so rename the plugin's factory",
        path.display()
    )]
    NameClash {
        /// The file.
        path: PathBuf,
        /// The name.
        name: String,
    },
}
