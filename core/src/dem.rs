//! The grain scene: [`DemScene`], a [`Model`] that steps grains, walls and an optional
//! fluid with the modules a scenario declares.
//!
//! One step (all sweeps are parallel and deterministic):
//! 1. rebuild the neighbour list if some grain moved half the skin since the last build
//!    ([`NeighborList`]; the drift comes out of the previous step's sweep);
//! 2. pair forces of every candidate pair, chunk by chunk, through the [`ContactLaw`]
//!    into a pair array;
//! 3. the non-contact forces start each grain's accumulators: grain-wall contacts
//!    (frictionless walls, the wall reactions summed in grain order), then the
//!    boundary-condition and fluid modules' forces (ice-wall load, Eq 12);
//! 4. dynamic walls' accelerations;
//! 5. one fused sweep per grain: gather its pair forces in a fixed order (no atomics),
//!    add gravity m g (`world.gravity`, set by the `gravity` module), the acceleration
//!    under the grain's constraints (flags: fixed, vertical only, no rotation), and the
//!    explicit third-order Taylor update (Kruggel-Emden et al. 2008) with the jerk from
//!    the backward difference of accelerations; the sweep also returns the largest
//!    overlap, move and drift;
//! 6. the fluid advances over the step.
//!
//! Fusing the gather, the accelerations and the update into one sweep reads each
//! grain's state once per step instead of five times: the scene is memory-bound at
//! paper scale (58,000 grains × 0.8 kB do not fit in cache).
//!
//! Δt follows Eq 13, Δt = ε / sqrt(max k / min m). The run is stopped with a message that
//! names the cause and the fix when overlaps grow beyond `max_overlap` of a radius, a
//! grain moves more than half its radius in one step, a value becomes non-finite or a
//! grain leaves the box.

use std::io::Write;
use std::path::{Path, PathBuf};

use glam::DVec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::ModelError;
use crate::geometry::{Domain, WallMotion};
use crate::grains::{GrainFlags, GrainSet};
use crate::model::{AdvanceReport, GrainView, Model, ObservableInfo};
use crate::neighbors::{NeighborList, AS_J};
use crate::plugin::{BoundaryCondition, ContactContext, ContactLaw, FluidCoupling, PairForce, WallContact, World};
use crate::scenario::{IntegrationParameters, StageSpec};

/// Pairs per contact-law call.
pub const PAIR_CHUNK: usize = 1024;
/// Grains per parallel task in per-grain sweeps (fixed, so reductions do not depend on
/// the thread count).
pub const GRAIN_CHUNK: usize = 512;

/// A boundary condition with the stages it is active in.
pub struct ScheduledBoundary {
    /// Stages the module runs in (None: all).
    pub stages: Option<Vec<String>>,
    /// The module.
    pub module: Box<dyn BoundaryCondition>,
    /// Whether it is active in the current stage.
    pub active: bool,
}

/// A fluid coupling with the stages it is active in.
pub struct ScheduledFluid {
    /// Stages the module runs in (None: all).
    pub stages: Option<Vec<String>>,
    /// The module.
    pub module: Box<dyn FluidCoupling>,
    /// Whether it is active in the current stage.
    pub active: bool,
}

/// Deterministic sum over fixed-size chunks.
pub fn det_sum<T: Sync>(items: &[T], f: impl Fn(&T) -> f64 + Sync) -> f64 {
    let partial: Vec<f64> = items.par_chunks(GRAIN_CHUNK).map(|c| c.iter().map(&f).sum::<f64>()).collect();
    partial.iter().sum()
}

/// The grain scene.
pub struct DemScene {
    /// The state modules see.
    pub world: World,
    /// The contact law.
    pub contact: Box<dyn ContactLaw>,
    /// Boundary conditions, in schedule order.
    pub boundaries: Vec<ScheduledBoundary>,
    /// Fluid couplings.
    pub fluids: Vec<ScheduledFluid>,
    /// The pair list.
    pub neighbors: NeighborList,
    /// Integration settings.
    pub params: IntegrationParameters,
    pair_out: Vec<PairForce>,
    wall_contacts: Vec<WallContact>,
    wall_candidates: WallCandidates,
    has_prev_acceleration: bool,
    last_max_overlap: f64,
    last_max_step_move: f64,
    stage_index: usize,
    /// Largest squared drift since the neighbour build numbered `.0`, from the last
    /// step's sweep (None: unknown, measure it).
    drift: Option<(u64, f64)>,
}

