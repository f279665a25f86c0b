//! The plugin author's side of ABI version 2: safe views of the host's data and the
//! traits to implement (version 1's are in [`crate::v1`]).
//!
//! A plugin implements [`ContactPlugin`] (its name, its parameters as a serde type with a
//! `Default`, their checks, the build) and [`ContactLaw`] (the largest stiffness, one
//! pair's force, the grain-wall forces), and never touches a raw pointer: the generated
//! functions (see `export`) hand it slices over the host's per-component arrays
//! ([`GrainColumns`], [`PairBlock`]), the box with the host's minimum-image convention
//! ([`Domain`], [`MinImage`]) and the time step ([`Context`]).
//!
//! The author writes one function per pair, [`ContactLaw::pair`], and gets the block
//! loop for free: the default [`ContactLaw::pair_block`] ([`pair_block_each`]) gathers the
//! per-component grain arrays, evaluates `pair` and scatters the result, with the same
//! arithmetic as esker-core's block loop (the select-based minimum image, the overlap
//! fraction δ_n · (1 / min(r_i, r_j))), compiled for AVX-512, AVX2 and the baseline CPU,
//! the fastest timed and picked at the first large block; with a branch-free `pair` the
//! compiler vectorises it. A law that
//! has a vector loop of its own overrides `pair_block`. No fused multiply-add: the bits
//! then do not depend on the CPU. Parameters arrive as RON text and are parsed as esker
//! parses its own ([`parse_params`], implicit `Some`).

mod block_loop;

pub use block_loop::pair_block_each;

use glam::DVec3;
use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::types::{DomainC, WallContactC};
use crate::v2types::{ColumnsC, ColumnsMutC, GrainColumnsC};

pub(crate) unsafe fn slice<'a, T>(ptr: *const T, len: usize) -> &'a [T] {
    if len == 0 || ptr.is_null() {
        &[]
    } else {
        std::slice::from_raw_parts(ptr, len)
    }
}

