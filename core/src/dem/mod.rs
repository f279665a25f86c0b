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
//!    (measured only when the sum of the steps' largest moves, a bound on the drift,
//!    passes half the skin: `drift::DriftBound`);
//! 2. pair forces of every candidate pair, block by block, through the [`ContactLaw`]
//!    into the per-pair result (force, torque on i, torque on j);
//! 3. grain-wall contacts (their normal forces, the wall reactions summed in grain
//!    order; on walls the law gives friction, the tangential springs carried from the
//!    last step, `friction`), then the boundary-condition and fluid modules' hooks (ice-wall load,
//!    Eq 12); modules that add grain forces get accumulators to add them to;
//! 4. dynamic walls' accelerations;
//! 5. one sweep per grain ([`crate::kernel::sweep`]): gather its pair results in a fixed
//!    order (no atomics), add gravity m g, the acceleration under the grain's constraints
//!    and the explicit third-order Taylor update (Kruggel-Emden et al. 2008) with the jerk
//!    from the backward difference of accelerations; it also returns the largest move
//!    (the drift bound adds it up);
//! 6. the fluid advances over the step.
//!
//! The scene's parts: the step and the view's upkeep (`step`), the grain-wall contact
//! candidates (`walls`), and the restart file with the checkpoint container
//! ([`encode_checkpoint`], [`decode_checkpoint`]; `checkpoint`).
//!
//! Δt follows Eq 13, Δt = ε / sqrt(max k / min m) (over the grains present and those a
//! pour may add, [`BoundaryCondition::grains_to_come`]). The run is stopped with a message
//! that names the cause and the fix when overlaps grow beyond `max_overlap` of a radius, a
//! grain moves more than half its radius in one step, a value becomes non-finite or a
//! grain leaves the box through a face that is not open.
//!
//! **Grains that come and go** (`step`). A grain whose centre has crossed one of the box's
//! open faces ([`DemScene::with_open_faces`], the scenario's `domain.open_faces`) is taken
//! out of the hot state at the next neighbour-list build, before the build: the pairs of
//! the remaining grains keep their springs (the list is renumbered, not rebuilt, so the
//! build carries them over by identity as usual), and the count goes to the `grains_lost`
//! observable, with one log line per step that removes some. A module that inserts grains
//! ([`BoundaryCondition::next_insertion`], the `pour` module) gets the up-to-date view
//! before the step its insertion is due; its grains are appended with fresh ids and the
//! list is built again before the step. Both are sequential and in grain order, so the
//! bits do not depend on the thread count; a scene with neither runs exactly as before
//! (no extra column, the same checkpoint bytes). Their counters (`grains_lost`, the next
//! free id) ride in the restart file after the checkpoint proper (`checkpoint`), only
//! when the scene has open faces or an inserting module.

use std::io::Write;
use std::path::{Path, PathBuf};

use glam::DVec3;
use rayon::prelude::*;

use crate::error::ModelError;
use crate::geometry::Domain;
use crate::kernel::{HotGrains, HotPairs};
use crate::model::{AdvanceReport, GrainView, Model, ObservableInfo};
use crate::neighbors::NeighborList;
use crate::kernel::step::StepMode;
use crate::plugin::{BoundaryCondition, ContactLaw, FluidCoupling, WallContact, World};
use crate::scenario::{IntegrationParameters, StageSpec};

pub use crate::kernel::{GRAIN_CHUNK, PAIR_CHUNK};

mod active;
mod checkpoint;
mod friction;
mod drift;
mod step;
mod time_step;
mod walls;

