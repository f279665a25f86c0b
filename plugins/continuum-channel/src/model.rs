//! The esker [`Model`] adapter: the runner, TUI and tests drive the channel solver through
//! it like any other model.

use std::path::{Path, PathBuf};

use esker_core::error::ModelError;
use esker_core::model::{AdvanceReport, Model, ObservableInfo, ProfileView};
use esker_core::scenario::StageSpec;

use crate::output;
use crate::params::ContinuumChannelParams;
use crate::solver::{ChannelSolver, Inputs, SolverState};

/// Model kind string.
pub const KIND: &str = "continuum-channel";

/// Observables, in output order: (name, unit, description).
pub const OBSERVABLES: &[(&str, &str, &str)] = &[
    ("channel_volume", "m3", "channel volume: integral of S over s"),
    ("channel_length", "m", "length of channel that exists (S >= existence_factor * S_min)"),
    ("channel_start", "m", "upstream end s of the channel reach connected to the terminus (L: none)"),
    ("max_area", "m2", "largest S along the channel"),
    ("terminus_area", "m2", "S at the terminus"),
    ("min_effective_pressure", "Pa", "smallest P_c along the channel (negative: overpressure)"),
    ("max_effective_pressure", "Pa", "largest P_c along the channel"),
    ("terminus_discharge", "m3/s", "water discharge Q at the terminus"),
    ("sediment_export_rate", "m3/s", "bedload Q_s leaving through the terminus (solids)"),
    ("sediment_exported", "m3", "cumulative bedload exported at the terminus (solids)"),
    ("flank_collapse", "m3", "cumulative sediment the flanks shed when S hit S_max (solids)"),
    ("floor_fill", "m3", "cumulative deposition removed by the S_min floor (solids)"),
    ("creep_inflow", "m3", "cumulative viscous creep of till into the channel (solids)"),
    ("sediment_budget_error", "m3", "(1-Phi) dV - (exported - imported - creep - collapse + floor): round-off if conserved"),
    ("bound_violation", "1", "largest relative excursion of S outside [S_min, S_max] (0 expected)"),
    ("time_step", "s", "length of the last accepted step"),
    ("steps", "1", "accepted steps"),
    ("rejected_steps", "1", "rejected (retried) steps"),
    ("unconverged_steps", "1", "steps accepted at the minimum time step without meeting the Picard tolerance"),
    ("picard_iterations", "1", "Picard iterations of the last step"),
    ("picard_residual", "1", "Picard residual of the last step: volume-weighted relative change of S between the last two iterates"),
    ("newton_iterations", "1", "mean Newton iterations per node solve in the last step"),
];

/// The continuum channel model.
#[derive(Debug)]
pub struct ContinuumChannelModel {
    params: ContinuumChannelParams,
    solver: ChannelSolver,
    stage: String,
    /// Time of the last profile frame written (the runner may ask twice at the end).
    last_frame_time: std::cell::Cell<Option<f64>>,
}

impl ContinuumChannelModel {
    /// Builds the model from checked parameters; `scenario_dir` resolves `fit_file`.
    pub fn new(params: &ContinuumChannelParams, scenario_dir: &Path) -> Result<Self, ModelError> {
        let errors = params.check();
        if let Some(e) = errors.first() {
            return Err(ModelError::Setup(format!("continuum-channel: {}: {}", e.field, e.message)));
        }
        let closure = params.closure_law(scenario_dir).map_err(|m| ModelError::Setup(format!("continuum-channel: {m}")))?;
        let inputs = Inputs::load(params, scenario_dir).map_err(|e| ModelError::Setup(format!("continuum-channel: {e}")))?;
        Ok(Self {
            params: params.clone(),
            solver: ChannelSolver::with_inputs(params, closure, inputs),
            stage: String::new(),
            last_frame_time: std::cell::Cell::new(None),
        })
    }

    /// The solver (profiles, budget, counters).
    pub fn solver(&self) -> &ChannelSolver {
        &self.solver
    }

    /// Mutable solver access (tests prescribe S through it).
    pub fn solver_mut(&mut self) -> &mut ChannelSolver {
        &mut self.solver
    }

    /// The parameters.
    pub fn params(&self) -> &ContinuumChannelParams {
        &self.params
    }
}

fn module_error(message: String) -> ModelError {
    ModelError::Module { module: KIND.to_string(), message }
}

