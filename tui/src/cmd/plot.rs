//! `esker plot RUN_DIR NAME... [--compare RUN_DIR]... [--label L]... [--profile [--time T]]
//! [--together] [--out DIR]`: a run's observables against time as PNG figures, the y axis
//! labelled with the observable's unit (`esker_analysis::units`; the bare name for an
//! observable of a plugin library).
//!
//! `--compare` draws other runs' curves on the same axes, one legend entry per run (in the
//! strip below the plot, never over the curves). `--profile` draws the continuum model's
//! `profiles.csv` columns against the distance along the channel s, at the written
//! profile nearest `--time` (default: the last): with `--compare`, the paper's Fig 12 with
//! esker's own closure beside the paper's a, b. `--together` puts every name on one
//! figure; `--log-y` draws the y axis logarithmic (the channel cross-section S).

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use esker_analysis::run_folder::read_summary;
use esker_analysis::table::{parse_lenient, read_observable_columns};
use esker_analysis::units::{axis_label, observable_unit, profile_unit};

use crate::figures::{chart_scaled, Series, Style};
use crate::CmdResult;

/// What `esker plot` is asked for.
pub struct PlotOptions<'a> {
    /// The run folder.
    pub run: &'a Path,
    /// Observables (or, with `profile`, profiles.csv columns) to draw.
    pub observables: &'a [String],
    /// The figures' folder (default: the run folder).
    pub out: Option<&'a Path>,
    /// Other runs drawn on the same axes.
    pub compare: &'a [PathBuf],
    /// Legend labels, one per run (empty: the scenario names).
    pub labels: &'a [String],
    /// Draw profiles.csv columns against s instead of observables against time.
    pub profile: bool,
    /// The profile time, s (default: the last written).
    pub time: Option<f64>,
    /// One figure for all the names.
    pub together: bool,
    /// A logarithmic y axis (values ≤ 0 left out).
    pub log_y: bool,
}

/// A run's curves: name → (x, y) points, and what the x axis is.
struct Curves {
    /// Where the values came from (for messages).
    file: PathBuf,
    /// The names of the columns the file has (for messages).
    available: Vec<String>,
    /// (name, points) of every column.
    columns: Vec<(String, Vec<(f64, f64)>)>,
    /// A note for the report (e.g. the profile's time).
    note: String,
}

impl Curves {
    /// The points of `name`, or an error naming the file and the columns it has.
    fn get(&self, name: &str, what: &str) -> Result<&[(f64, f64)]> {
        let pts = self
            .columns
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, p)| p.as_slice())
            .ok_or_else(|| anyhow!("{}: no {what} `{name}`; available: {}", self.file.display(), self.available.join(", ")))?;
        if pts.is_empty() {
            bail!("{}: `{name}` has no values", self.file.display());
        }
        Ok(pts)
    }
}

/// A run's observables against time (observables.csv).
fn observables(run: &Path) -> Result<Curves> {
    let csv = run.join("observables.csv");
    let (header, cols) = read_observable_columns(&csv)?;
    let available = header[2..].to_vec();
    let columns = header.into_iter().zip(cols).skip(2).collect();
    Ok(Curves { file: csv, available, columns, note: String::new() })
}

/// A run's profile nearest `time` (default: the last one) from profiles.csv (long format:
/// `time,s,...`, one block of rows per written time).
fn profile(run: &Path, time: Option<f64>) -> Result<Curves> {
    let csv = run.join("profiles.csv");
    let text = std::fs::read_to_string(&csv).with_context(|| format!("cannot read {} (profiles are written by the continuum model)", csv.display()))?;
    let table = parse_lenient(&text).with_context(|| format!("cannot read {}", csv.display()))?;
    let (Some(tc), Some(sc)) = (table.column("time"), table.column("s")) else {
        bail!("{}: line 1: not a profiles.csv (no `time` and `s` columns)", csv.display());
    };
    let mut times: Vec<f64> = table.rows.iter().filter_map(|r| r.get(tc).copied()).filter(|t| t.is_finite()).collect();
    times.dedup();
    let chosen = match time {
        None => times.last().copied(),
        Some(t) => times.iter().copied().min_by(|a, b| (a - t).abs().total_cmp(&(b - t).abs())),
    }
    .ok_or_else(|| anyhow!("{}: no profile rows", csv.display()))?;
    let rows: Vec<&Vec<f64>> = table.rows.iter().filter(|r| r.get(tc) == Some(&chosen)).collect();
    let available: Vec<String> = table.header.iter().filter(|h| *h != "time" && *h != "s").cloned().collect();
    let columns = table
        .header
        .iter()
        .enumerate()
        .filter(|(c, _)| *c != tc && *c != sc)
        .map(|(c, h)| (h.clone(), rows.iter().filter_map(|r| Some((*r.get(sc)?, *r.get(c)?))).filter(|p| p.0.is_finite() && p.1.is_finite()).collect()))
        .collect();
    Ok(Curves { file: csv, available, columns, note: format!("profile at t = {chosen} s ({:.3} d)", chosen / 86400.0) })
}

