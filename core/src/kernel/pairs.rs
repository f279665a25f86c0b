//! The block loop of [`PairLaw`] contact laws: gather the per-component grain arrays,
//! evaluate the law pair by pair, scatter the small per-pair result.
//!
//! The loop is written once (`block_body`) and compiled three times: for AVX-512, for
//! AVX2 and for the baseline x86-64 (or any other CPU). The first time [`run_block`]
//! gets a block of at least [`CALIBRATION_PAIRS`] pairs it times every path the CPU
//! supports on copies of that block and keeps the fastest ([`calibration`] tells what
//! it measured): the widest path is not always the fastest (on a Skylake-SP Xeon the
//! 512-bit loop ran at 0.57× the 256-bit one, so picking AVX-512 because it is there
//! cost a fifth of the step). `ESKER_VECTOR_PATH=scalar|avx2|avx512` in the environment
//! or [`set_vector_path`] forces one (tests compare the paths bit for bit). Since every
//! path gives the same bits, the choice changes the speed and never the results. With a
//! branch-free law LLVM vectorises the loop with gathers; the paths give the same bits,
//! because the physics uses no fused multiply-add (Rust never contracts `a * b + c` on
//! its own) and every lane does the same IEEE operations as the scalar loop.

use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::OnceLock;

use glam::DVec3;

use crate::plugin::{PairBlock, PairContext, PairInput, PairLaw, PairResults};


/// Which compiled version of the pair loop runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VectorPath {
    /// Baseline instructions of the target (SSE2 on x86-64).
    Scalar,
    /// 256-bit AVX2 (with gathers).
    Avx2,
    /// 512-bit AVX-512F.
    Avx512,
}

impl VectorPath {
    /// The widest path this CPU supports.
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                return VectorPath::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                return VectorPath::Avx2;
            }
        }
        VectorPath::Scalar
    }

    /// Whether this CPU can run the path.
    pub fn supported(self) -> bool {
        match self {
            VectorPath::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            VectorPath::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "x86_64")]
            VectorPath::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// Short name for reports (`scalar`, `avx2`, `avx512`).
    pub fn name(self) -> &'static str {
        match self {
            VectorPath::Scalar => "scalar",
            VectorPath::Avx2 => "avx2",
            VectorPath::Avx512 => "avx512",
        }
    }
}

/// 0: not chosen yet; 1 to 3: 1 + the path's index; [`CALIBRATING`]: one thread is
/// timing the paths (the others use the widest meanwhile).
static PATH: AtomicU8 = AtomicU8::new(0);
const CALIBRATING: u8 = 4;

/// What the calibration measured, once it has run.
static CALIBRATION: OnceLock<Calibration> = OnceLock::new();

/// Blocks smaller than this do not calibrate (their timings would be mostly overhead);
/// until a large enough block comes, the widest path runs.
pub const CALIBRATION_PAIRS: usize = 64;

/// The timings behind the automatic choice of path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    /// Best time per pair of each path over the rounds, ns (scalar, AVX2, AVX-512; None
    /// where the CPU lacks the path).
    pub ns_per_pair: [Option<f64>; 3],
    /// Pairs in the block that was timed.
    pub pairs: usize,
    /// The path chosen: the fastest, or the one `ESKER_VECTOR_PATH` names.
    pub chosen: VectorPath,
    /// Whether `ESKER_VECTOR_PATH` made the choice.
    pub forced: bool,
}

impl VectorPath {
    /// The three paths, in [`Calibration::ns_per_pair`]'s order.
    pub const ALL: [VectorPath; 3] = [VectorPath::Scalar, VectorPath::Avx2, VectorPath::Avx512];

    /// The path a name (`scalar`, `avx2`, `avx512`) stands for.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name.trim().to_ascii_lowercase())
    }

    fn code(self) -> u8 {
        match self {
            VectorPath::Scalar => 1,
            VectorPath::Avx2 => 2,
            VectorPath::Avx512 => 3,
        }
    }
}