pub(crate) unsafe fn slice_mut<'a, T>(ptr: *mut T, len: usize) -> &'a mut [T] {
    if len == 0 || ptr.is_null() {
        &mut []
    } else {
        std::slice::from_raw_parts_mut(ptr, len)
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

/// The minimum-image box of a pair loop, with esker-core's kernel arithmetic: half the
/// box length along periodic axes (+∞ along the others) and the lengths, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MinImage {
    /// Half the box length along periodic axes, +∞ along the others, m.
    pub half: [f64; 3],
    /// Box lengths, m.
    pub len: [f64; 3],
}

impl MinImage {
    /// The box of `domain`.
    pub fn new(domain: &Domain) -> Self {
        let size = domain.hi - domain.lo;
        let half = |a: usize| if domain.periodic[a] { 0.5 * size[a] } else { f64::INFINITY };
        Self { half: [half(0), half(1), half(2)], len: [size.x, size.y, size.z] }
    }

    /// Minimum image of separation component `d` along `axis` (branch-free; the bits of
    /// esker-core's kernel, exact for wrapped positions).
    #[inline(always)]
    pub fn apply(&self, axis: usize, d: f64) -> f64 {
        let (half, l) = (self.half[axis], self.len[axis]);
        let a = if d > half { d - l } else { d };
        if d < -half {
            d + l
        } else {
            a
        }
    }
}

/// The grains, one slice per component (each of one length, the grain count).
#[derive(Debug, Clone, Copy)]
pub struct GrainColumns<'a> {
    /// Centres x, y, z, m.
    pub position: [&'a [f64]; 3],
    /// Velocities, m/s.
    pub velocity: [&'a [f64]; 3],
    /// Angular velocities, rad/s.
    pub angular_velocity: [&'a [f64]; 3],
    /// Radii, m.
    pub radius: &'a [f64],
    /// Masses, kg.
    pub mass: &'a [f64],
}

unsafe fn cols<'a>(c: &ColumnsC, n: usize) -> [&'a [f64]; 3] {
    // SAFETY: the caller's contract.
    unsafe { [slice(c.x, n), slice(c.y, n), slice(c.z, n)] }
}

pub(crate) unsafe fn cols_mut<'a>(c: &ColumnsMutC, n: usize) -> [&'a mut [f64]; 3] {
    // SAFETY: the caller's contract (three distinct arrays).
    unsafe { [slice_mut(c.x, n), slice_mut(c.y, n), slice_mut(c.z, n)] }
}

impl GrainColumns<'_> {
    /// Slices over the host's columns.
    ///
    /// # Safety
    /// Every pointer must point to `count` valid values that outlive the view.
    pub unsafe fn from_raw(g: &GrainColumnsC) -> Self {
        let n = g.count;
        // SAFETY: the caller's contract.
        unsafe {
            GrainColumns {
                position: cols(&g.position, n),
                velocity: cols(&g.velocity, n),
                angular_velocity: cols(&g.angular_velocity, n),
                radius: slice(g.radius, n),
                mass: slice(g.mass, n),
            }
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

    /// Centre of grain `k`, m.
    #[inline]
    pub fn position_of(&self, k: usize) -> DVec3 {
        DVec3::new(self.position[0][k], self.position[1][k], self.position[2][k])
    }

    /// Velocity of grain `k`, m/s.
    #[inline]
    pub fn velocity_of(&self, k: usize) -> DVec3 {
        DVec3::new(self.velocity[0][k], self.velocity[1][k], self.velocity[2][k])
    }

    /// Angular velocity of grain `k`, rad/s.
    #[inline]
    pub fn angular_velocity_of(&self, k: usize) -> DVec3 {
        DVec3::new(self.angular_velocity[0][k], self.angular_velocity[1][k], self.angular_velocity[2][k])
    }
}

/// Read-only inputs of a contact-law call.
#[derive(Debug, Clone, Copy)]
pub struct Context<'a> {
    /// The grains, per component.
    pub grains: GrainColumns<'a>,
    /// The box.
    pub domain: Domain,
    /// Time step, s.
    pub dt: f64,
}

/// Inputs of one grain pair, for [`ContactLaw::pair`] (the fields of esker-core's
/// `PairInput`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PairInput {
    /// Separation x_j − x_i (minimum image), m.
    pub d: DVec3,
    /// Radius of grain i, m.
    pub ri: f64,
    /// Radius of grain j, m.
    pub rj: f64,
    /// Velocity of grain i, m/s.
    pub vi: DVec3,
    /// Velocity of grain j, m/s.
    pub vj: DVec3,
    /// Angular velocity of grain i, rad/s.
    pub wi: DVec3,
    /// Angular velocity of grain j, rad/s.
    pub wj: DVec3,
    /// Mass of grain i, kg.
    pub mi: f64,
    /// Mass of grain j, kg.
    pub mj: f64,
}

/// Result of one pair (the fields of esker-core's `PairForce`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PairForce {
    /// Force on grain `i` (grain `j` gets the opposite), N.
    pub force: DVec3,
    /// Torque on grain `i`, N m.
    pub torque_i: DVec3,
    /// Torque on grain `j`, N m.
    pub torque_j: DVec3,
    /// Magnitude of the normal force, N (0 when not touching).
    pub normal_force: f64,
    /// Overlap δ_n = r_i + r_j − |x_j − x_i|, m (≤ 0 when not touching).
    pub overlap: f64,
}

