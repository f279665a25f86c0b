//! The grain scene's time step: Eq 13, Δt = ε / sqrt(max k / min m), over the grains
//! there are and those an inserting module will add, checked against a given
//! `time_step` and lowered to what an active fluid coupling allows.

use super::DemScene;
use crate::error::ModelError;

impl DemScene {
    /// The Eq 13 time step for the grains `g`, s.
    pub(super) fn stable_time_step_of(&self, g: &crate::grains::GrainSet) -> f64 {
        let k = self.contact.max_stiffness(g);
        let m = g.mass.iter().cloned().fold(f64::INFINITY, f64::min);
        if k > 0.0 && m.is_finite() {
            1.0 / (k / m).sqrt()
        } else {
            f64::INFINITY
        }
    }

    /// The Eq 13 time step for the current grains and those the active modules may add
    /// ([`BoundaryCondition::grains_to_come`]), s.
    pub(super) fn stable_time_step_with_arrivals(&self) -> f64 {
        let mut limit = self.stable_time_step();
        for b in self.boundaries.iter().filter(|b| b.active) {
            if let Some(extra) = b.module.grains_to_come() {
                // The scene's grains and the ones to come, every array complete (a
                // contact law from a plugin library may read more than radii).
                let mut all = self.world.grains.clone();
                all.id.extend_from_slice(&extra.id);
                all.radius.extend_from_slice(&extra.radius);
                all.mass.extend_from_slice(&extra.mass);
                all.inertia.extend_from_slice(&extra.inertia);
                all.position.extend_from_slice(&extra.position);
                all.velocity.extend_from_slice(&extra.velocity);
                all.acceleration.extend_from_slice(&extra.acceleration);
                all.angular_velocity.extend_from_slice(&extra.angular_velocity);
                all.angular_acceleration.extend_from_slice(&extra.angular_acceleration);
                all.force.extend_from_slice(&extra.force);
                all.torque.extend_from_slice(&extra.torque);
                all.displacement.extend_from_slice(&extra.displacement);
                all.normal_force_sum.extend_from_slice(&extra.normal_force_sum);
                all.flags.extend_from_slice(&extra.flags);
                limit = limit.min(self.stable_time_step_of(&all));
            }
        }
        limit
    }

    /// The step of a stage: `time_step` if given and below the elastic limit, else ε
    /// times the limit, lowered to what an active fluid allows.
    pub(super) fn choose_time_step(&self) -> Result<f64, ModelError> {
        let limit = self.stable_time_step_with_arrivals();
        self.contact_failure()?;
        let mut dt = match self.params.time_step {
            Some(dt) => {
                if dt > limit {
                    return Err(ModelError::Setup(format!(
                        "time_step {dt:.3e} s exceeds the elastic limit sqrt(min m / max k) = {limit:.3e} s (Eq 13 with ε = 1); use a smaller time_step or a softer youngs_modulus"
                    )));
                }
                dt
            }
            None => self.params.safety_factor * limit,
        };
        for f in self.fluids.iter().filter(|f| f.active) {
            if let Some(fdt) = f.module.max_time_step(&self.world) {
                if fdt < dt {
                    crate::log::message(&format!("warning: fluid `{}` limits the time step to {fdt:.3e} s (grain limit {dt:.3e} s)", f.module.name()));
                    dt = fdt;
                }
            }
        }
        if !dt.is_finite() {
            return Err(ModelError::Setup("no finite time step: the scene has no grains with stiffness".into()));
        }
        Ok(dt)
    }
}
