//! Neighbour-list builds on the kernel's arrays: cell order, the half pair list and the
//! tangential springs carried over by grain identity.
//!
//! On a build, grains are (optionally) sorted into cell order so that neighbours sit
//! close in memory, candidate pairs `i < j` closer than `r_i + r_j + skin` are listed in
//! a fixed order (by `i`, then `j`), and the spring of every pair that already existed
//! is carried over by grain identity (see [`crate::neighbors`] for the cell grid).
//!
//! **Pairs of two fixed grains are left out.** A grain with [`GrainFlags::FIXED`] never
//! moves or turns (the grain update zeroes its acceleration, velocity and spin), so the
//! force between two of them acts on nothing that moves; listing it would only cost its
//! memory and its law call every step. A free grain's sums gather its own pairs in pair
//! order, and leaving other pairs out keeps that order, so every free grain gets the same
//! bits as with the pairs listed. What does change is what the per-grain outputs of the
//! fixed grains hold: their sampled force, torque and normal-force sum (and the contact
//! pressure made from it) count their contacts with free grains and walls only, and the
//! pair observables (`contacts`, `max_overlap`) no longer see contacts between two fixed
//! grains. A grain's pairs follow its flag at each build: when a stage start changes
//! which grains are fixed, [`super::HotGrains::load`] drops the reference positions, so
//! the scene builds the list again before the next step (a grain set free gets its pairs
//! with fixed grains back, with a zero spring: a pair of two fixed grains keeps none).

use std::collections::HashMap;

use glam::DVec3;
use rayon::prelude::*;

use super::{HotGrains, HotPairs, Vec3s};
use crate::geometry::Domain;
use crate::grains::GrainFlags;
use crate::neighbors::{CellGrid, CellOrder};

/// Rebuilds `pairs` for `grains`, leaving out the pairs whose two grains are both
/// [`GrainFlags::FIXED`] (see the module docs); when `reorder` is set, first sorts the
/// grains into cell order (`order`). Returns the permutation applied (new index `k` holds old grain `perm[k]`)
/// when the grains were reordered.
pub fn rebuild(
    grains: &mut HotGrains,
    pairs: &mut HotPairs,
    domain: &Domain,
    reorder: bool,
    order: CellOrder,
) -> Option<Vec<u32>> {
    let n = grains.len();
    let r_max = grains.radius.iter().cloned().fold(0.0, f64::max);
    let skin = pairs.skin;
    let cutoff = 2.0 * r_max + skin;
    let grid = CellGrid::new(domain, cutoff, order, n);
    let old = springs_by_identity(grains, pairs);

    let cell_index = |g: &HotGrains| -> Vec<usize> {
        (0..n).into_par_iter().with_min_len(super::GRAIN_CHUNK).map(|k| grid.index(grid.coord(g.position.get(k)))).collect()
    };
    let mut cell_of = cell_index(grains);
    let mut applied = None;
    if reorder {
        let mut perm: Vec<u32> = (0..n as u32).collect();
        perm.sort_by_key(|&k| (cell_of[k as usize], grains.id[k as usize]));
        if perm.iter().enumerate().any(|(k, &p)| k as u32 != p) {
            grains.permute(&perm);
            cell_of = cell_index(grains);
            applied = Some(perm);
        }
    }

    let (start, members) = cell_members(&cell_of, grid.count());
    let per_grain = candidates(grains, domain, &grid, &start, &members, skin);
    let total: usize = per_grain.iter().map(Vec::len).sum();
    pairs.i.clear();
    pairs.j.clear();
    pairs.i.reserve(total);
    pairs.j.reserve(total);
    for (i, js) in per_grain.iter().enumerate() {
        pairs.i.extend(std::iter::repeat_n(i as u32, js.len()));
        pairs.j.extend_from_slice(js);
    }
    let mut history = Vec3s::zeros(total);
    for k in 0..total {
        let (a, b) = (grains.id[pairs.i[k] as usize], grains.id[pairs.j[k] as usize]);
        let h = if a < b {
            old.get(&(a, b)).copied().unwrap_or(DVec3::ZERO)
        } else {
            -old.get(&(b, a)).copied().unwrap_or(DVec3::ZERO)
        };
        history.set(k, h);
    }
    pairs.history = history;
    pairs.index(n);
    grains.reference = grains.position.clone();
    pairs.builds += 1;
    applied
}

/// The springs of the current list keyed by grain identity (lower id first, the spring
/// as seen from it); zero springs are left out.
fn springs_by_identity(grains: &HotGrains, pairs: &HotPairs) -> HashMap<(u32, u32), DVec3> {
    let mut old: HashMap<(u32, u32), DVec3> = HashMap::with_capacity(pairs.len());
    for k in 0..pairs.len() {
        let h = pairs.history.get(k);
        if h != DVec3::ZERO {
            let (a, b) = (grains.id[pairs.i[k] as usize], grains.id[pairs.j[k] as usize]);
            if a < b {
                old.insert((a, b), h);
            } else {
                old.insert((b, a), -h);
            }
        }
    }
    old
}

/// Grains per cell by a counting sort: `members[start[c]..start[c + 1]]` are the grains
/// of cell `c`, indices ascending within a cell.
fn cell_members(cell_of: &[usize], ncell: usize) -> (Vec<u32>, Vec<u32>) {
    let mut start = vec![0u32; ncell + 1];
    for &c in cell_of {
        start[c + 1] += 1;
    }
    for c in 0..ncell {
        start[c + 1] += start[c];
    }
    let mut fill = start.clone();
    let mut members = vec![0u32; cell_of.len()];
    for (k, &c) in cell_of.iter().enumerate() {
        members[fill[c] as usize] = k as u32;
        fill[c] += 1;
    }
    (start, members)
}

/// For each grain i, the grains j > i closer than r_i + r_j + `skin` (ascending), from
/// the cells of its stencil; pairs of two fixed grains are left out.
fn candidates(
    grains: &HotGrains,
    domain: &Domain,
    grid: &CellGrid,
    start: &[u32],
    members: &[u32],
    skin: f64,
) -> Vec<Vec<u32>> {
    let pos = &grains.position;
    let rad = &grains.radius;
    let fixed = |k: usize| grains.flags[k] & GrainFlags::FIXED != 0;
    (0..grains.len())
        .into_par_iter()
        .with_min_len(256)
        .map_init(Vec::new, |stencil, i| {
            let xi = pos.get(i);
            let c = grid.coord(xi);
            grid.stencil(c, stencil);
            let fixed_i = fixed(i);
            let mut js = Vec::new();
            for &cell in stencil.iter() {
                for &j in &members[start[cell] as usize..start[cell + 1] as usize] {
                    if (j as usize) <= i || (fixed_i && fixed(j as usize)) {
                        continue;
                    }
                    let d = domain.min_image(pos.get(j as usize) - xi);
                    let reach = rad[i] + rad[j as usize] + skin;
                    if d.length_squared() < reach * reach {
                        js.push(j);
                    }
                }
            }
            js.sort_unstable();
            js
        })
        .collect()
}