/// The grains that may touch a wall before the next neighbour build, in index order, so
/// that the grain-wall contact search each step visits them instead of every grain
/// (it took 6.5 % of the paper-scale step). A grain is a candidate when its position at
/// the last neighbour build (`NeighborList::reference`) lies within r + skin of some
/// wall. Until the next build a grain moves at most half the skin from that position, and
/// the list is made again when a wall has moved a quarter of the skin, so every grain
/// left out stays a quarter skin clear of every wall. The contacts found, and their
/// order, are those of the search over all grains: the bits do not change.
#[derive(Default)]
struct WallCandidates {
    /// Candidate grain indices, ascending.
    grains: Vec<u32>,
    /// Neighbour build the list belongs to (None: not made yet).
    build: Option<u64>,
    /// Grain count when made.
    count: usize,
    /// Each wall's normal and offset when made.
    walls: Vec<(DVec3, f64)>,
}

impl WallCandidates {
    fn refresh(&mut self, walls: &[crate::geometry::Wall], g: &GrainSet, nl: &NeighborList, domain: &Domain) {
        let n = g.len();
        let skin = nl.skin;
        let fresh = self.build == Some(nl.builds)
            && self.count == n
            && self.walls.len() == walls.len()
            && walls.iter().zip(&self.walls).all(|(w, (nrm, off))| w.normal == *nrm && (w.offset - off).abs() <= 0.25 * skin);
        if fresh {
            return;
        }
        self.build = Some(nl.builds);
        self.count = n;
        self.walls = walls.iter().map(|w| (w.normal, w.offset)).collect();
        // A wall across a periodic axis, or no usable reference positions: every grain.
        let crosses_periodic = walls.iter().any(|w| (0..3).any(|a| domain.periodic[a] && w.normal[a] != 0.0));
        if crosses_periodic || nl.reference.len() != n || !(skin >= 0.0 && skin.is_finite()) {
            self.grains = (0..n as u32).collect();
            return;
        }
        let reference = &nl.reference;
        self.grains = (0..n)
            .into_par_iter()
            .with_min_len(GRAIN_CHUNK)
            .filter(|&i| {
                let reach = g.radius[i] + skin;
                walls.iter().any(|w| w.distance(reference[i]) < reach)
            })
            .map(|i| i as u32)
            .collect();
    }
}

#[derive(Serialize, Deserialize)]
struct Checkpoint {
    world: World,
    neighbors: NeighborList,
    has_prev_acceleration: bool,
    stage_index: usize,
    boundary_states: Vec<Vec<u8>>,
    fluid_states: Vec<Vec<u8>>,
}

/// Magic number and format version of checkpoints. postcard is not self-describing:
/// bump the digit whenever a checkpointed struct (World, GrainSet, NeighborList, ...)
/// changes, so old files are refused with a clear message instead of misread.
const CHECKPOINT_MAGIC: &[u8; 8] = b"ESKERCK3";

/// FNV-1a 64-bit hash (checkpoint integrity).
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Wraps a payload as `magic | kind-len | kind | hash | payload`.
pub fn encode_checkpoint(kind: &str, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(payload.len() + 32);
    out.extend_from_slice(CHECKPOINT_MAGIC);
    out.extend_from_slice(&(kind.len() as u32).to_le_bytes());
    out.extend_from_slice(kind.as_bytes());
    out.extend_from_slice(&fnv1a(payload).to_le_bytes());
    out.extend_from_slice(payload);
    out
}

/// Checks and strips the wrapper of [`encode_checkpoint`].
pub fn decode_checkpoint<'a>(kind: &str, bytes: &'a [u8]) -> Result<&'a [u8], ModelError> {
    let bad = |m: &str| ModelError::Checkpoint(m.to_string());
    if bytes.len() >= 8 && &bytes[..7] == b"ESKERCK" && &bytes[..8] != CHECKPOINT_MAGIC {
        return Err(bad("written by another version of esker (checkpoint format differs); rerun the scene that wrote it"));
    }
    if bytes.len() < 20 || &bytes[..8] != CHECKPOINT_MAGIC {
        return Err(bad("not an esker checkpoint (bad magic number)"));
    }
    let klen = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes")) as usize;
    if bytes.len() < 12 + klen + 8 {
        return Err(bad("truncated header"));
    }
    let k = std::str::from_utf8(&bytes[12..12 + klen]).map_err(|_| bad("bad model kind"))?;
    if k != kind {
        return Err(ModelError::Checkpoint(format!("checkpoint is of a `{k}` model, this scene is `{kind}`")));
    }
    let hash = u64::from_le_bytes(bytes[12 + klen..20 + klen].try_into().expect("8 bytes"));
    let payload = &bytes[20 + klen..];
    if fnv1a(payload) != hash {
        return Err(bad("checksum mismatch: the file is truncated or corrupt"));
    }
    Ok(payload)
}

