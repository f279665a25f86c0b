//! Grains from and to other DEM codes: LAMMPS / LIGGGHTS data files (`atom_style sphere`)
//! and CSV tables.
//!
//! - Reading: [`lammps_data::read`] and [`csv::read`] turn a file into an [`Imported`]
//!   set of grains (and, for a data file, its box). They back the scenario's grain
//!   sources [`GrainSource::LammpsData`](crate::scenario::GrainSource::LammpsData) and
//!   [`GrainSource::Csv`](crate::scenario::GrainSource::Csv). Every error names the file,
//!   the line and the column ("grains.csv:17: column `radius`: `abc` is not a number");
//!   no input makes them panic. Files are read line by line and at most
//!   [`MAX_IMPORT_BYTES`] of them (a line at most [`MAX_LINE_BYTES`]), so `/dev/zero` or
//!   a never-ending pipe is refused, not read until memory runs out.
//! - Writing: [`write_lammps_data`] and [`write_csv`] write a [`World`]'s grains so that
//!   reading them back gives the same grains bit for bit (positions, radii, masses,
//!   moments of inertia, velocities, angular velocities and the fixed flag; ids in the
//!   same order): every number is written in the shortest decimal form that reads back
//!   to the same `f64`, and the density is the one that gives back the grain's mass
//!   exactly ([`exact_density`]).
//!
//! Units are SI throughout (LAMMPS `units si`): m, kg/m³, m/s, rad/s.
//!
//! What is not carried: the grain `type` is read (and can select fixed grains, see
//! [`ImportSpec::fixed_types`](crate::scenario::ImportSpec::fixed_types)) but esker's
//! grains have no type, so an export writes type 1 for free and type 2 for fixed grains.
//! Image flags of a data file are read and ignored (positions are taken as written).

pub mod csv;
pub mod lammps_data;

use std::io::{BufRead, Read, Write};
use std::path::{Path, PathBuf};

use glam::DVec3;

use crate::geometry::Domain;
use crate::grains::{GrainFlags, GrainSet};
use crate::plugin::World;
use crate::scenario::{GrainSource, ImportSpec};

/// The largest grain file esker imports, bytes: 1 GiB, about ten million grains of a
/// LAMMPS data file (a grain takes about 100 bytes with its velocities).
pub const MAX_IMPORT_BYTES: u64 = 1 << 30;

/// The longest line of a grain file, bytes (a grain's line is under 300).
pub const MAX_LINE_BYTES: usize = 1 << 16;

/// Why a grain file cannot be imported.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    /// The file could not be opened or read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// Something about the whole file (too large, a folder, no `Atoms` section, a count
    /// that does not match).
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A line of the file, with the column where one is to blame.
    #[error("{path}:{line}: {message}")]
    Line {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong (names the column or section).
        message: String,
    },
}

/// Grains read from a file, in the order they are given to the scene (by id where the
/// file has ids).
#[derive(Debug, Clone, Default)]
pub struct Imported {
    /// The grains (ids 0, 1, 2, ... in this order).
    pub grains: GrainSet,
    /// The box the file declares (LAMMPS `xlo xhi` ...), all axes non-periodic; None for
    /// a CSV table.
    pub domain: Option<Domain>,
    /// The 1-based line of each grain in the file, for messages.
    pub lines: Vec<usize>,
    /// The type of each grain as the file gives it (1 where it gives none).
    pub types: Vec<u32>,
}

/// Reads the grains of an imported source ([`GrainSource::LammpsData`] or
/// [`GrainSource::Csv`]; None for any other source), the path taken relative to `dir`
/// (the scenario's folder). When `domain` is given (the scenario's box), every grain
/// centre must lie inside it along its non-periodic axes; the error names the grain's
/// line.
pub fn import(source: &GrainSource, dir: &Path, domain: Option<&Domain>) -> Option<Result<Imported, ImportError>> {
    type Reader = fn(&Path, &ImportSpec) -> Result<Imported, ImportError>;
    let (spec, read): (&ImportSpec, Reader) = match source {
        GrainSource::LammpsData(spec) => (spec, |p, s| lammps_data::read(p, &s.fixed_types)),
        GrainSource::Csv(spec) => (spec, |p, s| csv::read(p, s.density, &s.fixed_types)),
        _ => return None,
    };
    let path = dir.join(&spec.file);
    Some(read(&path, spec).and_then(|imported| {
        if let Some(d) = domain {
            check_inside(&path, &imported, d)?;
        }
        Ok(imported)
    }))
}

