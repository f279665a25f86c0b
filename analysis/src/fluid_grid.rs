//! Fluid grids read back: the darcy module's cells as it writes them at every field frame
//! (`RUN_DIR/snapshots/fluid_NNNNN.vti`, a VTK ImageData with one value per cell, x
//! fastest; see `esker_core::vtk::write_image` and docs/darcy.md), for the pressure field
//! under the fluid-force arrows of the paper's Fig 10 (`esker render --background`).
//!
//! Both formats esker has written are read (binary appended raw, and the ASCII of earlier
//! versions), through `esker_core::vtk::read_arrays`. Anything else (not an ImageData, no
//! extent or spacing, an array whose length is not the number of cells) is an error
//! naming the file, and the field.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use esker_core::vtk::{attribute, read_arrays, split_appended};

use crate::frames::PointArray;

/// A fluid grid frame: the cells' geometry and their cell-data arrays.
#[derive(Debug, Clone, PartialEq)]
pub struct FluidGrid {
    /// The file it was read from (for messages).
    pub path: PathBuf,
    /// Cells along x, y, z.
    pub cells: [usize; 3],
    /// The grid's lower corner, m.
    pub origin: [f64; 3],
    /// Cell size along x, y, z, m (z: the current cell height; the grid follows the ice
    /// wall).
    pub spacing: [f64; 3],
    /// The cell-data arrays, in file order (one tuple per cell, x fastest).
    pub arrays: Vec<PointArray>,
}

/// One cell of an x-z slice of a grid: its x and z extent (m) and a value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SliceCell {
    /// Left and right edge, m.
    pub x: (f64, f64),
    /// Bottom and top edge, m.
    pub z: (f64, f64),
    /// The value (the mean over the cells along y).
    pub value: f64,
}

impl FluidGrid {
    /// Number of cells.
    pub fn len(&self) -> usize {
        self.cells.iter().product()
    }

    /// Whether the grid has no cells.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The names of the cell fields.
    pub fn fields(&self) -> Vec<&str> {
        self.arrays.iter().map(|a| a.name.as_str()).collect()
    }

    /// The cell array `name`; an error names the file and lists the fields it has.
    pub fn array(&self, name: &str) -> Result<&PointArray> {
        self.arrays
            .iter()
            .find(|a| a.name == name)
            .ok_or_else(|| anyhow!("{}: no cell field `{name}`; fields: {}", self.path.display(), self.fields().join(", ")))
    }

    /// The x-z slice of field `name` seen along y: one cell per (i, k), its value the
    /// mean over j (a vector field: the mean of its length), x fastest.
    pub fn xz_mean(&self, name: &str) -> Result<Vec<SliceCell>> {
        let a = self.array(name)?;
        let [nx, ny, nz] = self.cells;
        let c = a.components;
        let value = |i: usize, j: usize, k: usize| {
            let at = (i + nx * (j + ny * k)) * c;
            let v = &a.values[at..at + c];
            if c == 1 {
                v[0]
            } else {
                v.iter().map(|x| x * x).sum::<f64>().sqrt()
            }
        };
        let (o, h) = (self.origin, self.spacing);
        let mut out = Vec::with_capacity(nx * nz);
        for k in 0..nz {
            for i in 0..nx {
                let mean = (0..ny).map(|j| value(i, j, k)).sum::<f64>() / ny.max(1) as f64;
                out.push(SliceCell {
                    x: (o[0] + i as f64 * h[0], o[0] + (i + 1) as f64 * h[0]),
                    z: (o[2] + k as f64 * h[2], o[2] + (k + 1) as f64 * h[2]),
                    value: mean,
                });
            }
        }
        Ok(out)
    }
}

/// Three numbers of an attribute (`Origin="0 0 0"`), or an error naming the file.
fn three<T: std::str::FromStr>(path: &Path, tag: &str, name: &str) -> Result<Vec<T>> {
    let text = attribute(tag, name).ok_or_else(|| anyhow!("{}: <ImageData> without {name}", path.display()))?;
    let v: Vec<T> = text.split_whitespace().map(|t| t.parse()).collect::<std::result::Result<_, _>>().map_err(|_| {
        anyhow!("{}: <ImageData> {name} `{text}` is not a list of numbers", path.display())
    })?;
    Ok(v)
}

