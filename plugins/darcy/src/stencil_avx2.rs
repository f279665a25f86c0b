//! The cloud-in-cell stencils of four grains at a time, in AVX2: the same values, bit
//! for bit, as [`Grid::stencil`] grain by grain.
//!
//! The scalar stencil spends most of the deposit's time (about 70 ns per grain on a
//! Skylake-SP core): per axis a division, two conversions between `f64` and integers
//! and the branches of the clamp or the periodic wrap, one grain after the other.
//! LLVM does not vectorise those conversions (x86-64 before AVX-512DQ has no
//! `f64 → i64` vector conversion), so this file writes them out with the 32-bit ones
//! (`vcvttpd2dq`, `vcvtdq2pd`), which give the same integers wherever the scalar
//! `as i64` does not saturate. Every floating-point operation is the scalar one on four
//! lanes (subtraction, division, the clamp as compares and blends), with no fused
//! multiply-add, so the weights are the same bits. Four grains whose values fall
//! outside what the 32-bit path covers (a NaN position, a point further than 2^30 cells
//! from the grid, a periodic point more than one period out) take the scalar stencil,
//! as does a grid of 2^31 cells or more.

#![cfg(target_arch = "x86_64")]

use std::arch::x86_64::*;

use crate::grid::{Grid, Stencil};
use crate::points::Points;

/// One axis of four stencils: the lower cells' index contributions (index × stride),
/// the offsets to the upper cells and the upper cells' weights, or None where a lane
/// needs the scalar path.
///
/// # Safety
/// The CPU must have AVX2.
#[inline(always)]
unsafe fn axis4(grid: &Grid, a: usize, xa: __m256d) -> Option<(__m128i, __m128i, __m256d)> {
    let n = grid.n[a];
    if n == 1 {
        return Some((_mm_setzero_si128(), _mm_setzero_si128(), _mm256_setzero_pd()));
    }
    let stride = grid.stride(a) as i32;
    let n32 = n as i32;
    // s = (x − lo) / h − 0.5, as the scalar path.
    let s = _mm256_sub_pd(_mm256_div_pd(_mm256_sub_pd(xa, _mm256_set1_pd(grid.lo[a])), _mm256_set1_pd(grid.h[a])), _mm256_set1_pd(0.5));
    // Not NaN and well inside the 32-bit range, so that the truncations below equal
    // the scalar `as i64`.
    let bound = _mm256_set1_pd(1073741824.0);
    let inside = _mm256_and_pd(
        _mm256_cmp_pd::<_CMP_LT_OQ>(s, bound),
        _mm256_cmp_pd::<_CMP_GT_OQ>(s, _mm256_sub_pd(_mm256_setzero_pd(), bound)),
    );
    if _mm256_movemask_pd(inside) != 0xF {
        return None;
    }
    if grid.periodic[a] {
        // floor: t = trunc(s), minus one where t > s.
        let t = _mm256_cvttpd_epi32(s);
        let above = _mm256_cmp_pd::<_CMP_GT_OQ>(_mm256_cvtepi32_pd(t), s);
        let f = _mm_add_epi32(t, _mm256_cvttpd_epi32(_mm256_and_pd(above, _mm256_set1_pd(-1.0))));
        // i = f + n where f < 0, f − n where f ≥ n (exclusive cases).
        let nv = _mm_set1_epi32(n32);
        let below = _mm_cmpgt_epi32(_mm_setzero_si128(), f);
        let beyond = _mm_cmpgt_epi32(f, _mm_set1_epi32(n32 - 1));
        let i = _mm_sub_epi32(_mm_add_epi32(f, _mm_and_si128(below, nv)), _mm_and_si128(beyond, nv));
        // A point more than one period out takes the scalar path (its modulo).
        let bad = _mm_or_si128(_mm_cmpgt_epi32(_mm_setzero_si128(), i), _mm_cmpgt_epi32(i, _mm_set1_epi32(n32 - 1)));
        if _mm_movemask_epi8(bad) != 0 {
            return None;
        }
        let w = _mm256_sub_pd(s, _mm256_cvtepi32_pd(f));
        let last = _mm_cmpeq_epi32(i, _mm_set1_epi32(n32 - 1));
        let wrap = -((n as i64 - 1) * stride as i64) as i32;
        let up = _mm_blendv_epi8(_mm_set1_epi32(stride), _mm_set1_epi32(wrap), last);
        Some((_mm_mullo_epi32(i, _mm_set1_epi32(stride)), up, w))
    } else {
        // s.clamp(0, n − 1): below the low end → 0, then above the high end → n − 1.
        let hi = _mm256_set1_pd((n - 1) as i64 as f64);
        let zero = _mm256_setzero_pd();
        let s = _mm256_blendv_pd(s, zero, _mm256_cmp_pd::<_CMP_LT_OQ>(s, zero));
        let s = _mm256_blendv_pd(s, hi, _mm256_cmp_pd::<_CMP_GT_OQ>(s, hi));
        let i0 = _mm_min_epi32(_mm256_cvttpd_epi32(s), _mm_set1_epi32(n32 - 2));
        let w = _mm256_sub_pd(s, _mm256_cvtepi32_pd(i0));
        // i0 ≤ n − 2, so the upper cell is always the next one.
        Some((_mm_mullo_epi32(i0, _mm_set1_epi32(stride)), _mm_set1_epi32(stride), w))
    }
}

