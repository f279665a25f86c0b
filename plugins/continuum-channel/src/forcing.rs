//! Forcing from data and built-in cycles (issue 17): the melt input of Eq 6 in time, and
//! bed and ice profiles along a flowline.
//!
//! - [`MeltForcing`]: ṁ(s, t) = ṁ(s) f(t) and Q(0, t) = Q_h f(t), with
//!   f(t) = seasonal(t) × diurnal(t) × melt_factor(t) from built-in cycles
//!   ([`Seasonal`], [`Diurnal`]) and a CSV hydrograph ([`Hydrograph`]); a hydrograph column
//!   `head_discharge [m3/s]` gives Q(0, t) directly instead.
//! - [`Profile`]: b(s) and H(s) from a CSV along the channel, linearly interpolated onto
//!   the grid.
//!
//! CSV files: comma-separated, `#` starts a comment line, the first other line is the
//! header, each column named with its unit in brackets (`time [d]`). A malformed file is
//! refused with its path, line, column and field ([`CsvError`]); nothing here panics on
//! user input.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// Why a CSV forcing or profile file was refused. Displayed as `file:line:column: ...`
/// (line and column 1-based; column counts characters).
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CsvError {
    /// The file could not be read.
    #[error("{}: cannot read: {message}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error's text.
        message: String,
    },
    /// A value or the header is wrong at a place in the file.
    #[error("{}:{line}:{column}: field `{field}`: {message}", path.display())]
    At {
        /// The file.
        path: PathBuf,
        /// Line, 1-based.
        line: usize,
        /// Column (character), 1-based.
        column: usize,
        /// The field (header name, or the column's name for a value).
        field: String,
        /// What is wrong.
        message: String,
    },
}

/// A parsed CSV table: column names (without units), units, and rows of numbers with the
/// line and column of each value (for errors found after parsing).
#[derive(Debug, Clone)]
pub struct Table {
    /// The file.
    pub path: PathBuf,
    /// Column names, lower case, without the unit.
    pub names: Vec<String>,
    /// Units as written between the brackets.
    pub units: Vec<String>,
    /// Values, one Vec per row.
    pub rows: Vec<Vec<f64>>,
    /// (line, column) of each value.
    pub places: Vec<Vec<(usize, usize)>>,
    /// Line of the header.
    pub header_line: usize,
    /// Column (character, 1-based) of each header field.
    pub header_columns: Vec<usize>,
}

impl Table {
    /// Reads `path` and parses it.
    pub fn read(path: &Path) -> Result<Table, CsvError> {
        // A forcing file is small; refuse anything absurd before reading it whole.
        const LIMIT: u64 = 256 * 1024 * 1024;
        let meta = std::fs::metadata(path).map_err(|e| CsvError::Io { path: path.to_path_buf(), message: e.to_string() })?;
        if meta.len() > LIMIT {
            return Err(CsvError::Io { path: path.to_path_buf(), message: format!("{} bytes is more than the {LIMIT}-byte limit", meta.len()) });
        }
        let text = std::fs::read_to_string(path).map_err(|e| CsvError::Io { path: path.to_path_buf(), message: e.to_string() })?;
        Table::parse(path, &text)
    }

    /// Parses CSV text (see the module docs); `path` is only for messages.
    pub fn parse(path: &Path, text: &str) -> Result<Table, CsvError> {
        let at = |line: usize, column: usize, field: &str, message: String| CsvError::At {
            path: path.to_path_buf(),
            line,
            column,
            field: field.to_string(),
            message,
        };
        let mut names = Vec::new();
        let mut units = Vec::new();
        let mut rows = Vec::new();
        let mut places = Vec::new();
        let mut header_line = 0;
        let mut header_columns = Vec::new();
        for (k, raw) in text.lines().enumerate() {
            let line = k + 1;
            let trimmed = raw.trim();
            if trimmed.is_empty() || trimmed.starts_with('#') {
                continue;
            }
            // Fields with their 1-based character columns.
            let mut fields = Vec::new();
            let mut col = 1;
            for part in raw.split(',') {
                let lead = part.chars().take_while(|c| c.is_whitespace()).count();
                fields.push((col + lead, part.trim()));
                col += part.chars().count() + 1;
            }
            if names.is_empty() {
                header_line = line;
                for (c, f) in fields {
                    let (name, unit) = match (f.find('['), f.ends_with(']')) {
                        (Some(open), true) => (f[..open].trim(), f[open + 1..f.len() - 1].trim()),
                        _ => return Err(at(line, c, f, "a header field is `name [unit]`, e.g. `time [d]`".into())),
                    };
                    if name.is_empty() {
                        return Err(at(line, c, f, "the column has no name".into()));
                    }
                    let name = name.to_ascii_lowercase();
                    if names.contains(&name) {
                        return Err(at(line, c, &name, "the column appears twice".into()));
                    }
                    names.push(name);
                    units.push(unit.to_string());
                    header_columns.push(c);
                }
                continue;
            }
            if fields.len() != names.len() {
                let c = fields.last().map(|f| f.0).unwrap_or(1);
                let field = names.get(fields.len().min(names.len()) - 1).cloned().unwrap_or_default();
                return Err(at(line, c, &field, format!("{} values where the header (line {header_line}) has {} columns", fields.len(), names.len())));
            }
            let mut row = Vec::with_capacity(fields.len());
            let mut place = Vec::with_capacity(fields.len());
            for (j, (c, f)) in fields.into_iter().enumerate() {
                let v: f64 = f.parse().map_err(|_| at(line, c, &names[j], format!("`{f}` is not a number")))?;
                if !v.is_finite() {
                    return Err(at(line, c, &names[j], format!("`{f}` is not finite")));
                }
                row.push(v);
                place.push((line, c));
            }
            rows.push(row);
            places.push(place);
        }
        if names.is_empty() {
            return Err(at(1, 1, "header", "the file has no header line".into()));
        }
        if rows.is_empty() {
            return Err(at(header_line, 1, &names[0], "the file has a header but no data rows".into()));
        }
        Ok(Table { path: path.to_path_buf(), names, units, rows, places, header_line, header_columns })
    }

