//! A [`MeltField`]: ṁ(s, t) given per position and time from CSV, checked (rows grouped
//! by non-decreasing time, each time's profile covering the channel from the head to the
//! terminus with s increasing) and interpolated linearly in s and in time.

use std::path::Path;

use super::interpolate_table;
use super::table::{CsvError, Table, LENGTH_UNITS, TIME_UNITS};

/// Melt given per position and time from CSV: columns `time [s|h|d]`, `s [m|km]` and
/// `melt [m2/s]`, rows grouped by time (time non-decreasing down the file; within one time
/// s strictly increasing from ≤ 0 to ≥ L). Linear in s within a time and linear in time
/// between times (constant before the first and after the last).
#[derive(Debug, Clone, PartialEq)]
pub struct MeltField {
    /// The times, s, strictly increasing.
    pub times: Vec<f64>,
    /// For each time: positions (m) and ṁ there (m²/s).
    pub profiles: Vec<(Vec<f64>, Vec<f64>)>,
}

impl MeltField {
    /// Reads and checks a melt field for a channel of length `length` (m).
    pub fn load(path: &Path, length: f64) -> Result<MeltField, CsvError> {
        MeltField::from_table(&Table::read(path)?, length)
    }

    /// Checks a parsed table.
    pub fn from_table(t: &Table, length: f64) -> Result<MeltField, CsvError> {
        let tc = t.column("time").ok_or_else(|| t.header_error(0, "a melt field needs a `time [d]` (or [h], [s]) column".into()))?;
        let sc = t.column("s").ok_or_else(|| t.header_error(0, "a melt field needs an `s [m]` column".into()))?;
        let mc = t.column("melt").ok_or_else(|| t.header_error(0, "a melt field needs a `melt [m2/s]` column".into()))?;
        for (j, name) in t.names.iter().enumerate() {
            if ![tc, sc, mc].contains(&j) {
                return Err(t.header_error(j, format!("unknown column `{name}`; a melt field has time, s, melt")));
            }
        }
        let time = t.si_column(tc, TIME_UNITS)?;
        let s = t.si_column(sc, LENGTH_UNITS)?;
        let melt = t.si_column(mc, &[("m2/s", 1.0), ("m^2/s", 1.0)])?;
        let mut times = Vec::new();
        let mut profiles: Vec<(Vec<f64>, Vec<f64>)> = Vec::new();
        let mut first_row = 0;
        let close = |first: usize, last: usize, p: &(Vec<f64>, Vec<f64>)| -> Result<(), CsvError> {
            if p.0[0] > 0.0 {
                return Err(t.error(first, sc, format!("the melt at t = {} must start at the head, s ≤ 0 m; it starts at {} m", t.rows[first][tc], p.0[0])));
            }
            if *p.0.last().unwrap() < length * (1.0 - 1e-12) {
                return Err(t.error(last, sc, format!("the melt at t = {} must reach the terminus, s ≥ length = {length} m", t.rows[first][tc])));
            }
            Ok(())
        };
        for r in 0..t.rows.len() {
            let new_time = times.last() != Some(&time[r]);
            if new_time {
                if let Some(&last) = times.last() {
                    if time[r] < last {
                        return Err(t.error(r, tc, format!("must not decrease down the file ({} after {})", t.rows[r][tc], t.rows[r - 1][tc])));
                    }
                    close(first_row, r - 1, profiles.last().unwrap())?;
                }
                times.push(time[r]);
                profiles.push((Vec::new(), Vec::new()));
                first_row = r;
            }
            let p = profiles.last_mut().unwrap();
            if let Some(&prev) = p.0.last() {
                if s[r] <= prev {
                    return Err(t.error(r, sc, format!("must increase within one time ({} after {})", t.rows[r][sc], t.rows[r - 1][sc])));
                }
            }
            p.0.push(s[r]);
            p.1.push(melt[r]);
        }
        close(first_row, t.rows.len() - 1, profiles.last().unwrap())?;
        Ok(MeltField { times, profiles })
    }

    /// ṁ (m²/s) at positions `at` (m) and time t (s) into `out`.
    pub fn sample(&self, at: &[f64], t: f64, out: &mut [f64]) {
        let k = self.times.partition_point(|&x| x <= t);
        let one = |j: usize, x: f64| interpolate_table(&self.profiles[j].0, &self.profiles[j].1, x);
        if k == 0 || k == self.times.len() {
            let j = if k == 0 { 0 } else { k - 1 };
            for (o, &x) in out.iter_mut().zip(at) {
                *o = one(j, x);
            }
        } else {
            let w = (t - self.times[k - 1]) / (self.times[k] - self.times[k - 1]);
            for (o, &x) in out.iter_mut().zip(at) {
                *o = (1.0 - w) * one(k - 1, x) + w * one(k, x);
            }
        }
    }
}
