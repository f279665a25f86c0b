//! `esker sweep SWEEP.ron [--out DIR] [--jobs J] [--shard i/n] [--resume] [--merge [--partial]]`: one scenario
//! over a list of parameter values, in parallel, with a table, a linear fit and figures
//! (the paper's N sweep, Figs 5 and 7).
//!
//! Each value runs as a full `esker run` into `DIR/runs/<label>=<value>/`. The table is
//! built from those folders (`esker_analysis::sweep`), so a sweep split over machines
//! with `--shard i/n` is completed by copying the run folders into one `DIR` and running
//! `esker sweep SWEEP.ron --out DIR --merge`.
//!
//! A sweep of hours-long runs outlives the machine it started on: each run saves
//! checkpoints, and `--resume` continues every run folder that holds one (`restart.json`),
//! keeps every run that completed and starts the others. Without `--resume` a sweep is
//! refused before it starts if a run folder holds an interrupted run, so that a
//! checkpoint is never overwritten by accident.
//!
//! `--merge --partial` is the first look at a campaign still under way: it takes the
//! runs that completed, lists the ones it left out (missing, running, stopped at a
//! checkpoint), and says so in the figures' titles and in `fit.json` (`partial`), so
//! that a table of some of the values is never mistaken for the sweep's.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use anyhow::{anyhow, bail, Context, Result};
use esker_analysis::linear_fit;
use esker_analysis::sweep::{self, parse_shard, RunResult, SweepSpec};
use esker_analysis::units::{axis_label, observable_unit};
use esker_core::scenario::LoadedScenario;

use super::{load, pool};
use crate::figures::{chart, Series, Style};
use crate::CmdResult;

/// `esker sweep`.
pub fn sweep(
    file: &Path,
    out: Option<PathBuf>,
    jobs: Option<usize>,
    shard: Option<String>,
    merge: bool,
    resume: bool,
    partial: bool,
) -> CmdResult {
    let text = std::fs::read_to_string(file).with_context(|| format!("cannot read {}", file.display()))?;
    let spec = SweepSpec::parse(&text, file)?;
    if spec.values.is_empty() {
        bail!("{}: the sweep lists no values", file.display());
    }
    let scenario = spec.scenario_path(file);
    let out = out.unwrap_or_else(|| PathBuf::from("runs").join(&spec.name));
    // Validate every run up front, so a typo fails before hours of computing.
    let mut loaded = Vec::new();
    for &v in &spec.values {
        loaded.push((v, load(&scenario, &spec.run_overrides(v))?));
    }
    if !merge {
        let (si, sn) = match &shard {
            Some(s) => parse_shard(s)?,
            None => (1, 1),
        };
        let mine: Vec<_> = loaded.iter().enumerate().filter(|(k, _)| k % sn == si - 1).map(|(_, x)| x).collect();
        let runs: Vec<(String, PathBuf, &LoadedScenario)> =
            mine.iter().map(|(v, l)| (format!("{} = {v:e}", spec.label), spec.run_dir(&out, *v), l)).collect();
        eprintln!(
            "esker sweep `{}`: {} runs of {}{}",
            spec.name,
            mine.len(),
            scenario.display(),
            shard.as_ref().map(|s| format!(", shard {s}")).unwrap_or_default()
        );
        if !resume {
            let interrupted: Vec<String> = runs.iter().filter(|(_, d, _)| d.join("restart.json").exists()).map(|(_, d, _)| d.display().to_string()).collect();
            if !interrupted.is_empty() {
                bail!(
                    "{} interrupted run(s) with a checkpoint in {}: {}; nothing was changed. `esker sweep {} --resume` continues them (and keeps the completed runs); remove a folder to start that run over",
                    interrupted.len(),
                    out.display(),
                    interrupted.join(", "),
                    file.display()
                );
            }
        }
        run_parallel_with(&runs, jobs, resume)?;
        if sn > 1 {
            eprintln!("shard {si}/{sn} done; copy every shard's {}/runs into one folder and run with --merge", out.display());
            return Ok(0);
        }
    }
    if partial {
        let found = sweep::gather(&out, &spec, true);
        for why in &found.left_out {
            eprintln!("left out: {why}");
        }
        if found.results.is_empty() {
            bail!("--partial: none of the {} runs under {} has completed", spec.values.len(), out.display());
        }
        let part = Partial { taken: found.results.len(), of: spec.values.len(), left_out: found.left_out };
        eprintln!("partial merge: {} of the sweep's {} values", part.taken, part.of);
        return write_outputs(&out, &spec, &found.results, Some(&part));
    }
    let results = sweep::collect(&out, &spec)?;
    write_outputs(&out, &spec, &results, None)
}

