//! The grain scene's time step ([`DemScene::step`]) and what it needs around the
//! kernel: the neighbour rebuild, the view (`world.grains`) kept in line with the
//! kernel's hot state, grains removed through open faces and inserted by modules, and the
//! checks that stop an unstable run with its cause and fix. The order of one step is in
//! the parent module's overview.

use std::time::Instant;

use glam::DVec3;
use rayon::prelude::*;

use super::DemScene;
use crate::error::ModelError;
use crate::geometry::WallMotion;
use crate::grains::{GrainFlags, GrainSet};
use crate::kernel::Vec3s;
use crate::scenario::FACE_NAMES;
use crate::kernel::sweep::{ForceStart, Sampled, SweepParams};
use crate::kernel::GRAIN_CHUNK;
use crate::plugin::WallContext;

impl DemScene {
    /// Stops the run when the contact law reported a failure (e.g. a dynamic plugin
    /// that panicked).
    pub(super) fn contact_failure(&self) -> Result<(), ModelError> {
        match self.contact.failure() {
            Some(message) => Err(ModelError::Module { module: self.contact.name().to_string(), message }),
            None => Ok(()),
        }
    }

    pub(super) fn unstable(&self, cause: String, hint: &str) -> ModelError {
        ModelError::Unstable { time: self.world.time, step: self.world.step, cause, hint: hint.to_string() }
    }

