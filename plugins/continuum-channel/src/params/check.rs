//! The physical and consistency checks of the `continuum-channel` parameters, one group
//! of fields a function, in the order the errors are listed; each error names its field.

use std::path::Path;

use esker_core::error::ParamError;

use super::{Closure, ContinuumChannelParams, Figure, IceGeometry, Numerics};
use crate::closure::WidthFit;

/// Refuses `value` unless it is a finite number > 0 (in `unit`).
fn positive(errors: &mut Vec<ParamError>, field: &str, value: f64, unit: &str) {
    if !(value.is_finite() && value > 0.0) {
        errors.push(ParamError::new(field, format!("must be a finite number > 0 {unit}, got {value}")));
    }
}

/// Refuses `value` unless it is a finite number ≥ 0 (in `unit`; "" for a pure number).
fn non_negative(errors: &mut Vec<ParamError>, field: &str, value: f64, unit: &str) {
    if !(value.is_finite() && value >= 0.0) {
        let unit = if unit.is_empty() { String::new() } else { format!(" {unit}") };
        errors.push(ParamError::new(field, format!("must be ≥ 0{unit}, got {value}")));
    }
}

/// Refuses `value` unless it is finite.
fn finite(errors: &mut Vec<ParamError>, field: &str, value: f64) {
    if !value.is_finite() {
        errors.push(ParamError::new(field, format!("must be finite, got {value}")));
    }
}

impl ContinuumChannelParams {
    /// Physical and consistency checks; each error names the field.
    pub fn check(&self) -> Vec<ParamError> {
        let mut e = Vec::new();
        self.check_grid(&mut e);
        self.ice.check(&mut e);
        self.check_bed_and_forcing(&mut e);
        self.check_channel(&mut e);
        self.check_laws(&mut e);
        self.numerics.check(&mut e);
        if self.figure.enabled {
            self.figure.check(&mut e);
        }
        // Ice must not be negative anywhere (checked on the nodes; a profile file is checked
        // when it is read).
        if e.is_empty() && self.profile.is_none() {
            self.check_ice_thickness(&mut e);
        }
        e
    }

    /// The grid: 3 to 5e7 nodes along a channel of positive length L (m).
    fn check_grid(&self, e: &mut Vec<ParamError>) {
        if self.nodes < 3 || self.nodes > 50_000_000 {
            e.push(ParamError::new("nodes", format!("must be between 3 and 5e7, got {}", self.nodes)));
        }
        positive(e, "length", self.length, "m");
    }

    /// The bed elevations (m), the melt input and head discharge, the forcing in time, the
    /// profile file and the sediment flux fed at the head (m³/s).
    fn check_bed_and_forcing(&self, e: &mut Vec<ParamError>) {
        finite(e, "bed.head_elevation", self.bed.head_elevation);
        finite(e, "bed.terminus_elevation", self.bed.terminus_elevation);
        finite(e, "melt.head", self.melt.head);
        finite(e, "melt.terminus", self.melt.terminus);
        finite(e, "head_discharge", self.head_discharge);
        for (field, message) in self.forcing.check() {
            e.push(ParamError::new(&field, message));
        }
        if let Some(f) = &self.profile {
            if f.is_empty() {
                e.push(ParamError::new("profile", "must name a CSV file".to_string()));
            }
        }
        non_negative(e, "head_sediment_flux", self.head_sediment_flux, "m³/s");
    }

    /// The channel's cross-sectional areas S (initial and least, m²) and its closure law.
    fn check_channel(&self, e: &mut Vec<ParamError>) {
        positive(e, "initial_area", self.initial_area, "m²");
        positive(e, "min_area", self.min_area, "m²");
        self.closure.check(self.min_area, e);
    }

    /// The constants of the sediment, flow and transport laws (angle of repose, friction,
    /// Shields, grain size, porosity, densities, gravity) and the channel's existence factor.
    fn check_laws(&self, e: &mut Vec<ParamError>) {
        if !(self.repose_angle.is_finite() && self.repose_angle > 0.0 && self.repose_angle < 90.0) {
            e.push(ParamError::new("repose_angle", format!("must be in (0, 90) degrees, got {}", self.repose_angle)));
        }
        positive(e, "manning", self.manning, "s m^-1/3");
        positive(e, "darcy_weisbach", self.darcy_weisbach, "");
        non_negative(e, "critical_shields", self.critical_shields, "");
        positive(e, "grain_diameter", self.grain_diameter, "m");
        if !(self.porosity.is_finite() && self.porosity >= 0.0 && self.porosity < 1.0) {
            e.push(ParamError::new("porosity", format!("must be in [0, 1), got {}", self.porosity)));
        }
        positive(e, "ice_density", self.ice_density, "kg/m³");
        positive(e, "water_density", self.water_density, "kg/m³");
        positive(e, "sediment_density", self.sediment_density, "kg/m³");
        if self.sediment_density.is_finite() && self.water_density.is_finite() && self.sediment_density <= self.water_density
        {
            e.push(ParamError::new(
                "sediment_density",
                format!("must exceed water_density = {} kg/m³ (grains would float), got {}", self.water_density, self.sediment_density),
            ));
        }
        positive(e, "gravity", self.gravity, "m/s²");
        if !(self.existence_factor.is_finite() && self.existence_factor > 1.0) {
            e.push(ParamError::new("existence_factor", format!("must be > 1, got {}", self.existence_factor)));
        }
    }

