//! Writers: ParaView `.vtu`/`.pvd` (the VTK files themselves through [`crate::vtk`]) and
//! the observables CSV. The CSV and PVD writers are
//! [`Observer`]s that a front end attaches to a run ([`run_writers`]); they know the
//! run's events ([`crate::observer`]), not the runner.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use glam::DVec3;

use crate::observer::{Observer, RunInfo, RunOutcome, Sample};
use crate::vtk;

/// Writes grains as a VTK UnstructuredGrid of points ([`crate::vtk::write_points`]:
/// binary data appended raw, one `VTK_VERTEX` cell per grain), with the scalar and then
/// the vector point data in the order given (`radius` is the active scalar).
pub fn write_vtu_points(
    w: &mut impl Write,
    points: &[DVec3],
    scalars: &[(String, Vec<f64>)],
    vectors: &[(&str, &[DVec3])],
) -> io::Result<()> {
    let arrays: Vec<vtk::Array> = scalars
        .iter()
        .map(|(name, values)| vtk::Array::scalar(name, values))
        .chain(vectors.iter().map(|(name, values)| vtk::Array::vector(name, values)))
        .collect();
    vtk::write_points(w, points, &vtk::Attributes { scalars: Some("radius"), vectors: None, arrays: &arrays })
}

/// The file writers of a run folder `dir`: `observables.csv` ([`CsvWriter`]) and
/// `series.pvd` ([`PvdWriter`]), in that order, for
/// [`Executor::with_writers`](crate::runner::Executor::with_writers).
pub fn run_writers(dir: &Path) -> Vec<Box<dyn Observer>> {
    vec![Box::new(CsvWriter::new(dir)), Box::new(PvdWriter::new(dir))]
}

/// One CSV field as RFC 4180 writes it: as is, or, when it holds a comma, a double
/// quote, CR or LF, in double quotes with its inner quotes doubled (a stage or observable
/// name such as `main, "wet"` stays one cell).
fn csv_field(s: &str) -> std::borrow::Cow<'_, str> {
    if s.contains([',', '"', '\r', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\"")).into()
    } else {
        s.into()
    }
}

fn fmt_value(v: f64) -> String {
    if v.is_nan() {
        String::new()
    } else {
        format!("{v:e}")
    }
}

/// Writes `observables.csv`: `time,stage,<observable>...`, one row per sample, flushed
/// at every row so nothing is lost when a run fails.
pub struct CsvWriter {
    path: PathBuf,
    file: Option<BufWriter<File>>,
}

impl CsvWriter {
    /// A writer for `dir/observables.csv`.
    pub fn new(dir: &Path) -> Self {
        Self { path: dir.join("observables.csv"), file: None }
    }
}

impl Observer for CsvWriter {
    fn on_start(&mut self, info: &RunInfo) -> io::Result<()> {
        let names: Vec<&str> = ["time", "stage"].into_iter().chain(info.observables.iter().map(|o| o.name.as_str())).collect();
        let header = names.iter().map(|n| csv_field(n)).collect::<Vec<_>>().join(",");
        // A resumed run keeps the rows up to its checkpoint and appends. When the columns
        // differ (a newer esker reports more observables), the kept rows are rewritten
        // into the new columns by name (empty where a column is new), and the old file is
        // kept beside as `observables.before-resume.csv`, so no value is lost.
        if let Some(t_resume) = info.resumed_at {
            if let Ok(old) = std::fs::read_to_string(&self.path) {
                // Read with the csv crate (quoted cells, a last row cut short by a kill);
                // a row that does not parse, or whose time is not a number, is dropped.
                let mut rows = csv::ReaderBuilder::new().flexible(true).from_reader(old.as_bytes());
                let old_names = rows.headers().cloned().unwrap_or_default();
                if !old_names.is_empty() {
                    let same = old_names.iter().eq(names.iter().copied());
                    let map: Vec<Option<usize>> = names.iter().map(|n| old_names.iter().position(|o| o == *n)).collect();
                    if !same {
                        std::fs::write(self.path.with_file_name("observables.before-resume.csv"), &old)?;
                    }
                    let mut f = BufWriter::new(File::create(&self.path)?);
                    writeln!(f, "{header}")?;
                    let mut out = csv::WriterBuilder::new().flexible(true).from_writer(f);
                    for row in rows.records().filter_map(Result::ok) {
                        let t: f64 = row.get(0).and_then(|v| v.parse().ok()).unwrap_or(f64::INFINITY);
                        if t <= t_resume * (1.0 + 1e-12) {
                            if same {
                                out.write_record(&row)?;
                            } else {
                                out.write_record(map.iter().map(|k| k.and_then(|k| row.get(k)).unwrap_or("")))?;
                            }
                        }
                    }
                    out.flush()?;
                    drop(out);
                    let f = std::fs::OpenOptions::new().append(true).open(&self.path)?;
                    self.file = Some(BufWriter::new(f));
                    return Ok(());
                }
            }
        }
        let mut f = BufWriter::new(File::create(&self.path)?);
        writeln!(f, "{header}")?;
        f.flush()?;
        self.file = Some(f);
        Ok(())
    }
    fn on_sample(&mut self, s: &Sample) -> io::Result<()> {
        if let Some(f) = self.file.as_mut() {
            write!(f, "{:e},{}", s.time, csv_field(s.stage))?;
            for v in s.values.iter() {
                write!(f, ",{}", fmt_value(*v))?;
            }
            writeln!(f)?;
            f.flush()?;
        }
        Ok(())
    }
    fn on_finish(&mut self, _outcome: &RunOutcome) -> io::Result<()> {
        if let Some(f) = self.file.as_mut() {
            f.flush()?;
        }
        Ok(())
    }
}

