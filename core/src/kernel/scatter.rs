//! The fused step's scatter: a block's pair results added onto the per-grain sums of
//! both grains of each pair, in pair order (see [`super::step`]).
//!
//! Per pair that is twelve read-modify-writes of the two grains' sums (force and torque
//! of `i`, minus the force and the torque of `j`), and a grain's row comes as two to
//! four consecutive pairs that add onto the same sums. Done one double at a time the
//! loop is bound by its stores and by the store-to-load forwarding from one pair to the
//! next of the same row: in a profile of the bench box it was 17 % of the step.
//!
//! [`GrainSum`] is one 64-byte line: force and normal-force sum in its first 32 bytes,
//! torque and padding in its second. The AVX2 version therefore takes four pairs at a
//! time, transposes their results (nine arrays of one component each, as the contact
//! law writes them) into one `(f_x, f_y, f_z, f_n)` and two `(t_x, t_y, t_z, 0)` vectors
//! per pair, and adds each onto its half line with one 256-bit add: four stores per pair
//! instead of twelve. Every lane does the scalar version's IEEE addition (the `j` side
//! adds `-f`, and `x + (-y)` is `x - y` bit for bit), so the bits are the same; the
//! lanes the scalar version leaves alone get `+ 0.0` (the normal-force sum on steps that
//! are not sampled, which nothing reads, and the padding).

use super::step::SCRATCH_PAIRS;
use super::sweep::Slots;

/// A pair result kept for a grain whose sums other ranges' rows also reach (the fused
/// step's second pass adds these in pair order).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Deferred {
    /// The grain the result belongs to.
    pub grain: u32,
    /// Force on it, N.
    pub f: [f64; 3],
    /// Torque on it, N m.
    pub t: [f64; 3],
    /// Normal force of the pair (sampled steps; 0 otherwise), N.
    pub nf: f64,
}

/// Whether [`scatter`] may take its AVX2 version: the CPU has AVX2 and the pair loop
/// is not held to the scalar path (`ESKER_VECTOR_PATH=scalar` keeps the whole step on
/// baseline instructions, which the tests compare against the vector paths).
pub(crate) fn vector_scatter() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        super::pairs::vector_path() != super::pairs::VectorPath::Scalar
            && std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Adds a block's results `res` (the scratch of one law call: force on `i`, torque on
/// `i`, torque on `j`, each x, y, z) onto the sums of both grains of each pair `(ii[k],
/// jj[k])`, in pair order; with `diag` (sampled steps) the pairs' normal forces `nf`
/// onto both grains' normal-force sums. Grains below `wait` or at or above `hi` (whose
/// sums other ranges' rows also reach) get theirs in `deferred`. `vector`: take the
/// AVX2 version ([`vector_scatter`] says whether it may).
///
/// Per grain this is the sequence of the gather (start, the pairs it is `j` of, its
/// row, each in pair order: a grain's pairs as `j` lie in lower rows), and `x - y` is
/// `x + (-y)` in IEEE arithmetic, so the same bits.
///
/// # Safety
/// Every grain in `wait..hi` that the pairs name is this task's alone, and `sums` has an
/// entry for each; `vector` only where [`vector_scatter`] is true.
///
/// # Panics
/// When the slices differ in length (a bug of the caller).
#[inline]
#[allow(clippy::too_many_arguments)]
pub(crate) unsafe fn scatter(
    vector: bool,
    diag: bool,
    sums: Slots,
    ii: &[u32],
    jj: &[u32],
    res: &[[f64; SCRATCH_PAIRS]; 9],
    nf: &[f64],
    wait: usize,
    hi: usize,
    deferred: &mut Vec<Deferred>,
) {
    let n = jj.len();
    assert!(
        ii.len() == n && n <= SCRATCH_PAIRS && (!diag || nf.len() == n),
        "scatter: slices of other lengths"
    );
    // SAFETY: the caller's contract; lengths checked above.
    unsafe {
        #[cfg(target_arch = "x86_64")]
        if vector {
            return if diag {
                scatter_avx2::<true>(sums, ii, jj, res, nf, wait, hi, deferred)
            } else {
                scatter_avx2::<false>(sums, ii, jj, res, nf, wait, hi, deferred)
            };
        }
        let _ = vector;
        if diag {
            scatter_scalar::<true>(sums, ii, jj, res, nf, wait, hi, deferred, 0)
        } else {
            scatter_scalar::<false>(sums, ii, jj, res, nf, wait, hi, deferred, 0)
        }
    }
}

