//! What a [`ChannelSolver`] shows of itself: read-only views of the fields and the
//! quantities derived from them.
//!
//! The views (coordinates, control volumes, Q, ṁ, P_c, P_i, H, b, ψ, S, S_max, Q_s,
//! dS/dt, t, Δt, counters, budget, the laws) borrow the solver's own arrays; nothing here
//! changes the state. The derived quantities are the channel volume Σ S_i V_i and the
//! budget error (1 − Φ)(V − V₀) − predicted (round-off when the sediment is conserved),
//! where a channel exists (S ≥ existence_factor × S_min), its length and the upstream end
//! of the reach connected to the terminus (by inverse quadratic interpolation of S, so
//! that it converges with the scheme), P_c between nodes, and the largest violation of
//! the bounds (0 for every accepted state). The node bedload fluxes Q_s(Q_i, S_i) shown
//! for output are refreshed here after each change of S.

use crate::closure::SedimentClosure;
use crate::physics::Bedload;

use super::{interpolate, ChannelSolver, SedimentBudget, SolverState, SolverStats};

impl ChannelSolver {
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

    /// Node bedload fluxes Q_s(Q_i, S_i) for output.
    pub(super) fn refresh_fluxes(&mut self) {
        for i in 0..self.sediment_flux.len() {
            self.sediment_flux[i] = self.bedload.flux(self.discharge[i].abs(), self.state.area[i]);
        }
    }
}
