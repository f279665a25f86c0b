//! The fluid grid: a regular box of cells with the pressure at cell centres, and the
//! cloud-in-cell (trilinear) kernel that moves quantities between grains and cells.

use glam::DVec3;
use serde::{Deserialize, Serialize};

/// [`Grid::links`]: a boundary face.
pub const CLOSED: u32 = u32::MAX;
/// [`Grid::links`]: no neighbour and no boundary (a periodic axis with a single cell).
pub const NONE: u32 = u32::MAX - 1;

/// A regular grid of `n[0] × n[1] × n[2]` cells from `lo` with cell size `h`; axes may
/// be periodic. Cell (i, j, k) has index `i + n0 (j + n1 k)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Grid {
    /// Cells per axis.
    pub n: [usize; 3],
    /// Lower corner, m.
    pub lo: DVec3,
    /// Cell size per axis, m.
    pub h: DVec3,
    /// Periodic axes.
    pub periodic: [bool; 3],
}

/// The eight cells a point's kernel touches and their weights (summing to one), in a
/// compact form: the lowest cell, the index offset to the upper cell along each axis
/// (0 along an axis with one cell) and the upper cell's weight along each axis.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Stencil {
    /// Index of the lower corner cell.
    pub base: u32,
    /// Index offset from the lower to the upper cell along each axis.
    pub up: [i32; 3],
    /// Weight of the upper cell along each axis (the lower gets 1 − w).
    pub w: [f64; 3],
}

impl Stencil {
    /// Calls `f(cell, weight)` for the eight cells.
    #[inline(always)]
    pub fn for_each(&self, mut f: impl FnMut(usize, f64)) {
        let b = self.base as i64;
        let [ux, uy, uz] = [self.up[0] as i64, self.up[1] as i64, self.up[2] as i64];
        let [wx, wy, wz] = self.w;
        for (dz, wk) in [(0, 1.0 - wz), (uz, wz)] {
            for (dy, wj) in [(0, 1.0 - wy), (uy, wy)] {
                let c = b + dz + dy;
                let wjk = wj * wk;
                f(c as usize, (1.0 - wx) * wjk);
                f((c + ux) as usize, wx * wjk);
            }
        }
    }

    /// Adds `v` times this stencil's weights, times `m`, to each of its eight cells of a
    /// four-component field: cell += (w v) · m. With m[0] = 1 the first component gets
    /// w v itself; the products are taken in [`Stencil::for_each`]'s order, so the sums
    /// are those of `for_each(|c, w| cell[c][k] += (w * v) * m[k])`, written so that
    /// each cell update is one four-lane multiply and add.
    #[inline(always)]
    pub fn scatter4(&self, field: &mut [[f64; 4]], v: f64, m: [f64; 4]) {
        let b = self.base as usize;
        let [ux, uy, uz] = [self.up[0] as isize, self.up[1] as isize, self.up[2] as isize];
        let [wx, wy, wz] = self.w;
        #[inline(always)]
        fn add(cell: &mut [f64; 4], wv: f64, m: [f64; 4]) {
            for k in 0..4 {
                cell[k] += wv * m[k];
            }
        }
        for (dz, wk) in [(0, 1.0 - wz), (uz, wz)] {
            for (dy, wj) in [(0, 1.0 - wy), (uy, wy)] {
                let c = b.wrapping_add_signed(dz + dy);
                let wjk = wj * wk;
                add(&mut field[c], ((1.0 - wx) * wjk) * v, m);
                add(&mut field[c.wrapping_add_signed(ux)], (wx * wjk) * v, m);
            }
        }
    }

    /// [`Stencil::gather`] of a vector field stored as four lanes (x, y, z, unused):
    /// the same products and sums, one four-lane multiply and add per cell.
    #[inline(always)]
    pub fn gather4(&self, field: &[[f64; 4]]) -> DVec3 {
        let b = self.base as usize;
        let [ux, uy, uz] = [self.up[0] as isize, self.up[1] as isize, self.up[2] as isize];
        let [wx, wy, wz] = self.w;
        let mut acc = [0.0f64; 4];
        #[inline(always)]
        fn add(acc: &mut [f64; 4], cell: &[f64; 4], w: f64) {
            for k in 0..4 {
                acc[k] += cell[k] * w;
            }
        }
        for (dz, wk) in [(0, 1.0 - wz), (uz, wz)] {
            for (dy, wj) in [(0, 1.0 - wy), (uy, wy)] {
                let c = b.wrapping_add_signed(dz + dy);
                let wjk = wj * wk;
                add(&mut acc, &field[c], (1.0 - wx) * wjk);
                add(&mut acc, &field[c.wrapping_add_signed(ux)], wx * wjk);
            }
        }
        DVec3::new(acc[0], acc[1], acc[2])
    }

