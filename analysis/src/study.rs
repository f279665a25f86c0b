//! Accuracy studies (`esker study accuracy STUDY.ron`): what accuracy costs in time.
//!
//! A study lists knobs. Each knob runs one scenario over a ladder of values of one
//! accuracy setting (a `--set` path: ε, E, the skin, the fluid grid...) or over a list of
//! scenario files (the grain count / domain scale), and measures, for each value, the
//! error of the quantities the science depends on against the knob's reference value
//! (its most accurate setting), and the cost (wall time, particle-steps/s).
//!
//! This module holds the study file's schema, the plan of its runs
//! ([`KnobSpec::plan`]), where they lie (`DIR/runs/<knob>=<value>/`), the errors read
//! back from their folders ([`knob_rows`]) and the `accuracy.csv` / `accuracy.md`
//! tables. Running the study and drawing its figures is the binary's job.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use serde::Deserialize;

use crate::run_folder::RunFolder;
use crate::table::parse_lenient;

/// A study file (`*.study.ron`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudySpec {
    /// Name of the study (default output folder `runs/<name>`).
    pub name: String,
    /// One paragraph on what the study measures.
    #[serde(default)]
    pub description: String,
    /// The knobs, each a ladder of runs.
    pub knobs: Vec<KnobSpec>,
}

/// One accuracy knob.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KnobSpec {
    /// Short name in tables, figures and run folders, e.g. `epsilon`.
    pub label: String,
    /// Unit of the values, for tables.
    #[serde(default)]
    pub unit: String,
    /// The scenario (relative to the study file); with `parameter`.
    #[serde(default)]
    pub scenario: String,
    /// The `--set` path the knob varies.
    #[serde(default)]
    pub parameter: String,
    /// Instead of `scenario` + `parameter`: one scenario file per value (for knobs that
    /// are not one parameter, such as the grain count).
    #[serde(default)]
    pub scenarios: Vec<String>,
    /// The ladder, in the scenario's units.
    pub values: Vec<f64>,
    /// The most accurate value, the reference of the errors (default: the first).
    #[serde(default)]
    pub reference: Option<f64>,
    /// Extra `--set` overrides of every run of this knob.
    #[serde(default)]
    pub overrides: Vec<String>,
    /// What to compare.
    pub quantities: Vec<Quantity>,
}

/// A quantity whose error against the reference run is measured.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub enum Quantity {
    /// Mean of an observable over the steady window of the last stage (e.g. the steady
    /// channel width W_max): error |x − x_ref|.
    Steady(String),
    /// The final value of an observable (summary.json): error |x − x_ref|.
    Final(String),
    /// Time from the start of the last stage to steady state: error |t − t_ref| (empty
    /// when a run did not become steady).
    TimeToSteady,
    /// An observable's time series over the last stage: RMS difference from the
    /// reference's, on the reference's samples over the common time span.
    Curve(String),
    /// A column of the last profile in `profiles.csv` (continuum model: `P_c`, `S`...):
    /// RMS difference from the reference's, interpolated on the reference's nodes.
    Profile(String),
}

impl Quantity {
    /// Name in tables and figure files.
    pub fn name(&self) -> String {
        match self {
            Quantity::Steady(o) => format!("steady {o}"),
            Quantity::Final(o) => format!("final {o}"),
            Quantity::TimeToSteady => "time to steady".into(),
            Quantity::Curve(o) => format!("{o} curve (RMS)"),
            Quantity::Profile(c) => format!("{c} profile (RMS)"),
        }
    }
    /// Name in figure files (`pareto_<stem>.png`).
    pub fn file_stem(&self) -> String {
        let s = match self {
            Quantity::Steady(o) => format!("steady_{o}"),
            Quantity::Final(o) => format!("final_{o}"),
            Quantity::TimeToSteady => "time_to_steady".into(),
            Quantity::Curve(o) => format!("curve_{o}"),
            Quantity::Profile(c) => format!("profile_{c}"),
        };
        s.chars().map(|c| if c.is_ascii_alphanumeric() || c == '_' { c } else { '_' }).collect()
    }
}

