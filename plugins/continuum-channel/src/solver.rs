//! The 1D channel solver: Q from Eq 6, P_c from Eq 5, S from Eq 1 with Eq 2, limited by
//! the closure's bounds (Eqs 15–16 for the plastic bed).
//!
//! # Grid
//! `n` nodes at s_i = i Δs, Δs = L/(n − 1), head (i = 0) to terminus (i = n − 1). Each node
//! owns a control volume of length V_i (Δs inside, Δs/2 at the two ends); faces sit half
//! way between nodes, plus the head face at s = 0 and the terminus face at s = L.
//!
//! # Discretisation
//! - Eq 6: Q_i = Q_{i−1} + (ṁ_{i−1} + ṁ_i) Δs/2 (trapezoid; exact for the linear ṁ here).
//! - Eq 5 (sign: see [`PressureGradient`]): P_c,n−1 = 0 and
//!   P_c,i = P_c,i+1 − (g_i + g_{i+1}) Δs/2 with g = ∂P_c/∂s at the nodes (trapezoid,
//!   second order).
//! - Eq 1: finite volumes, (1 − Φ) V_i (S_i − S_i^old)/Δt = F_{i−½} − F_{i+½} − creep,
//!   backward Euler, with the bedload face flux upwinded on the water flow: the node fluxes
//!   f_i = Q_s(Q_i, S_i) extrapolated from upstream, F_{i+½} = max(0, 3/2 f_i − 1/2 f_{i−1})
//!   (second order; [`FluxScheme::FirstOrderFace`] keeps the first-order face-discharge
//!   flux of before issue 17). Because the flux depends on upstream unknowns only, the
//!   implicit system is triangular along the flow: a single sweep in flow order solves it
//!   exactly, one monotone scalar equation per node (∂F/∂S_i ≤ 0), by bracketed Newton.
//!   The result is projected onto [S_min, S_max,i]; the volume the projection adds or
//!   removes is booked (flank collapse at S_max, floor fill at S_min), so the sediment
//!   budget closes. The forcing (ṁ, Q) is that of the end of the step.
//! - Coupling S → P_c → S_max (and → creep rate) is iterated to a tolerance within each
//!   step (Picard, on the volume-weighted change of S); a step that does not converge, or
//!   changes S by more than `max_relative_change` (volume-weighted; 4× that at any node), is
//!   retried with a smaller Δt. Δt grows again when changes are small. A process-wide stop
//!   ([`esker_core::runner::stop_all_requested`]) ends `advance` within one sweep.
//!
//! Every accepted state satisfies S_min ≤ S_i ≤ max(S_min, S_max(P_c,i)) exactly.

use serde::{Deserialize, Serialize};

use std::path::Path;

use crate::closure::SedimentClosure;
use crate::forcing::{CsvError, MeltSchedule, Profile};
use crate::params::{ContinuumChannelParams, FluxScheme, PressureGradient};
use crate::physics::{area_pow_8_3, friction_coefficient, Bedload};

/// Sediment volumes (m³ of solids, cumulative since t = 0) behind the Exner budget:
/// (1 − Φ) [V(t) − V(0)] = exported − imported − creep_inflow − flank_collapse + floor_fill
/// + solver_defect, with V the channel volume Σ S_i V_i.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct SedimentBudget {
    /// Bedload that left through the terminus face (negative if it came in there), m³.
    pub exported: f64,
    /// Bedload that entered through the head face (negative if it left there), m³.
    pub imported: f64,
    /// Till crept into the channel by the viscous closure (negative: opened), m³.
    pub creep_inflow: f64,
    /// Sediment the plastic flanks shed into the channel when S hit S_max, m³.
    pub flank_collapse: f64,
    /// Volume the S_min floor removed from the bed (deposition the channel could not
    /// hold), m³.
    pub floor_fill: f64,
    /// Residual of the Newton solves (round-off level), m³.
    pub solver_defect: f64,
}

impl SedimentBudget {
    /// (1 − Φ) ΔV the budget predicts, m³.
    pub fn predicted_change(&self) -> f64 {
        self.exported - self.imported - self.creep_inflow - self.flank_collapse + self.floor_fill + self.solver_defect
    }
    fn add(&mut self, o: &SedimentBudget) {
        self.exported += o.exported;
        self.imported += o.imported;
        self.creep_inflow += o.creep_inflow;
        self.flank_collapse += o.flank_collapse;
        self.floor_fill += o.floor_fill;
        self.solver_defect += o.solver_defect;
    }
}

/// Solver counters and the diagnostics of the last accepted step.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct SolverStats {
    /// Accepted steps.
    pub steps: u64,
    /// Rejected (retried) steps.
    pub rejected_steps: u64,
    /// Steps accepted at the minimum Δt without meeting the Picard tolerance.
    pub unconverged_steps: u64,
    /// Picard iterations of the last accepted step.
    pub picard_iterations: u32,
    /// Picard residual (volume-weighted relative change of S between the last two iterates,
    /// Σ V_i |ΔS_i| / Σ V_i S_i) of the last
    /// accepted step.
    pub picard_residual: f64,
    /// Mean Newton iterations per node solve in the last accepted step.
    pub newton_iterations: f64,
    /// Step-size measure of the last accepted step: max(Σ V_i |ΔS_i| / Σ V_i S_i, ¼ max_i |ΔS_i|/S_i)
    /// over the nodes not on a bound.
    pub last_change: f64,
    /// Δt of the last accepted step, s.
    pub last_time_step: f64,
}

/// Restart state: everything that evolves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolverState {
    /// Node count (checked on restore).
    pub nodes: usize,
    /// Time, s.
    pub time: f64,
    /// Next time step the controller proposes, s.
    pub time_step: f64,
    /// S at the nodes, m².
    pub area: Vec<f64>,
    /// dS/dt of the last step, m²/s.
    pub rate: Vec<f64>,
    /// Channel volume at t = 0, m³.
    pub initial_volume: f64,
    /// Sediment budget.
    pub budget: SedimentBudget,
    /// Counters.
    pub stats: SolverStats,
}

