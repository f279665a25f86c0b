//! The bed and ice [`Profile`] along the channel from CSV: b(s) and H(s) (or the surface
//! b + H), checked to cover [0, L] with s increasing and H ≥ 0, and interpolated linearly
//! onto the grid.

use std::path::Path;

use super::interpolate_table;
use super::table::{CsvError, Table, LENGTH_UNITS};

/// Bed and ice along the channel from CSV: `s [m]` (or `[km]`), `bed [m]`, and either
/// `thickness [m]` (H) or `surface [m]` (b + H). s must increase and cover [0, L].
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    /// Positions along the channel, m.
    pub s: Vec<f64>,
    /// Bed elevation b, m.
    pub bed: Vec<f64>,
    /// Ice thickness H, m.
    pub thickness: Vec<f64>,
}

impl Profile {
    /// Reads and checks a profile for a channel of length `length` (m).
    pub fn load(path: &Path, length: f64) -> Result<Profile, CsvError> {
        Profile::from_table(&Table::read(path)?, length)
    }

    /// Checks a parsed table.
    pub fn from_table(t: &Table, length: f64) -> Result<Profile, CsvError> {
        let sc = t.column("s").ok_or_else(|| t.header_error(0, "a profile needs an `s [m]` column (distance from the head)".into()))?;
        let bc = t.column("bed").ok_or_else(|| t.header_error(0, "a profile needs a `bed [m]` column".into()))?;
        let (hc, surface) = match (t.column("thickness"), t.column("surface")) {
            (Some(j), None) => (j, false),
            (None, Some(j)) => (j, true),
            (Some(j), Some(_)) => return Err(t.header_error(j, "give `thickness [m]` or `surface [m]`, not both".into())),
            (None, None) => return Err(t.header_error(0, "a profile needs a `thickness [m]` or a `surface [m]` column".into())),
        };
        for (j, name) in t.names.iter().enumerate() {
            if ![sc, bc, hc].contains(&j) {
                return Err(t.header_error(j, format!("unknown column `{name}`; a profile has s, bed, thickness or surface")));
            }
        }
        let s = t.si_column(sc, LENGTH_UNITS)?;
        t.strictly_increasing(sc, &s)?;
        let last = t.rows.len() - 1;
        if s[0] > 0.0 {
            return Err(t.error(0, sc, format!("the profile must start at the head, s ≤ 0 m; it starts at {} m", s[0])));
        }
        if s[last] < length * (1.0 - 1e-12) {
            return Err(t.error(last, sc, format!("the profile must reach the terminus, s ≥ length = {length} m; it ends at {} m", s[last])));
        }
        let bed = t.si_column(bc, LENGTH_UNITS)?;
        let h = t.si_column(hc, LENGTH_UNITS)?;
        let thickness: Vec<f64> = if surface { h.iter().zip(&bed).map(|(z, b)| z - b).collect() } else { h };
        if let Some(r) = thickness.iter().position(|&x| x < 0.0) {
            let what = if surface { "the surface is below the bed" } else { "the thickness is negative" };
            return Err(t.error(r, hc, format!("{what} (H = {} m)", thickness[r])));
        }
        Ok(Profile { s, bed, thickness })
    }

    /// (b, H) at s (m).
    pub fn at(&self, s: f64) -> (f64, f64) {
        (interpolate_table(&self.s, &self.bed, s), interpolate_table(&self.s, &self.thickness, s))
    }
}
