//! The plugin loader (feature `dynamic`): contact laws in shared libraries loaded at run
//! time (DESIGN §2).
//!
//! A plugin library is a `cdylib` built against [`esker_plugin_abi`]. It exports one C
//! symbol, `esker_plugin_entry`, which returns a static declaration that starts with an
//! ABI version block. [`load_library`] opens the library, checks that block (magic
//! number, ABI version, sizes and alignments of the shared structs, a layout hash)
//! before it reads or calls anything else, and wraps each declared factory in a
//! [`PluginFactory`]; [`register_library`] adds them to a [`Registry`] next to the
//! built-in plugins, refusing names that are taken. A scenario lists the libraries it
//! needs in its `plugins` field (see [`crate::scenario`]) and then uses their names like
//! built-in ones.
//!
//! Rules of the boundary:
//! - Only `extern "C"` functions and `#[repr(C)]` plain data cross it; parameters travel
//!   as RON text that the plugin parses and validates; messages come back through a host
//!   callback that copies them, so the host owns every buffer.
//! - A library is loaded once per process (by canonical path) and never unloaded.
//! - The plugin's side of every call catches panics (the code that
//!   `esker_plugin_abi::declare_plugin!` generates) and returns an error status with the
//!   message; the host turns it into [`ModelError::Module`], which stops the run and keeps
//!   the outputs written so far.
//! - The interface is batch-level: one call per block of [`crate::kernel::PAIR_CHUNK`] pairs.
//!   esker's own threads make the calls; plugins start no thread pools.
//!
//! Layout: ABI version 1 passes one record per grain and per pair (`DVec3` positions,
//! `PairC`, `PairForceC`). The core's kernel keeps one array per component
//! ([`crate::kernel`]), so the adapter copies the grain state into records once per step
//! ([`ContactLaw::begin_step`]) and each block's pairs, springs and results in and out
//! (slower than a built-in law; same results). The wall contacts are passed as they are
//! when `WallContact` has the ABI's layout (checked below) and converted otherwise.

use std::collections::HashMap;
use std::ffi::c_void;
use std::fmt;
use std::mem::{align_of, offset_of, size_of};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, OnceLock, RwLock};

use esker_plugin_abi as abi;
pub use esker_plugin_abi::ABI_VERSION;
use glam::DVec3;
use serde::Serialize;

use crate::error::{ModelError, ParamError};
use crate::geometry::Domain;
use crate::grains::GrainSet;
use crate::neighbors::Pair;
use crate::plugin::{
    BuildContext, ContactLaw, GrainArrays, ModuleConfig, ModuleInstance, ModuleKind, PairBlock, PairContext, PairForce,
    PluginFactory, Registry, WallContact, WallContext,
};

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

/// A loaded plugin library (kept for the life of the process).
pub struct PluginLibrary {
    /// Canonical path of the file.
    pub path: PathBuf,
    /// The library's declared name.
    pub name: String,
    /// The library's declared version.
    pub version: String,
    /// Its factories, in declaration order.
    pub factories: Vec<Arc<DynamicFactory>>,
}

impl fmt::Debug for PluginLibrary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("PluginLibrary")
            .field("path", &self.path)
            .field("name", &self.name)
            .field("version", &self.version)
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

// --- messages --------------------------------------------------------------------------

type Messages = Vec<(String, String)>;

unsafe extern "C" fn push_message(ctx: *mut c_void, field: abi::StrRef, message: abi::StrRef) {
    // SAFETY: `ctx` is the `Messages` of `with_sink`, alive for the call.
    let v = &mut *(ctx as *mut Messages);
    v.push((field.to_string_lossy(), message.to_string_lossy()));
}

fn with_sink<R>(f: impl FnOnce(*const abi::MessageSink) -> R) -> (R, Messages) {
    let mut msgs: Messages = Vec::new();
    let sink = abi::MessageSink { ctx: &mut msgs as *mut Messages as *mut c_void, push: push_message };
    let r = f(&sink);
    (r, msgs)
}

