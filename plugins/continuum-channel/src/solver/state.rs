//! What the channel solver carries from step to step and what it reports about it.
//!
//! - [`SolverState`]: everything that evolves (S, dS/dt, t, the proposed Δt, the budget,
//!   the counters); it is the restart state, and [`ChannelSolver::restore`] rebuilds
//!   every derived field (P_c, S_max, creep rates, node fluxes) from it bit for bit.
//! - [`SedimentBudget`]: the cumulative sediment volumes behind the Exner budget, so that
//!   the budget error (see `ChannelSolver::budget_error`) closes to round-off.
//! - [`SolverStats`]: step counters and the diagnostics of the last accepted step.
//! - [`SolverError`]: why a step or a restore failed.
//!
//! The edits of the state from outside a step ([`ChannelSolver::set_area`],
//! [`ChannelSolver::restore`]) live here too: both end with the same limiting sweep that
//! ends every step, so an edited state satisfies the bounds as an accepted one does.

use serde::{Deserialize, Serialize};

use super::ChannelSolver;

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
    pub(super) fn add(&mut self, o: &SedimentBudget) {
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

impl ChannelSolver {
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
}
