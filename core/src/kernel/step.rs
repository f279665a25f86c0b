//! The two passes of a step over the kernel's arrays, fused or one after the other.
//!
//! **Fused** (the default): the grains are split into one contiguous range per thread,
//! balanced by pair count, and each thread walks its range in blocks of
//! `FUSED_BLOCK` grains: the block's pair rows (the pairs whose `i` lies in the block)
//! through the contact law into a per-thread scratch, then each result is added onto the
//! sums of its pair's `j` (a `GrainSum` per grain, set to the wall contacts' or the
//! modules' forces just before the first row reaches it), then the block's grains, each
//! from its sums plus its own row out of the scratch. A row only reads grains at or
//! above its `i`, which are not integrated yet, and a grain's pairs have their `i` at
//! or below it, so its sums are complete. The first grains of each range that the rows
//! of the ranges before it still read ([`super::HotPairs::reach`]) wait: what reaches
//! them is kept in a list per range and added in pair order in a second, short parallel
//! pass after all rows are done, before they are integrated. With one thread nothing
//! waits, and no pair result is ever written to memory beyond the scratch.
//!
//! The sums of the grains that do not wait live in a small ring per thread (64 KB on
//! the bench box, 1 MB at most, so in L2) rather than in an array of all grains: between the first
//! row that reaches a grain and its update only the grains up to the rows' reach are
//! alive, so the ring holds them all (`ring_len`), and the step no longer streams 64
//! bytes per grain to L3 and back. A range whose rows reach further than `RING_MAX`
//! grains ahead uses the whole array, as before.
//!
//! **Two-pass** (the reference): all pair rows, then all grains.
//!
//! Every pair and every grain is computed from the same inputs in both, so they give
//! the same bits, whatever the number of threads (tested).

use rayon::prelude::*;

use super::scatter::{scatter, Deferred};
use super::sweep::{ForceStart, GrainPass, GrainSum, Sampled, Slots, SweepMaxima, SweepParams};
use super::{result_slots, HotGrains, HotPairs, SharedMut, GRAIN_CHUNK, PAIR_CHUNK};
use crate::geometry::Domain;
use crate::plugin::{ContactLaw, GrainArrays, PairBlock, PairContext, PairResults};

/// How the two passes of a step are scheduled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StepMode {
    /// A block's pair rows, then its grains, one range of blocks per thread.
    #[default]
    Fused,
    /// All pairs, then all grains (the reference).
    TwoPass,
}

/// Raw access to the pair arrays for the rows of parallel tasks.
struct PairPass<'a> {
    ctx: PairContext<'a>,
    i: &'a [u32],
    j: &'a [u32],
    history: [SharedMut<f64>; 3],
    result: [SharedMut<f64>; 9],
    normal_force: SharedMut<f64>,
    overlap: SharedMut<f64>,
    sampled: bool,
}

// SAFETY: tasks compute disjoint pair ranges.
unsafe impl Send for PairPass<'_> {}
unsafe impl Sync for PairPass<'_> {}

impl PairPass<'_> {
    /// Pairs `lo..hi` through the law, their results into the pair arrays; returns the
    /// largest relative overlap.
    /// Safety: no other task computes an overlapping range at the same time.
    unsafe fn rows(&self, law: &dyn ContactLaw, lo: usize, hi: usize) -> f64 {
        // SAFETY: the caller's contract.
        unsafe { self.rows_into(law, lo, hi, None) }
    }

    /// As [`PairPass::rows`], the results into `scratch` (`hi - lo` entries) when given.
    /// Safety: as [`PairPass::rows`].
    unsafe fn rows_into(&self, law: &dyn ContactLaw, lo: usize, hi: usize, scratch: Option<&mut Scratch>) -> f64 {
        if lo >= hi {
            return 0.0;
        }
        let three = |a: &[SharedMut<f64>; 3]| {
            // SAFETY: the caller's contract.
            unsafe { [a[0].slice(lo, hi), a[1].slice(lo, hi), a[2].slice(lo, hi)] }
        };
        let (dlo, dhi) = if self.sampled { (lo, hi) } else { (0, 0) };
        // SAFETY: as above (empty ranges when not sampled).
        let (normal_force, overlap) = unsafe { (self.normal_force.slice(dlo, dhi), self.overlap.slice(dlo, dhi)) };
        let result = match scratch {
            Some(s) => {
                let [fx, fy, fz, tix, tiy, tiz, tjx, tjy, tjz] = &mut *s.0;
                let m = hi - lo;
                PairResults {
                    force: [&mut fx[..m], &mut fy[..m], &mut fz[..m]],
                    torque_i: [&mut tix[..m], &mut tiy[..m], &mut tiz[..m]],
                    torque_j: [&mut tjx[..m], &mut tjy[..m], &mut tjz[..m]],
                }
            }
            // SAFETY: as above.
            None => unsafe { result_slots(&self.result, lo, hi) },
        };
        let mut block =
            PairBlock { i: &self.i[lo..hi], j: &self.j[lo..hi], history: three(&self.history), result, normal_force, overlap };
        law.pair_block(&self.ctx, &mut block)
    }
}