/// A merge of only some of a sweep's values (`--merge --partial`): how many were taken
/// of how many, and why each other one was left out.
struct Partial {
    taken: usize,
    of: usize,
    left_out: Vec<String>,
}

impl Partial {
    /// The note on a figure's title, e.g. ` (partial: 3 of 8 values)`.
    fn title_note(part: Option<&Partial>) -> String {
        part.map(|p| format!(" (partial: {} of {} values)", p.taken, p.of)).unwrap_or_default()
    }
}

/// Runs scenarios into their folders, `jobs` at a time (default: one per core, each on
/// cores/jobs threads), after building each distinct scenario once so that shared
/// preparation stages are run and cached before the parallel runs. `runs` holds
/// (label for the log, output folder, scenario). Fails if a run could not start; a run
/// that starts and fails leaves its status in its folder's summary.json.
pub fn run_parallel(runs: &[(String, PathBuf, &LoadedScenario)], jobs: Option<usize>) -> Result<()> {
    run_parallel_with(runs, jobs, false)
}

/// What `--resume` does with one run folder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Resumption {
    /// Nothing of this run there (or a run that stopped before its first checkpoint):
    /// run it from the start.
    Start,
    /// An interrupted run with a checkpoint: continue it.
    Continue,
    /// The run completed: keep its results.
    Keep,
}

/// Decides what `--resume` does with `dir`: a checkpoint (`restart.json`) is continued;
/// a summary whose status is `completed` is kept; anything else starts over.
pub fn resumption(dir: &Path) -> Resumption {
    if dir.join("restart.json").exists() {
        return Resumption::Continue;
    }
    let completed = std::fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .is_some_and(|v| v.get("status").and_then(|s| s.as_str()) == Some("completed"));
    if completed {
        Resumption::Keep
    } else {
        Resumption::Start
    }
}

/// [`run_parallel`], continuing interrupted runs and keeping completed ones when
/// `resume` is set ([`resumption`]).
pub fn run_parallel_with(runs: &[(String, PathBuf, &LoadedScenario)], jobs: Option<usize>, resume: bool) -> Result<()> {
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let jobs = jobs.unwrap_or(cores).clamp(1, runs.len().max(1));
    let threads = (cores / jobs).max(1);
    eprintln!("  {} runs: {jobs} jobs × {threads} threads", runs.len());
    let mut prepared: Vec<&Path> = Vec::new();
    for (_, _, l) in runs {
        if !prepared.contains(&l.path.as_path()) {
            prepared.push(&l.path);
            let pool = pool(Some(cores))?;
            pool.install(|| esker_core::assemble::build_model(l)).map_err(|e| anyhow!("{e}"))?;
        }
    }
    let next = AtomicUsize::new(0);
    let failures = Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..jobs {
            s.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::SeqCst);
                let Some((label, dir, l)) = runs.get(k) else { break };
                let what = if resume { resumption(dir) } else { Resumption::Start };
                if what == Resumption::Keep {
                    eprintln!("  {label}: completed earlier, kept ({})", dir.display());
                    continue;
                }
                let run = if what == Resumption::Continue {
                    eprintln!("  {label}: resuming → {}", dir.display());
                    super::run::execute_resume(l, dir, Some(threads), false)
                } else {
                    eprintln!("  {label}: running → {}", dir.display());
                    super::run::execute(l, dir, Some(threads), false)
                };
                match run {
                    Ok(o) => eprintln!("  {label}: {:?} in {:.1} s", o.status, o.wall_time_s),
                    Err(e) => failures.lock().unwrap().push(format!("{label}: {e:#}")),
                }
            });
        }
    });
    let failures = failures.into_inner().unwrap();
    if !failures.is_empty() {
        bail!("some runs could not start:\n{}", failures.join("\n"));
    }
    Ok(())
}