/// Why a step or a restore failed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SolverError {
    /// A non-finite value appeared (should not happen; the message names where).
    #[error("non-finite {what} at s = {s} m (t = {time} s)")]
    NonFinite {
        /// Which quantity.
        what: &'static str,
        /// Where, m.
        s: f64,
        /// When, s.
        time: f64,
    },
    /// A restart state does not match this grid.
    #[error("restart state has {got} nodes, the scenario has {expected}")]
    Mismatch {
        /// Nodes in the scenario.
        expected: usize,
        /// Nodes in the state.
        got: usize,
    },
}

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

/// Eq 6 by the trapezoid rule: Q_0 = `head`, Q_i = Q_{i−1} + (ṁ_{i−1} + ṁ_i) Δs/2.
fn fill_discharge(q: &mut [f64], melt: &[f64], head: f64, ds: f64) {
    q[0] = head;
    for i in 1..q.len() {
        q[i] = q[i - 1] + 0.5 * (melt[i - 1] + melt[i]) * ds;
    }
}

/// "No node" in [`Face`].
const NONE: u32 = u32::MAX;

/// One face of the control volumes: its water discharge and how its bedload flux is
/// formed, F = max(0, c1 Q_s(q, S_up) − (c1 − 1) Q_s(q2, S_upup)) (Eq 2 at the nodes,
/// extrapolated from upstream), or `fixed` where no node is upstream (the head inflow,
/// nothing at a stagnant face or at the terminus under reversed flow).
#[derive(Debug, Clone, Copy)]
struct Face {
    /// Water discharge through the face, m³/s (+ downstream).
    discharge: f64,
    /// The node upstream of the face ([`NONE`]: none).
    up: u32,
    /// The node upstream of `up` ([`NONE`]: first order).
    upup: u32,
    /// |Q| used with S_up, m³/s.
    q: f64,
    /// |Q| used with S_upup, m³/s.
    q2: f64,
    /// Extrapolation weight (3/2 second order, 1 first order).
    c1: f64,
    /// Flux where no node is upstream, m³/s.
    fixed: f64,
}

impl Face {
    fn stagnant(discharge: f64, fixed: f64) -> Self {
        Face { discharge, up: NONE, upup: NONE, q: 0.0, q2: 0.0, c1: 1.0, fixed }
    }
    fn first(discharge: f64, up: usize, q: f64) -> Self {
        Face { discharge, up: up as u32, upup: NONE, q: q.abs(), q2: 0.0, c1: 1.0, fixed: 0.0 }
    }
}

/// The faces for nodal discharges `q` (n nodes → n + 1 faces): head face, n − 1 interior
/// faces (discharge ½(Q_{k−1} + Q_k)), terminus face.
fn build_faces(q: &[f64], scheme: FluxScheme, head_sediment_flux: f64) -> Vec<Face> {
    let n = q.len();
    let mut faces = Vec::with_capacity(n + 1);
    faces.push(if q[0] < 0.0 { Face::first(q[0], 0, q[0]) } else { Face::stagnant(q[0], if q[0] > 0.0 { head_sediment_flux } else { 0.0 }) });
    for k in 1..n {
        let d = 0.5 * (q[k - 1] + q[k]);
        if d == 0.0 {
            faces.push(Face::stagnant(d, 0.0));
            continue;
        }
        // Upstream node u, the face on u's far side (index), and the node beyond it.
        let (u, far_face, beyond) = if d > 0.0 { (k - 1, k - 1, (k >= 2).then(|| k - 2)) } else { (k, k + 1, (k + 1 < n).then_some(k + 1)) };
        let far = if far_face == k - 1 {
            if far_face == 0 { q[0] } else { 0.5 * (q[far_face - 1] + q[far_face]) }
        } else if far_face == n {
            q[n - 1]
        } else {
            0.5 * (q[far_face - 1] + q[far_face])
        };
        // Does the far face flow into u (same direction), away from u (u is a divide), or not at all?
        let into_u = far * d > 0.0;
        let away = far * d < 0.0;
        let face = match scheme {
            FluxScheme::FirstOrderFace => Face::first(d, u, d),
            FluxScheme::SecondOrderUpwind if away => Face::first(d, u, d),
            FluxScheme::SecondOrderUpwind => match beyond {
                Some(b) if into_u => Face { discharge: d, up: u as u32, upup: b as u32, q: q[u].abs(), q2: q[b].abs(), c1: 1.5, fixed: 0.0 },
                _ => Face::first(d, u, q[u]),
            },
        };
        faces.push(face);
    }
    faces.push(if q[n - 1] > 0.0 { Face::first(q[n - 1], n - 1, q[n - 1]) } else { Face::stagnant(q[n - 1], 0.0) });
    faces
}

/// The continuum channel model on a fixed grid.
#[derive(Debug)]
pub struct ChannelSolver {
    // configuration
    closure: Box<dyn SedimentClosure>,
    bedload: Bedload,
    friction: f64,
    sign: f64,
    solid_fraction: f64,
    min_area: f64,
    evolve: bool,
    existence_factor: f64,
    max_change: f64,
    dt_min: f64,
    dt_max: f64,
    picard_tol: f64,
    picard_max: u32,
    newton_tol: f64,
    ds: f64,
    // fixed fields
    s: Vec<f64>,
    volume: Vec<f64>,
    thickness: Vec<f64>,
    bed: Vec<f64>,
    psi: Vec<f64>,
    ice_pressure: Vec<f64>,
    melt: Vec<f64>,
    melt_shape: Vec<f64>,
    head_discharge: f64,
    head_sediment_flux: f64,
    flux_scheme: FluxScheme,
    schedule: Option<MeltSchedule>,
    discharge: Vec<f64>,
    faces: Vec<Face>,
    order: Vec<u32>,
    // state
    state: SolverState,
    // derived from the state
    effective_pressure: Vec<f64>,
    max_area: Vec<f64>,
    creep: Vec<f64>,
    sediment_flux: Vec<f64>,
    // scratch
    old: Vec<f64>,
    iterate: Vec<f64>,
    work_pc: Vec<f64>,
    work_new: Vec<f64>,
    work_unlimited: Vec<f64>,
    work_cap: Vec<f64>,
    work_creep: Vec<f64>,
    work_flux: Vec<f64>,
}