/// Grains per block of the fused step: the block's rows go through the contact law in
/// one call ([`SCRATCH_PAIRS`] pairs at a time), their results (about 500 pairs, 36 KB)
/// stay in a per-thread scratch while they are added onto the grains.
const FUSED_BLOCK: usize = 128;

/// Pairs per law call of the fused step (a block with more runs in several calls).
pub(crate) const SCRATCH_PAIRS: usize = 768;

/// A thread's scratch for the results of one law call: nine components of
/// [`SCRATCH_PAIRS`] each, at fixed offsets from one pointer (so the scatter's loop
/// needs one register for all nine, not nine spilled ones).
struct Scratch(Box<[[f64; SCRATCH_PAIRS]; 9]>);

impl Scratch {
    fn new() -> Self {
        Self(Box::new([[0.0; SCRATCH_PAIRS]; 9]))
    }
}

/// The largest ring of sums per thread, in entries (64 bytes each: 1 MB, the L2 of the
/// machines at hand). A range whose rows reach further uses the whole array.
const RING_MAX: usize = 16384;

thread_local! {
    /// Each worker thread's ring of sums, kept from step to step.
    static RING: std::cell::RefCell<Vec<GrainSum>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// The ring length (a power of two, a multiple of the block) that holds the sums alive
/// at once in the range `lo..hi` walked block by block from `lo`, for the grains from
/// `wait` on: at a block `b..e` they are those of `b..need` (from `wait` at least),
/// `need` the furthest grain its rows reach; the entries of the grains before `b` are
/// free again, since those grains are integrated. None when that exceeds [`RING_MAX`].
fn ring_len(reach: &[u32], lo: usize, wait: usize, hi: usize) -> Option<usize> {
    let mut span = 0usize;
    let mut b = lo;
    while b < hi {
        let e = (b + FUSED_BLOCK).min(hi);
        let need = (reach[e] as usize).clamp(e, hi);
        span = span.max(need.saturating_sub(b.max(wait)));
        b = e;
    }
    let len = span.next_power_of_two().max(FUSED_BLOCK);
    (len <= RING_MAX).then_some(len)
}

/// Runs the pair and grain passes of one step; returns the largest relative pair
/// overlap, the grain pass's maxima and, for the two-pass mode, the seconds the pair
/// pass took. `sampled`: write the diagnostics.
#[allow(clippy::too_many_arguments)]
pub fn run(
    mode: StepMode,
    law: &dyn ContactLaw,
    domain: &Domain,
    g: &mut HotGrains,
    p: &mut HotPairs,
    s: &SweepParams<'_>,
    start: ForceStart<'_>,
    sampled: Option<Sampled<'_>>,
) -> (f64, SweepMaxima, Option<f64>) {
    let n = g.len();
    let npairs = p.len();
    if sampled.is_some() {
        p.normal_force.resize(npairs, 0.0);
        p.overlap.resize(npairs, 0.0);
    } else {
        p.normal_force.clear();
        p.overlap.clear();
    }
    if mode == StepMode::TwoPass {
        p.result.resize(npairs);
    } else {
        p.result.clear();
    }
    let mut sums = std::mem::take(&mut p.sums);
    let ptr = |v: &mut Vec<f64>| SharedMut(v.as_mut_ptr());
    let history = [ptr(&mut p.history.x), ptr(&mut p.history.y), ptr(&mut p.history.z)];
    let result = p.result.ptrs();
    let (normal_force, overlap) = (ptr(&mut p.normal_force), ptr(&mut p.overlap));
    // The rows read the grains through these views while the grain pass writes other
    // grains through raw pointers; a row never reads a grain that is written before all
    // rows that read it are done (the module docs).
    let ro = |v: &Vec<f64>| {
        // SAFETY: see above; the arrays outlive the step.
        unsafe { std::slice::from_raw_parts(v.as_ptr(), v.len()) }
    };
    let arrays = GrainArrays {
        position: [ro(&g.position.x), ro(&g.position.y), ro(&g.position.z)],
        velocity: [ro(&g.velocity.x), ro(&g.velocity.y), ro(&g.velocity.z)],
        angular_velocity: [ro(&g.angular_velocity.x), ro(&g.angular_velocity.y), ro(&g.angular_velocity.z)],
        radius: ro(&g.radius),
        mass: ro(&g.mass),
    };
    let (pi, pj, row, reach): (&[u32], &[u32], &[u32], &[u32]) = {
        // SAFETY: the index arrays are not written during the step. (Views, not
        // copies: cloning `row` and `reach` took 1 % of the step, most of it in the
        // page faults of two fresh 230 KB buffers per step.)
        let u = |v: &Vec<u32>| unsafe { std::slice::from_raw_parts(v.as_ptr(), v.len()) };
        (u(&p.i), u(&p.j), u(&p.row), u(&p.reach))
    };
    let pairs = PairPass {
        ctx: PairContext { grains: arrays, domain, dt: s.dt },
        i: pi,
        j: pj,
        history,
        result,
        normal_force,
        overlap,
        sampled: sampled.is_some(),
    };
    let grains = GrainPass::new(g, p, s, start, sampled);
    match mode {
        StepMode::TwoPass => {
            let (top, m, pair_secs) = two_pass(law, &pairs, &grains, n, npairs);
            p.sums = sums;
            (top, m, Some(pair_secs))
        }
        StepMode::Fused => {
            let (top, m) = fused(law, &pairs, grains, &mut sums, row, reach, n, npairs);
            p.sums = sums;
            (top, m, None)
        }
    }
}

/// The larger of two (move², drift²) maxima, component by component.
fn max2(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    (a.0.max(b.0), a.1.max(b.1))
}

/// [`StepMode::TwoPass`]: all pair blocks, then all grain blocks. Returns the largest
/// relative overlap, the maxima and the pair pass's seconds.
fn two_pass(law: &dyn ContactLaw, pairs: &PairPass<'_>, grains: &GrainPass<'_>, n: usize, npairs: usize) -> (f64, SweepMaxima, f64) {
    let t0 = std::time::Instant::now();
    let top = (0..npairs.div_ceil(PAIR_CHUNK))
        .into_par_iter()
        .map(|b| {
            let lo = b * PAIR_CHUNK;
            // SAFETY: disjoint pair blocks; no grain is written in this pass.
            unsafe { pairs.rows(law, lo, (lo + PAIR_CHUNK).min(npairs)) }
        })
        .reduce(|| 0.0, f64::max);
    let pair_secs = t0.elapsed().as_secs_f64();
    let m: SweepMaxima = (0..n.div_ceil(GRAIN_CHUNK))
        .into_par_iter()
        .map(|b| {
            let lo = b * GRAIN_CHUNK;
            // SAFETY: disjoint grain blocks; every row is complete.
            unsafe { grains.range(lo, (lo + GRAIN_CHUNK).min(n)) }
        })
        .reduce(|| (0.0, 0.0), max2)
        .into();
    (top, m, pair_secs)
}

/// [`StepMode::Fused`]: one range of grains per thread, balanced by pair count (the rows
/// are most of the work), each range block by block (a block's rows, then its grains);
/// the first grains of each range, which earlier ranges' rows also read, wait for a
/// second pass. Returns the largest relative overlap and the maxima.
#[allow(clippy::too_many_arguments)]
fn fused(
    law: &dyn ContactLaw,
    pairs: &PairPass<'_>,
    mut grains: GrainPass<'_>,
    sums: &mut Vec<GrainSum>,
    row: &[u32],
    reach: &[u32],
    n: usize,
    npairs: usize,
) -> (f64, SweepMaxima) {
    let ranges = rayon::current_num_threads().clamp(1, n.div_ceil(GRAIN_CHUNK).max(1));
    let bounds: Vec<usize> = (0..=ranges)
        .map(|t| {
            if t == ranges {
                n
            } else {
                let target = (npairs * t / ranges) as u32;
                row.partition_point(|&r| r < target).min(n)
            }
        })
        .collect();
    // The first grains of each range that earlier ranges' rows read wait.
    let waits: Vec<usize> = (0..ranges).map(|t| (reach[bounds[t]] as usize).clamp(bounds[t], bounds[t + 1])).collect();
    sums.resize(n, GrainSum::default());
    // SAFETY: `sums` has an entry per grain and outlives the pass.
    unsafe { grains.use_sums(sums) };
    let sums_ptr = SharedMut(sums.as_mut_ptr());
    let grains = &grains;
    let per_range: Vec<(f64, (f64, f64), Vec<Deferred>)> = (0..ranges)
        .into_par_iter()
        // SAFETY: the ranges are disjoint (see `fused_range`).
        .map(|t| unsafe { fused_range(law, pairs, grains, sums_ptr, row, reach, bounds[t], bounds[t + 1], waits[t]) })
        .collect();
    let top = per_range.iter().fold(0.0f64, |a, r| a.max(r.0));
    let m1 = per_range.iter().fold((0.0, 0.0), |a, r| max2(a, r.1));
    let m2 = (0..ranges)
        .into_par_iter()
        .map(|t| {
            let (lo, wait) = (bounds[t], waits[t]);
            if lo >= wait {
                return (0.0, 0.0);
            }
            // The waiting grains' deferred results: the earlier ranges' first
            // (their pairs come first in pair order), then this range's own.
            for r in per_range.iter().take(t + 1) {
                for d in r.2.iter().filter(|d| (lo..wait).contains(&(d.grain as usize))) {
                    // SAFETY: the waiting grains of each range are disjoint.
                    let s = unsafe { &mut *sums_ptr.ptr().add(d.grain as usize) };
                    for k in 0..3 {
                        s.f[k] += d.f[k];
                        s.t[k] += d.t[k];
                    }
                    s.nsum += d.nf;
                }
            }
            // SAFETY: all rows are complete; the waiting grains of each range are
            // disjoint.
            unsafe { grains.range(lo, wait) }
        })
        .reduce(|| (0.0, 0.0), max2);
    (top, max2(m1, m2).into())
}

/// One thread's range `lo..hi` of the fused pass, block by block; grains below `wait`
/// are left to the second pass and the results for them deferred. Returns the largest
/// relative overlap, the maxima and the deferred results.
///
/// # Safety
/// The ranges of concurrent calls are disjoint; each initialises and adds onto the sums
/// of its own grains (`wait..hi` directly, the rest deferred); a block's rows are
/// computed before its grains, which their rows and the earlier blocks' rows complete.
#[allow(clippy::too_many_arguments)]
unsafe fn fused_range(
    law: &dyn ContactLaw,
    pairs: &PairPass<'_>,
    grains: &GrainPass<'_>,
    sums_ptr: SharedMut<GrainSum>,
    row: &[u32],
    reach: &[u32],
    lo: usize,
    hi: usize,
    wait: usize,
) -> (f64, (f64, f64), Vec<Deferred>) {
    // SAFETY: the rows have written these before the scatter reads them (sampled steps
    // only; empty otherwise).
    let nf_all = |lo: usize, hi: usize| unsafe { if pairs.sampled { &*pairs.normal_force.slice(lo, hi) } else { &[][..] } };
    let mut top = 0.0f64;
    let mut m = (0.0, 0.0);
    let mut deferred = Vec::new();
    let mut scratch = Scratch::new();
    let vector = super::scatter::vector_scatter();
    // The sums of this range's grains from `wait` on live in the thread's ring when the
    // rows' reach fits it (see `RING_MAX`), the others in the whole array.
    let mut ring = RING.with(|r| r.take());
    let whole = Slots::whole(sums_ptr.ptr());
    let own = match ring_len(reach, lo, wait, hi) {
        Some(len) => {
            if ring.len() < len {
                ring.resize(len, GrainSum::default());
            }
            Slots::ring(ring.as_mut_ptr(), lo, len)
        }
        None => whole,
    };
    let mut ready = lo;
    let mut b = lo;
    while b < hi {
        let e = (b + FUSED_BLOCK).min(hi);
        grains.prefetch(b.max(wait), e);
        // SAFETY: the function's contract.
        unsafe {
            let need = (reach[e] as usize).clamp(e, hi);
            // The waiting grains' sums go to the whole array (the second pass reads
            // them there), the others to `own`.
            grains.init_sums(whole, ready, need.min(wait));
            grains.init_sums(own, ready.max(wait), need);
            ready = ready.max(need);
            let (mut plo, phi) = (row[b] as usize, row[e] as usize);
            while plo < phi {
                let pe = phi.min(plo + SCRATCH_PAIRS);
                top = top.max(pairs.rows_into(law, plo, pe, Some(&mut scratch)));
                let (ii, jj) = (&pairs.i[plo..pe], &pairs.j[plo..pe]);
                let nf = nf_all(plo, pe);
                scatter(vector, pairs.sampled, own, ii, jj, &scratch.0, nf, wait, hi, &mut deferred);
                plo = pe;
            }
            let done = if pairs.sampled {
                grains.range_in(Some(own), b.max(wait), e)
            } else {
                grains.update_block(own, b.max(wait), e)
            };
            m = max2(m, done);
        }
        b = e;
    }
    RING.with(|r| r.replace(ring));
    (top, m, deferred)
}
