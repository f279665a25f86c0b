//! LAMMPS / LIGGGHTS data files (`read_data` / `write_data`), `atom_style sphere`.
//!
//! The file's first line is its title. The header gives `N atoms`, `N atom types` and
//! the box (`xlo xhi`, `ylo yhi`, `zlo zhi`); a triclinic box (`xy xz yz`) is refused.
//! Sections follow, each a keyword line, a blank line and its rows:
//!
//! - `Atoms` (optionally `Atoms # sphere`): `id type diameter density x y z`, optionally
//!   followed by the three image flags `nx ny nz` (read and ignored). Diameter in m,
//!   density in kg/m³ (LAMMPS computes the mass as ρ·π d³/6, as esker does).
//! - `Velocities` (optional): `id vx vy vz wx wy wz`, m/s and rad/s.
//! - Any other section (`Masses`, `Pair Coeffs`, ...) is skipped.
//!
//! `#` starts a comment anywhere. LIGGGHTS writes the same format for its granular
//! `atom_style sphere`.

use std::collections::HashMap;
use std::path::Path;

use glam::DVec3;

use super::{assemble, for_each_line, integer, number, positive, ImportError, Imported, RawGrain};
use crate::geometry::Domain;

const ATOM_COLUMNS: [&str; 7] = ["id", "type", "diameter", "density", "x", "y", "z"];
const VELOCITY_COLUMNS: [&str; 7] = ["id", "vx", "vy", "vz", "wx", "wy", "wz"];

#[derive(PartialEq)]
enum Section {
    Header,
    Atoms,
    Velocities,
    Other,
}