/// Result of one sweep of the implicit Exner update.
#[derive(Debug, Clone, Copy, Default)]
struct SweepResult {
    budget: SedimentBudget,
    newton_iterations: u64,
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
        let (rho_i, rho_w) = (params.ice_density, params.water_density);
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
            match &inputs.profile {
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
        if inputs.profile.is_some() {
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

    // ---------------------------------------------------------------- accessors

    /// Node coordinates s, m (0 at the head, L at the terminus).
    pub fn coordinates(&self) -> &[f64] {
        &self.s
    }
    /// Control-volume lengths, m (sum = L).
    pub fn control_volumes(&self) -> &[f64] {
        &self.volume
    }
    /// Water discharge Q (Eq 6), m³/s.
    pub fn discharge(&self) -> &[f64] {
        &self.discharge
    }
    /// Melt input ṁ, m²/s.
    pub fn melt(&self) -> &[f64] {
        &self.melt
    }
    /// Channel effective pressure P_c (Eq 5), Pa.
    pub fn effective_pressure(&self) -> &[f64] {
        &self.effective_pressure
    }
    /// Ice overburden pressure P_i = ρ_i g H, Pa.
    pub fn ice_pressure(&self) -> &[f64] {
        &self.ice_pressure
    }
    /// Ice thickness H, m.
    pub fn ice_thickness(&self) -> &[f64] {
        &self.thickness
    }
    /// Bed elevation b, m.
    pub fn bed_elevation(&self) -> &[f64] {
        &self.bed
    }
    /// Topographic pressure gradient ψ (Eq 4), Pa/m.
    pub fn topographic_gradient(&self) -> &[f64] {
        &self.psi
    }
    /// Cross-section S, m².
    pub fn area(&self) -> &[f64] {
        &self.state.area
    }
    /// Upper bound of S from the closure at the current P_c (S_max, Eq 16 for the plastic
    /// bed), m².
    pub fn max_area(&self) -> &[f64] {
        &self.max_area
    }
    /// The lower bound S_min, m².
    pub fn min_area(&self) -> f64 {
        self.min_area
    }
    /// Bedload flux Q_s at the nodes (Eq 2, node's discharge and area), m³/s of solids.
    pub fn sediment_flux(&self) -> &[f64] {
        &self.sediment_flux
    }
    /// dS/dt over the last accepted step, m²/s (0 before the first step).
    pub fn area_rate(&self) -> &[f64] {
        &self.state.rate
    }
    /// Time, s.
    pub fn time(&self) -> f64 {
        self.state.time
    }
    /// The Δt the controller will try next, s.
    pub fn time_step(&self) -> f64 {
        self.state.time_step
    }
    /// Counters and the last step's diagnostics.
    pub fn stats(&self) -> &SolverStats {
        &self.state.stats
    }
    /// Sediment budget since t = 0.
    pub fn budget(&self) -> &SedimentBudget {
        &self.state.budget
    }
    /// The closure law.
    pub fn closure(&self) -> &dyn SedimentClosure {
        &*self.closure
    }
    /// The bedload law.
    pub fn bedload(&self) -> &Bedload {
        &self.bedload
    }
    /// Friction coefficient F of Eq 5, kg m^(-8/3).
    pub fn friction(&self) -> f64 {
        self.friction
    }
    /// Solid fraction 1 − Φ.
    pub fn solid_fraction(&self) -> f64 {
        self.solid_fraction
    }
    /// The full restart state.
    pub fn state(&self) -> &SolverState {
        &self.state
    }

    /// Channel volume Σ S_i V_i, m³.
    pub fn channel_volume(&self) -> f64 {
        self.state.area.iter().zip(&self.volume).map(|(a, v)| a * v).sum()
    }
    /// Channel volume at t = 0, m³.
    pub fn initial_volume(&self) -> f64 {
        self.state.initial_volume
    }
    /// Sediment-budget error (1 − Φ)(V − V₀) − predicted, m³ (round-off if conserved).
    pub fn budget_error(&self) -> f64 {
        self.solid_fraction * (self.channel_volume() - self.state.initial_volume) - self.state.budget.predicted_change()
    }
    /// Whether a channel exists at node i (S ≥ existence_factor × S_min).
    pub fn channel_exists(&self, i: usize) -> bool {
        self.state.area[i] >= self.existence_factor * self.min_area
    }
    /// Length of channel that exists (Σ V_i over nodes where it exists), m.
    pub fn channel_length(&self) -> f64 {
        (0..self.s.len()).filter(|&i| self.channel_exists(i)).map(|i| self.volume[i]).sum()
    }
    /// Upstream end (m) of the channel reach that is connected to the terminus: where S
    /// crosses existence_factor × S_min upstream of the last node of the unbroken reach
    /// [s_i, L] on which a channel exists, found by linear interpolation of S between that
    /// node and the one above it (second order where S is smooth; a node value would be
    /// first order); the head (0) when the channel runs the whole length, L when none exists
    /// at the terminus.
    pub fn channel_start(&self) -> f64 {
        let n = self.s.len();
        let level = self.existence_factor * self.min_area;
        let a = &self.state.area;
        if a[n - 1] < level {
            return self.s[n - 1];
        }
        let mut i = n - 1;
        while i > 0 && a[i - 1] >= level {
            i -= 1;
        }
        if i == 0 {
            return self.s[0];
        }
        // a[i − 1] < level ≤ a[i]. Where S rises monotonically over i − 1, i, i + 1, s(S)
        // is interpolated by the quadratic through the three nodes (inverse quadratic
        // interpolation, third order, so that the crossing converges with the scheme rather
        // than with where it falls inside a cell); otherwise linearly.
        let s = &self.s;
        let linear = s[i - 1] + (level - a[i - 1]) / (a[i] - a[i - 1]) * (s[i] - s[i - 1]);
        if i + 1 < n && a[i + 1] > a[i] {
            let (y0, y1, y2) = (a[i - 1], a[i], a[i + 1]);
            let y = level;
            let v = s[i - 1] * (y - y1) * (y - y2) / ((y0 - y1) * (y0 - y2))
                + s[i] * (y - y0) * (y - y2) / ((y1 - y0) * (y1 - y2))
                + s[i + 1] * (y - y0) * (y - y1) / ((y2 - y0) * (y2 - y1));
            if v.is_finite() && v >= s[i - 1] && v <= s[i] {
                return v;
            }
        }
        linear
    }
    /// P_c at s (m), linearly interpolated between the nodes, Pa.
    pub fn effective_pressure_at(&self, s: f64) -> f64 {
        interpolate(&self.s, &self.effective_pressure, s)
    }
    /// Largest bound violation over the nodes, relative (0 when S_min ≤ S ≤ max(S_min, S_max)).
    pub fn bound_violation(&self) -> f64 {
        let mut v: f64 = 0.0;
        for (i, &a) in self.state.area.iter().enumerate() {
            let hi = self.max_area[i].max(self.min_area);
            v = v.max((a - hi) / hi).max((self.min_area - a) / self.min_area);
        }
        v.max(0.0)
    }

    // ---------------------------------------------------------------- state edits

    /// Replaces S (m², one value per node; then limited to the bounds) and resets the
    /// budget origin. For tests and for prescribing a channel.
    pub fn set_area(&mut self, area: &[f64]) {
        assert_eq!(area.len(), self.state.area.len(), "set_area: one value per node");
        for (a, &b) in self.state.area.iter_mut().zip(area) {
            *a = if b.is_finite() { b.max(self.min_area) } else { self.min_area };
        }
        self.apply_limits();
        self.state.initial_volume = self.channel_volume();
        self.state.budget = SedimentBudget::default();
        self.refresh_fluxes();
    }

    /// Restores a restart state.
    pub fn restore(&mut self, state: SolverState) -> Result<(), SolverError> {
        if state.nodes != self.state.nodes || state.area.len() != self.state.nodes || state.rate.len() != self.state.nodes
        {
            return Err(SolverError::Mismatch { expected: self.state.nodes, got: state.nodes });
        }
        self.state = state;
        let t = self.state.time;
        self.set_forcing_time(t);
        // The same backward sweep that ended the step that wrote the state: P_c and the
        // bounds come out bit for bit, and nothing is clipped.
        self.apply_limits();
        self.refresh_fluxes();
        Ok(())
    }

    // ---------------------------------------------------------------- forcing

    /// Whether the melt input changes in time.
    pub fn forcing_varies(&self) -> bool {
        self.schedule.is_some()
    }

    /// Sets ṁ, Q (Eq 6) and the faces to the forcing at time t (s); nothing for a constant
    /// forcing.
    fn set_forcing_time(&mut self, t: f64) {
        let Some(sched) = &self.schedule else { return };
        let f = sched.factor(t);
        let q0 = sched.head_discharge(self.head_discharge, t);
        match &sched.field {
            Some(field) => {
                field.sample(&self.s, t, &mut self.melt);
                for m in self.melt.iter_mut() {
                    *m *= f;
                }
            }
            None => {
                for (m, &m0) in self.melt.iter_mut().zip(&self.melt_shape) {
                    *m = m0 * f;
                }
            }
        }
        fill_discharge(&mut self.discharge, &self.melt, q0, self.ds);
        self.faces = build_faces(&self.discharge, self.flux_scheme, self.head_sediment_flux);
        self.order = flow_order(&self.faces);
    }

    // ---------------------------------------------------------------- Eq 5 and bounds

    /// P_c (Pa) for a given S profile into `out`: Eq 5 by the trapezoid rule from
    /// P_c(L) = 0, without limiting S (same arithmetic as the limiter's sweep).
    pub fn pressure_profile(&self, area: &[f64], out: &mut [f64]) {
        let n = area.len();
        let f = self.friction;
        let half = 0.5 * self.ds;
        let grad = |i: usize| {
            let q = self.discharge[i];
            self.sign * (f * q * q.abs() / area_pow_8_3(area[i]) - self.psi[i])
        };
        out[n - 1] = 0.0;
        let mut g_next = grad(n - 1);
        for i in (0..n - 1).rev() {
            let g_i = grad(i);
            out[i] = (out[i + 1] - half * g_next) - half * g_i;
            g_next = g_i;
        }
    }

    /// Limits the current S to its bounds (backward sweep) and refreshes P_c, S_max, creep.
    fn apply_limits(&mut self) {
        let mut area = std::mem::take(&mut self.state.area);
        let mut pc = std::mem::take(&mut self.effective_pressure);
        let mut caps = std::mem::take(&mut self.max_area);
        self.limit_sweep(&mut area, None, &mut pc, &mut caps);
        if self.closure.creeps() {
            self.closure.creep_rate(&pc, &mut self.creep);
        }
        self.state.area = area;
        self.effective_pressure = pc;
        self.max_area = caps;
    }

    /// The backward (terminus → head) sweep: integrates Eq 5 for P_c from P_c(L) = 0 and
    /// limits S to [S_min, max(S_min, S_max(P_c))] node by node. P_c,i depends only on S at
    /// nodes i..n−1, which are final when node i is reached, so the limit is applied
    /// consistently: a node that exceeds its bound gets the S that solves
    /// S = max(S_min, S_max(P_c,i(S))) (with the derived sign, lowering S raises the
    /// friction, lowers P_c and raises S_max, so the root is unique and bracketed). Fills
    /// `pc` and `caps`; returns the channel volume removed, m³ (not yet × (1 − Φ)).
    fn limit_sweep(&self, area: &mut [f64], unlimited: Option<&[f64]>, pc: &mut [f64], caps: &mut [f64]) -> f64 {
        let n = area.len();
        let f = self.friction;
        let half = 0.5 * self.ds;
        let lo = self.min_area;
        let grad = |i: usize, x: f64| {
            let q = self.discharge[i];
            self.sign * (f * q * q.abs() / area_pow_8_3(x) - self.psi[i])
        };
        let mut removed = 0.0;
        pc[n - 1] = 0.0;
        let cap = self.closure.max_area_at(0.0);
        let hi = cap.max(lo);
        let x = area[n - 1];
        let target = match unlimited {
            _ if x > hi => hi,
            Some(u) if self.sign > 0.0 => u[n - 1].min(hi).max(x),
            _ => x,
        };
        removed += self.volume[n - 1] * (x - target);
        area[n - 1] = target;
        caps[n - 1] = cap;
        let mut g_next = grad(n - 1, area[n - 1]);
        for i in (0..n - 1).rev() {
            let base = pc[i + 1] - half * g_next;
            let mut x = area[i];
            let mut g_i = grad(i, x);
            let mut p = base - half * g_i;
            let mut cap = self.closure.max_area_at(p);
            let mut y = x;
            if x > cap.max(lo) {
                y = self.limit_node(i, base, lo, x);
            } else if let Some(u) = unlimited {
                // Held below its unlimited root by a bound that has since moved up: let it
                // rise to the consistent limit (derived sign only; with the printed sign a
                // rise lowers the bound and is left to the next iteration).
                let ub = u[i];
                if self.sign > 0.0 && ub > x && x < cap.max(lo) * (1.0 - 1e-12) {
                    y = if ub <= self.bound_at(i, base, ub) { ub } else { self.limit_node(i, base, x, ub) };
                }
            }
            if y != x {
                removed += self.volume[i] * (x - y);
                x = y;
                area[i] = x;
                g_i = grad(i, x);
                p = base - half * g_i;
                cap = self.closure.max_area_at(p);
            }
            pc[i] = p;
            caps[i] = cap;
            g_next = g_i;
        }
        removed
    }

    /// max(S_min, S_max(P_c,i)) at node i when its area is x and P_c,i = base − Δs/2 g_i(x).
    #[inline]
    fn bound_at(&self, i: usize, base: f64, x: f64) -> f64 {
        let q = self.discharge[i];
        let p = base - 0.5 * self.ds * self.sign * (self.friction * q * q.abs() / area_pow_8_3(x) - self.psi[i]);
        self.closure.max_area_at(p).max(self.min_area)
    }

    /// Largest S in [x_lo, x_hi] with S ≤ max(S_min, S_max(base − Δs/2 · g_i(S))) at node i,
    /// given that x_lo satisfies it and x_hi does not (see [`Self::limit_sweep`]).
    fn limit_node(&self, i: usize, base: f64, x_lo: f64, x_hi: f64) -> f64 {
        let lo = self.min_area;
        let bound = |x: f64| self.bound_at(i, base, x);
        if self.sign > 0.0 {
            // h(x) = x − bound(x) is increasing, h(x_lo) ≤ 0 < h(x_hi): Illinois regula
            // falsi on the bracket, returning the left end (where x ≤ bound(x) holds).
            let (mut a, mut b) = (x_lo, x_hi);
            let mut hb = b - bound(b);
            // The root is usually close to x_hi (the bound moved a little since the last
            // iteration): try tight brackets first.
            let mut ha = f64::NAN;
            for rel in [1e-6, 1e-4, 1e-2] {
                let c = x_hi * (1.0 - rel);
                if c <= a {
                    break;
                }
                let hc = c - bound(c);
                if hc <= 0.0 {
                    a = c;
                    ha = hc;
                    break;
                }
                b = c;
                hb = hc;
            }
            if ha.is_nan() {
                ha = a - bound(a);
            }
            if ha >= 0.0 {
                return a.max(lo).min(bound(a)).max(lo);
            }
            let mut side = 0i8;
            for _ in 0..200 {
                if b - a <= 1e-13 * a {
                    break;
                }
                let mut c = (a * hb - b * ha) / (hb - ha);
                if !(c > a && c < b) {
                    c = 0.5 * (a + b);
                }
                let hc = c - bound(c);
                if hc <= 0.0 {
                    a = c;
                    ha = hc;
                    if side == -1 {
                        hb *= 0.5;
                    }
                    side = -1;
                } else {
                    b = c;
                    hb = hc;
                    if side == 1 {
                        ha *= 0.5;
                    }
                    side = 1;
                }
            }
            a
        } else {
            // Printed sign: lowering S lowers the bound too; x ← bound(x) decreases
            // monotonically to the largest consistent S below x_hi.
            let mut x = bound(x_hi).min(x_hi);
            for _ in 0..500 {
                let y = bound(x).min(x);
                if x - y <= 1e-13 * x {
                    return y;
                }
                x = y;
            }
            x
        }
    }

    /// Node bedload fluxes Q_s(Q_i, S_i) for output.
    fn refresh_fluxes(&mut self) {
        for i in 0..self.sediment_flux.len() {
            self.sediment_flux[i] = self.bedload.flux(self.discharge[i].abs(), self.state.area[i]);
        }
    }

    // ---------------------------------------------------------------- Eq 1

    /// One backward-Euler sweep of the Exner equation over Δt = `dt` from `self.old`, with
    /// bounds `caps` and creep rates `creep`, writing S into `out` and, into `unlimited`, the
    /// root the node would have without its upper bound (what the limiter may let it rise
    /// to when the bound moves up). Nodes are visited in flow order, so each node's
    /// upstream neighbours are final when it is solved.
    fn sweep(&self, dt: f64, caps: &[f64], creep: &[f64], out: &mut [f64], unlimited: &mut [f64], flux: &mut [f64]) -> SweepResult {
        let n = out.len();
        let mut res = SweepResult::default();
        let law = &self.bedload;
        let phi_s = self.solid_fraction;
        let creeps = self.closure.creeps();
        let faces = &self.faces;
        for (k, f) in faces.iter().enumerate() {
            if f.up == NONE {
                flux[k] = f.fixed;
            }
        }
        for &iu in &self.order {
            let i = iu as usize;
            // Faces i (upstream side, the head face for i = 0) and i + 1 (downstream side,
            // the terminus face for i = n − 1). Incoming faces are final (their upstream
            // nodes come earlier in flow order); outgoing ones depend on S_i through
            // F = max(0, c1 Q_s(q, S_i) − c0).
            let mut inflow = 0.0;
            let mut outs = [(0.0f64, 0.0f64, 0.0f64, 0usize); 2];
            let mut n_out = 0;
            for k in [i, i + 1] {
                let f = &faces[k];
                if f.up == iu {
                    let c0 = if f.upup == NONE { 0.0 } else { (f.c1 - 1.0) * law.flux(f.q2, out[f.upup as usize]) };
                    outs[n_out] = (f.q, f.c1, c0, k);
                    n_out += 1;
                } else {
                    inflow += flux[k];
                }
            }
            let w = phi_s * self.volume[i];
            let s_old = self.old[i];
            let c = if creeps { creep[i] } else { 0.0 };
            // g(S) = α S + β − Σ_out F(S), increasing in S.
            // Creep acts on the channel above the floor, −c (S − S_min): there is nothing to
            // close in a channel that does not exist. Closing (c ≥ 0) is implicit, opening
            // (overpressure, c < 0) explicit and bounded by the step control and the guard.
            let lo = self.min_area;
            let (alpha, beta) = if c >= 0.0 {
                (w / dt + w * c, -w / dt * s_old - w * c * lo + inflow)
            } else {
                (w / dt, -w / dt * s_old + w * c * (s_old - lo) + inflow)
            };
            let hi = caps[i].max(lo);
            let outflow = |x: f64| -> (f64, f64) {
                let mut q = 0.0;
                let mut d = 0.0;
                for &(qq, c1, c0, _) in &outs[..n_out] {
                    let (a, b) = law.flux_and_slope(qq, x);
                    let v = c1 * a - c0;
                    if v > 0.0 {
                        q += v;
                        d += c1 * b;
                    }
                }
                (q, d)
            };
            let g = |x: f64| alpha * x + beta - outflow(x).0;
            // Root of g on [a, b] given g(a) < 0 < g(b). At and beyond the threshold area
            // there is no transport and g is linear.
            let thr = outs[..n_out].iter().map(|o| law.threshold_area(o.0)).fold(0.0f64, f64::max);
            let root = |a: f64, b: f64| -> (f64, u32) {
                if thr < b {
                    let t = thr.max(a);
                    if g(t) <= 0.0 {
                        return ((-beta / alpha).clamp(t, b), 1);
                    }
                    newton(alpha, beta, &outflow, s_old.clamp(a, t), a, t, self.newton_tol)
                } else {
                    newton(alpha, beta, &outflow, s_old.clamp(a, b), a, b, self.newton_tol)
                }
            };
            let (x, iters, free) = if n_out == 0 {
                let r = (-beta / alpha).max(lo);
                (r.min(hi), 0, r)
            } else if g(lo) >= 0.0 {
                (lo, 1, lo)
            } else if g(hi) <= 0.0 {
                // Held at the bound; the unlimited root lies in [hi, (out(hi) − β)/α].
                let ub = ((outflow(hi).0 - beta) / alpha).max(hi);
                let r = if g(ub) <= 0.0 { ub } else { root(hi, ub).0 };
                (hi, 2, r)
            } else {
                let (r, it) = root(lo, hi);
                (r, it, r)
            };
            unlimited[i] = free;
            out[i] = x;
            res.newton_iterations += iters as u64;
            // Booking: g(x)·Δt is what the projection added (x at a bound) or the Newton
            // residual (x inside).
            let gx = g(x) * dt;
            if x <= lo && gx > 0.0 {
                res.budget.floor_fill += gx;
            } else if x >= hi && gx < 0.0 {
                res.budget.flank_collapse -= gx;
            } else {
                res.budget.solver_defect += gx;
            }
            let c_term = if c >= 0.0 { w * c * (x - lo) } else { w * c * (s_old - lo) };
            res.budget.creep_inflow += c_term * dt;
            // The outgoing face fluxes, now final.
            for &(qq, c1, c0, k) in &outs[..n_out] {
                flux[k] = (c1 * law.flux(qq, x) - c0).max(0.0);
            }
        }
        // Boundary faces: the head face carries bedload in (fixed) or out (node 0's), the
        // terminus face carries node n − 1's out (nothing comes in there).
        res.budget.imported += if faces[0].up == NONE { flux[0] } else { -flux[0] } * dt;
        if faces[n].up != NONE {
            res.budget.exported += flux[n] * dt;
        }
        res
    }

    /// Volume-weighted relative change between the new iterate and the last one,
    /// Σ V_i |S_i − S_i'| / Σ V_i S_i (the Picard residual).
    fn picard_change(&self, new: &[f64]) -> f64 {
        let (mut d, mut v) = (0.0, 0.0);
        for ((&w, &x), &y) in self.volume.iter().zip(new).zip(&self.iterate) {
            d += w * (x - y).abs();
            v += w * x;
        }
        d / v
    }

    /// Tries one step of length `dt`; on success the state is advanced.
    fn try_step(&mut self, dt: f64) -> Result<bool, SolverError> {
        let n = self.state.area.len();
        // Backward Euler: the forcing of the end of the step.
        let t_new = self.state.time + dt;
        self.set_forcing_time(t_new);
        self.old.copy_from_slice(&self.state.area);
        self.iterate.copy_from_slice(&self.state.area);
        let mut caps = std::mem::take(&mut self.work_cap);
        let mut creep = std::mem::take(&mut self.work_creep);
        let mut pc = std::mem::take(&mut self.work_pc);
        let mut new = std::mem::take(&mut self.work_new);
        let mut unlimited = std::mem::take(&mut self.work_unlimited);
        let mut flux = std::mem::take(&mut self.work_flux);
        caps.copy_from_slice(&self.max_area);
        creep.copy_from_slice(&self.creep);
        let mut result = SweepResult::default();
        let mut removed = 0.0;
        let mut residual = f64::INFINITY;
        let mut last_residual = f64::INFINITY;
        let mut iterations = 0;
        let mut newton = 0u64;
        for k in 0..self.picard_max {
            if k > 0 && esker_core::runner::stop_all_requested() {
                // Abandon the step; the state is untouched and the run stops.
                self.work_new = new;
                self.work_unlimited = unlimited;
                self.work_flux = flux;
                self.work_cap = caps;
                self.work_creep = creep;
                self.work_pc = pc;
                let t = self.state.time;
                self.set_forcing_time(t);
                return Ok(false);
            }
            iterations = k + 1;
            // Forward: implicit Exner with the current bounds and creep rates.
            result = self.sweep(dt, &caps, &creep, &mut new, &mut unlimited, &mut flux);
            newton += result.newton_iterations;
            // Backward: P_c and the consistent limit, which also gives the next bounds.
            removed = self.limit_sweep(&mut new, Some(&unlimited), &mut pc, &mut caps);
            if self.closure.creeps() {
                self.closure.creep_rate(&pc, &mut creep);
            }
            residual = self.picard_change(&new);
            self.iterate.copy_from_slice(&new);
            if residual <= self.picard_tol {
                break;
            }
            // Give up early when the observed contraction cannot reach the tolerance in the
            // iterations left: a shorter step contracts faster.
            if k >= 2 {
                let rate = residual / last_residual;
                let left = (self.picard_max - k - 1) as i32;
                if rate >= 1.0 || residual * rate.powi(left) > 10.0 * self.picard_tol {
                    break;
                }
            }
            last_residual = residual;
        }
        let converged = residual <= self.picard_tol;
        // Accuracy control on the rate-driven part: nodes that end on a bound moved there by
        // the (instantaneous, exact) limiter, not by integrating a rate. The measure is the
        // volume-weighted relative change Σ V_i |ΔS_i| / Σ V_i S_i over those nodes, a
        // quantity that converges with the grid: a pointwise measure is set by the node a
        // deposition front is crossing, which changes by O(1) whatever Δt, and forced steps
        // of Δs / (front speed) (issue 17: 79 of 273 steps rejected at 10,000 nodes). A
        // pointwise guard of 4 × `max_relative_change` remains for the explicit opening
        // creep under overpressure.
        let (mut moved, mut held, mut pointwise) = (0.0f64, 0.0f64, 0.0f64);
        for i in 0..n {
            let hi = caps[i].max(self.min_area);
            let bound = new[i] <= self.min_area * (1.0 + 1e-12) || new[i] >= hi * (1.0 - 1e-12);
            if !bound {
                let d = (new[i] - self.old[i]).abs();
                moved += self.volume[i] * d;
                held += self.volume[i] * self.old[i];
                pointwise = pointwise.max(d / self.old[i]);
            }
        }
        let weighted = if held > 0.0 { moved / held } else { 0.0 };
        let change = weighted.max(0.25 * pointwise);
        let at_min = dt <= self.dt_min * (1.0 + 1e-12);
        let accept = (converged && change <= self.max_change) || at_min;
        if accept {
            let mut budget = result.budget;
            budget.flank_collapse += self.solid_fraction * removed;
            for i in 0..n {
                if !new[i].is_finite() || !pc[i].is_finite() {
                    return Err(SolverError::NonFinite { what: "S or P_c", s: self.s[i], time: self.state.time });
                }
                self.state.rate[i] = (new[i] - self.old[i]) / dt;
            }
            std::mem::swap(&mut self.state.area, &mut new);
            std::mem::swap(&mut self.effective_pressure, &mut pc);
            std::mem::swap(&mut self.max_area, &mut caps);
            std::mem::swap(&mut self.creep, &mut creep);
            self.state.budget.add(&budget);
            self.state.time += dt;
            let st = &mut self.state.stats;
            st.steps += 1;
            if !converged {
                st.unconverged_steps += 1;
            }
            st.picard_iterations = iterations;
            st.picard_residual = residual;
            st.newton_iterations = newton as f64 / (iterations as f64 * n as f64);
            st.last_change = change;
            st.last_time_step = dt;
            self.refresh_fluxes();
        } else {
            self.state.stats.rejected_steps += 1;
            let t = self.state.time;
            self.set_forcing_time(t);
        }
        self.work_new = new;
        self.work_unlimited = unlimited;
        self.work_flux = flux;
        self.work_cap = caps;
        self.work_creep = creep;
        self.work_pc = pc;
        // Controller.
        let grow = if change > 0.0 { (0.9 * self.max_change / change).min(2.0) } else { 2.0 };
        let factor = if accept {
            // Many Picard iterations mean a strongly coupled step: do not grow.
            if iterations * 2 > self.picard_max {
                grow.clamp(0.5, 1.0)
            } else {
                grow.max(0.5)
            }
        } else if !converged {
            0.5
        } else {
            grow.clamp(0.1, 0.9)
        };
        self.state.time_step = (dt * factor).clamp(self.dt_min, self.dt_max);
        Ok(accept)
    }

    /// Advances to `until` (s), landing on it exactly, or until `max_steps` accepted steps
    /// were taken. Returns the accepted steps taken.
    pub fn advance(&mut self, until: f64, max_steps: u64) -> Result<u64, SolverError> {
        let mut taken = 0;
        if !self.evolve {
            if until > self.state.time {
                self.state.time = until;
                self.state.stats.steps += 1;
                taken = 1;
            }
            return Ok(taken);
        }
        while self.state.time < until && taken < max_steps {
            // A stop asked of every run of the process (SIGTERM, Ctrl-C): return at once
            // so that the runner sees it, rather than after a whole chunk of steps (issue 18
            // item 9). One check per step attempt and per Picard iteration (below) keeps the
            // reaction time to one sweep of the grid.
            if esker_core::runner::stop_all_requested() {
                break;
            }
            let remaining = until - self.state.time;
            let proposed = self.state.time_step;
            // Land on `until`; avoid leaving a sliver shorter than Δt_min behind.
            let dt = if remaining <= proposed * (1.0 + 1e-9) || remaining - proposed < self.dt_min {
                remaining
            } else {
                proposed
            };
            let clipped_to_target = dt < proposed;
            if self.try_step(dt)? {
                taken += 1;
                if clipped_to_target {
                    // Keep the controller's proposal: a short landing step says nothing
                    // about how large the next step may be.
                    self.state.time_step = self.state.time_step.max(proposed);
                }
                if (until - self.state.time).abs() <= 1e-12 * until.abs().max(1.0) {
                    self.state.time = until;
                }
            } else if dt <= self.dt_min {
                // try_step accepts at dt_min, so this is unreachable; guard against a loop.
                break;
            }
        }
        Ok(taken)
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

/// Safeguarded Newton for α x + β − out(x) = 0 on [lo, hi] where the left side is
/// increasing, starting at `x0`. Returns the root and the iterations.
#[inline]
fn newton<F: Fn(f64) -> (f64, f64)>(alpha: f64, beta: f64, outflow: &F, x0: f64, lo: f64, hi: f64, tol: f64) -> (f64, u32) {
    let (mut a, mut b) = (lo, hi);
    let mut x = x0;
    for it in 1..=100 {
        let (q, dq) = outflow(x);
        let g = alpha * x + beta - q;
        if g > 0.0 {
            b = x;
        } else {
            a = x;
        }
        let dg = alpha - dq; // > 0
        let step = g / dg;
        if step.abs() <= tol * x {
            return ((x - step).clamp(a, b), it);
        }
        let mut next = x - step;
        if !(next >= a && next <= b) {
            next = 0.5 * (a + b);
        }
        if (b - a) <= tol * a {
            return (next, it);
        }
        x = next;
    }
    (x, 100)
}

/// An order of the nodes in which every node comes after the nodes it receives sediment
/// from (faces carry sediment in the direction of the water).
fn flow_order(faces: &[Face]) -> Vec<u32> {
    let n = faces.len() - 1;
    // Fast path: all interior faces flow downstream (or not at all).
    if faces[1..n].iter().all(|f| f.discharge >= 0.0) {
        return (0..n as u32).collect();
    }
    if faces[1..n].iter().all(|f| f.discharge <= 0.0) {
        return (0..n as u32).rev().collect();
    }
    // Kahn's algorithm; each node depends on at most its two neighbours.
    let mut indeg = vec![0u8; n];
    for i in 0..n {
        if i > 0 && faces[i].discharge > 0.0 {
            indeg[i] += 1;
        }
        if i + 1 < n && faces[i + 1].discharge < 0.0 {
            indeg[i] += 1;
        }
    }
    let mut ready: Vec<usize> = (0..n).filter(|&i| indeg[i] == 0).collect();
    let mut order = Vec::with_capacity(n);
    while let Some(i) = ready.pop() {
        order.push(i as u32);
        // i feeds i+1 if face i+1 flows downstream, i−1 if face i flows upstream.
        if i + 1 < n && faces[i + 1].discharge > 0.0 {
            indeg[i + 1] -= 1;
            if indeg[i + 1] == 0 {
                ready.push(i + 1);
            }
        }
        if i > 0 && faces[i].discharge < 0.0 {
            indeg[i - 1] -= 1;
            if indeg[i - 1] == 0 {
                ready.push(i - 1);
            }
        }
    }
    debug_assert_eq!(order.len(), n, "flow graph along a line has no cycles");
    order
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flow_order_respects_dependencies() {
        // Divide at node 2 and confluence at node 5.
        let q = [1.0, -1.0, -2.0, 1.0, 2.0, 3.0, -1.0, -2.0, -1.0];
        let faces: Vec<Face> = q.iter().map(|&d| Face::stagnant(d, 0.0)).collect();
        let order = flow_order(&faces);
        let n = faces.len() - 1;
        assert_eq!(order.len(), n);
        let pos: Vec<usize> = {
            let mut p = vec![0; n];
            for (k, &i) in order.iter().enumerate() {
                p[i as usize] = k;
            }
            p
        };
        for i in 0..n {
            if i > 0 && faces[i].discharge > 0.0 {
                assert!(pos[i - 1] < pos[i]);
            }
            if i + 1 < n && faces[i + 1].discharge < 0.0 {
                assert!(pos[i + 1] < pos[i]);
            }
        }
    }

    #[test]
    fn newton_finds_root_of_monotone_function() {
        let out = |x: f64| (1.0 / x, -1.0 / (x * x));
        // x − 2 − 1/x = 0 → x = 1 + √2.
        let (x, it) = newton(1.0, -2.0, &out, 0.5, 0.1, 10.0, 1e-14);
        assert!((x - (1.0 + 2f64.sqrt())).abs() < 1e-12, "{x}");
        assert!(it < 20);
    }
}
