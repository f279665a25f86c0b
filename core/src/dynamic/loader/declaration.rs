//! Reading a plugin's declaration: what the entry symbol returns, checked before it is
//! used.
//!
//! The checks go in the order in which reading is safe: a null pointer is refused; the
//! frozen 16-byte prefix of the ABI block (magic number, ABI version, block size), which
//! every ABI version starts with, is read and checked first, and only when it matches the
//! whole block (pointer width, sizes and alignments of the shared structs, layout hash).
//! Then the declared text (library name and version, factory names, summaries, parameter
//! docs) must be UTF-8, the factory list must not be null, each factory must have a name,
//! a kind this esker knows (contact laws) and a name not declared twice. Each failure is
//! a [`DynamicError`] naming the file.

use std::path::PathBuf;
use std::sync::Arc;

use esker_plugin_abi as abi;

use super::factory::{DynamicFactory, FactoryCore};
use super::library::PluginLibrary;
use super::DynamicError;

/// Calls the entry symbol `entry` of the library at `p`, checks the declaration it
/// returns and wraps each declared factory.
pub(super) fn read(entry: abi::EntryFn, p: PathBuf) -> Result<Arc<PluginLibrary>, DynamicError> {
    let bad = |message: String| DynamicError::BadDeclaration { path: p.clone(), message };
    // SAFETY: the entry takes no arguments and returns a pointer to static data.
    let decl_ptr = unsafe { entry() };
    if decl_ptr.is_null() {
        return Err(bad(format!("`{}` returned a null pointer", abi::ENTRY_SYMBOL)));
    }
    // The frozen prefix first; the rest of the block only when it matches.
    // SAFETY: every ABI version starts its declaration with these 16 bytes.
    let prefix = unsafe { std::ptr::read_unaligned(decl_ptr as *const abi::AbiPrefix) };
    abi::AbiBlock::check_prefix(&prefix).map_err(|message| DynamicError::Abi { path: p.clone(), message })?;
    // SAFETY: same magic, version and block size as ours.
    let block = unsafe { std::ptr::read_unaligned(decl_ptr as *const abi::AbiBlock) };
    block.check().map_err(|message| DynamicError::Abi { path: p.clone(), message })?;
    // SAFETY: the layouts match; the declaration is static data of the library.
    let decl: &'static abi::PluginDeclaration = unsafe { &*decl_ptr };
    let text = |s: &abi::StrRef, what: &str| -> Result<String, DynamicError> {
        // SAFETY: declared text is static data of the library.
        std::str::from_utf8(unsafe { s.as_bytes() }).map(str::to_string).map_err(|e| bad(format!("{what} is not UTF-8: {e}")))
    };
    let name = text(&decl.name, "the library name")?;
    let version = text(&decl.version, "the library version")?;
    if decl.factory_count > 0 && decl.factories.is_null() {
        return Err(bad("null factory list".into()));
    }
    // SAFETY: `factory_count` declarations at `factories`, static data of the library.
    let decls: &'static [abi::FactoryDecl] =
        if decl.factory_count == 0 { &[] } else { unsafe { std::slice::from_raw_parts(decl.factories, decl.factory_count) } };
    let mut factories: Vec<Arc<DynamicFactory>> = Vec::new();
    for d in decls {
        let fname = text(&d.name, "a factory name")?;
        if fname.is_empty() {
            return Err(bad("a factory has an empty name".into()));
        }
        if d.kind != abi::KIND_CONTACT {
            return Err(bad(format!(
                "factory `{fname}` has kind {}, which this esker does not know (plugin ABI {} defines contact laws, kind {})",
                d.kind,
                abi::ABI_VERSION,
                abi::KIND_CONTACT
            )));
        }
        if factories.iter().any(|f| f.core.name == fname) {
            return Err(bad(format!("factory `{fname}` is declared twice")));
        }
        factories.push(Arc::new(DynamicFactory {
            core: Arc::new(FactoryCore {
                name: fname,
                summary: text(&d.summary, "a summary")?,
                docs: text(&d.parameter_docs, "parameter docs")?,
                library: p.clone(),
                decl: *d,
            }),
        }));
    }
    Ok(Arc::new(PluginLibrary { path: p, name, version, factories }))
}