fn join_messages(status: i32, msgs: &Messages) -> String {
    let mut text: Vec<String> = msgs
        .iter()
        .map(|(field, m)| if field.is_empty() { m.clone() } else { format!("{field}: {m}") })
        .collect();
    if text.is_empty() {
        text.push(format!("the plugin returned status {status} without a message"));
    }
    text.join("; ")
}

// --- factories and configurations ------------------------------------------------------

/// What a dynamic factory and its configurations share.
pub struct FactoryCore {
    name: String,
    summary: String,
    docs: String,
    library: PathBuf,
    decl: abi::FactoryDecl,
}

impl FactoryCore {
    /// Asks the plugin to parse and validate RON parameters.
    fn validate_text(&self, ron_text: &str) -> (i32, Messages) {
        // SAFETY: a declared function of a checked library; the text outlives the call.
        with_sink(|sink| unsafe { (self.decl.validate)(abi::StrRef::new(ron_text), sink) })
    }

    fn default_text(&self) -> Result<String, String> {
        // SAFETY: as above.
        let (status, msgs) = with_sink(|sink| unsafe { (self.decl.default_params)(sink) });
        match (status, msgs.first()) {
            (abi::STATUS_OK, Some((_, text))) => Ok(text.clone()),
            _ => Err(join_messages(status, &msgs)),
        }
    }
}

/// A [`PluginFactory`] backed by a plugin library.
pub struct DynamicFactory {
    core: Arc<FactoryCore>,
}

impl DynamicFactory {
    /// The library that declared it.
    pub fn library(&self) -> &Path {
        &self.core.library
    }
}

impl PluginFactory for DynamicFactory {
    fn name(&self) -> &str {
        &self.core.name
    }
    fn kind(&self) -> ModuleKind {
        ModuleKind::Contact
    }
    fn summary(&self) -> &str {
        &self.core.summary
    }
    fn parameter_docs(&self) -> &str {
        &self.core.docs
    }
    fn default_params_ron(&self) -> String {
        self.core.default_text().unwrap_or_else(|e| format!("<cannot print defaults: {e}>"))
    }
    fn parse(&self, de: &mut dyn erased_serde::Deserializer<'_>) -> Result<Box<dyn ModuleConfig>, erased_serde::Error> {
        let value: ron::Value = erased_serde::deserialize(de)?;
        let text = to_ron(&value);
        let (status, msgs) = self.core.validate_text(&text);
        if status == abi::STATUS_PARSE_ERROR || status == abi::STATUS_PANIC {
            return Err(<erased_serde::Error as serde::de::Error>::custom(format!(
                "plugin `{}`: {}",
                self.core.name,
                join_messages(status, &msgs)
            )));
        }
        Ok(Box::new(DynamicConfig { factory: self.core.clone(), value, text }))
    }
    fn default_config(&self) -> Box<dyn ModuleConfig> {
        let text = self.core.default_text().unwrap_or_else(|_| "()".to_string());
        let value = ron::from_str::<ron::Value>(&text).unwrap_or(ron::Value::Unit);
        Box::new(DynamicConfig { factory: self.core.clone(), value, text })
    }
}

/// Parameters of a dynamic module: a plain-data tree (so `--set` overrides work as for
/// built-in modules) and its RON text, which the plugin parses.
#[derive(Clone)]
pub struct DynamicConfig {
    factory: Arc<FactoryCore>,
    value: ron::Value,
    text: String,
}

impl DynamicConfig {
    /// The RON text the plugin receives.
    pub fn ron(&self) -> &str {
        &self.text
    }
}

impl fmt::Debug for DynamicConfig {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}{}", self.factory.name, self.text)
    }
}

impl Serialize for DynamicConfig {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.value.serialize(s)
    }
}

