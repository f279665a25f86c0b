//! The active pairs: the part of the Verlet list that can touch before the grains have
//! moved a given distance, so that the steps between two looks run the contact law on
//! it alone.
//!
//! A Verlet list holds every pair within the skin. In a settled bed about half of them
//! touch (115,150 of 224,439 in the benchmark box); most of the others are a gap of
//! more than a fiftieth of a radius apart (about 31 % of the list) and cannot close it
//! in the next hundreds of steps. The law computes such a pair's result as exact zeros
//! (force, torques) and writes its spring back as `+0.0`; adding a zero onto a sum that
//! starts at `+0.0` changes no bit. So leaving those pairs out until a grain may have
//! closed the gap gives the same bits as computing them: the full list stays the
//! reference (checkpoints, rebuilds, sampled steps), this is an accelerator over it.
//!
//! A pair is left out when its gap exceeds [`MARGIN_RADII`] × the smallest radius and
//! its spring is exactly `+0.0` in every component. From then on the scene subtracts
//! each step's largest move of any grain (in m, a bound on every grain's move) from a
//! budget of half that gap: while it stays non-negative no two grains have closed the
//! gap between them, so no left-out pair touches. When it runs out, when the list is
//! rebuilt or the grains are reloaded, and on every sampled step (whose per-pair normal
//! forces and overlaps index the full list), the springs of the active pairs go back
//! into the full list and the next unsampled step filters it again.

use crate::geometry::Domain;
use crate::kernel::{HotGrains, HotPairs, Vec3s};

/// Whether the scene runs on active pairs, and which.
#[derive(Debug, Default)]
pub(crate) enum Active {
    /// The full list (no filter yet, or a sampled step).
    #[default]
    Full,
    /// Filtering did not pay for the build numbered here (too few pairs to leave out):
    /// the full list until the next build.
    Declined(u64),
    /// The active pairs.
    On(ActivePairs),
}

impl super::DemScene {
    /// Puts the active pairs' springs back into the full list (before anything reads or
    /// changes it: a rebuild, a removal, a reload, a sampled step).
    pub(super) fn use_full_list(&mut self) {
        if let Active::On(a) = std::mem::take(&mut self.active) {
            a.restore(&mut self.pairs);
        }
    }

    /// Chooses the list for this step's passes: the full one when the law has forces
    /// across a gap or the active pairs are off; otherwise the active pairs, filtered
    /// anew after a build or when their budget ran out. A sampled step runs on them
    /// too: its per-grain contact-force sums and its count of touching pairs are the
    /// same without the pairs that are apart.
    pub(super) fn choose_pairs(&mut self) {
        let stale = match &self.active {
            Active::On(a) => a.builds != self.pairs.builds || !(a.budget >= 0.0),
            Active::Declined(b) => *b != self.pairs.builds,
            Active::Full => false,
        };
        if stale || !self.active_pairs {
            self.use_full_list();
        }
        if self.active_pairs && matches!(self.active, Active::Full) && self.contact.zero_when_apart() {
            self.active = match ActivePairs::filter(&mut self.pairs, &self.grains, &self.world.domain) {
                Some(a) => {
                    self.last_active_count = a.len();
                    Active::On(a)
                }
                None => Active::Declined(self.pairs.builds),
            };
        }
    }

    /// Takes a step's largest move (in radii) off the active pairs' budget.
    pub(super) fn spend_budget(&mut self, max_move_radii: f64) {
        if let Active::On(a) = &mut self.active {
            a.budget -= max_move_radii * a.max_radius;
        }
    }
}

/// The gap (in units of the smallest radius) beyond which a pair with a zero spring is
/// left out of the active pairs. A larger margin keeps more pairs and filters less
/// often; in the settled benchmark box 0.02 keeps 72 % of the list.
pub const MARGIN_RADII: f64 = 0.02;

/// Filter only lists in which at least this fraction of the pairs could be left out
/// (below it the filtering and the second set of row indices do not pay).
const MIN_LEFT_OUT: f64 = 0.05;

/// The active pairs of one build of the full list.
#[derive(Debug)]
pub(crate) struct ActivePairs {
    /// The pairs that may touch, in the full list's order (a subsequence), with their
    /// springs (the live ones while this set is in use), rows, reach and sums.
    pub pairs: HotPairs,
    /// The full list's index of each active pair.
    index: Vec<u32>,
    /// The full list's build count this set was filtered from.
    pub builds: u64,
    /// How far (m) any grain may still move before a left-out pair could touch.
    pub budget: f64,
    /// The largest radius (m): a step's largest move in radii times it bounds every
    /// grain's move in m.
    pub max_radius: f64,
}

