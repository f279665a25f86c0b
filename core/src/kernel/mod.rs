//! The DEM kernel: the hot state of the grain step in arrays of its own, and the step's
//! sweeps over them.
//!
//! The grain step is memory-bound at paper scale (58,000 grains do not fit in cache), so
//! its speed is the number of bytes it moves. The kernel therefore keeps what the step
//! reads and writes every step in one `Vec<f64>` per vector component ([`Vec3s`]) and
//! nothing else beside it:
//!
//! - [`HotGrains`]: position, velocity, angular velocity, the previous step's linear and
//!   angular accelerations (the Taylor jerk), the stage displacement, the position at
//!   the last neighbour build, radius, 1/m, 1/I and the constraint flags;
//! - [`HotPairs`]: the half pair list `(i, j)` in cell order (without the pairs of two
//!   fixed grains, which act on nothing that moves: [`build`]), each pair's tangential
//!   spring, the row starts of each grain's pairs as `i` and the list of its pairs as
//!   `j`, and per grain the sums (force, torque, normal-force sum: one 64-byte line) that
//!   the fused step adds the pair results onto; the normal force and overlap per pair
//!   only on sampled steps. The per-pair result (force on `i`, torques on `i` and `j`,
//!   one array per component: [`ResultArrays`]) lives only in a per-thread scratch of one
//!   block's rows (the two-pass reference keeps one per pair).
//!
//! [`crate::grains::GrainSet`] (in [`crate::plugin::World`]) is the view that modules,
//! observers, writers and checkpoints see. The scene brings it up to date when someone
//! looks (after each [`crate::model::Model::advance`], before a stage starts, around the
//! per-step hooks of the modules that ask for it), not every step; files keep their
//! format.
//!
//! A step is two parallel passes ([`crate::dem`] drives them):
//! 1. pairs, in fixed blocks of [`PAIR_CHUNK`], through the contact law's block call
//!    ([`pairs`]: vectorised with gathers on the per-component arrays);
//! 2. grains, in fixed blocks of [`GRAIN_CHUNK`] ([`sweep`]): start from the wall
//!    contacts (or the modules' forces), gather the pair results in a fixed order (its
//!    pairs as `j`, then its row as `i`: the pair order), add gravity, take the
//!    accelerations under the flags and make the third-order Taylor update (Kruggel-Emden
//!    et al. 2008); the pass also returns the largest move and, when asked
//!    ([`sweep::SweepParams::drift`]), the largest drift since the last build.
//!
//! Both passes write disjoint outputs and reduce only by maxima, so the bits do not
//! depend on the thread count, and the arithmetic is that of the earlier one-record-per-
//! grain step operation for operation, so they are the same bits as before as well.

pub mod build;
pub mod pairs;
pub(crate) mod scatter;
pub mod step;
pub mod sweep;
pub(crate) mod update;

use glam::DVec3;
use rayon::prelude::*;

use crate::geometry::Domain;
use crate::grains::GrainSet;
use crate::neighbors::{NeighborList, Pair, AS_J};
use crate::plugin::{GrainArrays, PairResults};

/// Pairs per contact-law call (and per parallel task of the pair pass).
pub const PAIR_CHUNK: usize = 1024;
/// Grains per parallel task in per-grain sweeps (fixed, so reductions do not depend on
/// the thread count).
pub const GRAIN_CHUNK: usize = 512;

/// A vector quantity per grain or per pair, one array per component.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Vec3s {
    /// x components.
    pub x: Vec<f64>,
    /// y components.
    pub y: Vec<f64>,
    /// z components.
    pub z: Vec<f64>,
}

impl Vec3s {
    /// `n` zero vectors.
    pub fn zeros(n: usize) -> Self {
        Self { x: vec![0.0; n], y: vec![0.0; n], z: vec![0.0; n] }
    }

    /// The components of `v`.
    pub fn from_dvec3(v: &[DVec3]) -> Self {
        Self { x: v.iter().map(|a| a.x).collect(), y: v.iter().map(|a| a.y).collect(), z: v.iter().map(|a| a.z).collect() }
    }

    /// Number of vectors.
    #[inline]
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// Whether there are none.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Vector `k`.
    #[inline]
    pub fn get(&self, k: usize) -> DVec3 {
        DVec3::new(self.x[k], self.y[k], self.z[k])
    }

    /// Sets vector `k`.
    #[inline]
    pub fn set(&mut self, k: usize, v: DVec3) {
        self.x[k] = v.x;
        self.y[k] = v.y;
        self.z[k] = v.z;
    }

