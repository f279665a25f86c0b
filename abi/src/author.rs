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

use std::sync::atomic::{AtomicU8, Ordering};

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

/// The default [`ContactLaw::pair_block`]: [`ContactLaw::pair`] on each pair in turn, in
/// a loop over the per-component arrays, compiled for the baseline CPU, AVX2 and
/// AVX-512; the first block of 64 pairs or more times the paths the CPU has on copies of
/// itself and the fastest is kept for the library (`ESKER_VECTOR_PATH=scalar|avx2|avx512`
/// forces one, as for esker's own kernel; every path gives the same bits). Returns the
/// block's largest overlap fraction.
///
/// # Panics
/// When the block's slices differ in length or an index lies outside the grain arrays
/// (the generated functions catch the panic and report it).
pub fn pair_block_each<L: ContactLaw + ?Sized>(law: &L, ctx: &Context<'_>, b: &mut PairBlock<'_>) -> f64 {
    let n = b.i.len();
    let g = &ctx.grains;
    let ng = g.radius.len();
    let lens_ok = b.j.len() == n
        && b.history.iter().chain(&b.force).chain(&b.torque_i).chain(&b.torque_j).all(|s| s.len() == n)
        && (b.normal_force.is_empty() || (b.normal_force.len() == n && b.overlap.len() == n))
        && g.position.iter().chain(&g.velocity).chain(&g.angular_velocity).all(|s| s.len() == ng)
        && g.mass.len() == ng;
    assert!(lens_ok, "pair block: slices of different lengths ({n} pairs, {ng} grains)");
    if n == 0 {
        return 0.0;
    }
    let top = b.i.iter().zip(b.j.iter()).fold(0u32, |m, (&i, &j)| m.max(i).max(j));
    assert!((top as usize) < ng, "pair block: grain index {top} beyond {ng} grains");
    if n >= CALIBRATION_PAIRS
        && PATH.load(Ordering::Relaxed) == UNSET
        && PATH.compare_exchange(UNSET, CALIBRATING, Ordering::Relaxed, Ordering::Relaxed).is_ok()
    {
        let chosen = calibrate(law, ctx, b);
        PATH.store(chosen as u8, Ordering::Relaxed);
    }
    // SAFETY: lengths and indices checked above.
    unsafe { run_on(current_path(), law, ctx, b) }
}

/// Which compiled version of the default block loop runs (the discriminant is the code
/// kept in `PATH`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum LoopPath {
    Scalar = 1,
    Avx2 = 2,
    Avx512 = 3,
}

impl LoopPath {
    const ALL: [LoopPath; 3] = [LoopPath::Scalar, LoopPath::Avx2, LoopPath::Avx512];

    fn supported(self) -> bool {
        match self {
            LoopPath::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            LoopPath::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "x86_64")]
            LoopPath::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }
}

const UNSET: u8 = 0;
const CALIBRATING: u8 = 4;

/// The path chosen for this library (`UNSET` until the first block of
/// [`CALIBRATION_PAIRS`] pairs; `CALIBRATING` while one thread times the paths).
static PATH: AtomicU8 = AtomicU8::new(UNSET);

/// Blocks smaller than this do not calibrate the default loop.
const CALIBRATION_PAIRS: usize = 64;

/// The path in use: the chosen one, or while none is, AVX2 where the CPU has it.
fn current_path() -> LoopPath {
    match PATH.load(Ordering::Relaxed) {
        1 => LoopPath::Scalar,
        2 => LoopPath::Avx2,
        3 => LoopPath::Avx512,
        _ if LoopPath::Avx2.supported() => LoopPath::Avx2,
        _ => LoopPath::Scalar,
    }
}

