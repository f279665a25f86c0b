//! The esker [`Model`] adapter: the runner, TUI and tests drive the channel solver through
//! it like any other model.

use std::path::{Path, PathBuf};

use esker_core::error::ModelError;
use esker_core::model::{AdvanceReport, Model, ObservableInfo, ProfileView};
use esker_core::scenario::StageSpec;

use crate::output;
use crate::season::{self, History};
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
    ("max_shields", "1", "largest Shields number tau* along the channel (MPM, Eq 2, was fitted for tau* up to about 0.2)"),
    ("eq15_extrapolated_length", "m", "length of channel held at S_max(N) with N outside the 2.5-40 kPa over which Eq 15 was fitted"),
    ("discharge_speed", "m/s", "largest |Q| over the largest cross-section the closure allows (max of S_max(N = 0) and the largest S): the slowest the water could flow"),
    ("warnings", "1", "warnings raised so far (parameters or states outside the model's stated range; see warnings.txt)"),
];

/// Effective pressures (Pa) between which the paper fitted Eq 15 (§3: N = 2.5–40 kPa).
pub const EQ15_RANGE: (f64, f64) = (2.5e3, 40e3);
/// Shields number above which a warning says Eq 2 is used far outside the range it was
/// fitted on (Meyer-Peter & Müller's data reach τ* ≈ 0.2; 1 is five times that).
pub const SHIELDS_WARNING: f64 = 1.0;
/// Speed (m/s) above which the discharge is called absurd: |Q| divided by the largest
/// cross-section the closure allows is the slowest the water could flow, and no subglacial
/// channel carries water at tens of metres per second.
pub const SPEED_WARNING: f64 = 10.0;

/// The warnings of a run: each kind is raised once (printed through the core's log and
/// kept for `warnings.txt`), with the time it was first seen.
#[derive(Debug, Default, Clone)]
pub struct Warnings {
    /// (kind, time s, message) in the order raised.
    pub raised: Vec<(&'static str, f64, String)>,
}

impl Warnings {
    /// Raises `kind` with `message` at `time` unless it was raised before.
    pub fn raise(&mut self, kind: &'static str, time: f64, message: String) {
        if self.raised.iter().any(|(k, _, _)| *k == kind) {
            return;
        }
        esker_core::log::message(&format!("warning: continuum-channel: {message}"));
        self.raised.push((kind, time, message));
    }
    /// Whether `kind` was raised.
    pub fn has(&self, kind: &str) -> bool {
        self.raised.iter().any(|(k, _, _)| *k == kind)
    }
}

/// The continuum channel model.
#[derive(Debug)]
pub struct ContinuumChannelModel {
    params: ContinuumChannelParams,
    solver: ChannelSolver,
    stage: String,
    /// Time of the last profile frame written (the runner may ask twice at the end).
    last_frame_time: std::cell::Cell<Option<f64>>,
    warnings: Warnings,
    /// Space-time record for `figure.space_time` (None when not asked for).
    history: Option<History>,
    /// Least time between profile rows in `history`, s.
    history_spacing: f64,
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
        let mut model = Self {
            params: params.clone(),
            solver: ChannelSolver::with_inputs(params, closure, inputs),
            stage: String::new(),
            last_frame_time: std::cell::Cell::new(None),
            warnings: Warnings::default(),
            history: None,
            history_spacing: 0.0,
        };
        if params.figure.enabled && params.figure.space_time.is_some() {
            model.history = Some(History::new(model.solver.closure().name(), &model.solver, 200));
        }
        // A bound that pins S everywhere is visible before the run.
        let (lo, hi) = (params.min_area, model.solver.closure().max_area_at(0.0));
        if lo >= hi {
            model.warnings.raise(
                "min_area_above_max_area",
                0.0,
                format!("S_min = {lo} m² ≥ S_max(N = 0) = {hi:.4} m² of the {} closure: S is pinned at S_min wherever N ≥ 0, no channel can form", model.solver.closure().name()),
            );
        }
        model.check_state();
        Ok(model)
    }

    /// The warnings raised so far.
    pub fn warnings(&self) -> &Warnings {
        &self.warnings
    }

