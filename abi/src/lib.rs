//! # esker-plugin-abi: the C ABI between esker and dynamically loaded plugins
//!
//! A dynamic plugin is a `cdylib` that exports one C symbol, [`ENTRY_SYMBOL`]
//! (`esker_plugin_entry`), returning a pointer to a static [`PluginDeclaration`]. The
//! declaration starts with an [`AbiBlock`] — magic number, [`ABI_VERSION`], the sizes and
//! alignments of every shared struct and a hash of their layout — which esker checks
//! before it reads or calls anything else. Then esker registers each declared factory
//! under its name, in the same registry the built-in plugins use.
//!
//! Everything that crosses the boundary is `#[repr(C)]` plain data and `extern "C"`
//! functions: pointers and lengths into the host's arrays (positions, velocities,
//! radii, the pair list, the tangential history, the output arrays), parameters as RON
//! text, and messages pushed back through a host callback ([`MessageSink`]). Rust trait
//! objects, `TypeId`s and allocations never cross it: the host owns every buffer, and a
//! plugin frees only what it allocated itself (its law instances, through `destroy`).
//!
//! The interface is batch-level: esker calls `pair_forces` once per chunk of pairs (1024),
//! so a dynamic law costs one indirect call per chunk, not one per contact. esker calls
//! it from its own worker threads, in parallel on disjoint chunks; a plugin must be
//! thread-safe and must not start thread pools of its own.
//!
//! Plugin authors do not write the `extern "C"` functions themselves: implement
//! [`ContactPlugin`] (parameters, validation, build) and [`ContactLaw`] (the batch
//! kernels) and declare the library with [`declare_plugin!`]. The generated functions
//! catch panics at the boundary and turn them into error messages: a panicking plugin
//! stops the run with its message instead of aborting esker.
//!
//! ```ignore
//! esker_plugin_abi::declare_plugin! {
//!     name: "my-contacts",
//!     contact_laws: [MyLawPlugin],
//! }
//! ```

#![warn(missing_docs)]

use std::ffi::c_void;
use std::panic::{catch_unwind, AssertUnwindSafe};

pub use glam::DVec3;
use serde::de::DeserializeOwned;
use serde::Serialize;

/// Version of this ABI. Bump it on any change to a shared struct or function signature.
pub const ABI_VERSION: u32 = 1;

/// First eight bytes of every [`AbiBlock`]: `ESKERPLG`.
pub const MAGIC: u64 = u64::from_le_bytes(*b"ESKERPLG");

/// Name of the entry symbol every plugin library exports.
pub const ENTRY_SYMBOL: &str = "esker_plugin_entry";

/// [`ENTRY_SYMBOL`] with its terminating NUL, for `dlsym`.
pub const ENTRY_SYMBOL_NUL: &[u8] = b"esker_plugin_entry\0";

/// Signature of the entry symbol.
pub type EntryFn = unsafe extern "C" fn() -> *const PluginDeclaration;

/// Success.
pub const STATUS_OK: i32 = 0;
/// The call failed; the messages say why.
pub const STATUS_ERROR: i32 = 1;
/// The plugin panicked; the message is the panic's.
pub const STATUS_PANIC: i32 = 2;
/// The parameters could not be parsed (syntax, unknown field, wrong type).
pub const STATUS_PARSE_ERROR: i32 = 3;

/// [`FactoryDecl::kind`] of a contact law (the only kind ABI 1 defines).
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

/// The frozen first 16 bytes of every [`AbiBlock`], of every ABI version: read these
/// first, and the rest only when they match.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AbiPrefix {
    /// [`MAGIC`].
    pub magic: u64,
    /// [`ABI_VERSION`] of the plugin's build.
    pub abi_version: u32,
    /// `size_of::<AbiBlock>()` of the plugin's build.
    pub block_size: u32,
}

