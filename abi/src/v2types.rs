//! The types of ABI version 2: the kernel's block shape, one array per component.
//!
//! Version 2 passes the host's arrays as they are: the grain state as three columns per
//! vector field ([`GrainColumnsC`]), and a block of pairs ([`PairBlockC`]) as the pair
//! indices `i`, `j`, the tangential springs per component (read and written in place),
//! the small per-pair result per component (force on `i`, torque on `i`, torque on `j`)
//! and, on sampled steps only, the normal force and the overlap of each pair. The call
//! returns the block's largest relative overlap through an out pointer, as the core's
//! `ContactLaw::pair_block` returns it. Nothing is copied on either side.
//!
//! A version-2 library's entry symbol returns a [`PluginDeclarationV2`]: the same frozen
//! prefix as every version ([`AbiPrefix`](crate::AbiPrefix)) with `abi_version: 2`, then
//! the rest of its [`AbiBlockV2`] (its own struct list and layout hash), then a table
//! of [`FactoryDeclV2`]. The text, the message sink, the parameter functions and the wall
//! contacts are those of version 1 ([`StrRef`], [`MessageSink`], [`WallContactC`]).

use std::ffi::c_void;

use crate::types::{
    CreateFn, DefaultParamsFn, DestroyFn, DomainC, MessageSink, StrRef, ValidateFn, WallContactC,
};
use crate::version::AbiBlockV2;

/// Three read-only columns of a vector field (x, y, z), each with one entry per grain.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct ColumnsC {
    /// x components.
    pub x: *const f64,
    /// y components.
    pub y: *const f64,
    /// z components.
    pub z: *const f64,
}

/// Three writable columns of a vector field (x, y, z), each with one entry per pair.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct ColumnsMutC {
    /// x components.
    pub x: *mut f64,
    /// y components.
    pub y: *mut f64,
    /// z components.
    pub z: *mut f64,
}

/// The host's grain state, one column per component, each of length `count`, in the
/// kernel's current (cell) order.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct GrainColumnsC {
    /// Number of grains.
    pub count: usize,
    /// Centres, m.
    pub position: ColumnsC,
    /// Velocities, m/s.
    pub velocity: ColumnsC,
    /// Angular velocities, rad/s.
    pub angular_velocity: ColumnsC,
    /// Radii, m.
    pub radius: *const f64,
    /// Masses, kg.
    pub mass: *const f64,
}

/// One block of `count` candidate pairs `(i[k], j[k])`, `i < j`, with their springs and
/// result slots, all per component: the core's `PairBlock` across the boundary.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct PairBlockC {
    /// The grains.
    pub grains: GrainColumnsC,
    /// The box (minimum image along periodic axes).
    pub domain: DomainC,
    /// Time step, s.
    pub dt: f64,
    /// Pairs in the block.
    pub count: usize,
    /// First grain of each pair (`count` indices below `grains.count`).
    pub i: *const u32,
    /// Second grain of each pair.
    pub j: *const u32,
    /// Tangential spring of each pair as seen from `i`, m; updated in place (`count`).
    pub history: ColumnsMutC,
    /// Output: force on `i` (grain `j` gets the opposite), N (`count`).
    pub force: ColumnsMutC,
    /// Output: torque on `i`, N m (`count`).
    pub torque_i: ColumnsMutC,
    /// Output: torque on `j`, N m (`count`).
    pub torque_j: ColumnsMutC,
    /// 1 on sampled steps, when `normal_force` and `overlap` have `count` entries to
    /// write; 0 otherwise, when they are null.
    pub diagnostics: u32,
    /// Output on sampled steps: normal-force magnitude, N (0 when not touching).
    pub normal_force: *mut f64,
    /// Output on sampled steps: overlap r_i + r_j − |x_j − x_i|, m (≤ 0 when not touching).
    pub overlap: *mut f64,
}

/// Inputs and outputs of one version-2 `wall_forces` call.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct WallCallV2 {
    /// The grains.
    pub grains: GrainColumnsC,
    /// The box.
    pub domain: DomainC,
    /// Time step, s.
    pub dt: f64,
    /// Contacts.
    pub count: usize,
    /// The contacts (`count`); the law writes their `force`.
    pub contacts: *mut WallContactC,
}

/// Largest contact stiffness among the grains, N/m, into `*out`.
pub type MaxStiffnessV2Fn =
    unsafe extern "C" fn(instance: *const c_void, grains: *const GrainColumnsC, out: *mut f64, sink: *const MessageSink) -> i32;
/// Forces of a block of pairs; the block's largest overlap as a fraction of the smaller
/// radius, max(0, δ_n · (1 / min(r_i, r_j))), into `*top`.
pub type PairBlockFn =
    unsafe extern "C" fn(instance: *const c_void, block: *const PairBlockC, top: *mut f64, sink: *const MessageSink) -> i32;
/// Normal forces of a chunk of grain-wall contacts.
pub type WallForcesV2Fn = unsafe extern "C" fn(instance: *const c_void, call: *const WallCallV2, sink: *const MessageSink) -> i32;

/// One named factory of a version-2 plugin library.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct FactoryDeclV2 {
    /// The name scenarios use (`(plugin: "hertz-mindlin")`).
    pub name: StrRef,
    /// What it builds: [`KIND_CONTACT`](crate::KIND_CONTACT).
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
    /// See [`MaxStiffnessV2Fn`].
    pub max_stiffness: MaxStiffnessV2Fn,
    /// See [`PairBlockFn`].
    pub pair_block: PairBlockFn,
    /// See [`WallForcesV2Fn`].
    pub wall_forces: WallForcesV2Fn,
}

// SAFETY: a declaration is immutable static data (text and function pointers).
unsafe impl Sync for FactoryDeclV2 {}
unsafe impl Send for FactoryDeclV2 {}

/// What the entry symbol of a version-2 library returns.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct PluginDeclarationV2 {
    /// Checked before anything else; `abi.abi_version` is 2.
    pub abi: AbiBlockV2,
    /// Library name (for listings and messages).
    pub name: StrRef,
    /// Library version.
    pub version: StrRef,
    /// Number of factories.
    pub factory_count: usize,
    /// The factories.
    pub factories: *const FactoryDeclV2,
}

// SAFETY: immutable static data.
unsafe impl Sync for PluginDeclarationV2 {}
unsafe impl Send for PluginDeclarationV2 {}