impl DemScene {
    /// Assembles a scene; call [`Model::begin_stage`] before advancing.
    pub fn new(
        world: World,
        contact: Box<dyn ContactLaw>,
        boundaries: Vec<ScheduledBoundary>,
        fluids: Vec<ScheduledFluid>,
        params: IntegrationParameters,
    ) -> Self {
        let mean_r = if world.grains.is_empty() {
            0.0
        } else {
            world.grains.radius.iter().sum::<f64>() / world.grains.len() as f64
        };
        let skin = params.skin * mean_r;
        Self {
            world,
            contact,
            boundaries,
            fluids,
            neighbors: NeighborList::new(skin),
            params,
            pair_out: Vec::new(),
            wall_contacts: Vec::new(),
            wall_candidates: WallCandidates::default(),
            has_prev_acceleration: false,
            last_max_overlap: 0.0,
            last_max_step_move: 0.0,
            stage_index: 0,
            drift: None,
        }
    }

    /// Forgets the drift measured by the last step. Call it after moving grains outside
    /// [`DemScene::step`] (through `world`), so the next step measures the drift itself
    /// and rebuilds the neighbour list if needed.
    pub fn invalidate_drift(&mut self) {
        self.drift = None;
    }

    /// The Eq 13 time step for the current grains, s.
    pub fn stable_time_step(&self) -> f64 {
        let g = &self.world.grains;
        let k = self.contact.max_stiffness(g);
        let m = g.mass.iter().cloned().fold(f64::INFINITY, f64::min);
        if k > 0.0 && m.is_finite() {
            1.0 / (k / m).sqrt()
        } else {
            f64::INFINITY
        }
    }

    fn choose_time_step(&self) -> Result<f64, ModelError> {
        let limit = self.stable_time_step();
        self.contact_failure()?;
        let mut dt = match self.params.time_step {
            Some(dt) => {
                if dt > limit {
                    return Err(ModelError::Setup(format!(
                        "time_step {dt:.3e} s exceeds the elastic limit sqrt(min m / max k) = {limit:.3e} s (Eq 13 with ε = 1); use a smaller time_step or a softer youngs_modulus"
                    )));
                }
                dt
            }
            None => self.params.safety_factor * limit,
        };
        for f in self.fluids.iter().filter(|f| f.active) {
            if let Some(fdt) = f.module.max_time_step(&self.world) {
                if fdt < dt {
                    crate::log::message(&format!("warning: fluid `{}` limits the time step to {fdt:.3e} s (grain limit {dt:.3e} s)", f.module.name()));
                    dt = fdt;
                }
            }
        }
        if !dt.is_finite() {
            return Err(ModelError::Setup("no finite time step: the scene has no grains with stiffness".into()));
        }
        Ok(dt)
    }

    /// Stops the run when the contact law reported a failure (e.g. a dynamic plugin
    /// that panicked).
    fn contact_failure(&self) -> Result<(), ModelError> {
        match self.contact.failure() {
            Some(message) => Err(ModelError::Module { module: self.contact.name().to_string(), message }),
            None => Ok(()),
        }
    }

    fn unstable(&self, cause: String, hint: &str) -> ModelError {
        ModelError::Unstable { time: self.world.time, step: self.world.step, cause, hint: hint.to_string() }
    }

    fn check_state(&self) -> Result<(), ModelError> {
        let w = &self.world;
        let g = &w.grains;
        let margin = 2.0 * g.radius.iter().cloned().fold(0.0, f64::max);
        let bad = g
            .position
            .par_iter()
            .zip(g.velocity.par_iter())
            .position_first(|(x, v)| !x.is_finite() || !v.is_finite() || !w.domain.contains(*x, margin));
        if let Some(k) = bad {
            let x = g.position[k];
            let cause = if !x.is_finite() || !g.velocity[k].is_finite() {
                format!("grain {} has a non-finite position or velocity", g.id[k])
            } else {
                format!("grain {} left the domain at ({:.4}, {:.4}, {:.4}) m", g.id[k], x.x, x.y, x.z)
            };
            return Err(self.unstable(
                cause,
                "The integration is unstable or a boundary is missing: lower integration.safety_factor (ε), soften youngs_modulus, or close the box with walls.",
            ));
        }
        Ok(())
    }

