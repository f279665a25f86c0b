//! `esker export`: a run's final state (or any checkpoint or shipped packing) as a LAMMPS
//! data file or a CSV table, so a scene can be continued or compared in another code.
//! Reading the file back as a `LammpsData` or `Csv` grain source gives the same grains bit
//! for bit (the writers are `esker_core::interop`'s).

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context};

use crate::CmdResult;

/// Output formats of `esker export`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ExportFormat {
    /// LAMMPS `read_data` file, `atom_style sphere` (id type diameter density x y z;
    /// type 1 free, 2 fixed), with a Velocities section (v and ω), SI units.
    LammpsData,
    /// CSV with a header: id, type, x, y, z, radius, density, vx, vy, vz, wx, wy, wz,
    /// fixed, contacts, normal_force_sum, contact_pressure (see
    /// `esker_core::interop::write_csv`).
    Csv,
}

/// The file to read: a run folder's `restart.esk`, or the file itself.
pub(crate) fn source_file(source: &Path) -> PathBuf {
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
    let world = esker_core::prepare::load_world(&bytes).map_err(|e| anyhow!("{}: {e}", file.display()))?;
    let g = &world.grains;
    if g.is_empty() {
        bail!("{}: no grains to export", file.display());
    }
    let tmp = out.with_extension("tmp");
    {
        let f = std::fs::File::create(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
        let mut w = std::io::BufWriter::new(f);
        let written = match format {
            ExportFormat::LammpsData => esker_core::interop::write_lammps_data(&world, &file.display().to_string(), &mut w),
            ExportFormat::Csv => esker_core::interop::write_csv(&world, &mut w),
        };
        if let Err(e) = written.and_then(|()| w.flush()) {
            drop(w);
            let _ = std::fs::remove_file(&tmp);
            return Err(anyhow!("cannot write {}: {e}", tmp.display()));
        }
    }
    std::fs::rename(&tmp, out).with_context(|| format!("cannot move {} to {}", tmp.display(), out.display()))?;
    eprintln!("esker export: {} grains from {} to {}", g.len(), file.display(), out.display());
    Ok(0)
}
