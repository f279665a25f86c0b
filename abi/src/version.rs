//! The ABI version blocks that start every plugin declaration, and their checks.
//!
//! Before esker reads or calls anything else in a library it reads the frozen 16-byte
//! prefix of the block ([`AbiPrefix`]: [`MAGIC`], the ABI version, the block's size),
//! which every ABI version keeps. The version picks the rest: version 1
//! ([`ABI_VERSION_V1`], one record per grain and per pair, read through the host's
//! adapter) has the block [`BLOCK_V1`] and a [`PluginDeclaration`]; version 2
//! ([`ABI_VERSION`], per-component blocks) has [`BLOCK_V2`] and a
//! [`PluginDeclarationV2`](crate::PluginDeclarationV2). Only when the prefix matches a
//! version this esker speaks ([`SUPPORTED_ABI_VERSIONS`]) is the whole block
//! ([`AbiBlockOf`]) read and checked: pointer width, the sizes and alignments of every
//! shared struct of that version (named in [`STRUCT_NAMES`] / [`STRUCT_NAMES_V2`]), and
//! its layout hash ([`LAYOUT_HASH`] / [`LAYOUT_HASH_V2`]), an FNV-1a hash of the
//! version's field-by-field description ([`LAYOUT_DESCRIPTION`] /
//! [`LAYOUT_DESCRIPTION_V2`]) and of those sizes and alignments, computed at compile
//! time. Each mismatch is refused with a message that says what differs and that the
//! plugin must be rebuilt. The FNV-1a hash ([`fnv1a`], [`fnv1a_from`]) is also the one the
//! host uses for its checkpoint and cache keys.

use crate::types::{
    ContactCall, DomainC, FactoryDecl, GrainArrays, MessageSink, PairC, PairForceC, PluginDeclaration, StrRef, WallCall,
    WallContactC, ENTRY_SYMBOL,
};
use crate::v2types::{
    ColumnsC, ColumnsMutC, FactoryDeclV2, GrainColumnsC, PairBlockC, PluginDeclarationV2, WallCallV2,
};

/// The newest version of this ABI, the one [`declare_plugin!`](crate::declare_plugin)
/// declares: version 2, per-component blocks. Bump it on any change to a shared struct
/// or function signature (and keep the old version readable, as version 1 is).
pub const ABI_VERSION: u32 = 2;

/// ABI version 1: one record per grain and per pair (`PairC`, `PairForceC`), declared
/// with [`declare_plugin_v1!`](crate::declare_plugin_v1); esker still loads it, through
/// an adapter that copies every block (slower, same results).
pub const ABI_VERSION_V1: u32 = 1;

/// The ABI versions this build can load, oldest first.
pub const SUPPORTED_ABI_VERSIONS: [u32; 2] = [ABI_VERSION_V1, ABI_VERSION];

/// First eight bytes of every [`AbiBlock`]: `ESKERPLG`.
pub const MAGIC: u64 = u64::from_le_bytes(*b"ESKERPLG");

/// The frozen first 16 bytes of every [`AbiBlock`], of every ABI version: read these
/// first, and the rest only when they match.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AbiPrefix {
    /// [`MAGIC`].
    pub magic: u64,
    /// [`ABI_VERSION`] of the plugin's build.
    pub abi_version: u32,
    /// `size_of` the plugin's whole ABI block (that of its version).
    pub block_size: u32,
}

/// Names of the shared structs of ABI version 1, in the order of
/// [`AbiBlockOf::struct_sizes`].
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

/// Number of shared structs of ABI version 1.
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

/// Field-by-field description of the shared structs of ABI version 1, hashed into
/// [`AbiBlockOf::layout_hash`]. Keep it in step with the definitions in `types.rs`.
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

const fn compute_layout_hash<const N: usize>(description: &str, sizes: [usize; N], aligns: [usize; N]) -> u64 {
    let mut h = fnv1a_from(description.as_bytes(), FNV1A_OFFSET);
    let mut k = 0;
    while k < N {
        h = fnv1a_from(&(sizes[k] as u64).to_le_bytes(), h);
        h = fnv1a_from(&(aligns[k] as u64).to_le_bytes(), h);
        k += 1;
    }
    h
}