    /// Resizes to `n` vectors (new ones zero).
    pub fn resize(&mut self, n: usize) {
        self.x.resize(n, 0.0);
        self.y.resize(n, 0.0);
        self.z.resize(n, 0.0);
    }

    /// The three component slices.
    #[inline]
    pub fn slices(&self) -> [&[f64]; 3] {
        [&self.x, &self.y, &self.z]
    }

    /// Writes the vectors into `out` (resized to match), in parallel.
    pub fn write_into(&self, out: &mut Vec<DVec3>) {
        let n = self.len();
        out.resize(n, DVec3::ZERO);
        // Slices zipped chunk by chunk: no bounds check per entry, and the three source
        // pointers stay in registers (indexing the vectors reloaded them every entry).
        let (x, y, z) = (&self.x[..n], &self.y[..n], &self.z[..n]);
        out.par_chunks_mut(GRAIN_CHUNK)
            .zip(x.par_chunks(GRAIN_CHUNK).zip(y.par_chunks(GRAIN_CHUNK)).zip(z.par_chunks(GRAIN_CHUNK)))
            .for_each(|(o, ((xs, ys), zs))| {
                for (v, ((&a, &b), &c)) in o.iter_mut().zip(xs.iter().zip(ys).zip(zs)) {
                    *v = DVec3::new(a, b, c);
                }
            });
    }

    /// Reads the vectors from `v` (resized to match).
    pub fn read_from(&mut self, v: &[DVec3]) {
        let n = v.len();
        self.resize(n);
        self.x.par_iter_mut().zip(v.par_iter()).with_min_len(GRAIN_CHUNK).for_each(|(o, a)| *o = a.x);
        self.y.par_iter_mut().zip(v.par_iter()).with_min_len(GRAIN_CHUNK).for_each(|(o, a)| *o = a.y);
        self.z.par_iter_mut().zip(v.par_iter()).with_min_len(GRAIN_CHUNK).for_each(|(o, a)| *o = a.z);
    }

    /// Reorders so that new index `k` holds old vector `perm[k]`.
    pub fn permute(&mut self, perm: &[u32]) {
        for v in [&mut self.x, &mut self.y, &mut self.z] {
            let old = std::mem::take(v);
            *v = perm.iter().map(|&p| old[p as usize]).collect();
        }
    }
}

/// The grain state the step reads and writes, per component (SI units).
#[derive(Debug, Clone, Default)]
pub struct HotGrains {
    /// Stable identity.
    pub id: Vec<u32>,
    /// Centre position, m.
    pub position: Vec3s,
    /// Velocity, m/s.
    pub velocity: Vec3s,
    /// Angular velocity, rad/s.
    pub angular_velocity: Vec3s,
    /// Acceleration of the last step, m/s².
    pub acceleration: Vec3s,
    /// Angular acceleration of the last step, rad/s².
    pub angular_acceleration: Vec3s,
    /// Displacement since the stage start (unwrapped), m.
    pub displacement: Vec3s,
    /// Position at the last neighbour build (the skin criterion), m.
    pub reference: Vec3s,
    /// Radius, m.
    pub radius: Vec<f64>,
    /// Mass, kg.
    pub mass: Vec<f64>,
    /// 1/m, 1/kg.
    pub inv_mass: Vec<f64>,
    /// Moment of inertia, kg m².
    pub inertia: Vec<f64>,
    /// 1/I, 1/(kg m²).
    pub inv_inertia: Vec<f64>,
    /// Constraint flags ([`crate::grains::GrainFlags`] bits).
    pub flags: Vec<u8>,
}