/// One row of the result table.
#[derive(Debug, Clone)]
pub struct Row {
    /// Knob label.
    pub knob: String,
    /// Knob value.
    pub value: f64,
    /// Whether this is the reference run.
    pub reference: bool,
    /// Quantity name.
    pub quantity: String,
    /// The measured quantity (scalar quantities; NaN for curves and profiles).
    pub measured: f64,
    /// Absolute error against the reference.
    pub error: f64,
    /// Error relative to the reference's magnitude.
    pub relative_error: f64,
    /// Wall time of the run, s.
    pub wall_time_s: f64,
    /// Particle-steps per second (grain scenes; NaN otherwise).
    pub particle_steps_per_s: f64,
    /// Run status.
    pub status: String,
}

/// `--set` text of a value: integers without an exponent (grid sizes, step intervals).
pub fn value_text(v: f64) -> String {
    if v.fract() == 0.0 && v.abs() < 1e15 {
        format!("{}", v as i64)
    } else {
        format!("{v:e}")
    }
}

/// The run folder of `knob` at value `v` under the study's output folder `out`.
pub fn run_dir(out: &Path, knob: &KnobSpec, v: f64) -> PathBuf {
    out.join("runs").join(format!("{}={v:e}", knob.label))
}

impl KnobSpec {
    /// The value the errors are measured against.
    pub fn reference_value(&self) -> f64 {
        self.reference.unwrap_or(self.values[0])
    }

    /// Every run of the knob, checked: (value, scenario file, `--set` overrides), with
    /// the files relative to the study's folder `dir`.
    pub fn plan(&self, dir: &Path) -> Result<Vec<(f64, PathBuf, Vec<String>)>> {
        if self.values.is_empty() {
            bail!("knob `{}` lists no values", self.label);
        }
        let r = self.reference_value();
        if !self.values.contains(&r) {
            bail!("knob `{}`: the reference {r} is not one of its values", self.label);
        }
        let mut out = Vec::new();
        if !self.scenarios.is_empty() {
            if self.scenarios.len() != self.values.len() || !self.parameter.is_empty() || !self.scenario.is_empty() {
                bail!("knob `{}`: `scenarios` needs one file per value and no `scenario`/`parameter`", self.label);
            }
            for (v, s) in self.values.iter().zip(&self.scenarios) {
                out.push((*v, dir.join(s), self.overrides.clone()));
            }
        } else {
            let (s, p) = (&self.scenario, &self.parameter);
            if s.is_empty() || p.is_empty() {
                bail!("knob `{}` needs `scenario` and `parameter` (or `scenarios`)", self.label);
            }
            for &v in &self.values {
                let mut sets = self.overrides.clone();
                sets.push(format!("{p}={}", value_text(v)));
                out.push((v, dir.join(s), sets));
            }
        }
        Ok(out)
    }
}

impl StudySpec {
    /// Parses a study file's text (`path` for messages).
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        esker_core::scenario::parse_ron_text(text, path).map_err(|e| anyhow!("{e}"))
    }

    /// Every quantity of the study, once, in the order the knobs name them.
    pub fn quantities(&self) -> Vec<Quantity> {
        let mut quantities: Vec<Quantity> = Vec::new();
        for k in &self.knobs {
            for q in &k.quantities {
                if !quantities.contains(q) {
                    quantities.push(q.clone());
                }
            }
        }
        quantities
    }
}

/// Linear interpolation of sorted (x, y) at x (clamped to the ends).
fn interpolate(points: &[(f64, f64)], x: f64) -> f64 {
    if points.is_empty() {
        return f64::NAN;
    }
    let k = points.partition_point(|p| p.0 < x);
    if k == 0 {
        return points[0].1;
    }
    if k == points.len() {
        return points[k - 1].1;
    }
    let (a, b) = (points[k - 1], points[k]);
    if b.0 == a.0 {
        return b.1;
    }
    a.1 + (b.1 - a.1) * (x - a.0) / (b.0 - a.0)
}