/// Hash of [`LAYOUT_DESCRIPTION`] and the sizes and alignments of the shared structs of
/// ABI version 1.
pub const LAYOUT_HASH: u64 = compute_layout_hash(LAYOUT_DESCRIPTION, SIZES, ALIGNS);

/// Names of the shared structs of ABI version 2, in the order of
/// [`AbiBlockOf::struct_sizes`] in [`BLOCK_V2`].
pub const STRUCT_NAMES_V2: [&str; STRUCT_COUNT_V2] = [
    "StrRef",
    "DomainC",
    "WallContactC",
    "MessageSink",
    "ColumnsC",
    "ColumnsMutC",
    "GrainColumnsC",
    "PairBlockC",
    "WallCallV2",
    "FactoryDeclV2",
    "PluginDeclarationV2",
];

/// Number of shared structs of ABI version 2.
pub const STRUCT_COUNT_V2: usize = 11;

const SIZES_V2: [usize; STRUCT_COUNT_V2] = [
    size_of::<StrRef>(),
    size_of::<DomainC>(),
    size_of::<WallContactC>(),
    size_of::<MessageSink>(),
    size_of::<ColumnsC>(),
    size_of::<ColumnsMutC>(),
    size_of::<GrainColumnsC>(),
    size_of::<PairBlockC>(),
    size_of::<WallCallV2>(),
    size_of::<FactoryDeclV2>(),
    size_of::<PluginDeclarationV2>(),
];

const ALIGNS_V2: [usize; STRUCT_COUNT_V2] = [
    align_of::<StrRef>(),
    align_of::<DomainC>(),
    align_of::<WallContactC>(),
    align_of::<MessageSink>(),
    align_of::<ColumnsC>(),
    align_of::<ColumnsMutC>(),
    align_of::<GrainColumnsC>(),
    align_of::<PairBlockC>(),
    align_of::<WallCallV2>(),
    align_of::<FactoryDeclV2>(),
    align_of::<PluginDeclarationV2>(),
];

/// Field-by-field description of the shared structs of ABI version 2, hashed into its
/// layout hash. Keep it in step with the definitions in `v2types.rs`.
pub const LAYOUT_DESCRIPTION_V2: &str = "v2:StrRef{ptr:*u8,len:usize}\
DomainC{lo:DVec3,hi:DVec3,periodic:u32}\
WallContactC{grain:u32,wall:u32,overlap:f64,approach_speed:f64,force:f64}\
MessageSink{ctx:*void,push:fn(*void,StrRef,StrRef)}\
ColumnsC{x:*f64,y:*f64,z:*f64}\
ColumnsMutC{x:*mut f64,y:*mut f64,z:*mut f64}\
GrainColumnsC{count:usize,position:ColumnsC,velocity:ColumnsC,angular_velocity:ColumnsC,radius:*f64,mass:*f64}\
PairBlockC{grains:GrainColumnsC,domain:DomainC,dt:f64,count:usize,i:*u32,j:*u32,history:ColumnsMutC,\
force:ColumnsMutC,torque_i:ColumnsMutC,torque_j:ColumnsMutC,diagnostics:u32,normal_force:*mut f64,overlap:*mut f64}\
WallCallV2{grains:GrainColumnsC,domain:DomainC,dt:f64,count:usize,contacts:*mut WallContactC}\
FactoryDeclV2{name:StrRef,kind:u32,summary:StrRef,parameter_docs:StrRef,default_params:fn(*sink)->i32,\
validate:fn(StrRef,*sink)->i32,create:fn(StrRef,**void,*sink)->i32,destroy:fn(*void),\
max_stiffness:fn(*void,*GrainColumnsC,*f64,*sink)->i32,pair_block:fn(*void,*PairBlockC,*mut f64,*sink)->i32,\
wall_forces:fn(*void,*WallCallV2,*sink)->i32}\
PluginDeclarationV2{abi:AbiBlockOf<11>,name:StrRef,version:StrRef,factory_count:usize,factories:*FactoryDeclV2}\
AbiBlockOf<N>{magic:u64,abi_version:u32,block_size:u32,layout_hash:u64,pointer_width:u32,struct_count:u32,\
struct_sizes:[u32;N],struct_aligns:[u32;N]}";

