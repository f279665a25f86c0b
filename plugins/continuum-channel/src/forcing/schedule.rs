//! The time dependence of the melt input: [`MeltForcing`], the scenario's `forcing`
//! section as written (cycles, and the CSV files by name), with its parameter checks; and
//! [`MeltSchedule`], the same with the files read, which evaluates f(t) and Q(0, t).

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{CsvError, Diurnal, Hydrograph, MeltField, Seasonal};

/// Time dependence of the melt input (scenario `forcing`). All parts are optional; with
/// none the forcing is constant, as before issue 17.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct MeltForcing {
    /// Seasonal cycle.
    pub seasonal: Option<Seasonal>,
    /// Diurnal cycle.
    pub diurnal: Option<Diurnal>,
    /// CSV hydrograph, relative to the scenario folder.
    pub hydrograph: Option<String>,
    /// CSV melt field ṁ(s, t) ([`MeltField`]), relative to the scenario folder; replaces
    /// the `melt` parameter's ṁ(s) (the cycles and the hydrograph still scale it).
    pub field: Option<String>,
}

impl MeltForcing {
    /// Whether anything varies in time.
    pub fn is_constant(&self) -> bool {
        self.seasonal.is_none() && self.diurnal.is_none() && self.hydrograph.is_none() && self.field.is_none()
    }

    /// Checks the cycle parameters; (field, message) for each problem.
    pub fn check(&self) -> Vec<(String, String)> {
        let mut e = Vec::new();
        if let Some(s) = &self.seasonal {
            if !s.start_day.is_finite() {
                e.push(("forcing.seasonal.start_day".into(), format!("must be finite, got {}", s.start_day)));
            }
            if !(s.length_days.is_finite() && s.length_days > 0.0) {
                e.push(("forcing.seasonal.length_days".into(), format!("must be > 0 days, got {}", s.length_days)));
            }
            if !(s.base.is_finite() && (0.0..=1.0).contains(&s.base)) {
                e.push(("forcing.seasonal.base".into(), format!("must be in [0, 1], got {}", s.base)));
            }
        }
        if let Some(d) = &self.diurnal {
            if !(d.amplitude.is_finite() && (0.0..=1.0).contains(&d.amplitude)) {
                e.push(("forcing.diurnal.amplitude".into(), format!("must be in [0, 1], got {}", d.amplitude)));
            }
            if !(d.peak_hour.is_finite() && (0.0..=24.0).contains(&d.peak_hour)) {
                e.push(("forcing.diurnal.peak_hour".into(), format!("must be in [0, 24] h, got {}", d.peak_hour)));
            }
        }
        e
    }
}

/// The melt forcing ready to evaluate (hydrograph read).
#[derive(Debug, Clone, PartialEq)]
pub struct MeltSchedule {
    /// Seasonal cycle.
    pub seasonal: Option<Seasonal>,
    /// Diurnal cycle.
    pub diurnal: Option<Diurnal>,
    /// Hydrograph.
    pub hydrograph: Option<Hydrograph>,
    /// Melt field.
    pub field: Option<MeltField>,
}

impl MeltSchedule {
    /// Reads the hydrograph and the melt field of `forcing` against `dir`, for a channel of
    /// length `length` (m).
    pub fn new(forcing: &MeltForcing, dir: &Path, length: f64) -> Result<MeltSchedule, CsvError> {
        let hydrograph = match &forcing.hydrograph {
            Some(f) => Some(Hydrograph::load(&dir.join(f))?),
            None => None,
        };
        let field = match &forcing.field {
            Some(f) => Some(MeltField::load(&dir.join(f), length)?),
            None => None,
        };
        Ok(MeltSchedule { seasonal: forcing.seasonal.clone(), diurnal: forcing.diurnal.clone(), hydrograph, field })
    }

    /// f(t) = seasonal × diurnal × melt_factor, dimensionless.
    pub fn factor(&self, t: f64) -> f64 {
        let mut f = 1.0;
        if let Some(s) = &self.seasonal {
            f *= s.factor(t);
        }
        if let Some(d) = &self.diurnal {
            f *= d.factor(t);
        }
        if let Some(h) = &self.hydrograph {
            f *= h.factor(t);
        }
        f
    }

    /// Q(0, t) for the parameter `head_discharge` q_h (m³/s): the hydrograph's column if it
    /// has one, else q_h f(t).
    pub fn head_discharge(&self, q_h: f64, t: f64) -> f64 {
        match self.hydrograph.as_ref().and_then(|h| h.head_discharge(t)) {
            Some(q) => q,
            None => q_h * self.factor(t),
        }
    }
}
