//! Field frames read back: the grains' VTK files (`RUN_DIR/snapshots/grains_NNNNN.vtu`,
//! unstructured-grid points as `esker_core::output::write_vtu_points` writes them) and
//! the ParaView index `series.pvd` that gives each frame its time.
//!
//! The reader knows esker's own layout, not all of VTK: `<Points>` with one array of 3
//! components, `<PointData>` with named arrays of 1 or 3 components. It reads both
//! formats esker has written: binary data appended raw (`format="appended"`, one
//! `<AppendedData encoding="raw">` block per array with a UInt64 or UInt32 byte count,
//! little endian; see `esker_core::vtk`), and the inline `format="ascii"` of the frames
//! of earlier versions, so old run folders still read. The cells (one vertex per point)
//! are skipped, and only the arrays asked for are decoded. Anything else (a truncated
//! file, a missing field, a count that does not match `NumberOfPoints`, a cell that is
//! not a number, base64 or compressed data, big-endian data) is an error naming the file,
//! and the line or the field.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use esker_core::vtk::{attribute, decode_block, header_bytes, split_appended};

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
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    parse_frame(&bytes, path, fields)
}

/// The line (1-based) of byte `offset` of `text`.
fn line_of(text: &str, offset: usize) -> usize {
    text.as_bytes()[..offset.min(text.len())].iter().filter(|&&b| b == b'\n').count() + 1
}

/// Parses the bytes of a frame (`path` for messages); see [`read_frame`].
pub fn parse_frame(bytes: &[u8], path: &Path, fields: Fields<'_>) -> Result<Frame> {
    let file = path.display();
    // The XML part is text; the appended data (when there is some) follows it.
    let (xml_end, data_start) = split_appended(bytes).map_err(|e| anyhow!("{file}: {e}"))?;
    let text = std::str::from_utf8(&bytes[..xml_end]).map_err(|e| {
        let line = bytes[..e.valid_up_to()].iter().filter(|&&b| b == b'\n').count() + 1;
        anyhow!("{file}: line {line}: not text (binary data outside <AppendedData>)")
    })?;
    let (header, piece, n) = read_header(path, text)?;
    let data = data_start.map_or(&[][..], |s| &bytes[s..]);
    let src = Source { path, text, data, appended: data_start.is_some(), header, n };
    let mut frame = Frame { path: path.to_path_buf(), points: Vec::new(), arrays: Vec::new(), fields: Vec::new() };
    let have_points = read_arrays(&src, piece, fields, &mut frame)?;
    if !bytes.trim_ascii_end().ends_with(b"</VTKFile>") {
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

/// The frame being parsed, for the array readers.
struct Source<'a> {
    /// The file (for messages).
    path: &'a Path,
    /// The XML part of the file.
    text: &'a str,
    /// The appended data after `<AppendedData encoding="raw">_` (empty without one).
    data: &'a [u8],
    /// Whether the file has an `<AppendedData>` block.
    appended: bool,
    /// Bytes of the count that heads each appended block (4 or 8).
    header: usize,
    /// The piece's NumberOfPoints.
    n: usize,
}

impl Source<'_> {
    /// "FILE: line L" of byte `offset` of the text.
    fn at(&self, offset: usize) -> String {
        format!("{}: line {}", self.path.display(), line_of(self.text, offset))
    }
}

