//! The grain scene: [`DemScene`], a [`Model`] that steps grains, walls and an optional
//! fluid with the modules a scenario declares.
//!
//! The hot state lives in the DEM kernel ([`crate::kernel`]): per-component arrays of
//! the grains and the pairs. `world.grains` is the view that modules, observers, writers
//! and checkpoints see; the scene brings it up to date after every [`Model::advance`] and
//! [`DemScene::step`], around the per-step hooks of modules that ask for it
//! ([`BoundaryCondition::touches_grains_each_step`], fluid couplings), and loads it back
//! into the kernel when a stage starts or a checkpoint is restored.
//!
//! One step (all sweeps are parallel and deterministic):
//! 1. rebuild the neighbour list if some grain moved half the skin since the last build
//!    (the drift comes out of the previous step's sweep);
//! 2. pair forces of every candidate pair, block by block, through the [`ContactLaw`]
//!    into the per-pair result (force, torque on i, torque on j);
//! 3. grain-wall contacts (frictionless walls, the wall reactions summed in grain
//!    order), then the boundary-condition and fluid modules' hooks (ice-wall load,
//!    Eq 12); modules that add grain forces get accumulators to add them to;
//! 4. dynamic walls' accelerations;
//! 5. one sweep per grain ([`crate::kernel::sweep`]): gather its pair results in a fixed
//!    order (no atomics), add gravity m g, the acceleration under the grain's constraints
//!    and the explicit third-order Taylor update (Kruggel-Emden et al. 2008) with the jerk
//!    from the backward difference of accelerations; it also returns the largest move
//!    and drift;
//! 6. the fluid advances over the step.
//!
//! Δt follows Eq 13, Δt = ε / sqrt(max k / min m). The run is stopped with a message that
//! names the cause and the fix when overlaps grow beyond `max_overlap` of a radius, a
//! grain moves more than half its radius in one step, a value becomes non-finite or a
//! grain leaves the box.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::DVec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::ModelError;
use crate::geometry::{Domain, WallMotion};
use crate::grains::GrainFlags;
use crate::kernel::sweep::{ForceStart, Sampled, SweepParams};
use crate::kernel::{HotGrains, HotPairs, Vec3s};
use crate::model::{AdvanceReport, GrainView, Model, ObservableInfo};
use crate::neighbors::NeighborList;
use crate::kernel::step::StepMode;
use crate::plugin::{BoundaryCondition, ContactLaw, FluidCoupling, WallContact, WallContext, World};
use crate::scenario::{IntegrationParameters, StageSpec};

pub use crate::kernel::{GRAIN_CHUNK, PAIR_CHUNK};

/// A module with the stages it is active in.
pub struct Scheduled<T: ?Sized> {
    /// Stages the module runs in (None: all).
    pub stages: Option<Vec<String>>,
    /// The module.
    pub module: Box<T>,
    /// Whether it is active in the current stage.
    pub active: bool,
}

/// A boundary condition with the stages it is active in.
pub type ScheduledBoundary = Scheduled<dyn BoundaryCondition>;

/// A fluid coupling with the stages it is active in.
pub type ScheduledFluid = Scheduled<dyn FluidCoupling>;

/// Deterministic sum over fixed-size chunks.
pub fn det_sum<T: Sync>(items: &[T], f: impl Fn(&T) -> f64 + Sync) -> f64 {
    let partial: Vec<f64> = items.par_chunks(GRAIN_CHUNK).map(|c| c.iter().map(&f).sum::<f64>()).collect();
    partial.iter().sum()
}