    fn error(&self, row: usize, col: usize, message: String) -> CsvError {
        let (line, column) = self.places[row][col];
        CsvError::At { path: self.path.clone(), line, column, field: self.names[col].clone(), message }
    }

    fn header_error(&self, col: usize, message: String) -> CsvError {
        CsvError::At {
            path: self.path.clone(),
            line: self.header_line,
            column: self.header_columns.get(col).copied().unwrap_or(1),
            field: self.names.get(col).cloned().unwrap_or_default(),
            message,
        }
    }

    /// Index of column `name`, if present.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// The values of column `j` scaled to SI by its unit, which must be one of `allowed`
    /// (unit, factor to SI).
    fn si_column(&self, j: usize, allowed: &[(&str, f64)]) -> Result<Vec<f64>, CsvError> {
        let unit = self.units[j].as_str();
        let factor = allowed.iter().find(|(u, _)| *u == unit).map(|(_, f)| *f).ok_or_else(|| {
            let list: Vec<&str> = allowed.iter().map(|(u, _)| *u).collect();
            self.header_error(j, format!("unit `[{unit}]` not understood here; use one of [{}]", list.join("], [")))
        })?;
        Ok(self.rows.iter().map(|r| r[j] * factor).collect())
    }

    /// Checks that column `j` (already in SI, `v`) strictly increases down the file.
    fn strictly_increasing(&self, j: usize, v: &[f64]) -> Result<(), CsvError> {
        for r in 1..v.len() {
            if v[r] <= v[r - 1] {
                return Err(self.error(r, j, format!("must increase down the file ({} after {})", self.rows[r][j], self.rows[r - 1][j])));
            }
        }
        Ok(())
    }
}

const TIME_UNITS: &[(&str, f64)] = &[("s", 1.0), ("h", 3600.0), ("d", 86400.0)];
const LENGTH_UNITS: &[(&str, f64)] = &[("m", 1.0), ("km", 1000.0)];

/// Linear interpolation in a table (x strictly increasing), held constant beyond the ends.
pub fn interpolate_table(x: &[f64], y: &[f64], at: f64) -> f64 {
    crate::solver::interpolate(x, y, at)
}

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

#[cfg(test)]
mod tests {
    use super::*;