/// Names of the shared structs, in the order of [`AbiBlock::struct_sizes`].
pub const STRUCT_NAMES: [&str; STRUCT_COUNT] = [
    "StrRef",
    "GrainArrays",
    "DomainC",
    "PairC",
    "PairForceC",
    "WallContactC",
    "ContactCall",
    "WallCall",
    "MessageSink",
    "FactoryDecl",
    "PluginDeclaration",
];

/// Number of shared structs.
pub const STRUCT_COUNT: usize = 11;

const SIZES: [usize; STRUCT_COUNT] = [
    size_of::<StrRef>(),
    size_of::<GrainArrays>(),
    size_of::<DomainC>(),
    size_of::<PairC>(),
    size_of::<PairForceC>(),
    size_of::<WallContactC>(),
    size_of::<ContactCall>(),
    size_of::<WallCall>(),
    size_of::<MessageSink>(),
    size_of::<FactoryDecl>(),
    size_of::<PluginDeclaration>(),
];

const ALIGNS: [usize; STRUCT_COUNT] = [
    align_of::<StrRef>(),
    align_of::<GrainArrays>(),
    align_of::<DomainC>(),
    align_of::<PairC>(),
    align_of::<PairForceC>(),
    align_of::<WallContactC>(),
    align_of::<ContactCall>(),
    align_of::<WallCall>(),
    align_of::<MessageSink>(),
    align_of::<FactoryDecl>(),
    align_of::<PluginDeclaration>(),
];

/// Field-by-field description of the shared structs, hashed into
/// [`AbiBlock::layout_hash`]. Keep it in step with the definitions above.
pub const LAYOUT_DESCRIPTION: &str = "StrRef{ptr:*u8,len:usize}\
GrainArrays{count:usize,position:*DVec3,velocity:*DVec3,angular_velocity:*DVec3,radius:*f64,mass:*f64}\
DomainC{lo:DVec3,hi:DVec3,periodic:u32}\
PairC{i:u32,j:u32}\
PairForceC{force:DVec3,torque_i:DVec3,torque_j:DVec3,normal_force:f64,overlap:f64}\
WallContactC{grain:u32,wall:u32,overlap:f64,approach_speed:f64,force:f64}\
ContactCall{grains:GrainArrays,domain:DomainC,dt:f64,count:usize,pairs:*PairC,history:*mut DVec3,out:*mut PairForceC}\
WallCall{grains:GrainArrays,domain:DomainC,dt:f64,count:usize,contacts:*mut WallContactC}\
MessageSink{ctx:*void,push:fn(*void,StrRef,StrRef)}\
FactoryDecl{name:StrRef,kind:u32,summary:StrRef,parameter_docs:StrRef,default_params:fn(*sink)->i32,\
validate:fn(StrRef,*sink)->i32,create:fn(StrRef,**void,*sink)->i32,destroy:fn(*void),\
max_stiffness:fn(*void,*GrainArrays,*f64,*sink)->i32,pair_forces:fn(*void,*ContactCall,*sink)->i32,\
wall_forces:fn(*void,*WallCall,*sink)->i32}\
PluginDeclaration{abi:AbiBlock,name:StrRef,version:StrRef,factory_count:usize,factories:*FactoryDecl}\
AbiBlock{magic:u64,abi_version:u32,block_size:u32,layout_hash:u64,pointer_width:u32,struct_count:u32,\
struct_sizes:[u32;11],struct_aligns:[u32;11]}";

/// The FNV-1a 64-bit offset basis, where [`fnv1a_from`] starts.
pub const FNV1A_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;

/// FNV-1a 64-bit hash of `bytes`: the one implementation esker has, for the layout hash
/// here and for the host's checkpoint and cache keys (`const`, so the layout hash is
/// computed at compile time).
pub const fn fnv1a(bytes: &[u8]) -> u64 {
    fnv1a_from(bytes, FNV1A_OFFSET)
}

/// FNV-1a 64-bit hash of `bytes` continuing from the hash `h` of what came before
/// ([`FNV1A_OFFSET`] for nothing).
pub const fn fnv1a_from(bytes: &[u8], mut h: u64) -> u64 {
    let mut k = 0;
    while k < bytes.len() {
        h ^= bytes[k] as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
        k += 1;
    }
    h
}