/// Refuses a grain whose centre lies outside the box along a non-periodic axis.
fn check_inside(path: &Path, imported: &Imported, d: &Domain) -> Result<(), ImportError> {
    let g = &imported.grains;
    let tol = 1e-9 * d.size().max_element();
    for k in 0..g.len() {
        for a in 0..3 {
            let x = g.position[k][a];
            if !d.periodic[a] && (x < d.lo[a] - tol || x > d.hi[a] + tol) {
                return Err(ImportError::Line {
                    path: path.to_path_buf(),
                    line: imported.lines[k],
                    message: format!(
                        "column `{}`: the grain's centre at {x} m is outside the scenario's `domain` [{}, {}] m along {}",
                        ["x", "y", "z"][a],
                        d.lo[a],
                        d.hi[a],
                        ["x", "y", "z"][a]
                    ),
                });
            }
        }
    }
    Ok(())
}

/// The bytes of an imported grain file, at most [`MAX_IMPORT_BYTES`] (for the run's
/// key: a changed file changes the key). None when it cannot be read.
pub fn file_bytes(path: &Path) -> Option<Vec<u8>> {
    let file = std::fs::File::open(path).ok()?;
    let mut bytes = Vec::new();
    file.take(MAX_IMPORT_BYTES).read_to_end(&mut bytes).ok()?;
    Some(bytes)
}

/// An upper bound on the grains of an imported file without parsing it: its number of
/// lines (counted in a bounded read; 0 when it cannot be read).
pub fn line_count(path: &Path) -> u64 {
    let Ok(file) = std::fs::File::open(path) else { return 0 };
    let mut reader = std::io::BufReader::new(file.take(MAX_IMPORT_BYTES));
    let mut lines = 0u64;
    loop {
        let buf = match reader.fill_buf() {
            Ok(b) if !b.is_empty() => b,
            _ => return lines,
        };
        lines += buf.iter().filter(|&&b| b == b'\n').count() as u64;
        let n = buf.len();
        reader.consume(n);
    }
}

/// One grain as read, before it is put into a [`GrainSet`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct RawGrain {
    pub id: Option<u64>,
    pub kind: u32,
    pub radius: f64,
    pub density: f64,
    pub position: DVec3,
    pub velocity: DVec3,
    pub angular_velocity: DVec3,
    pub fixed: bool,
    pub line: usize,
}

/// Builds the grain set: by id when every grain has one (duplicates refused), else in
/// file order.
pub(crate) fn assemble(path: &Path, mut raw: Vec<RawGrain>, domain: Option<Domain>) -> Result<Imported, ImportError> {
    if raw.is_empty() {
        return Err(ImportError::File { path: path.to_path_buf(), message: "no grains in the file".into() });
    }
    if raw.iter().all(|g| g.id.is_some()) {
        raw.sort_by_key(|g| g.id);
        for w in raw.windows(2) {
            if w[0].id == w[1].id {
                return Err(ImportError::Line {
                    path: path.to_path_buf(),
                    line: w[1].line.max(w[0].line),
                    message: format!(
                        "grain id {} is used twice (lines {} and {})",
                        w[0].id.unwrap_or(0),
                        w[0].line.min(w[1].line),
                        w[0].line.max(w[1].line)
                    ),
                });
            }
        }
    }
    let mut out = Imported { domain, ..Default::default() };
    for r in &raw {
        let g = &mut out.grains;
        let k = g.push(r.position, r.radius, r.density);
        g.velocity[k] = r.velocity;
        g.angular_velocity[k] = r.angular_velocity;
        if r.fixed {
            g.flags[k] = GrainFlags(GrainFlags::FIXED | GrainFlags::NO_ROTATION);
        }
        out.lines.push(r.line);
        out.types.push(r.kind);
    }
    Ok(out)
}

