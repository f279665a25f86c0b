//! Sediment closure laws: what the till around the channel does when the water erodes
//! or fills it.
//!
//! Two closures implement [`SedimentClosure`]:
//!
//! - [`PlasticLimit`], the paper's: till is a rate-independent Mohr–Coulomb material, so
//!   the flanks do not creep at all; they fail when the channel is wider than the plastic
//!   limit W_max = aN + b (Eq 15, N in kPa), which bounds the area at
//!   S_max = W_max² tanθ / 4 (Eq 16). Below the limit the channel is shaped by fluvial
//!   erosion and deposition alone.
//! - [`ViscousCreep`], the kind of closure the paper argues against (Walder & Fowler 1994,
//!   Ng 2000): till is a viscous fluid that creeps into the channel at a rate that grows
//!   with the effective pressure and the channel size, like Nye's closure of ice,
//!   dS/dt = −S (N/η) (|N|/N₀)^(n−1), and has no yield strength. Its only size bound is a
//!   geometric guard (`max_area`).
//!
//! Both work on whole profiles (one call per sweep, not per node).

use serde::{Deserialize, Serialize};

/// A closure law for the till around the channel.
///
/// N is the effective pressure on the channel flanks, taken equal to the channel's
/// effective pressure P_c as in the paper (§3, Fig 12); Pa, negative when the water is
/// overpressured.
pub trait SedimentClosure: Send + Sync + std::fmt::Debug {
    /// Short name (`plastic` or `viscous`).
    fn name(&self) -> &'static str;
    /// Upper bound on the cross-section (m²) at effective pressure N (Pa). Must be finite,
    /// ≥ 0 and non-increasing in N (a harder squeeze never allows a larger channel); the
    /// solver's limiter relies on this.
    fn max_area_at(&self, effective_pressure: f64) -> f64;
    /// Creep closure rate c (1/s) at effective pressure N (Pa): dS/dt|creep = −c (S − S_min)
    /// (the solver lets creep act on the channel above the S_min floor only).
    /// Positive closes the channel, negative (overpressure) opens it. Zero for a
    /// rate-independent (plastic) bed.
    fn creep_rate_at(&self, effective_pressure: f64) -> f64 {
        let _ = effective_pressure;
        0.0
    }
    /// Whether [`SedimentClosure::creep_rate_at`] can be non-zero (lets the solver skip it).
    fn creeps(&self) -> bool {
        false
    }
    /// [`SedimentClosure::max_area_at`] over a whole profile (one call per sweep).
    fn max_area(&self, effective_pressure: &[f64], out: &mut [f64]) {
        for (o, &n) in out.iter_mut().zip(effective_pressure) {
            *o = self.max_area_at(n);
        }
    }
    /// [`SedimentClosure::creep_rate_at`] over a whole profile.
    fn creep_rate(&self, effective_pressure: &[f64], out: &mut [f64]) {
        for (o, &n) in out.iter_mut().zip(effective_pressure) {
            *o = self.creep_rate_at(n);
        }
    }
}

/// What the plastic limit does for N ≤ 0 (overpressured water), where the paper gives no
/// law: it only says that the fit is not meaningful below the tested N = 2.5–40 kPa and
/// that flanks below the angle of repose stand without ice load, "allowing for the
/// existence of larger subglacial cavities".
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Overpressure {
    /// Use S_max(N = 0) = b² tanθ / 4 for all N ≤ 0 (bounded; the default).
    #[default]
    Clamp,
    /// Extrapolate Eq 15 to N < 0 (W_max = aN + b grows with the overpressure).
    Extrapolate,
}

/// The paper's plastic size limit, Eqs 15–16.
#[derive(Debug, Clone, PartialEq)]
pub struct PlasticLimit {
    /// a in W_max = aN + b, m/kPa (≤ 0). Paper: −0.118 m/kPa.
    pub a: f64,
    /// b in W_max = aN + b, m (> 0). Paper: 4.60 m.
    pub b: f64,
    /// tan θ of the sediment angle of repose θ.
    pub tan_repose: f64,
    /// Behaviour for N ≤ 0.
    pub overpressure: Overpressure,
}

impl PlasticLimit {
    /// W_max (m) at effective pressure N (Pa), Eq 15, never negative.
    #[inline]
    pub fn max_width(&self, effective_pressure: f64) -> f64 {
        let n_kpa = match self.overpressure {
            Overpressure::Clamp => effective_pressure.max(0.0),
            Overpressure::Extrapolate => effective_pressure,
        } * 1e-3;
        (self.a * n_kpa + self.b).max(0.0)
    }

    /// S_max (m²) at effective pressure N (Pa), Eq 16.
    #[inline]
    pub fn max_area_of(&self, effective_pressure: f64) -> f64 {
        let w = self.max_width(effective_pressure);
        0.25 * w * w * self.tan_repose
    }