const fn compute_layout_hash() -> u64 {
    let mut h = fnv1a_from(LAYOUT_DESCRIPTION.as_bytes(), FNV1A_OFFSET);
    let mut k = 0;
    while k < STRUCT_COUNT {
        h = fnv1a_from(&(SIZES[k] as u64).to_le_bytes(), h);
        h = fnv1a_from(&(ALIGNS[k] as u64).to_le_bytes(), h);
        k += 1;
    }
    h
}

/// Hash of [`LAYOUT_DESCRIPTION`] and the sizes and alignments of the shared structs.
pub const LAYOUT_HASH: u64 = compute_layout_hash();

const fn to_u32<const N: usize>(a: [usize; N]) -> [u32; N] {
    let mut out = [0u32; N];
    let mut k = 0;
    while k < N {
        out[k] = a[k] as u32;
        k += 1;
    }
    out
}

/// The ABI version block that starts every [`PluginDeclaration`].
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AbiBlock {
    /// [`MAGIC`].
    pub magic: u64,
    /// [`ABI_VERSION`].
    pub abi_version: u32,
    /// `size_of::<AbiBlock>()`.
    pub block_size: u32,
    /// [`LAYOUT_HASH`].
    pub layout_hash: u64,
    /// `size_of::<usize>()` in bits.
    pub pointer_width: u32,
    /// [`STRUCT_COUNT`].
    pub struct_count: u32,
    /// Sizes of the structs named in [`STRUCT_NAMES`], bytes.
    pub struct_sizes: [u32; STRUCT_COUNT],
    /// Their alignments, bytes.
    pub struct_aligns: [u32; STRUCT_COUNT],
}

impl AbiBlock {
    /// The block of this build.
    pub const CURRENT: AbiBlock = AbiBlock {
        magic: MAGIC,
        abi_version: ABI_VERSION,
        block_size: size_of::<AbiBlock>() as u32,
        layout_hash: LAYOUT_HASH,
        pointer_width: usize::BITS,
        struct_count: STRUCT_COUNT as u32,
        struct_sizes: to_u32(SIZES),
        struct_aligns: to_u32(ALIGNS),
    };

    /// Checks the frozen prefix of a plugin's block against this build; on success the
    /// whole block may be read.
    pub fn check_prefix(found: &AbiPrefix) -> Result<(), String> {
        if found.magic != MAGIC {
            return Err(format!(
                "the `{ENTRY_SYMBOL}` symbol does not point to an esker plugin declaration (bad magic number {:#018x})",
                found.magic
            ));
        }
        if found.abi_version != ABI_VERSION {
            return Err(format!(
                "the plugin was built for esker plugin ABI version {}, this esker speaks version {ABI_VERSION}; rebuild the plugin against esker-plugin-abi {}",
                found.abi_version,
                env!("CARGO_PKG_VERSION")
            ));
        }
        if found.block_size != size_of::<AbiBlock>() as u32 {
            return Err(format!(
                "the plugin's ABI block is {} bytes, this esker's is {} (same ABI version {ABI_VERSION} but a different build of esker-plugin-abi); rebuild the plugin",
                found.block_size,
                size_of::<AbiBlock>()
            ));
        }
        Ok(())
    }