    /// One time step.
    pub fn step(&mut self) -> Result<(), ModelError> {
        let dt = self.world.dt;
        // 1. The drift since the last build comes from the previous step's sweep (a
        //    pass of its own only after a stage change, a restore or a forced rebuild).
        let drift_sq = match self.drift {
            Some((builds, d)) if builds == self.neighbors.builds => d,
            _ => self.neighbors.max_drift_sq(&self.world.grains, &self.world.domain),
        };
        let half_skin = 0.5 * self.neighbors.skin;
        if !(drift_sq <= half_skin * half_skin) {
            self.check_state()?;
            self.neighbors.rebuild(&mut self.world.grains, &self.world.domain, self.params.reorder);
        }

        // 2. Pair forces into the pair array (the gather onto grains is fused into the
        //    integration sweep, step 5).
        let npairs = self.neighbors.pairs.len();
        self.pair_out.resize(npairs, PairForce::default());
        {
            let ctx = ContactContext { grains: &self.world.grains, domain: &self.world.domain, dt };
            let law = &*self.contact;
            self.neighbors
                .pairs
                .par_chunks(PAIR_CHUNK)
                .zip(self.neighbors.history.par_chunks_mut(PAIR_CHUNK))
                .zip(self.pair_out.par_chunks_mut(PAIR_CHUNK))
                .for_each(|((p, h), o)| law.pair_forces(&ctx, p, h, o));
        }
        self.contact_failure()?;

        // 3. Non-contact forces start the accumulators: grain-wall contacts, then the
        //    boundary-condition and fluid modules add theirs (ice-wall load, Eq 12, ...).
        {
            let g = &mut self.world.grains;
            g.force.fill(DVec3::ZERO);
            g.torque.fill(DVec3::ZERO);
            g.normal_force_sum.fill(0.0);
        }
        let mut wall_overlap = 0.0f64;
        if !self.world.walls.walls.is_empty() {
            let walls = &self.world.walls.walls;
            let g = &self.world.grains;
            self.wall_candidates.refresh(walls, g, &self.neighbors, &self.world.domain);
            let lists: Vec<Vec<WallContact>> = self
                .wall_candidates
                .grains
                .par_chunks(GRAIN_CHUNK)
                .map(|chunk| {
                    let mut acc = Vec::new();
                    for &i in chunk {
                    let i = i as usize;
                    let (x, r) = (g.position[i], g.radius[i]);
                    for (w, wall) in walls.iter().enumerate() {
                        let overlap = r - wall.distance(x);
                        if overlap > 0.0 {
                            acc.push(WallContact {
                                grain: i as u32,
                                wall: w as u32,
                                overlap,
                                approach_speed: wall.velocity - wall.normal.dot(g.velocity[i]),
                                force: 0.0,
                            });
                        }
                    }
                    }
                    acc
                })
                .collect();
            self.wall_contacts.clear();
            for l in lists {
                self.wall_contacts.extend(l);
            }
            let ctx = ContactContext { grains: g, domain: &self.world.domain, dt };
            self.contact.wall_forces(&ctx, &mut self.wall_contacts);
            self.contact_failure()?;
            for wall in self.world.walls.walls.iter_mut() {
                wall.grain_force = 0.0;
            }
            for c in &self.wall_contacts {
                let wall = &mut self.world.walls.walls[c.wall as usize];
                self.world.grains.force[c.grain as usize] += wall.normal * c.force;
                self.world.grains.normal_force_sum[c.grain as usize] += c.force;
                wall.grain_force += c.force;
                wall_overlap = wall_overlap.max(c.overlap / self.world.grains.radius[c.grain as usize]);
            }
        }
        for b in self.boundaries.iter_mut().filter(|b| b.active) {
            b.module.apply_forces(&mut self.world);
        }
        for f in self.fluids.iter_mut().filter(|f| f.active) {
            f.module.apply_forces(&mut self.world);
        }

        // 4. Dynamic walls: accelerations from the external load and the grains' push.
        let first = !self.has_prev_acceleration;
        for wall in self.world.walls.walls.iter_mut() {
            if let WallMotion::Dynamic { mass } = wall.motion {
                wall.acceleration = (wall.external_force - wall.grain_force) / mass;
                if first {
                    wall.prev_acceleration = wall.acceleration;
                }
            }
        }

        // 5. One sweep per grain: gather its pair forces in the fixed incidence order,
        //    add gravity (world.gravity, set by the `gravity` module), take the
        //    acceleration under the grain's constraints (flags), and make the third-order
        //    Taylor update with the jerk from the previous step's acceleration. The sweep
        //    also finds the largest overlap, the largest move and the largest drift since
        //    the last neighbour build (maxima are exact in any order, so the result does
        //    not depend on the thread count).
        let domain = self.world.domain;
        let (max_overlap, max_move_sq, max_drift_sq) = {
            let g = &mut self.world.grains;
            let rotation = self.params.rotation;
            let gravity = self.world.gravity;
            let inv_dt = 1.0 / dt;
            let (dt2, dt3) = (dt * dt / 2.0, dt * dt * dt / 6.0);
            let offsets = &self.neighbors.offsets;
            let inc = &self.neighbors.incidence;
            let reference = &self.neighbors.reference;
            let out = &self.pair_out;
            let (mass, inertia, radius, flags) = (&g.mass, &g.inertia, &g.radius, &g.flags);
            const C: usize = GRAIN_CHUNK;
            g.position
                .par_chunks_mut(C)
                .zip(g.velocity.par_chunks_mut(C))
                .zip(g.displacement.par_chunks_mut(C))
                .zip(g.acceleration.par_chunks_mut(C))
                .zip(g.angular_velocity.par_chunks_mut(C))
                .zip(g.angular_acceleration.par_chunks_mut(C))
                .zip(g.force.par_chunks_mut(C))
                .zip(g.torque.par_chunks_mut(C))
                .zip(g.normal_force_sum.par_chunks_mut(C))
                .enumerate()
                .map(|(c, ((((((((xs, vs), ds), acs), ws), als), fs), ts), nss))| {
                    let (mut max_ov, mut max_mv, mut max_dr) = (0.0f64, 0.0f64, 0.0f64);
                    for k in 0..xs.len() {
                        let i = c * C + k;
                        let r = radius[i];
                        let mut f = fs[k];
                        let mut t = ts[k];
                        let mut nsum = nss[k];
                        let mut ov = 0.0f64;
                        for &e in &inc[offsets[i] as usize..offsets[i + 1] as usize] {
                            let pf = &out[(e & !AS_J) as usize];
                            if e & AS_J == 0 {
                                f += pf.force;
                                t += pf.torque_i;
                            } else {
                                f -= pf.force;
                                t += pf.torque_j;
                            }
                            nsum += pf.normal_force;
                            ov = ov.max(pf.overlap);
                        }
                        // max over pairs of δ/min(r_i, r_j) = max over grains of δ/r.
                        let inv_r = 1.0 / r;
                        max_ov = max_ov.max(ov * inv_r);
                        let m = mass[i];
                        f += gravity * m;
                        fs[k] = f;
                        ts[k] = t;
                        nss[k] = nsum;

                        let fl = flags[i];
                        let mut acc = f * (1.0 / m);
                        let mut ang = if rotation { t * (1.0 / inertia[i]) } else { DVec3::ZERO };
                        if fl.has(GrainFlags::FIXED) {
                            acc = DVec3::ZERO;
                            ang = DVec3::ZERO;
                        } else {
                            if fl.has(GrainFlags::VERTICAL_ONLY) {
                                acc.x = 0.0;
                                acc.y = 0.0;
                                ang = DVec3::ZERO;
                            }
                            if fl.has(GrainFlags::NO_ROTATION) {
                                ang = DVec3::ZERO;
                            }
                        }
                        let prev = if first { acc } else { acs[k] };
                        let jerk = (acc - prev) * inv_dt;
                        let v = vs[k];
                        let mut dx = v * dt + acc * dt2 + jerk * dt3;
                        let mut nv = v + acc * dt + jerk * dt2;
                        if fl.has(GrainFlags::FIXED) {
                            dx = DVec3::ZERO;
                            nv = DVec3::ZERO;
                        } else if fl.has(GrainFlags::VERTICAL_ONLY) {
                            dx.x = 0.0;
                            dx.y = 0.0;
                            nv.x = 0.0;
                            nv.y = 0.0;
                        }
                        let x = domain.wrap(xs[k] + dx);
                        xs[k] = x;
                        vs[k] = nv;
                        ds[k] += dx;
                        acs[k] = acc;
                        if rotation {
                            let aprev = if first { ang } else { als[k] };
                            let ajerk = (ang - aprev) * inv_dt;
                            ws[k] += ang * dt + ajerk * dt2;
                            if fl.has(GrainFlags::FIXED | GrainFlags::VERTICAL_ONLY | GrainFlags::NO_ROTATION) {
                                ws[k] = DVec3::ZERO;
                            }
                        }
                        als[k] = ang;
                        let moved = dx.length_squared() * (inv_r * inv_r);
                        max_mv = max_mv.max(if moved.is_nan() { f64::INFINITY } else { moved });
                        if let Some(x0) = reference.get(i) {
                            let d = domain.min_image(x - *x0).length_squared();
                            max_dr = max_dr.max(if d.is_nan() { f64::INFINITY } else { d });
                        } else {
                            max_dr = f64::INFINITY;
                        }
                    }
                    (max_ov, max_mv, max_dr)
                })
                .reduce(|| (0.0, 0.0, 0.0), |a, b| (a.0.max(b.0), a.1.max(b.1), a.2.max(b.2)))
        };
        self.drift = Some((self.neighbors.builds, max_drift_sq));
        for wall in self.world.walls.walls.iter_mut() {
            if let WallMotion::Dynamic { .. } = wall.motion {
                let jerk = (wall.acceleration - wall.prev_acceleration) / dt;
                let ds = wall.velocity * dt + wall.acceleration * dt * dt / 2.0 + jerk * dt * dt * dt / 6.0;
                wall.velocity += wall.acceleration * dt + jerk * dt * dt / 2.0;
                wall.offset += ds;
                wall.prev_acceleration = wall.acceleration;
            }
        }
        self.has_prev_acceleration = true;
        self.last_max_overlap = max_overlap.max(wall_overlap);
        let max_move = max_move_sq.sqrt();
        self.last_max_step_move = max_move;
        if self.last_max_overlap > self.params.max_overlap {
            return Err(self.unstable(
                format!(
                    "an overlap reached {:.1} % of a grain radius (limit {:.0} %)",
                    100.0 * self.last_max_overlap,
                    100.0 * self.params.max_overlap
                ),
                "The contacts are too soft for the load or the step too long: lower integration.safety_factor (ε), raise youngs_modulus, or start from a packing with smaller overlaps.",
            ));
        }
        if max_move > 0.5 {
            return Err(self.unstable(
                format!("a grain moved {:.2} radii in one step", max_move),
                "The time step is too long for the forces: lower integration.safety_factor (ε) or soften youngs_modulus.",
            ));
        }

        // 6. Fluid.
        for f in self.fluids.iter_mut().filter(|f| f.active) {
            f.module.step(&self.world)?;
        }
        self.world.time += dt;
        self.world.step += 1;
        Ok(())
    }

