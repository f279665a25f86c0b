//! A melt [`Hydrograph`] from CSV: the melt factor, Q(0) or both against time, checked
//! (known columns and units, time increasing, factor ≥ 0) and interpolated linearly in
//! time, constant beyond the first and last rows.

use std::path::Path;

use super::interpolate_table;
use super::table::{CsvError, Table, TIME_UNITS};

/// A melt hydrograph read from CSV: a time column (`time [s]`, `[h]` or `[d]`) and one or
/// both of `melt_factor [1]` (multiplies ṁ(s) and the parameter `head_discharge`) and
/// `head_discharge [m3/s]` (Q(0, t), used as given). Linear in time between rows, constant
/// before the first and after the last.
#[derive(Debug, Clone, PartialEq)]
pub struct Hydrograph {
    /// Times, s.
    pub time: Vec<f64>,
    /// Melt factor at those times (1 where the file has no such column), dimensionless.
    pub melt_factor: Vec<f64>,
    /// Q(0) at those times, m³/s, if the file gives it.
    pub head_discharge: Option<Vec<f64>>,
}

impl Hydrograph {
    /// Reads and checks a hydrograph file.
    pub fn load(path: &Path) -> Result<Hydrograph, CsvError> {
        Hydrograph::from_table(&Table::read(path)?)
    }

    /// Checks a parsed table.
    pub fn from_table(t: &Table) -> Result<Hydrograph, CsvError> {
        let tc = t.column("time").ok_or_else(|| t.header_error(0, "a hydrograph needs a `time [d]` (or [h], [s]) column".into()))?;
        let time = t.si_column(tc, TIME_UNITS)?;
        t.strictly_increasing(tc, &time)?;
        let fc = t.column("melt_factor");
        let qc = t.column("head_discharge");
        for (j, name) in t.names.iter().enumerate() {
            if ![Some(tc), fc, qc].contains(&Some(j)) {
                return Err(t.header_error(j, format!("unknown column `{name}`; a hydrograph has time, melt_factor, head_discharge")));
            }
        }
        if fc.is_none() && qc.is_none() {
            return Err(t.header_error(0, "a hydrograph needs a `melt_factor [1]` or a `head_discharge [m3/s]` column".into()));
        }
        let melt_factor = match fc {
            Some(j) => {
                let v = t.si_column(j, &[("1", 1.0), ("-", 1.0)])?;
                if let Some(r) = v.iter().position(|&x| x < 0.0) {
                    return Err(t.error(r, j, format!("must be ≥ 0, got {}", v[r])));
                }
                v
            }
            None => vec![1.0; time.len()],
        };
        let head_discharge = match qc {
            Some(j) => Some(t.si_column(j, &[("m3/s", 1.0), ("m^3/s", 1.0), ("l/s", 1e-3)])?),
            None => None,
        };
        Ok(Hydrograph { time, melt_factor, head_discharge })
    }

    /// Melt factor at t (s).
    pub fn factor(&self, t: f64) -> f64 {
        interpolate_table(&self.time, &self.melt_factor, t)
    }

    /// Q(0) at t (s), m³/s, if the file gives it.
    pub fn head_discharge(&self, t: f64) -> Option<f64> {
        self.head_discharge.as_ref().map(|q| interpolate_table(&self.time, q, t))
    }
}
