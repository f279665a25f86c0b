//! CSV grain tables: a header line names the columns, one grain per row.
//!
//! Columns (names case-insensitive, in any order, separated by commas):
//!
//! | column | unit | |
//! |---|---|---|
//! | `x`, `y`, `z` | m | centre, required |
//! | `radius` (or `diameter`) | m | required, one of the two |
//! | `density` | kg/m³ | optional (default: the source's `density`, 2600) |
//! | `vx`, `vy`, `vz` | m/s | optional velocity (0) |
//! | `wx`, `wy`, `wz` | rad/s | optional angular velocity (0) |
//! | `fixed` | 0/1, false/true | optional: the grain never moves (0) |
//! | `type` | whole number ≥ 1 | optional (1); `fixed_types` selects fixed grains by it |
//! | `id` | whole number | optional: grains are ordered by it (unique); else file order |
//!
//! `contacts`, `normal_force_sum` and `contact_pressure`, which `esker export --format
//! csv` writes, are accepted and ignored; any other column is refused (a misspelt
//! optional column would otherwise be silently left out). Blank lines and lines starting
//! with `#` are skipped.
//!
//! The table is split into fields by the `csv` crate, so a field may be quoted (`"x"`, or
//! `"a, b"` with its comma); fields are trimmed of white space. The file is read through
//! a guard that refuses what the line reader of the other formats refuses (a file over
//! [`MAX_IMPORT_BYTES`], a line over [`MAX_LINE_BYTES`], a line that is not UTF-8) with
//! the same messages, before the `csv` reader sees the bytes.

use std::io::{BufRead, Read};
use std::path::Path;

use glam::DVec3;

use super::{
    assemble, integer, long_line, not_utf8, number, open_bounded, positive, too_large, ImportError, Imported, RawGrain,
    MAX_IMPORT_BYTES, MAX_LINE_BYTES,
};

/// Columns a CSV table may have that are read, in the order of their slots
/// (`radius` and `diameter` share one).
const READ_COLUMNS: [&str; 15] =
    ["id", "type", "x", "y", "z", "radius", "density", "vx", "vy", "vz", "wx", "wy", "wz", "fixed", "diameter"];

/// Output-only columns of `esker export` that a table may carry and that are not read.
const IGNORED_COLUMNS: [&str; 3] = ["contacts", "normal_force_sum", "contact_pressure"];

/// Reads a CSV grain table; `density` for grains without a `density` column (kg/m³),
/// `fixed_types` marks grains of these types as fixed.
pub fn read(path: &Path, density: f64, fixed_types: &[u32]) -> Result<Imported, ImportError> {
    let line_err = |line: usize, message: String| ImportError::Line { path: path.to_path_buf(), line, message };
    // Records are split on `\n` only: a `\r` before it is white space that trimming
    // removes, so CRLF files read as before and the line count stays the file's.
    // Flexible: a blank line (white space only) is a record of one field, skipped below,
    // and the field count is checked against the header with this module's message.
    let mut reader = ::csv::ReaderBuilder::new()
        .has_headers(false)
        .comment(Some(b'#'))
        .terminator(::csv::Terminator::Any(b'\n'))
        .trim(::csv::Trim::None)
        .flexible(true)
        .from_reader(Guarded::open(path)?);
    let mut record = ::csv::StringRecord::new();
    let mut header: Option<Header> = None;
    let mut grains = Vec::new();
    while let Some(line) = next_record(&mut reader, &mut record, path)? {
        let fields: Vec<&str> = record.iter().map(str::trim).collect();
        if fields.first().is_none_or(|f| f.starts_with('#') || (fields.len() == 1 && f.is_empty())) {
            continue; // a blank line, or a comment after white space
        }
        match &header {
            None => header = Some(Header::parse(&fields).map_err(|m| line_err(line, m))?),
            Some(h) => grains.push(h.grain(&fields, line, density, fixed_types).map_err(|m| line_err(line, m))?),
        }
    }
    if header.is_none() {
        return Err(ImportError::File { path: path.to_path_buf(), message: "empty: no header line and no grains".into() });
    }
    assemble(path, grains, None)
}

