//! Neighbour search: the cell grid with its memory order ([`CellOrder`]), and the half
//! pair list in the form checkpoints store ([`NeighborList`]).
//!
//! The builds themselves run on the DEM kernel's arrays ([`crate::kernel::build`]):
//! grains are (optionally) sorted into cell order so that neighbours sit close in
//! memory, candidate pairs `i < j` closer than `r_i + r_j + skin` are listed in a fixed
//! order (by `i`, then `j`), and the tangential spring of every pair that already existed
//! is carried over by grain identity. The list is rebuilt when some grain has moved more
//! than half the skin since the last build (the classic Verlet criterion), never on a
//! fixed schedule.

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::geometry::Domain;

/// One candidate contact between grains `i < j` (current indices).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Pair {
    /// First grain (lower index).
    pub i: u32,
    /// Second grain.
    pub j: u32,
}

/// The half pair list with tangential histories and the per-grain incidence (CSR).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct NeighborList {
    /// Candidate pairs, sorted by `(i, j)`.
    pub pairs: Vec<Pair>,
    /// Tangential spring δ_t of each pair (as seen from grain `i`), m.
    pub history: Vec<DVec3>,
    /// CSR offsets into `incidence`, one more than the grain count.
    pub offsets: Vec<u32>,
    /// For each grain, the pairs it is in, in pair order; the top bit set means the grain
    /// is the pair's `j`.
    pub incidence: Vec<u32>,
    /// Grain positions at the last build (to test the skin criterion), m.
    pub reference: Vec<DVec3>,
    /// Verlet skin, m.
    pub skin: f64,
    /// Number of builds so far.
    pub builds: u64,
}

/// The top bit of an incidence entry: the grain is the pair's `j`.
pub const AS_J: u32 = 1 << 31;

/// The order of the cells (and so of the grains, when they are reordered) in memory.
///
/// A grain's pairs reach about one layer of cells along the slowest axis back and
/// forth in memory; with the longest non-periodic axis slowest that layer is the
/// smallest, so the pairs' grains and results stay in cache (on the paper's
/// 3.0 × 0.15 × 0.9 m channel, x slowest instead of z: 12 % faster on one thread, 22 % on
/// two, AMD EPYC Zen 3). Both orders give the same physics; their bits differ in the
/// last places (forces are summed in another order).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum CellOrder {
    /// The longest non-periodic axis slowest, the shortest fastest (periodic axes after
    /// the non-periodic ones).
    #[default]
    LongestSlowest,
    /// z slowest, then y, x fastest: the order of esker's earlier releases (their bits).
    ZSlowest,
}

impl CellOrder {
    /// Axes from slowest to fastest for a box of `size` with `periodic` axes.
    pub fn axes(self, size: DVec3, periodic: [bool; 3]) -> [usize; 3] {
        match self {
            CellOrder::ZSlowest => [2, 1, 0],
            CellOrder::LongestSlowest => {
                let mut axes = [0usize, 1, 2];
                // Non-periodic before periodic, then longer before shorter; ties keep
                // z, y, x.
                axes.sort_by(|&a, &b| {
                    periodic[a].cmp(&periodic[b]).then(size[b].total_cmp(&size[a])).then(b.cmp(&a))
                });
                axes
            }
        }
    }
}

/// The most cells the contact grid of `grains` grains has: 16 per grain, at least 2^20
/// (a sparse scene in a huge box gets wider cells, not a grid beyond memory).
pub fn max_contact_cells(grains: usize) -> usize {
    grains.saturating_mul(16).max(1 << 20)
}

/// Cell grid over the domain.
pub(crate) struct CellGrid {
    lo: DVec3,
    cell: DVec3,
    dims: [usize; 3],
    periodic: [bool; 3],
    /// Axes from slowest to fastest in the cell index.
    order: [usize; 3],
}

impl CellGrid {
    /// A grid of cells at least `min_cell` wide, and no more than
    /// [`CellGrid::max_cells`] of them for `grains` grains (a sparse scene in a huge box
    /// gets wider cells instead of a grid that does not fit in memory).
    pub(crate) fn new(domain: &Domain, min_cell: f64, order: CellOrder, grains: usize) -> Self {
        let size = domain.size();
        let mut dims = [1usize; 3];
        let mut cell = DVec3::ZERO;
        let mut min_cell = min_cell;
        let count = |c: f64| (0..3).map(|a| ((size[a] / c).floor() as f64).clamp(1.0, 4096.0)).product::<f64>();
        while count(min_cell) > Self::max_cells(grains) as f64 {
            min_cell *= 1.25;
        }
        for a in 0..3 {
            let n = ((size[a] / min_cell).floor() as usize).clamp(1, 4096);
            // A periodic axis needs at least three cells so that the 27-cell stencil does
            // not visit the same neighbour cell twice.
            let n = if domain.periodic[a] && n < 3 { 1 } else { n };
            dims[a] = n;
            cell[a] = size[a] / n as f64;
        }
        let order = order.axes(size, domain.periodic);
        Self { lo: domain.lo, cell, dims, periodic: domain.periodic, order }
    }

    /// The most cells a grid for `grains` grains may have ([`max_contact_cells`]).
    pub(crate) fn max_cells(grains: usize) -> usize {
        max_contact_cells(grains)
    }

    #[inline]
    pub(crate) fn coord(&self, x: DVec3) -> [usize; 3] {
        let mut c = [0usize; 3];
        for a in 0..3 {
            let k = ((x[a] - self.lo[a]) / self.cell[a]).floor();
            c[a] = if k < 0.0 { 0 } else { (k as usize).min(self.dims[a] - 1) };
        }
        c
    }

    #[inline]
    pub(crate) fn index(&self, c: [usize; 3]) -> usize {
        let [a, b, f] = self.order;
        (c[a] * self.dims[b] + c[b]) * self.dims[f] + c[f]
    }

    pub(crate) fn count(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }

    /// Neighbour cell indices of `c` (itself included), without duplicates.
    pub(crate) fn stencil(&self, c: [usize; 3], out: &mut Vec<usize>) {
        out.clear();
        let mut range = [[0i64; 3]; 3];
        let mut lens = [0usize; 3];
        for a in 0..3 {
            let n = self.dims[a] as i64;
            let mut k = 0;
            for d in -1i64..=1 {
                let v = c[a] as i64 + d;
                let v = if self.periodic[a] && n >= 3 {
                    v.rem_euclid(n)
                } else if v < 0 || v >= n {
                    continue;
                } else {
                    v
                };
                range[a][k] = v;
                k += 1;
            }
            lens[a] = k;
        }
        for z in 0..lens[2] {
            for y in 0..lens[1] {
                for x in 0..lens[0] {
                    out.push(self.index([range[0][x] as usize, range[1][y] as usize, range[2][z] as usize]));
                }
            }
        }
    }
}

impl NeighborList {
    /// An empty list with the given skin (m).
    pub fn new(skin: f64) -> Self {
        Self { skin, ..Default::default() }
    }
}