impl ModuleConfig for DynamicConfig {
    fn validate(&self) -> Vec<ParamError> {
        let (status, msgs) = self.factory.validate_text(&self.text);
        if status == abi::STATUS_OK {
            return Vec::new();
        }
        if msgs.is_empty() {
            return vec![ParamError::new("", join_messages(status, &msgs))];
        }
        msgs.into_iter().map(|(field, message)| ParamError::new(field, message)).collect()
    }

    fn build(&self, _ctx: &BuildContext) -> Result<ModuleInstance, ModelError> {
        let mut instance: *mut c_void = std::ptr::null_mut();
        // SAFETY: a declared function of a checked library; `instance` is written on success.
        let (status, msgs) =
            with_sink(|sink| unsafe { (self.factory.decl.create)(abi::StrRef::new(&self.text), &mut instance, sink) });
        if status != abi::STATUS_OK || instance.is_null() {
            return Err(ModelError::Module { module: self.factory.name.clone(), message: join_messages(status, &msgs) });
        }
        Ok(ModuleInstance::Contact(Box::new(DynamicContactLaw {
            mirror: RwLock::new(AbiMirror::default()),
            factory: self.factory.clone(),
            instance,
            failed: AtomicBool::new(false),
            error: Mutex::new(None),
        })))
    }

    fn clone_box(&self) -> Box<dyn ModuleConfig> {
        Box::new(self.clone())
    }
}

/// RON text of a plain-data tree: maps with identifier keys as structs `(field: value)`
/// (other maps as `{key: value}`), sequences as `[..]`; inside a struct or list a unit
/// (how a `None` comes back from a `--set` round trip through JSON) is written `None`, and
/// the plugin parses with implicit `Some`.
pub fn to_ron(v: &ron::Value) -> String {
    let mut s = String::new();
    write_ron(v, &mut s, true);
    s
}

fn is_ident(k: &str) -> bool {
    let mut c = k.chars();
    matches!(c.next(), Some(ch) if ch.is_ascii_alphabetic() || ch == '_') && c.all(|ch| ch.is_ascii_alphanumeric() || ch == '_')
}

fn write_ron(v: &ron::Value, out: &mut String, top: bool) {
    use ron::Value;
    match v {
        Value::Unit => out.push_str(if top { "()" } else { "None" }),
        Value::Option(None) => out.push_str("None"),
        Value::Option(Some(x)) => {
            out.push_str("Some(");
            write_ron(x, out, false);
            out.push(')');
        }
        Value::Bool(b) => out.push_str(if *b { "true" } else { "false" }),
        Value::Number(ron::Number::Integer(i)) => out.push_str(&i.to_string()),
        Value::Number(ron::Number::Float(f)) => out.push_str(&format!("{:?}", f.get())),
        Value::Char(c) => out.push_str(&ron::to_string(c).unwrap_or_else(|_| format!("{c:?}"))),
        Value::String(s) => out.push_str(&ron::to_string(s).unwrap_or_else(|_| format!("{s:?}"))),
        Value::Seq(a) => {
            out.push('[');
            for (k, x) in a.iter().enumerate() {
                if k > 0 {
                    out.push_str(", ");
                }
                write_ron(x, out, false);
            }
            out.push(']');
        }
        Value::Map(m) => {
            let as_struct = m.keys().all(|k| matches!(k, Value::String(s) if is_ident(s)));
            out.push(if as_struct { '(' } else { '{' });
            for (k, (key, x)) in m.iter().enumerate() {
                if k > 0 {
                    out.push_str(", ");
                }
                match key {
                    Value::String(s) if as_struct => out.push_str(s),
                    other => write_ron(other, out, false),
                }
                out.push_str(": ");
                write_ron(x, out, false);
            }
            out.push(if as_struct { ')' } else { '}' });
        }
    }
}

// --- the contact law -------------------------------------------------------------------

