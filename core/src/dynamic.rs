//! Dynamic plugins: contact laws in shared libraries (`cdylib`s built against the C ABI
//! of `esker-plugin-abi`, the top-level `abi/` crate) loaded at run time and registered
//! next to the built-in plugins; a scenario lists them in its `plugins` field.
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