    /// Effective pressure (Pa) above which W_max = 0 (−b/a, in Pa); infinite if a = 0.
    pub fn closing_pressure(&self) -> f64 {
        if self.a < 0.0 {
            -self.b / self.a * 1e3
        } else {
            f64::INFINITY
        }
    }
}

impl SedimentClosure for PlasticLimit {
    fn name(&self) -> &'static str {
        "plastic"
    }
    fn max_area_at(&self, effective_pressure: f64) -> f64 {
        self.max_area_of(effective_pressure)
    }
}

/// Viscous till creep closure in the style of Walder & Fowler (1994) and Ng (2000):
/// dS/dt|creep = −S (N/η) (|N|/N₀)^(n−1).
#[derive(Debug, Clone, PartialEq)]
pub struct ViscousCreep {
    /// Effective till viscosity η, Pa s.
    pub viscosity: f64,
    /// Stress exponent n (1 = linear viscous).
    pub exponent: f64,
    /// Reference stress N₀ of the power law, Pa (irrelevant for n = 1).
    pub reference_stress: f64,
    /// Geometric guard on the area, m² (the viscous bed itself has no size limit).
    pub max_area: f64,
}

impl ViscousCreep {
    /// Creep rate c (1/s) at effective pressure N (Pa): dS/dt = −c S.
    #[inline]
    pub fn rate_at(&self, effective_pressure: f64) -> f64 {
        let n = effective_pressure;
        let base = n / self.viscosity;
        if self.exponent == 1.0 {
            base
        } else {
            base * (n.abs() / self.reference_stress).powf(self.exponent - 1.0)
        }
    }
}

impl SedimentClosure for ViscousCreep {
    fn name(&self) -> &'static str {
        "viscous"
    }
    fn max_area_at(&self, effective_pressure: f64) -> f64 {
        let _ = effective_pressure;
        self.max_area
    }
    fn creep_rate_at(&self, effective_pressure: f64) -> f64 {
        self.rate_at(effective_pressure)
    }
    fn creeps(&self) -> bool {
        true
    }
}

/// The `fit.json` a dry DEM sweep writes: W_max = aN + b fitted to the steady channel
/// widths, with standard deviations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WidthFit {
    /// a, m/kPa.
    pub a: f64,
    /// b, m.
    pub b: f64,
    /// Standard deviation of a, m/kPa.
    #[serde(default)]
    pub a_std: Option<f64>,
    /// Standard deviation of b, m.
    #[serde(default)]
    pub b_std: Option<f64>,
    /// Present when the fit was taken from a sweep that had not finished
    /// (`esker sweep --merge --partial`): its a and b may move once the rest is in.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub partial: Option<PartialFit>,
}

/// What a partial `fit.json` says of the runs it was fitted to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PartialFit {
    /// Sweep values whose runs the fit took.
    pub values_taken: usize,
    /// Sweep values in all.
    pub values_in_sweep: usize,
    /// The runs left out, and why.
    #[serde(default)]
    pub left_out: Vec<String>,
}

/// Why a `fit.json` could not be used.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not a fit of the expected form.
    #[error("{path}: not a width fit {{\"a\": m/kPa, \"b\": m, ...}}: {message}")]
    Parse {
        /// The file.
        path: std::path::PathBuf,
        /// What the JSON parser said.
        message: String,
    },
    /// The fitted values are unusable.
    #[error("{path}: {message}")]
    Invalid {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong.
        message: String,
    },
}

impl WidthFit {
    /// Reads and checks a `fit.json`.
    pub fn load(path: &std::path::Path) -> Result<Self, FitError> {
        let text = std::fs::read_to_string(path).map_err(|source| FitError::Io { path: path.to_path_buf(), source })?;
        let fit: WidthFit =
            serde_json::from_str(&text).map_err(|e| FitError::Parse { path: path.to_path_buf(), message: e.to_string() })?;
        if let Some(m) = fit.problem() {
            return Err(FitError::Invalid { path: path.to_path_buf(), message: m });
        }
        Ok(fit)
    }

    /// A warning to print when the fit came from an unfinished sweep (None for a full one).
    pub fn partial_warning(&self, path: &std::path::Path) -> Option<String> {
        self.partial.as_ref().map(|p| {
            format!(
                "warning: {} is a partial fit ({} of {} sweep values; {} left out): a = {:.4} m/kPa and b = {:.4} m may change once the sweep completes",
                path.display(),
                p.values_taken,
                p.values_in_sweep,
                p.left_out.len(),
                self.a,
                self.b
            )
        })
    }