/// Parses the bytes of a fluid grid (`path` for messages); see [`read_fluid_grid`].
pub fn parse_fluid_grid(bytes: &[u8], path: &Path) -> Result<FluidGrid> {
    let file = path.display();
    let (xml_end, _) = split_appended(bytes).map_err(|e| anyhow!("{file}: {e}"))?;
    let xml = std::str::from_utf8(&bytes[..xml_end]).map_err(|_| anyhow!("{file}: not text (binary data outside <AppendedData>)"))?;
    if !xml.contains("<VTKFile type=\"ImageData\"") {
        bail!("{file}: not a VTK ImageData (no `<VTKFile type=\"ImageData\"`)");
    }
    let at = xml.find("<ImageData ").ok_or_else(|| anyhow!("{file}: no <ImageData> element"))?;
    let tag = &xml[at..xml[at..].find('>').map_or(xml.len(), |e| at + e)];
    let extent: Vec<i64> = three(path, tag, "WholeExtent")?;
    let origin: Vec<f64> = three(path, tag, "Origin")?;
    let spacing: Vec<f64> = three(path, tag, "Spacing")?;
    if extent.len() != 6 || origin.len() != 3 || spacing.len() != 3 || (0..3).any(|d| extent[2 * d + 1] < extent[2 * d]) {
        bail!("{file}: <ImageData> WholeExtent, Origin or Spacing is malformed");
    }
    let cells = [0, 1, 2].map(|d| (extent[2 * d + 1] - extent[2 * d]) as usize);
    if !bytes.trim_ascii_end().ends_with(b"</VTKFile>") {
        bail!("{file}: ends before </VTKFile> (truncated file?)");
    }
    let n: usize = cells.iter().product();
    let mut arrays = Vec::new();
    for a in read_arrays(bytes).map_err(|e| anyhow!("{file}: {e}"))?.into_iter().filter(|a| a.section == "CellData") {
        if a.components == 0 || a.values.len() != n * a.components {
            bail!("{file}: cell field `{}`: {} values where {} were expected ({n} cells × {})", a.name, a.values.len(), n * a.components, a.components);
        }
        arrays.push(PointArray { name: a.name, components: a.components, values: a.values });
    }
    let spacing = [spacing[0], spacing[1], spacing[2]];
    Ok(FluidGrid { path: path.to_path_buf(), cells, origin: [origin[0], origin[1], origin[2]], spacing, arrays })
}

/// Reads the fluid grid `path`.
pub fn read_fluid_grid(path: &Path) -> Result<FluidGrid> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    parse_fluid_grid(&bytes, path)
}

/// The fluid grid written with grain frame `k` of a run: `RUN_DIR/snapshots/fluid_K.vti`
/// (five digits), or an error saying the run has none (a dry run has no fluid module).
pub fn fluid_frame(run: &Path, k: usize) -> Result<PathBuf> {
    let p = run.join("snapshots").join(format!("fluid_{k:05}.vti"));
    if !p.is_file() {
        bail!("{}: no fluid grid for frame {k} (a run without the darcy module has none)", p.display());
    }
    Ok(p)
}

#[cfg(test)]
mod tests {
    use super::*;
    use esker_core::vtk::{write_image, Array, Attributes, Image};
    use esker_core::DVec3;

    fn grid() -> Vec<u8> {
        let image = Image { cells: [3, 2, 2], origin: DVec3::new(0.0, 0.0, 0.1), spacing: DVec3::new(0.5, 0.25, 0.2) };
        let p: Vec<f64> = (0..12).map(|c| c as f64).collect();
        let g: Vec<DVec3> = (0..12).map(|_| DVec3::new(3.0, 0.0, 4.0)).collect();
        let arrays = [Array::scalar("fluid_pressure", &p), Array::vector("pressure_gradient", &g)];
        let mut buf = Vec::new();
        write_image(&mut buf, &image, &Attributes { scalars: Some("fluid_pressure"), vectors: None, arrays: &arrays }).unwrap();
        buf
    }

    #[test]
    fn a_grid_written_by_esker_reads_back_and_slices_along_y() {
        let p = Path::new("run/snapshots/fluid_00001.vti");
        let g = parse_fluid_grid(&grid(), p).unwrap();
        assert_eq!((g.cells, g.origin, g.spacing, g.len()), ([3, 2, 2], [0.0, 0.0, 0.1], [0.5, 0.25, 0.2], 12));
        assert_eq!(g.fields(), ["fluid_pressure", "pressure_gradient"]);
        let s = g.xz_mean("fluid_pressure").unwrap();
        assert_eq!(s.len(), 6);
        // Cell (i = 1, k = 1): the mean of cells 1 + 3 (1 + 2·1) = 10 and 1 + 3 (0 + 2) = 7.
        assert_eq!(s[4], SliceCell { x: (0.5, 1.0), z: (0.30000000000000004, 0.5), value: 8.5 });
        assert_eq!(g.xz_mean("pressure_gradient").unwrap()[0].value, 5.0);
        let e = g.xz_mean("porosity").unwrap_err().to_string();
        assert_eq!(e, "run/snapshots/fluid_00001.vti: no cell field `porosity`; fields: fluid_pressure, pressure_gradient");
    }

    #[test]
    fn malformed_grids_are_errors_naming_the_file() {
        let p = Path::new("g.vti");
        let good = grid();
        let e = parse_fluid_grid(&good[..good.len() - 40], p).unwrap_err().to_string();
        assert!(e.starts_with("g.vti: ") && e.contains("truncated"), "{e}");
        let text = String::from_utf8_lossy(&good).into_owned();
        let at = text.find("WholeExtent=\"0 3").unwrap() + "WholeExtent=\"0 ".len();
        let mut bad = good.clone();
        bad[at] = b'4';
        let e = parse_fluid_grid(&bad, p).unwrap_err().to_string();
        assert!(e.contains("cell field `fluid_pressure`: 12 values where 16 were expected"), "{e}");
        assert!(parse_fluid_grid(b"<VTKFile type=\"UnstructuredGrid\"></VTKFile>", p).unwrap_err().to_string().contains("not a VTK ImageData"));
        assert!(fluid_frame(Path::new("/nonexistent-run"), 3).unwrap_err().to_string().contains("fluid_00003.vti: no fluid grid for frame 3"));
    }
}