/// Reads a grain file line by line, at most [`MAX_IMPORT_BYTES`]; calls `each` with the
/// 1-based line number and the line (without its end of line).
pub(crate) fn for_each_line(
    path: &Path,
    mut each: impl FnMut(usize, &str) -> Result<(), ImportError>,
) -> Result<(), ImportError> {
    let io = |source| ImportError::Io { path: path.to_path_buf(), source };
    let whole = |message: String| ImportError::File { path: path.to_path_buf(), message };
    let at = |line: usize, message: String| ImportError::Line { path: path.to_path_buf(), line, message };
    let mut reader = open_bounded(path)?;
    let mut buf = Vec::new();
    let mut total = 0u64;
    let mut line = 0usize;
    loop {
        buf.clear();
        let n = (&mut reader).take(MAX_LINE_BYTES as u64 + 1).read_until(b'\n', &mut buf).map_err(io)?;
        if n == 0 {
            return Ok(());
        }
        line += 1;
        total += n as u64;
        if total > MAX_IMPORT_BYTES {
            return Err(whole(too_large(total)));
        }
        if buf.len() > MAX_LINE_BYTES {
            return Err(at(line, long_line()));
        }
        let text = std::str::from_utf8(&buf).map_err(|e| at(line, not_utf8(e.valid_up_to() + 1)))?;
        each(line, text.trim_end_matches(['\n', '\r']))?;
    }
}

/// A grain file opened for reading at most [`MAX_IMPORT_BYTES`] + 1 bytes (one more, to
/// tell a file that is too large); a folder, and a file known to be larger, are refused.
fn open_bounded(path: &Path) -> Result<std::io::BufReader<std::io::Take<std::fs::File>>, ImportError> {
    let whole = |message: String| ImportError::File { path: path.to_path_buf(), message };
    let file = std::fs::File::open(path).map_err(|source| ImportError::Io { path: path.to_path_buf(), source })?;
    if let Ok(meta) = file.metadata() {
        if meta.is_dir() {
            return Err(whole("it is a folder, not a grain file".into()));
        }
        if meta.is_file() && meta.len() > MAX_IMPORT_BYTES {
            return Err(whole(too_large(meta.len())));
        }
    }
    Ok(std::io::BufReader::new(file.take(MAX_IMPORT_BYTES + 1)))
}

fn too_large(len: u64) -> String {
    format!("more than {} MiB (the limit of a grain file, {:.1} MiB read); is it a grain file?", MAX_IMPORT_BYTES >> 20, len as f64 / (1u64 << 20) as f64)
}

/// The message for a line longer than [`MAX_LINE_BYTES`].
fn long_line() -> String {
    format!("a line longer than {} kB; is this a grain file?", MAX_LINE_BYTES >> 10)
}

/// The message for a line that is not UTF-8 from its 1-based byte `byte` on.
fn not_utf8(byte: usize) -> String {
    format!("not UTF-8 text (byte {byte} of the line)")
}

/// Parses a finite number of a column; the message names the column.
pub(crate) fn number(column: &str, text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(x) if x.is_finite() => Ok(x),
        Ok(x) => Err(format!("column `{column}`: `{}` is not a finite number ({x})", text.trim())),
        Err(_) => Err(format!("column `{column}`: `{}` is not a number", text.trim())),
    }
}

/// Parses a positive number of a column (radius, diameter, density).
pub(crate) fn positive(column: &str, text: &str, unit: &str) -> Result<f64, String> {
    let x = number(column, text)?;
    if x > 0.0 {
        Ok(x)
    } else {
        Err(format!("column `{column}`: {x} {unit} must be positive"))
    }
}

/// Parses a non-negative integer of a column (id, type).
pub(crate) fn integer(column: &str, text: &str) -> Result<u64, String> {
    text.trim().parse::<u64>().map_err(|_| format!("column `{column}`: `{}` is not a whole number ≥ 0", text.trim()))
}