/// Reads the next record into `record` (fields untrimmed); its 1-based line in the file,
/// or None at the end.
fn next_record(
    reader: &mut ::csv::Reader<Guarded>,
    record: &mut ::csv::StringRecord,
    path: &Path,
) -> Result<Option<usize>, ImportError> {
    match reader.read_record(record) {
        Ok(false) => Ok(None),
        Ok(true) => {
            // The reader now stands at the start of the line after the record (every
            // record ends with a `\n`: `Guarded` ends the file with one). The line where
            // the record started is one less, less the newlines inside quoted fields.
            // (The record's own `position()` is where the reader started looking for it,
            // before the blank and comment lines it skipped.)
            let inside: usize = record.iter().map(|f| f.bytes().filter(|&b| b == b'\n').count()).sum();
            Ok(Some((reader.position().line() as usize).saturating_sub(1 + inside).max(1)))
        }
        Err(e) => Err(csv_error(path, e)),
    }
}

/// An error of the `csv` reader as an [`ImportError`]: what [`Guarded`] refused, with its
/// file or line; an I/O error; anything else as a message about the file.
fn csv_error(path: &Path, e: ::csv::Error) -> ImportError {
    let message = e.to_string();
    let ::csv::ErrorKind::Io(source) = e.into_kind() else {
        return ImportError::File { path: path.to_path_buf(), message };
    };
    if source.get_ref().is_some_and(|inner| inner.is::<Refused>()) {
        let refused = *source.into_inner().expect("has an inner error").downcast::<Refused>().expect("checked");
        return match refused.line {
            Some(line) => ImportError::Line { path: path.to_path_buf(), line, message: refused.message },
            None => ImportError::File { path: path.to_path_buf(), message: refused.message },
        };
    }
    ImportError::Io { path: path.to_path_buf(), source }
}

/// The header of a table: the column names and where each read column is.
struct Header {
    /// Column names, lower case, in file order.
    names: Vec<String>,
    /// The field of each slot of [`READ_COLUMNS`] but the last (`diameter` fills
    /// `radius`'s slot).
    col: [Option<usize>; 14],
    /// The radius slot holds a `diameter` column.
    radius_is_diameter: bool,
}

impl Header {
    /// The header line's fields (trimmed); the message names what is wrong.
    fn parse(fields: &[&str]) -> Result<Header, String> {
        let names: Vec<String> = fields.iter().map(|f| f.trim_matches('"').to_ascii_lowercase()).collect();
        let mut col: [Option<usize>; 14] = [None; 14];
        let mut radius_is_diameter = false;
        for (k, name) in names.iter().enumerate() {
            if names[..k].contains(name) {
                return Err(format!("header: column `{name}` is named twice"));
            }
            match READ_COLUMNS.iter().position(|c| c == name) {
                Some(14) => {
                    if col[5].is_some() {
                        return Err("header: give `radius` or `diameter`, not both".into());
                    }
                    col[5] = Some(k);
                    radius_is_diameter = true;
                }
                Some(5) if col[5].is_some() => return Err("header: give `radius` or `diameter`, not both".into()),
                Some(c) => col[c] = Some(k),
                None if IGNORED_COLUMNS.contains(&name.as_str()) => {}
                None if name.parse::<f64>().is_ok() => {
                    return Err(format!(
                        "the first line must be a header naming the columns (x, y, z, radius, ...), found the number `{name}`"
                    ))
                }
                None => {
                    return Err(format!(
                        "header: unknown column `{name}`; the columns are x, y, z, radius (or diameter), and optionally id, type, density, vx, vy, vz, wx, wy, wz, fixed"
                    ))
                }
            }
        }
        if col[5].is_none() {
            return Err("header: a `radius` (or `diameter`) column is required".into());
        }
        for (slot, name) in [(2, "x"), (3, "y"), (4, "z")] {
            if col[slot].is_none() {
                return Err(format!("header: a `{name}` column is required"));
            }
        }
        Ok(Header { names, col, radius_is_diameter })
    }