/// Writes the sweep's table (`sweep.csv`, and printed), its fit (`fit.json`) and its
/// figures (the observable against the parameter, with the fit and the reference line;
/// the time series of every run); exit status 1 if a run did not complete.
fn write_outputs(out: &Path, spec: &SweepSpec, results: &[RunResult], part: Option<&Partial>) -> CmdResult {
    std::fs::create_dir_all(out)?;
    std::fs::write(out.join("sweep.csv"), sweep::table_csv(spec, results))?;
    print_table(spec, results);
    // Units: the sweep file's, else those the modules declare for the observable.
    let obs_unit =
        if spec.observable_unit.is_empty() { observable_unit(&spec.observable).unwrap_or("") } else { spec.observable_unit.as_str() };
    let pts: Vec<(f64, f64)> = results.iter().map(|r| (r.parameter, r.value)).collect();
    let mut fitted = false;
    let mut figure = vec![Series { label: format!("{} (runs)", spec.observable), points: pts.clone(), style: Style::Points }];
    if spec.fit {
        match fit_line(out, spec, &pts, obs_unit, part) {
            Ok(line) => {
                figure.push(line);
                fitted = true;
            }
            // A partial merge early in a campaign may have too few runs for a line: the
            // table and figures are still worth having.
            Err(e) if part.is_some() => eprintln!("no fit yet: {e:#}"),
            Err(e) => return Err(e),
        }
    }
    if let Some(r) = &spec.reference {
        figure.push(reference_line(spec, r, obs_unit));
    }
    chart(
        &out.join(format!("{}.png", spec.observable)),
        &format!("{}: {} against {}{}", spec.name, spec.observable, spec.label, Partial::title_note(part)),
        &axis_label(&spec.label, Some(&spec.unit)),
        &axis_label(&spec.observable, Some(obs_unit)),
        &figure,
        true,
    )?;
    if let Some(series) = &spec.series {
        series_figure(out, spec, results, series, part)?;
    }
    println!("wrote {}/sweep.csv{} and figures", out.display(), if fitted { ", fit.json" } else { "" });
    let failed = results.iter().filter(|r| r.status != "completed").count();
    Ok(if failed > 0 { 1 } else { 0 })
}

/// Prints the sweep's table: parameter, observable, time to steady state and wall time
/// of each run, with its status.
fn print_table(spec: &SweepSpec, results: &[RunResult]) {
    println!("{:>10} {:>14} {:>16} {:>10}", format!("{} [{}]", spec.label, spec.unit), spec.observable, "time to steady", "wall time");
    for r in results {
        println!(
            "{:>10} {:>14.5} {:>16} {:>9.1}s  {}",
            r.parameter,
            r.value,
            r.time_to_steady.map(|t| format!("{t:.3} s")).unwrap_or_else(|| "not steady".into()),
            r.wall_time_s,
            r.status
        );
    }
}