/// The density, kg/m³, that gives back a grain's mass exactly through
/// [`GrainSet::push`] (mass = ρ · 4/3 · π · r³ in that order of operations), in the
/// shortest decimal form that does: a grain made with ρ = 2600 gives 2600. Falls back to
/// mass / volume when no nearby value does (a mass not made from a density).
pub fn exact_density(mass: f64, radius: f64) -> f64 {
    let mass_of = |rho: f64| rho * 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3);
    let guess = mass / (4.0 / 3.0 * std::f64::consts::PI * radius.powi(3));
    if !guess.is_finite() {
        return guess;
    }
    for digits in 0..17 {
        if let Ok(c) = format!("{guess:.digits$e}").parse::<f64>() {
            if mass_of(c) == mass {
                return c;
            }
        }
    }
    let (mut up, mut down) = (guess, guess);
    for _ in 0..8 {
        if mass_of(up) == mass {
            return up;
        }
        if mass_of(down) == mass {
            return down;
        }
        up = up.next_up();
        down = down.next_down();
    }
    guess
}

/// A number in the shortest form that reads back to the same bits: plain decimals for
/// ordinary magnitudes, exponent form for very small and very large ones.
pub fn fmt_exact(x: f64) -> String {
    let a = x.abs();
    if x == 0.0 || (1e-4..1e15).contains(&a) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

/// Contacts per grain in a world's state, counted from the positions: grain pairs that
/// overlap (centre distance below the sum of the radii, the minimum image across periodic
/// axes, as the contact law counts them) and walls of `world.walls` that a grain
/// overlaps. Counts the geometry of the saved state; it does not need the kernel's
/// pair list.
pub fn contact_counts(world: &World) -> Vec<u32> {
    let g = &world.grains;
    let d = &world.domain;
    let n = g.len();
    let mut count = vec![0u32; n];
    if n == 0 {
        return count;
    }
    let r_max = g.radius.iter().cloned().fold(0.0, f64::max);
    let cell = (2.0 * r_max).max(1e-300);
    let size = d.size();
    // At most ~n cells in all, so a few grains in a large box allocate little.
    let mut dims = [1i64; 3];
    for a in 0..3 {
        let c = (size[a] / cell).floor();
        dims[a] = if c.is_finite() && c >= 1.0 { c.min(1048576.0) as i64 } else { 1 };
    }
    while (dims[0] as u128) * (dims[1] as u128) * (dims[2] as u128) > 4 * n as u128 + 64 {
        let a = (0..3).max_by_key(|&a| dims[a]).unwrap_or(0);
        dims[a] = (dims[a] / 2).max(1);
    }
    let cell_of = |x: DVec3| -> [i64; 3] {
        let x = d.wrap(x);
        let mut c = [0i64; 3];
        for a in 0..3 {
            let f = ((x[a] - d.lo[a]) / size[a] * dims[a] as f64).floor();
            c[a] = if f.is_finite() { (f as i64).clamp(0, dims[a] - 1) } else { 0 };
        }
        c
    };
    let index = |c: [i64; 3]| ((c[2] * dims[1] + c[1]) * dims[0] + c[0]) as usize;
    let mut cells: Vec<Vec<u32>> = vec![Vec::new(); (dims[0] * dims[1] * dims[2]) as usize];
    for i in 0..n {
        cells[index(cell_of(g.position[i]))].push(i as u32);
    }
    let mut near: Vec<usize> = Vec::with_capacity(27);
    for i in 0..n {
        let c = cell_of(g.position[i]);
        near.clear();
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let mut m = [c[0] + dx, c[1] + dy, c[2] + dz];
                    let mut inside = true;
                    for a in 0..3 {
                        if d.periodic[a] {
                            m[a] = m[a].rem_euclid(dims[a]);
                        } else if m[a] < 0 || m[a] >= dims[a] {
                            inside = false;
                        }
                    }
                    if inside {
                        near.push(index(m));
                    }
                }
            }
        }
        near.sort_unstable();
        near.dedup();
        for &k in &near {
            for &j in &cells[k] {
                let j = j as usize;
                if j <= i {
                    continue;
                }
                let sep = d.min_image(g.position[j] - g.position[i]);
                let reach = g.radius[i] + g.radius[j];
                if sep.length_squared() < reach * reach {
                    count[i] += 1;
                    count[j] += 1;
                }
            }
        }
        for w in &world.walls.walls {
            if w.distance(g.position[i]) < g.radius[i] {
                count[i] += 1;
            }
        }
    }
    count
}