/// Hash of [`LAYOUT_DESCRIPTION_V2`] and the sizes and alignments of the shared structs
/// of ABI version 2.
pub const LAYOUT_HASH_V2: u64 = compute_layout_hash(LAYOUT_DESCRIPTION_V2, SIZES_V2, ALIGNS_V2);

const fn to_u32<const N: usize>(a: [usize; N]) -> [u32; N] {
    let mut out = [0u32; N];
    let mut k = 0;
    while k < N {
        out[k] = a[k] as u32;
        k += 1;
    }
    out
}

/// The ABI version block that starts every plugin declaration, for a version with `N`
/// shared structs. Its first 16 bytes are the frozen [`AbiPrefix`].
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AbiBlockOf<const N: usize> {
    /// [`MAGIC`].
    pub magic: u64,
    /// The ABI version ([`ABI_VERSION_V1`] or [`ABI_VERSION`]).
    pub abi_version: u32,
    /// `size_of::<AbiBlockOf<N>>()`.
    pub block_size: u32,
    /// The version's layout hash ([`LAYOUT_HASH`], [`LAYOUT_HASH_V2`]).
    pub layout_hash: u64,
    /// `size_of::<usize>()` in bits.
    pub pointer_width: u32,
    /// `N`, the number of shared structs.
    pub struct_count: u32,
    /// Sizes of the version's shared structs ([`STRUCT_NAMES`], [`STRUCT_NAMES_V2`]), bytes.
    pub struct_sizes: [u32; N],
    /// Their alignments, bytes.
    pub struct_aligns: [u32; N],
}

/// The block of ABI version 1 (the first field of a [`PluginDeclaration`]).
pub type AbiBlock = AbiBlockOf<STRUCT_COUNT>;

/// The block of ABI version 2 (the first field of a
/// [`PluginDeclarationV2`](crate::PluginDeclarationV2)).
pub type AbiBlockV2 = AbiBlockOf<STRUCT_COUNT_V2>;

/// ABI version 1's block of this build.
pub const BLOCK_V1: AbiBlock = AbiBlockOf {
    magic: MAGIC,
    abi_version: ABI_VERSION_V1,
    block_size: size_of::<AbiBlock>() as u32,
    layout_hash: LAYOUT_HASH,
    pointer_width: usize::BITS,
    struct_count: STRUCT_COUNT as u32,
    struct_sizes: to_u32(SIZES),
    struct_aligns: to_u32(ALIGNS),
};

/// ABI version 2's block of this build.
pub const BLOCK_V2: AbiBlockV2 = AbiBlockOf {
    magic: MAGIC,
    abi_version: ABI_VERSION,
    block_size: size_of::<AbiBlockV2>() as u32,
    layout_hash: LAYOUT_HASH_V2,
    pointer_width: usize::BITS,
    struct_count: STRUCT_COUNT_V2 as u32,
    struct_sizes: to_u32(SIZES_V2),
    struct_aligns: to_u32(ALIGNS_V2),
};

/// The supported versions as text: `version 1 (through an adapter) and version 2`.
fn supported_text() -> String {
    format!("version {ABI_VERSION_V1} (through an adapter, slower) and version {ABI_VERSION}")
}

impl AbiBlock {
    /// ABI version 1's block of this build ([`BLOCK_V1`]).
    pub const CURRENT: AbiBlock = BLOCK_V1;

    /// Checks the frozen prefix of a plugin's block against the versions this build
    /// speaks; on success returns the plugin's version ([`ABI_VERSION_V1`] or
    /// [`ABI_VERSION`]), whose whole block may then be read.
    pub fn check_prefix(found: &AbiPrefix) -> Result<u32, String> {
        if found.magic != MAGIC {
            return Err(format!(
                "the `{ENTRY_SYMBOL}` symbol does not point to an esker plugin declaration (bad magic number {:#018x})",
                found.magic
            ));
        }
        let expected = match found.abi_version {
            ABI_VERSION_V1 => BLOCK_V1.block_size,
            ABI_VERSION => BLOCK_V2.block_size,
            other => {
                return Err(format!(
                    "the plugin was built for esker plugin ABI version {other}, this esker speaks {}; rebuild the plugin against esker-plugin-abi {}",
                    supported_text(),
                    env!("CARGO_PKG_VERSION")
                ))
            }
        };
        if found.block_size != expected {
            return Err(format!(
                "the plugin's ABI block is {} bytes, this esker's is {expected} (same ABI version {} but a different build of esker-plugin-abi); rebuild the plugin",
                found.block_size, found.abi_version
            ));
        }
        Ok(found.abi_version)
    }
}