impl Model for ContinuumChannelModel {
    fn kind(&self) -> &str {
        KIND
    }
    fn time(&self) -> f64 {
        self.solver.time()
    }
    fn time_step(&self) -> f64 {
        self.solver.time_step()
    }
    fn begin_stage(&mut self, stage: &StageSpec, _index: usize) -> Result<(), ModelError> {
        // The forcing is a function of time alone (`forcing`): a stage only names the interval.
        self.stage = stage.name.clone();
        Ok(())
    }
    fn advance(&mut self, until: f64, max_steps: u64) -> Result<AdvanceReport, ModelError> {
        let steps = self.solver.advance(until, max_steps).map_err(|e| ModelError::Unstable {
            time: self.solver.time(),
            step: self.solver.stats().steps,
            cause: e.to_string(),
            hint: "lower numerics.max_relative_change or numerics.min_time_step".into(),
        })?;
        Ok(AdvanceReport { steps, particle_steps: 0 })
    }
    fn observable_names(&self) -> Vec<ObservableInfo> {
        OBSERVABLES.iter().map(|(n, u, d)| ObservableInfo::new(*n, u, d)).collect()
    }
    fn observables(&mut self, out: &mut Vec<f64>) {
        let s = &self.solver;
        let a = s.area();
        let pc = s.effective_pressure();
        let st = s.stats();
        let b = s.budget();
        let n = a.len();
        let q_end = s.discharge()[n - 1];
        let export = if q_end > 0.0 { s.sediment_flux()[n - 1] } else { 0.0 };
        out.clear();
        out.extend_from_slice(&[
            s.channel_volume(),
            s.channel_length(),
            s.channel_start(),
            a.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            a[n - 1],
            pc.iter().copied().fold(f64::INFINITY, f64::min),
            pc.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            q_end,
            export,
            b.exported,
            b.flank_collapse,
            b.floor_fill,
            b.creep_inflow,
            s.budget_error(),
            s.bound_violation(),
            st.last_time_step,
            st.steps as f64,
            st.rejected_steps as f64,
            st.unconverged_steps as f64,
            st.picard_iterations as f64,
            st.picard_residual,
            st.newton_iterations,
        ]);
    }
    fn write_fields(&self, dir: &Path, frame: usize) -> Result<Vec<PathBuf>, ModelError> {
        let path = dir.join("profiles.csv");
        // One frame per time: a repeated request at the same time (the runner's final frame
        // after an interval frame) adds no duplicate rows.
        if frame > 0 && self.last_frame_time.get() == Some(self.solver.time()) && path.exists() {
            return Ok(vec![PathBuf::from("profiles.csv")]);
        }
        self.last_frame_time.set(Some(self.solver.time()));
        output::append_profiles(&path, &self.solver, frame == 0)
            .map_err(|source| ModelError::Io { path: path.clone(), source })?;
        Ok(vec![PathBuf::from("profiles.csv")])
    }
    fn finish(&mut self, dir: &Path) -> Result<Vec<PathBuf>, ModelError> {
        if !self.params.figure.enabled {
            return Ok(Vec::new());
        }
        let f = &self.params.figure;
        let path = dir.join(&f.file);
        let title = format!(
            "continuum channel, {} closure, t = {:.2} d; channel from s = {:.0} m",
            self.solver.closure().name(),
            self.solver.time() / 86400.0,
            self.solver.channel_start()
        );
        output::write_figure(&path, &self.solver, f.width, f.height, &title).map_err(module_error)?;
        Ok(vec![PathBuf::from(&f.file)])
    }
    fn profile_view(&self) -> Option<ProfileView> {
        let s = &self.solver;
        Some(ProfileView {
            s: s.coordinates().to_vec(),
            series: vec![
                ("P_c".into(), s.effective_pressure().to_vec()),
                ("Q".into(), s.discharge().to_vec()),
                ("S".into(), s.area().to_vec()),
                ("S_max".into(), s.max_area().to_vec()),
            ],
        })
    }
    fn checkpoint(&self) -> Result<Vec<u8>, ModelError> {
        postcard::to_stdvec(self.solver.state()).map_err(|e| ModelError::Checkpoint(e.to_string()))
    }
    fn restore(&mut self, bytes: &[u8]) -> Result<(), ModelError> {
        let state: SolverState = postcard::from_bytes(bytes).map_err(|e| ModelError::Checkpoint(e.to_string()))?;
        self.solver.restore(state).map_err(|e| ModelError::Checkpoint(e.to_string()))
    }
}
