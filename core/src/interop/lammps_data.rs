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
/// The axes' names, for the box's lines and its errors.
const AXES: [&str; 3] = ["x", "y", "z"];

/// The part of the file a line belongs to.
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
    let mut file = DataFile::new(path, fixed_types);
    for_each_line(path, |line, raw| file.line(line, raw))?;
    file.finish()
}

/// One `Velocities` row as read: the atom id, its line, the velocity (m/s) and the
/// angular velocity (rad/s).
type VelocityRow = (u64, usize, DVec3, DVec3);

/// A data file as read so far, line by line: the header's counts and box, the section
/// the reader is in, and the rows of `Atoms` and `Velocities`.
struct DataFile<'a> {
    path: &'a Path,
    fixed_types: &'a [u32],
    section: Section,
    /// `N atoms` and the line that says so.
    n_atoms: Option<(u64, usize)>,
    /// `N atom types`.
    n_types: Option<u64>,
    /// The box's lower and upper bound along x, y, z, m.
    bounds: [Option<(f64, f64)>; 3],
    grains: Vec<RawGrain>,
    velocities: Vec<VelocityRow>,
    seen_atoms: bool,
    seen_velocities: bool,
}

impl<'a> DataFile<'a> {
    /// A reader at the top of the file, nothing read yet.
    fn new(path: &'a Path, fixed_types: &'a [u32]) -> Self {
        Self {
            path,
            fixed_types,
            section: Section::Header,
            n_atoms: None,
            n_types: None,
            bounds: [None; 3],
            grains: Vec::new(),
            velocities: Vec::new(),
            seen_atoms: false,
            seen_velocities: false,
        }
    }

    /// An error at `line` of the file.
    fn line_err(&self, line: usize, message: String) -> ImportError {
        ImportError::Line { path: self.path.to_path_buf(), line, message }
    }