/// Maintains `series.pvd`, the ParaView index of the field frames, rewritten after every
/// frame so it is valid at any moment.
pub struct PvdWriter {
    path: PathBuf,
    /// (time, part, file): part is the file's place among the VTK files of its frame
    /// (0: the grains; 1: e.g. the fluid grid), so ParaView reads a frame with several
    /// files as one multiblock dataset.
    entries: Vec<(f64, usize, PathBuf)>,
}

impl PvdWriter {
    /// A writer for `dir/series.pvd`.
    pub fn new(dir: &Path) -> Self {
        Self { path: dir.join("series.pvd"), entries: Vec::new() }
    }

    fn rewrite(&self) -> io::Result<()> {
        let mut f = BufWriter::new(File::create(&self.path)?);
        writeln!(f, "<?xml version=\"1.0\"?>")?;
        writeln!(f, "<VTKFile type=\"Collection\" version=\"0.1\"><Collection>")?;
        for (t, part, p) in &self.entries {
            writeln!(f, "<DataSet timestep=\"{t:e}\" part=\"{part}\" file=\"{}\"/>", p.display())?;
        }
        writeln!(f, "</Collection></VTKFile>")?;
        f.flush()
    }
}

impl Observer for PvdWriter {
    fn on_start(&mut self, info: &RunInfo) -> io::Result<()> {
        // A resumed run keeps the frames written up to its checkpoint.
        if let Some(t_resume) = info.resumed_at {
            let old = std::fs::read_to_string(&self.path).unwrap_or_default();
            for l in old.lines().filter(|l| l.contains("<DataSet")) {
                let attr = |name: &str| l.split(&format!("{name}=\"")).nth(1).and_then(|v| v.split('"').next()).map(str::to_string);
                let (Some(t), Some(part), Some(file)) = (attr("timestep"), attr("part"), attr("file")) else { continue };
                if let (Ok(t), Ok(part)) = (t.parse::<f64>(), part.parse::<usize>()) {
                    if t <= t_resume * (1.0 + 1e-12) {
                        self.entries.push((t, part, PathBuf::from(file)));
                    }
                }
            }
        }
        Ok(())
    }
    fn on_fields(&mut self, time: f64, files: &[PathBuf]) -> io::Result<()> {
        let vtk = |p: &&PathBuf| p.extension().is_some_and(|e| e == "vtu" || e == "vti" || e == "vtr");
        for (part, p) in files.iter().filter(vtk).enumerate() {
            // A frame file written again (a resumed run reuses the stop frame's number)
            // replaces its old entry.
            self.entries.retain(|(_, _, q)| q != p);
            self.entries.push((time, part, p.clone()));
        }
        if !self.entries.is_empty() {
            self.rewrite()?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ObservableInfo;

    fn info(names: &[&'static str], resumed_at: Option<f64>) -> RunInfo {
        RunInfo {
            scenario: "s".into(),
            model: "dem".into(),
            observables: names.iter().map(|n| ObservableInfo::new(*n, "1", "test")).collect(),
            grains: 0,
            stages: vec![],
            total_duration: 2.0,
            resumed_at,
        }
    }

    #[test]
    fn a_resumed_csv_keeps_its_rows_under_new_columns() {
        let dir = std::env::temp_dir().join(format!("esker-csv-resume-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let old = "time,stage,a,b\n0e0,main,1,2\n1e0,main,3,4\n2e0,main,5,6\n";
        std::fs::write(dir.join("observables.csv"), old).unwrap();
        // Same columns: the rows up to the checkpoint stay as they were.
        let mut w = CsvWriter::new(&dir);
        w.on_start(&info(&["a", "b"], Some(1.0))).unwrap();
        drop(w);
        assert_eq!(std::fs::read_to_string(dir.join("observables.csv")).unwrap(), "time,stage,a,b\n0e0,main,1,2\n1e0,main,3,4\n");
        assert!(!dir.join("observables.before-resume.csv").exists());
        // A new column (between the old ones): the kept rows are mapped by name, the new
        // cells are empty, and the file as it was is kept beside.
        std::fs::write(dir.join("observables.csv"), old).unwrap();
        let mut w = CsvWriter::new(&dir);
        w.on_start(&info(&["a", "c", "b"], Some(1.0))).unwrap();
        drop(w);
        assert_eq!(
            std::fs::read_to_string(dir.join("observables.csv")).unwrap(),
            "time,stage,a,c,b\n0e0,main,1,,2\n1e0,main,3,,4\n"
        );
        assert_eq!(std::fs::read_to_string(dir.join("observables.before-resume.csv")).unwrap(), old);
        // Rows cut short (a run killed mid-row), empty cells, quoted cells and a row whose
        // time is not a number; a column dropped by the new esker.
        let old = "time,stage,a,b\n0e0,\"main, first\",1,\n1e0,main,,4\nx,main,9,9\n1e0,ma";
        std::fs::write(dir.join("observables.csv"), old).unwrap();
        let mut w = CsvWriter::new(&dir);
        w.on_start(&info(&["b"], Some(1.0))).unwrap();
        drop(w);
        assert_eq!(std::fs::read_to_string(dir.join("observables.csv")).unwrap(), "time,stage,b\n0e0,\"main, first\",\n1e0,main,4\n1e0,ma,\n");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn stage_and_observable_names_with_commas_and_quotes_round_trip() {
        let dir = std::env::temp_dir().join(format!("esker-csv-quote-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let mut w = CsvWriter::new(&dir);
        w.on_start(&info(&["a", "b,\"c\""], None)).unwrap();
        let values = [1.5, f64::NAN];
        let stages = ["main, \"wet\"", "two\nlines", "plain"];
        for (k, stage) in stages.iter().enumerate() {
            let sample = Sample {
                time: k as f64,
                stage,
                stage_index: k,
                values: &values,
                wall_s: 0.0,
                steps: 0,
                particle_steps: 0,
                progress: 0.0,
                time_step: 1e-3,
            };
            w.on_sample(&sample).unwrap();
        }
        drop(w);
        let text = std::fs::read_to_string(dir.join("observables.csv")).unwrap();
        // Fields that need no quotes (numbers, plain names) are written as before.
        assert!(text.starts_with("time,stage,a,\"b,\"\"c\"\"\"\n0e0,\"main, \"\"wet\"\"\",1.5e0,\n"), "{text}");
        assert!(text.ends_with("2e0,plain,1.5e0,\n"), "{text}");
        let mut r = csv::Reader::from_reader(text.as_bytes());
        assert_eq!(r.headers().unwrap().iter().collect::<Vec<_>>(), ["time", "stage", "a", "b,\"c\""]);
        let rows: Vec<csv::StringRecord> = r.records().map(Result::unwrap).collect();
        assert_eq!(rows.len(), stages.len());
        for (row, stage) in rows.iter().zip(stages) {
            assert_eq!(row.len(), 4);
            assert_eq!(&row[1], stage);
            assert_eq!(&row[2], "1.5e0");
            assert_eq!(&row[3], "");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