/// The legend labels of the runs: the given ones, else the scenario names, with the
/// folder's name where two runs share one.
fn labels(runs: &[&Path], given: &[String]) -> Result<Vec<String>> {
    if !given.is_empty() {
        if given.len() != runs.len() {
            bail!("{} --label for {} runs (RUN and each --compare): give one per run, or none", given.len(), runs.len());
        }
        return Ok(given.to_vec());
    }
    let name = |r: &Path| read_summary(r).and_then(|v| v["scenario"].as_str().map(str::to_string)).unwrap_or_else(|| r.display().to_string());
    let names: Vec<String> = runs.iter().map(|r| name(r)).collect();
    Ok(runs
        .iter()
        .zip(&names)
        .map(|(r, n)| {
            if names.iter().filter(|m| *m == n).count() > 1 {
                format!("{n} ({})", r.file_name().map_or_else(|| r.display().to_string(), |f| f.to_string_lossy().into_owned()))
            } else {
                n.clone()
            }
        })
        .collect())
}

/// The axis label of several names: `a [u]`, or `a, b [u]` when they share a unit (else
/// each with its own).
fn joint_label(names: &[&String], unit: impl Fn(&str) -> Option<&'static str>) -> String {
    let units: Vec<Option<&str>> = names.iter().map(|n| unit(n)).collect();
    if units.windows(2).all(|w| w[0] == w[1]) {
        axis_label(&names.iter().map(|n| n.as_str()).collect::<Vec<_>>().join(", "), units[0])
    } else {
        names.iter().zip(units).map(|(n, u)| axis_label(n, u)).collect::<Vec<_>>().join(", ")
    }
}

/// `esker plot`.
pub fn plot(o: &PlotOptions<'_>) -> CmdResult {
    let runs: Vec<&Path> = std::iter::once(o.run).chain(o.compare.iter().map(PathBuf::as_path)).collect();
    let labels = labels(&runs, o.labels)?;
    let curves: Vec<Curves> = runs.iter().map(|r| if o.profile { profile(r, o.time) } else { observables(r) }).collect::<Result<_>>()?;
    let (what, unit): (&str, fn(&str) -> Option<&'static str>) = if o.profile { ("profile column", profile_unit) } else { ("observable", observable_unit) };
    let x_label = if o.profile { axis_label("s (along the channel)", profile_unit("s")) } else { "time [s]".to_string() };
    let dir = o.out.unwrap_or(o.run);
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let groups: Vec<Vec<&String>> = if o.together { vec![o.observables.iter().collect()] } else { o.observables.iter().map(|n| vec![n]).collect() };
    for names in groups {
        let mut series = Vec::new();
        for (c, label) in curves.iter().zip(&labels) {
            for n in &names {
                let pts = c.get(n, what)?;
                let label = match (runs.len() > 1, names.len() > 1) {
                    (true, true) => format!("{label}: {n}"),
                    (true, false) => label.clone(),
                    (false, _) => n.to_string(),
                };
                series.push(Series { label, points: pts.to_vec(), style: Style::Line });
            }
        }
        let stem = names.iter().map(|n| n.as_str()).collect::<Vec<_>>().join("+");
        let file = dir.join(if o.profile { format!("profile_{stem}.png") } else { format!("{stem}.png") });
        let shown = names.iter().map(|n| n.as_str()).collect::<Vec<_>>().join(", ");
        let title = match (runs.len(), &curves[0].note) {
            (1, n) if n.is_empty() => format!("{}: {shown}", labels[0]),
            (1, n) => format!("{}: {shown}, {n}", labels[0]),
            (_, n) if n.is_empty() => shown,
            (_, n) => format!("{shown}, {n}"),
        };
        chart_scaled(&file, &title, &x_label, &joint_label(&names, unit), &series, false, o.log_y)?;
        let points: usize = series.iter().map(|s| s.points.len()).sum();
        let left_out = if o.log_y { series.iter().flat_map(|s| &s.points).filter(|p| !(p.1 > 0.0 && p.1.is_finite())).count() } else { 0 };
        let note = if left_out > 0 { format!("; {left_out} values ≤ 0 left out of the log scale") } else { String::new() };
        println!("{} ({} curve{}, {points} points{note})", file.display(), series.len(), if series.len() == 1 { "" } else { "s" });
    }
    for (c, label) in curves.iter().zip(&labels) {
        if !c.note.is_empty() {
            println!("  {label}: {}, {}", c.note, c.file.display());
        }
    }
    Ok(0)
}