/// The path of the default loop, as esker's own kernel picks its own: the one
/// `ESKER_VECTOR_PATH` (`scalar`, `avx2`, `avx512`) names when the CPU has it, else the
/// fastest on copies of the first large block (three rounds of about 20,000 pairs per
/// path; the widest is not always the fastest, and a law with branches may run faster
/// on the baseline path). Every path gives the same bits.
fn calibrate<L: ContactLaw + ?Sized>(law: &L, ctx: &Context<'_>, b: &PairBlock<'_>) -> LoopPath {
    let forced = std::env::var("ESKER_VECTOR_PATH").ok().and_then(|v| {
        let v = v.trim().to_ascii_lowercase();
        LoopPath::ALL.into_iter().find(|p| p.supported() && format!("{p:?}").to_ascii_lowercase() == v)
    });
    if let Some(p) = forced {
        return p;
    }
    let n = b.len();
    let mut history: [Vec<f64>; 3] = [b.history[0].to_vec(), b.history[1].to_vec(), b.history[2].to_vec()];
    let mut res: [Vec<f64>; 9] = std::array::from_fn(|_| vec![0.0; n]);
    let repeat = (20_000 / n).max(1);
    let mut best = [f64::INFINITY; 3];
    for _round in 0..3 {
        for (k, path) in LoopPath::ALL.into_iter().enumerate() {
            if !path.supported() {
                continue;
            }
            let t0 = std::time::Instant::now();
            for _ in 0..repeat {
                for (h, src) in history.iter_mut().zip(b.history.iter()) {
                    h.copy_from_slice(src);
                }
                let [h0, h1, h2] = &mut history;
                let [f0, f1, f2, a0, a1, a2, c0, c1, c2] = &mut res;
                let mut copy = PairBlock {
                    i: b.i,
                    j: b.j,
                    history: [h0, h1, h2],
                    force: [f0, f1, f2],
                    torque_i: [a0, a1, a2],
                    torque_j: [c0, c1, c2],
                    normal_force: &mut [],
                    overlap: &mut [],
                };
                // SAFETY: the copy has the checked block's lengths and indices.
                std::hint::black_box(unsafe { run_on(path, law, ctx, &mut copy) });
            }
            best[k] = best[k].min(t0.elapsed().as_secs_f64());
        }
    }
    let k = (0..3).min_by(|&x, &y| best[x].total_cmp(&best[y])).unwrap_or(0);
    LoopPath::ALL[k]
}