/// Whether the core's `Pair` has the ABI's layout (then chunks are passed without copies).
pub const PAIR_LAYOUT_MATCHES: bool = size_of::<Pair>() == size_of::<abi::PairC>()
    && align_of::<Pair>() == align_of::<abi::PairC>()
    && offset_of!(Pair, i) == offset_of!(abi::PairC, i)
    && offset_of!(Pair, j) == offset_of!(abi::PairC, j);

/// Whether the core's `PairForce` has the ABI's layout.
pub const PAIR_FORCE_LAYOUT_MATCHES: bool = size_of::<PairForce>() == size_of::<abi::PairForceC>()
    && align_of::<PairForce>() == align_of::<abi::PairForceC>()
    && offset_of!(PairForce, force) == offset_of!(abi::PairForceC, force)
    && offset_of!(PairForce, torque_i) == offset_of!(abi::PairForceC, torque_i)
    && offset_of!(PairForce, torque_j) == offset_of!(abi::PairForceC, torque_j)
    && offset_of!(PairForce, normal_force) == offset_of!(abi::PairForceC, normal_force)
    && offset_of!(PairForce, overlap) == offset_of!(abi::PairForceC, overlap);

/// Whether the core's `WallContact` has the ABI's layout.
pub const WALL_LAYOUT_MATCHES: bool = size_of::<WallContact>() == size_of::<abi::WallContactC>()
    && align_of::<WallContact>() == align_of::<abi::WallContactC>()
    && offset_of!(WallContact, grain) == offset_of!(abi::WallContactC, grain)
    && offset_of!(WallContact, wall) == offset_of!(abi::WallContactC, wall)
    && offset_of!(WallContact, overlap) == offset_of!(abi::WallContactC, overlap)
    && offset_of!(WallContact, approach_speed) == offset_of!(abi::WallContactC, approach_speed)
    && offset_of!(WallContact, force) == offset_of!(abi::WallContactC, force);

fn grain_arrays(g: &GrainSet) -> abi::GrainArrays {
    abi::GrainArrays {
        count: g.len(),
        position: g.position.as_ptr(),
        velocity: g.velocity.as_ptr(),
        angular_velocity: g.angular_velocity.as_ptr(),
        radius: g.radius.as_ptr(),
        mass: g.mass.as_ptr(),
    }
}

fn domain_c(d: &Domain) -> abi::DomainC {
    let p = d.periodic;
    abi::DomainC { lo: d.lo, hi: d.hi, periodic: p[0] as u32 | (p[1] as u32) << 1 | (p[2] as u32) << 2 }
}

/// The grain state in the records of ABI version 1, copied from the kernel's
/// per-component arrays once per step.
#[derive(Default)]
struct AbiMirror {
    position: Vec<DVec3>,
    velocity: Vec<DVec3>,
    angular_velocity: Vec<DVec3>,
    radius: Vec<f64>,
    mass: Vec<f64>,
}

impl AbiMirror {
    fn fill(&mut self, g: &GrainArrays<'_>) {
        let n = g.len();
        let vecs = |dst: &mut Vec<DVec3>, src: [&[f64]; 3]| {
            dst.clear();
            dst.extend((0..n).map(|k| DVec3::new(src[0][k], src[1][k], src[2][k])));
        };
        vecs(&mut self.position, g.position);
        vecs(&mut self.velocity, g.velocity);
        vecs(&mut self.angular_velocity, g.angular_velocity);
        self.radius.clear();
        self.radius.extend_from_slice(g.radius);
        self.mass.clear();
        self.mass.extend_from_slice(g.mass);
    }

    fn arrays(&self) -> abi::GrainArrays {
        abi::GrainArrays {
            count: self.radius.len(),
            position: self.position.as_ptr(),
            velocity: self.velocity.as_ptr(),
            angular_velocity: self.angular_velocity.as_ptr(),
            radius: self.radius.as_ptr(),
            mass: self.mass.as_ptr(),
        }
    }
}