/// Wall-clock seconds spent in each phase of the step since the scene was built (for
/// `esker bench`; measured only when [`DemScene::time_phases`] is on).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PhaseTimes {
    /// Neighbour-list rebuilds (cell sort, pair search, spring carry-over), s.
    pub rebuild: f64,
    /// The pair pass (contact law over all pairs; [`StepMode::TwoPass`] only), s.
    pub pairs: f64,
    /// Grain-wall contacts and the modules' per-step hooks, s.
    pub walls_and_modules: f64,
    /// The grain pass (gather, accelerations, Taylor update), s.
    pub gather_update: f64,
    /// The fused pair and grain passes ([`StepMode::Fused`]: not separable), s.
    pub fused: f64,
    /// Bringing `world.grains` up to date for modules and observers, s.
    pub sync: f64,
    /// Fluid steps, s.
    pub fluid: f64,
    /// Steps timed.
    pub steps: u64,
}

/// The grain scene.
pub struct DemScene {
    /// The state modules see (the view of the kernel's state; see the module docs).
    pub world: World,
    /// The contact law.
    pub contact: Box<dyn ContactLaw>,
    /// Boundary conditions, in schedule order.
    pub boundaries: Vec<ScheduledBoundary>,
    /// Fluid couplings.
    pub fluids: Vec<ScheduledFluid>,
    /// Integration settings.
    pub params: IntegrationParameters,
    /// Time each phase of the step (a few clock reads per step; off by default).
    pub time_phases: bool,
    /// Phase times so far (when [`DemScene::time_phases`] is on).
    pub phase_times: PhaseTimes,
    /// How the pair and grain passes are scheduled (fused by default; the two-pass
    /// reference gives the same bits).
    pub step_mode: StepMode,
    grains: HotGrains,
    pairs: HotPairs,
    wall_contacts: Vec<WallContact>,
    wall_candidates: WallCandidates,
    has_prev_acceleration: bool,
    last_max_overlap: f64,
    last_max_step_move: f64,
    stage_index: usize,
    /// Largest squared drift since the neighbour build numbered `.0`, from the last
    /// step's sweep (None: unknown, measure it).
    drift: Option<(u64, f64)>,
    /// Per-grain results of the last sampled step (force, torque, contact-force sum).
    sampled_force: Vec<DVec3>,
    sampled_torque: Vec<DVec3>,
    sampled_normal_force_sum: Vec<f64>,
    /// The view's grain order differs from the kernel's (a rebuild reordered the grains
    /// since the view was last brought up to date in full).
    view_order_stale: bool,
    /// The step count at which the view's positions and velocities were last brought up
    /// to date (None: not since the last change).
    view_motion_at: Option<u64>,
}