/// The linear fit observable = a · parameter + b over the runs whose observable is > 0
/// (`pts`: parameter, observable), written to `fit.json` (with the fit over all runs)
/// and printed; returns its line over the fitted runs' span, for the figure.
fn fit_line(out: &Path, spec: &SweepSpec, pts: &[(f64, f64)], obs_unit: &str, part: Option<&Partial>) -> Result<Series> {
    let open: Vec<(f64, f64)> = pts.iter().copied().filter(|p| p.1 > 0.0).collect();
    let fit = linear_fit(&open).ok_or_else(|| anyhow!("cannot fit: need at least two runs with a positive {}", spec.observable))?;
    let all = linear_fit(pts);
    let mut doc = serde_json::json!({
        "a": fit.a, "b": fit.b, "a_std": fit.a_std, "b_std": fit.b_std,
        "model": format!("{} = a * {} + b", spec.observable, spec.label),
        "a_unit": format!("{obs_unit}/{}", spec.unit), "b_unit": obs_unit,
        "points": open.len(),
        "excluded": format!("{} runs with {} <= 0 (closed)", pts.len() - open.len(), spec.observable),
        "all_runs": all.map(|f| serde_json::json!({"a": f.a, "b": f.b, "a_std": f.a_std, "b_std": f.b_std, "points": pts.len()})),
        "reference": spec.reference,
    });
    if let Some(p) = part {
        doc["partial"] = serde_json::json!({"values_taken": p.taken, "values_in_sweep": p.of, "left_out": p.left_out});
    }
    std::fs::write(out.join("fit.json"), serde_json::to_string_pretty(&doc)?)?;
    println!(
        "fit over the {} runs with {} > 0: {} = a·{} + b with a = {:.4e} ± {:.2e} {}/{}, b = {:.4} ± {:.3} {}",
        open.len(),
        spec.observable,
        spec.observable,
        spec.label,
        fit.a,
        fit.a_std,
        obs_unit,
        spec.unit,
        fit.b,
        fit.b_std,
        obs_unit
    );
    if let Some(f) = all {
        println!("fit over all {} runs: a = {:.4e} ± {:.2e}, b = {:.4} ± {:.3}", pts.len(), f.a, f.a_std, f.b, f.b_std);
    }
    let (lo, hi) = parameter_span(&open);
    let a_unit = slope_unit(spec, obs_unit);
    // With two runs the deviations are not defined (NaN): the legend says so rather
    // than printing `± NaN`.
    let label = if fit.a_std.is_finite() && fit.b_std.is_finite() {
        format!(
            "fit over {} > 0: a = {:.3e} ± {:.1e}{a_unit}, b = {:.3} ± {:.2}{}",
            spec.observable,
            fit.a,
            fit.a_std,
            fit.b,
            fit.b_std,
            unit_suffix(obs_unit)
        )
    } else {
        format!("fit over {} > 0: a = {:.3e}{a_unit}, b = {:.3}{} ({} runs: no std)", spec.observable, fit.a, fit.b, unit_suffix(obs_unit), open.len())
    };
    Ok(Series { label, points: vec![(lo, fit.a * lo + fit.b), (hi, fit.a * hi + fit.b)], style: Style::Line })
}

/// The sweep file's reference line observable = a · parameter + b, printed; returns it
/// over the sweep's whole span of values (not only the runs at hand, so that a partial
/// merge of one run still shows the line), for the figure.
fn reference_line(spec: &SweepSpec, r: &sweep::ReferenceLine, obs_unit: &str) -> Series {
    let values: Vec<(f64, f64)> = spec.values.iter().map(|v| (v * spec.scale, 0.0)).collect();
    let (lo, hi) = parameter_span(&values);
    let a_unit = slope_unit(spec, obs_unit);
    println!("reference, {}: a = {:.4e}{a_unit}, b = {:.4}{}", r.label, r.a, r.b, unit_suffix(obs_unit));
    Series {
        label: format!("{}: a = {:.3e}{a_unit}, b = {:.3}{}", r.label, r.a, r.b, unit_suffix(obs_unit)),
        points: vec![(lo, r.a * lo + r.b), (hi, r.a * hi + r.b)],
        style: Style::Line,
    }
}

/// The least and greatest parameter of the points (parameter, observable).
fn parameter_span(pts: &[(f64, f64)]) -> (f64, f64) {
    pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| (l.min(p.0), h.max(p.0)))
}

/// A unit as it follows a number: " u", or nothing for no unit.
fn unit_suffix(u: &str) -> String {
    if u.is_empty() {
        String::new()
    } else {
        format!(" {u}")
    }
}

/// The unit of a line's slope a, observable unit per parameter unit, as it follows a
/// number.
fn slope_unit(spec: &SweepSpec, obs_unit: &str) -> String {
    if spec.unit.is_empty() {
        unit_suffix(obs_unit)
    } else {
        unit_suffix(&format!("{obs_unit}/{}", spec.unit))
    }
}

/// The figure `SERIES.png`: the time series `series` of every run, one line a run.
fn series_figure(out: &Path, spec: &SweepSpec, results: &[RunResult], series: &str, part: Option<&Partial>) -> Result<()> {
    let lines: Vec<Series> = results
        .iter()
        .map(|r| Series { label: format!("{} = {} {}", spec.label, r.parameter, spec.unit), points: r.series.clone(), style: Style::Line })
        .collect();
    chart(
        &out.join(format!("{series}.png")),
        &format!("{}: {series} against time{}", spec.name, Partial::title_note(part)),
        "time since the stage began [s]",
        &axis_label(series, if spec.series_unit.is_empty() { observable_unit(series) } else { Some(&spec.series_unit) }),
        &lines,
        true,
    )
}
