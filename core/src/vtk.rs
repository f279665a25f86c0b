//! VTK XML files, written once for every dataset esker saves: the grains of a frame
//! (`snapshots/grains_NNNNN.vtu`, an UnstructuredGrid of points) and a fluid module's
//! grid (`snapshots/fluid_NNNNN.vti`, an ImageData of cells), both listed in the run's
//! `series.pvd` for ParaView.
//!
//! # Format
//!
//! The files are VTK's XML format, version 1.0, with the data **appended raw**: the XML
//! part describes every array (`format="appended"` and an `offset`), and one
//! `<AppendedData encoding="raw">` element at the end of the file holds the arrays' bytes
//! after a single `_`:
//!
//! ```text
//! <?xml version="1.0"?>
//! <VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" header_type="UInt64">
//! <UnstructuredGrid>
//! <Piece NumberOfPoints="N" NumberOfCells="N">
//! <Points>
//! <DataArray type="Float64" Name="Points" NumberOfComponents="3" format="appended" offset="0"/>
//! </Points>
//! ... <Cells>, <PointData Scalars="radius"> ...
//! </Piece>
//! </UnstructuredGrid>
//! <AppendedData encoding="raw">
//! _[u64 byte count][bytes][u64 byte count][bytes]...
//! </AppendedData>
//! </VTKFile>
//! ```
//!
//! Each array is a block: its length in bytes as a little-endian `u64` (the
//! `header_type="UInt64"`), then its values, little endian, component after component and
//! point (or cell) after point. An array's `offset` is where its block starts, counted
//! from the byte after the `_`. Values are stored bit for bit: a `NaN` stays the same
//! `NaN`, and nothing is lost to decimal printing. Against the ASCII files esker wrote
//! before, a 57,618-grain frame of the paper-scale channel is 8.4 MB instead of 20.5 MB
//! and is written in about 50 ms instead of 0.9 s (`tests/tests/vtk_frames.rs`, ignored
//! test `paper_frame_size_and_write_time`; the README gives the figures).
//!
//! Array types: `Float64` (scalars, and 3-vectors with `NumberOfComponents="3"`),
//! `Int64` and `UInt8` (the cells of the point cloud). No compression: a frame is written
//! with one pass over the arrays and read back without a decoder.
//!
//! # Datasets
//!
//! - [`write_points`]: an UnstructuredGrid whose cells are one `VTK_VERTEX` (type 1) per
//!   point, so ParaView shows each grain as a point with its point data (a Glyph filter
//!   with the `radius` array scales spheres to the grains).
//! - [`write_image`]: an ImageData ([`Image`]: extent in cells, origin, spacing) with cell
//!   data, cell index `i + nx (j + ny k)` (x fastest, VTK's cell order).
//!
//! # Reading back
//!
//! [`read_arrays`] reads the arrays of a file this module wrote (and of the ASCII files of
//! earlier versions), for tests and small tools; `esker-analysis`' frame reader is the
//! one with error messages for users' run folders.

use std::io::{self, Write};

use glam::DVec3;