    /// Heap bytes held by the grain arrays, the pair list and the per-step buffers.
    pub fn memory_bytes(&self) -> usize {
        use std::mem::size_of;
        let g = &self.world.grains;
        let grains = g.len() * esker_grain_bytes();
        let nl = &self.neighbors;
        let pairs = nl.pairs.capacity() * size_of::<crate::neighbors::Pair>()
            + nl.history.capacity() * size_of::<DVec3>()
            + nl.incidence.capacity() * 4
            + nl.offsets.capacity() * 4
            + nl.reference.capacity() * size_of::<DVec3>()
            + self.pair_out.capacity() * size_of::<PairForce>()
            + self.wall_contacts.capacity() * size_of::<WallContact>();
        grains + pairs
    }

    fn core_observables() -> Vec<ObservableInfo> {
        vec![
            ObservableInfo::new("step", "1", "time steps taken"),
            ObservableInfo::new("time_step", "s", "time step Δt (Eq 13)"),
            ObservableInfo::new("kinetic_energy", "J", "translational + rotational kinetic energy of the grains"),
            ObservableInfo::new("mean_displacement", "m", "mean grain displacement since the start of the stage (Fig 5)"),
            ObservableInfo::new("max_displacement", "m", "largest grain displacement since the start of the stage"),
            ObservableInfo::new("max_overlap", "1", "largest overlap in the last step, as a fraction of the smaller radius"),
            ObservableInfo::new("contacts", "1", "grain-grain contacts with positive overlap"),
            ObservableInfo::new("neighbor_rebuilds", "1", "neighbour-list rebuilds so far"),
        ]
    }
}