    /// The grain of a row's fields (trimmed) on `line`; `density` (kg/m³) where the table
    /// has no `density` column, fixed when its type is one of `fixed_types`.
    fn grain(&self, fields: &[&str], line: usize, density: f64, fixed_types: &[u32]) -> Result<RawGrain, String> {
        if fields.len() != self.names.len() {
            return Err(format!("{} fields, but the header names {} columns", fields.len(), self.names.len()));
        }
        let get = |slot: usize| self.col[slot].map(|k| (self.names[k].as_str(), fields[k]));
        let num = |slot: usize, default: f64| match get(slot) {
            Some((name, text)) => number(name, text),
            None => Ok(default),
        };
        let id = get(0).map(|(name, text)| integer(name, text)).transpose()?;
        let kind = match get(1) {
            Some((name, text)) => {
                let t = integer(name, text)?;
                if t == 0 || t > u32::MAX as u64 {
                    return Err(format!("column `type`: {t} is not a type (types are 1, 2, 3, ...)"));
                }
                t as u32
            }
            None => 1,
        };
        let (rname, rtext) = get(5).expect("radius column checked");
        let mut radius = positive(rname, rtext, "m")?;
        if self.radius_is_diameter {
            radius *= 0.5;
        }
        let rho = match get(6) {
            Some((name, text)) => positive(name, text, "kg/m³")?,
            None => density,
        };
        let position = DVec3::new(num(2, 0.0)?, num(3, 0.0)?, num(4, 0.0)?);
        let velocity = DVec3::new(num(7, 0.0)?, num(8, 0.0)?, num(9, 0.0)?);
        let angular_velocity = DVec3::new(num(10, 0.0)?, num(11, 0.0)?, num(12, 0.0)?);
        let fixed_column = match get(13) {
            Some((name, text)) => match text.to_ascii_lowercase().as_str() {
                "0" | "false" => false,
                "1" | "true" => true,
                _ => return Err(format!("column `{name}`: `{text}` is not 0, 1, true or false")),
            },
            None => false,
        };
        let fixed = fixed_column || fixed_types.contains(&kind);
        Ok(RawGrain { id, kind, radius, density: rho, position, velocity, angular_velocity, fixed, line })
    }
}

/// What [`Guarded`] refuses, carried through the `csv` reader inside an `io::Error`.
#[derive(Debug)]
struct Refused {
    /// The 1-based line to blame; None for the whole file (too large).
    line: Option<usize>,
    message: String,
}

impl std::fmt::Display for Refused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.line {
            Some(line) => write!(f, "line {line}: {}", self.message),
            None => f.write_str(&self.message),
        }
    }
}

impl std::error::Error for Refused {}

/// A grain file's bytes for the `csv` reader, a line at a time, with the guards of
/// [`for_each_line`](super::for_each_line): at most [`MAX_IMPORT_BYTES`] in all, a line
/// at most [`MAX_LINE_BYTES`] (counted to its `\n`), every line UTF-8. A refusal is an
/// `io::Error` holding a [`Refused`] that names the line. The last line gets a `\n` when
/// the file does not end with one, so that every record ends with one.
struct Guarded {
    reader: std::io::BufReader<std::io::Take<std::fs::File>>,
    /// The current line; `at` of its bytes were handed out.
    buf: Vec<u8>,
    at: usize,
    /// Lines and bytes read so far.
    line: usize,
    total: u64,
    /// The file's end was reached (and the final `\n` supplied where it lacked one).
    ended: bool,
}

impl Guarded {
    /// The file `path`, opened as [`for_each_line`](super::for_each_line) opens it.
    fn open(path: &Path) -> Result<Guarded, ImportError> {
        Ok(Guarded { reader: open_bounded(path)?, buf: Vec::new(), at: 0, line: 0, total: 0, ended: false })
    }

    /// Reads the next line into `buf` (empty at the end of the file).
    fn next_line(&mut self) -> std::io::Result<()> {
        let refuse = |line, message| std::io::Error::new(std::io::ErrorKind::InvalidData, Refused { line, message });
        let unterminated = self.line > 0 && !self.buf.ends_with(b"\n");
        self.buf.clear();
        self.at = 0;
        if self.ended {
            return Ok(());
        }
        let n = (&mut self.reader).take(MAX_LINE_BYTES as u64 + 1).read_until(b'\n', &mut self.buf)?;
        if n == 0 {
            self.ended = true;
            if unterminated {
                self.buf.push(b'\n');
            }
            return Ok(());
        }
        self.line += 1;
        self.total += n as u64;
        if self.total > MAX_IMPORT_BYTES {
            return Err(refuse(None, too_large(self.total)));
        }
        if self.buf.len() > MAX_LINE_BYTES {
            return Err(refuse(Some(self.line), long_line()));
        }
        if let Err(e) = std::str::from_utf8(&self.buf) {
            return Err(refuse(Some(self.line), not_utf8(e.valid_up_to() + 1)));
        }
        Ok(())
    }
}

impl Read for Guarded {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        if self.at == self.buf.len() {
            self.next_line()?;
        }
        let n = out.len().min(self.buf.len() - self.at);
        out[..n].copy_from_slice(&self.buf[self.at..self.at + n]);
        self.at += n;
        Ok(n)
    }
}
