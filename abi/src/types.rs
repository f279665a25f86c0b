//! The types that cross the boundary between esker and a plugin library.
//!
//! The types of ABI version 1, and those every version shares (the text, the box, the
//! wall contacts, the message sink, the parameter functions, the entry symbol and the
//! status codes); version 2's own are in `v2types`.
//!
//! Only `#[repr(C)]` plain data and `extern "C"` function pointers: borrowed text
//! ([`StrRef`]), pointers and lengths into the host's arrays ([`GrainArrays`], the pairs,
//! the tangential springs, the results), the box ([`DomainC`]), the records of one batch
//! call ([`ContactCall`], [`WallCall`]) and the host callback that copies messages back
//! ([`MessageSink`]). A library declares itself with a static [`PluginDeclaration`] (its
//! ABI block, see `version`, then its factories, [`FactoryDecl`]) that the entry symbol
//! [`ENTRY_SYMBOL`] returns. Every function returns one of the `STATUS_*` codes.
//!
//! Any change to a struct here or to a function signature changes the ABI: bump
//! [`ABI_VERSION`](crate::ABI_VERSION) and keep
//! [`LAYOUT_DESCRIPTION`](crate::LAYOUT_DESCRIPTION) in step.

use std::ffi::c_void;

use glam::DVec3;

use crate::version::AbiBlock;

/// Name of the entry symbol every plugin library exports.
pub const ENTRY_SYMBOL: &str = "esker_plugin_entry";

/// [`ENTRY_SYMBOL`] with its terminating NUL, for `dlsym`.
pub const ENTRY_SYMBOL_NUL: &[u8] = b"esker_plugin_entry\0";

/// Signature of the entry symbol. The pointer it returns starts with the frozen
/// [`AbiPrefix`](crate::AbiPrefix); its ABI version says what follows: a
/// [`PluginDeclaration`] (version 1) or a
/// [`PluginDeclarationV2`](crate::PluginDeclarationV2) (version 2).
pub type EntryFn = unsafe extern "C" fn() -> *const crate::version::AbiPrefix;

/// Success.
pub const STATUS_OK: i32 = 0;
/// The call failed; the messages say why.
pub const STATUS_ERROR: i32 = 1;
/// The plugin panicked; the message is the panic's.
pub const STATUS_PANIC: i32 = 2;
/// The parameters could not be parsed (syntax, unknown field, wrong type).
pub const STATUS_PARSE_ERROR: i32 = 3;

/// [`FactoryDecl::kind`] of a contact law (the only kind ABI versions 1 and 2 define).
pub const KIND_CONTACT: u32 = 1;

/// Borrowed UTF-8 text: pointer and length (no terminating NUL).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct StrRef {
    /// First byte (may dangle when `len` is 0).
    pub ptr: *const u8,
    /// Length in bytes.
    pub len: usize,
}

impl StrRef {
    /// A reference to a static string (usable in statics).
    pub const fn from_static(s: &'static str) -> Self {
        Self { ptr: s.as_ptr(), len: s.len() }
    }

    /// A reference to `s`, valid while `s` lives.
    pub fn new(s: &str) -> Self {
        Self { ptr: s.as_ptr(), len: s.len() }
    }

    /// The bytes.
    ///
    /// # Safety
    /// `ptr` must point to `len` readable bytes that outlive the result.
    pub unsafe fn as_bytes<'a>(&self) -> &'a [u8] {
        if self.len == 0 || self.ptr.is_null() {
            &[]
        } else {
            std::slice::from_raw_parts(self.ptr, self.len)
        }
    }

    /// The text, with invalid UTF-8 replaced.
    ///
    /// # Safety
    /// As [`StrRef::as_bytes`].
    pub unsafe fn to_string_lossy(&self) -> String {
        String::from_utf8_lossy(self.as_bytes()).into_owned()
    }
}

/// The host's grain arrays (one entry per grain, all of length `count`). `DVec3` is
/// glam's `#[repr(C)] { x, y, z: f64 }`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct GrainArrays {
    /// Number of grains.
    pub count: usize,
    /// Centres, m.
    pub position: *const DVec3,
    /// Velocities, m/s.
    pub velocity: *const DVec3,
    /// Angular velocities, rad/s.
    pub angular_velocity: *const DVec3,
    /// Radii, m.
    pub radius: *const f64,
    /// Masses, kg.
    pub mass: *const f64,
}

/// The simulation box.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DomainC {
    /// Lower corner, m.
    pub lo: DVec3,
    /// Upper corner, m.
    pub hi: DVec3,
    /// Periodic axes as bits: 1 = x, 2 = y, 4 = z.
    pub periodic: u32,
}

/// One candidate pair `i < j` (grain indices into [`GrainArrays`]).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PairC {
    /// First grain.
    pub i: u32,
    /// Second grain.
    pub j: u32,
}

/// Output of one pair.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PairForceC {
    /// Force on grain `i` (grain `j` gets the opposite), N.
    pub force: DVec3,
    /// Torque on grain `i`, N m.
    pub torque_i: DVec3,
    /// Torque on grain `j`, N m.
    pub torque_j: DVec3,
    /// Magnitude of the normal force, N (0 when not touching).
    pub normal_force: f64,
    /// Overlap r_i + r_j − |x_j − x_i|, m (≤ 0 when not touching).
    pub overlap: f64,
}