impl Model for DemScene {
    fn kind(&self) -> &str {
        "dem"
    }
    fn time(&self) -> f64 {
        self.world.time
    }
    fn time_step(&self) -> f64 {
        self.world.dt
    }
    fn grain_count(&self) -> usize {
        self.world.grains.len()
    }

    fn begin_stage(&mut self, stage: &StageSpec, index: usize) -> Result<(), ModelError> {
        let active_in = |s: &Option<Vec<String>>| s.as_ref().is_none_or(|v| v.iter().any(|n| n == &stage.name));
        self.world.stage = stage.name.clone();
        self.stage_index = index;
        self.drift = None;
        for b in self.boundaries.iter_mut() {
            let now = active_in(&b.stages);
            if b.active && !now {
                b.module.end_stage(&mut self.world);
            }
            b.active = now;
        }
        for f in self.fluids.iter_mut() {
            f.active = active_in(&f.stages);
        }
        // Displacements count from the start of each stage (Fig 5).
        for d in self.world.grains.displacement.iter_mut() {
            *d = DVec3::ZERO;
        }
        for b in self.boundaries.iter_mut().filter(|b| b.active) {
            b.module.begin_stage(&mut self.world)?;
        }
        for f in self.fluids.iter_mut().filter(|f| f.active) {
            f.module.begin_stage(&mut self.world)?;
        }
        self.world.dt = self.choose_time_step()?;
        if self.neighbors.reference.len() != self.world.grains.len() {
            self.check_state()?;
            self.neighbors.rebuild(&mut self.world.grains, &self.world.domain, self.params.reorder);
        }
        Ok(())
    }