    /// Reads one line (1-based `line`): the title, a comment or blank, a section keyword,
    /// or a row of the section the reader is in.
    fn line(&mut self, line: usize, raw: &str) -> Result<(), ImportError> {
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
            self.section = self.keyword(line, text, comment, &tokens)?;
            return Ok(());
        }
        match self.section {
            Section::Header => header(line, &tokens, &mut self.n_atoms, &mut self.n_types, &mut self.bounds)
                .map_err(|m| self.line_err(line, m)),
            Section::Atoms => self.atom_row(line, &tokens),
            Section::Velocities => self.velocity_row(line, &tokens),
            Section::Other => Ok(()),
        }
    }

    /// The section a keyword line (`text`, with its `# comment`) opens; a second `Atoms`
    /// or `Velocities`, an atom style other than sphere, or a header line without its
    /// number is refused.
    fn keyword(&mut self, line: usize, text: &str, comment: &str, tokens: &[&str]) -> Result<Section, ImportError> {
        Ok(match text {
            "Atoms" => {
                if self.seen_atoms {
                    return Err(self.line_err(line, "a second `Atoms` section".into()));
                }
                self.seen_atoms = true;
                if !comment.is_empty() && comment != "sphere" {
                    return Err(self.line_err(
                        line,
                        format!(
                            "the `Atoms` section is written for atom_style `{comment}`; esker reads atom_style sphere (id type diameter density x y z)"
                        ),
                    ));
                }
                Section::Atoms
            }
            "Velocities" => {
                if self.seen_velocities {
                    return Err(self.line_err(line, "a second `Velocities` section".into()));
                }
                self.seen_velocities = true;
                Section::Velocities
            }
            _ if self.section == Section::Header && is_header_words(tokens) => {
                return Err(self.line_err(line, format!("`{text}`: a header line must start with its number(s)")));
            }
            _ => Section::Other,
        })
    }

    /// Reads an `Atoms` row, `id type diameter density x y z [nx ny nz]` (m, kg/m³, m),
    /// into a grain of radius half the diameter.
    fn atom_row(&mut self, line: usize, tokens: &[&str]) -> Result<(), ImportError> {
        if !(tokens.len() == 7 || tokens.len() == 10) {
            return Err(self.line_err(
                line,
                format!(
                    "Atoms (atom_style sphere): expected 7 columns (id type diameter density x y z) or 10 (with image flags), found {}",
                    tokens.len()
                ),
            ));
        }
        let f = |m: String| self.line_err(line, format!("Atoms: {m}"));
        let id = integer(ATOM_COLUMNS[0], tokens[0]).map_err(f)?;
        if id == 0 {
            return Err(f(format!("column `id`: atom ids start at 1, found {id}")));
        }
        let kind = integer(ATOM_COLUMNS[1], tokens[1]).map_err(f)?;
        if kind == 0 || kind > u32::MAX as u64 || self.n_types.is_some_and(|n| kind > n) {
            return Err(f(format!(
                "column `type`: type {kind} is not among the {} atom types of the header",
                self.n_types.map_or("declared".to_string(), |n| n.to_string())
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
        let fixed = self.fixed_types.contains(&kind);
        self.grains.push(RawGrain {
            id: Some(id),
            kind,
            radius: 0.5 * diameter,
            density,
            position: DVec3::from_array(x),
            velocity: DVec3::ZERO,
            angular_velocity: DVec3::ZERO,
            fixed,
            line,
        });
        Ok(())
    }

    /// Reads a `Velocities` row, `id vx vy vz wx wy wz` (m/s, rad/s); it is matched to
    /// its atom once the whole file is read.
    fn velocity_row(&mut self, line: usize, tokens: &[&str]) -> Result<(), ImportError> {
        if tokens.len() != 7 {
            return Err(self.line_err(
                line,
                format!("Velocities (atom_style sphere): expected 7 columns (id vx vy vz wx wy wz), found {}", tokens.len()),
            ));
        }
        let f = |m: String| self.line_err(line, format!("Velocities: {m}"));
        let id = integer(VELOCITY_COLUMNS[0], tokens[0]).map_err(f)?;
        let mut v = [0.0; 6];
        for a in 0..6 {
            v[a] = number(VELOCITY_COLUMNS[1 + a], tokens[1 + a]).map_err(f)?;
        }
        self.velocities.push((id, line, DVec3::new(v[0], v[1], v[2]), DVec3::new(v[3], v[4], v[5])));
        Ok(())
    }

    /// An error about the file as a whole.
    fn whole(&self, message: String) -> ImportError {
        ImportError::File { path: self.path.to_path_buf(), message }
    }

    /// Once every line is read: checks the atom count against the header and every grain
    /// against the box, gives the grains their velocities, and builds the grain set.
    fn finish(mut self) -> Result<Imported, ImportError> {
        if !self.seen_atoms {
            return Err(self.whole("no `Atoms` section; is this a LAMMPS data file (read_data)?".into()));
        }
        let Some((n, n_line)) = self.n_atoms else {
            return Err(self.whole("the header has no `N atoms` line".into()));
        };
        if self.grains.len() as u64 != n {
            return Err(self.line_err(n_line, format!("the header declares {n} atoms, the `Atoms` section lists {}", self.grains.len())));
        }
        let (lo, hi) = self.the_box()?;
        self.check_inside(lo, hi)?;
        self.apply_velocities()?;
        assemble(self.path, self.grains, Some(Domain { lo, hi, periodic: [false; 3] }))
    }

    /// The header's box, lower and upper corner (m); each of its three lines is required.
    fn the_box(&self) -> Result<(DVec3, DVec3), ImportError> {
        let mut lo = DVec3::ZERO;
        let mut hi = DVec3::ZERO;
        for a in 0..3 {
            let Some((l, h)) = self.bounds[a] else {
                return Err(self.whole(format!("the header has no `{0}lo {0}hi` line (the box)", AXES[a])));
            };
            lo[a] = l;
            hi[a] = h;
        }
        Ok((lo, hi))
    }

    /// Refuses a grain whose centre lies outside the box `lo`..`hi` (m), to a tolerance
    /// of 1e-9 of the box's longest side.
    fn check_inside(&self, lo: DVec3, hi: DVec3) -> Result<(), ImportError> {
        let tol = 1e-9 * (hi - lo).max_element();
        for g in &self.grains {
            for a in 0..3 {
                if g.position[a] < lo[a] - tol || g.position[a] > hi[a] + tol {
                    return Err(self.line_err(
                        g.line,
                        format!(
                            "Atoms: column `{}`: {} m is outside the box [{}, {}] m of the header",
                            AXES[a], g.position[a], lo[a], hi[a]
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Gives each grain the velocity and angular velocity of its `Velocities` row; an id
    /// with no atom, or an atom given twice, is refused.
    fn apply_velocities(&mut self) -> Result<(), ImportError> {
        if self.velocities.is_empty() {
            return Ok(());
        }
        let index: HashMap<u64, usize> = self.grains.iter().enumerate().map(|(k, g)| (g.id.unwrap_or(0), k)).collect();
        let mut set = vec![0usize; self.grains.len()];
        for (id, line, v, w) in std::mem::take(&mut self.velocities) {
            let Some(&k) = index.get(&id) else {
                return Err(self.line_err(line, format!("Velocities: column `id`: no atom {id} in the `Atoms` section")));
            };
            if set[k] != 0 {
                return Err(self.line_err(line, format!("Velocities: atom {id} is given twice (lines {} and {line})", set[k])));
            }
            set[k] = line;
            self.grains[k].velocity = v;
            self.grains[k].angular_velocity = w;
        }
        Ok(())
    }
}

/// Whether a line of words only could be a header keyword written without its number.
fn is_header_words(tokens: &[&str]) -> bool {
    matches!(tokens.last(), Some(&"atoms") | Some(&"types") | Some(&"xhi") | Some(&"yhi") | Some(&"zhi"))
}

/// Reads a header line (`N atoms`, `N atom types`, `lo hi` of an axis, m) into the
/// counts and the box; a triclinic box or a molecular style's count is refused.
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