    /// The ice thickness H (m) at every node must be finite and ≥ 0; the first node where
    /// it is not is named.
    fn check_ice_thickness(&self, e: &mut Vec<ParamError>) {
        let ds = self.length / (self.nodes - 1) as f64;
        for i in 0..self.nodes {
            let (h, _) = self.ice.thickness_and_slope(i as f64 * ds, self.length);
            if !(h.is_finite() && h >= 0.0) {
                e.push(ParamError::new("ice", format!("gives ice thickness {h} m at s = {} m", i as f64 * ds)));
                break;
            }
        }
    }
}

impl IceGeometry {
    /// The profile's constants: each thickness (m) and the square root's scale (m^1/2)
    /// and offset (m) ≥ 0.
    fn check(&self, e: &mut Vec<ParamError>) {
        match self {
            IceGeometry::SquareRoot { scale, offset, terminus_thickness } => {
                non_negative(e, "ice.scale", *scale, "m^1/2");
                non_negative(e, "ice.offset", *offset, "m");
                non_negative(e, "ice.terminus_thickness", *terminus_thickness, "m");
            }
            IceGeometry::Linear { head_thickness, terminus_thickness } => {
                non_negative(e, "ice.head_thickness", *head_thickness, "m");
                non_negative(e, "ice.terminus_thickness", *terminus_thickness, "m");
            }
        }
    }
}

impl Closure {
    /// The closure law's constants: a plastic fit W(S) that makes sense, or a viscous law's
    /// viscosity (Pa s), exponent in [1, 10], reference stress (Pa) and largest area S
    /// above `min_area` (m²).
    fn check(&self, min_area: f64, e: &mut Vec<ParamError>) {
        match self {
            Closure::Plastic { a, b, .. } => {
                let fit = WidthFit { a: *a, b: *b, a_std: None, b_std: None, partial: None };
                if let Some(m) = fit.problem() {
                    e.push(ParamError::new("closure.a", m));
                }
            }
            Closure::Viscous { viscosity, exponent, reference_stress, max_area } => {
                positive(e, "closure.viscosity", *viscosity, "Pa s");
                if !(exponent.is_finite() && *exponent >= 1.0 && *exponent <= 10.0) {
                    e.push(ParamError::new("closure.exponent", format!("must be in [1, 10], got {exponent}")));
                }
                positive(e, "closure.reference_stress", *reference_stress, "Pa");
                if !(max_area.is_finite() && *max_area > min_area) {
                    e.push(ParamError::new(
                        "closure.max_area",
                        format!("must be finite and > min_area = {min_area} m², got {max_area}"),
                    ));
                }
            }
        }
    }
}

impl Numerics {
    /// The time stepping (Δt's first, largest and least, s, with least ≤ largest; the
    /// largest relative change of S in (0, 10]) and the solver tolerances and iterations.
    fn check(&self, e: &mut Vec<ParamError>) {
        let n = self;
        if !(n.max_relative_change.is_finite() && n.max_relative_change > 0.0 && n.max_relative_change <= 10.0) {
            e.push(ParamError::new("numerics.max_relative_change", format!("must be in (0, 10], got {}", n.max_relative_change)));
        }
        positive(e, "numerics.initial_time_step", n.initial_time_step, "s");
        positive(e, "numerics.max_time_step", n.max_time_step, "s");
        positive(e, "numerics.min_time_step", n.min_time_step, "s");
        if n.min_time_step > n.max_time_step {
            e.push(ParamError::new(
                "numerics.min_time_step",
                format!("must not exceed max_time_step = {} s, got {}", n.max_time_step, n.min_time_step),
            ));
        }
        positive(e, "numerics.picard_tolerance", n.picard_tolerance, "");
        positive(e, "numerics.newton_tolerance", n.newton_tolerance, "");
        if n.max_picard_iterations == 0 || n.max_picard_iterations > 1000 {
            e.push(ParamError::new(
                "numerics.max_picard_iterations",
                format!("must be in 1..=1000, got {}", n.max_picard_iterations),
            ));
        }
    }
}

impl Figure {
    /// The figure's size (200 to 8000 px a side) and its files' names (plain names, the
    /// space-time figure's other than the profiles').
    fn check(&self, e: &mut Vec<ParamError>) {
        if self.width < 200 || self.height < 200 || self.width > 8000 || self.height > 8000 {
            e.push(ParamError::new("figure.width", "figure size must be between 200 and 8000 px".to_string()));
        }
        let f = Path::new(&self.file);
        if self.file.is_empty() || f.components().count() != 1 {
            e.push(ParamError::new("figure.file", format!("must be a plain file name, got `{}`", self.file)));
        }
        if let Some(st) = &self.space_time {
            if st.is_empty() || Path::new(st).components().count() != 1 || *st == self.file {
                e.push(ParamError::new("figure.space_time", format!("must be a plain file name other than figure.file, got `{st}`")));
            }
        }
    }
}
