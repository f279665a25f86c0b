//! The grid, the fixed fields and the construction of a [`ChannelSolver`].
//!
//! `n` nodes at s_i = i Δs, Δs = L/(n − 1), head (i = 0) to terminus (i = n − 1), each
//! with its control-volume length V_i (Δs inside, Δs/2 at the two ends). On them the
//! fields that do not evolve: ice thickness H, bed elevation b, the topographic pressure
//! gradient ψ (Eq 4; analytic slopes for the built-in geometry, central differences of
//! the interpolated profile for a CSV one), the overburden P_i = ρ_i g H and the melt
//! shape ṁ(s). The files the parameters name (a hydrograph or melt field, a bed/ice
//! profile) are read into [`Inputs`] first, so that a bad file is an error
//! ([`Inputs::load`]) rather than a panic. The constructor ends with the initial state
//! limited to its bounds without booking anything: it is the initial condition.
//!
//! [`interpolate`] (linear, clamped to the ends) samples a field given at the nodes.

use std::path::Path;

use crate::closure::SedimentClosure;
use crate::forcing::{CsvError, MeltSchedule, Profile};
use crate::params::{ContinuumChannelParams, PressureGradient};
use crate::physics::{friction_coefficient, Bedload};

use super::flow::{build_faces, fill_discharge, flow_order};
use super::{ChannelSolver, SedimentBudget, SolverState, SolverStats};

/// What the parameters read from files: the melt schedule (built-in cycles and a CSV
/// hydrograph) and the bed/ice profile.
#[derive(Debug, Clone, Default)]
pub struct Inputs {
    /// Melt in time (None: constant).
    pub schedule: Option<MeltSchedule>,
    /// Bed and ice along s from CSV (None: the `ice` and `bed` parameters).
    pub profile: Option<Profile>,
}

impl Inputs {
    /// Reads the files `params` name (`forcing.hydrograph`, `profile`) relative to `dir`.
    pub fn load(params: &ContinuumChannelParams, dir: &Path) -> Result<Inputs, CsvError> {
        let schedule = if params.forcing.is_constant() { None } else { Some(MeltSchedule::new(&params.forcing, dir, params.length)?) };
        let profile = match &params.profile {
            Some(f) => Some(Profile::load(&dir.join(f), params.length)?),
            None => None,
        };
        Ok(Inputs { schedule, profile })
    }
}

/// The fields on the grid that do not evolve (see the module overview).
struct Fields {
    s: Vec<f64>,
    volume: Vec<f64>,
    thickness: Vec<f64>,
    bed: Vec<f64>,
    psi: Vec<f64>,
    ice_pressure: Vec<f64>,
    melt: Vec<f64>,
}

impl Fields {
    /// s, V, H, b, ψ (Eq 4), P_i and ṁ at the `params.nodes` nodes, node spacing `ds`; H and
    /// b from `profile` where given, else from the `ice` and `bed` parameters.
    fn new(params: &ContinuumChannelParams, profile: Option<&Profile>, ds: f64) -> Self {
        let n = params.nodes;
        let length = params.length;
        let g = params.gravity;
        let (rho_i, rho_w) = (params.ice_density, params.water_density);
        let mut s = Vec::with_capacity(n);
        let mut volume = Vec::with_capacity(n);
        let mut thickness = Vec::with_capacity(n);
        let mut bed = Vec::with_capacity(n);
        let mut psi = Vec::with_capacity(n);
        let mut ice_pressure = Vec::with_capacity(n);
        let mut melt = Vec::with_capacity(n);
        let bed_slope = (params.bed.terminus_elevation - params.bed.head_elevation) / length;
        for i in 0..n {
            let si = if i == n - 1 { length } else { i as f64 * ds };
            s.push(si);
            volume.push(if i == 0 || i == n - 1 { 0.5 * ds } else { ds });
            match profile {
                Some(pr) => {
                    let (b, h) = pr.at(si);
                    thickness.push(h);
                    bed.push(b);
                    psi.push(0.0); // below, from the node values
                }
                None => {
                    let (h, dh) = params.ice.thickness_and_slope(si, length);
                    thickness.push(h);
                    bed.push(params.bed.head_elevation + bed_slope * si);
                    // Eq 4: ψ = −ρ_i g ∂(b + H)/∂s − (ρ_w − ρ_i) g ∂b/∂s.
                    psi.push(-rho_i * g * (bed_slope + dh) - (rho_w - rho_i) * g * bed_slope);
                }
            }
            ice_pressure.push(rho_i * g * thickness[i]);
            melt.push(params.melt.head + (params.melt.terminus - params.melt.head) * si / length);
        }
        if profile.is_some() {
            // Eq 4 with the slopes of the interpolated profile by central differences
            // (one-sided at the ends).
            for (i, p) in psi.iter_mut().enumerate() {
                let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
                let d = s[b] - s[a];
                let dz = (bed[b] + thickness[b] - bed[a] - thickness[a]) / d;
                let db = (bed[b] - bed[a]) / d;
                *p = -rho_i * g * dz - (rho_w - rho_i) * g * db;
            }
        }
        Fields { s, volume, thickness, bed, psi, ice_pressure, melt }
    }
}