/// The scalar scatter of pairs `from..` (the AVX2 version's remainder as well).
/// Safety: as [`scatter`], with the lengths checked.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn scatter_scalar<const DIAG: bool>(
    sums: Slots,
    ii: &[u32],
    jj: &[u32],
    res: &[[f64; SCRATCH_PAIRS]; 9],
    nf: &[f64],
    wait: usize,
    hi: usize,
    deferred: &mut Vec<Deferred>,
    from: usize,
) {
    let n = jj.len();
    let [fx, fy, fz, tix, tiy, tiz, tjx, tjy, tjz] = res;
    for k in from..n {
        let (a, c) = (ii[k] as usize, jj[k] as usize);
        let f = [fx[k], fy[k], fz[k]];
        let ti = [tix[k], tiy[k], tiz[k]];
        let tj = [tjx[k], tjy[k], tjz[k]];
        let w = if DIAG { nf[k] } else { 0.0 };
        if a >= wait {
            // SAFETY: the function's contract (a < hi: the block is ours).
            let s = unsafe { &mut *sums.at(a) };
            s.f[0] += f[0];
            s.f[1] += f[1];
            s.f[2] += f[2];
            s.t[0] += ti[0];
            s.t[1] += ti[1];
            s.t[2] += ti[2];
            if DIAG {
                s.nsum += w;
            }
        } else {
            deferred.push(Deferred {
                grain: a as u32,
                f,
                t: ti,
                nf: w,
            });
        }
        if c >= wait && c < hi {
            // SAFETY: the function's contract.
            let s = unsafe { &mut *sums.at(c) };
            s.f[0] -= f[0];
            s.f[1] -= f[1];
            s.f[2] -= f[2];
            s.t[0] += tj[0];
            s.t[1] += tj[1];
            s.t[2] += tj[2];
            if DIAG {
                s.nsum += w;
            }
        } else {
            deferred.push(Deferred {
                grain: c as u32,
                f: [-f[0], -f[1], -f[2]],
                t: tj,
                nf: w,
            });
        }
    }
}