    /// Checks a whole block (after [`AbiBlock::check_prefix`]) against this build.
    pub fn check(&self) -> Result<(), String> {
        let cur = AbiBlock::CURRENT;
        if self.pointer_width != cur.pointer_width {
            return Err(format!("the plugin is a {}-bit library, esker is {}-bit", self.pointer_width, cur.pointer_width));
        }
        if self.struct_count != cur.struct_count {
            return Err(format!("the plugin declares {} shared structs, esker {}; rebuild the plugin", self.struct_count, cur.struct_count));
        }
        #[allow(clippy::needless_range_loop)]
        for k in 0..STRUCT_COUNT {
            if self.struct_sizes[k] != cur.struct_sizes[k] || self.struct_aligns[k] != cur.struct_aligns[k] {
                return Err(format!(
                    "struct {} is {} bytes (align {}) in the plugin but {} bytes (align {}) in esker; rebuild the plugin against esker-plugin-abi {}",
                    STRUCT_NAMES[k],
                    self.struct_sizes[k],
                    self.struct_aligns[k],
                    cur.struct_sizes[k],
                    cur.struct_aligns[k],
                    env!("CARGO_PKG_VERSION")
                ));
            }
        }
        if self.layout_hash != cur.layout_hash {
            return Err(format!(
                "the layout hash of the shared structs differs ({:#018x} in the plugin, {:#018x} in esker); rebuild the plugin against esker-plugin-abi {}",
                self.layout_hash,
                cur.layout_hash,
                env!("CARGO_PKG_VERSION")
            ));
        }
        Ok(())
    }
}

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

// ---------------------------------------------------------------------------------------
// The plugin author's side: safe views, traits and the generated extern "C" functions.
// ---------------------------------------------------------------------------------------

/// The grains, as slices.
#[derive(Debug, Clone, Copy)]
pub struct Grains<'a> {
    /// Centres, m.
    pub position: &'a [DVec3],
    /// Velocities, m/s.
    pub velocity: &'a [DVec3],
    /// Angular velocities, rad/s.
    pub angular_velocity: &'a [DVec3],
    /// Radii, m.
    pub radius: &'a [f64],
    /// Masses, kg.
    pub mass: &'a [f64],
}

unsafe fn slice<'a, T>(ptr: *const T, len: usize) -> &'a [T] {
    if len == 0 || ptr.is_null() {
        &[]
    } else {
        std::slice::from_raw_parts(ptr, len)
    }
}

unsafe fn slice_mut<'a, T>(ptr: *mut T, len: usize) -> &'a mut [T] {
    if len == 0 || ptr.is_null() {
        &mut []
    } else {
        std::slice::from_raw_parts_mut(ptr, len)
    }
}

impl Grains<'_> {
    /// Slices over the host's arrays.
    ///
    /// # Safety
    /// Every pointer must point to `count` valid elements that outlive the view.
    pub unsafe fn from_raw(g: &GrainArrays) -> Self {
        let n = g.count;
        Grains {
            position: slice(g.position, n),
            velocity: slice(g.velocity, n),
            angular_velocity: slice(g.angular_velocity, n),
            radius: slice(g.radius, n),
            mass: slice(g.mass, n),
        }
    }

    /// Number of grains.
    pub fn len(&self) -> usize {
        self.radius.len()
    }

    /// Whether there are no grains.
    pub fn is_empty(&self) -> bool {
        self.radius.is_empty()
    }
}

/// The box, with the host's minimum-image convention.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Domain {
    /// Lower corner, m.
    pub lo: DVec3,
    /// Upper corner, m.
    pub hi: DVec3,
    /// Periodic axes.
    pub periodic: [bool; 3],
}

impl Domain {
    /// From the C struct.
    pub fn from_c(d: &DomainC) -> Self {
        Domain { lo: d.lo, hi: d.hi, periodic: [d.periodic & 1 != 0, d.periodic & 2 != 0, d.periodic & 4 != 0] }
    }

    /// The C struct.
    pub fn to_c(&self) -> DomainC {
        let p = self.periodic;
        DomainC { lo: self.lo, hi: self.hi, periodic: p[0] as u32 | (p[1] as u32) << 1 | (p[2] as u32) << 2 }
    }

    /// Shortest image of a separation along periodic axes (the same arithmetic as
    /// esker-core's `Domain::min_image`, so results match bit for bit).
    #[inline]
    pub fn min_image(&self, mut d: DVec3) -> DVec3 {
        let l = self.hi - self.lo;
        if self.periodic[0] {
            d.x -= l.x * (d.x / l.x).round();
        }
        if self.periodic[1] {
            d.y -= l.y * (d.y / l.y).round();
        }
        if self.periodic[2] {
            d.z -= l.z * (d.z / l.z).round();
        }
        d
    }
}