/// RMS of `run − reference` on the reference's abscissae within both spans; and the RMS
/// of the reference there (for the relative error).
pub fn rms_difference(reference: &[(f64, f64)], run: &[(f64, f64)]) -> (f64, f64) {
    let (Some(a), Some(b)) = (run.first(), run.last()) else { return (f64::NAN, f64::NAN) };
    let (lo, hi) = (a.0, b.0);
    let mut n = 0usize;
    let mut sd = 0.0;
    let mut sr = 0.0;
    for &(x, y) in reference.iter().filter(|p| p.0 >= lo - 1e-12 && p.0 <= hi + 1e-12) {
        let d = interpolate(run, x) - y;
        sd += d * d;
        sr += y * y;
        n += 1;
    }
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    ((sd / n as f64).sqrt(), (sr / n as f64).sqrt())
}

/// The last profile of a column of `profiles.csv`: (s, value), sorted by s.
fn last_profile(dir: &Path, column: &str) -> Result<Vec<(f64, f64)>> {
    let text = std::fs::read_to_string(dir.join("profiles.csv")).context("no profiles.csv (a continuum run?)")?;
    let table = parse_lenient(&text).context("profiles.csv")?;
    let (ct, cs) = (
        table.column("time").ok_or_else(|| anyhow!("profiles.csv has no time"))?,
        table.column("s").ok_or_else(|| anyhow!("profiles.csv has no s"))?,
    );
    let c = table.column(column).ok_or_else(|| anyhow!("profiles.csv has no column `{column}` (has {})", table.header.join(", ")))?;
    let cell = |r: &Vec<f64>, k: usize| r.get(k).copied().unwrap_or(f64::NAN);
    let t_last = table.rows.iter().map(|r| cell(r, ct)).fold(f64::NEG_INFINITY, f64::max);
    let mut p: Vec<(f64, f64)> = table.rows.iter().filter(|r| cell(r, ct) == t_last).map(|r| (cell(r, cs), cell(r, c))).collect();
    p.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(p)
}

/// What one run gives for a quantity: a scalar, or a curve/profile.
enum Measured {
    Scalar(f64),
    Curve(Vec<(f64, f64)>),
}

fn measure(dir: &Path, run: &RunFolder, q: &Quantity) -> Result<Measured> {
    Ok(match q {
        Quantity::Steady(o) => Measured::Scalar(run.steady_mean(o)?),
        Quantity::Final(o) => {
            Measured::Scalar(run.summary["final"][o.as_str()].as_f64().ok_or_else(|| anyhow!("no final `{o}` in summary.json"))?)
        }
        Quantity::TimeToSteady => Measured::Scalar(run.time_to_steady().unwrap_or(f64::NAN)),
        Quantity::Curve(o) => Measured::Curve(run.series(o)?),
        Quantity::Profile(c) => Measured::Curve(last_profile(dir, c)?),
    })
}

/// Builds the rows of one knob from its run folders.
pub fn knob_rows(out: &Path, knob: &KnobSpec) -> Result<Vec<Row>> {
    let rv = knob.reference_value();
    let ref_dir = run_dir(out, knob, rv);
    let reference = RunFolder::read(&ref_dir).with_context(|| format!("reference run {}", ref_dir.display()))?;
    let mut rows = Vec::new();
    for &v in &knob.values {
        let dir = run_dir(out, knob, v);
        let run = RunFolder::read(&dir).with_context(|| format!("run {}", dir.display()))?;
        let wall = run.wall_time_s();
        let rate = run.summary["particle_steps_per_s"].as_f64().filter(|r| *r > 0.0).unwrap_or(f64::NAN);
        for q in &knob.quantities {
            let (measured, error, relative) = if run.status != "completed" {
                (f64::NAN, f64::NAN, f64::NAN)
            } else {
                match (measure(&ref_dir, &reference, q), measure(&dir, &run, q)) {
                    (Ok(Measured::Scalar(r)), Ok(Measured::Scalar(x))) => ((x), (x - r).abs(), (x - r).abs() / r.abs()),
                    (Ok(Measured::Curve(r)), Ok(Measured::Curve(x))) => {
                        let (e, mag) = rms_difference(&r, &x);
                        (f64::NAN, e, e / mag)
                    }
                    (Err(e), _) | (_, Err(e)) => {
                        eprintln!("  {} = {v:e}, {}: {e:#}", knob.label, q.name());
                        (f64::NAN, f64::NAN, f64::NAN)
                    }
                    _ => unreachable!("a quantity is measured the same way in every run"),
                }
            };
            rows.push(Row {
                knob: knob.label.clone(),
                value: v,
                reference: v == rv,
                quantity: q.name(),
                measured,
                error,
                relative_error: relative,
                wall_time_s: wall,
                particle_steps_per_s: rate,
                status: run.status.clone(),
            });
        }
    }
    Ok(rows)
}