/// The AVX2 scatter (see the module docs); the last `n mod 4` pairs go through the
/// scalar loop. Safety: as [`scatter`], with the lengths checked, on a CPU with AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx")]
#[allow(clippy::too_many_arguments)]
unsafe fn scatter_avx2<const DIAG: bool>(
    sums: Slots,
    ii: &[u32],
    jj: &[u32],
    res: &[[f64; SCRATCH_PAIRS]; 9],
    nf: &[f64],
    wait: usize,
    hi: usize,
    deferred: &mut Vec<Deferred>,
) {
    use std::arch::x86_64::*;
    let n = jj.len();
    let [fx, fy, fz, tix, tiy, tiz, tjx, tjy, tjz] = res;
    /// Four pairs' values of four quantities (one vector per quantity) as one vector
    /// per pair.
    #[inline(always)]
    fn transpose(x: __m256d, y: __m256d, z: __m256d, w: __m256d) -> [__m256d; 4] {
        // SAFETY: AVX is enabled in the caller (these inline into it).
        unsafe {
            let xy_lo = _mm256_unpacklo_pd(x, y); // x0 y0 x2 y2
            let xy_hi = _mm256_unpackhi_pd(x, y); // x1 y1 x3 y3
            let zw_lo = _mm256_unpacklo_pd(z, w); // z0 w0 z2 w2
            let zw_hi = _mm256_unpackhi_pd(z, w); // z1 w1 z3 w3
            [
                _mm256_permute2f128_pd(xy_lo, zw_lo, 0x20),
                _mm256_permute2f128_pd(xy_hi, zw_hi, 0x20),
                _mm256_permute2f128_pd(xy_lo, zw_lo, 0x31),
                _mm256_permute2f128_pd(xy_hi, zw_hi, 0x31),
            ]
        }
    }
    // SAFETY: every load reads `k..k + 4` of arrays of `SCRATCH_PAIRS >= n` entries
    // (`nf` has `n` when `DIAG`); the sums' entries are 64-byte aligned `GrainSum`s
    // (`repr(C, align(64))`: force, normal-force sum, torque, padding), this task's.
    unsafe {
        let ld = |v: &[f64; SCRATCH_PAIRS], k: usize| _mm256_loadu_pd(v.as_ptr().add(k));
        // Flips the sign of lanes 0-2 (the force), keeps lane 3 (the normal force).
        let negate_force = _mm256_set_pd(0.0, -0.0, -0.0, -0.0);
        let zero = _mm256_setzero_pd();
        let mut k = 0;
        while k + 4 <= n {
            let w = if DIAG {
                _mm256_loadu_pd(nf.as_ptr().add(k))
            } else {
                zero
            };
            let f = transpose(ld(fx, k), ld(fy, k), ld(fz, k), w);
            let ti = transpose(ld(tix, k), ld(tiy, k), ld(tiz, k), zero);
            let tj = transpose(ld(tjx, k), ld(tjy, k), ld(tjz, k), zero);
            // One pair's adds, written out for each lane (a loop over the lanes kept
            // the transposed vectors on the stack, a closure was not inlined).
            macro_rules! one {
                ($p:expr, $f:expr, $ti:expr, $tj:expr) => {{
                    let (p, f, ti, tj): (usize, __m256d, __m256d, __m256d) = ($p, $f, $ti, $tj);
                    let (a, c) = (*ii.get_unchecked(p) as usize, *jj.get_unchecked(p) as usize);
                    if a >= wait {
                        let s = sums.at(a) as *mut f64;
                        _mm256_store_pd(s, _mm256_add_pd(_mm256_load_pd(s), f));
                        _mm256_store_pd(s.add(4), _mm256_add_pd(_mm256_load_pd(s.add(4)), ti));
                    } else {
                        let w = if DIAG { *nf.get_unchecked(p) } else { 0.0 };
                        deferred.push(Deferred {
                            grain: a as u32,
                            f: [fx[p], fy[p], fz[p]],
                            t: [tix[p], tiy[p], tiz[p]],
                            nf: w,
                        });
                    }
                    if c >= wait && c < hi {
                        let s = sums.at(c) as *mut f64;
                        _mm256_store_pd(
                            s,
                            _mm256_add_pd(_mm256_load_pd(s), _mm256_xor_pd(f, negate_force)),
                        );
                        _mm256_store_pd(s.add(4), _mm256_add_pd(_mm256_load_pd(s.add(4)), tj));
                    } else {
                        let w = if DIAG { *nf.get_unchecked(p) } else { 0.0 };
                        deferred.push(Deferred {
                            grain: c as u32,
                            f: [-fx[p], -fy[p], -fz[p]],
                            t: [tjx[p], tjy[p], tjz[p]],
                            nf: w,
                        });
                    }
                }};
            }
            one!(k, f[0], ti[0], tj[0]);
            one!(k + 1, f[1], ti[1], tj[1]);
            one!(k + 2, f[2], ti[2], tj[2]);
            one!(k + 3, f[3], ti[3], tj[3]);
            k += 4;
        }
        scatter_scalar::<DIAG>(sums, ii, jj, res, nf, wait, hi, deferred, k);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::sweep::GrainSum;
    use crate::rng::Rng;

    /// Runs one scatter over fresh sums; returns the sums' bits and the deferred list.
    #[allow(clippy::too_many_arguments)]
    fn run(
        vector: bool,
        diag: bool,
        ring: Option<usize>,
        n_grains: usize,
        ii: &[u32],
        jj: &[u32],
        res: &[[f64; SCRATCH_PAIRS]; 9],
        nf: &[f64],
        wait: usize,
        hi: usize,
    ) -> (Vec<[u64; 8]>, Vec<Deferred>) {
        let mut rng = Rng::new(3);
        // A ring's entries are indexed modulo its length: room for all of them.
        let mut sums: Vec<GrainSum> = (0..n_grains.max(ring.unwrap_or(0)))
            .map(|_| {
                let mut s = GrainSum::default();
                s.f = [rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), -0.0];
                s.t = [rng.range(-1.0, 1.0), 0.0, rng.range(-1.0, 1.0)];
                s.nsum = rng.range(0.0, 1.0);
                s
            })
            .collect();
        let mut deferred = Vec::new();
        let slots = match ring {
            // A ring of 64 entries for the grains from `wait` on.
            Some(len) => Slots::ring(sums.as_mut_ptr(), wait, len),
            None => Slots::whole(sums.as_mut_ptr()),
        };
        // SAFETY: every grain named in wait..hi has an entry (whole array, or a ring
        // long enough for the test's span); one thread.
        unsafe {
            scatter(
                vector,
                diag,
                slots,
                ii,
                jj,
                res,
                nf,
                wait,
                hi,
                &mut deferred,
            )
        };
        let bits = sums
            .iter()
            .map(|s| {
                [s.f[0], s.f[1], s.f[2], s.nsum, s.t[0], s.t[1], s.t[2], 0.0].map(f64::to_bits)
            })
            .collect();
        (bits, deferred)
    }

    /// The AVX2 scatter gives the scalar one's bits and deferred list, sampled or not,
    /// for every remainder of four, with grains below `wait` and from `hi` on, on the
    /// whole array and on a ring; signed zeros and subnormals among the results.
    #[test]
    fn avx2_scatter_matches_scalar_bit_for_bit() {
        if !vector_scatter() {
            eprintln!("no AVX2 here: only the scalar scatter runs");
            return;
        }
        let mut rng = Rng::new(11);
        let n_grains = 48;
        for npairs in [0usize, 1, 3, 4, 5, 17, 64, 203] {
            // Pairs sorted by (i, j), i < j, rows of 1-4 pairs.
            let (mut ii, mut jj) = (Vec::new(), Vec::new());
            let mut a = 0u32;
            while ii.len() < npairs && (a as usize) < n_grains - 1 {
                let row = 1 + (rng.range(0.0, 4.0) as u32).min(3);
                let mut js: Vec<u32> = (0..row)
                    .map(|_| (a + 1 + rng.range(0.0, 6.0) as u32).min(n_grains as u32 - 1))
                    .collect();
                js.sort_unstable();
                js.dedup();
                for j in js {
                    if ii.len() < npairs {
                        ii.push(a);
                        jj.push(j);
                    }
                }
                a += 1;
            }
            let m = ii.len();
            let mut res = Box::new([[0.0f64; SCRATCH_PAIRS]; 9]);
            for c in res.iter_mut() {
                for (k, v) in c.iter_mut().take(m).enumerate() {
                    *v = match k % 7 {
                        0 => 0.0,
                        1 => -0.0,
                        2 => f64::MIN_POSITIVE / 8.0,
                        _ => rng.range(-1e3, 1e3),
                    };
                }
            }
            let nf: Vec<f64> = (0..m)
                .map(|k| if k % 5 == 0 { 0.0 } else { rng.range(0.0, 1e3) })
                .collect();
            for diag in [false, true] {
                let nfs = if diag { &nf[..] } else { &[][..] };
                for (wait, hi, ring) in [
                    (0, n_grains, None),
                    (5, 30, None),
                    (5, 30, Some(64)),
                    (0, 12, Some(64)),
                ] {
                    let scalar = run(false, diag, ring, n_grains, &ii, &jj, &res, nfs, wait, hi);
                    let avx2 = run(true, diag, ring, n_grains, &ii, &jj, &res, nfs, wait, hi);
                    // Not sampled, the scalar scatter leaves the normal-force sums alone
                    // and the AVX2 one adds +0.0 onto them: nothing reads them then.
                    let strip = |v: &(Vec<[u64; 8]>, Vec<Deferred>)| {
                        let bits: Vec<[u64; 8]> =
                            v.0.iter()
                                .map(|b| {
                                    if diag {
                                        *b
                                    } else {
                                        [b[0], b[1], b[2], 0, b[4], b[5], b[6], b[7]]
                                    }
                                })
                                .collect();
                        (bits, v.1.clone())
                    };
                    assert_eq!(
                        strip(&scalar),
                        strip(&avx2),
                        "{m} pairs, sampled {diag}, wait {wait}, hi {hi}, ring {ring:?}"
                    );
                    // The cases cover both ways: sums that change, and deferred results.
                    let untouched = run(false, diag, ring, n_grains, &[], &[], &res, &[], wait, hi);
                    if wait == 0 && hi == n_grains && m >= 4 {
                        assert!(scalar.0 != untouched.0, "{m} pairs changed no sum");
                    }
                    if wait > 0 && m > 0 {
                        assert!(
                            !scalar.1.is_empty(),
                            "the first row's grain is below wait: deferred"
                        );
                    }
                    if wait == 0 && hi == n_grains {
                        assert!(scalar.1.is_empty(), "nothing to defer");
                    }
                }
            }
        }
    }
}