/// The mirror made by `begin_step` when it holds these grains, else a copy made now
/// in `local` (a caller that did not call `begin_step`).
fn guard_or_copy<'a>(mirror: &'a AbiMirror, grains: &GrainArrays<'_>, local: &'a mut Option<AbiMirror>) -> &'a AbiMirror {
    if mirror.radius.len() == grains.len() {
        mirror
    } else {
        let mut m = AbiMirror::default();
        m.fill(grains);
        local.insert(m)
    }
}

/// A contact law in a plugin library.
pub struct DynamicContactLaw {
    factory: Arc<FactoryCore>,
    instance: *mut c_void,
    failed: AtomicBool,
    error: Mutex<Option<String>>,
    mirror: RwLock<AbiMirror>,
}

// SAFETY: the plugin's law is `Send + Sync` (a bound of the ABI crate's `ContactLaw`);
// the instance pointer is only passed back to the plugin.
unsafe impl Send for DynamicContactLaw {}
unsafe impl Sync for DynamicContactLaw {}

impl Drop for DynamicContactLaw {
    fn drop(&mut self) {
        // SAFETY: made by this factory's `create`, freed once, by the plugin's allocator.
        unsafe { (self.factory.decl.destroy)(self.instance) }
    }
}

impl DynamicContactLaw {
    fn record(&self, status: i32, msgs: &Messages) {
        let mut slot = self.error.lock().unwrap_or_else(|e| e.into_inner());
        if slot.is_none() {
            *slot = Some(join_messages(status, msgs));
        }
        self.failed.store(true, Ordering::Release);
    }

    fn call_pairs(&self, call: &abi::ContactCall) {
        // SAFETY: the call's pointers cover `count` elements of host buffers borrowed for
        // the call; the plugin writes only `history` and `out`.
        let (status, msgs) = with_sink(|sink| unsafe { (self.factory.decl.pair_forces)(self.instance, call, sink) });
        if status != abi::STATUS_OK {
            self.record(status, &msgs);
        }
    }
}

impl ContactLaw for DynamicContactLaw {
    fn name(&self) -> &str {
        &self.factory.name
    }

    fn max_stiffness(&self, grains: &GrainSet) -> f64 {
        let arrays = grain_arrays(grains);
        let mut k = f64::NAN;
        // SAFETY: as in `call_pairs`.
        let (status, msgs) =
            with_sink(|sink| unsafe { (self.factory.decl.max_stiffness)(self.instance, &arrays, &mut k, sink) });
        if status != abi::STATUS_OK {
            self.record(status, &msgs);
            return f64::NAN;
        }
        k
    }

    fn begin_step(&self, grains: &GrainArrays<'_>) {
        self.mirror.write().unwrap_or_else(|e| e.into_inner()).fill(grains);
    }