impl ChannelSolver {
    /// Sets up the grid, the fields (H, b, ψ, P_i, ṁ, Q) and the initial state, reading
    /// any `forcing.hydrograph` and `profile` files relative to the current directory.
    /// `params` must have passed [`ContinuumChannelParams::check`].
    ///
    /// # Panics
    /// If a file the parameters name cannot be read or is malformed; use
    /// [`ChannelSolver::with_inputs`] with [`Inputs::load`] to get the error instead.
    pub fn new(params: &ContinuumChannelParams, closure: Box<dyn SedimentClosure>) -> Self {
        let inputs = Inputs::load(params, Path::new(".")).unwrap_or_else(|e| panic!("continuum-channel: {e}"));
        Self::with_inputs(params, closure, inputs)
    }

    /// As [`ChannelSolver::new`], with the file inputs already read.
    pub fn with_inputs(params: &ContinuumChannelParams, closure: Box<dyn SedimentClosure>, inputs: Inputs) -> Self {
        let n = params.nodes;
        let length = params.length;
        let ds = length / (n - 1) as f64;
        let g = params.gravity;
        let rho_w = params.water_density;
        let theta = params.repose_angle.to_radians();
        let bedload = Bedload::new(
            params.darcy_weisbach,
            rho_w,
            params.sediment_density,
            g,
            params.grain_diameter,
            params.critical_shields,
            params.cross_section.width_coefficient(theta),
        );
        let friction = friction_coefficient(rho_w, g, params.manning);
        let Fields { s, volume, thickness, bed, psi, ice_pressure, melt } = Fields::new(params, inputs.profile.as_ref(), ds);
        let melt_shape = melt.clone();
        let schedule = if params.forcing.is_constant() { None } else { inputs.schedule };
        let mut discharge = vec![0.0; n];
        fill_discharge(&mut discharge, &melt, params.head_discharge, ds);
        let faces = build_faces(&discharge, params.numerics.flux_scheme, params.head_sediment_flux);
        let order = flow_order(&faces);
        let sign = match params.pressure_gradient {
            PressureGradient::Derived => 1.0,
            PressureGradient::AsPrinted => -1.0,
        };
        let num = &params.numerics;
        let state = SolverState {
            nodes: n,
            time: 0.0,
            time_step: num.initial_time_step.min(num.max_time_step),
            area: vec![params.initial_area.max(params.min_area); n],
            rate: vec![0.0; n],
            initial_volume: 0.0,
            budget: SedimentBudget::default(),
            stats: SolverStats::default(),
        };
        let mut solver = ChannelSolver {
            closure,
            bedload,
            friction,
            sign,
            solid_fraction: 1.0 - params.porosity,
            min_area: params.min_area,
            evolve: params.evolve_area,
            existence_factor: params.existence_factor,
            max_change: num.max_relative_change,
            dt_min: num.min_time_step,
            dt_max: num.max_time_step,
            picard_tol: num.picard_tolerance,
            picard_max: num.max_picard_iterations,
            newton_tol: num.newton_tolerance,
            ds,
            s,
            volume,
            thickness,
            bed,
            psi,
            ice_pressure,
            melt,
            melt_shape,
            head_discharge: params.head_discharge,
            head_sediment_flux: params.head_sediment_flux,
            flux_scheme: params.numerics.flux_scheme,
            schedule,
            discharge,
            faces,
            order,
            state,
            effective_pressure: vec![0.0; n],
            max_area: vec![0.0; n],
            creep: vec![0.0; n],
            sediment_flux: vec![0.0; n],
            old: vec![0.0; n],
            iterate: vec![0.0; n],
            work_pc: vec![0.0; n],
            work_new: vec![0.0; n],
            work_unlimited: vec![0.0; n],
            work_cap: vec![0.0; n],
            work_creep: vec![0.0; n],
            work_flux: vec![0.0; n + 1],
        };
        // The initial state: limit S to its bounds without booking anything (it is the
        // initial condition).
        solver.set_forcing_time(0.0);
        solver.apply_limits();
        solver.state.initial_volume = solver.channel_volume();
        solver.refresh_fluxes();
        solver
    }
}

/// Linear interpolation of `v` (given at increasing `x`) at `at`, clamped to the ends.
pub(crate) fn interpolate(x: &[f64], v: &[f64], at: f64) -> f64 {
    let n = x.len();
    if at <= x[0] {
        return v[0];
    }
    if at >= x[n - 1] {
        return v[n - 1];
    }
    let k = x.partition_point(|&y| y <= at).clamp(1, n - 1);
    let w = (at - x[k - 1]) / (x[k] - x[k - 1]);
    v[k - 1] + w * (v[k] - v[k - 1])
}