fn num(x: f64) -> String {
    if x.is_nan() {
        String::new()
    } else {
        format!("{x:.6e}")
    }
}

fn short(x: f64) -> String {
    if x.is_nan() {
        "–".into()
    } else if x == 0.0 {
        "0".into()
    } else if (1e-2..1e4).contains(&x.abs()) {
        format!("{:.4}", x).trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        format!("{x:.3e}")
    }
}

/// The CSV table.
pub fn csv(rows: &[Row]) -> String {
    let mut s = String::from("knob,value,reference,quantity,measured,error,relative_error,wall_time_s,particle_steps_per_s,status\n");
    for r in rows {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{}",
            r.knob,
            r.value,
            r.reference,
            r.quantity,
            num(r.measured),
            num(r.error),
            num(r.relative_error),
            num(r.wall_time_s),
            num(r.particle_steps_per_s),
            r.status
        );
    }
    s
}

/// The Markdown table: one line per run and quantity.
pub fn markdown(spec: &StudySpec, knobs: &[KnobSpec], rows: &[Row], total_wall_s: f64) -> String {
    let mut s = format!("### Accuracy study `{}`\n\n", spec.name);
    if !spec.description.is_empty() {
        let _ = writeln!(s, "{}\n", spec.description.trim());
    }
    s.push_str("| knob | value | quantity | measured | error | rel. error | wall time [s] | particle-steps/s | status |\n");
    s.push_str("|---|---|---|---|---|---|---|---|---|\n");
    for r in rows {
        let unit = knobs.iter().find(|k| k.label == r.knob).map(|k| k.unit.as_str()).unwrap_or("");
        let _ = writeln!(
            s,
            "| {} | {}{}{} | {} | {} | {} | {} | {} | {} | {} |",
            r.knob,
            short(r.value),
            if unit.is_empty() { String::new() } else { format!(" {unit}") },
            if r.reference { " (ref.)" } else { "" },
            r.quantity,
            short(r.measured),
            if r.reference { "ref.".into() } else { short(r.error) },
            if r.reference { "".into() } else if r.relative_error.is_nan() { "–".into() } else { format!("{:.2} %", 100.0 * r.relative_error) },
            short(r.wall_time_s),
            short(r.particle_steps_per_s),
            r.status
        );
    }
    if total_wall_s.is_finite() {
        let _ = writeln!(s, "\nTotal wall time of the study: {total_wall_s:.0} s.");
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rms_difference_of_shifted_curves() {
        let r: Vec<(f64, f64)> = (0..11).map(|k| (k as f64 * 0.1, 1.0)).collect();
        let x: Vec<(f64, f64)> = (0..21).map(|k| (k as f64 * 0.05, 1.5)).collect();
        let (e, m) = rms_difference(&r, &x);
        assert!((e - 0.5).abs() < 1e-12 && (m - 1.0).abs() < 1e-12);
        // A shorter run is compared over its own span only.
        let short: Vec<(f64, f64)> = (0..6).map(|k| (k as f64 * 0.1, 1.0 + k as f64 * 0.1)).collect();
        let (e, _) = rms_difference(&r, &short);
        let want = ((0..6).map(|k| (k as f64 * 0.1).powi(2)).sum::<f64>() / 6.0).sqrt();
        assert!((e - want).abs() < 1e-12, "{e} vs {want}");
        assert!(rms_difference(&r, &[]).0.is_nan());
    }

    #[test]
    fn values_are_written_as_the_scenario_reads_them() {
        assert_eq!(value_text(200.0), "200");
        assert_eq!(value_text(0.07), "7e-2");
        assert_eq!(value_text(7e9), "7000000000");
    }
}