/// The `<VTKFile>` and `<Piece>` tags of a frame's `text`: the appended blocks' count
/// size (bytes), where the piece starts (byte of `text`) and its NumberOfPoints.
fn read_header(path: &Path, text: &str) -> Result<(usize, usize, usize)> {
    let file = path.display();
    let at = |offset: usize| format!("{file}: line {}", line_of(text, offset));
    let Some(vtk) = text.find("<VTKFile type=\"UnstructuredGrid\"") else {
        bail!("{file}: not a VTK unstructured grid (no `<VTKFile type=\"UnstructuredGrid\"`)");
    };
    let vtk_tag = &text[vtk..text[vtk..].find('>').map_or(text.len(), |e| vtk + e)];
    if let Some(order) = attribute(vtk_tag, "byte_order").filter(|b| *b != "LittleEndian") {
        bail!("{}: byte_order `{order}` is not read (only LittleEndian, as esker writes it)", at(vtk));
    }
    if let Some(c) = attribute(vtk_tag, "compressor") {
        bail!("{}: compressed data (`{c}`) is not read (esker writes it uncompressed)", at(vtk));
    }
    let header = header_bytes(vtk_tag).map_err(|e| anyhow!("{}: {e}", at(vtk)))?;
    let piece = text.find("<Piece ").ok_or_else(|| anyhow!("{file}: no <Piece> element"))?;
    let piece_tag = &text[piece..text[piece..].find('>').map_or(text.len(), |e| piece + e)];
    let n: usize = attribute(piece_tag, "NumberOfPoints")
        .and_then(|v| v.parse().ok())
        .ok_or_else(|| anyhow!("{}: <Piece> without a NumberOfPoints", at(piece)))?;
    Ok((header, piece, n))
}