impl<const N: usize> AbiBlockOf<N> {
    /// Checks a whole block (after [`AbiBlock::check_prefix`]) against this build's
    /// block `cur` of the same version, whose structs are named `names`.
    pub fn check_against(&self, cur: &Self, names: &[&str; N]) -> Result<(), String> {
        let v = cur.abi_version;
        if self.pointer_width != cur.pointer_width {
            return Err(format!("the plugin is a {}-bit library, esker is {}-bit", self.pointer_width, cur.pointer_width));
        }
        if self.struct_count != cur.struct_count {
            return Err(format!(
                "the plugin declares {} shared structs, esker {} for ABI version {v}; rebuild the plugin",
                self.struct_count, cur.struct_count
            ));
        }
        #[allow(clippy::needless_range_loop)]
        for k in 0..N {
            if self.struct_sizes[k] != cur.struct_sizes[k] || self.struct_aligns[k] != cur.struct_aligns[k] {
                return Err(format!(
                    "struct {} is {} bytes (align {}) in the plugin but {} bytes (align {}) in esker's ABI version {v}; rebuild the plugin against esker-plugin-abi {}",
                    names[k],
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
                "the layout hash of the shared structs of ABI version {v} differs ({:#018x} in the plugin, {:#018x} in esker); rebuild the plugin against esker-plugin-abi {}",
                self.layout_hash,
                cur.layout_hash,
                env!("CARGO_PKG_VERSION")
            ));
        }
        Ok(())
    }
}

impl AbiBlock {
    /// Checks a whole version-1 block (after [`AbiBlock::check_prefix`]) against this
    /// build's [`BLOCK_V1`].
    pub fn check(&self) -> Result<(), String> {
        self.check_against(&BLOCK_V1, &STRUCT_NAMES)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a_gives_the_published_test_vectors() {
        assert_eq!(fnv1a(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a(b"foobar"), 0x8594_4171_f739_67e8);
        assert_eq!(fnv1a_from(b"bar", fnv1a(b"foo")), fnv1a(b"foobar"));
    }

    #[test]
    fn block_is_self_consistent() {
        let b = AbiBlock::CURRENT;
        let prefix = AbiPrefix { magic: b.magic, abi_version: b.abi_version, block_size: b.block_size };
        assert_eq!(AbiBlock::check_prefix(&prefix), Ok(ABI_VERSION_V1));
        assert!(b.check().is_ok());
        let bad = AbiPrefix { abi_version: ABI_VERSION + 1, ..prefix };
        let e = AbiBlock::check_prefix(&bad).unwrap_err();
        assert!(e.contains("ABI version 3") && e.contains("version 1") && e.contains("version 2"), "{e}");
        let mut other = b;
        other.struct_sizes[4] += 8;
        assert!(other.check().unwrap_err().contains("PairForceC"));
    }

    #[test]
    fn version_2_block_is_checked_on_its_own_structs() {
        let b = BLOCK_V2;
        let prefix = AbiPrefix { magic: b.magic, abi_version: b.abi_version, block_size: b.block_size };
        assert_eq!(AbiBlock::check_prefix(&prefix), Ok(ABI_VERSION));
        assert!(b.check_against(&BLOCK_V2, &STRUCT_NAMES_V2).is_ok());
        assert_ne!(LAYOUT_HASH, LAYOUT_HASH_V2);
        let mut other = b;
        other.struct_sizes[7] += 8;
        assert!(other.check_against(&BLOCK_V2, &STRUCT_NAMES_V2).unwrap_err().contains("PairBlockC"));
        let mut other = b;
        other.layout_hash ^= 1;
        assert!(other.check_against(&BLOCK_V2, &STRUCT_NAMES_V2).unwrap_err().contains("layout hash"));
        let short = AbiPrefix { block_size: b.block_size - 8, ..prefix };
        assert!(AbiBlock::check_prefix(&short).unwrap_err().contains("bytes"));
    }
}