/// The values of one data array, borrowed from the caller.
#[derive(Debug, Clone, Copy)]
pub enum Values<'a> {
    /// One `Float64` per point or cell.
    Float64(&'a [f64]),
    /// A `Float64` 3-vector per point or cell (`NumberOfComponents="3"`).
    Vector(&'a [DVec3]),
    /// One `Int64` per entry.
    Int64(&'a [i64]),
    /// One `UInt8` per entry.
    UInt8(&'a [u8]),
}

impl Values<'_> {
    /// The VTK type name (`type="..."`).
    pub fn vtk_type(&self) -> &'static str {
        match self {
            Values::Float64(_) | Values::Vector(_) => "Float64",
            Values::Int64(_) => "Int64",
            Values::UInt8(_) => "UInt8",
        }
    }

    /// Components per tuple: 3 for a [`Values::Vector`], else 1.
    pub fn components(&self) -> usize {
        match self {
            Values::Vector(_) => 3,
            _ => 1,
        }
    }

    /// Number of tuples (points, cells or entries).
    pub fn len(&self) -> usize {
        match self {
            Values::Float64(v) => v.len(),
            Values::Vector(v) => v.len(),
            Values::Int64(v) => v.len(),
            Values::UInt8(v) => v.len(),
        }
    }

    /// Whether there are no tuples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Size of the values in bytes (without the block's length header).
    pub fn byte_len(&self) -> usize {
        match self {
            Values::Float64(v) => 8 * v.len(),
            Values::Vector(v) => 24 * v.len(),
            Values::Int64(v) => 8 * v.len(),
            Values::UInt8(v) => v.len(),
        }
    }

    /// Writes the values' bytes, little endian.
    fn write_bytes(&self, w: &mut impl Write) -> io::Result<()> {
        // Through a fixed buffer: one `write_all` per 8 KiB, whatever the writer.
        let mut buf = [0u8; 8192];
        let mut used = 0;
        let mut put = |w: &mut dyn Write, bytes: &[u8], used: &mut usize| -> io::Result<()> {
            if *used + bytes.len() > buf.len() {
                w.write_all(&buf[..*used])?;
                *used = 0;
            }
            buf[*used..*used + bytes.len()].copy_from_slice(bytes);
            *used += bytes.len();
            Ok(())
        };
        match self {
            Values::Float64(v) => v.iter().try_for_each(|x| put(w, &x.to_le_bytes(), &mut used))?,
            Values::Vector(v) => v.iter().try_for_each(|p| {
                let mut b = [0u8; 24];
                b[..8].copy_from_slice(&p.x.to_le_bytes());
                b[8..16].copy_from_slice(&p.y.to_le_bytes());
                b[16..].copy_from_slice(&p.z.to_le_bytes());
                put(w, &b, &mut used)
            })?,
            Values::Int64(v) => v.iter().try_for_each(|x| put(w, &x.to_le_bytes(), &mut used))?,
            Values::UInt8(v) => v.chunks(4096).try_for_each(|c| put(w, c, &mut used))?,
        }
        w.write_all(&buf[..used])
    }
}

/// A named data array of a file.
#[derive(Debug, Clone, Copy)]
pub struct Array<'a> {
    /// The array's `Name` (what ParaView lists).
    pub name: &'a str,
    /// Its values.
    pub values: Values<'a>,
}

impl<'a> Array<'a> {
    /// A scalar array, one `Float64` per point or cell.
    pub fn scalar(name: &'a str, values: &'a [f64]) -> Self {
        Self { name, values: Values::Float64(values) }
    }

    /// A vector array, one `Float64` 3-vector per point or cell.
    pub fn vector(name: &'a str, values: &'a [DVec3]) -> Self {
        Self { name, values: Values::Vector(values) }
    }
}

/// The point or cell data of a dataset: its arrays, in file order, and the ones ParaView
/// shows first (the `Scalars` and `Vectors` attributes).
#[derive(Debug, Clone, Copy, Default)]
pub struct Attributes<'a> {
    /// The array named in `Scalars="..."`, if any.
    pub scalars: Option<&'a str>,
    /// The array named in `Vectors="..."`, if any.
    pub vectors: Option<&'a str>,
    /// The arrays.
    pub arrays: &'a [Array<'a>],
}

/// The grid of an ImageData file: `n` cells per axis from `origin`, `spacing` apart.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Image {
    /// Cells per axis (the extent is `0 nx 0 ny 0 nz` in points).
    pub cells: [usize; 3],
    /// Lower corner, m.
    pub origin: DVec3,
    /// Cell size per axis, m.
    pub spacing: DVec3,
}

impl Image {
    /// Number of cells.
    pub fn len(&self) -> usize {
        self.cells.iter().product()
    }

    /// Whether the grid has no cells.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The blocks of the appended data, in the order their `<DataArray>` elements appear.
struct Appended<'a> {
    blocks: Vec<Values<'a>>,
    next_offset: u64,
}

impl<'a> Appended<'a> {
    fn new() -> Self {
        Self { blocks: Vec::new(), next_offset: 0 }
    }

