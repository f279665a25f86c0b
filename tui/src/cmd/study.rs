//! `esker study accuracy STUDY.ron [--out DIR] [--jobs J] [--merge]`: what accuracy
//! costs in time.
//!
//! The study file, its runs' folders (`DIR/runs/<knob>=<value>/`) and the error tables
//! are `esker_analysis::study`; this command loads and runs the knobs' scenarios through
//! the sweep's machinery ([`super::sweep::run_parallel`]) and writes `DIR/accuracy.csv`,
//! `DIR/accuracy.md` and one PNG per quantity, `DIR/pareto_<quantity>.png`: error against
//! wall time, one line per knob.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use esker_analysis::study::{self, knob_rows, markdown, run_dir, KnobSpec, Quantity, Row, StudySpec};
use esker_analysis::units::{axis_label, observable_unit};
use esker_core::scenario::LoadedScenario;

use super::load;
use super::sweep::run_parallel;
use crate::figures::{chart, Series, Style};
use crate::CmdResult;

/// Loads (and so validates) every run of a knob.
fn load_knob(knob: &KnobSpec, dir: &Path) -> Result<Vec<(f64, LoadedScenario)>> {
    let mut out = Vec::new();
    for (v, file, sets) in knob.plan(dir)? {
        out.push((v, load(&file, &sets)?));
    }
    Ok(out)
}

fn write_outputs(out: &Path, spec: &StudySpec, rows: &[Row], total_wall_s: f64) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(out)?;
    std::fs::write(out.join("accuracy.csv"), study::csv(rows))?;
    std::fs::write(out.join("accuracy.md"), markdown(spec, &spec.knobs, rows, total_wall_s))?;
    let mut figures = Vec::new();
    for q in &spec.quantities() {
        let name = q.name();
        let series: Vec<Series> = spec
            .knobs
            .iter()
            .filter(|k| k.quantities.contains(q))
            .map(|k| {
                let mut pts: Vec<(f64, f64)> = rows
                    .iter()
                    .filter(|r| r.knob == k.label && r.quantity == name && r.error.is_finite() && r.wall_time_s.is_finite())
                    .map(|r| (r.wall_time_s, r.error))
                    .collect();
                pts.sort_by(|a, b| a.0.total_cmp(&b.0));
                Series { label: k.label.clone(), points: pts, style: Style::Line }
            })
            .filter(|s| !s.points.is_empty())
            .collect();
        if series.is_empty() {
            continue;
        }
        let path = out.join(format!("pareto_{}.png", q.file_stem()));
        // The errors are absolute, in the quantity's unit (a profile's columns have none
        // in the table).
        let unit = match q {
            Quantity::Steady(o) | Quantity::Final(o) | Quantity::Curve(o) => observable_unit(o),
            Quantity::TimeToSteady => Some("s"),
            Quantity::Profile(_) => None,
        };
        let y = axis_label(&format!("error of {name}"), unit);
        chart(&path, &format!("{}: error of {name} against cost", spec.name), "wall time [s]", &y, &series, true)?;
        figures.push(path);
    }
    Ok(figures)
}

/// `esker study accuracy STUDY.ron [--out DIR] [--jobs J] [--merge]`.
pub fn accuracy(file: &Path, out: Option<PathBuf>, jobs: Option<usize>, merge: bool) -> CmdResult {
    let started = Instant::now();
    let text = std::fs::read_to_string(file).with_context(|| format!("cannot read {}", file.display()))?;
    let spec = StudySpec::parse(&text, file)?;
    if spec.knobs.is_empty() {
        bail!("{}: the study lists no knobs", file.display());
    }
    let dir = file.parent().unwrap_or(Path::new("."));
    let out = out.unwrap_or_else(|| PathBuf::from("runs").join(&spec.name));
    // Load every run first, so a typo fails before any computing.
    let mut loaded = Vec::new();
    for k in &spec.knobs {
        for (v, l) in load_knob(k, dir).with_context(|| format!("knob `{}`", k.label))? {
            loaded.push((format!("{} = {v:e}", k.label), run_dir(&out, k, v), l));
        }
    }
    if !merge {
        eprintln!("esker study accuracy `{}`: {} knobs, {} runs → {}", spec.name, spec.knobs.len(), loaded.len(), out.display());
        let runs: Vec<(String, PathBuf, &LoadedScenario)> = loaded.iter().map(|(a, b, c)| (a.clone(), b.clone(), c)).collect();
        run_parallel(&runs, jobs)?;
    }
    let mut rows = Vec::new();
    for k in &spec.knobs {
        rows.extend(knob_rows(&out, k)?);
    }
    let total = if merge { f64::NAN } else { started.elapsed().as_secs_f64() };
    let figures = write_outputs(&out, &spec, &rows, total)?;
    print!("{}", markdown(&spec, &spec.knobs, &rows, total));
    println!(
        "wrote {0}/accuracy.csv, {0}/accuracy.md and {1} figures{2}",
        out.display(),
        figures.len(),
        if total.is_finite() { format!(" in {total:.0} s") } else { String::new() }
    );
    let failed = rows.iter().filter(|r| r.status != "completed").count();
    Ok(if failed > 0 { 1 } else { 0 })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_quick_study_parses_and_loads() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/studies/quick.study.ron");
        let text = std::fs::read_to_string(&path).unwrap();
        let spec = StudySpec::parse(&text, &path).unwrap();
        for k in &spec.knobs {
            load_knob(k, path.parent().unwrap()).unwrap_or_else(|e| panic!("knob {}: {e:#}", k.label));
        }
    }
}
