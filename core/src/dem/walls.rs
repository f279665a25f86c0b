//! The grain-wall contact candidates of the grain scene: the grains near enough to a
//! wall at the last neighbour build to touch it before the next one, so that the
//! contact search of each step visits those instead of every grain.

use glam::DVec3;
use rayon::prelude::*;

use crate::geometry::Domain;
use crate::kernel::HotGrains;
use crate::kernel::GRAIN_CHUNK;

/// The grains that may touch a wall before the next neighbour build, in index order, so
/// that the grain-wall contact search each step visits them instead of every grain
/// (it took 6.5 % of the paper-scale step). A grain is a candidate when its position at
/// the last neighbour build lies within r + skin of some wall. Until the next build a
/// grain moves at most half the skin from that position, and the list is made again when
/// a wall has moved a quarter of the skin, so every grain left out stays a quarter skin
/// clear of every wall. The contacts found, and their order, are those of the search
/// over all grains: the bits do not change.
#[derive(Default)]
pub(super) struct WallCandidates {
    /// Candidate grain indices, ascending.
    pub(super) grains: Vec<u32>,
    /// Neighbour build the list belongs to (None: not made yet).
    build: Option<u64>,
    /// Grain count when made.
    count: usize,
    /// Each wall's normal and offset when made.
    walls: Vec<(DVec3, f64)>,
}

impl WallCandidates {
    pub(super) fn refresh(&mut self, walls: &[crate::geometry::Wall], g: &HotGrains, builds: u64, skin: f64, domain: &Domain) {
        let n = g.len();
        let fresh = self.build == Some(builds)
            && self.count == n
            && self.walls.len() == walls.len()
            && walls.iter().zip(&self.walls).all(|(w, (nrm, off))| w.normal == *nrm && (w.offset - off).abs() <= 0.25 * skin);
        if fresh {
            return;
        }
        self.build = Some(builds);
        self.count = n;
        self.walls = walls.iter().map(|w| (w.normal, w.offset)).collect();
        // A wall across a periodic axis, or no usable reference positions: every grain.
        let crosses_periodic = walls.iter().any(|w| (0..3).any(|a| domain.periodic[a] && w.normal[a] != 0.0));
        if crosses_periodic || g.reference.len() != n || !(skin >= 0.0 && skin.is_finite()) {
            self.grains = (0..n as u32).collect();
            return;
        }
        let reference = &g.reference;
        self.grains = (0..n)
            .into_par_iter()
            .with_min_len(GRAIN_CHUNK)
            .filter(|&i| {
                let reach = g.radius[i] + skin;
                let x0 = reference.get(i);
                walls.iter().any(|w| w.distance(x0) < reach)
            })
            .map(|i| i as u32)
            .collect();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Wall;
    use crate::kernel::Vec3s;
    use crate::grains::GrainSet;

    fn hot(g: &GrainSet, reference: &[DVec3]) -> HotGrains {
        let mut h = HotGrains::default();
        h.load(g);
        h.reference = Vec3s::from_dvec3(reference);
        h
    }

    /// Every grain that touches a wall is a candidate, for grains that moved up to half
    /// the skin since the neighbour build and walls that moved up to a quarter skin since
    /// the list was made (the worst cases the step allows); and the list shrinks the
    /// search (most grains of a packing touch no wall).
    #[test]
    fn wall_candidates_hold_every_grain_that_can_touch_a_wall() {
        let mut rng = crate::rng::Rng::new(7);
        let mut g = GrainSet::new();
        for _ in 0..4000 {
            let x = DVec3::new(rng.uniform(), rng.uniform() * 0.2, rng.uniform() * 0.5);
            g.push(x, 0.008 + 0.004 * rng.uniform(), 2600.0);
        }
        let domain = Domain { lo: DVec3::ZERO, hi: DVec3::new(1.0, 0.2, 0.5), periodic: [false, true, false] };
        let skin = 0.004;
        let reference = g.position.clone();
        let h = hot(&g, &reference);
        let mut walls = vec![
            Wall::fixed("x-", DVec3::X, DVec3::ZERO, 0.1),
            Wall::fixed("x+", -DVec3::X, DVec3::new(1.0, 0.0, 0.0), 0.1),
            Wall::fixed("ice", -DVec3::Z, DVec3::new(0.0, 0.0, 0.45), 0.2),
        ];
        let mut c = WallCandidates::default();
        c.refresh(&walls, &h, 3, skin, &domain);
        assert!(c.grains.len() < g.len() / 4, "{} of {} grains are candidates", c.grains.len(), g.len());
        assert!(c.grains.windows(2).all(|w| w[0] < w[1]), "candidates are in index order");
        for trial in 0..20 {
            // Move the walls towards the grains by up to a quarter skin, the grains by up
            // to half a skin in any direction.
            let mut w2 = walls.clone();
            for w in w2.iter_mut() {
                w.offset += 0.25 * skin * rng.uniform();
            }
            let mut moved = g.clone();
            for x in moved.position.iter_mut() {
                let d = DVec3::new(rng.uniform() - 0.5, rng.uniform() - 0.5, rng.uniform() - 0.5);
                *x += d.normalize_or_zero() * 0.5 * skin * rng.uniform();
            }
            c.refresh(&w2, &hot(&moved, &reference), 3, skin, &domain);
            let touching: Vec<u32> = (0..moved.len())
                .filter(|&i| w2.iter().any(|w| moved.radius[i] - w.distance(moved.position[i]) > 0.0))
                .map(|i| i as u32)
                .collect();
            assert!(!touching.is_empty());
            for i in &touching {
                assert!(c.grains.binary_search(i).is_ok(), "trial {trial}: grain {i} touches a wall but is no candidate");
            }
        }
        // A wall moved by more than a quarter skin makes the list again.
        let before = c.grains.len();
        walls[2].offset += 0.02;
        c.refresh(&walls, &h, 3, skin, &domain);
        assert_ne!(c.grains.len(), before, "the list was not made again after the ice wall moved 2 cm");
        // A wall across a periodic axis cannot use the list.
        let across = vec![Wall::fixed("y-", DVec3::Y, DVec3::ZERO, 0.1)];
        c.refresh(&across, &h, 3, skin, &domain);
        assert_eq!(c.grains.len(), g.len());
    }
}