    /// Range checks on the current state; returns (max τ*, Eq 15 extrapolated length m,
    /// discharge speed m/s: max |Q| over the largest cross-section the closure allows).
    fn check_state(&mut self) -> (f64, f64, f64) {
        let s = &self.solver;
        let (a, q, cap, pc) = (s.area(), s.discharge(), s.max_area(), s.effective_pressure());
        let law = s.bedload();
        let plastic = s.closure().name() == "plastic";
        let (mut shields, mut speed, mut outside, mut where_shields, mut where_speed, mut n_out) = (0.0f64, 0.0f64, 0.0, 0.0, 0.0, f64::NAN);
        let lo = s.min_area();
        let pi = s.ice_pressure();
        let mut jack: Option<usize> = None;
        for i in 0..a.len() {
            if pc[i] < -pi[i].max(1e3) && jack.is_none_or(|j| pc[i] < pc[j]) {
                jack = Some(i);
            }
            let tau = law.shields_number(q[i].abs(), a[i]);
            if tau > shields {
                shields = tau;
                where_shields = s.coordinates()[i];
            }
            if q[i].abs() > speed {
                speed = q[i].abs();
                where_speed = s.coordinates()[i];
            }
            if plastic && cap[i] > lo && a[i] >= cap[i] * (1.0 - 1e-9) && !(EQ15_RANGE.0..=EQ15_RANGE.1).contains(&pc[i]) {
                outside += s.control_volumes()[i];
                if n_out.is_nan() {
                    n_out = pc[i];
                }
            }
        }
        // The slowest the water could flow: through the largest channel the closure allows.
        let widest = s.closure().max_area_at(0.0).max(a.iter().copied().fold(lo, f64::max));
        let q_max = speed;
        speed = q_max / widest;
        let t = s.time();
        if shields > SHIELDS_WARNING {
            self.warnings.raise(
                "shields_above_mpm_range",
                t,
                format!("Shields number τ* = {shields:.3} at s = {where_shields:.1} m (t = {t} s), far above the τ* ≲ 0.2 on which Meyer-Peter–Müller (Eq 2) was fitted"),
            );
        }
        if outside > 0.0 {
            self.warnings.raise(
                "eq15_outside_fit",
                t,
                format!("{outside:.1} m of channel held at S_max(N) with N outside the 2.5–40 kPa where Eq 15 was fitted (e.g. N = {:.4} kPa, t = {t} s); overpressure rule {:?}", n_out / 1e3, self.params.closure_overpressure()),
            );
        }
        if let Some(i) = jack {
            self.warnings.raise(
                "water_above_twice_overburden",
                t,
                format!("P_c = {:.4e} Pa at s = {:.1} m (t = {t} s): the water pressure is more than twice the ice overburden P_i = {:.4e} Pa; the ice would lift off (hydraulic jacking, sheet flow), which this model does not have", pc[i], s.coordinates()[i], pi[i]),
            );
        }
        if speed > SPEED_WARNING {
            self.warnings.raise(
                "absurd_discharge",
                t,
                format!("Q = {q_max:.4e} m³/s at s = {where_speed:.1} m (t = {t} s) would flow at {speed:.3} m/s or more through the largest cross-section the closure allows ({widest:.4} m²): no subglacial channel carries water above {SPEED_WARNING} m/s; is the discharge or the melt input in the right units?"),
            );
        }
        (shields, outside, speed)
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
        if self.history.is_some() && stage.duration.is_finite() {
            // Each stage keeps ~400 profile rows at most; over long stages a whole number
            // of days apart, so that they sample the diurnal cycle at one phase instead of
            // drawing it as a moiré.
            let spacing = stage.duration / 400.0;
            self.history_spacing = if stage.duration >= 20.0 * 86400.0 { (spacing / 86400.0).ceil() * 86400.0 } else { spacing };
        }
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
        let (shields, outside, speed) = self.check_state();
        if let Some(h) = &mut self.history {
            if h.time.last() != Some(&self.solver.time()) {
                h.record(&self.solver);
                // At most ~400 profile rows per stage: one per `history_spacing`.
                let t = self.solver.time();
                if h.profile_time.last().is_none_or(|&last| t - last >= self.history_spacing * (1.0 - 1e-9)) {
                    h.record_profiles(&self.solver);
                }
            }
        }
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
            shields,
            outside,
            speed,
            self.warnings.raised.len() as f64,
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
        let mut files = Vec::new();
        if !self.warnings.raised.is_empty() {
            let mut text = String::from("# continuum-channel warnings: time of first occurrence (s), kind, message\n");
            for (k, t, m) in &self.warnings.raised {
                text += &format!("{t}\t{k}\t{m}\n");
            }
            let path = dir.join("warnings.txt");
            std::fs::write(&path, text).map_err(|source| ModelError::Io { path, source })?;
            files.push(PathBuf::from("warnings.txt"));
        }
        if !self.params.figure.enabled {
            return Ok(files);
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
        files.push(PathBuf::from(&f.file));
        if let (Some(h), Some(name)) = (&self.history, &f.space_time) {
            if h.time.len() >= 2 {
                let title = format!("continuum channel, {} closure: S and P_c along s through time", self.solver.closure().name());
                season::write_season_figure(&dir.join(name), &[h], &title).map_err(module_error)?;
                files.push(PathBuf::from(name));
            }
        }
        Ok(files)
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
    fn as_any(&self) -> Option<&dyn std::any::Any> {
        Some(self)
    }
    fn checkpoint(&self) -> Result<Vec<u8>, ModelError> {
        postcard::to_stdvec(self.solver.state()).map_err(|e| ModelError::Checkpoint(e.to_string()))
    }
    fn restore(&mut self, bytes: &[u8]) -> Result<(), ModelError> {
        let state: SolverState = postcard::from_bytes(bytes).map_err(|e| ModelError::Checkpoint(e.to_string()))?;
        self.solver.restore(state).map_err(|e| ModelError::Checkpoint(e.to_string()))
    }
}
