//! The contact-law traits: [`ContactLaw`], called on blocks of grain pairs and chunks of
//! grain-wall contacts, and [`PairLaw`], the simpler one-pair-at-a-time form that most
//! laws implement and that gets [`ContactLaw`] from a blanket implementation.
//!
//! The core calls a law once per block of pairs (a few thousand), never once per
//! contact, so the law's inner loop stays monomorphic and the dispatch cost vanishes; the
//! block loop of a [`PairLaw`] is compiled once per CPU level by the kernel
//! ([`crate::kernel::pairs`]). The batch types the calls take are in
//! [`super::batch`].

use glam::DVec3;

use super::batch::{GrainArrays, PairBlock, PairContext, PairForce, PairInput, WallContact, WallContext, WallFriction};
use crate::grains::GrainSet;

/// A grain-grain and grain-wall contact law, called on blocks of pairs.
///
/// Most laws implement the simpler [`PairLaw`] (one function per pair) and get this
/// trait from a blanket implementation whose block loop the compiler vectorises for the
/// CPU at hand ([`crate::kernel::pairs`]). Implement `ContactLaw` directly only to own
/// the block loop (a law in a plugin library does, through the C ABI adapter).
pub trait ContactLaw: Send + Sync {
    /// The module name.
    fn name(&self) -> &str;
    /// Largest contact stiffness among the grains, N/m (for Δt, Eq 13).
    fn max_stiffness(&self, grains: &GrainSet) -> f64;
    /// Called once per step, before [`ContactLaw::wall_forces`] and the first
    /// [`ContactLaw::pair_block`], with the step's grain state (a law that needs another
    /// layout copies it here). Default: nothing.
    fn begin_step(&self, _grains: &GrainArrays<'_>) {}
    /// Forces of a block of pairs; returns the largest overlap of the block as a fraction
    /// of the smaller radius, max(0, δ_n / min(r_i, r_j)), so the core can stop a run
    /// whose contacts are too soft.
    fn pair_block(&self, ctx: &PairContext<'_>, block: &mut PairBlock<'_>) -> f64;
    /// Normal forces of a chunk of grain-wall contacts (the friction, if any, comes after:
    /// `wall_friction_forces`).
    fn wall_forces(&self, ctx: &WallContext<'_>, contacts: &mut [WallContact]);
    /// Coulomb friction coefficient μ_w of grain contacts with the wall named `wall`
    /// (`ice`, `x-`, ...); 0 (the default, the paper's walls) leaves the wall
    /// frictionless and costs nothing.
    fn wall_friction(&self, _wall: &str) -> f64 {
        0.0
    }
    /// Tangential forces of the contacts on walls with friction: for each `friction[k]`
    /// with `friction > 0`, belonging to `contacts[k]` (whose normal force
    /// [`ContactLaw::wall_forces`] wrote), the spring update and the friction force.
    /// Called only when some wall has friction. Default: nothing (frictionless).
    fn wall_friction_forces(&self, _ctx: &WallContext<'_>, _contacts: &[WallContact], _friction: &mut [WallFriction]) {}
    /// The error that stopped the law, if any (a dynamic plugin that failed or panicked
    /// inside [`ContactLaw::pair_block`] or another call). The scene checks it after each
    /// batch of calls and stops the run with [`ModelError::Module`]. Laws that cannot fail
    /// keep the default.
    fn failure(&self) -> Option<String> {
        None
    }
    /// Whether a pair of grains that do not touch (|d| ≥ r_i + r_j) always gets exact
    /// `+0.0` results (force and torques) and a `+0.0` spring, so that leaving it out of
    /// a step changes no bit. The scene then runs the steps between two looks on the
    /// pairs that may touch only ([`crate::dem`]'s active pairs). Default `false`, as a
    /// law with forces across a gap (cohesion, liquid bridges) must keep.
    fn zero_when_apart(&self) -> bool {
        false
    }
}

/// A contact law written one pair at a time. The blanket implementation of
/// [`ContactLaw`] runs [`PairLaw::pair`] over each block in a loop that gathers the
/// per-component grain arrays and that the compiler vectorises (AVX-512, AVX2 or
/// scalar, picked at run time), so `pair` should be branch-free: compute both sides of a
/// condition and select (`if c { a } else { b }` on plain values compiles to a select),
/// and mark it `#[inline(always)]`. No fused multiply-add: the bits then do not depend on
/// the vector width.
pub trait PairLaw: Send + Sync + 'static {
    /// The module name.
    fn name(&self) -> &str;
    /// Largest contact stiffness among the grains, N/m (for Δt, Eq 13).
    fn max_stiffness(&self, grains: &GrainSet) -> f64;
    /// Force and torques of one pair at time step `dt` (s); `history` is the pair's
    /// tangential spring (m), updated in place.
    fn pair(&self, dt: f64, input: &PairInput, history: &mut DVec3) -> PairForce;
    /// Normal forces of a chunk of grain-wall contacts (the friction, if any, comes after:
    /// `wall_friction_forces`).
    fn wall_forces(&self, ctx: &WallContext<'_>, contacts: &mut [WallContact]);
    /// Coulomb friction coefficient μ_w of grain contacts with the wall named `wall`
    /// (`ice`, `x-`, ...); 0 (the default, the paper's walls) leaves the wall
    /// frictionless and costs nothing.
    fn wall_friction(&self, _wall: &str) -> f64 {
        0.0
    }
    /// Tangential forces of the contacts on walls with friction: for each `friction[k]`
    /// with `friction > 0`, belonging to `contacts[k]` (whose normal force
    /// [`ContactLaw::wall_forces`] wrote), the spring update and the friction force.
    /// Called only when some wall has friction. Default: nothing (frictionless).
    fn wall_friction_forces(&self, _ctx: &WallContext<'_>, _contacts: &[WallContact], _friction: &mut [WallFriction]) {}
    /// [`ContactLaw::zero_when_apart`]: whether [`PairLaw::pair`] gives exact `+0.0`
    /// results and sets the spring to `+0.0` for every pair that does not touch. Default
    /// `false`.
    fn zero_when_apart(&self) -> bool {
        false
    }
    /// The block loop itself; returns the block's largest
    /// [`overlap_fraction_bits`](crate::kernel::pairs::overlap_fraction_bits) as a
    /// double. The default calls [`PairLaw::pair`] pair by pair
    /// ([`pair_rows_each`](crate::kernel::pairs::pair_rows_each)). A law may replace it
    /// with a loop of its own that gives the same bits, for instance split into phases
    /// so that fewer values are live at once (Hookean-Coulomb does). It is inlined into
    /// the core's per-CPU versions of the loop, so mark it `#[inline(always)]` and keep
    /// it branch-free.
    ///
    /// # Safety
    /// The caller keeps the [`PairRows`](crate::kernel::pairs::PairRows) contract
    /// (lengths and indices checked), so the loop may read without bounds checks.
    #[inline(always)]
    unsafe fn pair_rows<const DIAG: bool>(&self, rows: crate::kernel::pairs::PairRows<'_>) -> f64
    where
        Self: Sized,
    {
        // SAFETY: the caller's contract.
        unsafe { crate::kernel::pairs::pair_rows_each::<Self, DIAG>(self, rows) }
    }
}

impl<L: PairLaw> ContactLaw for L {
    fn name(&self) -> &str {
        PairLaw::name(self)
    }
    fn max_stiffness(&self, grains: &GrainSet) -> f64 {
        PairLaw::max_stiffness(self, grains)
    }
    fn pair_block(&self, ctx: &PairContext<'_>, block: &mut PairBlock<'_>) -> f64 {
        crate::kernel::pairs::run_block(self, ctx, block)
    }
    fn wall_forces(&self, ctx: &WallContext<'_>, contacts: &mut [WallContact]) {
        PairLaw::wall_forces(self, ctx, contacts)
    }
    fn wall_friction(&self, wall: &str) -> f64 {
        PairLaw::wall_friction(self, wall)
    }
    fn wall_friction_forces(&self, ctx: &WallContext<'_>, contacts: &[WallContact], friction: &mut [WallFriction]) {
        PairLaw::wall_friction_forces(self, ctx, contacts, friction)
    }
    fn zero_when_apart(&self) -> bool {
        PairLaw::zero_when_apart(self)
    }
}