/// One grain touching one wall; the law writes `force`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WallContactC {
    /// Grain index.
    pub grain: u32,
    /// Wall index.
    pub wall: u32,
    /// Overlap r − distance, m (> 0).
    pub overlap: f64,
    /// Approach speed along the wall normal (positive when closing), m/s.
    pub approach_speed: f64,
    /// Output: normal force pushing the grain off the wall, N (≥ 0).
    pub force: f64,
}

/// Inputs and outputs of one `pair_forces` call: a chunk of `count` pairs.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct ContactCall {
    /// The grains.
    pub grains: GrainArrays,
    /// The box.
    pub domain: DomainC,
    /// Time step, s.
    pub dt: f64,
    /// Pairs in the chunk.
    pub count: usize,
    /// The pairs (`count`).
    pub pairs: *const PairC,
    /// Each pair's tangential spring, m, updated in place (`count`).
    pub history: *mut DVec3,
    /// Results, one per pair (`count`).
    pub out: *mut PairForceC,
}

/// Inputs and outputs of one `wall_forces` call.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct WallCall {
    /// The grains.
    pub grains: GrainArrays,
    /// The box.
    pub domain: DomainC,
    /// Time step, s.
    pub dt: f64,
    /// Contacts.
    pub count: usize,
    /// The contacts (`count`); the law writes their `force`.
    pub contacts: *mut WallContactC,
}

/// A host callback that copies a message (and the parameter field it concerns, empty
/// when none) into host memory. The plugin never hands the host an allocation.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct MessageSink {
    /// Host state, passed back to `push`.
    pub ctx: *mut c_void,
    /// Copies one message.
    pub push: unsafe extern "C" fn(ctx: *mut c_void, field: StrRef, message: StrRef),
}

impl MessageSink {
    /// Pushes a message.
    ///
    /// # Safety
    /// `sink` must be null or a valid sink from the host.
    pub unsafe fn send(sink: *const MessageSink, field: &str, message: &str) {
        if let Some(s) = sink.as_ref() {
            (s.push)(s.ctx, StrRef::new(field), StrRef::new(message));
        }
    }
}

/// Pushes the default parameters (RON text) as one message.
pub type DefaultParamsFn = unsafe extern "C" fn(sink: *const MessageSink) -> i32;
/// Parses and validates RON parameters, pushing one message per problem.
pub type ValidateFn = unsafe extern "C" fn(params: StrRef, sink: *const MessageSink) -> i32;
/// Builds a law instance from RON parameters into `*out`.
pub type CreateFn = unsafe extern "C" fn(params: StrRef, out: *mut *mut c_void, sink: *const MessageSink) -> i32;
/// Frees an instance made by `create`.
pub type DestroyFn = unsafe extern "C" fn(instance: *mut c_void);
/// Largest contact stiffness among the grains, N/m, into `*out`.
pub type MaxStiffnessFn =
    unsafe extern "C" fn(instance: *const c_void, grains: *const GrainArrays, out: *mut f64, sink: *const MessageSink) -> i32;
/// Forces of a chunk of pairs.
pub type PairForcesFn = unsafe extern "C" fn(instance: *const c_void, call: *const ContactCall, sink: *const MessageSink) -> i32;
/// Forces of a chunk of grain-wall contacts.
pub type WallForcesFn = unsafe extern "C" fn(instance: *const c_void, call: *const WallCall, sink: *const MessageSink) -> i32;

/// One named factory of a plugin library.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct FactoryDecl {
    /// The name scenarios use (`(plugin: "hertz-mindlin")`).
    pub name: StrRef,
    /// What it builds: [`KIND_CONTACT`].
    pub kind: u32,
    /// One-line description.
    pub summary: StrRef,
    /// One line per parameter: `name: unit, meaning`.
    pub parameter_docs: StrRef,
    /// See [`DefaultParamsFn`].
    pub default_params: DefaultParamsFn,
    /// See [`ValidateFn`].
    pub validate: ValidateFn,
    /// See [`CreateFn`].
    pub create: CreateFn,
    /// See [`DestroyFn`].
    pub destroy: DestroyFn,
    /// See [`MaxStiffnessFn`].
    pub max_stiffness: MaxStiffnessFn,
    /// See [`PairForcesFn`].
    pub pair_forces: PairForcesFn,
    /// See [`WallForcesFn`].
    pub wall_forces: WallForcesFn,
}

// SAFETY: a declaration is immutable static data (text and function pointers).
unsafe impl Sync for FactoryDecl {}
unsafe impl Send for FactoryDecl {}

/// What the entry symbol returns.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct PluginDeclaration {
    /// Checked before anything else.
    pub abi: AbiBlock,
    /// Library name (for listings and messages).
    pub name: StrRef,
    /// Library version.
    pub version: StrRef,
    /// Number of factories.
    pub factory_count: usize,
    /// The factories.
    pub factories: *const FactoryDecl,
}

// SAFETY: immutable static data.
unsafe impl Sync for PluginDeclaration {}
unsafe impl Send for PluginDeclaration {}