    /// The kernel-weighted value of a cell field (trilinear interpolation).
    #[inline(always)]
    pub fn gather<T>(&self, field: &[T]) -> T
    where
        T: Copy + Default + std::ops::Add<Output = T> + std::ops::Mul<f64, Output = T>,
    {
        let mut acc = T::default();
        self.for_each(|c, w| acc = acc + field[c] * w);
        acc
    }
}

impl Grid {
    /// Number of cells.
    #[inline]
    pub fn len(&self) -> usize {
        self.n[0] * self.n[1] * self.n[2]
    }

    /// Whether the grid has no cells.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Index of cell (i, j, k).
    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.n[0] * (j + self.n[1] * k)
    }

    /// Index stride along an axis.
    #[inline]
    pub fn stride(&self, axis: usize) -> usize {
        match axis {
            0 => 1,
            1 => self.n[0],
            _ => self.n[0] * self.n[1],
        }
    }

    /// Coordinates (i, j, k) of a cell index.
    #[inline]
    pub fn coords(&self, c: usize) -> [usize; 3] {
        let i = c % self.n[0];
        let j = (c / self.n[0]) % self.n[1];
        let k = c / (self.n[0] * self.n[1]);
        [i, j, k]
    }

    /// Centre of cell (i, j, k), m.
    #[inline]
    pub fn centre(&self, c: [usize; 3]) -> DVec3 {
        self.lo + DVec3::new(c[0] as f64 + 0.5, c[1] as f64 + 0.5, c[2] as f64 + 0.5) * self.h
    }

    /// Upper corner, m.
    #[inline]
    pub fn hi(&self) -> DVec3 {
        self.lo + DVec3::new(self.n[0] as f64, self.n[1] as f64, self.n[2] as f64) * self.h
    }

    /// Volume of one cell, m³.
    #[inline]
    pub fn cell_volume(&self) -> f64 {
        self.h.x * self.h.y * self.h.z
    }

    /// Area of a cell face normal to `axis`, m².
    #[inline]
    pub fn face_area(&self, axis: usize) -> f64 {
        self.cell_volume() / self.h[axis]
    }

    /// The cloud-in-cell kernel at `x`: the tent of half-width one cell centred on the
    /// point, split over the (up to) eight nearest cell centres. Along a closed axis a
    /// point closer to the face than the first centre gives all its weight to the
    /// boundary cell (the kernel is continuous in `x`, and every point's weights sum to
    /// one); along a periodic axis the kernel wraps.
    #[inline(always)]
    pub fn stencil(&self, x: DVec3) -> Stencil {
        // The three axes written out (a loop over them stayed a loop, with its branches
        // per axis and grain); the same operations per axis, so the same stencil.
        let (b0, u0, w0) = self.stencil_axis(0, x.x);
        let (b1, u1, w1) = self.stencil_axis(1, x.y);
        let (b2, u2, w2) = self.stencil_axis(2, x.z);
        Stencil { base: (b0 + b1 + b2) as u32, up: [u0, u1, u2], w: [w0, w1, w2] }
    }

    /// One axis of [`Grid::stencil`]: the lower cell's index contribution (index times
    /// stride), the offset to the upper cell and the upper cell's weight; (0, 0, 0) along
    /// an axis with one cell.
    #[inline(always)]
    fn stencil_axis(&self, a: usize, xa: f64) -> (i64, i32, f64) {
        let n = self.n[a];
        if n == 1 {
            return (0, 0, 0.0);
        }
        let stride = self.stride(a) as i64;
        let s = (xa - self.lo[a]) / self.h[a] - 0.5;
        let (i0, wa) = if self.periodic[a] {
            // floor without a libm call; positions are wrapped into the box, so the
            // cell index is off by at most one period
            let t = s as i64;
            let f = if (t as f64) > s { t - 1 } else { t };
            // wrapped without an integer division (an idiv per grain and axis was
            // a tenth of the deposit); the modulo only for a point beyond one period
            let n = n as i64;
            let i = if f < 0 { f + n } else if f >= n { f - n } else { f };
            let i = if i < 0 || i >= n { (f % n + n) % n } else { i };
            (i, s - f as f64)
        } else {
            // signed conversions: one instruction each (the unsigned ones take a
            // multi-instruction sequence on x86-64); the same values
            let s = s.clamp(0.0, (n - 1) as i64 as f64);
            let i0 = (s as i64).min(n as i64 - 2);
            (i0, s - i0 as f64)
        };
        let up = if i0 + 1 < n as i64 { stride as i32 } else { -((n as i64 - 1) * stride) as i32 };
        (i0 * stride, up, wa)
    }

    /// Calls `f(cell, weight)` for the eight cells of the kernel at `x`.
    #[inline]
    pub fn for_each_weight(&self, x: DVec3, f: impl FnMut(usize, f64)) {
        self.stencil(x).for_each(f)
    }

    /// Trilinear interpolation of a cell field at `x` (the adjoint of the deposit).
    #[inline]
    pub fn interpolate<T>(&self, field: &[T], x: DVec3) -> T
    where
        T: Copy + Default + std::ops::Add<Output = T> + std::ops::Mul<f64, Output = T>,
    {
        self.stencil(x).gather(field)
    }

    /// For every cell, what lies across each of its six faces (lower x, upper x, lower y,
    /// ..., upper z): the neighbour's index, [`CLOSED`] (a boundary face, where the
    /// fluid boundary condition applies) or [`NONE`] (a periodic axis with one cell).
    pub fn links(&self) -> Vec<[u32; 6]> {
        (0..self.len())
            .map(|c| {
                let mut e = [CLOSED; 6];
                for (d, slot) in e.iter_mut().enumerate() {
                    let axis = d / 2;
                    *slot = match self.neighbour(c, axis, d % 2 == 1) {
                        Some(nb) => nb as u32,
                        None if self.periodic[axis] => NONE,
                        None => CLOSED,
                    };
                }
                e
            })
            .collect()
    }

    /// Neighbour of cell `c` across its lower (`upper = false`) or upper face along
    /// `axis`, wrapping along periodic axes; None at a closed boundary (or when a
    /// periodic axis has a single cell).
    #[inline]
    pub fn neighbour(&self, c: usize, axis: usize, upper: bool) -> Option<usize> {
        let n = self.n[axis];
        let s = self.stride(axis);
        let i = self.coords(c)[axis];
        if upper {
            if i + 1 < n {
                Some(c + s)
            } else if self.periodic[axis] && n > 1 {
                Some(c - (n - 1) * s)
            } else {
                None
            }
        } else if i > 0 {
            Some(c - s)
        } else if self.periodic[axis] && n > 1 {
            Some(c + (n - 1) * s)
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(periodic: [bool; 3]) -> Grid {
        Grid { n: [4, 3, 5], lo: DVec3::new(-1.0, 0.0, 2.0), h: DVec3::new(0.5, 0.2, 0.1), periodic }
    }

    #[test]
    fn weights_sum_to_one_and_interpolate_linear_fields_exactly_inside() {
        for periodic in [[false; 3], [true, false, true]] {
            let g = grid(periodic);
            let mut field = vec![0.0; g.len()];
            for (c, v) in field.iter_mut().enumerate() {
                let x = g.centre(g.coords(c));
                *v = 2.0 * x.x - 3.0 * x.y + 0.5 * x.z;
            }
            for t in 0..50 {
                let f = t as f64 / 50.0;
                let x = g.lo + (g.hi() - g.lo) * DVec3::new(f, (f * 7.0).fract(), (f * 13.0).fract());
                let mut sum = 0.0;
                g.for_each_weight(x, |_, w| {
                    assert!(w >= -1e-15);
                    sum += w
                });
                assert!((sum - 1.0).abs() < 1e-14);
                // Between the outermost centres, the kernel reproduces a linear field.
                let inside = (0..3).all(|a| {
                    let s = (x[a] - g.lo[a]) / g.h[a];
                    s >= 0.5 && s <= g.n[a] as f64 - 0.5
                });
                if inside && periodic == [false; 3] {
                    let want = 2.0 * x.x - 3.0 * x.y + 0.5 * x.z;
                    assert!((g.interpolate(&field, x) - want).abs() < 1e-12);
                }
            }
        }
    }

    #[test]
    fn neighbours_wrap_only_along_periodic_axes() {
        let g = grid([true, false, false]);
        let c = g.index(3, 0, 4);
        assert_eq!(g.neighbour(c, 0, true), Some(g.index(0, 0, 4)));
        assert_eq!(g.neighbour(g.index(0, 1, 1), 0, false), Some(g.index(3, 1, 1)));
        assert_eq!(g.neighbour(c, 1, false), None);
        assert_eq!(g.neighbour(c, 2, true), None);
        assert_eq!(g.neighbour(c, 2, false), Some(g.index(3, 0, 3)));
    }
}