/// Read-only inputs of a contact-law call.
#[derive(Debug, Clone, Copy)]
pub struct Context<'a> {
    /// The grains.
    pub grains: Grains<'a>,
    /// The box.
    pub domain: Domain,
    /// Time step, s.
    pub dt: f64,
}

/// A grain-grain and grain-wall contact law inside a plugin, called on batches (the
/// same contract as esker-core's `ContactLaw`). Called from several host threads at
/// once on disjoint chunks: use no interior mutability without synchronisation, and no
/// thread pools of your own.
pub trait ContactLaw: Send + Sync + 'static {
    /// Largest contact stiffness among the grains, N/m (sets Δt = ε / sqrt(max k / min m)).
    fn max_stiffness(&self, grains: &Grains<'_>) -> f64;
    /// Forces of a chunk of pairs: `out[k]` is the result of `pairs[k]`; `history[k]` is
    /// its tangential spring, m, updated in place.
    fn pair_forces(&self, ctx: &Context<'_>, pairs: &[PairC], history: &mut [DVec3], out: &mut [PairForceC]);
    /// Normal forces of grain-wall contacts (walls are frictionless): write `force`.
    fn wall_forces(&self, ctx: &Context<'_>, contacts: &mut [WallContactC]);
}

/// A named factory of contact laws: parameters, their checks, and the build.
pub trait ContactPlugin: 'static {
    /// The name scenarios use; must not clash with any other plugin.
    const NAME: &'static str;
    /// One-line description.
    const SUMMARY: &'static str;
    /// One line per parameter: `name: unit, meaning`.
    const PARAMETER_DOCS: &'static str;
    /// The parameters, parsed from the module's `params` (RON, with implicit `Some`).
    /// Its `Default` is what a module without `params` gets.
    type Params: Serialize + DeserializeOwned + Default;
    /// The law it builds.
    type Law: ContactLaw;
    /// Physical and consistency checks: `(field, message)` per problem.
    fn validate(_params: &Self::Params) -> Vec<(String, String)> {
        Vec::new()
    }
    /// Builds the law from validated parameters.
    fn build(params: &Self::Params) -> Result<Self::Law, String>;
}

/// Parses RON parameters the way esker passes them (implicit `Some`).
pub fn parse_params<T: DeserializeOwned>(text: &str) -> Result<T, String> {
    ron::Options::default()
        .with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME)
        .from_str(text)
        .map_err(|e| e.to_string())
}

/// The text of a panic payload.
pub fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "(a panic without a message)".to_string()
    }
}

/// Runs `f`, turning a panic into [`STATUS_PANIC`] with its message.
fn guard(sink: *const MessageSink, f: impl FnOnce() -> i32) -> i32 {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(status) => status,
        Err(payload) => {
            let msg = format!("the plugin panicked: {}", panic_message(&*payload));
            // SAFETY: the sink comes from the host. Pushing must not unwind: the host's
            // callback only copies.
            let _ = catch_unwind(AssertUnwindSafe(|| unsafe { MessageSink::send(sink, "", &msg) }));
            STATUS_PANIC
        }
    }
}

unsafe fn parse_checked<P: ContactPlugin>(params: StrRef, sink: *const MessageSink) -> Result<P::Params, i32> {
    let text = match std::str::from_utf8(params.as_bytes()) {
        Ok(t) => t,
        Err(e) => {
            MessageSink::send(sink, "", &format!("parameters are not UTF-8: {e}"));
            return Err(STATUS_PARSE_ERROR);
        }
    };
    let p: P::Params = match parse_params(text) {
        Ok(p) => p,
        Err(e) => {
            MessageSink::send(sink, "", &e);
            return Err(STATUS_PARSE_ERROR);
        }
    };
    let problems = P::validate(&p);
    if !problems.is_empty() {
        for (field, message) in &problems {
            MessageSink::send(sink, field, message);
        }
        return Err(STATUS_ERROR);
    }
    Ok(p)
}

