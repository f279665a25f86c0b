//! Time stepping: the Picard coupling within a step, the step-size control and
//! [`ChannelSolver::advance`].
//!
//! A step of length Δt takes the forcing of its end (backward Euler), then alternates the
//! forward Exner sweep (Eq 1 with the current bounds and creep rates, see `exner`) and the
//! backward limiting sweep (Eq 5, which gives P_c and the next bounds and creep rates, see
//! `limits`) until the volume-weighted change of S between two iterates,
//! Σ V_i |ΔS_i| / Σ V_i S_i, is within the Picard tolerance, or until the observed
//! contraction shows that it will not get there in the iterations left.
//!
//! The step is accepted when it converged and its change of S (volume-weighted over the
//! nodes not on a bound, with a pointwise guard of 4 × `max_relative_change`) is within
//! `max_relative_change`, or when Δt is already the minimum (counted as unconverged if it
//! did not converge); a rejected step leaves the state untouched. The controller then
//! proposes the next Δt from the change, not growing after a strongly coupled step.
//! `advance` lands on its target time exactly, and returns within one sweep when a
//! process-wide stop ([`esker_core::runner::stop_all_requested`]) is asked.

use super::exner::SweepResult;
use super::{ChannelSolver, SolverError};

/// The scratch arrays of one step, taken from the solver for the step (so that the sweeps
/// may borrow the solver while they write them) and given back at its end.
struct Work {
    new: Vec<f64>,
    unlimited: Vec<f64>,
    flux: Vec<f64>,
    caps: Vec<f64>,
    creep: Vec<f64>,
    pc: Vec<f64>,
}

/// What the Picard iteration of one step ended with.
struct Picard {
    /// The last forward sweep's booking and Newton iterations.
    result: SweepResult,
    /// Channel volume the last limiting sweep removed, m³ (not yet × (1 − Φ)).
    removed: f64,
    /// Picard residual of the last iteration.
    residual: f64,
    /// Iterations taken.
    iterations: u32,
    /// Newton iterations over all the iterations.
    newton: u64,
}

impl ChannelSolver {
    /// Takes the scratch arrays for a step.
    fn take_work(&mut self) -> Work {
        let caps = std::mem::take(&mut self.work_cap);
        let creep = std::mem::take(&mut self.work_creep);
        let pc = std::mem::take(&mut self.work_pc);
        let new = std::mem::take(&mut self.work_new);
        let unlimited = std::mem::take(&mut self.work_unlimited);
        let flux = std::mem::take(&mut self.work_flux);
        Work { new, unlimited, flux, caps, creep, pc }
    }

    /// Gives the scratch arrays back after a step.
    fn put_work(&mut self, w: Work) {
        self.work_new = w.new;
        self.work_unlimited = w.unlimited;
        self.work_flux = w.flux;
        self.work_cap = w.caps;
        self.work_creep = w.creep;
        self.work_pc = w.pc;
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
        // Backward Euler: the forcing of the end of the step.
        let t_new = self.state.time + dt;
        self.set_forcing_time(t_new);
        self.old.copy_from_slice(&self.state.area);
        self.iterate.copy_from_slice(&self.state.area);
        let mut w = self.take_work();
        w.caps.copy_from_slice(&self.max_area);
        w.creep.copy_from_slice(&self.creep);
        let Some(picard) = self.picard(dt, &mut w) else {
            // Abandon the step; the state is untouched and the run stops.
            self.put_work(w);
            let t = self.state.time;
            self.set_forcing_time(t);
            return Ok(false);
        };
        let converged = picard.residual <= self.picard_tol;
        let change = self.step_change(&w.new, &w.caps);
        let at_min = dt <= self.dt_min * (1.0 + 1e-12);
        let accept = (converged && change <= self.max_change) || at_min;
        if accept {
            self.commit_step(dt, &mut w, &picard, converged, change)?;
        } else {
            self.state.stats.rejected_steps += 1;
            let t = self.state.time;
            self.set_forcing_time(t);
        }
        self.put_work(w);
        self.state.time_step = self.next_time_step(dt, change, accept, converged, picard.iterations);
        Ok(accept)
    }