/// Fills `out[k]` with `grid.stencil(x[k])` for every `k < out.len()` (`x` has at least
/// as many points), four at a time.
///
/// # Safety
/// The CPU must have AVX2.
#[target_feature(enable = "avx2,avx")]
pub(crate) unsafe fn stencils<P: Points>(grid: &Grid, x: P, out: &mut [Stencil]) {
    let n = out.len();
    assert!(x.len() >= n, "fewer points than stencils");
    let mut k = 0;
    if grid.len() < (1 << 31) {
        while k + 4 <= n {
            let lanes = |a: usize| {
                let v = x.four(k, a);
                _mm256_loadu_pd(v.as_ptr())
            };
            let axes = (axis4(grid, 0, lanes(0)), axis4(grid, 1, lanes(1)), axis4(grid, 2, lanes(2)));
            if let (Some((b0, u0, w0)), Some((b1, u1, w1)), Some((b2, u2, w2))) = axes {
                let base = _mm_add_epi32(_mm_add_epi32(b0, b1), b2);
                let mut bs = [0i32; 4];
                let mut us = [[0i32; 4]; 3];
                let mut ws = [[0.0f64; 4]; 3];
                _mm_storeu_si128(bs.as_mut_ptr().cast(), base);
                for (dst, v) in us.iter_mut().zip([u0, u1, u2]) {
                    _mm_storeu_si128(dst.as_mut_ptr().cast(), v);
                }
                for (dst, v) in ws.iter_mut().zip([w0, w1, w2]) {
                    _mm256_storeu_pd(dst.as_mut_ptr(), v);
                }
                for q in 0..4 {
                    out[k + q] = Stencil {
                        base: bs[q] as u32,
                        up: [us[0][q], us[1][q], us[2][q]],
                        w: [ws[0][q], ws[1][q], ws[2][q]],
                    };
                }
            } else {
                for q in 0..4 {
                    out[k + q] = grid.stencil(x.at(k + q));
                }
            }
            k += 4;
        }
    }
    for q in k..n {
        out[q] = grid.stencil(x.at(q));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    /// The scalar and the vector stencils of `points`, compared field by field (the
    /// weights by their bits, so a NaN or a −0.0 must match too).
    fn compare(grid: &Grid, points: &[DVec3]) {
        let want: Vec<Stencil> = points.iter().map(|&p| grid.stencil(p)).collect();
        let mut got = vec![Stencil::default(); points.len()];
        // SAFETY: checked just before.
        unsafe { stencils(grid, crate::points::PackedPoints(points), &mut got) };
        // The same points one array per component: the same stencils.
        let split: [Vec<f64>; 3] = std::array::from_fn(|a| points.iter().map(|p| p[a]).collect());
        let mut got_split = vec![Stencil::default(); points.len()];
        // SAFETY: as above.
        unsafe { stencils(grid, crate::points::SplitPoints([&split[0], &split[1], &split[2]]), &mut got_split) };
        for (k, (a, b)) in got.iter().zip(&got_split).enumerate() {
            assert!(a.base == b.base && a.up == b.up && a.w.map(f64::to_bits) == b.w.map(f64::to_bits), "point {k}: packed {a:?}, split {b:?}");
        }
        for (k, (a, b)) in want.iter().zip(&got).enumerate() {
            let bits = |s: &Stencil| s.w.map(f64::to_bits);
            assert!(
                a.base == b.base && a.up == b.up && bits(a) == bits(b),
                "point {k} {:?} on {:?}: scalar {a:?}, avx2 {b:?}",
                points[k],
                grid
            );
        }
    }

    /// A small deterministic generator (no dependency for one test).
    struct Lcg(u64);
    impl Lcg {
        fn unit(&mut self) -> f64 {
            self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    #[test]
    fn the_vector_stencils_are_the_scalar_ones_bit_for_bit() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            eprintln!("no AVX2 on this CPU: nothing to compare");
            return;
        }
        let mut rng = Lcg(7);
        for periodic in [[false; 3], [true, true, false], [false, true, true], [true; 3]] {
            for n in [[1, 1, 1], [2, 1, 3], [4, 3, 5], [17, 2, 9], [1, 6, 2]] {
                let grid = Grid { n, lo: DVec3::new(-1.0, 0.25, 2.0), h: DVec3::new(0.5, 0.2, 0.1), periodic };
                let size = grid.hi() - grid.lo;
                let mut points = Vec::new();
                // Inside, a little outside (up to a cell), and up to two periods out.
                for spread in [0.0, 0.1, 1.0] {
                    for _ in 0..400 {
                        let f = DVec3::new(rng.unit(), rng.unit(), rng.unit()) * (1.0 + 2.0 * spread) - DVec3::splat(spread);
                        points.push(grid.lo + f * size);
                    }
                }
                // Exactly on cell centres and faces, the box's corners, and −0.0.
                for c in 0..=2 * n[0] {
                    let t = c as f64 * 0.5;
                    points.push(grid.lo + DVec3::new(t * grid.h.x, t * grid.h.y, t * grid.h.z));
                }
                points.extend([grid.lo, grid.hi(), DVec3::new(-0.0, -0.0, -0.0), DVec3::new(-0.75, 0.35, 2.05)]);
                // Values the 32-bit path cannot take: the scalar fallback must agree.
                points.extend([
                    DVec3::new(f64::NAN, 0.3, 2.1),
                    DVec3::new(0.0, f64::INFINITY, 2.1),
                    DVec3::new(1e12, 0.3, -1e12),
                    DVec3::new(0.0, 0.3, f64::NEG_INFINITY),
                    DVec3::new(-3e9, 0.3, 2.1),
                ]);
                // Every lane position for the odd ones (chunks of four).
                let len = points.len();
                for shift in 0..4 {
                    compare(&grid, &points[shift..len]);
                }
            }
        }
    }
}
