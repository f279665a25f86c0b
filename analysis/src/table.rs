//! CSV tables as esker writes them (`observables.csv`, `profiles.csv`): a header of names,
//! then rows of numbers, an empty cell where a value is not available. Read with the `csv`
//! crate (flexible row lengths, so each reader decides what a short row means).

use std::path::Path;

use anyhow::{anyhow, Context, Result};

/// A table read leniently: every cell that is not a number (a stage name, an empty cell)
/// is NaN, and rows keep their own length.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Table {
    /// The header's names.
    pub header: Vec<String>,
    /// The rows, one value per cell.
    pub rows: Vec<Vec<f64>>,
}

impl Table {
    /// The index of column `name`.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.header.iter().position(|h| h == name)
    }
}

fn reader<R: std::io::Read>(r: R) -> csv::Reader<R> {
    csv::ReaderBuilder::new().has_headers(true).flexible(true).from_reader(r)
}

/// Reads `text` as a [`Table`] (see there).
pub fn parse_lenient(text: &str) -> Result<Table> {
    let mut rd = reader(text.as_bytes());
    let header: Vec<String> = rd.headers()?.iter().map(str::to_string).collect();
    let mut rows = Vec::new();
    for rec in rd.records() {
        rows.push(rec?.iter().map(|f| f.parse::<f64>().unwrap_or(f64::NAN)).collect());
    }
    Ok(Table { header, rows })
}

/// The header's names and, per column, its (time, value) points.
pub type Columns = (Vec<String>, Vec<Vec<(f64, f64)>>);

/// The columns of an esker `observables.csv` (text of `csv`, named in messages): the
/// header's names and, per column, the (time, value) points with a finite value (empty
/// cells, not available in a stage, are left out). Strict: a row with another number of
/// cells than the header, or a cell that is not a number, is an error naming the line.
pub fn observable_columns(text: &str, csv: &Path) -> Result<Columns> {
    let mut rd = reader(text.as_bytes());
    let header: Vec<String> = rd.headers().map(|h| h.iter().map(str::to_string).collect()).unwrap_or_default();
    if header.len() < 3 || header[0] != "time" || header[1] != "stage" {
        return Err(anyhow!("{}: line 1: not an esker observables.csv (expected `time,stage,...`)", csv.display()));
    }
    let mut cols = vec![Vec::new(); header.len()];
    for rec in rd.records() {
        let rec = rec.with_context(|| format!("cannot read {}", csv.display()))?;
        let line = rec.position().map_or(0, |p| p.line());
        if rec.len() != header.len() {
            return Err(anyhow!("{}: line {line}: {} cells for {} columns", csv.display(), rec.len(), header.len()));
        }
        let t: f64 = rec[0].parse().map_err(|_| anyhow!("{}: line {line}: time `{}` is not a number", csv.display(), &rec[0]))?;
        for (c, cell) in rec.iter().enumerate().skip(2) {
            if cell.is_empty() {
                continue;
            }
            let v: f64 = cell
                .parse()
                .map_err(|_| anyhow!("{}: line {line}, column `{}`: `{cell}` is not a number", csv.display(), header[c]))?;
            if v.is_finite() {
                cols[c].push((t, v));
            }
        }
    }
    Ok((header, cols))
}

/// Reads the file `csv` with [`observable_columns`].
pub fn read_observable_columns(csv: &Path) -> Result<Columns> {
    let text = std::fs::read_to_string(csv).with_context(|| format!("cannot read {}", csv.display()))?;
    observable_columns(&text, csv)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lenient_tables_keep_names_and_turn_text_into_nan() {
        let t = parse_lenient("time,stage,a,b\n0e0,settle,1,\n1e-1,load,2.5,3\n").unwrap();
        assert_eq!(t.header, ["time", "stage", "a", "b"]);
        assert_eq!(t.rows.len(), 2);
        assert_eq!(t.rows[1][0], 0.1);
        assert!(t.rows[0][1].is_nan() && t.rows[0][3].is_nan());
        assert_eq!(t.column("b"), Some(3));
    }

    #[test]
    fn observable_columns_are_strict_and_name_the_line() {
        let p = Path::new("run/observables.csv");
        let (h, c) = observable_columns("time,stage,a,b\n0e0,s,1,\n1e0,s,2,4\n", p).unwrap();
        assert_eq!(h.len(), 4);
        assert_eq!(c[2], vec![(0.0, 1.0), (1.0, 2.0)]);
        assert_eq!(c[3], vec![(1.0, 4.0)]);
        let e = observable_columns("time,stage,a\n0e0,s,1\n1e0,s\n", p).unwrap_err().to_string();
        assert_eq!(e, "run/observables.csv: line 3: 2 cells for 3 columns");
        let e = observable_columns("time,stage,a\n0e0,s,x\n", p).unwrap_err().to_string();
        assert_eq!(e, "run/observables.csv: line 2, column `a`: `x` is not a number");
        assert!(observable_columns("a,b,c\n", p).unwrap_err().to_string().contains("line 1: not an esker observables.csv"));
        assert!(observable_columns("", p).is_err());
    }
}