impl ActivePairs {
    /// Filters `full` for the grains `g` (positions now): keeps every pair that is
    /// within the margin or has a spring. None when too few pairs would be left out,
    /// when the list does not match the grains, or for fewer than two grains. The full
    /// list's per-grain sums move to the active set (the fused step needs one set).
    pub fn filter(full: &mut HotPairs, g: &HotGrains, domain: &Domain) -> Option<Self> {
        let n = g.len();
        if n < 2 || full.row.len() != n + 1 || full.history.len() != full.len() || full.is_empty() {
            return None;
        }
        let min_r = g.radius.iter().copied().fold(f64::INFINITY, f64::min);
        let max_radius = g.radius.iter().copied().fold(0.0f64, f64::max);
        let margin = MARGIN_RADII * min_r;
        if !(margin > 0.0 && max_radius.is_finite()) {
            return None;
        }
        let [px, py, pz] = g.position.slices();
        let [hx, hy, hz] = full.history.slices();
        let r = &g.radius;
        let reach_sq = |a: usize, b: usize| {
            let e = r[a] + r[b] + margin;
            e * e
        };
        let keep: Vec<u32> = (0..full.len() as u32)
            .filter(|&k| {
                let k = k as usize;
                let (a, b) = (full.i[k] as usize, full.j[k] as usize);
                let spring_zero = hx[k].to_bits() == 0 && hy[k].to_bits() == 0 && hz[k].to_bits() == 0;
                if !spring_zero {
                    return true;
                }
                let d = domain.min_image(glam::DVec3::new(px[b] - px[a], py[b] - py[a], pz[b] - pz[a]));
                // Not `>=`: a NaN distance keeps the pair (the law then reports it).
                !(d.length_squared() > reach_sq(a, b))
            })
            .collect();
        if (full.len() - keep.len()) as f64 <= MIN_LEFT_OUT * full.len() as f64 {
            return None;
        }
        let pick = |v: &[u32]| keep.iter().map(|&k| v[k as usize]).collect::<Vec<u32>>();
        let pickf = |v: &[f64]| keep.iter().map(|&k| v[k as usize]).collect::<Vec<f64>>();
        let mut pairs = HotPairs {
            i: pick(&full.i),
            j: pick(&full.j),
            history: Vec3s { x: pickf(hx), y: pickf(hy), z: pickf(hz) },
            skin: full.skin,
            builds: full.builds,
            ..Default::default()
        };
        pairs.index(n);
        pairs.sums = std::mem::take(&mut full.sums);
        // Half the margin per grain, less a tenth for the rounding of the bound.
        Some(Self { pairs, index: keep, builds: full.builds, budget: 0.45 * margin, max_radius })
    }

    /// Writes the active pairs' springs back into `full` (the list they were filtered
    /// from), and their last sampled normal forces and overlaps (0 for the pairs left
    /// out, which are apart), and gives back the per-grain sums.
    pub fn restore(self, full: &mut HotPairs) {
        debug_assert_eq!(self.builds, full.builds, "active pairs of another build");
        let h = &self.pairs.history;
        for (q, &k) in self.index.iter().enumerate() {
            let k = k as usize;
            full.history.x[k] = h.x[q];
            full.history.y[k] = h.y[q];
            full.history.z[k] = h.z[q];
        }
        let sampled = self.pairs.overlap.len() == self.len() && self.pairs.normal_force.len() == self.len();
        full.normal_force.clear();
        full.overlap.clear();
        if sampled {
            full.normal_force.resize(full.len(), 0.0);
            full.overlap.resize(full.len(), 0.0);
            for (q, &k) in self.index.iter().enumerate() {
                full.normal_force[k as usize] = self.pairs.normal_force[q];
                full.overlap[k as usize] = self.pairs.overlap[q];
            }
        }
        if full.sums.is_empty() {
            full.sums = self.pairs.sums;
        }
    }

    /// The springs of the full list as they are now: `full`'s, with the active pairs'
    /// live springs over them.
    pub fn merged_history(&self, full: &HotPairs) -> Vec3s {
        let mut h = full.history.clone();
        for (q, &k) in self.index.iter().enumerate() {
            h.set(k as usize, self.pairs.history.get(q));
        }
        h
    }

    /// Number of active pairs.
    pub fn len(&self) -> usize {
        self.pairs.len()
    }

    /// The overlaps of the last sampled step that ran on these pairs, m (empty when the
    /// last step was not sampled).
    pub fn overlaps(&self) -> &[f64] {
        &self.pairs.overlap
    }
}
