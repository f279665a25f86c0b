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

use std::path::Path;

use glam::DVec3;

use super::{assemble, for_each_line, integer, number, positive, ImportError, Imported, RawGrain};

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
    let mut header: Option<Vec<String>> = None;
    let mut col: [Option<usize>; 14] = [None; 14];
    let mut radius_is_diameter = false;
    let mut grains = Vec::new();
    for_each_line(path, |line, raw| {
        let text = raw.trim();
        if text.is_empty() || text.starts_with('#') {
            return Ok(());
        }
        let fields: Vec<&str> = text.split(',').map(str::trim).collect();
        let Some(names) = &header else {
            let names: Vec<String> = fields.iter().map(|f| f.trim_matches('"').to_ascii_lowercase()).collect();
            for (k, name) in names.iter().enumerate() {
                if names[..k].contains(name) {
                    return Err(line_err(line, format!("header: column `{name}` is named twice")));
                }
                match READ_COLUMNS.iter().position(|c| c == name) {
                    Some(14) => {
                        if col[5].is_some() {
                            return Err(line_err(line, "header: give `radius` or `diameter`, not both".into()));
                        }
                        col[5] = Some(k);
                        radius_is_diameter = true;
                    }
                    Some(5) if col[5].is_some() => {
                        return Err(line_err(line, "header: give `radius` or `diameter`, not both".into()));
                    }
                    Some(c) => col[c] = Some(k),
                    None if IGNORED_COLUMNS.contains(&name.as_str()) => {}
                    None if name.parse::<f64>().is_ok() => {
                        return Err(line_err(
                            line,
                            format!("the first line must be a header naming the columns (x, y, z, radius, ...), found the number `{name}`"),
                        ))
                    }
                    None => {
                        return Err(line_err(
                            line,
                            format!(
                                "header: unknown column `{name}`; the columns are x, y, z, radius (or diameter), and optionally id, type, density, vx, vy, vz, wx, wy, wz, fixed"
                            ),
                        ))
                    }
                }
            }
            if col[5].is_none() {
                return Err(line_err(line, "header: a `radius` (or `diameter`) column is required".into()));
            }
            for (slot, name) in [(2, "x"), (3, "y"), (4, "z")] {
                if col[slot].is_none() {
                    return Err(line_err(line, format!("header: a `{name}` column is required")));
                }
            }
            header = Some(names);
            return Ok(());
        };
        if fields.len() != names.len() {
            return Err(line_err(line, format!("{} fields, but the header names {} columns", fields.len(), names.len())));
        }
        let get = |slot: usize| col[slot].map(|k| (names[k].as_str(), fields[k]));
        let num = |slot: usize, default: f64| -> Result<f64, ImportError> {
            match get(slot) {
                Some((name, text)) => number(name, text).map_err(|m| line_err(line, m)),
                None => Ok(default),
            }
        };
        let id = match get(0) {
            Some((name, text)) => Some(integer(name, text).map_err(|m| line_err(line, m))?),
            None => None,
        };
        let kind = match get(1) {
            Some((name, text)) => {
                let t = integer(name, text).map_err(|m| line_err(line, m))?;
                if t == 0 || t > u32::MAX as u64 {
                    return Err(line_err(line, format!("column `type`: {t} is not a type (types are 1, 2, 3, ...)")));
                }
                t as u32
            }
            None => 1,
        };
        let (rname, rtext) = get(5).expect("radius column checked");
        let mut radius = positive(rname, rtext, "m").map_err(|m| line_err(line, m))?;
        if radius_is_diameter {
            radius *= 0.5;
        }
        let rho = match get(6) {
            Some((name, text)) => positive(name, text, "kg/m³").map_err(|m| line_err(line, m))?,
            None => density,
        };
        let position = DVec3::new(num(2, 0.0)?, num(3, 0.0)?, num(4, 0.0)?);
        let velocity = DVec3::new(num(7, 0.0)?, num(8, 0.0)?, num(9, 0.0)?);
        let angular_velocity = DVec3::new(num(10, 0.0)?, num(11, 0.0)?, num(12, 0.0)?);
        let fixed_column = match get(13) {
            Some((name, text)) => match text.to_ascii_lowercase().as_str() {
                "0" | "false" => false,
                "1" | "true" => true,
                _ => return Err(line_err(line, format!("column `{name}`: `{text}` is not 0, 1, true or false"))),
            },
            None => false,
        };
        grains.push(RawGrain {
            id,
            kind,
            radius,
            density: rho,
            position,
            velocity,
            angular_velocity,
            fixed: fixed_column || fixed_types.contains(&kind),
            line,
        });
        Ok(())
    })?;
    if header.is_none() {
        return Err(ImportError::File { path: path.to_path_buf(), message: "empty: no header line and no grains".into() });
    }
    assemble(path, grains, None)
}