impl HotGrains {
    /// The positions and velocities as the modules that read the kernel's motion see
    /// them ([`crate::plugin::FluidCoupling::reads_kernel_motion`]).
    pub fn motion(&self) -> crate::plugin::GrainMotion<'_> {
        let n = self.len();
        crate::plugin::GrainMotion {
            position: [&self.position.x[..n], &self.position.y[..n], &self.position.z[..n]],
            velocity: [&self.velocity.x[..n], &self.velocity.y[..n], &self.velocity.z[..n]],
        }
    }

    /// Number of grains.
    #[inline]
    pub fn len(&self) -> usize {
        self.radius.len()
    }

    /// Whether there are no grains.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.radius.is_empty()
    }

    /// Loads the state of `g` (the reference positions are kept when the count matches
    /// and the same grains are fixed, reset otherwise).
    ///
    /// The pair list leaves out the pairs of two fixed grains ([`build`]), so a change
    /// of which grains are [`crate::grains::GrainFlags::FIXED`] (a module's stage start
    /// may set or clear the flag) drops the reference positions: the scene then builds
    /// the list again before the next step ([`crate::dem`]'s stage start and its skin
    /// test both do on a reference of the wrong length), and a grain set free gets back
    /// its pairs with the fixed grains.
    pub fn load(&mut self, g: &GrainSet) {
        let n = g.len();
        let fixed_changed = self.fixed_changed(g);
        self.id.clone_from(&g.id);
        self.position.read_from(&g.position);
        self.velocity.read_from(&g.velocity);
        self.angular_velocity.read_from(&g.angular_velocity);
        self.acceleration.read_from(&g.acceleration);
        self.angular_acceleration.read_from(&g.angular_acceleration);
        self.displacement.read_from(&g.displacement);
        self.radius.clone_from(&g.radius);
        self.mass.clone_from(&g.mass);
        self.inv_mass = g.mass.iter().map(|m| 1.0 / m).collect();
        self.inertia.clone_from(&g.inertia);
        self.inv_inertia = g.inertia.iter().map(|i| 1.0 / i).collect();
        self.flags = g.flags.iter().map(|f| f.0).collect();
        if self.reference.len() != n || fixed_changed {
            self.reference = Vec3s::default();
        }
    }

    /// Whether `g` fixes other grains than these arrays do (compared grain by grain when
    /// both hold the grains in the same order, by identity otherwise).
    fn fixed_changed(&self, g: &GrainSet) -> bool {
        use crate::grains::GrainFlags;
        let fixed = |f: u8| f & GrainFlags::FIXED != 0;
        if self.flags.len() != g.len() {
            return false;
        }
        if self.id == g.id {
            return self.flags.iter().zip(&g.flags).any(|(&a, b)| fixed(a) != fixed(b.0));
        }
        let mut before: Vec<u32> = self.id.iter().zip(&self.flags).filter(|(_, &f)| fixed(f)).map(|(&i, _)| i).collect();
        let mut after: Vec<u32> = g.id.iter().zip(&g.flags).filter(|(_, f)| fixed(f.0)).map(|(&i, _)| i).collect();
        before.sort_unstable();
        after.sort_unstable();
        before != after
    }

    /// The arrays a contact law reads.
    pub fn arrays(&self) -> GrainArrays<'_> {
        GrainArrays {
            position: self.position.slices(),
            velocity: self.velocity.slices(),
            angular_velocity: self.angular_velocity.slices(),
            radius: &self.radius,
            mass: &self.mass,
        }
    }

    /// Reorders every array so that new index `k` holds old grain `perm[k]`.
    pub fn permute(&mut self, perm: &[u32]) {
        fn apply<T: Copy>(v: &mut Vec<T>, perm: &[u32]) {
            let old = std::mem::take(v);
            *v = perm.iter().map(|&p| old[p as usize]).collect();
        }
        apply(&mut self.id, perm);
        for v in [
            &mut self.position,
            &mut self.velocity,
            &mut self.angular_velocity,
            &mut self.acceleration,
            &mut self.angular_acceleration,
            &mut self.displacement,
        ] {
            v.permute(perm);
        }
        if self.reference.len() == perm.len() {
            self.reference.permute(perm);
        }
        apply(&mut self.radius, perm);
        apply(&mut self.mass, perm);
        apply(&mut self.inv_mass, perm);
        apply(&mut self.inertia, perm);
        apply(&mut self.inv_inertia, perm);
        apply(&mut self.flags, perm);
    }

    /// Largest squared displacement of any grain since the last build, m² (∞ without a
    /// build).
    pub fn max_drift_sq(&self, domain: &Domain) -> f64 {
        let n = self.len();
        if self.reference.len() != n {
            return f64::INFINITY;
        }
        (0..n)
            .into_par_iter()
            .with_min_len(GRAIN_CHUNK)
            .map(|i| {
                let d = domain.min_image(self.position.get(i) - self.reference.get(i)).length_squared();
                // A non-finite position counts as drifted (`f64::max` would skip a NaN).
                if d.is_nan() { f64::INFINITY } else { d }
            })
            .reduce(|| 0.0, f64::max)
    }

    /// Bytes of heap memory per grain.
    pub fn bytes_per_grain() -> usize {
        4 + 7 * 24 + 5 * 8 + 1
    }
}