    fn pair_block(&self, ctx: &PairContext<'_>, b: &mut PairBlock<'_>) -> f64 {
        let n = b.len();
        let zero = |b: &mut PairBlock<'_>| {
            b.result.fill_zero();
            b.normal_force.fill(0.0);
            b.overlap.fill(0.0);
        };
        if self.failed.load(Ordering::Acquire) || n == 0 {
            zero(b);
            return 0.0;
        }
        let guard = self.mirror.read().unwrap_or_else(|e| e.into_inner());
        let mut local = None;
        let mirror = guard_or_copy(&guard, &ctx.grains, &mut local);
        let pairs: Vec<abi::PairC> = b.i.iter().zip(b.j).map(|(&i, &j)| abi::PairC { i, j }).collect();
        let mut history: Vec<DVec3> = (0..n).map(|k| DVec3::new(b.history[0][k], b.history[1][k], b.history[2][k])).collect();
        let mut out = vec![abi::PairForceC::default(); n];
        let call = abi::ContactCall {
            grains: mirror.arrays(),
            domain: domain_c(ctx.domain),
            dt: ctx.dt,
            count: n,
            pairs: pairs.as_ptr(),
            history: history.as_mut_ptr(),
            out: out.as_mut_ptr(),
        };
        self.call_pairs(&call);
        if self.failed.load(Ordering::Acquire) {
            zero(b);
            return 0.0;
        }
        let diag = b.diagnostics();
        let mut top = 0.0f64;
        for (k, (o, h)) in out.iter().zip(&history).enumerate() {
            for a in 0..3 {
                b.history[a][k] = h[a];
            }
            b.result.set(
                k,
                crate::plugin::PairResult {
                    force: o.force.to_array(),
                    torque_i: o.torque_i.to_array(),
                    torque_j: o.torque_j.to_array(),
                },
            );
            if diag {
                b.normal_force[k] = o.normal_force;
                b.overlap[k] = o.overlap;
            }
            let (ri, rj) = (mirror.radius[b.i[k] as usize], mirror.radius[b.j[k] as usize]);
            let rel = o.overlap * (1.0 / ri.min(rj));
            top = top.max(if rel > 0.0 { rel } else { 0.0 });
        }
        top
    }

    fn wall_forces(&self, ctx: &WallContext<'_>, contacts: &mut [WallContact]) {
        if self.failed.load(Ordering::Acquire) || contacts.is_empty() {
            return;
        }
        let guard = self.mirror.read().unwrap_or_else(|e| e.into_inner());
        let mut local = None;
        let mirror = guard_or_copy(&guard, &ctx.grains, &mut local);
        let grains = mirror.arrays();
        let domain = domain_c(ctx.domain);
        let mut converted: Vec<abi::WallContactC> = Vec::new();
        let ptr = if WALL_LAYOUT_MATCHES {
            contacts.as_mut_ptr() as *mut abi::WallContactC
        } else {
            converted = contacts
                .iter()
                .map(|c| abi::WallContactC {
                    grain: c.grain,
                    wall: c.wall,
                    overlap: c.overlap,
                    approach_speed: c.approach_speed,
                    force: c.force,
                })
                .collect();
            converted.as_mut_ptr()
        };
        let call = abi::WallCall { grains, domain, dt: ctx.dt, count: contacts.len(), contacts: ptr };
        // SAFETY: as in `call_pairs`.
        let (status, msgs) = with_sink(|sink| unsafe { (self.factory.decl.wall_forces)(self.instance, &call, sink) });
        if status != abi::STATUS_OK {
            self.record(status, &msgs);
        }
        if !WALL_LAYOUT_MATCHES {
            for (dst, src) in contacts.iter_mut().zip(&converted) {
                dst.force = src.force;
            }
        }
    }

    fn failure(&self) -> Option<String> {
        if self.failed.load(Ordering::Acquire) {
            self.error.lock().unwrap_or_else(|e| e.into_inner()).clone()
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn core_structs_share_the_abi_layout() {
        // The pair chunks (the hot path) go without copies; if this fails the law still
        // works, but through per-chunk copies. `WallContact` is not `#[repr(C)]` and rustc
        // reorders it today, so wall contacts (a few per step) are converted.
        #[allow(clippy::assertions_on_constants)]
        {
            assert!(PAIR_LAYOUT_MATCHES && PAIR_FORCE_LAYOUT_MATCHES);
        }
        assert_eq!(size_of::<DVec3>(), 24);
    }

    #[test]
    fn plain_data_trees_print_as_ron() {
        let v: ron::Value = ron::from_str(r#"(e: 7e8, n: 3, name: "a\"b", opt: None, some: Some(2.5), list: [1.5, -2], inner: (x: 1))"#).unwrap();
        let text = to_ron(&v);
        let back: ron::Value = ron::from_str(&text).unwrap();
        assert_eq!(back, v, "{text}");
        // After a `--set` round trip through JSON, None comes back as a unit.
        let json = serde_json::to_value(&v).unwrap();
        let v2: ron::Value = serde_json::from_value(json).unwrap();
        let text2 = to_ron(&v2);
        assert!(text2.contains("opt: None") && text2.contains("some: 2.5"), "{text2}");
        assert_eq!(to_ron(&ron::Value::Unit), "()");
    }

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
