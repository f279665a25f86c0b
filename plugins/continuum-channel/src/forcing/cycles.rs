//! The built-in cycles of the melt input: a [`Seasonal`] melt season (a sin² bump between
//! a start day and its length, a base fraction outside it) and a [`Diurnal`] daily cycle
//! (a cosine about 1 peaking at a given hour). Each gives a dimensionless factor of time
//! (s) that multiplies ṁ(s) and the head discharge.

use serde::{Deserialize, Serialize};

/// A built-in seasonal cycle of the melt: f_s = base + (1 − base) sin²(π (t − start)/length)
/// during the season [start, start + length] and `base` outside it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Seasonal {
    /// Start of the melt season, days after t = 0.
    pub start_day: f64,
    /// Length of the melt season, days (the peak is half way).
    pub length_days: f64,
    /// Melt outside the season as a fraction of the peak, dimensionless (0 … 1).
    pub base: f64,
}

impl Default for Seasonal {
    fn default() -> Self {
        Seasonal { start_day: 0.0, length_days: 120.0, base: 0.05 }
    }
}

impl Seasonal {
    /// f_s(t), t in s.
    pub fn factor(&self, t: f64) -> f64 {
        let x = (t / 86400.0 - self.start_day) / self.length_days;
        if (0.0..=1.0).contains(&x) {
            let s = (std::f64::consts::PI * x).sin();
            self.base + (1.0 - self.base) * s * s
        } else {
            self.base
        }
    }
}

/// A built-in diurnal cycle: f_d = 1 + amplitude cos(2π (t/1 d − peak_hour/24)), never
/// below 0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Diurnal {
    /// Relative amplitude of the daily melt cycle, dimensionless (0 … 1).
    pub amplitude: f64,
    /// Hour of the day (0 … 24) of the daily peak, h (t = 0 is midnight).
    pub peak_hour: f64,
}

impl Default for Diurnal {
    fn default() -> Self {
        Diurnal { amplitude: 0.5, peak_hour: 15.0 }
    }
}

impl Diurnal {
    /// f_d(t), t in s.
    pub fn factor(&self, t: f64) -> f64 {
        let phase = t / 86400.0 - self.peak_hour / 24.0;
        (1.0 + self.amplitude * (2.0 * std::f64::consts::PI * phase).cos()).max(0.0)
    }
}