/// One block of candidate pairs `(i[k], j[k])` with their springs and result slots, all
/// per component (esker-core's `PairBlock`). The generated functions build it from the
/// host's arrays: every slice has the block's length, the diagnostics too on sampled
/// steps (empty otherwise).
pub struct PairBlock<'a> {
    /// First grain of each pair (lower index).
    pub i: &'a [u32],
    /// Second grain of each pair.
    pub j: &'a [u32],
    /// Tangential spring δ_t as seen from `i`, m (x, y, z); updated in place.
    pub history: [&'a mut [f64]; 3],
    /// Output: force on `i`, N.
    pub force: [&'a mut [f64]; 3],
    /// Output: torque on `i`, N m.
    pub torque_i: [&'a mut [f64]; 3],
    /// Output: torque on `j`, N m.
    pub torque_j: [&'a mut [f64]; 3],
    /// Output on sampled steps (empty otherwise): normal-force magnitude, N.
    pub normal_force: &'a mut [f64],
    /// Output on sampled steps (empty otherwise): overlap δ_n, m.
    pub overlap: &'a mut [f64],
}

impl PairBlock<'_> {
    /// Number of pairs.
    #[inline]
    pub fn len(&self) -> usize {
        self.i.len()
    }
    /// Whether the block is empty.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.i.is_empty()
    }
    /// Whether this step is sampled (the diagnostic outputs are to be written).
    #[inline]
    pub fn diagnostics(&self) -> bool {
        !self.normal_force.is_empty()
    }
}

/// A grain-grain and grain-wall contact law inside a version-2 plugin. Called from
/// several host threads at once on disjoint blocks: use no interior mutability without
/// synchronisation, and no thread pools of your own.
pub trait ContactLaw: Send + Sync + 'static {
    /// Largest contact stiffness among the grains, N/m (sets Δt = ε / sqrt(max k / min m)).
    fn max_stiffness(&self, grains: &GrainColumns<'_>) -> f64;
    /// Force and torques of one pair at time step `dt` (s); `history` is the pair's
    /// tangential spring (m), updated in place. Write it branch-free (compute both sides
    /// and select) and mark it `#[inline(always)]`, and the default block loop vectorises.
    fn pair(&self, dt: f64, input: &PairInput, history: &mut DVec3) -> PairForce;
    /// Forces of a block of pairs; returns the block's largest overlap as a fraction of
    /// the smaller radius, max(0, δ_n · (1 / min(r_i, r_j))). The default runs
    /// [`ContactLaw::pair`] over the block ([`pair_block_each`]); override it with a
    /// vector loop of your own.
    fn pair_block(&self, ctx: &Context<'_>, block: &mut PairBlock<'_>) -> f64 {
        pair_block_each(self, ctx, block)
    }
    /// Normal forces of grain-wall contacts (walls are frictionless): write `force`.
    fn wall_forces(&self, ctx: &Context<'_>, contacts: &mut [WallContactC]);
}

/// A named factory of version-2 contact laws: parameters, their checks, and the build.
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

/// A pair's overlap as a fraction of its smaller radius, max(0, δ_n · (1 / min(r_i,
/// r_j))), as the bits of a non-negative double (integer maxima vectorise; esker-core's
/// `overlap_fraction_bits`).
#[inline(always)]
pub fn overlap_fraction_bits(overlap: f64, ri: f64, rj: f64) -> u64 {
    let rel = overlap * (1.0 / ri.min(rj));
    let rel = if rel > 0.0 { rel } else { 0.0 };
    rel.to_bits()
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn domain_round_trips_and_wraps() {
        let d = Domain { lo: DVec3::ZERO, hi: DVec3::new(1.0, 2.0, 3.0), periodic: [true, false, true] };
        assert_eq!(Domain::from_c(&d.to_c()), d);
        let m = d.min_image(DVec3::new(0.9, 1.5, -2.0));
        assert!((m.x + 0.1).abs() < 1e-12 && m.y == 1.5 && (m.z - 1.0).abs() < 1e-12);
    }

    #[test]
    fn min_image_select_matches_rounding_for_wrapped_positions() {
        let d = Domain { lo: DVec3::ZERO, hi: DVec3::new(1.0, 2.0, 3.0), periodic: [true, false, true] };
        let m = MinImage::new(&d);
        // Away from the tie at exactly half the box, where the two conventions differ.
        for x in [-0.9, -0.6, -0.2, 0.0, 0.3, 0.7, 0.99] {
            assert_eq!(m.apply(0, x), d.min_image(DVec3::new(x, 0.0, 0.0)).x, "{x}");
        }
        assert_eq!(m.apply(1, 1.9), 1.9);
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
