//! `darcy` as the engine sees it ([`FluidCoupling`]): the fluid step every
//! `step_interval` grain steps, the Eq 12 force on the grains every step, the `fluid_*`
//! observables, the per-grain fields and the `.vti` grid frames of the field output, and
//! the checkpointed state.

use esker_core::error::ModelError;
use esker_core::model::ObservableInfo;
use esker_core::plugin::{FluidCoupling, GrainMotion, World};
use glam::DVec3;

use crate::points::SplitPoints;
use crate::Darcy;

impl Darcy {
    /// Counts a grain step; the length of the fluid step (s) when one is due.
    fn due(&mut self, world: &World) -> Option<f64> {
        self.state.pending_steps += 1;
        self.state.pending_time += world.dt;
        if self.state.pending_steps < self.params.step_interval {
            return None;
        }
        let dt = self.state.pending_time;
        self.state.pending_steps = 0;
        self.state.pending_time = 0.0;
        Some(dt)
    }
}

impl FluidCoupling for Darcy {
    fn name(&self) -> &str {
        "darcy"
    }

    fn begin_stage(&mut self, world: &mut World) -> Result<(), ModelError> {
        // The fluid starts from its initial condition in the first stage it is active
        // in and carries its pressure over into later ones.
        if !self.state.initialized {
            self.initialize(world)?;
        } else {
            self.rebase_top(world);
        }
        Ok(())
    }

    fn step(&mut self, world: &World) -> Result<(), ModelError> {
        if !self.state.initialized {
            self.initialize(world)?;
        }
        match self.due(world) {
            Some(dt) => self.fluid_step(world, dt),
            None => Ok(()),
        }
    }

    /// The deposit reads the kernel's arrays: no copy of positions and velocities into
    /// the view each step.
    fn reads_kernel_motion(&self) -> bool {
        true
    }

    fn step_with_motion(&mut self, world: &World, motion: GrainMotion<'_>) -> Result<(), ModelError> {
        let (xs, us) = (SplitPoints(motion.position), SplitPoints(motion.velocity));
        if !self.state.initialized {
            self.initialize_from(world, xs, us)?;
        }
        match self.due(world) {
            Some(dt) => self.fluid_step_from(world, dt, xs, us),
            None => Ok(()),
        }
    }

    fn apply_forces(&mut self, world: &mut World) {
        self.apply_fluid_forces(world);
    }

    /// The Eq 12 forces as a field of the module's own, which the kernel adds after the
    /// wall contacts (no clearing, filling and reading of the view's accumulators).
    fn prepare_grain_forces(&mut self, world: &World, motion: GrainMotion<'_>) -> bool {
        self.fill_force_field(world, SplitPoints(motion.position));
        true
    }

    fn grain_forces(&self) -> &[DVec3] {
        &self.force_field
    }

    /// The grains enter as volumes moving with their centres (porosity, mean velocity,
    /// Eq 12 at the centre): no spin.
    fn reads_angular_velocity(&self) -> bool {
        false
    }

    fn observables(&self) -> Vec<ObservableInfo> {
        vec![
            ObservableInfo::new("fluid_iterations", "1", "conjugate-gradient iterations of the last fluid step"),
            ObservableInfo::new("fluid_mean_iterations", "1", "mean conjugate-gradient iterations per fluid step so far"),
            ObservableInfo::new("fluid_residual", "1", "relative residual ‖b − A p‖/‖b‖ of the last fluid step"),
            ObservableInfo::new("fluid_mass_balance", "1", "relative fluid-volume imbalance of the last fluid step"),
            ObservableInfo::new("fluid_mean_pressure", "Pa", "volume mean of the pore-pressure deviation p_f"),
            ObservableInfo::new("fluid_max_pressure", "Pa", "largest cell pore-pressure deviation"),
            ObservableInfo::new("fluid_min_pressure", "Pa", "smallest cell pore-pressure deviation"),
            ObservableInfo::new("fluid_max_gradient", "Pa/m", "largest |∇p_f| over the cells"),
            ObservableInfo::new("fluid_mean_porosity", "1", "mean capped cell porosity"),
            ObservableInfo::new("fluid_explicit_ratio", "1", "fluid step over the explicit diffusion limit of the most diffusive cell"),
            ObservableInfo::new("fluid_steps", "1", "fluid steps so far"),
        ]
    }

    fn sample(&self, _world: &World, out: &mut Vec<f64>) {
        let s = &self.state;
        if s.grid.is_none() {
            out.extend_from_slice(&[f64::NAN; 11]);
            return;
        }
        let n = s.pressure.len().max(1) as f64;
        let mean_it = if s.fluid_steps > 0 { s.total_iterations as f64 / s.fluid_steps as f64 } else { 0.0 };
        let mean_p = s.pressure.iter().sum::<f64>() / n;
        let max_p = s.pressure.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let min_p = s.pressure.iter().cloned().fold(f64::INFINITY, f64::min);
        let max_g = s.gradient.iter().map(|g| g.length()).fold(0.0, f64::max);
        let mean_phi = s.porosity.iter().sum::<f64>() / n;
        out.extend_from_slice(&[
            s.last.iterations as f64,
            mean_it,
            s.last.residual,
            s.last.relative_imbalance,
            mean_p,
            max_p,
            min_p,
            max_g,
            mean_phi,
            s.last.explicit_ratio,
            s.fluid_steps as f64,
        ]);
    }

    fn grain_fields(&self, world: &World) -> Vec<(String, Vec<f64>)> {
        let Some(grid) = self.state.grid.as_ref() else { return Vec::new() };
        let g = &world.grains;
        let forces: Vec<DVec3> =
            (0..g.len()).map(|i| self.grain_force(grid, world.gravity, g.position[i], g.radius[i])).collect();
        vec![
            ("fluid_pressure".into(), g.position.iter().map(|x| grid.interpolate(&self.state.pressure, *x)).collect()),
            ("porosity".into(), g.position.iter().map(|x| grid.interpolate(&self.state.porosity, *x)).collect()),
            ("fluid_force_x".into(), forces.iter().map(|f| f.x).collect()),
            ("fluid_force_y".into(), forces.iter().map(|f| f.y).collect()),
            ("fluid_force_z".into(), forces.iter().map(|f| f.z).collect()),
        ]
    }

    fn write_fields(&self, world: &World, dir: &std::path::Path, frame: usize) -> Result<Vec<std::path::PathBuf>, ModelError> {
        let Some(grid) = self.state.grid.as_ref() else { return Ok(Vec::new()) };
        let rel = std::path::PathBuf::from("snapshots").join(format!("fluid_{frame:05}.vti"));
        let path = dir.join(&rel);
        let io = |source| ModelError::Io { path: path.clone(), source };
        std::fs::create_dir_all(path.parent().expect("has parent")).map_err(io)?;
        let file = std::fs::File::create(&path).map_err(io)?;
        let mut w = std::io::BufWriter::new(file);
        self.write_vti(&mut w, grid, &Self::boundary(world)).map_err(io)?;
        std::io::Write::flush(&mut w).map_err(io)?;
        Ok(vec![rel])
    }

    fn save_state(&self) -> Vec<u8> {
        postcard::to_allocvec(&self.state).unwrap_or_default()
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), ModelError> {
        if bytes.is_empty() {
            return Ok(());
        }
        self.state = postcard::from_bytes(bytes).map_err(|e| ModelError::Checkpoint(format!("darcy state: {e}")))?;
        self.refresh_gradient4();
        Ok(())
    }
}
