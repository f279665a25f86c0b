//! Reading a plugin's declaration: what the entry symbol returns, checked before it is
//! used.
//!
//! The checks go in the order in which reading is safe: a null pointer is refused; the
//! frozen 16-byte prefix of the ABI block (magic number, ABI version, block size), which
//! every ABI version starts with, is read and checked first: a version other than 1 and
//! 2 is refused there, naming the version found and those this esker speaks. Only then
//! is the whole block of that version read (pointer width, sizes and alignments of the
//! version's shared structs, its layout hash), and the declaration of that version
//! (`PluginDeclaration` for 1, `PluginDeclarationV2` for 2).
//! Then the declared text (library name and version, factory names, summaries, parameter
//! docs) must be UTF-8, the factory list must not be null, each factory must have a name,
//! a kind this esker knows (contact laws) and a name not declared twice. Each failure is
//! a [`DynamicError`] naming the file.

use std::path::PathBuf;
use std::sync::Arc;

use esker_plugin_abi as abi;

use super::factory::{Decl, DynamicFactory, FactoryCore};
use super::library::PluginLibrary;
use super::DynamicError;

/// What both versions' declarations hold, read from either.
struct Declared {
    name: abi::StrRef,
    version: abi::StrRef,
    /// (name, kind, summary, parameter docs, function table) per factory.
    factories: Vec<(abi::StrRef, u32, abi::StrRef, abi::StrRef, Decl)>,
}

/// The factory table at `ptr` (`count` entries, static data of the library).
///
/// # Safety
/// `ptr` must point to `count` declarations when `count > 0`.
unsafe fn table<'a, T>(ptr: *const T, count: usize) -> &'a [T] {
    if count == 0 {
        &[]
    } else {
        // SAFETY: the caller's contract.
        unsafe { std::slice::from_raw_parts(ptr, count) }
    }
}

/// Calls the entry symbol `entry` of the library at `p`, checks the declaration it
/// returns (of ABI version 1 or 2) and wraps each declared factory.
pub(super) fn read(entry: abi::EntryFn, p: PathBuf) -> Result<Arc<PluginLibrary>, DynamicError> {
    let bad = |message: String| DynamicError::BadDeclaration { path: p.clone(), message };
    let abi_err = |message: String| DynamicError::Abi { path: p.clone(), message };
    // SAFETY: the entry takes no arguments and returns a pointer to static data.
    let decl_ptr = unsafe { entry() };
    if decl_ptr.is_null() {
        return Err(bad(format!("`{}` returned a null pointer", abi::ENTRY_SYMBOL)));
    }
    // The frozen prefix first; the rest of the block only when it matches a version we speak.
    // SAFETY: every ABI version starts its declaration with these 16 bytes.
    let prefix = unsafe { std::ptr::read_unaligned(decl_ptr) };
    let version = abi::AbiBlock::check_prefix(&prefix).map_err(abi_err)?;
    let declared = if version == abi::ABI_VERSION_V1 {
        // SAFETY: magic, version 1 and the block size of version 1.
        let block = unsafe { std::ptr::read_unaligned(decl_ptr as *const abi::AbiBlock) };
        block.check().map_err(abi_err)?;
        // SAFETY: the layouts match; the declaration is static data of the library.
        let decl: &'static abi::PluginDeclaration = unsafe { &*(decl_ptr as *const abi::PluginDeclaration) };
        if decl.factory_count > 0 && decl.factories.is_null() {
            return Err(bad("null factory list".into()));
        }
        // SAFETY: `factory_count` declarations at `factories`, static data of the library.
        let decls = unsafe { table(decl.factories, decl.factory_count) };
        Declared {
            name: decl.name,
            version: decl.version,
            factories: decls.iter().map(|d| (d.name, d.kind, d.summary, d.parameter_docs, Decl::V1(*d))).collect(),
        }
    } else {
        // SAFETY: magic, version 2 and the block size of version 2.
        let block = unsafe { std::ptr::read_unaligned(decl_ptr as *const abi::AbiBlockV2) };
        block.check_against(&abi::BLOCK_V2, &abi::STRUCT_NAMES_V2).map_err(abi_err)?;
        // SAFETY: the layouts match; the declaration is static data of the library.
        let decl: &'static abi::PluginDeclarationV2 = unsafe { &*(decl_ptr as *const abi::PluginDeclarationV2) };
        if decl.factory_count > 0 && decl.factories.is_null() {
            return Err(bad("null factory list".into()));
        }
        // SAFETY: as above.
        let decls = unsafe { table(decl.factories, decl.factory_count) };
        Declared {
            name: decl.name,
            version: decl.version,
            factories: decls.iter().map(|d| (d.name, d.kind, d.summary, d.parameter_docs, Decl::V2(*d))).collect(),
        }
    };
    let text = |s: &abi::StrRef, what: &str| -> Result<String, DynamicError> {
        // SAFETY: declared text is static data of the library.
        std::str::from_utf8(unsafe { s.as_bytes() }).map(str::to_string).map_err(|e| bad(format!("{what} is not UTF-8: {e}")))
    };
    let name = text(&declared.name, "the library name")?;
    let lib_version = text(&declared.version, "the library version")?;
    let mut factories: Vec<Arc<DynamicFactory>> = Vec::new();
    for (fname, kind, summary, docs, d) in declared.factories {
        let fname = text(&fname, "a factory name")?;
        if fname.is_empty() {
            return Err(bad("a factory has an empty name".into()));
        }
        if kind != abi::KIND_CONTACT {
            return Err(bad(format!(
                "factory `{fname}` has kind {kind}, which this esker does not know (plugin ABI {version} defines contact laws, kind {})",
                abi::KIND_CONTACT
            )));
        }
        if factories.iter().any(|f| f.core.name == fname) {
            return Err(bad(format!("factory `{fname}` is declared twice")));
        }
        factories.push(Arc::new(DynamicFactory {
            core: Arc::new(FactoryCore {
                name: fname,
                summary: text(&summary, "a summary")?,
                docs: text(&docs, "parameter docs")?,
                library: p.clone(),
                decl: d,
            }),
        }));
    }
    Ok(Arc::new(PluginLibrary { path: p, name, version: lib_version, abi_version: version, factories }))
}