/// The LAMMPS type esker writes for a grain: 1 free, 2 fixed.
fn lammps_type(flags: GrainFlags) -> u32 {
    if flags.has(GrainFlags::FIXED) {
        2
    } else {
        1
    }
}

/// Grain indices in id order (the order a reader gives them back).
fn by_id(g: &GrainSet) -> Vec<usize> {
    let mut order: Vec<usize> = (0..g.len()).collect();
    order.sort_by_key(|&k| g.id[k]);
    order
}

/// Writes the grains of `world` as a LAMMPS data file (`read_data`, `atom_style
/// sphere`: `Atoms # sphere` with id type diameter density x y z, and `Velocities` with
/// v and ω), SI units. Ids are esker's ids + 1; type 1 is a free grain, type 2 a fixed
/// one (`group frozen type 2` + `fix freeze` in LAMMPS; esker reads them back as fixed
/// with `fixed_types: [2]`). The box is the world's; which axes are periodic is said in
/// the title line (`boundary` belongs to the LAMMPS input script). `origin` names where
/// the grains come from, for the title line.
pub fn write_lammps_data(world: &World, origin: &str, w: &mut impl Write) -> std::io::Result<()> {
    let g = &world.grains;
    let d = &world.domain;
    let p = |a: usize| if d.periodic[a] { "p" } else { "f" };
    let origin = origin.replace(['\n', '\r'], " ");
    writeln!(
        w,
        "LAMMPS data file (atom_style sphere, units si) written by esker export from {origin}; esker's box is periodic as `boundary {} {} {}`\n",
        p(0),
        p(1),
        p(2)
    )?;
    let types = if g.flags.iter().any(|f| f.has(GrainFlags::FIXED)) { 2 } else { 1 };
    writeln!(w, "{} atoms\n{types} atom types\n", g.len())?;
    for (a, name) in ["x", "y", "z"].iter().enumerate() {
        writeln!(w, "{} {} {name}lo {name}hi", fmt_exact(d.lo[a]), fmt_exact(d.hi[a]))?;
    }
    writeln!(w, "\nAtoms # sphere\n")?;
    let order = by_id(g);
    for &k in &order {
        let x = g.position[k];
        writeln!(
            w,
            "{} {} {} {} {} {} {}",
            g.id[k] as u64 + 1,
            lammps_type(g.flags[k]),
            fmt_exact(2.0 * g.radius[k]),
            fmt_exact(exact_density(g.mass[k], g.radius[k])),
            fmt_exact(x.x),
            fmt_exact(x.y),
            fmt_exact(x.z)
        )?;
    }
    writeln!(w, "\nVelocities\n")?;
    for &k in &order {
        let (v, o) = (g.velocity[k], g.angular_velocity[k]);
        writeln!(
            w,
            "{} {} {} {} {} {} {}",
            g.id[k] as u64 + 1,
            fmt_exact(v.x),
            fmt_exact(v.y),
            fmt_exact(v.z),
            fmt_exact(o.x),
            fmt_exact(o.y),
            fmt_exact(o.z)
        )?;
    }
    Ok(())
}

/// The columns [`write_csv`] writes, in order.
pub const CSV_COLUMNS: [&str; 17] = [
    "id", "type", "x", "y", "z", "radius", "density", "vx", "vy", "vz", "wx", "wy", "wz", "fixed", "contacts",
    "normal_force_sum", "contact_pressure",
];