/// The grains that may touch a wall before the next neighbour build, in index order, so
/// that the grain-wall contact search each step visits them instead of every grain
/// (it took 6.5 % of the paper-scale step). A grain is a candidate when its position at
/// the last neighbour build lies within r + skin of some wall. Until the next build a
/// grain moves at most half the skin from that position, and the list is made again when
/// a wall has moved a quarter of the skin, so every grain left out stays a quarter skin
/// clear of every wall. The contacts found, and their order, are those of the search
/// over all grains: the bits do not change.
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
    fn refresh(&mut self, walls: &[crate::geometry::Wall], g: &HotGrains, builds: u64, skin: f64, domain: &Domain) {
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

/// FNV-1a 64-bit hash (checkpoint integrity): the ABI crate's, the one copy esker has.
pub use esker_plugin_abi::fnv1a;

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
        let mut grains = HotGrains::default();
        grains.load(&world.grains);
        Self {
            world,
            contact,
            boundaries,
            fluids,
            params,
            time_phases: false,
            phase_times: PhaseTimes::default(),
            step_mode: StepMode::default(),
            grains,
            pairs: HotPairs { skin, ..Default::default() },
            wall_contacts: Vec::new(),
            wall_candidates: WallCandidates::default(),
            has_prev_acceleration: false,
            last_max_overlap: 0.0,
            last_max_step_move: 0.0,
            stage_index: 0,
            drift: None,
            sampled_force: Vec::new(),
            sampled_torque: Vec::new(),
            sampled_normal_force_sum: Vec::new(),
            view_order_stale: false,
            view_motion_at: None,
        }
    }

    /// Neighbour-list builds so far.
    pub fn neighbor_builds(&self) -> u64 {
        self.pairs.builds
    }

    /// Candidate pairs in the half list.
    pub fn pair_count(&self) -> usize {
        self.pairs.len()
    }

    /// The Verlet skin, m.
    pub fn skin(&self) -> f64 {
        self.pairs.skin
    }

    /// The neighbour list in its file form (as checkpoints store it).
    pub fn neighbor_list(&self) -> NeighborList {
        self.pairs.to_neighbor_list(&self.grains.reference)
    }

    /// Rebuilds the neighbour list now (reordering the grains when the scene does),
    /// as the skin criterion would; tests use it to show that rebuilds keep the springs.
    pub fn rebuild_neighbors(&mut self) {
        self.load_view();
        self.rebuild();
        self.sync_view();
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
        let g = &self.grains;
        let margin = 2.0 * g.radius.iter().cloned().fold(0.0, f64::max);
        let bad = (0..g.len()).into_par_iter().with_min_len(GRAIN_CHUNK).position_first(|k| {
            let (x, v) = (g.position.get(k), g.velocity.get(k));
            !x.is_finite() || !v.is_finite() || !w.domain.contains(x, margin)
        });
        if let Some(k) = bad {
            let x = g.position.get(k);
            let cause = if !x.is_finite() || !g.velocity.get(k).is_finite() {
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

    /// Rebuilds the neighbour list in the kernel.
    fn rebuild(&mut self) {
        let perm = crate::kernel::build::rebuild(
            &mut self.grains,
            &mut self.pairs,
            &self.world.domain,
            self.params.reorder,
            self.params.cell_order,
        );
        if let Some(perm) = perm {
            self.view_order_stale = true;
            self.view_motion_at = None;
            // The last sampled step's per-grain results follow their grains.
            for v in [&mut self.sampled_force, &mut self.sampled_torque] {
                if v.len() == perm.len() {
                    let old = std::mem::take(v);
                    *v = perm.iter().map(|&p| old[p as usize]).collect();
                }
            }
            if self.sampled_normal_force_sum.len() == perm.len() {
                let old = std::mem::take(&mut self.sampled_normal_force_sum);
                self.sampled_normal_force_sum = perm.iter().map(|&p| old[p as usize]).collect();
            }
        }
    }

    /// Loads `world.grains` into the kernel (after modules changed it at a stage start,
    /// or after a restore).
    fn load_view(&mut self) {
        let n_before = self.grains.len();
        self.grains.load(&self.world.grains);
        let g = &self.world.grains;
        self.sampled_force.clone_from(&g.force);
        self.sampled_torque.clone_from(&g.torque);
        self.sampled_normal_force_sum.clone_from(&g.normal_force_sum);
        if g.len() != n_before {
            self.drift = None;
        }
        self.view_order_stale = false;
        self.view_motion_at = Some(self.world.step);
    }

    /// Brings the whole of `world.grains` up to date with the kernel.
    fn sync_view(&mut self) {
        let h = &self.grains;
        let g = &mut self.world.grains;
        let n = h.len();
        if self.view_order_stale || g.len() != n {
            g.id.clone_from(&h.id);
            g.radius.clone_from(&h.radius);
            g.mass.clone_from(&h.mass);
            g.inertia.clone_from(&h.inertia);
            g.flags = h.flags.iter().map(|&f| GrainFlags(f)).collect();
        }
        h.position.write_into(&mut g.position);
        h.velocity.write_into(&mut g.velocity);
        h.angular_velocity.write_into(&mut g.angular_velocity);
        h.acceleration.write_into(&mut g.acceleration);
        h.angular_acceleration.write_into(&mut g.angular_acceleration);
        h.displacement.write_into(&mut g.displacement);
        let fill = |dst: &mut Vec<DVec3>, src: &[DVec3]| {
            if src.len() == n {
                dst.clear();
                dst.extend_from_slice(src);
            } else {
                dst.clear();
                dst.resize(n, DVec3::ZERO);
            }
        };
        fill(&mut g.force, &self.sampled_force);
        fill(&mut g.torque, &self.sampled_torque);
        if self.sampled_normal_force_sum.len() == n {
            g.normal_force_sum.clone_from(&self.sampled_normal_force_sum);
        } else {
            g.normal_force_sum.clear();
            g.normal_force_sum.resize(n, 0.0);
        }
        self.view_order_stale = false;
        self.view_motion_at = Some(self.world.step);
    }

    /// Brings the view's positions, velocities and angular velocities up to date (the
    /// whole view when the grain order changed), for modules that read them each step.
    fn sync_view_motion(&mut self) {
        if self.view_motion_at == Some(self.world.step) && !self.view_order_stale {
            return;
        }
        if self.view_order_stale || self.world.grains.len() != self.grains.len() {
            self.sync_view();
            return;
        }
        let h = &self.grains;
        let g = &mut self.world.grains;
        h.position.write_into(&mut g.position);
        h.velocity.write_into(&mut g.velocity);
        h.angular_velocity.write_into(&mut g.angular_velocity);
        self.view_motion_at = Some(self.world.step);
    }

    #[inline]
    fn clock(&self) -> Option<Instant> {
        self.time_phases.then(Instant::now)
    }

    /// One time step; `world.grains` is up to date afterwards (tests and tools that
    /// step by hand read it). [`Model::advance`] steps without that copy.
    pub fn step(&mut self) -> Result<(), ModelError> {
        let r = self.step_inner(true);
        self.sync_view();
        r
    }

    /// One time step; `sampled`: write the per-pair and per-grain diagnostics (normal
    /// forces, overlaps, force and torque sums) that observers and frames read.
    fn step_inner(&mut self, sampled: bool) -> Result<(), ModelError> {
        let dt = self.world.dt;
        let t0 = self.clock();
        // 1. The drift since the last build comes from the previous step's sweep (a
        //    pass of its own only after a stage change, a restore or a forced rebuild).
        let drift_sq = match self.drift {
            Some((builds, d)) if builds == self.pairs.builds => d,
            _ => self.grains.max_drift_sq(&self.world.domain),
        };
        let half_skin = 0.5 * self.pairs.skin;
        if !(drift_sq <= half_skin * half_skin) {
            self.check_state()?;
            self.rebuild();
        }
        let t1 = self.clock();

        // 3. The law sees this step's grains; then the grain-wall contacts and the
        //    modules' hooks (ice-wall load, Eq 12, ...).
        self.contact.begin_step(&self.grains.arrays());
        let mut wall_overlap = 0.0f64;
        if self.world.walls.walls.is_empty() {
            self.wall_contacts.clear();
        } else {
            let walls = &self.world.walls.walls;
            self.wall_candidates.refresh(walls, &self.grains, self.pairs.builds, self.pairs.skin, &self.world.domain);
            crate::kernel::sweep::wall_contacts(&self.grains, walls, &self.wall_candidates.grains, &mut self.wall_contacts);
            let ctx = WallContext { grains: self.grains.arrays(), domain: &self.world.domain, dt };
            self.contact.wall_forces(&ctx, &mut self.wall_contacts);
            self.contact_failure()?;
            for wall in self.world.walls.walls.iter_mut() {
                wall.grain_force = 0.0;
            }
            for c in &self.wall_contacts {
                let wall = &mut self.world.walls.walls[c.wall as usize];
                wall.grain_force += c.force;
                wall_overlap = wall_overlap.max(c.overlap / self.grains.radius[c.grain as usize]);
            }
        }
        let touching = self.boundaries.iter().any(|b| b.active && b.module.touches_grains_each_step())
            || self.fluids.iter().any(|f| f.active);
        if touching {
            // The accumulators start with the wall contacts, as the sweep would.
            self.sync_view_motion();
            let g = &mut self.world.grains;
            g.force.clear();
            g.force.resize(g.len(), DVec3::ZERO);
            g.torque.clear();
            g.torque.resize(g.len(), DVec3::ZERO);
            for c in &self.wall_contacts {
                g.force[c.grain as usize] += self.world.walls.walls[c.wall as usize].normal * c.force;
            }
        }
        for b in self.boundaries.iter_mut().filter(|b| b.active) {
            b.module.apply_forces(&mut self.world);
        }
        for f in self.fluids.iter_mut().filter(|f| f.active) {
            f.module.apply_forces(&mut self.world);
        }
        if touching && (self.world.grains.force.len() != self.grains.len() || self.world.grains.torque.len() != self.grains.len())
        {
            return Err(ModelError::Setup("a module changed the number of grains during a step".into()));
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
        let t3 = self.clock();

        // 2 and 5. The pair rows and the grain pass (fused by default).
        let (pair_overlap, maxima, pair_secs) = {
            let sp = SweepParams {
                dt,
                gravity: self.world.gravity,
                rotation: self.params.rotation,
                first,
                domain: &self.world.domain,
                walls: &self.world.walls.walls,
                wall_contacts: &self.wall_contacts,
            };
            let start = if touching {
                ForceStart::Accumulators(&self.world.grains.force, &self.world.grains.torque)
            } else {
                ForceStart::Walls
            };
            let out = sampled.then_some(Sampled {
                force: &mut self.sampled_force,
                torque: &mut self.sampled_torque,
                normal_force_sum: &mut self.sampled_normal_force_sum,
            });
            crate::kernel::step::run(
                self.step_mode,
                &*self.contact,
                &self.world.domain,
                &mut self.grains,
                &mut self.pairs,
                &sp,
                start,
                out,
            )
        };
        self.contact_failure()?;
        self.view_motion_at = None;
        self.drift = Some((self.pairs.builds, maxima.drift_sq));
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
        self.last_max_overlap = pair_overlap.max(wall_overlap);
        let max_move = maxima.move_sq.sqrt();
        self.last_max_step_move = max_move;
        let t4 = self.clock();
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
        if self.fluids.iter().any(|f| f.active) {
            self.sync_view_motion();
        }
        let t5 = self.clock();
        for f in self.fluids.iter_mut().filter(|f| f.active) {
            f.module.step(&self.world)?;
        }
        self.world.time += dt;
        self.world.step += 1;
        if self.view_motion_at.is_some() {
            self.view_motion_at = Some(self.world.step);
        }
        if let (Some(t0), Some(t1), Some(t3), Some(t4), Some(t5)) = (t0, t1, t3, t4, t5) {
            let p = &mut self.phase_times;
            p.rebuild += (t1 - t0).as_secs_f64();
            p.walls_and_modules += (t3 - t1).as_secs_f64();
            let passes = (t4 - t3).as_secs_f64();
            match pair_secs {
                Some(ps) => {
                    p.pairs += ps;
                    p.gather_update += passes - ps;
                }
                None => p.fused += passes,
            }
            p.sync += (t5 - t4).as_secs_f64();
            p.fluid += t5.elapsed().as_secs_f64();
            p.steps += 1;
        }
        Ok(())
    }

    /// Heap bytes held by the kernel's grain and pair arrays, the view and the per-step
    /// buffers.
    pub fn memory_bytes(&self) -> usize {
        use std::mem::size_of;
        let n = self.world.grains.len();
        let view = n * esker_grain_bytes();
        let kernel = n * HotGrains::bytes_per_grain();
        let p = &self.pairs;
        let pairs = p.i.capacity() * 4
            + p.j.capacity() * 4
            + p.history.x.capacity() * 24
            + p.row.capacity() * 4
            + p.as_j_start.capacity() * 4
            + p.as_j.capacity() * 4
            + p.result.capacity_bytes()
            + p.sums.capacity() * std::mem::size_of::<crate::kernel::sweep::GrainSum>()
            + (p.normal_force.capacity() + p.overlap.capacity()) * 8
            + self.wall_contacts.capacity() * size_of::<WallContact>()
            + (self.sampled_force.capacity() + self.sampled_torque.capacity()) * 24
            + self.sampled_normal_force_sum.capacity() * 8;
        view + kernel + pairs
    }

    /// Heap bytes of the kernel alone (hot grain state, pairs and results), without the
    /// view and the sampled-step buffers.
    pub fn kernel_bytes(&self) -> usize {
        let n = self.grains.len();
        let p = &self.pairs;
        n * (HotGrains::bytes_per_grain() + HotPairs::bytes_per_grain()) + p.len() * HotPairs::bytes_per_pair()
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

    /// Brings the kernel in line with the view at a stage start or a resume.
    fn enter_stage(&mut self) -> Result<(), ModelError> {
        self.load_view();
        if self.grains.reference.len() != self.grains.len() || self.pairs.row.len() != self.grains.len() + 1 {
            self.check_state()?;
            self.rebuild();
            self.sync_view();
        }
        Ok(())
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
        // The first neighbour build (which sorts the grains into cell order) comes before
        // the modules start, so that they see the grains in the order the steps use (a
        // fluid's first porosity is then summed in the same order as the next ones).
        if self.pairs.row.len() != self.world.grains.len() + 1 {
            self.load_view();
            self.check_state()?;
            self.rebuild();
            self.sync_view();
        }
        for b in self.boundaries.iter_mut().filter(|b| b.active) {
            b.module.begin_stage(&mut self.world)?;
        }
        for f in self.fluids.iter_mut().filter(|f| f.active) {
            f.module.begin_stage(&mut self.world)?;
        }
        self.world.dt = self.choose_time_step()?;
        self.enter_stage()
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
        self.enter_stage()
    }

    fn advance(&mut self, until: f64, max_steps: u64) -> Result<AdvanceReport, ModelError> {
        let mut steps = 0;
        while self.world.time < until && steps < max_steps {
            // The last step before the caller looks writes the diagnostics (the same
            // test as the loop's, on the time the step will reach).
            let last = steps + 1 == max_steps || !(self.world.time + self.world.dt < until);
            if let Err(e) = self.step_inner(last) {
                self.sync_view();
                return Err(e);
            }
            steps += 1;
        }
        if steps > 0 {
            let t = self.clock();
            self.sync_view();
            if let Some(t) = t {
                self.phase_times.sync += t.elapsed().as_secs_f64();
            }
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
        let contacts = self.pairs.overlap.iter().filter(|&&o| o > 0.0).count();
        out.extend_from_slice(&[
            self.world.step as f64,
            self.world.dt,
            ke,
            mean_disp,
            max_disp,
            self.last_max_overlap,
            contacts as f64,
            self.pairs.builds as f64,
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

    fn as_any_mut(&mut self) -> Option<&mut dyn std::any::Any> {
        Some(self)
    }

    fn checkpoint(&self) -> Result<Vec<u8>, ModelError> {
        let ck = Checkpoint {
            world: self.world.clone(),
            neighbors: self.neighbor_list(),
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
        let n = self.world.grains.len();
        match HotPairs::from_neighbor_list(&ck.neighbors, n) {
            Some((pairs, reference)) => {
                self.pairs = pairs;
                self.load_view();
                self.grains.reference = reference;
            }
            None => {
                // A list that does not fit the grains: build it anew on the next step.
                self.pairs = HotPairs { skin: ck.neighbors.skin, builds: ck.neighbors.builds, ..Default::default() };
                self.load_view();
                self.grains.reference = Vec3s::default();
            }
        }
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