unsafe extern "C" fn ffi_default_params<P: ContactPlugin>(sink: *const MessageSink) -> i32 {
    guard(sink, || {
        let pretty = ron::ser::PrettyConfig::default().struct_names(false);
        match ron::ser::to_string_pretty(&P::Params::default(), pretty) {
            Ok(text) => {
                MessageSink::send(sink, "", &text);
                STATUS_OK
            }
            Err(e) => {
                MessageSink::send(sink, "", &format!("cannot print the default parameters: {e}"));
                STATUS_ERROR
            }
        }
    })
}

unsafe extern "C" fn ffi_validate<P: ContactPlugin>(params: StrRef, sink: *const MessageSink) -> i32 {
    guard(sink, || match parse_checked::<P>(params, sink) {
        Ok(_) => STATUS_OK,
        Err(status) => status,
    })
}

unsafe extern "C" fn ffi_create<P: ContactPlugin>(params: StrRef, out: *mut *mut c_void, sink: *const MessageSink) -> i32 {
    guard(sink, || {
        let p = match parse_checked::<P>(params, sink) {
            Ok(p) => p,
            Err(status) => return status,
        };
        match P::build(&p) {
            Ok(law) => {
                let boxed: Box<P::Law> = Box::new(law);
                *out = Box::into_raw(boxed) as *mut c_void;
                STATUS_OK
            }
            Err(e) => {
                MessageSink::send(sink, "", &e);
                STATUS_ERROR
            }
        }
    })
}

unsafe extern "C" fn ffi_destroy<P: ContactPlugin>(instance: *mut c_void) {
    if !instance.is_null() {
        // A panic in a destructor is swallowed: there is nobody to report it to.
        let _ = catch_unwind(AssertUnwindSafe(|| drop(Box::from_raw(instance as *mut P::Law))));
    }
}

unsafe extern "C" fn ffi_max_stiffness<P: ContactPlugin>(
    instance: *const c_void,
    grains: *const GrainArrays,
    out: *mut f64,
    sink: *const MessageSink,
) -> i32 {
    guard(sink, || {
        let law = &*(instance as *const P::Law);
        let g = Grains::from_raw(&*grains);
        *out = law.max_stiffness(&g);
        STATUS_OK
    })
}

unsafe extern "C" fn ffi_pair_forces<P: ContactPlugin>(
    instance: *const c_void,
    call: *const ContactCall,
    sink: *const MessageSink,
) -> i32 {
    guard(sink, || {
        let law = &*(instance as *const P::Law);
        let c = &*call;
        let ctx = Context { grains: Grains::from_raw(&c.grains), domain: Domain::from_c(&c.domain), dt: c.dt };
        let pairs = slice(c.pairs, c.count);
        let history = slice_mut(c.history, c.count);
        let out = slice_mut(c.out, c.count);
        law.pair_forces(&ctx, pairs, history, out);
        STATUS_OK
    })
}

unsafe extern "C" fn ffi_wall_forces<P: ContactPlugin>(
    instance: *const c_void,
    call: *const WallCall,
    sink: *const MessageSink,
) -> i32 {
    guard(sink, || {
        let law = &*(instance as *const P::Law);
        let c = &*call;
        let ctx = Context { grains: Grains::from_raw(&c.grains), domain: Domain::from_c(&c.domain), dt: c.dt };
        let contacts = slice_mut(c.contacts, c.count);
        law.wall_forces(&ctx, contacts);
        STATUS_OK
    })
}