/// The half pair list, its incidence and the per-pair results, per component.
#[derive(Debug, Clone, Default)]
pub struct HotPairs {
    /// First grain of each pair (lower index); pairs are sorted by `(i, j)`.
    pub i: Vec<u32>,
    /// Second grain of each pair.
    pub j: Vec<u32>,
    /// Tangential spring δ_t (as seen from grain `i`), m.
    pub history: Vec3s,
    /// Start of grain `k`'s pairs as `i` (its row): pairs `row[k]..row[k + 1]`.
    pub row: Vec<u32>,
    /// Start of grain `k`'s entries in `as_j`: `as_j_start[k]..as_j_start[k + 1]`.
    pub as_j_start: Vec<u32>,
    /// The pairs each grain is `j` of, ascending, grain after grain.
    pub as_j: Vec<u32>,
    /// For each grain index `k` (and `n`): max(k, 1 + the largest `j` of the pairs whose
    /// `i` is below `k`). Grains `k..reach[k]` are read by the rows of grains below `k`
    /// (the fused step integrates them only after those rows are done).
    pub reach: Vec<u32>,
    /// Result of each pair (force on `i`, torques on `i` and `j`): only the two-pass
    /// step keeps them (the fused one adds each chunk's results onto the grains at once).
    pub result: ResultArrays,
    /// Per grain: the force, torque and normal-force sum the fused step's rows add up.
    pub(crate) sums: Vec<sweep::GrainSum>,
    /// Normal force of each pair on the last sampled step, N.
    pub normal_force: Vec<f64>,
    /// Overlap of each pair on the last sampled step, m.
    pub overlap: Vec<f64>,
    /// Verlet skin, m.
    pub skin: f64,
    /// Builds so far.
    pub builds: u64,
}

impl HotPairs {
    /// Number of pairs.
    #[inline]
    pub fn len(&self) -> usize {
        self.i.len()
    }

    /// Whether there are no pairs.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.i.is_empty()
    }

    /// Makes `row`, `as_j_start` and `as_j` from the pairs, for `n` grains.
    pub fn index(&mut self, n: usize) {
        let mut row = vec![0u32; n + 1];
        let mut js = vec![0u32; n + 1];
        for (&a, &b) in self.i.iter().zip(&self.j) {
            row[a as usize + 1] += 1;
            js[b as usize + 1] += 1;
        }
        for k in 0..n {
            row[k + 1] += row[k];
            js[k + 1] += js[k];
        }
        let mut fill = js.clone();
        let mut as_j = vec![0u32; self.j.len()];
        for (p, &b) in self.j.iter().enumerate() {
            as_j[fill[b as usize] as usize] = p as u32;
            fill[b as usize] += 1;
        }
        let mut reach = vec![0u32; n + 1];
        let mut top = 0u32;
        for k in 0..n {
            reach[k] = top.max(k as u32);
            for p in row[k] as usize..row[k + 1] as usize {
                top = top.max(self.j[p] + 1);
            }
        }
        reach[n] = top.max(n as u32);
        self.row = row;
        self.as_j_start = js;
        self.as_j = as_j;
        self.reach = reach;
        self.result.clear();
        self.normal_force.clear();
        self.overlap.clear();
    }

    /// Whether the pairs are sorted by `(i, j)` with `i < j < n` (the order the
    /// gather's bits depend on).
    pub fn well_formed(&self, n: usize) -> bool {
        self.i.len() == self.j.len()
            && self.history.len() == self.i.len()
            && self.i.iter().zip(&self.j).all(|(&a, &b)| a < b && (b as usize) < n)
            && self.i.windows(2).zip(self.j.windows(2)).all(|(a, b)| (a[0], b[0]) < (a[1], b[1]))
    }

    /// The list in its file form ([`NeighborList`], with the per-grain incidence of
    /// checkpoints made before the kernel), with the reference positions `reference`.
    pub fn to_neighbor_list(&self, reference: &Vec3s) -> NeighborList {
        let n = self.row.len().saturating_sub(1);
        let pairs: Vec<Pair> = self.i.iter().zip(&self.j).map(|(&i, &j)| Pair { i, j }).collect();
        let history: Vec<DVec3> = (0..self.len()).map(|k| self.history.get(k)).collect();
        let mut offsets = vec![0u32; n + 1];
        let mut incidence = Vec::with_capacity(2 * self.len());
        for k in 0..n {
            for &p in &self.as_j[self.as_j_start[k] as usize..self.as_j_start[k + 1] as usize] {
                incidence.push(p | AS_J);
            }
            incidence.extend(self.row[k]..self.row[k + 1]);
            offsets[k + 1] = incidence.len() as u32;
        }
        let mut refs = Vec::new();
        reference.write_into(&mut refs);
        NeighborList { pairs, history, offsets, incidence, reference: refs, skin: self.skin, builds: self.builds }
    }

    /// The list of a checkpoint ([`NeighborList`]) for `n` grains; None when it does not
    /// fit them (then the scene builds the list anew).
    pub fn from_neighbor_list(nl: &NeighborList, n: usize) -> Option<(HotPairs, Vec3s)> {
        let mut p = HotPairs {
            i: nl.pairs.iter().map(|p| p.i).collect(),
            j: nl.pairs.iter().map(|p| p.j).collect(),
            history: Vec3s::from_dvec3(&nl.history),
            skin: nl.skin,
            builds: nl.builds,
            ..Default::default()
        };
        if !p.well_formed(n) || nl.reference.len() != n {
            return None;
        }
        p.index(n);
        Some((p, Vec3s::from_dvec3(&nl.reference)))
    }

    /// Bytes of heap memory per pair in the fused step (the pair, its spring and its
    /// entry in the as-`j` lists; its result lives only in a per-thread scratch).
    pub fn bytes_per_pair() -> usize {
        4 + 4 + 24 + 4
    }

    /// Bytes of heap memory per grain that the pair state keeps (row and as-`j` starts,
    /// reach, and the sums the fused step adds the results onto).
    pub fn bytes_per_grain() -> usize {
        3 * 4 + std::mem::size_of::<sweep::GrainSum>()
    }
}