/// Reads a data file. `fixed_types` marks grains of these types as fixed (they never
/// move or rotate).
pub fn read(path: &Path, fixed_types: &[u32]) -> Result<Imported, ImportError> {
    let line_err = |line: usize, message: String| ImportError::Line { path: path.to_path_buf(), line, message };
    let mut section = Section::Header;
    let mut n_atoms: Option<(u64, usize)> = None;
    let mut n_types: Option<u64> = None;
    let mut bounds: [Option<(f64, f64)>; 3] = [None; 3];
    let mut grains: Vec<RawGrain> = Vec::new();
    let mut velocities: Vec<(u64, usize, DVec3, DVec3)> = Vec::new();
    let mut seen_atoms = false;
    let mut seen_velocities = false;
    for_each_line(path, |line, raw| {
        if line == 1 {
            return Ok(()); // the title
        }
        let (text, comment) = match raw.find('#') {
            Some(k) => (&raw[..k], raw[k + 1..].trim()),
            None => (raw, ""),
        };
        let text = text.trim();
        if text.is_empty() {
            return Ok(());
        }
        let tokens: Vec<&str> = text.split_whitespace().collect();
        let starts_numeric = tokens[0].parse::<f64>().is_ok();
        if !starts_numeric {
            // A section keyword.
            section = match text {
                "Atoms" => {
                    if seen_atoms {
                        return Err(line_err(line, "a second `Atoms` section".into()));
                    }
                    seen_atoms = true;
                    if !comment.is_empty() && comment != "sphere" {
                        return Err(line_err(
                            line,
                            format!(
                                "the `Atoms` section is written for atom_style `{comment}`; esker reads atom_style sphere (id type diameter density x y z)"
                            ),
                        ));
                    }
                    Section::Atoms
                }
                "Velocities" => {
                    if seen_velocities {
                        return Err(line_err(line, "a second `Velocities` section".into()));
                    }
                    seen_velocities = true;
                    Section::Velocities
                }
                _ if section == Section::Header && is_header_words(&tokens) => {
                    return Err(line_err(line, format!("`{text}`: a header line must start with its number(s)")));
                }
                _ => Section::Other,
            };
            return Ok(());
        }
        match section {
            Section::Header => header(line, &tokens, &mut n_atoms, &mut n_types, &mut bounds).map_err(|m| line_err(line, m)),
            Section::Atoms => {
                if !(tokens.len() == 7 || tokens.len() == 10) {
                    return Err(line_err(
                        line,
                        format!(
                            "Atoms (atom_style sphere): expected 7 columns (id type diameter density x y z) or 10 (with image flags), found {}",
                            tokens.len()
                        ),
                    ));
                }
                let f = |m: String| line_err(line, format!("Atoms: {m}"));
                let id = integer(ATOM_COLUMNS[0], tokens[0]).map_err(f)?;
                if id == 0 {
                    return Err(f(format!("column `id`: atom ids start at 1, found {id}")));
                }
                let kind = integer(ATOM_COLUMNS[1], tokens[1]).map_err(f)?;
                if kind == 0 || kind > u32::MAX as u64 || n_types.is_some_and(|n| kind > n) {
                    return Err(f(format!(
                        "column `type`: type {kind} is not among the {} atom types of the header",
                        n_types.map_or("declared".to_string(), |n| n.to_string())
                    )));
                }
                let diameter = positive(ATOM_COLUMNS[2], tokens[2], "m").map_err(|m| {
                    f(if tokens[2].trim().parse::<f64>() == Ok(0.0) {
                        "column `diameter`: 0 (a point particle); esker's grains are spheres of positive diameter".into()
                    } else {
                        m
                    })
                })?;
                let density = positive(ATOM_COLUMNS[3], tokens[3], "kg/m³").map_err(f)?;
                let mut x = [0.0; 3];
                for a in 0..3 {
                    x[a] = number(ATOM_COLUMNS[4 + a], tokens[4 + a]).map_err(f)?;
                }
                if tokens.len() == 10 {
                    for (a, name) in ["nx", "ny", "nz"].iter().enumerate() {
                        tokens[7 + a].parse::<i64>().map_err(|_| f(format!("column `{name}` (image flag): `{}` is not a whole number", tokens[7 + a])))?;
                    }
                }
                let kind = kind as u32;
                grains.push(RawGrain {
                    id: Some(id),
                    kind,
                    radius: 0.5 * diameter,
                    density,
                    position: DVec3::from_array(x),
                    velocity: DVec3::ZERO,
                    angular_velocity: DVec3::ZERO,
                    fixed: fixed_types.contains(&kind),
                    line,
                });
                Ok(())
            }
            Section::Velocities => {
                if tokens.len() != 7 {
                    return Err(line_err(
                        line,
                        format!("Velocities (atom_style sphere): expected 7 columns (id vx vy vz wx wy wz), found {}", tokens.len()),
                    ));
                }
                let f = |m: String| line_err(line, format!("Velocities: {m}"));
                let id = integer(VELOCITY_COLUMNS[0], tokens[0]).map_err(f)?;
                let mut v = [0.0; 6];
                for a in 0..6 {
                    v[a] = number(VELOCITY_COLUMNS[1 + a], tokens[1 + a]).map_err(f)?;
                }
                velocities.push((id, line, DVec3::new(v[0], v[1], v[2]), DVec3::new(v[3], v[4], v[5])));
                Ok(())
            }
            Section::Other => Ok(()),
        }
    })?;
    let whole = |message: String| ImportError::File { path: path.to_path_buf(), message };
    if !seen_atoms {
        return Err(whole("no `Atoms` section; is this a LAMMPS data file (read_data)?".into()));
    }
    let Some((n, n_line)) = n_atoms else {
        return Err(whole("the header has no `N atoms` line".into()));
    };
    if grains.len() as u64 != n {
        return Err(line_err(n_line, format!("the header declares {n} atoms, the `Atoms` section lists {}", grains.len())));
    }
    let names = ["x", "y", "z"];
    let mut lo = DVec3::ZERO;
    let mut hi = DVec3::ZERO;
    for a in 0..3 {
        let Some((l, h)) = bounds[a] else {
            return Err(whole(format!("the header has no `{0}lo {0}hi` line (the box)", names[a])));
        };
        lo[a] = l;
        hi[a] = h;
    }
    let tol = 1e-9 * (hi - lo).max_element();
    for g in &grains {
        for a in 0..3 {
            if g.position[a] < lo[a] - tol || g.position[a] > hi[a] + tol {
                return Err(line_err(
                    g.line,
                    format!(
                        "Atoms: column `{}`: {} m is outside the box [{}, {}] m of the header",
                        names[a], g.position[a], lo[a], hi[a]
                    ),
                ));
            }
        }
    }
    if !velocities.is_empty() {
        let index: HashMap<u64, usize> = grains.iter().enumerate().map(|(k, g)| (g.id.unwrap_or(0), k)).collect();
        let mut set = vec![0usize; grains.len()];
        for (id, line, v, w) in velocities {
            let Some(&k) = index.get(&id) else {
                return Err(line_err(line, format!("Velocities: column `id`: no atom {id} in the `Atoms` section")));
            };
            if set[k] != 0 {
                return Err(line_err(line, format!("Velocities: atom {id} is given twice (lines {} and {line})", set[k])));
            }
            set[k] = line;
            grains[k].velocity = v;
            grains[k].angular_velocity = w;
        }
    }
    assemble(path, grains, Some(Domain { lo, hi, periodic: [false; 3] }))
}