/// The loop on `path` (the baseline where the CPU lacks it).
///
/// # Safety
/// `b`'s slices all have `b.i.len()` entries (the diagnostics too, or none), every index
/// is below the grain count, and the grain slices share one length.
unsafe fn run_on<L: ContactLaw + ?Sized>(path: LoopPath, law: &L, ctx: &Context<'_>, b: &mut PairBlock<'_>) -> f64 {
    let diag = !b.normal_force.is_empty();
    let path = if path.supported() { path } else { LoopPath::Scalar };
    // SAFETY (all): the caller's contract; each target-feature version runs only where
    // the CPU has the feature.
    unsafe {
        match (path, diag) {
            #[cfg(target_arch = "x86_64")]
            (LoopPath::Avx512, true) => loop_avx512::<L, true>(law, ctx, b),
            #[cfg(target_arch = "x86_64")]
            (LoopPath::Avx512, false) => loop_avx512::<L, false>(law, ctx, b),
            #[cfg(target_arch = "x86_64")]
            (LoopPath::Avx2, true) => loop_avx2::<L, true>(law, ctx, b),
            #[cfg(target_arch = "x86_64")]
            (LoopPath::Avx2, false) => loop_avx2::<L, false>(law, ctx, b),
            (_, true) => block_loop::<L, true>(law, ctx, b),
            (_, false) => block_loop::<L, false>(law, ctx, b),
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,avx")]
unsafe fn loop_avx512<L: ContactLaw + ?Sized, const DIAG: bool>(law: &L, ctx: &Context<'_>, b: &mut PairBlock<'_>) -> f64 {
    // SAFETY: the caller's contract.
    unsafe { block_loop::<L, DIAG>(law, ctx, b) }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx")]
unsafe fn loop_avx2<L: ContactLaw + ?Sized, const DIAG: bool>(law: &L, ctx: &Context<'_>, b: &mut PairBlock<'_>) -> f64 {
    // SAFETY: the caller's contract.
    unsafe { block_loop::<L, DIAG>(law, ctx, b) }
}

/// Safety: `b`'s slices all have `b.i.len()` entries (diagnostics too when `DIAG`), every
/// index is below the grain count, and the grain slices share one length.
#[inline(always)]
unsafe fn block_loop<L: ContactLaw + ?Sized, const DIAG: bool>(law: &L, ctx: &Context<'_>, b: &mut PairBlock<'_>) -> f64 {
    let g = &ctx.grains;
    let [shx, shy, shz] = &mut b.history;
    let [fx, fy, fz] = &mut b.force;
    let [tix, tiy, tiz] = &mut b.torque_i;
    let [tjx, tjy, tjz] = &mut b.torque_j;
    let bx = MinImage::new(&ctx.domain);
    // SAFETY: the caller's contract. Each array is its own parameter, so the compiler
    // knows they do not alias (without that it would not vectorise the loop).
    unsafe {
        pair_loop::<L, DIAG>(
            law,
            ctx.dt,
            &bx,
            b.i,
            b.j,
            g.position,
            g.velocity,
            g.angular_velocity,
            g.radius,
            g.mass,
            [&mut **shx, &mut **shy, &mut **shz],
            [&mut **fx, &mut **fy, &mut **fz],
            [&mut **tix, &mut **tiy, &mut **tiz],
            [&mut **tjx, &mut **tjy, &mut **tjz],
            &mut *b.normal_force,
            &mut *b.overlap,
        )
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn pair_loop<L: ContactLaw + ?Sized, const DIAG: bool>(
    law: &L,
    dt: f64,
    bx: &MinImage,
    ii: &[u32],
    jj: &[u32],
    [px, py, pz]: [&[f64]; 3],
    [vx, vy, vz]: [&[f64]; 3],
    [wx, wy, wz]: [&[f64]; 3],
    r: &[f64],
    m: &[f64],
    [shx, shy, shz]: [&mut [f64]; 3],
    [fx, fy, fz]: [&mut [f64]; 3],
    [tix, tiy, tiz]: [&mut [f64]; 3],
    [tjx, tjy, tjz]: [&mut [f64]; 3],
    nf: &mut [f64],
    ov: &mut [f64],
) -> f64 {
    let n = ii.len();
    let mut top: u64 = 0;
    for k in 0..n {
        // SAFETY: the function's contract.
        unsafe {
            let a = *ii.get_unchecked(k) as usize;
            let c = *jj.get_unchecked(k) as usize;
            let d = DVec3::new(
                bx.apply(0, *px.get_unchecked(c) - *px.get_unchecked(a)),
                bx.apply(1, *py.get_unchecked(c) - *py.get_unchecked(a)),
                bx.apply(2, *pz.get_unchecked(c) - *pz.get_unchecked(a)),
            );
            let (ri, rj) = (*r.get_unchecked(a), *r.get_unchecked(c));
            let input = PairInput {
                d,
                ri,
                rj,
                mi: *m.get_unchecked(a),
                mj: *m.get_unchecked(c),
                vi: DVec3::new(*vx.get_unchecked(a), *vy.get_unchecked(a), *vz.get_unchecked(a)),
                vj: DVec3::new(*vx.get_unchecked(c), *vy.get_unchecked(c), *vz.get_unchecked(c)),
                wi: DVec3::new(*wx.get_unchecked(a), *wy.get_unchecked(a), *wz.get_unchecked(a)),
                wj: DVec3::new(*wx.get_unchecked(c), *wy.get_unchecked(c), *wz.get_unchecked(c)),
            };
            let mut h = DVec3::new(*shx.get_unchecked(k), *shy.get_unchecked(k), *shz.get_unchecked(k));
            let out = law.pair(dt, &input, &mut h);
            *shx.get_unchecked_mut(k) = h.x;
            *shy.get_unchecked_mut(k) = h.y;
            *shz.get_unchecked_mut(k) = h.z;
            *fx.get_unchecked_mut(k) = out.force.x;
            *fy.get_unchecked_mut(k) = out.force.y;
            *fz.get_unchecked_mut(k) = out.force.z;
            *tix.get_unchecked_mut(k) = out.torque_i.x;
            *tiy.get_unchecked_mut(k) = out.torque_i.y;
            *tiz.get_unchecked_mut(k) = out.torque_i.z;
            *tjx.get_unchecked_mut(k) = out.torque_j.x;
            *tjy.get_unchecked_mut(k) = out.torque_j.y;
            *tjz.get_unchecked_mut(k) = out.torque_j.z;
            if DIAG {
                *nf.get_unchecked_mut(k) = out.normal_force;
                *ov.get_unchecked_mut(k) = out.overlap;
            }
            top = top.max(overlap_fraction_bits(out.overlap, ri, rj));
        }
    }
    f64::from_bits(top)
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

    struct Linear;
    impl ContactLaw for Linear {
        fn max_stiffness(&self, _g: &GrainColumns<'_>) -> f64 {
            1e3
        }
        fn pair(&self, _dt: f64, p: &PairInput, h: &mut DVec3) -> PairForce {
            let dist = p.d.length();
            let overlap = p.ri + p.rj - dist;
            *h += DVec3::X;
            let f = if overlap > 0.0 { 1e3 * overlap } else { 0.0 };
            PairForce { force: -p.d / dist * f, normal_force: f, overlap, ..Default::default() }
        }
        fn wall_forces(&self, _ctx: &Context<'_>, _c: &mut [WallContactC]) {}
    }

    #[test]
    fn default_block_loop_calls_pair_on_each_pair() {
        let px = [0.0, 0.019, 0.5];
        let z = [0.0; 3];
        let r = [0.01; 3];
        let grains =
            GrainColumns { position: [&px, &z, &z], velocity: [&z; 3], angular_velocity: [&z; 3], radius: &r, mass: &r };
        let ctx = Context { grains, domain: Domain { lo: DVec3::ZERO, hi: DVec3::ONE, periodic: [true; 3] }, dt: 1e-6 };
        let (i, j) = ([0u32, 0, 1], [1u32, 2, 2]);
        let mut v: Vec<Vec<f64>> = vec![vec![0.0; 3]; 14];
        let [h0, h1, h2, f0, f1, f2, a0, a1, a2, b0, b1, b2, nf, ov] = &mut v[..] else { unreachable!() };
        let mut b = PairBlock {
            i: &i,
            j: &j,
            history: [h0, h1, h2],
            force: [f0, f1, f2],
            torque_i: [a0, a1, a2],
            torque_j: [b0, b1, b2],
            normal_force: nf,
            overlap: ov,
        };
        let top = Linear.pair_block(&ctx, &mut b);
        assert_eq!(top, b.overlap[0] * (1.0 / 0.01));
        assert!(b.force[0][0] < 0.0 && b.force[0][1] == 0.0 && b.history[0] == [1.0; 3]);
        assert!((b.overlap[0] - 0.001).abs() < 1e-15 && b.overlap[1] < 0.0);
    }

    #[test]
    fn every_loop_path_gives_the_same_bits() {
        let n = 200;
        let mut rng = 1u64;
        let mut next = || {
            rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (rng >> 11) as f64 / (1u64 << 53) as f64
        };
        let cols: Vec<Vec<f64>> = (0..11).map(|_| (0..n).map(|_| next()).collect()).collect();
        let pos: Vec<Vec<f64>> = cols[..3].iter().map(|c| c.iter().map(|x| 0.1 * x).collect()).collect();
        let r: Vec<f64> = cols[9].iter().map(|x| 0.01 + 0.01 * x).collect();
        let grains = GrainColumns {
            position: [&pos[0], &pos[1], &pos[2]],
            velocity: [&cols[3], &cols[4], &cols[5]],
            angular_velocity: [&cols[6], &cols[7], &cols[8]],
            radius: &r,
            mass: &cols[10],
        };
        let ctx = Context { grains, domain: Domain { lo: DVec3::ZERO, hi: DVec3::splat(0.1), periodic: [true, false, true] }, dt: 1e-6 };
        let (i, j): (Vec<u32>, Vec<u32>) = (0..n as u32).flat_map(|a| (a + 1..(a + 4).min(n as u32)).map(move |c| (a, c))).unzip();
        let m = i.len();
        let mut results = Vec::new();
        for path in LoopPath::ALL.into_iter().filter(|p| p.supported()) {
            let mut v: Vec<Vec<f64>> = vec![vec![0.5e-4; m]; 14];
            let [h0, h1, h2, f0, f1, f2, a0, a1, a2, b0, b1, b2, nf, ov] = &mut v[..] else { unreachable!() };
            let mut b = PairBlock {
                i: &i,
                j: &j,
                history: [h0, h1, h2],
                force: [f0, f1, f2],
                torque_i: [a0, a1, a2],
                torque_j: [b0, b1, b2],
                normal_force: nf,
                overlap: ov,
            };
            // SAFETY: the block's slices have one length and the indices are below n.
            let top = unsafe { run_on(path, &Linear, &ctx, &mut b) };
            let bits: Vec<u64> = v.iter().flatten().map(|x| x.to_bits()).chain([top.to_bits()]).collect();
            results.push((path, bits));
        }
        for (path, bits) in &results[1..] {
            assert!(*bits == results[0].1, "{path:?} differs from {:?}", results[0].0);
        }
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