    /// Writes the `<DataArray .../>` element of `values` (named `name` when given) and
    /// queues its block.
    fn element(&mut self, w: &mut impl Write, name: Option<&str>, values: Values<'a>) -> io::Result<()> {
        write!(w, "<DataArray type=\"{}\"", values.vtk_type())?;
        if let Some(name) = name {
            write!(w, " Name=\"{}\"", escape(name))?;
        }
        if values.components() != 1 {
            write!(w, " NumberOfComponents=\"{}\"", values.components())?;
        }
        writeln!(w, " format=\"appended\" offset=\"{}\"/>", self.next_offset)?;
        self.next_offset += 8 + values.byte_len() as u64;
        self.blocks.push(values);
        Ok(())
    }

    /// Writes `<AppendedData>` with every block, and closes the file.
    fn finish(self, w: &mut impl Write) -> io::Result<()> {
        writeln!(w, "<AppendedData encoding=\"raw\">")?;
        w.write_all(b"_")?;
        for b in &self.blocks {
            w.write_all(&(b.byte_len() as u64).to_le_bytes())?;
            b.write_bytes(w)?;
        }
        writeln!(w, "\n</AppendedData>")?;
        writeln!(w, "</VTKFile>")
    }
}

/// `text` with the XML special characters escaped, for an attribute value.
fn escape(text: &str) -> std::borrow::Cow<'_, str> {
    if !text.contains(['&', '<', '>', '"']) {
        return text.into();
    }
    text.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;").into()
}

fn check_len(what: &str, want: usize, arrays: &[Array]) -> io::Result<()> {
    for a in arrays {
        if a.values.len() != want {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!("VTK array `{}`: {} values for {want} {what}", a.name, a.values.len()),
            ));
        }
    }
    Ok(())
}

fn open_data(w: &mut impl Write, tag: &str, data: &Attributes) -> io::Result<()> {
    write!(w, "<{tag}")?;
    if let Some(s) = data.scalars {
        write!(w, " Scalars=\"{}\"", escape(s))?;
    }
    if let Some(v) = data.vectors {
        write!(w, " Vectors=\"{}\"", escape(v))?;
    }
    writeln!(w, ">")
}

fn header(w: &mut impl Write, kind: &str) -> io::Result<()> {
    writeln!(w, "<?xml version=\"1.0\"?>")?;
    writeln!(w, "<VTKFile type=\"{kind}\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">")
}

/// Writes `points` as a VTK UnstructuredGrid (`.vtu`) of one `VTK_VERTEX` cell per point,
/// with the point data `data` (each array one tuple per point). An array of another
/// length is an `InvalidInput` error, before anything is written.
pub fn write_points(w: &mut impl Write, points: &[DVec3], data: &Attributes) -> io::Result<()> {
    let n = points.len();
    check_len("points", n, data.arrays)?;
    let connectivity: Vec<i64> = (0..n as i64).collect();
    let offsets: Vec<i64> = (1..=n as i64).collect();
    let types = vec![1u8; n];
    let mut app = Appended::new();
    header(w, "UnstructuredGrid")?;
    writeln!(w, "<UnstructuredGrid>")?;
    writeln!(w, "<Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{n}\">")?;
    writeln!(w, "<Points>")?;
    app.element(w, Some("Points"), Values::Vector(points))?;
    writeln!(w, "</Points>")?;
    writeln!(w, "<Cells>")?;
    app.element(w, Some("connectivity"), Values::Int64(&connectivity))?;
    app.element(w, Some("offsets"), Values::Int64(&offsets))?;
    app.element(w, Some("types"), Values::UInt8(&types))?;
    writeln!(w, "</Cells>")?;
    open_data(w, "PointData", data)?;
    for a in data.arrays {
        app.element(w, Some(a.name), a.values)?;
    }
    writeln!(w, "</PointData>")?;
    writeln!(w, "<CellData>")?;
    writeln!(w, "</CellData>")?;
    writeln!(w, "</Piece>")?;
    writeln!(w, "</UnstructuredGrid>")?;
    app.finish(w)
}

/// Writes the grid `image` as a VTK ImageData (`.vti`) with the cell data `data` (each
/// array one tuple per cell, x fastest). An array of another length is an `InvalidInput`
/// error, before anything is written.
pub fn write_image(w: &mut impl Write, image: &Image, data: &Attributes) -> io::Result<()> {
    check_len("cells", image.len(), data.arrays)?;
    let [nx, ny, nz] = image.cells;
    let (o, h) = (image.origin, image.spacing);
    let mut app = Appended::new();
    header(w, "ImageData")?;
    writeln!(
        w,
        "<ImageData WholeExtent=\"0 {nx} 0 {ny} 0 {nz}\" Origin=\"{} {} {}\" Spacing=\"{} {} {}\">",
        o.x, o.y, o.z, h.x, h.y, h.z
    )?;
    writeln!(w, "<Piece Extent=\"0 {nx} 0 {ny} 0 {nz}\">")?;
    writeln!(w, "<PointData>")?;
    writeln!(w, "</PointData>")?;
    open_data(w, "CellData", data)?;
    for a in data.arrays {
        app.element(w, Some(a.name), a.values)?;
    }
    writeln!(w, "</CellData>")?;
    writeln!(w, "</Piece>")?;
    writeln!(w, "</ImageData>")?;
    app.finish(w)
}

/// One data array read back by [`read_arrays`].
#[derive(Debug, Clone, PartialEq)]
pub struct ReadArray {
    /// The element it is in: `Points`, `Cells`, `PointData` or `CellData`.
    pub section: String,
    /// Its `Name` (empty when it has none).
    pub name: String,
    /// Its `type` (`Float64`, `Int64`, `UInt8`, ...).
    pub vtk_type: String,
    /// Components per tuple.
    pub components: usize,
    /// The values, converted to `f64` (exact for `Float64`, and for integers below 2⁵³).
    pub values: Vec<f64>,
}

/// The value of attribute `name` in the tag text `tag` (`<DataArray Name="x" ...`).
pub fn attribute<'t>(tag: &'t str, name: &str) -> Option<&'t str> {
    let key = format!(" {name}=\"");
    let start = tag.find(&key)? + key.len();
    tag[start..].find('"').map(|end| &tag[start..start + end])
}