/// Pair results per component: force on `i` (x, y, z; N), torque on `i`, torque on `j`
/// (N m): nine arrays of one length.
#[derive(Debug, Clone, Default)]
pub struct ResultArrays {
    /// The components, in the order force, torque on `i`, torque on `j`, each x, y, z.
    pub v: [Vec<f64>; 9],
}

impl ResultArrays {
    /// Resizes every component to `n` (new entries zero).
    pub fn resize(&mut self, n: usize) {
        for c in &mut self.v {
            c.resize(n, 0.0);
        }
    }
    /// Frees them.
    pub fn clear(&mut self) {
        self.v = Default::default();
    }
    /// Bytes of heap memory.
    pub fn capacity_bytes(&self) -> usize {
        self.v.iter().map(|c| c.capacity() * 8).sum()
    }
    /// Read-only views of the components.
    pub fn slices(&self) -> [&[f64]; 9] {
        std::array::from_fn(|k| &self.v[k][..])
    }
    /// Raw pointers for parallel tasks that write disjoint ranges.
    pub(crate) fn ptrs(&mut self) -> [SharedMut<f64>; 9] {
        std::array::from_fn(|k| SharedMut(self.v[k].as_mut_ptr()))
    }
}

/// The output slots of pairs `lo..hi` in nine component arrays. Safety: in bounds, and
/// no other live reference overlaps these ranges.
pub(crate) unsafe fn result_slots<'a>(p: &[SharedMut<f64>; 9], lo: usize, hi: usize) -> PairResults<'a> {
    // SAFETY: the caller's contract.
    let s = |k: usize| unsafe { p[k].slice(lo, hi) };
    PairResults { force: [s(0), s(1), s(2)], torque_i: [s(3), s(4), s(5)], torque_j: [s(6), s(7), s(8)] }
}

/// Raw pointers to disjoint parts of arrays written by parallel blocks.
#[derive(Clone, Copy)]
pub(crate) struct SharedMut<T>(pub *mut T);
// SAFETY: used only to hand disjoint ranges of one array to parallel tasks.
unsafe impl<T> Send for SharedMut<T> {}
unsafe impl<T> Sync for SharedMut<T> {}

impl<T> SharedMut<T> {
    /// The pointer (a method, so closures capture the whole `Sync` wrapper).
    #[inline]
    pub(crate) fn ptr(self) -> *mut T {
        self.0
    }

    /// The range `lo..hi` as a slice. Safety: in bounds, and no other live reference
    /// overlaps it.
    #[inline]
    #[allow(clippy::mut_from_ref)]
    pub(crate) unsafe fn slice<'a>(self, lo: usize, hi: usize) -> &'a mut [T] {
        // SAFETY: the caller's contract.
        unsafe { std::slice::from_raw_parts_mut(self.0.add(lo), hi - lo) }
    }
}
