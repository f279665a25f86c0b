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
//! - Eq 5 (sign: see [`PressureGradient`](crate::params::PressureGradient)): P_c,n−1 = 0 and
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
//!
//! # Modules
//! The solver is one type, [`ChannelSolver`], whose methods are spread over the modules
//! below by job; each module's overview says which part of the scheme above it holds.
//! - `state`: what evolves and what is reported about it: the restart state
//!   ([`SolverState`]), the sediment budget ([`SedimentBudget`]), the counters
//!   ([`SolverStats`]), the errors ([`SolverError`]), and the edits of the state
//!   (`set_area`, `restore`).
//! - `grid`: the grid, the fixed fields (H, b, ψ of Eq 4, P_i, ṁ), the file inputs
//!   ([`Inputs`]) and the constructors.
//! - `flow`: Eq 6 and the direction of the water: the forcing at a time, the discharge,
//!   the upwinded faces and the flow order of the nodes.
//! - `limits`: Eq 5 and the bounds: the backward sweep for P_c that limits S to
//!   [S_min, S_max(P_c)] consistently.
//! - `exner`: Eq 1: the implicit sweep in flow order, one bracketed Newton solve a node.
//! - `stepping`: the Picard coupling within a step, the step-size control, `advance`.
//! - `diagnostics`: the read-only views of the fields and the derived quantities
//!   (channel volume, length and start, budget error, bound violation).

mod diagnostics;
mod exner;
mod flow;
mod grid;
mod limits;
mod state;
mod stepping;

pub use grid::Inputs;
pub(crate) use grid::interpolate;
pub use state::{SedimentBudget, SolverError, SolverState, SolverStats};

use crate::closure::SedimentClosure;
use crate::forcing::MeltSchedule;
use crate::params::FluxScheme;
use crate::physics::Bedload;

use flow::Face;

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
