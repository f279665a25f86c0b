//! Field frames read back: the grains' VTK files (`RUN_DIR/snapshots/grains_NNNNN.vtu`,
//! ASCII unstructured-grid points as `esker_core::output::write_vtu_points` writes them)
//! and the ParaView index `series.pvd` that gives each frame its time.
//!
//! The reader knows esker's own layout, not all of VTK: `<Points>` with one Float64
//! array of 3 components, `<PointData>` with named arrays of 1 or 3 components, all
//! `format="ascii"`. The cells (one vertex per point) are skipped. Anything else (a
//! truncated file, a missing field, a count that does not match `NumberOfPoints`, a
//! cell that is not a number, binary data) is an error naming the file, and the line or
//! the field.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};

/// One named point-data array of a frame.
#[derive(Debug, Clone, PartialEq)]
pub struct PointArray {
    /// The array's `Name`.
    pub name: String,
    /// Components per point (1: a scalar, 3: a vector).
    pub components: usize,
    /// The values, point after point (`components` values each).
    pub values: Vec<f64>,
}

/// A grain frame: the points and the point-data arrays that were asked for.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// The file it was read from (for messages).
    pub path: PathBuf,
    /// Grain centres, m.
    pub points: Vec<[f64; 3]>,
    /// The point-data arrays read, in file order.
    pub arrays: Vec<PointArray>,
    /// The names of every point-data array in the file, read or not.
    pub fields: Vec<String>,
}

impl Frame {
    /// Number of points (grains).
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the frame has no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The array `name`; an error names the file and lists the fields it has.
    pub fn array(&self, name: &str) -> Result<&PointArray> {
        self.arrays.iter().find(|a| a.name == name).ok_or_else(|| {
            if self.fields.iter().any(|f| f == name) {
                anyhow!("{}: point field `{name}` was not read", self.path.display())
            } else {
                anyhow!("{}: no point field `{name}`; fields: {}", self.path.display(), self.fields.join(", "))
            }
        })
    }

    /// The scalar array `name` (one value per point).
    pub fn scalar(&self, name: &str) -> Result<&[f64]> {
        let a = self.array(name)?;
        if a.components != 1 {
            bail!("{}: point field `{name}` has {} components, not 1", self.path.display(), a.components);
        }
        Ok(&a.values)
    }

    /// The vector array `name` (three values per point).
    pub fn vector(&self, name: &str) -> Result<Vec<[f64; 3]>> {
        let a = self.array(name)?;
        if a.components != 3 {
            bail!("{}: point field `{name}` has {} components, not 3", self.path.display(), a.components);
        }
        Ok(a.values.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
    }

    /// The grains' radii, m (the `radius` array).
    pub fn radius(&self) -> Result<&[f64]> {
        self.scalar("radius")
    }
}

/// Which point-data arrays to read.
#[derive(Debug, Clone, Copy)]
pub enum Fields<'a> {
    /// Every array in the file.
    All,
    /// Only these; a name the file lacks is an error.
    Only(&'a [&'a str]),
}

/// Reads the frame `path`, with the point-data arrays `fields`.
pub fn read_frame(path: &Path, fields: Fields<'_>) -> Result<Frame> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    parse_frame(&text, path, fields)
}

/// The line (1-based) of byte `offset` of `text`.
fn line_of(text: &str, offset: usize) -> usize {
    text.as_bytes()[..offset.min(text.len())].iter().filter(|&&b| b == b'\n').count() + 1
}

/// The value of attribute `name` in the tag text `tag` (`<DataArray Name="x" ...`).
fn attribute<'t>(tag: &'t str, name: &str) -> Option<&'t str> {
    let key = format!(" {name}=\"");
    let start = tag.find(&key)? + key.len();
    tag[start..].find('"').map(|end| &tag[start..start + end])
}