/// Reads the DataArrays of the piece that starts at byte `piece` into `frame`: the points,
/// and the point-data arrays `fields` (every point-data name goes to `frame.fields`).
/// Whether there was a points array.
fn read_arrays(src: &Source<'_>, piece: usize, fields: Fields<'_>, frame: &mut Frame) -> Result<bool> {
    let text = src.text;
    let mut have_points = false;
    let mut section = "";
    let mut cursor = piece;
    while let Some(lt) = text[cursor..].find('<').map(|k| cursor + k) {
        let gt = text[lt..].find('>').map(|k| lt + k).ok_or_else(|| anyhow!("{}: unclosed tag (truncated file?)", src.at(lt)))?;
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
        let (body, next) = array_body(src, tag, lt, cursor)?;
        cursor = next;
        let name = attribute(tag, "Name").unwrap_or("");
        let components: usize = match attribute(tag, "NumberOfComponents") {
            None => 1,
            Some(c) => c.parse().map_err(|_| anyhow!("{}: DataArray `{name}`: NumberOfComponents `{c}`", src.at(lt)))?,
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
        let values = array_values(src, (tag, lt), body, section, components)?;
        if section == "Points" {
            frame.points = values.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
            have_points = true;
        } else {
            frame.arrays.push(PointArray { name: name.to_string(), components, values });
        }
    }
    Ok(have_points)
}

/// The text of the DataArray whose start tag `tag` (at byte `lt`) ends before byte
/// `cursor`, with its byte offset, and the byte after the element.
fn array_body<'a>(src: &Source<'a>, tag: &str, lt: usize, cursor: usize) -> Result<((usize, &'a str), usize)> {
    let text = src.text;
    // A self-closing element (`<DataArray .../>`, appended data) has no text.
    if tag.ends_with('/') {
        return Ok(((cursor, ""), cursor));
    }
    let close = text[cursor..]
        .find("</DataArray>")
        .map(|k| cursor + k)
        .ok_or_else(|| anyhow!("{}: a DataArray is not closed (truncated file?)", src.at(lt)))?;
    Ok(((cursor, &text[cursor..close]), close + "</DataArray>".len()))
}

/// The values of a wanted DataArray (start tag `tag` at byte `lt`, text `body`) of
/// `section` with `components` per point, from its ascii text or its appended block.
fn array_values(src: &Source<'_>, (tag, lt): (&str, usize), body: (usize, &str), section: &str, components: usize) -> Result<Vec<f64>> {
    let (file, n) = (src.path.display(), src.n);
    let name = attribute(tag, "Name").unwrap_or("");
    let label = if section == "Points" { "the points".to_string() } else { format!("field `{name}`") };
    if section == "Points" && components != 3 {
        bail!("{}: the points have {components} components, not 3", src.at(lt));
    }
    let expected = n
        .checked_mul(components)
        .filter(|_| components > 0)
        .ok_or_else(|| anyhow!("{}: {label}: {components} components of {n} points", src.at(lt)))?;
    Ok(match attribute(tag, "format").unwrap_or("ascii") {
        "ascii" => parse_values(src.text, body, expected).map_err(|e| anyhow!("{file}: {label}: {e}"))?,
        "appended" => {
            if !src.appended {
                bail!("{}: {label}: format `appended`, but the file has no <AppendedData> (truncated file?)", src.at(lt));
            }
            let vtk_type = attribute(tag, "type").unwrap_or("");
            let offset: usize = attribute(tag, "offset")
                .and_then(|o| o.parse().ok())
                .ok_or_else(|| anyhow!("{}: {label}: an appended array without an offset", src.at(lt)))?;
            decode_block(src.data, offset, src.header, vtk_type, expected).map_err(|e| anyhow!("{}: {label}: {e}", src.at(lt)))?
        }
        f => bail!("{}: {label}: format `{f}` is not read (only appended raw and ascii, as esker writes them)", src.at(lt)),
    })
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
    use esker_core::DVec3;

    /// Points, named scalars and a vector per point.
    type Grains = (Vec<DVec3>, Vec<(String, Vec<f64>)>, Vec<DVec3>);

    /// The grains of the test frames: points, two scalars and a vector with a NaN.
    fn grains(n: usize) -> Grains {
        let points: Vec<DVec3> = (0..n).map(|i| DVec3::new(i as f64 * 0.1, 0.5, -0.25 * i as f64)).collect();
        let radius: Vec<f64> = (0..n).map(|i| 0.01 + 1e-3 * i as f64).collect();
        let dz: Vec<f64> = (0..n).map(|i| -(i as f64) * 1e-7).collect();
        let vel: Vec<DVec3> = (0..n).map(|i| DVec3::new(1.0 / 3.0, i as f64, f64::NAN)).collect();
        (points, vec![("radius".into(), radius), ("vertical_displacement".into(), dz)], vel)
    }

    /// A frame written by esker's own writer (binary, appended raw).
    fn written(n: usize) -> Vec<u8> {
        let (points, scalars, vel) = grains(n);
        let mut buf = Vec::new();
        esker_core::output::write_vtu_points(&mut buf, &points, &scalars, &[("velocity", &vel)]).unwrap();
        buf
    }

    /// The same frame as esker wrote it before the binary format (ASCII, the writer of
    /// `esker_core::output::write_vtu_points` up to issue 15, line for line), as old run
    /// folders hold it.
    fn ascii(n: usize) -> String {
        use std::fmt::Write;
        let (points, scalars, vel) = grains(n);
        let mut w = String::new();
        writeln!(w, "<?xml version=\"1.0\"?>").unwrap();
        writeln!(w, "<VTKFile type=\"UnstructuredGrid\" version=\"0.1\" byte_order=\"LittleEndian\">").unwrap();
        writeln!(w, "<UnstructuredGrid><Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{n}\">").unwrap();
        writeln!(w, "<Points><DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">").unwrap();
        for p in &points {
            writeln!(w, "{} {} {}", p.x, p.y, p.z).unwrap();
        }
        writeln!(w, "</DataArray></Points>").unwrap();
        writeln!(w, "<Cells><DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">").unwrap();
        for i in 0..n {
            write!(w, "{i} ").unwrap();
        }
        writeln!(w, "\n</DataArray><DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">").unwrap();
        for i in 0..n {
            write!(w, "{} ", i + 1).unwrap();
        }
        writeln!(w, "\n</DataArray><DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">").unwrap();
        for _ in 0..n {
            write!(w, "1 ").unwrap();
        }
        writeln!(w, "\n</DataArray></Cells>").unwrap();
        writeln!(w, "<PointData Scalars=\"radius\">").unwrap();
        for (name, values) in &scalars {
            writeln!(w, "<DataArray type=\"Float64\" Name=\"{name}\" format=\"ascii\">").unwrap();
            for v in values {
                writeln!(w, "{v}").unwrap();
            }
            writeln!(w, "</DataArray>").unwrap();
        }
        writeln!(w, "<DataArray type=\"Float64\" Name=\"velocity\" NumberOfComponents=\"3\" format=\"ascii\">").unwrap();
        for v in &vel {
            writeln!(w, "{} {} {}", v.x, v.y, v.z).unwrap();
        }
        writeln!(w, "</DataArray>").unwrap();
        writeln!(w, "</PointData></Piece></UnstructuredGrid></VTKFile>").unwrap();
        w
    }

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn a_frame_written_by_esker_reads_back_bit_for_bit_in_both_formats() {
        let p = Path::new("run/snapshots/grains_00001.vtu");
        let (points, scalars, vel) = grains(4);
        let binary = written(4);
        assert!(String::from_utf8_lossy(&binary).contains("format=\"appended\""));
        for bytes in [binary.clone(), ascii(4).into_bytes()] {
            let f = parse_frame(&bytes, p, Fields::All).unwrap();
            assert_eq!(f.len(), 4);
            assert_eq!(f.points[3], [0.30000000000000004, 0.5, -0.75]);
            let flat: Vec<f64> = f.points.iter().flatten().copied().collect();
            let want: Vec<f64> = points.iter().flat_map(|p| p.to_array()).collect();
            assert_eq!(bits(&flat), bits(&want));
            assert_eq!(bits(f.radius().unwrap()), bits(&scalars[0].1));
            assert_eq!(bits(f.scalar("vertical_displacement").unwrap()), bits(&scalars[1].1));
            assert_eq!(f.scalar("vertical_displacement").unwrap()[3], -3e-7);
            let v = f.vector("velocity").unwrap();
            for (got, want) in v.iter().zip(&vel) {
                assert_eq!((got[0].to_bits(), got[1].to_bits()), (want.x.to_bits(), want.y.to_bits()));
                assert!(got[2].is_nan());
            }
            assert_eq!(f.fields, ["radius", "vertical_displacement", "velocity"]);
            assert!(f.scalar("velocity").unwrap_err().to_string().contains("3 components, not 1"));
            // Only what was asked for.
            let f = parse_frame(&bytes, p, Fields::Only(&["vertical_displacement"])).unwrap();
            assert_eq!(f.arrays.len(), 1);
            assert!(f.radius().unwrap_err().to_string().contains("was not read"));
        }
        assert!(parse_frame(&written(0), p, Fields::All).unwrap().is_empty());
        assert!(parse_frame(ascii(0).as_bytes(), p, Fields::All).unwrap().is_empty());
        // Through a file, as `esker render` reads it.
        let dir = std::env::temp_dir().join(format!("esker-analysis-binary-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("grains_00001.vtu"), &binary).unwrap();
        let f = read_frame(&dir.join("grains_00001.vtu"), Fields::Only(&["radius"])).unwrap();
        assert_eq!(bits(f.radius().unwrap()), bits(&scalars[0].1));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn malformed_ascii_frames_are_errors_that_name_the_file_and_the_line_or_field() {
        let p = Path::new("run/snapshots/grains_00002.vtu");
        let good = ascii(5);
        let err = |text: &str, fields| parse_frame(text.as_bytes(), p, fields).unwrap_err().to_string();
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
        // Not a frame at all, and an encoding esker never wrote.
        assert!(err("hello", Fields::All).contains("not a VTK unstructured grid"));
        let e = err(&good.replacen("format=\"ascii\"", "format=\"binary\"", 1), Fields::All);
        assert!(e.ends_with("line 4: the points: format `binary` is not read (only appended raw and ascii, as esker writes them)"), "{e}");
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
    fn malformed_binary_frames_are_errors_that_name_the_file_and_the_field() {
        let p = Path::new("run/snapshots/grains_00003.vtu");
        let good = written(5);
        let err = |bytes: &[u8], fields| parse_frame(bytes, p, fields).unwrap_err().to_string();
        let text = String::from_utf8_lossy(&good).into_owned();
        let data = good.windows(23).position(|w| w == b"<AppendedData encoding=").unwrap();
        // Truncated anywhere: in the XML part, before and in the appended data, just
        // before the end.
        for cut in [text.find("Name=\"radius\"").unwrap(), data + 10, data + 30, data + 200, good.len() / 2, good.len() - 30, good.len() - 5] {
            let e = err(&good[..cut], Fields::All);
            assert!(e.starts_with("run/snapshots/grains_00003.vtu: ") && e.contains("truncated file?"), "cut at {cut} of {}: {e}", good.len());
        }
        // A block whose byte count is not NumberOfPoints × components × 8: the radius
        // block (after the points, connectivity, offsets and types).
        let base = text.find("\n_").unwrap() + 2;
        let radius_at = base + (8 + 120) + 2 * (8 + 40) + (8 + 5);
        assert_eq!(u64::from_le_bytes(good[radius_at..radius_at + 8].try_into().unwrap()), 40);
        let mut bad = good.clone();
        bad[radius_at] = 32;
        let e = err(&bad, Fields::All);
        assert!(e.ends_with("field `radius`: 32 bytes where 40 were expected (5 values of 8 bytes)"), "{e}");
        // Unread fields are not decoded: the damaged radius is not looked at.
        assert!(parse_frame(&bad, p, Fields::Only(&["velocity"])).is_ok());
        let e = err(&good, Fields::Only(&["contact_pressure"]));
        assert_eq!(e, "run/snapshots/grains_00003.vtu: no point field `contact_pressure`; fields: radius, vertical_displacement, velocity");
        // What esker does not write: base64, compression, big endian, another header type.
        let swap = |from: &str, to: &str| {
            let at = good.windows(from.len()).position(|w| w == from.as_bytes()).unwrap();
            [&good[..at], to.as_bytes(), &good[at + from.len()..]].concat()
        };
        assert!(err(&swap("encoding=\"raw\"", "encoding=\"base64\""), Fields::All).ends_with("encoding `base64` is not read (only raw, as esker writes it)"));
        let e = err(&swap("header_type=\"UInt64\"", "header_type=\"UInt64\" compressor=\"vtkZLibDataCompressor\""), Fields::All);
        assert!(e.ends_with("line 2: compressed data (`vtkZLibDataCompressor`) is not read (esker writes it uncompressed)"), "{e}");
        let e = err(&swap("byte_order=\"LittleEndian\"", "byte_order=\"BigEndian\""), Fields::All);
        assert!(e.contains("byte_order `BigEndian` is not read"), "{e}");
        let e = err(&swap("header_type=\"UInt64\"", "header_type=\"UInt16\""), Fields::All);
        assert!(e.contains("header_type `UInt16` is not read"), "{e}");
        let e = err(&swap("type=\"Float64\" Name=\"radius\"", "type=\"Float16\" Name=\"radius\""), Fields::All);
        assert!(e.contains("field `radius`: type `Float16` is not read"), "{e}");
        // A UInt32 header (VTK's default, e.g. a frame saved again by ParaView) reads too.
        let (points, scalars, _) = grains(2);
        let mut v = String::from("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"0.1\" byte_order=\"LittleEndian\">\n");
        v += "<UnstructuredGrid><Piece NumberOfPoints=\"2\" NumberOfCells=\"0\">\n<Points><DataArray type=\"Float32\" NumberOfComponents=\"3\" format=\"appended\" offset=\"0\"/></Points>\n";
        v += "<PointData><DataArray type=\"Float64\" Name=\"radius\" format=\"appended\" offset=\"28\"/></PointData>\n</Piece></UnstructuredGrid>\n<AppendedData encoding=\"raw\">\n   _";
        let mut b = v.into_bytes();
        b.extend(24u32.to_le_bytes());
        points.iter().flat_map(|p| p.to_array()).for_each(|x| b.extend((x as f32).to_le_bytes()));
        b.extend(16u32.to_le_bytes());
        scalars[0].1.iter().for_each(|x| b.extend(x.to_le_bytes()));
        b.extend(b"\n</AppendedData>\n</VTKFile>\n");
        let f = parse_frame(&b, p, Fields::All).unwrap();
        assert_eq!(bits(f.radius().unwrap()), bits(&scalars[0].1));
        assert_eq!(f.points[1], [0.1f32 as f64, 0.5, -0.25]);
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