    fn resume_stage(&mut self, stage: &StageSpec, index: usize) -> Result<(), ModelError> {
        let active_in = |s: &Option<Vec<String>>| s.as_ref().is_none_or(|v| v.iter().any(|n| n == &stage.name));
        if self.stage_index != index || self.world.stage != stage.name {
            return Err(ModelError::Checkpoint(format!(
                "the checkpoint is in stage {} `{}`, not in stage {index} `{}`",
                self.stage_index, self.world.stage, stage.name
            )));
        }
        for b in self.boundaries.iter_mut() {
            b.active = active_in(&b.stages);
        }
        for f in self.fluids.iter_mut() {
            f.active = active_in(&f.stages);
        }
        self.drift = None;
        if self.neighbors.reference.len() != self.world.grains.len() {
            self.check_state()?;
            self.neighbors.rebuild(&mut self.world.grains, &self.world.domain, self.params.reorder);
        }
        Ok(())
    }

    fn advance(&mut self, until: f64, max_steps: u64) -> Result<AdvanceReport, ModelError> {
        let mut steps = 0;
        while self.world.time < until && steps < max_steps {
            self.step()?;
            steps += 1;
        }
        Ok(AdvanceReport { steps, particle_steps: steps * self.world.grains.len() as u64 })
    }

    fn observable_names(&self) -> Vec<ObservableInfo> {
        let mut v = Self::core_observables();
        for b in &self.boundaries {
            v.extend(b.module.observables());
        }
        for f in &self.fluids {
            v.extend(f.module.observables());
        }
        v
    }

    fn observables(&mut self, out: &mut Vec<f64>) {
        out.clear();
        let g = &self.world.grains;
        let idx: Vec<usize> = (0..g.len()).collect();
        let ke = det_sum(&idx, |&i| {
            0.5 * g.mass[i] * g.velocity[i].length_squared() + 0.5 * g.inertia[i] * g.angular_velocity[i].length_squared()
        });
        let n = g.len().max(1) as f64;
        let mean_disp = det_sum(&g.displacement, |d| d.length()) / n;
        let max_disp = g.displacement.par_iter().map(|d| d.length()).reduce(|| 0.0, f64::max);
        let contacts = self.pair_out.iter().filter(|p| p.overlap > 0.0).count();
        out.extend_from_slice(&[
            self.world.step as f64,
            self.world.dt,
            ke,
            mean_disp,
            max_disp,
            self.last_max_overlap,
            contacts as f64,
            self.neighbors.builds as f64,
        ]);
        for b in &self.boundaries {
            let before = out.len();
            b.module.sample(&self.world, out);
            let want = b.module.observables().len();
            out.resize(before + want, f64::NAN);
        }
        for f in &self.fluids {
            let before = out.len();
            f.module.sample(&self.world, out);
            let want = f.module.observables().len();
            out.resize(before + want, f64::NAN);
        }
    }

    fn write_fields(&self, dir: &Path, frame: usize) -> Result<Vec<PathBuf>, ModelError> {
        let rel = PathBuf::from("snapshots").join(format!("grains_{frame:05}.vtu"));
        let path = dir.join(&rel);
        let io = |source| ModelError::Io { path: path.clone(), source };
        std::fs::create_dir_all(path.parent().expect("has parent")).map_err(io)?;
        let g = &self.world.grains;
        let mut scalars: Vec<(String, Vec<f64>)> = vec![
            ("radius".into(), g.radius.clone()),
            ("id".into(), g.id.iter().map(|&i| i as f64).collect()),
            ("vertical_displacement".into(), g.displacement.iter().map(|d| d.z).collect()),
            (
                "contact_pressure".into(),
                g.normal_force_sum
                    .iter()
                    .zip(&g.radius)
                    .map(|(f, r)| f / (4.0 * std::f64::consts::PI * r * r))
                    .collect(),
            ),
        ];
        for f in self.fluids.iter().filter(|f| f.active) {
            scalars.extend(f.module.grain_fields(&self.world));
        }
        let vectors: Vec<(&str, &[DVec3])> =
            vec![("velocity", &g.velocity), ("displacement", &g.displacement), ("angular_velocity", &g.angular_velocity)];
        let file = std::fs::File::create(&path).map_err(io)?;
        let mut w = std::io::BufWriter::new(file);
        crate::output::write_vtu_points(&mut w, &g.position, &scalars, &vectors).map_err(io)?;
        w.flush().map_err(io)?;
        let mut files = vec![rel];
        // The fluid modules' own grid files (the Darcy pressure field, Fig 10).
        for f in self.fluids.iter().filter(|f| f.active) {
            files.extend(f.module.write_fields(&self.world, dir, frame)?);
        }
        Ok(files)
    }

