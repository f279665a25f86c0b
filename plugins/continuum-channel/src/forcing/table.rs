//! The CSV reader of the forcing and profile files: a [`Table`] of numbers with the line
//! and column of every value, so that a check made after parsing (a unit, an order, a
//! sign) still names the place in the file; and [`CsvError`], the refusal with that
//! place. Comma-separated, `#` starts a comment line, the first other line is the header
//! with each column named `name [unit]`. The units a time or a length column may have,
//! with their factors to SI, are `TIME_UNITS` and `LENGTH_UNITS`.

use std::path::{Path, PathBuf};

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

    pub(super) fn error(&self, row: usize, col: usize, message: String) -> CsvError {
        let (line, column) = self.places[row][col];
        CsvError::At { path: self.path.clone(), line, column, field: self.names[col].clone(), message }
    }

    pub(super) fn header_error(&self, col: usize, message: String) -> CsvError {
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
    pub(super) fn si_column(&self, j: usize, allowed: &[(&str, f64)]) -> Result<Vec<f64>, CsvError> {
        let unit = self.units[j].as_str();
        let factor = allowed.iter().find(|(u, _)| *u == unit).map(|(_, f)| *f).ok_or_else(|| {
            let list: Vec<&str> = allowed.iter().map(|(u, _)| *u).collect();
            self.header_error(j, format!("unit `[{unit}]` not understood here; use one of [{}]", list.join("], [")))
        })?;
        Ok(self.rows.iter().map(|r| r[j] * factor).collect())
    }

    /// Checks that column `j` (already in SI, `v`) strictly increases down the file.
    pub(super) fn strictly_increasing(&self, j: usize, v: &[f64]) -> Result<(), CsvError> {
        for r in 1..v.len() {
            if v[r] <= v[r - 1] {
                return Err(self.error(r, j, format!("must increase down the file ({} after {})", self.rows[r][j], self.rows[r - 1][j])));
            }
        }
        Ok(())
    }
}

/// The units of a time column and their factors to seconds.
pub(super) const TIME_UNITS: &[(&str, f64)] = &[("s", 1.0), ("h", 3600.0), ("d", 86400.0)];
/// The units of a length column and their factors to metres.
pub(super) const LENGTH_UNITS: &[(&str, f64)] = &[("m", 1.0), ("km", 1000.0)];
