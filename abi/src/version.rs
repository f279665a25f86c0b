//! The ABI version block that starts every plugin declaration, and its checks.
//!
//! Before esker reads or calls anything else in a library it reads the frozen 16-byte
//! prefix of the block ([`AbiPrefix`]: [`MAGIC`], [`ABI_VERSION`], the block's size),
//! which every ABI version keeps, and only when that matches the whole [`AbiBlock`]:
//! pointer width, the sizes and alignments of every shared struct (named in
//! [`STRUCT_NAMES`]), and [`LAYOUT_HASH`], an FNV-1a hash of [`LAYOUT_DESCRIPTION`] (a
//! field-by-field description of the structs) and of those sizes and alignments, computed
//! at compile time. Each mismatch is refused with a message that says what differs and
//! that the plugin must be rebuilt. The FNV-1a hash ([`fnv1a`], [`fnv1a_from`]) is also
//! the one the host uses for its checkpoint and cache keys.

use crate::types::{
    ContactCall, DomainC, FactoryDecl, GrainArrays, MessageSink, PairC, PairForceC, PluginDeclaration, StrRef, WallCall,
    WallContactC, ENTRY_SYMBOL,
};

/// Version of this ABI. Bump it on any change to a shared struct or function signature.
pub const ABI_VERSION: u32 = 1;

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
/// [`AbiBlock::layout_hash`]. Keep it in step with the definitions in `types.rs`.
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
        assert!(AbiBlock::check_prefix(&prefix).is_ok());
        assert!(b.check().is_ok());
        let bad = AbiPrefix { abi_version: ABI_VERSION + 1, ..prefix };
        assert!(AbiBlock::check_prefix(&bad).unwrap_err().contains("ABI version"));
        let mut other = b;
        other.struct_sizes[4] += 8;
        assert!(other.check().unwrap_err().contains("PairForceC"));
    }
}