    fn grain_view(&self) -> Option<GrainView> {
        let g = &self.world.grains;
        let d: &Domain = &self.world.domain;
        // A horizontal wall: n_z z = offset.
        let wall_height = self.world.walls.find("ice").map(|k| {
            let w = &self.world.walls.walls[k];
            w.offset / w.normal.z
        });
        Some(GrainView {
            xz: g.position.iter().map(|p| [p.x, p.z]).collect(),
            radius: g.radius.clone(),
            vertical_displacement: g.displacement.iter().map(|d| d.z).collect(),
            wall_height,
            extent: [d.lo.x, d.hi.x, d.lo.z, d.hi.z],
        })
    }

    fn as_any(&self) -> Option<&dyn std::any::Any> {
        Some(self)
    }

    fn checkpoint(&self) -> Result<Vec<u8>, ModelError> {
        let ck = Checkpoint {
            world: self.world.clone(),
            neighbors: self.neighbors.clone(),
            has_prev_acceleration: self.has_prev_acceleration,
            stage_index: self.stage_index,
            boundary_states: self.boundaries.iter().map(|b| b.module.save_state()).collect(),
            fluid_states: self.fluids.iter().map(|f| f.module.save_state()).collect(),
        };
        let payload = postcard::to_allocvec(&ck).map_err(|e| ModelError::Checkpoint(e.to_string()))?;
        Ok(encode_checkpoint("dem", &payload))
    }

    fn restore(&mut self, bytes: &[u8]) -> Result<(), ModelError> {
        let payload = decode_checkpoint("dem", bytes)?;
        let ck: Checkpoint = postcard::from_bytes(payload).map_err(|e| ModelError::Checkpoint(e.to_string()))?;
        if ck.boundary_states.len() != self.boundaries.len() || ck.fluid_states.len() != self.fluids.len() {
            return Err(ModelError::Checkpoint("the checkpoint was written by a scene with other modules".into()));
        }
        for (b, s) in self.boundaries.iter_mut().zip(&ck.boundary_states) {
            b.module.load_state(s)?;
        }
        for (f, s) in self.fluids.iter_mut().zip(&ck.fluid_states) {
            f.module.load_state(s)?;
        }
        self.world = ck.world;
        self.neighbors = ck.neighbors;
        self.has_prev_acceleration = ck.has_prev_acceleration;
        self.stage_index = ck.stage_index;
        self.drift = None;
        // Made from the old positions under the same build count: make it again.
        self.wall_candidates = WallCandidates::default();
        Ok(())
    }
}

fn esker_grain_bytes() -> usize {
    crate::grains::GrainSet::bytes_per_grain()
}

/// The world stored in a DEM checkpoint payload.
pub fn world_from_checkpoint(payload: &[u8]) -> Result<World, ModelError> {
    let ck: Checkpoint = postcard::from_bytes(payload).map_err(|e| ModelError::Checkpoint(e.to_string()))?;
    Ok(ck.world)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Wall;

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
        let nl = NeighborList { reference: g.position.clone(), skin, builds: 3, ..Default::default() };
        let mut walls = vec![
            Wall::fixed("x-", DVec3::X, DVec3::ZERO, 0.1),
            Wall::fixed("x+", -DVec3::X, DVec3::new(1.0, 0.0, 0.0), 0.1),
            Wall::fixed("ice", -DVec3::Z, DVec3::new(0.0, 0.0, 0.45), 0.2),
        ];
        let mut c = WallCandidates::default();
        c.refresh(&walls, &g, &nl, &domain);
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
            c.refresh(&w2, &moved, &nl, &domain);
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
        c.refresh(&walls, &g, &nl, &domain);
        assert_ne!(c.grains.len(), before, "the list was not made again after the ice wall moved 2 cm");
        // A wall across a periodic axis cannot use the list.
        let across = vec![Wall::fixed("y-", DVec3::Y, DVec3::ZERO, 0.1)];
        c.refresh(&across, &g, &nl, &domain);
        assert_eq!(c.grains.len(), g.len());
    }
}