/// Where the XML part of `bytes` ends and where the raw appended data starts (the byte
/// after the `_`), when the file has an `<AppendedData encoding="raw">` element.
pub fn split_appended(bytes: &[u8]) -> Result<(usize, Option<usize>), String> {
    const TAG: &[u8] = b"<AppendedData";
    let Some(at) = bytes.windows(TAG.len()).position(|w| w == TAG) else {
        return Ok((bytes.len(), None));
    };
    let gt = bytes[at..].iter().position(|&b| b == b'>').map(|k| at + k).ok_or("an unclosed <AppendedData> tag (truncated file?)")?;
    let tag = std::str::from_utf8(&bytes[at..gt]).map_err(|_| "an <AppendedData> tag that is not text")?;
    match attribute(tag, "encoding") {
        Some("raw") => {}
        other => return Err(format!("<AppendedData> encoding `{}` is not read (only raw, as esker writes it)", other.unwrap_or(""))),
    }
    let us = bytes[gt..].iter().position(|&b| b == b'_').map(|k| gt + k).ok_or("no `_` before the appended data (truncated file?)")?;
    Ok((at, Some(us + 1)))
}

/// Bytes per value of a VTK scalar type; `None` for a type this module does not read.
fn type_size(vtk_type: &str) -> Option<usize> {
    match vtk_type {
        "Float64" | "Int64" | "UInt64" => Some(8),
        "Float32" | "Int32" | "UInt32" => Some(4),
        "Int16" | "UInt16" => Some(2),
        "Int8" | "UInt8" => Some(1),
        _ => None,
    }
}

/// The byte count in the length header (`header` bytes, 4 or 8) of the block at `offset`.
fn block_len(data: &[u8], offset: usize, header: usize) -> Result<u64, String> {
    let head = data
        .get(offset..offset.saturating_add(header))
        .ok_or_else(|| format!("offset {offset} is past the end of the data (truncated file?)"))?;
    Ok(if header == 8 { u64::from_le_bytes(head.try_into().expect("8 bytes")) } else { u32::from_le_bytes(head.try_into().expect("4 bytes")) as u64 })
}