    /// A reason the fit cannot be a plastic limit, if any.
    pub fn problem(&self) -> Option<String> {
        if !self.a.is_finite() || !self.b.is_finite() {
            return Some(format!("a = {} m/kPa and b = {} m must be finite", self.a, self.b));
        }
        if self.a > 0.0 {
            return Some(format!(
                "a = {} m/kPa > 0 would let channels widen under a heavier load; the plastic limit needs a ≤ 0",
                self.a
            ));
        }
        if self.b <= 0.0 {
            return Some(format!("b = {} m must be > 0 (the width at N = 0)", self.b));
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> PlasticLimit {
        PlasticLimit { a: -0.118, b: 4.60, tan_repose: 30f64.to_radians().tan(), overpressure: Overpressure::Clamp }
    }

    #[test]
    fn plastic_limit_is_eq_15_16() {
        let p = paper();
        // N = 10 kPa: W = 3.42 m, S = W² tan30 / 4.
        let w = -0.118 * 10.0 + 4.60;
        assert!((p.max_width(10e3) - w).abs() < 1e-12);
        assert!((p.max_area_of(10e3) - 0.25 * w * w * 30f64.to_radians().tan()).abs() < 1e-12);
        // Closes at N = b/|a| = 38.98 kPa and stays closed.
        assert!((p.closing_pressure() - 4.60 / 0.118 * 1e3).abs() < 1e-6);
        assert_eq!(p.max_area_of(39.0e3), 0.0);
        assert_eq!(p.max_area_of(1e9), 0.0);
    }

    #[test]
    fn overpressure_rules() {
        let mut p = paper();
        assert_eq!(p.max_area_of(-50e3), p.max_area_of(0.0));
        p.overpressure = Overpressure::Extrapolate;
        assert!(p.max_area_of(-50e3) > p.max_area_of(0.0));
        // Non-increasing in N over a wide range, both rules.
        for rule in [Overpressure::Clamp, Overpressure::Extrapolate] {
            p.overpressure = rule;
            let mut last = f64::INFINITY;
            for k in -100..100 {
                let s = p.max_area_of(k as f64 * 1e3);
                assert!(s <= last && s.is_finite() && s >= 0.0);
                last = s;
            }
        }
    }

    #[test]
    fn viscous_creep_closes_under_load_and_opens_under_overpressure() {
        let v = ViscousCreep { viscosity: 1e10, exponent: 1.0, reference_stress: 1e4, max_area: 10.0 };
        assert!((v.rate_at(2e4) - 2e-6).abs() < 1e-18);
        assert!(v.rate_at(-2e4) < 0.0);
        let v3 = ViscousCreep { exponent: 3.0, ..v };
        assert!((v3.rate_at(2e4) - 2e-6 * 4.0).abs() < 1e-15);
        assert!((v3.rate_at(-2e4) + 2e-6 * 4.0).abs() < 1e-15);
    }

    #[test]
    fn fit_file_round_trip_and_refusals() {
        let dir = std::env::temp_dir().join(format!("esker-cc-fit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let good = dir.join("fit.json");
        std::fs::write(&good, r#"{"a": -0.1, "b": 4.2, "a_std": 0.01, "b_std": 0.2}"#).unwrap();
        let f = WidthFit::load(&good).unwrap();
        assert_eq!((f.a, f.b, f.a_std, f.b_std), (-0.1, 4.2, Some(0.01), Some(0.2)));
        let bad = dir.join("bad.json");
        std::fs::write(&bad, r#"{"a": 0.1, "b": 4.2}"#).unwrap();
        assert!(matches!(WidthFit::load(&bad), Err(FitError::Invalid { .. })));
        std::fs::write(&bad, r#"{"b": 4.2}"#).unwrap();
        assert!(matches!(WidthFit::load(&bad), Err(FitError::Parse { .. })));
        assert!(matches!(WidthFit::load(&dir.join("missing.json")), Err(FitError::Io { .. })));
        // A full fit has nothing to warn of; a partial one (esker sweep --merge --partial)
        // says how much of the sweep it took.
        assert_eq!(f.partial_warning(&good), None);
        let partial = dir.join("partial.json");
        std::fs::write(
            &partial,
            r#"{"a": -0.15, "b": 4.9, "points": 4, "partial": {"values_taken": 4, "values_in_sweep": 8, "left_out": ["a", "b", "c", "d"]}}"#,
        )
        .unwrap();
        let p = WidthFit::load(&partial).unwrap();
        assert_eq!(p.partial, Some(PartialFit { values_taken: 4, values_in_sweep: 8, left_out: vec!["a".into(), "b".into(), "c".into(), "d".into()] }));
        let w = p.partial_warning(&partial).unwrap();
        assert!(w.contains("partial.json is a partial fit (4 of 8 sweep values; 4 left out)") && w.contains("a = -0.1500 m/kPa"), "{w}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