pub use checkpoint::{decode_checkpoint, encode_checkpoint, fnv1a, world_from_checkpoint};
use friction::WallFrictionState;
use walls::WallCandidates;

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
    /// Run the steps between two looks on the pairs that may touch only, when the law
    /// allows it ([`ContactLaw::zero_when_apart`]); the same bits as the full list (on by
    /// default; off gives the reference).
    pub active_pairs: bool,
    grains: HotGrains,
    pairs: HotPairs,
    wall_contacts: Vec<WallContact>,
    wall_candidates: WallCandidates,
    /// The tangential parts and springs of contacts on walls with friction.
    wall_friction: WallFrictionState,
    has_prev_acceleration: bool,
    last_max_overlap: f64,
    last_max_step_move: f64,
    stage_index: usize,
    /// How far any grain may have moved since the neighbour build numbered `.0`: an
    /// upper bound, m, that each step's largest move adds to (None: unknown, measure it).
    /// The drift itself is measured only when this bound passes half the skin.
    drift: Option<drift::DriftBound>,
    /// Measure the drift at every step instead of only when the bound passes half the
    /// skin (the reference the tests compare the bound with).
    exact_drift_each_step: bool,
    /// Per-grain results of the last sampled step (force, torque, contact-force sum).
    sampled_force: Vec<DVec3>,
    sampled_torque: Vec<DVec3>,
    sampled_normal_force_sum: Vec<f64>,
    /// The view's grain order differs from the kernel's (a rebuild reordered the grains
    /// since the view was last brought up to date in full).
    view_order_stale: bool,
    /// Which faces grains may leave through ([`crate::scenario::FACE_NAMES`] order).
    open_faces: [bool; 6],
    /// Grains removed through open faces so far.
    grains_lost: u64,
    /// Whether some boundary module inserts grains ([`BoundaryCondition::inserts_grains`]).
    inserts: bool,
    /// The id the next inserted grain gets (one above every id the scene has had).
    next_id: u32,
    /// The step count at which the view's positions and velocities were last brought up
    /// to date (None: not since the last change).
    view_motion_at: Option<u64>,
    /// The fluid (index into `fluids`) whose force on the grains this step is a field of
    /// its own ([`FluidCoupling::prepare_grain_forces`]), added by the kernel after the
    /// wall contacts; None: the modules add their forces into the view's accumulators.
    fluid_field: Option<usize>,
    /// The view's angular velocities lag behind its positions and velocities (the last
    /// motion copy left them out: no per-step module reads them).
    view_spin_stale: bool,
    /// The pairs of the list that may touch, which the steps between two looks run on
    /// (None: the full list; see [`active`]).
    active: active::Active,
    /// Pairs in the active set of the last filter (0: none yet).
    last_active_count: usize,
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
        let inserts = boundaries.iter().any(|b| b.module.inserts_grains());
        let next_id = next_free_id(&world.grains);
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
            wall_friction: WallFrictionState::default(),
            has_prev_acceleration: false,
            last_max_overlap: 0.0,
            last_max_step_move: 0.0,
            stage_index: 0,
            drift: None,
            exact_drift_each_step: false,
            sampled_force: Vec::new(),
            sampled_torque: Vec::new(),
            sampled_normal_force_sum: Vec::new(),
            view_order_stale: false,
            view_motion_at: None,
            fluid_field: None,
            view_spin_stale: false,
            open_faces: [false; 6],
            grains_lost: 0,
            inserts,
            next_id,
            active: active::Active::Full,
            active_pairs: true,
            last_active_count: 0,
        }
    }

    /// Opens faces of the box ([`crate::scenario::FACE_NAMES`] order: x-, x+, y-, y+, z-,
    /// z+): grains whose centre crosses one are removed and counted (`grains_lost`)
    /// instead of stopping the run. Faces of periodic axes are ignored.
    pub fn with_open_faces(mut self, open: [bool; 6]) -> Self {
        let periodic = self.world.domain.periodic;
        for (k, o) in open.iter().enumerate() {
            self.open_faces[k] = *o && !periodic[k / 2];
        }
        self
    }

    /// Grains removed through open faces so far.
    pub fn grains_lost(&self) -> u64 {
        self.grains_lost
    }

    /// Whether grains may come or go in this scene (open faces or an inserting module):
    /// it then reports `grains` (and `grains_lost` with open faces) and its checkpoints
    /// carry the counters.
    fn grains_vary(&self) -> bool {
        self.inserts || self.open_faces.iter().any(|&o| o)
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

    /// The neighbour list in its file form (as checkpoints store it), with the live
    /// springs of the active pairs.
    pub fn neighbor_list(&self) -> NeighborList {
        match &self.active {
            active::Active::On(a) => {
                let mut nl = self.pairs.to_neighbor_list(&self.grains.reference);
                let h = a.merged_history(&self.pairs);
                for (k, s) in nl.history.iter_mut().enumerate() {
                    *s = h.get(k);
                }
                nl
            }
            _ => self.pairs.to_neighbor_list(&self.grains.reference),
        }
    }

    /// Pairs the steps between two looks ran the contact law on at the last filter
    /// (those that may touch; the full list's count when no filter has run).
    pub fn active_pair_count(&self) -> usize {
        match &self.active {
            active::Active::On(a) => a.len(),
            _ if self.last_active_count > 0 => self.last_active_count,
            _ => self.pairs.len(),
        }
    }

    /// Measure the drift since the last neighbour build at every step (`true`) instead of
    /// only when the bound on it passes half the skin (the default). Both rebuild at the
    /// same steps; tests compare them.
    pub fn set_exact_drift_each_step(&mut self, exact: bool) {
        self.exact_drift_each_step = exact;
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
        self.stable_time_step_of(&self.world.grains)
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
        let active = match &self.active {
            active::Active::On(a) => {
                a.pairs.sums.capacity() * std::mem::size_of::<crate::kernel::sweep::GrainSum>()
                    + (a.pairs.normal_force.capacity() + a.pairs.overlap.capacity()) * 8
            }
            _ => 0,
        };
        view + kernel + pairs + self.active_bytes() + active
    }

    /// Heap bytes of the active pairs (their pairs, springs, full-list indices, rows and
    /// as-`j` lists; 0 while the full list is in use).
    fn active_bytes(&self) -> usize {
        match &self.active {
            active::Active::On(a) => a.len() * (HotPairs::bytes_per_pair() + 4) + (self.grains.len() + 1) * 12,
            _ => 0,
        }
    }

    /// Heap bytes of the kernel alone (hot grain state, pairs and results, the active
    /// pairs), without the view and the sampled-step buffers.
    pub fn kernel_bytes(&self) -> usize {
        let n = self.grains.len();
        let p = &self.pairs;
        n * (HotGrains::bytes_per_grain() + HotPairs::bytes_per_grain()) + p.len() * HotPairs::bytes_per_pair() + self.active_bytes()
    }

    fn core_observables(&self) -> Vec<ObservableInfo> {
        let mut v = vec![
            ObservableInfo::new("step", "1", "time steps taken"),
            ObservableInfo::new("time_step", "s", "time step Δt (Eq 13)"),
            ObservableInfo::new("kinetic_energy", "J", "translational + rotational kinetic energy of the grains"),
            ObservableInfo::new("mean_displacement", "m", "mean grain displacement since the start of the stage (Fig 5)"),
            ObservableInfo::new("max_displacement", "m", "largest grain displacement since the start of the stage"),
            ObservableInfo::new("max_overlap", "1", "largest overlap in the last step, as a fraction of the smaller radius"),
            ObservableInfo::new("contacts", "1", "grain-grain contacts with positive overlap"),
            ObservableInfo::new("neighbor_rebuilds", "1", "neighbour-list rebuilds so far"),
        ];
        if self.grains_vary() {
            v.push(ObservableInfo::new("grains", "1", "grains in the scene"));
        }
        if self.open_faces.iter().any(|&o| o) {
            v.push(ObservableInfo::new("grains_lost", "1", "grains removed through the box's open faces so far"));
        }
        v
    }

    /// Brings the kernel in line with the view at a stage start or a resume.
    fn enter_stage(&mut self) -> Result<(), ModelError> {
        self.load_view();
        if self.grains.reference.len() != self.grains.len() || self.pairs.row.len() != self.grains.len() + 1 {
            self.remove_lost();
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
            self.remove_lost();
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
        let mut v = self.core_observables();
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
        // From the list the last step ran on (the pairs left out of the active ones are
        // apart).
        let overlaps = match &self.active {
            active::Active::On(a) => a.overlaps(),
            _ => &self.pairs.overlap[..],
        };
        let contacts = overlaps.iter().filter(|&&o| o > 0.0).count();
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
        if self.grains_vary() {
            out.push(g.len() as f64);
        }
        if self.open_faces.iter().any(|&o| o) {
            out.push(self.grains_lost as f64);
        }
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
        self.write_restart()
    }

    fn restore(&mut self, bytes: &[u8]) -> Result<(), ModelError> {
        self.read_restart(bytes)
    }
}

/// One above the largest id of `g` (0 without grains).
pub(super) fn next_free_id(g: &crate::grains::GrainSet) -> u32 {
    g.id.iter().max().map_or(0, |&m| m.saturating_add(1))
}

fn esker_grain_bytes() -> usize {
    crate::grains::GrainSet::bytes_per_grain()
}