    pub(super) fn check_state(&self) -> Result<(), ModelError> {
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

    /// Takes the grains whose centre has crossed an open face out of the hot state (the
    /// pairs of the others renumbered with their springs, so that the next build carries
    /// them over), counts them in `grains_lost` and logs one line. Called before each
    /// neighbour build; does nothing without open faces.
    pub(super) fn remove_lost(&mut self) {
        self.use_full_list();
        if !self.open_faces.iter().any(|&o| o) {
            return;
        }
        let (open, d) = (self.open_faces, self.world.domain);
        let g = &self.grains;
        let n = g.len();
        // The face a grain left through (the first open one its centre is beyond).
        let face = |k: usize| -> Option<usize> {
            let x = g.position.get(k);
            (0..6).find(|&f| {
                let a = f / 2;
                open[f] && if f % 2 == 0 { x[a] < d.lo[a] } else { x[a] > d.hi[a] }
            })
        };
        let lost: Vec<(u32, usize)> = (0..n)
            .into_par_iter()
            .with_min_len(GRAIN_CHUNK)
            .filter_map(|k| face(k).map(|f| (k as u32, f)))
            .collect();
        if lost.is_empty() {
            return;
        }
        let mut per_face = [0u64; 6];
        let mut gone = vec![false; n];
        for &(k, f) in &lost {
            per_face[f] += 1;
            gone[k as usize] = true;
        }
        let keep: Vec<u32> = (0..n as u32).filter(|&k| !gone[k as usize]).collect();
        // Old index -> new index (u32::MAX: removed); monotone, so the pairs stay sorted.
        let mut new_index = vec![u32::MAX; n];
        for (new, &old) in keep.iter().enumerate() {
            new_index[old as usize] = new as u32;
        }
        let p = &mut self.pairs;
        if p.row.len() == n + 1 && p.history.len() == p.len() {
            let (mut i, mut j, mut h) = (Vec::with_capacity(p.len()), Vec::with_capacity(p.len()), Vec::with_capacity(p.len()));
            for q in 0..p.len() {
                let (a, b) = (new_index[p.i[q] as usize], new_index[p.j[q] as usize]);
                if a != u32::MAX && b != u32::MAX {
                    i.push(a);
                    j.push(b);
                    h.push(p.history.get(q));
                }
            }
            p.i = i;
            p.j = j;
            p.history = Vec3s::from_dvec3(&h);
            p.index(keep.len());
        } else {
            // A list of other grains (a module changed them at a stage start): nothing
            // to carry over by index; the build that follows starts it afresh.
            p.i.clear();
            p.j.clear();
            p.history = Vec3s::default();
        }
        let mut reference = std::mem::take(&mut self.grains.reference);
        if reference.len() == n {
            reference.permute(&keep);
        } else {
            reference = Vec3s::default();
        }
        self.grains.permute(&keep);
        self.grains.reference = reference;
        for v in [&mut self.sampled_force, &mut self.sampled_torque] {
            if v.len() == n {
                let old = std::mem::take(v);
                *v = keep.iter().map(|&k| old[k as usize]).collect();
            }
        }
        if self.sampled_normal_force_sum.len() == n {
            let old = std::mem::take(&mut self.sampled_normal_force_sum);
            self.sampled_normal_force_sum = keep.iter().map(|&k| old[k as usize]).collect();
        }
        self.view_order_stale = true;
        self.view_motion_at = None;
        self.drift = None;
        self.wall_candidates = Default::default();
        self.grains_lost += lost.len() as u64;
        let faces: Vec<String> =
            (0..6).filter(|&f| per_face[f] > 0).map(|f| format!("{}: {}", FACE_NAMES[f], per_face[f])).collect();
        crate::log::message(&format!(
            "t = {:.6e} s (step {}): {} grain{} left through open faces ({}); {} lost so far, {} remain",
            self.world.time,
            self.world.step,
            lost.len(),
            if lost.len() == 1 { "" } else { "s" },
            faces.join(", "),
            self.grains_lost,
            keep.len()
        ));
    }

    /// Lets the active modules whose insertion is due add their grains
    /// ([`crate::plugin::BoundaryCondition::insert_grains`]) before the step: the view is
    /// brought up to date for them, their grains are appended with fresh ids and loaded
    /// into the kernel, and the neighbour list is built again.
    fn insert_due(&mut self) -> Result<(), ModelError> {
        let now = self.world.time;
        let due = |b: &super::ScheduledBoundary| b.active && b.module.next_insertion().is_some_and(|t| now >= t);
        if !self.boundaries.iter().any(due) {
            return Ok(());
        }
        self.sync_view();
        let mut added = 0usize;
        for k in 0..self.boundaries.len() {
            if !due(&self.boundaries[k]) {
                continue;
            }
            let mut new = GrainSet::new();
            let b = &mut self.boundaries[k];
            b.module.insert_grains(&self.world, &mut new)?;
            let name = b.module.name().to_string();
            let m = new.len();
            let lens = [
                new.id.len(), new.mass.len(), new.inertia.len(), new.position.len(), new.velocity.len(),
                new.angular_velocity.len(), new.flags.len(),
            ];
            if lens.iter().any(|&l| l != m) {
                return Err(ModelError::Module { module: name, message: "inserted grains with arrays of different lengths".into() });
            }
            for q in 0..m {
                let ok = new.radius[q] > 0.0
                    && new.mass[q] > 0.0
                    && new.inertia[q] > 0.0
                    && new.radius[q].is_finite()
                    && new.mass[q].is_finite()
                    && new.inertia[q].is_finite()
                    && new.position[q].is_finite()
                    && new.velocity[q].is_finite()
                    && new.angular_velocity[q].is_finite();
                if !ok {
                    return Err(ModelError::Module {
                        module: name,
                        message: format!("inserted a grain with a non-positive or non-finite radius, mass or inertia, or a non-finite position or velocity (grain {q} of the batch)"),
                    });
                }
            }
            let g = &mut self.world.grains;
            for q in 0..m {
                g.id.push(self.next_id);
                self.next_id = self.next_id.checked_add(1).ok_or_else(|| ModelError::Module {
                    module: name.clone(),
                    message: "grain ids ran out (2^32 grains inserted)".into(),
                })?;
                g.radius.push(new.radius[q]);
                g.mass.push(new.mass[q]);
                g.inertia.push(new.inertia[q]);
                g.position.push(new.position[q]);
                g.velocity.push(new.velocity[q]);
                g.angular_velocity.push(new.angular_velocity[q]);
                g.acceleration.push(self.world.gravity);
                g.angular_acceleration.push(DVec3::ZERO);
                g.force.push(DVec3::ZERO);
                g.torque.push(DVec3::ZERO);
                g.displacement.push(DVec3::ZERO);
                g.normal_force_sum.push(0.0);
                g.flags.push(new.flags[q]);
            }
            added += m;
        }
        if added > 0 {
            self.load_view();
            self.rebuild();
        }
        Ok(())
    }

    /// Rebuilds the neighbour list in the kernel.
    pub(super) fn rebuild(&mut self) {
        self.use_full_list();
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
    pub(super) fn load_view(&mut self) {
        self.use_full_list();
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
        self.view_spin_stale = false;
        self.view_motion_at = Some(self.world.step);
    }

    /// Brings the whole of `world.grains` up to date with the kernel.
    pub(super) fn sync_view(&mut self) {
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
        self.view_spin_stale = false;
        self.view_motion_at = Some(self.world.step);
    }

    /// Brings the view up to date for per-step modules: its positions and velocities
    /// ([`DemScene::sync_view_motion`]), or, for modules that read them from the kernel
    /// (`kernel_motion`), only its ids, radii and masses, which change when the grains
    /// are reordered or their number changes (then the whole view is copied).
    fn sync_view_for(&mut self, kernel_motion: bool) {
        if !kernel_motion {
            self.sync_view_motion();
        } else if self.view_order_stale || self.world.grains.len() != self.grains.len() {
            self.sync_view();
        }
    }

    /// Whether a module that runs each step reads the grains' angular velocities.
    fn per_step_spin(&self) -> bool {
        self.boundaries
            .iter()
            .any(|b| b.active && b.module.touches_grains_each_step() && b.module.reads_angular_velocity())
            || self.fluids.iter().any(|f| f.active && f.module.reads_angular_velocity())
    }

    /// Brings the view's positions and velocities up to date, and its angular
    /// velocities when a per-step module reads them (the whole view when the grain
    /// order changed), for modules that read them each step.
    pub(super) fn sync_view_motion(&mut self) {
        let spin = self.per_step_spin();
        if self.view_motion_at == Some(self.world.step) && !self.view_order_stale && !(spin && self.view_spin_stale) {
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
        if spin {
            h.angular_velocity.write_into(&mut g.angular_velocity);
        }
        self.view_spin_stale = !spin;
        self.view_motion_at = Some(self.world.step);
    }

    #[inline]
    pub(super) fn clock(&self) -> Option<Instant> {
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
    pub(super) fn step_inner(&mut self, sampled: bool) -> Result<(), ModelError> {
        let dt = self.world.dt;
        let t0 = self.clock();
        if self.inserts {
            self.insert_due()?;
        }
        self.rebuild_if_drifted()?;
        let t1 = self.clock();
        let (wall_overlap, touching) = self.walls_and_modules(dt)?;
        let first = self.dynamic_wall_accelerations();
        let t3 = self.clock();
        let (pair_overlap, max_move, pair_secs) = self.passes(dt, first, touching, sampled)?;
        self.move_dynamic_walls(dt);
        self.has_prev_acceleration = true;
        self.last_max_overlap = pair_overlap.max(wall_overlap);
        self.last_max_step_move = max_move;
        let t4 = self.clock();
        self.check_step(max_move)?;

        // 6. Fluid.
        let kernel_motion = self.fluids.iter().filter(|f| f.active).all(|f| f.module.reads_kernel_motion());
        if self.fluids.iter().any(|f| f.active) {
            self.sync_view_for(kernel_motion);
        }
        let t5 = self.clock();
        let motion = self.grains.motion();
        for f in self.fluids.iter_mut().filter(|f| f.active) {
            if kernel_motion {
                f.module.step_with_motion(&self.world, motion)?;
            } else {
                f.module.step(&self.world)?;
            }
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

    /// Step part 1: rebuilds the neighbour list when some grain moved half the skin since
    /// the last build. The drift comes from the previous step's sweep (a pass of its own
    /// only after a stage change, a restore or a forced rebuild).
    fn rebuild_if_drifted(&mut self) -> Result<(), ModelError> {
        let half_skin = 0.5 * self.pairs.skin;
        let within = matches!(self.drift, Some(b) if b.builds == self.pairs.builds && b.bound <= half_skin);
        if within && !self.exact_drift_each_step {
            return Ok(());
        }
        // The bound passed half the skin (or is unknown): measure the drift, and rebuild
        // on the same test as always.
        let drift_sq = self.grains.max_drift_sq(&self.world.domain);
        if !(drift_sq <= half_skin * half_skin) {
            self.remove_lost();
            self.check_state()?;
            self.rebuild();
            self.drift = super::drift::DriftBound::measured(self.pairs.builds, 0.0, &self.grains.radius, &self.world.domain);
        } else {
            self.drift = super::drift::DriftBound::measured(self.pairs.builds, drift_sq, &self.grains.radius, &self.world.domain);
        }
        Ok(())
    }

    /// Step part 3: the law sees this step's grains; then the grain-wall contacts (their
    /// reactions summed on the walls in grain order) and the modules' hooks (ice-wall
    /// load, Eq 12, ...). Returns the largest wall overlap as a fraction of a radius, and
    /// whether some module adds grain forces this step (they then start from
    /// accumulators in the view).
    fn walls_and_modules(&mut self, dt: f64) -> Result<(f64, bool), ModelError> {
        self.contact.begin_step(&self.grains.arrays());
        let mut wall_overlap = 0.0f64;
        if self.world.walls.walls.is_empty() {
            self.wall_contacts.clear();
            self.wall_friction.clear();
        } else {
            let walls = &self.world.walls.walls;
            self.wall_candidates.refresh(walls, &self.grains, self.pairs.builds, self.pairs.skin, &self.world.domain);
            crate::kernel::sweep::wall_contacts(&self.grains, walls, &self.wall_candidates.grains, &mut self.wall_contacts);
            let ctx = WallContext { grains: self.grains.arrays(), domain: &self.world.domain, dt };
            self.contact.wall_forces(&ctx, &mut self.wall_contacts);
            self.contact_failure()?;
            if self.wall_friction.prepare(&*self.contact, walls, &self.grains, &self.wall_contacts) {
                self.contact.wall_friction_forces(&ctx, &self.wall_contacts, &mut self.wall_friction.entries);
                self.contact_failure()?;
                self.wall_friction.keep(&self.grains, &self.wall_contacts);
            }
            for wall in self.world.walls.walls.iter_mut() {
                wall.grain_force = 0.0;
            }
            for c in &self.wall_contacts {
                let wall = &mut self.world.walls.walls[c.wall as usize];
                wall.grain_force += c.force;
                wall_overlap = wall_overlap.max(c.overlap / self.grains.radius[c.grain as usize]);
            }
        }
        // One active fluid and no module that touches the grains each step: the fluid may
        // keep its force as a field that the kernel adds after the wall contacts (the
        // same sums, without clearing, filling and reading the view's accumulators).
        let boundary_touches = self.boundaries.iter().any(|b| b.active && b.module.touches_grains_each_step());
        let mut fluids = self.fluids.iter().enumerate().filter(|(_, f)| f.active).map(|(k, _)| k);
        let (first_fluid, more_fluids) = (fluids.next(), fluids.next().is_some());
        self.fluid_field = None;
        if let (Some(k), false, false) = (first_fluid, more_fluids, boundary_touches) {
            self.sync_view_for(self.fluids[k].module.reads_kernel_motion());
            let motion = self.grains.motion();
            if self.fluids[k].module.prepare_grain_forces(&self.world, motion) {
                if self.fluids[k].module.grain_forces().len() != self.grains.len() {
                    return Err(ModelError::Module {
                        module: self.fluids[k].module.name().to_string(),
                        message: "gave grain forces for another number of grains".into(),
                    });
                }
                self.fluid_field = Some(k);
            }
        }
        let touching = (boundary_touches || first_fluid.is_some()) && self.fluid_field.is_none();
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
            for (c, e) in self.wall_contacts.iter().zip(&self.wall_friction.entries) {
                if e.friction > 0.0 {
                    let i = c.grain as usize;
                    g.force[i] += e.force;
                    g.torque[i] += e.torque(self.grains.radius[i]);
                }
            }
        }
        for b in self.boundaries.iter_mut().filter(|b| b.active) {
            b.module.apply_forces(&mut self.world);
        }
        let field = self.fluid_field;
        for (_, f) in self.fluids.iter_mut().enumerate().filter(|(k, f)| f.active && Some(*k) != field) {
            f.module.apply_forces(&mut self.world);
        }
        if touching && (self.world.grains.force.len() != self.grains.len() || self.world.grains.torque.len() != self.grains.len())
        {
            return Err(ModelError::Setup("a module changed the number of grains during a step".into()));
        }
        Ok((wall_overlap, touching))
    }

    /// Step part 4: dynamic walls' accelerations from the external load and the grains'
    /// push. Returns whether this is the first step (no previous accelerations).
    fn dynamic_wall_accelerations(&mut self) -> bool {
        let first = !self.has_prev_acceleration;
        for wall in self.world.walls.walls.iter_mut() {
            if let WallMotion::Dynamic { mass } = wall.motion {
                wall.acceleration = (wall.external_force - wall.grain_force) / mass;
                if first {
                    wall.prev_acceleration = wall.acceleration;
                }
            }
        }
        first
    }

    /// Step parts 2 and 5: the pair rows and the grain pass (fused by default) in the
    /// kernel. Returns the largest pair overlap (fraction of the smaller radius), the
    /// largest move of a grain in radii, and the pair pass's seconds when it ran apart.
    fn passes(&mut self, dt: f64, first: bool, touching: bool, sampled: bool) -> Result<(f64, f64, Option<f64>), ModelError> {
        self.choose_pairs();
        let sp = SweepParams {
            // The drift is bounded by the moves (`DriftBound`), not measured per step.
            drift: false,
            dt,
            gravity: self.world.gravity,
            rotation: self.params.rotation,
            first,
            domain: &self.world.domain,
            walls: &self.world.walls.walls,
            wall_contacts: &self.wall_contacts,
            wall_friction: &self.wall_friction.entries,
        };
        let start = match (touching, self.fluid_field) {
            (true, _) => ForceStart::Accumulators(&self.world.grains.force, &self.world.grains.torque),
            (false, Some(k)) => ForceStart::WallsThen(self.fluids[k].module.grain_forces()),
            (false, None) => ForceStart::Walls,
        };
        let out = sampled.then_some(Sampled {
            force: &mut self.sampled_force,
            torque: &mut self.sampled_torque,
            normal_force_sum: &mut self.sampled_normal_force_sum,
        });
        let pairs = match &mut self.active {
            super::active::Active::On(a) => &mut a.pairs,
            _ => &mut self.pairs,
        };
        let (pair_overlap, maxima, pair_secs) = crate::kernel::step::run(
            self.step_mode,
            &*self.contact,
            &self.world.domain,
            &mut self.grains,
            pairs,
            &sp,
            start,
            out,
        );
        self.contact_failure()?;
        self.view_motion_at = None;
        if let Some(b) = self.drift.as_mut() {
            b.add_step(maxima.move_sq);
        }
        self.spend_budget(maxima.move_sq.sqrt());
        Ok((pair_overlap, maxima.move_sq.sqrt(), pair_secs))
    }

    /// Moves the dynamic walls over the step (the same third-order Taylor update as the
    /// grains').
    fn move_dynamic_walls(&mut self, dt: f64) {
        for wall in self.world.walls.walls.iter_mut() {
            if let WallMotion::Dynamic { .. } = wall.motion {
                let jerk = (wall.acceleration - wall.prev_acceleration) / dt;
                let ds = wall.velocity * dt + wall.acceleration * dt * dt / 2.0 + jerk * dt * dt * dt / 6.0;
                wall.velocity += wall.acceleration * dt + jerk * dt * dt / 2.0;
                wall.offset += ds;
                wall.prev_acceleration = wall.acceleration;
            }
        }
    }

    /// Stops the run when an overlap passed `max_overlap` or a grain moved more than half
    /// its radius (`max_move`, radii) in the step.
    fn check_step(&self, max_move: f64) -> Result<(), ModelError> {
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
        Ok(())
    }
}

