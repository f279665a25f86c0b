//! The two passes of a step over the kernel's arrays, fused or one after the other.
//!
//! **Fused** (the default): the grains are split into one contiguous range per thread,
//! balanced by pair count, and each thread walks its range block by block: the block's
//! pair rows (the pairs whose `i` lies in the block), then the block's grains. A row
//! only reads grains at or above its `i`, which are not integrated yet, and a grain's
//! pairs have their `i` at or below it, so its rows are complete; the results are read
//! while they are still in cache. Only the first grains of each range that the rows of
//! the ranges before it still read ([`super::HotPairs::reach`]) wait for a second,
//! short parallel pass after all rows are done.
//!
//! **Two-pass** (the reference): all pair rows, then all grains.
//!
//! Every pair and every grain is computed from the same inputs in both, so they give
//! the same bits, whatever the number of threads (tested).

use rayon::prelude::*;

use super::sweep::{ForceStart, GrainPass, Sampled, SweepMaxima, SweepParams};
use super::{HotGrains, HotPairs, SharedMut, GRAIN_CHUNK, PAIR_CHUNK};
use crate::geometry::Domain;
use crate::plugin::{ContactLaw, GrainArrays, PairBlock, PairContext, PairResult};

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
    result: SharedMut<PairResult>,
    normal_force: SharedMut<f64>,
    overlap: SharedMut<f64>,
    sampled: bool,
}

// SAFETY: tasks compute disjoint pair ranges.
unsafe impl Send for PairPass<'_> {}
unsafe impl Sync for PairPass<'_> {}

impl PairPass<'_> {
    /// Pairs `lo..hi` through the law; returns the largest relative overlap.
    /// Safety: no other task computes an overlapping range at the same time.
    unsafe fn rows(&self, law: &dyn ContactLaw, lo: usize, hi: usize) -> f64 {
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
        let mut block = PairBlock {
            i: &self.i[lo..hi],
            j: &self.j[lo..hi],
            history: three(&self.history),
            // SAFETY: as above.
            result: unsafe { self.result.slice(lo, hi) },
            normal_force,
            overlap,
        };
        law.pair_block(&self.ctx, &mut block)
    }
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
    let ptr = |v: &mut Vec<f64>| SharedMut(v.as_mut_ptr());
    let history = [ptr(&mut p.history.x), ptr(&mut p.history.y), ptr(&mut p.history.z)];
    let result = SharedMut(p.result.as_mut_ptr());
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
    let (pi, pj, row, reach): (&[u32], &[u32], Vec<u32>, Vec<u32>) = {
        // SAFETY: the index arrays are not written during the step.
        let u = |v: &Vec<u32>| unsafe { std::slice::from_raw_parts(v.as_ptr(), v.len()) };
        (u(&p.i), u(&p.j), p.row.clone(), p.reach.clone())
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
    let max2 = |a: (f64, f64), b: (f64, f64)| (a.0.max(b.0), a.1.max(b.1));

    match mode {
        StepMode::TwoPass => {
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
            (top, m, Some(pair_secs))
        }
        StepMode::Fused => {
            // One range per thread, balanced by pair count (the rows are most of the work).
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
            let (top, m1) = (0..ranges)
                .into_par_iter()
                .map(|t| {
                    let (lo, hi, wait) = (bounds[t], bounds[t + 1], waits[t]);
                    let mut top = 0.0f64;
                    let mut m = (0.0, 0.0);
                    let mut b = lo;
                    while b < hi {
                        let e = (b + GRAIN_CHUNK).min(hi);
                        // SAFETY: the ranges are disjoint; a block's rows are computed
                        // before its grains, which their rows and the earlier blocks' rows
                        // complete; grains below `wait` are left to the second pass.
                        unsafe {
                            top = top.max(pairs.rows(law, row[b] as usize, row[e] as usize));
                            m = max2(m, grains.range(b.max(wait), e));
                        }
                        b = e;
                    }
                    (top, m)
                })
                .reduce(|| (0.0, (0.0, 0.0)), |a, b| (a.0.max(b.0), max2(a.1, b.1)));
            let m2 = (0..ranges)
                .into_par_iter()
                // SAFETY: all rows are complete; the waiting grains of each range are
                // disjoint.
                .map(|t| unsafe { grains.range(bounds[t], waits[t]) })
                .reduce(|| (0.0, 0.0), max2);
            (top, max2(m1, m2).into(), None)
        }
    }
}