/// Decodes one appended block: `count` values of VTK type `vtk_type` at `offset` past
/// `data` (the bytes after the `_`), with a length header of `header` bytes (4 or 8).
pub fn decode_block(data: &[u8], offset: usize, header: usize, vtk_type: &str, count: usize) -> Result<Vec<f64>, String> {
    let size = type_size(vtk_type).ok_or_else(|| format!("type `{vtk_type}` is not read"))?;
    let len = block_len(data, offset, header)?;
    let want = (count as u64).checked_mul(size as u64).ok_or("too many values")?;
    if len != want {
        return Err(format!("{len} bytes where {want} were expected ({count} values of {size} bytes)"));
    }
    let start = offset + header;
    let body = usize::try_from(len).ok().and_then(|l| data.get(start..start.checked_add(l)?)).ok_or_else(|| {
        format!("{len} bytes announced, {} left in the file (truncated file?)", data.len().saturating_sub(start))
    })?;
    let c = body.chunks_exact(size);
    Ok(match vtk_type {
        "Float64" => c.map(|b| f64::from_le_bytes(b.try_into().expect("8"))).collect(),
        "Int64" => c.map(|b| i64::from_le_bytes(b.try_into().expect("8")) as f64).collect(),
        "UInt64" => c.map(|b| u64::from_le_bytes(b.try_into().expect("8")) as f64).collect(),
        "Float32" => c.map(|b| f32::from_le_bytes(b.try_into().expect("4")) as f64).collect(),
        "Int32" => c.map(|b| i32::from_le_bytes(b.try_into().expect("4")) as f64).collect(),
        "UInt32" => c.map(|b| u32::from_le_bytes(b.try_into().expect("4")) as f64).collect(),
        "Int16" => c.map(|b| i16::from_le_bytes(b.try_into().expect("2")) as f64).collect(),
        "UInt16" => c.map(|b| u16::from_le_bytes(b.try_into().expect("2")) as f64).collect(),
        "Int8" => c.map(|b| b[0] as i8 as f64).collect(),
        _ => c.map(|b| b[0] as f64).collect(),
    })
}

/// The size in bytes of a block length header for the `header_type` attribute of
/// `<VTKFile>` (`UInt32` when absent, as VTK reads it).
pub fn header_bytes(vtk_file_tag: &str) -> Result<usize, String> {
    match attribute(vtk_file_tag, "header_type") {
        None | Some("UInt32") => Ok(4),
        Some("UInt64") => Ok(8),
        Some(other) => Err(format!("header_type `{other}` is not read")),
    }
}

