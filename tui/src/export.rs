//! `esker export`: a run's final state (or any checkpoint or shipped packing) as a LAMMPS
//! data file or a CSV table, so a scene can be continued or compared in another code.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context};

use crate::CmdResult;

/// Output formats of `esker export`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ExportFormat {
    /// LAMMPS `read_data` file, `atom_style sphere` (id type diameter density x y z), with
    /// a Velocities section (v and ω).
    LammpsData,
    /// CSV with a header: id, x, y, z, radius, density, vx, vy, vz, wx, wy, wz, fixed.
    Csv,
}

/// The file to read: a run folder's `restart.esk`, or the file itself.
fn source_file(source: &Path) -> PathBuf {
    if source.is_dir() {
        source.join("restart.esk")
    } else {
        source.to_path_buf()
    }
}

/// Writes the grains of `source` (a run folder, a `restart.esk` or a `.packing`) to
/// `out` in `format`.
pub fn export(source: &Path, format: ExportFormat, out: &Path) -> CmdResult {
    let file = source_file(source);
    let bytes = std::fs::read(&file).with_context(|| format!("cannot read {}", file.display()))?;
    let world = esker_core::build::load_world(&bytes).map_err(|e| anyhow!("{}: {e}", file.display()))?;
    let g = &world.grains;
    if g.is_empty() {
        bail!("{}: no grains to export", file.display());
    }
    let tmp = out.with_extension("tmp");
    {
        let f = std::fs::File::create(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
        let mut w = std::io::BufWriter::new(f);
        let density = |k: usize| g.mass[k] / (4.0 / 3.0 * std::f64::consts::PI * g.radius[k].powi(3));
        match format {
            ExportFormat::LammpsData => {
                let (lo, hi) = (world.domain.lo, world.domain.hi);
                writeln!(w, "LAMMPS data file written by esker export from {}\n", file.display())?;
                writeln!(w, "{} atoms\n1 atom types\n", g.len())?;
                writeln!(w, "{:.17e} {:.17e} xlo xhi", lo.x, hi.x)?;
                writeln!(w, "{:.17e} {:.17e} ylo yhi", lo.y, hi.y)?;
                writeln!(w, "{:.17e} {:.17e} zlo zhi\n", lo.z, hi.z)?;
                writeln!(w, "Atoms # sphere\n")?;
                for k in 0..g.len() {
                    let x = g.position[k];
                    writeln!(w, "{} 1 {:.17e} {:.17e} {:.17e} {:.17e} {:.17e}", g.id[k] + 1, 2.0 * g.radius[k], density(k), x.x, x.y, x.z)?;
                }
                writeln!(w, "\nVelocities\n")?;
                for k in 0..g.len() {
                    let (v, o) = (g.velocity[k], g.angular_velocity[k]);
                    writeln!(w, "{} {:.17e} {:.17e} {:.17e} {:.17e} {:.17e} {:.17e}", g.id[k] + 1, v.x, v.y, v.z, o.x, o.y, o.z)?;
                }
            }
            ExportFormat::Csv => {
                writeln!(w, "id,x,y,z,radius,density,vx,vy,vz,wx,wy,wz,fixed")?;
                for k in 0..g.len() {
                    let (x, v, o) = (g.position[k], g.velocity[k], g.angular_velocity[k]);
                    writeln!(
                        w,
                        "{},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{}",
                        g.id[k],
                        x.x,
                        x.y,
                        x.z,
                        g.radius[k],
                        density(k),
                        v.x,
                        v.y,
                        v.z,
                        o.x,
                        o.y,
                        o.z,
                        g.flags[k].has(esker_core::grains::GrainFlags::FIXED) as u8
                    )?;
                }
            }
        }
        w.flush().with_context(|| format!("cannot write {}", tmp.display()))?;
    }
    std::fs::rename(&tmp, out).with_context(|| format!("cannot move {} to {}", tmp.display(), out.display()))?;
    eprintln!("esker export: {} grains from {} to {}", g.len(), file.display(), out.display());
    Ok(0)
}