/// Parses the text of a frame (`path` for messages); see [`read_frame`].
pub fn parse_frame(text: &str, path: &Path, fields: Fields<'_>) -> Result<Frame> {
    let file = path.display();
    let at = |offset: usize| format!("{file}: line {}", line_of(text, offset));
    if !text.contains("<VTKFile type=\"UnstructuredGrid\"") {
        bail!("{file}: not a VTK unstructured grid (no `<VTKFile type=\"UnstructuredGrid\"`)");
    }
    let piece = text.find("<Piece ").ok_or_else(|| anyhow!("{file}: no <Piece> element"))?;
    let piece_tag = &text[piece..text[piece..].find('>').map_or(text.len(), |e| piece + e)];
    let n: usize = attribute(piece_tag, "NumberOfPoints")
        .and_then(|v| v.parse().ok())
        .ok_or_else(|| anyhow!("{}: <Piece> without a NumberOfPoints", at(piece)))?;
    let mut frame = Frame { path: path.to_path_buf(), points: Vec::new(), arrays: Vec::new(), fields: Vec::new() };
    let mut have_points = false;
    let mut section = "";
    let mut cursor = piece;
    while let Some(lt) = text[cursor..].find('<').map(|k| cursor + k) {
        let gt = text[lt..].find('>').map(|k| lt + k).ok_or_else(|| anyhow!("{}: unclosed tag (truncated file?)", at(lt)))?;
        let tag = &text[lt..gt];
        cursor = gt + 1;
        if let Some(name) = ["Points", "Cells", "PointData", "CellData"].iter().find(|s| {
            tag.strip_prefix('<').and_then(|t| t.strip_prefix(**s)).is_some_and(|r| r.is_empty() || r.starts_with(' '))
        }) {
            section = name;
            continue;
        }
        if tag.starts_with("</") && !tag.starts_with("</DataArray") {
            section = "";
            continue;
        }
        if !tag.starts_with("<DataArray") {
            continue;
        }
        let close = text[cursor..]
            .find("</DataArray>")
            .map(|k| cursor + k)
            .ok_or_else(|| anyhow!("{}: a DataArray is not closed (truncated file?)", at(lt)))?;
        let body = (cursor, &text[cursor..close]);
        cursor = close + "</DataArray>".len();
        let name = attribute(tag, "Name").unwrap_or("");
        let components: usize = match attribute(tag, "NumberOfComponents") {
            None => 1,
            Some(c) => c.parse().map_err(|_| anyhow!("{}: DataArray `{name}`: NumberOfComponents `{c}`", at(lt)))?,
        };
        let wanted = match section {
            "Points" => true,
            "PointData" => {
                frame.fields.push(name.to_string());
                match fields {
                    Fields::All => true,
                    Fields::Only(names) => names.contains(&name),
                }
            }
            _ => false,
        };
        if !wanted {
            continue;
        }
        let label = if section == "Points" { "the points".to_string() } else { format!("field `{name}`") };
        if let Some(f) = attribute(tag, "format").filter(|f| *f != "ascii") {
            bail!("{}: {label}: format `{f}` is not read (only ascii, as esker writes it)", at(lt));
        }
        if section == "Points" && components != 3 {
            bail!("{}: the points have {components} components, not 3", at(lt));
        }
        let expected = n
            .checked_mul(components)
            .filter(|_| components > 0)
            .ok_or_else(|| anyhow!("{}: {label}: {components} components of {n} points", at(lt)))?;
        let values = parse_values(text, body, expected).map_err(|e| anyhow!("{file}: {label}: {e}"))?;
        if section == "Points" {
            frame.points = values.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
            have_points = true;
        } else {
            frame.arrays.push(PointArray { name: name.to_string(), components, values });
        }
    }
    if !text.trim_end().ends_with("</VTKFile>") {
        bail!("{file}: ends before </VTKFile> (truncated file?)");
    }
    if !have_points {
        bail!("{file}: no <Points> array");
    }
    if let Fields::Only(names) = fields {
        for want in names {
            if !frame.fields.iter().any(|f| f == want) {
                bail!("{file}: no point field `{want}`; fields: {}", frame.fields.join(", "));
            }
        }
    }
    Ok(frame)
}

/// The `expected` numbers of a DataArray's text `body` (its byte offset in `text`).
fn parse_values(text: &str, (offset, body): (usize, &str), expected: usize) -> Result<Vec<f64>> {
    // A number takes two bytes at least: an absurd NumberOfPoints allocates nothing.
    let mut values = Vec::with_capacity(expected.min(body.len() / 2 + 1));
    for token in body.split_ascii_whitespace() {
        let v = token.parse::<f64>().map_err(|_| {
            let pos = offset + (token.as_ptr() as usize - body.as_ptr() as usize);
            anyhow!("line {}: `{token}` is not a number", line_of(text, pos))
        })?;
        values.push(v);
    }
    if values.len() != expected {
        bail!("line {}: {} values where {expected} were expected (NumberOfPoints × components)", line_of(text, offset), values.len());
    }
    Ok(values)
}