/// The path [`run_block`] uses now: the one set or calibrated, or the widest supported
/// one while neither has happened.
pub fn vector_path() -> VectorPath {
    match PATH.load(Ordering::Relaxed) {
        1 => VectorPath::Scalar,
        2 => VectorPath::Avx2,
        3 => VectorPath::Avx512,
        _ => VectorPath::detect(),
    }
}

/// What the automatic choice measured (None until a block of [`CALIBRATION_PAIRS`] has
/// run without a path set beforehand).
pub fn calibration() -> Option<Calibration> {
    CALIBRATION.get().copied()
}

/// Forces a path for the whole process (falls back to the widest supported one when the
/// CPU lacks it), so that no calibration runs. Returns the path now in use.
pub fn set_vector_path(path: VectorPath) -> VectorPath {
    let p = if path.supported() { path } else { VectorPath::detect() };
    PATH.store(p.code(), Ordering::Relaxed);
    p
}

/// Times every supported path on copies of `b` (so its springs and results are left
/// as they are): five rounds of each path in turn, each round about 50,000 pairs (a
/// few ms), and the best round per path counts. Returns the timings with the fastest path.
fn calibrate<L: PairLaw>(law: &L, ctx: &PairContext<'_>, b: &PairBlock<'_>) -> Calibration {
    let n = b.i.len();
    let forced = std::env::var("ESKER_VECTOR_PATH").ok().and_then(|v| VectorPath::from_name(&v)).filter(|p| p.supported());
    let mut ns = [None; 3];
    if forced.is_none() {
        let mut history = b.history.each_ref().map(|s| s.to_vec());
        let mut res: [Vec<f64>; 9] = std::array::from_fn(|_| vec![0.0; n]);
        let repeat = (50_000 / n).max(1);
        for _round in 0..5 {
            for (k, path) in VectorPath::ALL.into_iter().enumerate() {
                if !path.supported() {
                    continue;
                }
                let t0 = std::time::Instant::now();
                for _ in 0..repeat {
                    for (h, src) in history.iter_mut().zip(b.history.iter()) {
                        h.copy_from_slice(src);
                    }
                    let [h0, h1, h2] = &mut history;
                    let [fx, fy, fz, tix, tiy, tiz, tjx, tjy, tjz] = &mut res;
                    let mut copy = PairBlock {
                        i: b.i,
                        j: b.j,
                        history: [h0, h1, h2],
                        result: PairResults { force: [fx, fy, fz], torque_i: [tix, tiy, tiz], torque_j: [tjx, tjy, tjz] },
                        normal_force: &mut [],
                        overlap: &mut [],
                    };
                    std::hint::black_box(run_block_on(path, law, ctx, &mut copy));
                }
                let t = t0.elapsed().as_secs_f64() * 1e9 / (repeat * n) as f64;
                ns[k] = Some(ns[k].map_or(t, |best: f64| best.min(t)));
            }
        }
    }
    let fastest = VectorPath::ALL
        .into_iter()
        .zip(ns)
        .filter_map(|(p, t)| t.map(|t| (p, t)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(p, _)| p)
        .unwrap_or_else(VectorPath::detect);
    Calibration { ns_per_pair: ns, pairs: n, chosen: forced.unwrap_or(fastest), forced: forced.is_some() }
}

/// Runs `law` over a block of pairs on the current [`vector_path`]; returns the block's
/// largest overlap as a fraction of the smaller radius (≥ 0).
///
/// # Panics
/// When the block's slices differ in length or an index lies outside the grain arrays
/// (a bug of the caller, never of user input).
pub fn run_block<L: PairLaw>(law: &L, ctx: &PairContext<'_>, block: &mut PairBlock<'_>) -> f64 {
    if block.i.len() >= CALIBRATION_PAIRS
        && PATH.load(Ordering::Relaxed) == 0
        && PATH.compare_exchange(0, CALIBRATING, Ordering::Relaxed, Ordering::Relaxed).is_ok()
    {
        let c = calibrate(law, ctx, block);
        let _ = CALIBRATION.set(c);
        // A path set meanwhile by another thread wins.
        let _ = PATH.compare_exchange(CALIBRATING, c.chosen.code(), Ordering::Relaxed, Ordering::Relaxed);
    }
    run_block_on(vector_path(), law, ctx, block)
}

/// [`run_block`] on a given path (tests compare the paths).
pub fn run_block_on<L: PairLaw>(path: VectorPath, law: &L, ctx: &PairContext<'_>, b: &mut PairBlock<'_>) -> f64 {
    let n = b.i.len();
    let g = &ctx.grains;
    let ng = g.radius.len();
    assert!(b.j.len() == n, "pair block: {} first and {} second grains", n, b.j.len());
    for s in b.history.iter() {
        assert!(s.len() == n, "pair block: a spring slice of {} for {n} pairs", s.len());
    }
    assert!(b.result.all_len(n), "pair block: {} results for {n} pairs", b.result.len());
    let diag = !b.normal_force.is_empty();
    assert!(!diag || (b.normal_force.len() == n && b.overlap.len() == n), "pair block: diagnostics of another length");
    for s in g.position.iter().chain(&g.velocity).chain(&g.angular_velocity) {
        assert!(s.len() == ng, "grain arrays of different lengths");
    }
    assert!(g.mass.len() == ng, "grain masses of another length");
    if n == 0 {
        return 0.0;
    }
    let path = if path.supported() { path } else { VectorPath::Scalar };
    let top = max_index(path, b.i, b.j);
    assert!((top as usize) < ng, "pair block: grain index {top} beyond {ng} grains");
    // SAFETY: lengths and indices checked above; the target-feature versions run only
    // where the CPU has the feature.
    unsafe {
        match (path, diag) {
            #[cfg(target_arch = "x86_64")]
            (VectorPath::Avx512, false) => block_avx512::<L, false>(law, ctx, b),
            #[cfg(target_arch = "x86_64")]
            (VectorPath::Avx512, true) => block_avx512::<L, true>(law, ctx, b),
            #[cfg(target_arch = "x86_64")]
            (VectorPath::Avx2, false) => block_avx2::<L, false>(law, ctx, b),
            #[cfg(target_arch = "x86_64")]
            (VectorPath::Avx2, true) => block_avx2::<L, true>(law, ctx, b),
            (_, false) => block_body::<L, false>(law, ctx, b),
            (_, true) => block_body::<L, true>(law, ctx, b),
        }
    }
}

/// The largest grain index of a block, on the vector path (the baseline x86-64 has no
/// unsigned 32-bit maximum in vector registers, and this check reads every index of the
/// block once more).
fn max_index(path: VectorPath, i: &[u32], j: &[u32]) -> u32 {
    #[inline(always)]
    fn body(i: &[u32], j: &[u32]) -> u32 {
        // Two folds, not one over zipped pairs: each vectorises on its own.
        let a = i.iter().fold(0u32, |m, &x| m.max(x));
        let b = j.iter().fold(0u32, |m, &x| m.max(x));
        a.max(b)
    }
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,avx")]
    unsafe fn body_avx2(i: &[u32], j: &[u32]) -> u32 {
        body(i, j)
    }
    match path {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `path` is supported (the caller's check), and AVX-512 implies AVX2.
        VectorPath::Avx2 | VectorPath::Avx512 => unsafe { body_avx2(i, j) },
        _ => body(i, j),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,avx")]
unsafe fn block_avx512<L: PairLaw, const DIAG: bool>(law: &L, ctx: &PairContext<'_>, b: &mut PairBlock<'_>) -> f64 {
    // SAFETY: the caller's contract.
    unsafe { block_body::<L, DIAG>(law, ctx, b) }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx")]
unsafe fn block_avx2<L: PairLaw, const DIAG: bool>(law: &L, ctx: &PairContext<'_>, b: &mut PairBlock<'_>) -> f64 {
    // SAFETY: the caller's contract.
    unsafe { block_body::<L, DIAG>(law, ctx, b) }
}

/// Minimum image of one separation component: `half` is half the box length along a
/// periodic axis and +∞ along the others (so neither select fires). Exact for
/// |d| ≤ 1.5 L, which holds for every pair of wrapped positions, and the same bits as
/// [`crate::geometry::Domain::min_image`] there.
#[inline(always)]
fn min_image_select(d: f64, half: f64, l: f64) -> f64 {
    let a = if d > half { d - l } else { d };
    if d < -half {
        d + l
    } else {
        a
    }
}

/// The loop. Safety: `b`'s slices all have `b.i.len()` entries (diagnostics too when
/// `DIAG`), every index is below the grain count, and the grain slices share one length.
#[inline(always)]
unsafe fn block_body<L: PairLaw, const DIAG: bool>(law: &L, ctx: &PairContext<'_>, b: &mut PairBlock<'_>) -> f64 {
    let g = &ctx.grains;
    let [shx, shy, shz] = &mut b.history;
    let [fx, fy, fz] = &mut b.result.force;
    let [tix, tiy, tiz] = &mut b.result.torque_i;
    let [tjx, tjy, tjz] = &mut b.result.torque_j;
    let rows = PairRows {
        dt: ctx.dt,
        min_image: MinImageBox::new(ctx.domain),
        i: b.i,
        j: b.j,
        position: g.position,
        velocity: g.velocity,
        angular_velocity: g.angular_velocity,
        radius: g.radius,
        mass: g.mass,
        history: [shx, shy, shz],
        force: [fx, fy, fz],
        torque_i: [tix, tiy, tiz],
        torque_j: [tjx, tjy, tjz],
        normal_force: b.normal_force,
        overlap: b.overlap,
    };
    // SAFETY: the caller's contract is the one of `PairRows`.
    unsafe { law.pair_rows::<DIAG>(rows) }
}

/// The minimum-image box of a pair loop: half the box length along periodic axes (+∞
/// along the others, so that [`MinImageBox::apply`] leaves them alone) and the lengths.
#[derive(Debug, Clone, Copy)]
pub struct MinImageBox {
    /// Half the box length along periodic axes, +∞ along the others, m.
    pub half: [f64; 3],
    /// Box lengths, m.
    pub len: [f64; 3],
}

impl MinImageBox {
    /// The box of `domain`.
    pub fn new(domain: &crate::geometry::Domain) -> Self {
        let size = domain.size();
        let half = |a: usize| if domain.periodic[a] { 0.5 * size[a] } else { f64::INFINITY };
        Self { half: [half(0), half(1), half(2)], len: [size.x, size.y, size.z] }
    }
    /// Minimum image of separation component `d` along `axis` (branch-free; the same
    /// bits as [`crate::geometry::Domain::min_image`] for wrapped positions).
    #[inline(always)]
    pub fn apply(&self, axis: usize, d: f64) -> f64 {
        min_image_select(d, self.half[axis], self.len[axis])
    }
}

/// One block of pairs as a vector loop sees it, every array per component: what
/// [`PairLaw::pair_rows`] gets. The contract, checked by [`run_block_on`] before any
/// law runs: `i`, `j`, the three `history` slices and the nine result slices have one
/// length `n`; `normal_force` and `overlap` have `n` entries on sampled steps (`DIAG`)
/// and are empty otherwise; the grain slices share one length and every index in `i`
/// and `j` is below it. So a law's loop may read without bounds checks.
pub struct PairRows<'a> {
    /// Time step, s.
    pub dt: f64,
    /// The box for minimum-image separations.
    pub min_image: MinImageBox,
    /// First grain of each pair.
    pub i: &'a [u32],
    /// Second grain of each pair.
    pub j: &'a [u32],
    /// Grain centres x, y, z, m.
    pub position: [&'a [f64]; 3],
    /// Grain velocities, m/s.
    pub velocity: [&'a [f64]; 3],
    /// Grain angular velocities, rad/s.
    pub angular_velocity: [&'a [f64]; 3],
    /// Grain radii, m.
    pub radius: &'a [f64],
    /// Grain masses, kg.
    pub mass: &'a [f64],
    /// Tangential springs as seen from `i`, m; updated in place.
    pub history: [&'a mut [f64]; 3],
    /// Output: force on `i`, N.
    pub force: [&'a mut [f64]; 3],
    /// Output: torque on `i`, N m.
    pub torque_i: [&'a mut [f64]; 3],
    /// Output: torque on `j`, N m.
    pub torque_j: [&'a mut [f64]; 3],
    /// Output on sampled steps: normal-force magnitude, N (0 when not touching).
    pub normal_force: &'a mut [f64],
    /// Output on sampled steps: overlap δ_n, m (≤ 0 when not touching).
    pub overlap: &'a mut [f64],
}

/// A pair's overlap as a fraction of its smaller radius, max(0, δ_n · (1 / min(r_i,
/// r_j))), as the bits of a non-negative double: the value every loop returns the
/// maximum of (integer maxima vectorise where floating-point ones would need
/// fast-math). `f64::from_bits` of the maximum is the fraction.
#[inline(always)]
pub fn overlap_fraction_bits(overlap: f64, ri: f64, rj: f64) -> u64 {
    // max over pairs of δ/min(r_i, r_j) = max over grains of δ/r (the overlap
    // observable), with the same rounding: δ · (1/r).
    let rel = overlap * (1.0 / ri.min(rj));
    let rel = if rel > 0.0 { rel } else { 0.0 };
    rel.to_bits()
}

/// The default [`PairLaw::pair_rows`]: [`PairLaw::pair`] on each pair in turn.
///
/// # Safety
/// The [`PairRows`] contract.
#[inline(always)]
pub unsafe fn pair_rows_each<L: PairLaw, const DIAG: bool>(law: &L, rows: PairRows<'_>) -> f64 {
    let PairRows {
        dt,
        min_image,
        i,
        j,
        position,
        velocity,
        angular_velocity,
        radius,
        mass,
        history: [shx, shy, shz],
        force: [fx, fy, fz],
        torque_i: [tix, tiy, tiz],
        torque_j: [tjx, tjy, tjz],
        normal_force,
        overlap,
    } = rows;
    // SAFETY: the caller's contract. Each array is its own parameter, so the compiler
    // knows they do not alias (without that it would not vectorise the loop).
    unsafe {
        pair_loop::<L, DIAG>(
            law,
            dt,
            &min_image,
            i,
            j,
            position,
            velocity,
            angular_velocity,
            radius,
            mass,
            shx,
            shy,
            shz,
            fx,
            fy,
            fz,
            tix,
            tiy,
            tiz,
            tjx,
            tjy,
            tjz,
            normal_force,
            overlap,
        )
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn pair_loop<L: PairLaw, const DIAG: bool>(
    law: &L,
    dt: f64,
    bx: &MinImageBox,
    ii: &[u32],
    jj: &[u32],
    [px, py, pz]: [&[f64]; 3],
    [vx, vy, vz]: [&[f64]; 3],
    [wx, wy, wz]: [&[f64]; 3],
    r: &[f64],
    m: &[f64],
    shx: &mut [f64],
    shy: &mut [f64],
    shz: &mut [f64],
    fx: &mut [f64],
    fy: &mut [f64],
    fz: &mut [f64],
    tix: &mut [f64],
    tiy: &mut [f64],
    tiz: &mut [f64],
    tjx: &mut [f64],
    tjy: &mut [f64],
    tjz: &mut [f64],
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