    fn p() -> &'static Path {
        Path::new("melt.csv")
    }

    #[test]
    fn hydrograph_reads_units_and_interpolates() {
        let t = Table::parse(p(), "# a comment\ntime [d], melt_factor [1]\n0, 0\n1, 2\n\n3, 2\n").unwrap();
        let h = Hydrograph::from_table(&t).unwrap();
        assert_eq!(h.time, [0.0, 86400.0, 259200.0]);
        assert_eq!(h.factor(43200.0), 1.0);
        assert_eq!(h.factor(-5.0), 0.0);
        assert_eq!(h.factor(1e9), 2.0);
        assert!(h.head_discharge.is_none());
        let t = Table::parse(p(), "time [h],head_discharge [l/s]\n0,10\n2,30\n").unwrap();
        let h = Hydrograph::from_table(&t).unwrap();
        assert!((h.head_discharge(3600.0).unwrap() - 0.02).abs() < 1e-15);
    }

    #[test]
    fn malformed_files_name_line_column_and_field() {
        let cases: &[(&str, usize, usize, &str, &str)] = &[
            ("time [d],melt_factor [1]\n0,1\n1,x\n", 3, 3, "melt_factor", "not a number"),
            ("time [d],melt_factor [1]\n0,1\n1\n", 3, 1, "time", "1 values where the header"),
            ("time [d],melt_factor [1]\n0,1\n0,2\n", 3, 1, "time", "must increase"),
            ("time [d],melt_factor\n0,1\n", 1, 10, "melt_factor", "name [unit]"),
            ("time [weeks],melt_factor [1]\n0,1\n", 1, 1, "time", "unit `[weeks]`"),
            ("time [d],melt_factor [1]\n0,-1\n", 2, 3, "melt_factor", "must be ≥ 0"),
            ("time [d],melt_factor [1], rain [mm]\n0,1,2\n", 1, 27, "rain", "unknown column"),
            ("time [d],melt_factor [1]\n", 1, 1, "time", "no data rows"),
            ("time [d],melt_factor [1]\n0,  inf\n", 2, 5, "melt_factor", "not finite"),
        ];
        for &(text, line, column, field, what) in cases {
            let e = Table::parse(p(), text).and_then(|t| Hydrograph::from_table(&t)).unwrap_err();
            let CsvError::At { line: l, column: c, field: f, message, .. } = &e else { panic!("{e}") };
            assert_eq!((*l, *c, f.as_str()), (line, column, field), "{text:?}: {e}");
            assert!(message.contains(what), "{text:?}: {e}");
            assert!(e.to_string().starts_with(&format!("melt.csv:{line}:{column}: field `{field}`")), "{e}");
        }
    }

    #[test]
    fn profile_checks_cover_and_sign() {
        let good = "s [km],bed [m],surface [m]\n0,10,60\n0.5,0,40\n1,0,1\n";
        let pr = Profile::from_table(&Table::parse(p(), good).unwrap(), 1000.0).unwrap();
        assert_eq!(pr.at(250.0), (5.0, 45.0));
        let short = "s [m],bed [m],thickness [m]\n0,0,10\n900,0,1\n";
        let e = Profile::from_table(&Table::parse(p(), short).unwrap(), 1000.0).unwrap_err().to_string();
        assert!(e.contains(":3:1: field `s`") && e.contains("reach the terminus"), "{e}");
        let below = "s [m],bed [m],surface [m]\n0,0,10\n1000,5,1\n";
        let e = Profile::from_table(&Table::parse(p(), below).unwrap(), 1000.0).unwrap_err().to_string();
        assert!(e.contains(":3:") && e.contains("surface is below the bed"), "{e}");
    }

    #[test]
    fn melt_field_interpolates_and_refuses() {
        let text = "time [d],s [m],melt [m2/s]\n0,0,0\n0,1000,1e-5\n2,0,2e-5\n2,500,2e-5\n2,1000,2e-5\n";
        let f = MeltField::from_table(&Table::parse(p(), text).unwrap(), 1000.0).unwrap();
        let mut out = [0.0; 3];
        f.sample(&[0.0, 500.0, 1000.0], 86400.0, &mut out);
        for (o, e) in out.iter().zip([1e-5, 0.5 * (5e-6 + 2e-5), 1.5e-5]) {
            assert!((o - e).abs() < 1e-20, "{o} vs {e}");
        }
        f.sample(&[250.0], 1e9, &mut out[..1]);
        assert_eq!(out[0], 2e-5);
        for (text, line, column, what) in [
            ("time [d],s [m],melt [m2/s]\n0,0,0\n0,900,1\n", 3, 3, "reach the terminus"),
            ("time [d],s [m],melt [m2/s]\n1,0,0\n1,1000,1\n0,0,0\n0,1000,0\n", 4, 1, "must not decrease"),
            ("time [d],s [m],melt [m2/s]\n0,0,0\n0,0,1\n", 3, 3, "must increase within one time"),
            ("time [d],s [m],melt [mm/d]\n0,0,0\n", 1, 16, "unit `[mm/d]`"),
        ] {
            let e = MeltField::from_table(&Table::parse(p(), text).unwrap(), 1000.0).unwrap_err();
            let CsvError::At { line: l, column: c, message, .. } = &e else { panic!("{e}") };
            assert_eq!((*l, *c), (line, column), "{text:?}: {e}");
            assert!(message.contains(what), "{e}");
        }
    }

    #[test]
    fn cycles() {
        let s = Seasonal { start_day: 10.0, length_days: 100.0, base: 0.1 };
        assert_eq!(s.factor(0.0), 0.1);
        assert!((s.factor(60.0 * 86400.0) - 1.0).abs() < 1e-12);
        let d = Diurnal { amplitude: 0.5, peak_hour: 15.0 };
        assert!((d.factor(15.0 * 3600.0) - 1.5).abs() < 1e-12);
        assert!((d.factor(3.0 * 3600.0) - 0.5).abs() < 1e-12);
    }
}