/// Reads every data array of a VTK XML file's bytes: appended raw data (as this module
/// writes it) or inline ASCII (esker's files before the binary format). Meant for tests
/// and small tools: the first problem is an error string, without a line number. The
/// number of tuples is not checked against the dataset's size.
pub fn read_arrays(bytes: &[u8]) -> Result<Vec<ReadArray>, String> {
    let (xml_end, data_start) = split_appended(bytes)?;
    let xml = std::str::from_utf8(&bytes[..xml_end]).map_err(|e| format!("the XML part is not UTF-8 (byte {})", e.valid_up_to()))?;
    let vtk = xml.find("<VTKFile").ok_or("no <VTKFile> element")?;
    let vtk_tag = &xml[vtk..xml[vtk..].find('>').map_or(xml.len(), |k| vtk + k)];
    if attribute(vtk_tag, "byte_order").is_some_and(|b| b != "LittleEndian") {
        return Err("byte_order is not LittleEndian".into());
    }
    if attribute(vtk_tag, "compressor").is_some() {
        return Err("compressed data is not read".into());
    }
    let header = header_bytes(vtk_tag)?;
    let data = data_start.map_or(&[][..], |s| &bytes[s..]);
    let mut out = Vec::new();
    let mut section = String::new();
    let mut cursor = vtk;
    while let Some(lt) = xml[cursor..].find('<').map(|k| cursor + k) {
        let gt = xml[lt..].find('>').map(|k| lt + k).ok_or("an unclosed tag (truncated file?)")?;
        let tag = &xml[lt..gt];
        cursor = gt + 1;
        if let Some(s) = ["Points", "Cells", "PointData", "CellData"].iter().find(|s| {
            tag.strip_prefix('<').and_then(|t| t.strip_prefix(**s)).is_some_and(|r| r.is_empty() || r.starts_with(' '))
        }) {
            section = s.to_string();
            continue;
        }
        if !tag.starts_with("<DataArray") {
            continue;
        }
        let name = attribute(tag, "Name").unwrap_or("").to_string();
        let vtk_type = attribute(tag, "type").unwrap_or("").to_string();
        let components: usize = attribute(tag, "NumberOfComponents").map_or(Ok(1), str::parse).map_err(|_| format!("`{name}`: NumberOfComponents"))?;
        let values = match attribute(tag, "format") {
            Some("appended") => {
                if data_start.is_none() {
                    return Err(format!("`{name}` is appended, but the file has no <AppendedData encoding=\"raw\"> (truncated file?)"));
                }
                let offset: usize = attribute(tag, "offset").and_then(|o| o.parse().ok()).ok_or_else(|| format!("`{name}`: no offset"))?;
                // The number of values comes from the block's own length here.
                let size = type_size(&vtk_type).ok_or_else(|| format!("`{name}`: type `{vtk_type}` is not read"))?;
                let len = block_len(data, offset, header).map_err(|e| format!("`{name}`: {e}"))?;
                decode_block(data, offset, header, &vtk_type, (len / size as u64) as usize).map_err(|e| format!("`{name}`: {e}"))?
            }
            Some("ascii") | None => {
                if tag.ends_with('/') {
                    Vec::new()
                } else {
                    let close = xml[cursor..].find("</DataArray>").map(|k| cursor + k).ok_or_else(|| format!("`{name}` is not closed (truncated file?)"))?;
                    let body = &xml[cursor..close];
                    cursor = close + "</DataArray>".len();
                    body.split_ascii_whitespace().map(|t| t.parse::<f64>().map_err(|_| format!("`{name}`: `{t}` is not a number"))).collect::<Result<_, _>>()?
                }
            }
            Some(f) => return Err(format!("`{name}`: format `{f}` is not read")),
        };
        out.push(ReadArray { section: section.clone(), name, vtk_type, components, values });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn points(n: usize) -> Vec<DVec3> {
        (0..n).map(|i| DVec3::new(i as f64 * 0.1, 0.5, -0.25 * i as f64)).collect()
    }

    #[test]
    fn points_and_their_data_read_back_bit_for_bit() {
        let p = points(5);
        let r: Vec<f64> = (0..5).map(|i| 0.01 + 1e-3 * i as f64).collect();
        let nan = f64::from_bits(0x7ff8_0000_dead_beef);
        let v: Vec<DVec3> = (0..5).map(|i| DVec3::new(1.0 / 3.0, -(i as f64), if i == 2 { nan } else { 1e-300 })).collect();
        let arrays = [Array::scalar("radius", &r), Array::vector("velocity", &v)];
        let mut buf = Vec::new();
        write_points(&mut buf, &p, &Attributes { scalars: Some("radius"), vectors: None, arrays: &arrays }).unwrap();
        let text = String::from_utf8_lossy(&buf);
        assert!(text.starts_with("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n"));
        assert!(text.contains("<PointData Scalars=\"radius\">\n"));
        assert!(buf.ends_with(b"\n</AppendedData>\n</VTKFile>\n"));
        // Offsets: points (8 + 120), connectivity and offsets (8 + 40 each), types (8 + 5).
        for (name, offset) in [("Points", 0), ("connectivity", 128), ("offsets", 176), ("types", 224), ("radius", 237), ("velocity", 285)] {
            assert!(text.contains(&format!("Name=\"{name}\"")) && text.contains(&format!("offset=\"{offset}\"/>")), "{name} at {offset}: {text}");
        }
        let a = read_arrays(&buf).unwrap();
        let names: Vec<&str> = a.iter().map(|a| a.name.as_str()).collect();
        assert_eq!(names, ["Points", "connectivity", "offsets", "types", "radius", "velocity"]);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let flat = |v: &[DVec3]| v.iter().flat_map(|p| p.to_array()).collect::<Vec<_>>();
        assert_eq!((a[0].section.as_str(), a[0].components), ("Points", 3));
        assert_eq!(bits(&a[0].values), bits(&flat(&p)));
        assert_eq!(a[1].values, [0.0, 1.0, 2.0, 3.0, 4.0]);
        assert_eq!(a[2].values, [1.0, 2.0, 3.0, 4.0, 5.0]);
        assert_eq!((a[3].vtk_type.as_str(), a[3].values.as_slice()), ("UInt8", &[1.0; 5][..]));
        assert_eq!((a[4].section.as_str(), bits(&a[4].values)), ("PointData", bits(&r)));
        assert_eq!(bits(&a[5].values), bits(&flat(&v)), "NaN payloads survive too");
        // No points: a valid, empty file.
        let mut buf = Vec::new();
        write_points(&mut buf, &[], &Attributes::default()).unwrap();
        assert!(read_arrays(&buf).unwrap().iter().all(|a| a.values.is_empty()));
    }

    #[test]
    fn an_image_has_its_extent_and_cell_data() {
        let img = Image { cells: [2, 1, 3], origin: DVec3::new(0.0, -0.5, 0.25), spacing: DVec3::new(0.06, 0.05, 0.1) };
        let p: Vec<f64> = (0..6).map(|c| c as f64 * 1.5e3).collect();
        let g: Vec<DVec3> = (0..6).map(|c| DVec3::splat(c as f64)).collect();
        let arrays = [Array::scalar("fluid_pressure", &p), Array::vector("pressure_gradient", &g)];
        let mut buf = Vec::new();
        write_image(&mut buf, &img, &Attributes { scalars: Some("fluid_pressure"), vectors: Some("pressure_gradient"), arrays: &arrays }).unwrap();
        let text = String::from_utf8_lossy(&buf);
        assert!(text.contains("<ImageData WholeExtent=\"0 2 0 1 0 3\" Origin=\"0 -0.5 0.25\" Spacing=\"0.06 0.05 0.1\">\n<Piece Extent=\"0 2 0 1 0 3\">"), "{text}");
        assert!(text.contains("<CellData Scalars=\"fluid_pressure\" Vectors=\"pressure_gradient\">"));
        let a = read_arrays(&buf).unwrap();
        assert_eq!(a.len(), 2);
        assert_eq!((a[0].section.as_str(), a[0].values.as_slice()), ("CellData", p.as_slice()));
        assert_eq!((a[1].components, a[1].values.len()), (3, 18));
        // A wrong length is refused before anything is written.
        let mut buf = Vec::new();
        let short = [Array::scalar("porosity", &p[..5])];
        let e = write_image(&mut buf, &img, &Attributes { arrays: &short, ..Default::default() }).unwrap_err();
        assert_eq!(e.to_string(), "VTK array `porosity`: 5 values for 6 cells");
        assert!(buf.is_empty());
    }

    #[test]
    fn damaged_files_are_errors_not_panics() {
        let r = [1.0, 2.0, 3.0];
        let arrays = [Array::scalar("radius", &r)];
        let mut buf = Vec::new();
        write_points(&mut buf, &points(3), &Attributes { arrays: &arrays, ..Default::default() }).unwrap();
        for cut in [buf.len() - 30, buf.len() - 100, buf.len() / 2] {
            assert!(read_arrays(&buf[..cut]).unwrap_err().contains("truncated file?"), "cut at {cut}");
        }
        let text = String::from_utf8_lossy(&buf).replace("encoding=\"raw\"", "encoding=\"base64\"");
        assert!(read_arrays(text.as_bytes()).unwrap_err().contains("encoding `base64` is not read"));
        assert_eq!(decode_block(&[3, 0, 0, 0, 0, 0, 0, 0, 1, 2, 3], 0, 8, "Float64", 1).unwrap_err(), "3 bytes where 8 were expected (1 values of 8 bytes)");
        assert!(decode_block(&[0; 4], 0, 8, "Float64", 1).unwrap_err().contains("truncated"));
        assert_eq!(decode_block(&[2, 0, 0, 0, 7, 250], 0, 4, "UInt8", 2).unwrap(), [7.0, 250.0]);
    }
}