/// Whether a line of words only could be a header keyword written without its number.
fn is_header_words(tokens: &[&str]) -> bool {
    matches!(tokens.last(), Some(&"atoms") | Some(&"types") | Some(&"xhi") | Some(&"yhi") | Some(&"zhi"))
}

fn header(
    line: usize,
    t: &[&str],
    n_atoms: &mut Option<(u64, usize)>,
    n_types: &mut Option<u64>,
    bounds: &mut [Option<(f64, f64)>; 3],
) -> Result<(), String> {
    let words: Vec<&str> = t.iter().copied().skip_while(|w| w.parse::<f64>().is_ok()).collect();
    let values = &t[..t.len() - words.len()];
    match words.as_slice() {
        ["atoms"] => {
            let n = values.first().ok_or("`atoms` needs a count")?;
            *n_atoms = Some((n.parse::<u64>().map_err(|_| format!("`{n} atoms`: the count must be a whole number"))?, line));
        }
        ["atom", "types"] => {
            let n = values.first().ok_or("`atom types` needs a count")?;
            *n_types = Some(n.parse::<u64>().map_err(|_| format!("`{n} atom types`: the count must be a whole number"))?);
        }
        [lo, hi] if matches!((*lo, *hi), ("xlo", "xhi") | ("ylo", "yhi") | ("zlo", "zhi")) => {
            let a = match *lo {
                "xlo" => 0,
                "ylo" => 1,
                _ => 2,
            };
            if values.len() != 2 {
                return Err(format!("`{lo} {hi}` needs two numbers, found {}", values.len()));
            }
            let l = number(lo, values[0])?;
            let h = number(hi, values[1])?;
            if !(h > l) {
                return Err(format!("`{lo} {hi}`: the box's upper bound {h} m must lie above its lower bound {l} m"));
            }
            bounds[a] = Some((l, h));
        }
        ["xy", "xz", "yz"] => {
            return Err("a triclinic box (`xy xz yz`); esker's box is orthogonal".into());
        }
        // Bonds, angles, extra per-atom storage, ...: not in atom_style sphere; a
        // nonzero count of bonds and the like belongs to a molecular style.
        [kind]
            if ["bonds", "angles", "dihedrals", "impropers"].contains(kind)
                && values.first().is_some_and(|v| v.parse::<f64>().ok() != Some(0.0)) =>
        {
            return Err(format!("`{}`: {kind} belong to a molecular atom style; esker reads atom_style sphere", t.join(" ")));
        }
        _ => {}
    }
    Ok(())
}