/// Writes the grains of `world` as a CSV table with a header ([`CSV_COLUMNS`]), one row
/// per grain in id order: id (esker's), type (1 free, 2 fixed), centre x y z (m),
/// radius (m), density (kg/m³, exact: see [`exact_density`]), velocity vx vy vz (m/s),
/// angular velocity wx wy wz (rad/s), fixed (1: the grain never moves), contacts (grains
/// and walls it overlaps, [`contact_counts`]), normal_force_sum (N, the sum of its
/// contact normal forces in the last sampled step, as saved) and contact_pressure
/// (normal_force_sum over the grain's surface 4πr², Pa). Reading it back as a `Csv`
/// source gives the same grains bit for bit; the last three columns are output only.
pub fn write_csv(world: &World, w: &mut impl Write) -> std::io::Result<()> {
    let g = &world.grains;
    let contacts = contact_counts(world);
    writeln!(w, "{}", CSV_COLUMNS.join(","))?;
    for k in by_id(g) {
        let (x, v, o) = (g.position[k], g.velocity[k], g.angular_velocity[k]);
        let r = g.radius[k];
        let nf = g.normal_force_sum.get(k).copied().unwrap_or(0.0);
        let cols = [
            g.id[k].to_string(),
            lammps_type(g.flags[k]).to_string(),
            fmt_exact(x.x),
            fmt_exact(x.y),
            fmt_exact(x.z),
            fmt_exact(r),
            fmt_exact(exact_density(g.mass[k], r)),
            fmt_exact(v.x),
            fmt_exact(v.y),
            fmt_exact(v.z),
            fmt_exact(o.x),
            fmt_exact(o.y),
            fmt_exact(o.z),
            (g.flags[k].has(GrainFlags::FIXED) as u8).to_string(),
            contacts[k].to_string(),
            fmt_exact(nf),
            fmt_exact(nf / (4.0 * std::f64::consts::PI * r * r)),
        ];
        writeln!(w, "{}", cols.join(","))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_density_gives_back_the_mass_and_the_round_value() {
        let mut g = GrainSet::new();
        let mut rng = crate::rng::Rng::new(3);
        for _ in 0..2000 {
            let r = rng.range(0.004, 0.013);
            let rho = rng.range(1000.0, 3000.0);
            g.push(DVec3::ZERO, r, 2600.0);
            g.push(DVec3::ZERO, r, rho);
        }
        for k in 0..g.len() {
            let rho = exact_density(g.mass[k], g.radius[k]);
            let mut h = GrainSet::new();
            h.push(DVec3::ZERO, g.radius[k], rho);
            assert_eq!(h.mass[0].to_bits(), g.mass[k].to_bits(), "grain {k}");
            assert_eq!(h.inertia[0].to_bits(), g.inertia[k].to_bits(), "grain {k}");
            if k % 2 == 0 {
                assert_eq!(rho, 2600.0);
            }
        }
    }

    #[test]
    fn numbers_are_written_to_read_back_exactly() {
        for x in [0.0, -0.0, 1.0 / 3.0, 2600.0, 1e-300, -7.25e-9, 1.7976931348623157e308, 0.012, 123456789.123] {
            let back: f64 = fmt_exact(x).parse().unwrap();
            assert_eq!(back.to_bits(), x.to_bits(), "{x} as {}", fmt_exact(x));
        }
        assert_eq!(fmt_exact(2600.0), "2600");
        assert_eq!(fmt_exact(0.012), "0.012");
    }

    #[test]
    fn contacts_are_counted_across_periodic_faces_and_walls() {
        let mut g = GrainSet::new();
        g.push(DVec3::new(0.005, 0.5, 0.5), 0.01, 2600.0); // touches 1 across x and the wall
        g.push(DVec3::new(0.99, 0.5, 0.5), 0.01, 2600.0);
        g.push(DVec3::new(0.5, 0.5, 0.5), 0.01, 2600.0); // alone
        g.push(DVec3::new(0.5, 0.5, 0.519), 0.01, 2600.0); // touches 2
        let domain = Domain { lo: DVec3::ZERO, hi: DVec3::ONE, periodic: [true, false, false] };
        let mut world = World { grains: g, domain, ..Default::default() };
        assert_eq!(contact_counts(&world), vec![1, 1, 1, 1]);
        world.walls.add(crate::geometry::Wall::fixed("y-", DVec3::Y, DVec3::new(0.0, 0.495, 0.0), 1.0));
        assert_eq!(contact_counts(&world), vec![2, 2, 2, 2]);
        world.domain.periodic[0] = false;
        assert_eq!(contact_counts(&world), vec![1, 1, 2, 2]);
    }
}