/// The declaration of a [`ContactPlugin`] (used by [`declare_plugin!`]).
pub const fn contact_factory<P: ContactPlugin>() -> FactoryDecl {
    FactoryDecl {
        name: StrRef::from_static(P::NAME),
        kind: KIND_CONTACT,
        summary: StrRef::from_static(P::SUMMARY),
        parameter_docs: StrRef::from_static(P::PARAMETER_DOCS),
        default_params: ffi_default_params::<P>,
        validate: ffi_validate::<P>,
        create: ffi_create::<P>,
        destroy: ffi_destroy::<P>,
        max_stiffness: ffi_max_stiffness::<P>,
        pair_forces: ffi_pair_forces::<P>,
        wall_forces: ffi_wall_forces::<P>,
    }
}

/// A plugin declaration over static factories (used by [`declare_plugin!`]).
pub const fn declaration(name: &'static str, version: &'static str, factories: &'static [FactoryDecl]) -> PluginDeclaration {
    PluginDeclaration {
        abi: AbiBlock::CURRENT,
        name: StrRef::from_static(name),
        version: StrRef::from_static(version),
        factory_count: factories.len(),
        factories: factories.as_ptr(),
    }
}

/// Declares a plugin library's entry symbol, `esker_plugin_entry`.
///
/// ```ignore
/// esker_plugin_abi::declare_plugin! {
///     name: "hertz-mindlin",            // library name, for listings
///     contact_laws: [HertzMindlinPlugin], // types implementing ContactPlugin
/// }
/// ```
/// The library's version is its crate's `CARGO_PKG_VERSION`.
#[macro_export]
macro_rules! declare_plugin {
    (name: $name:expr, contact_laws: [$($law:ty),* $(,)?] $(,)?) => {
        /// The esker plugin entry point (see esker-plugin-abi).
        #[no_mangle]
        pub extern "C" fn esker_plugin_entry() -> *const $crate::PluginDeclaration {
            const FACTORIES: &[$crate::FactoryDecl] = &[$($crate::contact_factory::<$law>()),*];
            static DECLARATION: $crate::PluginDeclaration =
                $crate::declaration($name, env!("CARGO_PKG_VERSION"), FACTORIES);
            &DECLARATION
        }
    };
}

#[cfg(test)]
mod tests {

    #[test]
    fn fnv1a_gives_the_published_test_vectors() {
        assert_eq!(fnv1a(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a(b"foobar"), 0x8594_4171_f739_67e8);
        assert_eq!(fnv1a_from(b"bar", fnv1a(b"foo")), fnv1a(b"foobar"));
    }

    use super::*;

    #[test]
    fn block_is_self_consistent() {
        let b = AbiBlock::CURRENT;
        let prefix = AbiPrefix { magic: b.magic, abi_version: b.abi_version, block_size: b.block_size };
        assert!(AbiBlock::check_prefix(&prefix).is_ok());
        assert!(b.check().is_ok());
        let bad = AbiPrefix { abi_version: ABI_VERSION + 1, ..prefix };
        assert!(AbiBlock::check_prefix(&bad).unwrap_err().contains("ABI version"));
        let mut other = b;
        other.struct_sizes[4] += 8;
        assert!(other.check().unwrap_err().contains("PairForceC"));
    }

    #[test]
    fn domain_round_trips_and_wraps() {
        let d = Domain { lo: DVec3::ZERO, hi: DVec3::new(1.0, 2.0, 3.0), periodic: [true, false, true] };
        assert_eq!(Domain::from_c(&d.to_c()), d);
        let m = d.min_image(DVec3::new(0.9, 1.5, -2.0));
        assert!((m.x + 0.1).abs() < 1e-12 && m.y == 1.5 && (m.z - 1.0).abs() < 1e-12);
    }

    #[test]
    fn implicit_some_params() {
        #[derive(serde::Deserialize, Debug)]
        struct P {
            a: Option<f64>,
            b: u32,
        }
        let p: P = parse_params("(a: 2.5, b: 3)").unwrap();
        assert_eq!((p.a, p.b), (Some(2.5), 3));
        assert!(parse_params::<P>("(a: 1.0)").unwrap_err().contains("b"));
    }
}