    /// The Picard iteration of a step of length `dt` from `self.old`: forward Exner sweep,
    /// backward limiting sweep, new creep rates, until the residual is within tolerance or
    /// cannot get there. Leaves the last iterate in `w.new` and its P_c, bounds and creep
    /// rates in `w`. None when a process-wide stop was asked (the state is untouched).
    fn picard(&mut self, dt: f64, w: &mut Work) -> Option<Picard> {
        let mut result = SweepResult::default();
        let mut removed = 0.0;
        let mut residual = f64::INFINITY;
        let mut last_residual = f64::INFINITY;
        let mut iterations = 0;
        let mut newton = 0u64;
        for k in 0..self.picard_max {
            if k > 0 && esker_core::runner::stop_all_requested() {
                return None;
            }
            iterations = k + 1;
            // Forward: implicit Exner with the current bounds and creep rates.
            result = self.sweep(dt, &w.caps, &w.creep, &mut w.new, &mut w.unlimited, &mut w.flux);
            newton += result.newton_iterations;
            // Backward: P_c and the consistent limit, which also gives the next bounds.
            removed = self.limit_sweep(&mut w.new, Some(&w.unlimited), &mut w.pc, &mut w.caps);
            if self.closure.creeps() {
                self.closure.creep_rate(&w.pc, &mut w.creep);
            }
            residual = self.picard_change(&w.new);
            self.iterate.copy_from_slice(&w.new);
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
        Some(Picard { result, removed, residual, iterations, newton })
    }

    /// The step-size measure of a step that ends at `new` with bounds `caps`:
    /// max(Σ V_i |ΔS_i| / Σ V_i S_i, ¼ max_i |ΔS_i|/S_i) over the nodes not on a bound.
    fn step_change(&self, new: &[f64], caps: &[f64]) -> f64 {
        let n = self.state.area.len();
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
        weighted.max(0.25 * pointwise)
    }

    /// Accepts the step of length `dt` that the Picard iteration `picard` ended with in `w`:
    /// books its budget, swaps the new S, P_c, bounds and creep rates in (the old ones go
    /// back to `w` as scratch), and updates the counters.
    fn commit_step(&mut self, dt: f64, w: &mut Work, picard: &Picard, converged: bool, change: f64) -> Result<(), SolverError> {
        let n = self.state.area.len();
        let mut budget = picard.result.budget;
        budget.flank_collapse += self.solid_fraction * picard.removed;
        for i in 0..n {
            if !w.new[i].is_finite() || !w.pc[i].is_finite() {
                return Err(SolverError::NonFinite { what: "S or P_c", s: self.s[i], time: self.state.time });
            }
            self.state.rate[i] = (w.new[i] - self.old[i]) / dt;
        }
        std::mem::swap(&mut self.state.area, &mut w.new);
        std::mem::swap(&mut self.effective_pressure, &mut w.pc);
        std::mem::swap(&mut self.max_area, &mut w.caps);
        std::mem::swap(&mut self.creep, &mut w.creep);
        self.state.budget.add(&budget);
        self.state.time += dt;
        let st = &mut self.state.stats;
        st.steps += 1;
        if !converged {
            st.unconverged_steps += 1;
        }
        st.picard_iterations = picard.iterations;
        st.picard_residual = picard.residual;
        st.newton_iterations = picard.newton as f64 / (picard.iterations as f64 * n as f64);
        st.last_change = change;
        st.last_time_step = dt;
        self.refresh_fluxes();
        Ok(())
    }

    /// The controller: the Δt to try after a step of length `dt` with step-size measure
    /// `change` that was accepted or not and took `iterations` Picard iterations.
    fn next_time_step(&self, dt: f64, change: f64, accept: bool, converged: bool, iterations: u32) -> f64 {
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
        (dt * factor).clamp(self.dt_min, self.dt_max)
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
