//! Neighbour search: a cell grid with a Verlet skin, and the half pair list
//! ([`NeighborList`]) that keeps each contact's tangential history across rebuilds.
//!
//! On a rebuild, grains are (optionally) sorted into cell order so that neighbours sit
//! close in memory, candidate pairs `i < j` closer than `r_i + r_j + skin` are listed in a
//! fixed order (by `i`, then `j`), and the tangential spring of every pair that already
//! existed is carried over by grain identity. A per-grain incidence list (CSR) lets the
//! pair forces be gathered onto grains in a fixed order, so the sums — and therefore the
//! trajectories — do not depend on the number of threads.
//!
//! The list is rebuilt when some grain has moved more than half the skin since the last
//! build (the classic Verlet criterion), never on a fixed schedule.

use std::collections::HashMap;

use glam::DVec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::geometry::Domain;
use crate::grains::GrainSet;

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
    pub(crate) fn new(domain: &Domain, min_cell: f64) -> Self {
        let size = domain.size();
        let mut dims = [1usize; 3];
        let mut cell = DVec3::ZERO;
        for a in 0..3 {
            let n = ((size[a] / min_cell).floor() as usize).clamp(1, 4096);
            // A periodic axis needs at least three cells so that the 27-cell stencil does
            // not visit the same neighbour cell twice.
            let n = if domain.periodic[a] && n < 3 { 1 } else { n };
            dims[a] = n;
            cell[a] = size[a] / n as f64;
        }
        let order = match std::env::var("ESKER_CELL_ORDER").as_deref() {
            Ok("longest") => {
                let mut axes = [0usize, 1, 2];
                axes.sort_by(|&a, &b| size[b].partial_cmp(&size[a]).unwrap_or(std::cmp::Ordering::Equal));
                axes
            }
            _ => [2, 1, 0],
        };
        Self { lo: domain.lo, cell, dims, periodic: domain.periodic, order }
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

    /// Largest squared displacement of any grain since the last build, m².
    pub fn max_drift_sq(&self, grains: &GrainSet, domain: &Domain) -> f64 {
        if self.reference.len() != grains.len() {
            return f64::INFINITY;
        }
        grains
            .position
            .par_iter()
            .zip(self.reference.par_iter())
            .with_min_len(crate::kernel::GRAIN_CHUNK)
            .map(|(x, r)| domain.min_image(*x - *r).length_squared())
            .reduce(|| 0.0, f64::max)
    }

    /// Whether the skin criterion asks for a rebuild.
    pub fn needs_rebuild(&self, grains: &GrainSet, domain: &Domain) -> bool {
        let half = 0.5 * self.skin;
        self.max_drift_sq(grains, domain) > half * half
    }

    /// Rebuilds the list; when `reorder` is set, first sorts grains into cell order
    /// (permuting every per-grain array). Tangential histories are carried over by
    /// grain identity.
    pub fn rebuild(&mut self, grains: &mut GrainSet, domain: &Domain, reorder: bool) {
        let n = grains.len();
        let r_max = grains.radius.iter().cloned().fold(0.0, f64::max);
        let cutoff = 2.0 * r_max + self.skin;
        let grid = CellGrid::new(domain, cutoff);

        // Old histories keyed by grain identity (lower id first, history as seen from it).
        let mut old: HashMap<(u32, u32), DVec3> = HashMap::with_capacity(self.pairs.len());
        for (p, h) in self.pairs.iter().zip(&self.history) {
            if *h != DVec3::ZERO {
                let (a, b) = (grains.id[p.i as usize], grains.id[p.j as usize]);
                if a < b {
                    old.insert((a, b), *h);
                } else {
                    old.insert((b, a), -*h);
                }
            }
        }

        let cell_of: Vec<usize> = grains.position.par_iter().map(|x| grid.index(grid.coord(*x))).collect();
        if reorder {
            let mut perm: Vec<u32> = (0..n as u32).collect();
            perm.sort_by_key(|&k| (cell_of[k as usize], grains.id[k as usize]));
            if perm.iter().enumerate().any(|(k, &p)| k as u32 != p) {
                grains.permute(&perm);
            }
        }
        let cell_of: Vec<usize> = if reorder {
            grains.position.par_iter().map(|x| grid.index(grid.coord(*x))).collect()
        } else {
            cell_of
        };

        // Grains per cell (counting sort; indices stay ascending within a cell).
        let ncell = grid.count();
        let mut start = vec![0u32; ncell + 1];
        for &c in &cell_of {
            start[c + 1] += 1;
        }
        for c in 0..ncell {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut members = vec![0u32; n];
        for (k, &c) in cell_of.iter().enumerate() {
            members[fill[c] as usize] = k as u32;
            fill[c] += 1;
        }

        let pos = &grains.position;
        let rad = &grains.radius;
        let skin = self.skin;
        let per_grain: Vec<Vec<u32>> = (0..n)
            .into_par_iter()
            .with_min_len(256)
            .map_init(Vec::new, |stencil, i| {
                let c = grid.coord(pos[i]);
                grid.stencil(c, stencil);
                let mut js = Vec::new();
                for &cell in stencil.iter() {
                    for &j in &members[start[cell] as usize..start[cell + 1] as usize] {
                        if (j as usize) <= i {
                            continue;
                        }
                        let d = domain.min_image(pos[j as usize] - pos[i]);
                        let reach = rad[i] + rad[j as usize] + skin;
                        if d.length_squared() < reach * reach {
                            js.push(j);
                        }
                    }
                }
                js.sort_unstable();
                js
            })
            .collect();

        self.pairs.clear();
        for (i, js) in per_grain.iter().enumerate() {
            self.pairs.extend(js.iter().map(|&j| Pair { i: i as u32, j }));
        }
        self.history = self
            .pairs
            .iter()
            .map(|p| {
                let (a, b) = (grains.id[p.i as usize], grains.id[p.j as usize]);
                if a < b {
                    old.get(&(a, b)).copied().unwrap_or(DVec3::ZERO)
                } else {
                    -old.get(&(b, a)).copied().unwrap_or(DVec3::ZERO)
                }
            })
            .collect();

        // Incidence (CSR) in pair order.
        let mut counts = vec![0u32; n + 1];
        for p in &self.pairs {
            counts[p.i as usize + 1] += 1;
            counts[p.j as usize + 1] += 1;
        }
        for k in 0..n {
            counts[k + 1] += counts[k];
        }
        let mut fill = counts.clone();
        let mut incidence = vec![0u32; 2 * self.pairs.len()];
        for (k, p) in self.pairs.iter().enumerate() {
            incidence[fill[p.i as usize] as usize] = k as u32;
            fill[p.i as usize] += 1;
            incidence[fill[p.j as usize] as usize] = k as u32 | AS_J;
            fill[p.j as usize] += 1;
        }
        self.offsets = counts;
        self.incidence = incidence;
        self.reference = grains.position.clone();
        self.builds += 1;
    }
}