/// The grain frames of a run folder, `(frame number, file)` in frame order:
/// `RUN_DIR/snapshots/grains_NNNNN.vtu`. An error when there is no such folder or frame.
pub fn grain_frames(run: &Path) -> Result<Vec<(usize, PathBuf)>> {
    let dir = run.join("snapshots");
    let entries = std::fs::read_dir(&dir).with_context(|| format!("cannot read {} (no frames: was output.fields_interval set?)", dir.display()))?;
    let mut frames: Vec<(usize, PathBuf)> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter_map(|p| {
            let name = p.file_name()?.to_str()?;
            let k = name.strip_prefix("grains_")?.strip_suffix(".vtu")?.parse().ok()?;
            Some((k, p))
        })
        .collect();
    if frames.is_empty() {
        bail!("{}: no grain frames (grains_NNNNN.vtu)", dir.display());
    }
    frames.sort();
    Ok(frames)
}

/// The time of each file in a run's `series.pvd`, `(time, file relative to the run)`;
/// an empty list when the run has no index.
pub fn frame_times(run: &Path) -> Vec<(f64, PathBuf)> {
    let text = std::fs::read_to_string(run.join("series.pvd")).unwrap_or_default();
    text.lines()
        .filter(|l| l.contains("<DataSet"))
        .filter_map(|l| {
            let t = attribute(l, "timestep")?.parse().ok()?;
            Some((t, PathBuf::from(attribute(l, "file")?)))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A frame written by esker's own writer.
    fn written(n: usize) -> String {
        use esker_core::DVec3;
        let points: Vec<DVec3> = (0..n).map(|i| DVec3::new(i as f64 * 0.1, 0.5, -0.25 * i as f64)).collect();
        let radius: Vec<f64> = (0..n).map(|i| 0.01 + 1e-3 * i as f64).collect();
        let dz: Vec<f64> = (0..n).map(|i| -(i as f64) * 1e-7).collect();
        let vel: Vec<DVec3> = (0..n).map(|i| DVec3::new(1.0, i as f64, f64::NAN)).collect();
        let mut buf = Vec::new();
        esker_core::output::write_vtu_points(
            &mut buf,
            &points,
            &[("radius".into(), radius), ("vertical_displacement".into(), dz)],
            &[("velocity", &vel)],
        )
        .unwrap();
        String::from_utf8(buf).unwrap()
    }

    #[test]
    fn a_frame_written_by_esker_reads_back_bit_for_bit() {
        let p = Path::new("run/snapshots/grains_00001.vtu");
        let f = parse_frame(&written(4), p, Fields::All).unwrap();
        assert_eq!(f.len(), 4);
        assert_eq!(f.points[3], [0.30000000000000004, 0.5, -0.75]);
        let radius: Vec<f64> = (0..4).map(|i| 0.01 + 1e-3 * i as f64).collect();
        assert_eq!(f.radius().unwrap(), radius.as_slice());
        assert_eq!(f.scalar("vertical_displacement").unwrap()[3], -3e-7);
        let v = f.vector("velocity").unwrap();
        assert_eq!((v[2][0], v[2][1]), (1.0, 2.0));
        assert!(v[2][2].is_nan());
        assert_eq!(f.fields, ["radius", "vertical_displacement", "velocity"]);
        assert!(f.scalar("velocity").unwrap_err().to_string().contains("3 components, not 1"));
        // Only what was asked for.
        let f = parse_frame(&written(4), p, Fields::Only(&["vertical_displacement"])).unwrap();
        assert_eq!(f.arrays.len(), 1);
        assert!(f.radius().unwrap_err().to_string().contains("was not read"));
        assert!(parse_frame(&written(0), p, Fields::All).unwrap().is_empty());
    }

    #[test]
    fn malformed_frames_are_errors_that_name_the_file_and_the_line_or_field() {
        let p = Path::new("run/snapshots/grains_00002.vtu");
        let good = written(5);
        let err = |text: &str, fields| parse_frame(text, p, fields).unwrap_err().to_string();
        // Truncated in the middle of an array, and after the last array.
        let e = err(&good[..good.find("vertical_displacement").unwrap() + 60], Fields::All);
        assert!(e.starts_with("run/snapshots/grains_00002.vtu: line ") && e.contains("not closed (truncated file?)"), "{e}");
        let e = err(&good[..good.rfind("</PointData>").unwrap()], Fields::All);
        assert!(e.contains("truncated file?"), "{e}");
        // A missing field lists those there are.
        let e = err(&good, Fields::Only(&["contact_pressure"]));
        assert_eq!(e, "run/snapshots/grains_00002.vtu: no point field `contact_pressure`; fields: radius, vertical_displacement, velocity");
        // A wrong count: one radius fewer than NumberOfPoints.
        let start = good.find("Name=\"radius\"").unwrap();
        let line = good[start..].find('\n').unwrap() + start + 1;
        let next = good[line..].find('\n').unwrap() + line + 1;
        let short = format!("{}{}", &good[..line], &good[next..]);
        let e = err(&short, Fields::All);
        let radius_line = line_of(&good, line);
        assert_eq!(e, format!("run/snapshots/grains_00002.vtu: field `radius`: line {}: 4 values where 5 were expected (NumberOfPoints × components)", radius_line - 1));
        // A cell that is not a number names its line.
        let bad = format!("{}0.0x1{}", &good[..line], &good[good[line..].find('\n').unwrap() + line..]);
        let e = err(&bad, Fields::All);
        assert_eq!(e, format!("run/snapshots/grains_00002.vtu: field `radius`: line {radius_line}: `0.0x1` is not a number"));
        // Not a frame at all, and binary data.
        assert!(err("hello", Fields::All).contains("not a VTK unstructured grid"));
        let e = err(&good.replacen("format=\"ascii\"", "format=\"binary\"", 1), Fields::All);
        assert!(e.ends_with("line 4: the points: format `binary` is not read (only ascii, as esker writes it)"), "{e}");
        let e = err(&good.replace("NumberOfPoints=\"5\"", "NumberOfPoints=\"6\""), Fields::All);
        assert!(e.contains("the points: line") && e.contains("15 values where 18"), "{e}");
        let e = err(&good.replace("NumberOfPoints=\"5\"", "NumberOfPoints=\"99999999999999999\""), Fields::All);
        assert!(e.contains("15 values where 299999999999999997 were expected"), "{e}");
        let e = err(&good.replace("NumberOfPoints=\"5\"", "NumberOfPoints=\"9999999999999999999\""), Fields::All);
        assert!(e.contains("components of 9999999999999999999 points"), "{e}");
        let e = err(&good.replacen("Name=\"radius\"", "Name=\"radius\" NumberOfComponents=\"0\"", 1), Fields::All);
        assert!(e.contains("field `radius`: 0 components of 5 points"), "{e}");
    }

    #[test]
    fn frames_of_a_run_folder_are_listed_in_order_with_their_times() {
        let dir = std::env::temp_dir().join(format!("esker-analysis-frames-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        assert!(grain_frames(&dir).unwrap_err().to_string().contains("snapshots"));
        std::fs::create_dir_all(dir.join("snapshots")).unwrap();
        assert!(grain_frames(&dir).unwrap_err().to_string().contains("no grain frames"));
        for name in ["grains_00010.vtu", "grains_00002.vtu", "fluid_00002.vti", "notes.txt"] {
            std::fs::write(dir.join("snapshots").join(name), "").unwrap();
        }
        let frames = grain_frames(&dir).unwrap();
        assert_eq!(frames.iter().map(|f| f.0).collect::<Vec<_>>(), [2, 10]);
        std::fs::write(
            dir.join("series.pvd"),
            "<VTKFile type=\"Collection\" version=\"0.1\"><Collection>\n<DataSet timestep=\"2.5e-1\" part=\"0\" file=\"snapshots/grains_00002.vtu\"/>\n</Collection></VTKFile>\n",
        )
        .unwrap();
        assert_eq!(frame_times(&dir), [(0.25, PathBuf::from("snapshots/grains_00002.vtu"))]);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
