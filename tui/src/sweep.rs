//! `esker sweep`: one scenario over a list of parameter values, in parallel, with a
//! table, a linear fit and figures (the paper's N sweep, Figs 5 and 7).
//!
//! Each value runs as a full `esker run` into `DIR/runs/<label>=<value>/`. The table is
//! built from those folders, so a sweep split over machines with `--shard i/n` is
//! completed by copying the run folders into one `DIR` and running
//! `esker sweep SWEEP.ron --out DIR --merge`.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use anyhow::{anyhow, bail, Context, Result};
use serde::Deserialize;

use crate::figures::{chart, Series, Style};
use crate::headless;
use esker_core::scenario::LoadedScenario;
use crate::CmdResult;

/// A sweep file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSpec {
    /// Name of the sweep.
    pub name: String,
    /// The scenario (relative to the sweep file).
    pub scenario: String,
    /// The `--set` path of the swept parameter.
    pub parameter: String,
    /// The values, in the scenario's units (SI).
    pub values: Vec<f64>,
    /// Short name of the parameter in tables and figures, e.g. `N`.
    pub label: String,
    /// Unit of the parameter in tables and fits, e.g. `kPa`.
    #[serde(default)]
    pub unit: String,
    /// Factor from the scenario's unit to `unit` (1e-3 for Pa → kPa).
    #[serde(default = "one")]
    pub scale: f64,
    /// The observable whose steady value is the result (e.g. `channel_width`).
    pub observable: String,
    /// Unit of the observable.
    #[serde(default)]
    pub observable_unit: String,
    /// A time series to plot for every value (e.g. `mean_displacement`).
    #[serde(default)]
    pub series: Option<String>,
    /// Unit of the series.
    #[serde(default)]
    pub series_unit: String,
    /// Fit result = a · parameter + b over the runs whose result is positive (for the
    /// channel width: the runs where a channel survives; a closed channel, W = 0, lies
    /// off the linear law). The fit over every run is reported beside it.
    #[serde(default)]
    pub fit: bool,
    /// Extra `--set` overrides applied to every run.
    #[serde(default)]
    pub overrides: Vec<String>,
}

fn one() -> f64 {
    1.0
}

/// One run's result.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// Parameter in the sweep's unit.
    pub parameter: f64,
    /// Result observable (mean over the steady window), in its unit.
    pub value: f64,
    /// Time from the start of the last stage to steady state, s (None: not steady).
    pub time_to_steady: Option<f64>,
    /// Wall time, s.
    pub wall_time_s: f64,
    /// Run status.
    pub status: String,
    /// (time since the last stage began, series value).
    pub series: Vec<(f64, f64)>,
}

/// Linear fit y = a x + b with standard deviations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearFit {
    /// Slope.
    pub a: f64,
    /// Intercept.
    pub b: f64,
    /// Standard deviation of a.
    pub a_std: f64,
    /// Standard deviation of b.
    pub b_std: f64,
}

/// Ordinary least squares with the textbook standard errors (needs ≥ 3 points for the
/// deviations; with 2 they are NaN).
pub fn linear_fit(points: &[(f64, f64)]) -> Option<LinearFit> {
    let n = points.len() as f64;
    if points.len() < 2 {
        return None;
    }
    let mx = points.iter().map(|p| p.0).sum::<f64>() / n;
    let my = points.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = points.iter().map(|p| (p.0 - mx).powi(2)).sum();
    if sxx == 0.0 {
        return None;
    }
    let sxy: f64 = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let a = sxy / sxx;
    let b = my - a * mx;
    let (a_std, b_std) = if points.len() > 2 {
        let s2 = points.iter().map(|p| (p.1 - a * p.0 - b).powi(2)).sum::<f64>() / (n - 2.0);
        ((s2 / sxx).sqrt(), (s2 * (1.0 / n + mx * mx / sxx)).sqrt())
    } else {
        (f64::NAN, f64::NAN)
    };
    Some(LinearFit { a, b, a_std, b_std })
}

fn run_dir(out: &Path, spec: &SweepSpec, value: f64) -> PathBuf {
    // A label such as `dp/dx` must not nest folders.
    let label: String = spec.label.chars().map(|c| if c.is_alphanumeric() || "-_.".contains(c) { c } else { '_' }).collect();
    out.join("runs").join(format!("{label}={value:e}"))
}

/// Parses `i/n` (1-based).
fn parse_shard(s: &str) -> Result<(usize, usize)> {
    let (i, n) = s.split_once('/').ok_or_else(|| anyhow!("--shard expects i/n, e.g. 1/4"))?;
    let (i, n): (usize, usize) = (i.trim().parse()?, n.trim().parse()?);
    if n == 0 || i == 0 || i > n {
        bail!("--shard {s}: need 1 ≤ i ≤ n");
    }
    Ok((i, n))
}

/// `esker sweep`.
pub fn sweep(file: &Path, out: Option<PathBuf>, jobs: Option<usize>, shard: Option<String>, merge: bool) -> CmdResult {
    let text = std::fs::read_to_string(file).with_context(|| format!("cannot read {}", file.display()))?;
    let spec: SweepSpec = esker_core::scenario::parse_ron_text(&text, file).map_err(|e| anyhow!("{e}"))?;
    if spec.values.is_empty() {
        bail!("{}: the sweep lists no values", file.display());
    }
    let scenario = file.parent().unwrap_or(Path::new(".")).join(&spec.scenario);
    let out = out.unwrap_or_else(|| PathBuf::from("runs").join(&spec.name));
    // Validate every run up front, so a typo fails before hours of computing.
    let mut loaded = Vec::new();
    for &v in &spec.values {
        let mut sets = spec.overrides.clone();
        sets.push(format!("{}={v:e}", spec.parameter));
        loaded.push((v, headless::load(&scenario, &sets)?));
    }
    if !merge {
        let (si, sn) = match &shard {
            Some(s) => parse_shard(s)?,
            None => (1, 1),
        };
        let mine: Vec<_> = loaded.iter().enumerate().filter(|(k, _)| k % sn == si - 1).map(|(_, x)| x).collect();
        let runs: Vec<(String, PathBuf, &LoadedScenario)> =
            mine.iter().map(|(v, l)| (format!("{} = {v:e}", spec.label), run_dir(&out, &spec, *v), l)).collect();
        eprintln!(
            "esker sweep `{}`: {} runs of {}{}",
            spec.name,
            mine.len(),
            scenario.display(),
            shard.as_ref().map(|s| format!(", shard {s}")).unwrap_or_default()
        );
        run_parallel(&runs, jobs)?;
        if sn > 1 {
            eprintln!("shard {si}/{sn} done; copy every shard's {}/runs into one folder and run with --merge", out.display());
            return Ok(0);
        }
    }
    let results = collect(&out, &spec)?;
    write_outputs(&out, &spec, &results)
}

fn collect(out: &Path, spec: &SweepSpec) -> Result<Vec<RunResult>> {
    let mut results = Vec::new();
    let mut missing = Vec::new();
    for &v in &spec.values {
        let dir = run_dir(out, spec, v);
        match read_run(&dir, spec, v) {
            Ok(r) => results.push(r),
            Err(e) => missing.push(format!("{}: {e:#}", dir.display())),
        }
    }
    if !missing.is_empty() {
        bail!("missing or unreadable runs (run the missing shards first):\n{}", missing.join("\n"));
    }
    Ok(results)
}

/// Runs scenarios into their folders, `jobs` at a time (default: one per core, each on
/// cores/jobs threads), after building each distinct scenario once so that shared
/// preparation stages are run and cached before the parallel runs. `runs` holds
/// (label for the log, output folder, scenario). Fails if a run could not start; a run
/// that starts and fails leaves its status in its folder's summary.json.
pub fn run_parallel(runs: &[(String, PathBuf, &LoadedScenario)], jobs: Option<usize>) -> Result<()> {
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let jobs = jobs.unwrap_or(cores).clamp(1, runs.len().max(1));
    let threads = (cores / jobs).max(1);
    eprintln!("  {} runs: {jobs} jobs × {threads} threads", runs.len());
    let mut prepared: Vec<&Path> = Vec::new();
    for (_, _, l) in runs {
        if !prepared.contains(&l.path.as_path()) {
            prepared.push(&l.path);
            let pool = headless::pool(Some(cores))?;
            pool.install(|| esker_core::build::build_model(l)).map_err(|e| anyhow!("{e}"))?;
        }
    }
    let next = AtomicUsize::new(0);
    let failures = Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..jobs {
            s.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::SeqCst);
                let Some((label, dir, l)) = runs.get(k) else { break };
                eprintln!("  {label}: running → {}", dir.display());
                match headless::execute(l, dir, Some(threads), false) {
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

/// A run folder written by `esker run --out DIR`: its summary.json and observables.csv,
/// with the last stage's window (the steady window, or its last 10 % when it did not
/// become steady).
pub struct RunFolder {
    /// summary.json.
    pub summary: serde_json::Value,
    /// Run status (`completed`, `stopped`, `failed`).
    pub status: String,
    /// Start of the last stage, s.
    pub stage_start: f64,
    /// End of the last stage, s.
    pub stage_end: f64,
    /// Whether the last stage ended steady.
    pub steady: bool,
    /// The averaging window at the end of the last stage, s.
    pub window: f64,
    header: Vec<String>,
    rows: Vec<Vec<f64>>,
}

impl RunFolder {
    /// Reads `dir`.
    pub fn read(dir: &Path) -> Result<Self> {
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).context("no summary.json")?)?;
        let status = summary["status"].as_str().unwrap_or("unknown").to_string();
        let stage = summary["stages"].as_array().and_then(|s| s.last()).cloned().unwrap_or_default();
        let t0 = stage["start_time"].as_f64().unwrap_or(0.0);
        let t1 = stage["end_time"].as_f64().unwrap_or(0.0);
        let steady = stage["steady"].as_bool().unwrap_or(false);
        let window = if steady {
            stage["steady_reason"]
                .as_str()
                .and_then(|r| r.rsplit("over the last ").next())
                .and_then(|w| w.trim_end_matches(" s").parse::<f64>().ok())
                .unwrap_or(0.1 * (t1 - t0))
        } else {
            0.1 * (t1 - t0)
        };
        let csv = std::fs::read_to_string(dir.join("observables.csv")).context("no observables.csv")?;
        let mut lines = csv.lines();
        let header: Vec<String> = lines.next().unwrap_or("").split(',').map(str::to_string).collect();
        let rows = lines.map(|l| l.split(',').map(|f| f.parse::<f64>().unwrap_or(f64::NAN)).collect()).collect();
        Ok(Self { summary, status, stage_start: t0, stage_end: t1, steady, window, header, rows })
    }

    fn col(&self, name: &str) -> Result<usize> {
        self.header.iter().position(|h| h == name).ok_or_else(|| anyhow!("observable `{name}` is not in observables.csv"))
    }

    /// (time since the last stage began, value) of an observable over the last stage.
    pub fn series(&self, name: &str) -> Result<Vec<(f64, f64)>> {
        let c = self.col(name)?;
        Ok(self
            .rows
            .iter()
            .filter(|r| r[0] >= self.stage_start - 1e-12)
            .filter_map(|r| r.get(c).copied().filter(|y| !y.is_nan()).map(|y| (r[0] - self.stage_start, y)))
            .collect())
    }

    /// Mean of an observable over the window at the end of the last stage.
    pub fn steady_mean(&self, name: &str) -> Result<f64> {
        let from = self.stage_end - self.window - 1e-12 - self.stage_start;
        let win: Vec<f64> = self.series(name)?.into_iter().filter(|p| p.0 >= from).map(|p| p.1).collect();
        if win.is_empty() {
            bail!("no samples of `{name}` in the last stage");
        }
        Ok(win.iter().sum::<f64>() / win.len() as f64)
    }

    /// Time from the start of the last stage to steady state, s (None: not steady).
    pub fn time_to_steady(&self) -> Option<f64> {
        self.steady.then_some(self.stage_end - self.stage_start)
    }

    /// Wall time of the run, s.
    pub fn wall_time_s(&self) -> f64 {
        self.summary["wall_time_s"].as_f64().unwrap_or(f64::NAN)
    }
}

/// Reads one run folder: the result is the mean of the observable over the steady
/// window of the last stage (or over its last 10 % when it did not become steady).
fn read_run(dir: &Path, spec: &SweepSpec, value: f64) -> Result<RunResult> {
    let run = RunFolder::read(dir)?;
    let series = match &spec.series {
        Some(name) => run.series(name).unwrap_or_default(),
        None => Vec::new(),
    };
    Ok(RunResult {
        parameter: value * spec.scale,
        value: run.steady_mean(&spec.observable)?,
        time_to_steady: run.time_to_steady(),
        wall_time_s: run.wall_time_s(),
        status: run.status.clone(),
        series,
    })
}

fn write_outputs(out: &Path, spec: &SweepSpec, results: &[RunResult]) -> CmdResult {
    std::fs::create_dir_all(out)?;
    let unit = |u: &str| if u.is_empty() { String::new() } else { format!("_{u}") };
    let mut csv = format!(
        "{}{},{}{},time_to_steady_s,steady,wall_time_s,status\n",
        spec.label,
        unit(&spec.unit),
        spec.observable,
        unit(&spec.observable_unit)
    );
    for r in results {
        csv.push_str(&format!(
            "{},{},{},{},{},{}\n",
            r.parameter,
            r.value,
            r.time_to_steady.map(|t| t.to_string()).unwrap_or_default(),
            r.time_to_steady.is_some(),
            r.wall_time_s,
            r.status
        ));
    }
    std::fs::write(out.join("sweep.csv"), csv)?;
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
    let pts: Vec<(f64, f64)> = results.iter().map(|r| (r.parameter, r.value)).collect();
    let mut figure = vec![Series { label: format!("{} (runs)", spec.observable), points: pts.clone(), style: Style::Points }];
    if spec.fit {
        let open: Vec<(f64, f64)> = pts.iter().copied().filter(|p| p.1 > 0.0).collect();
        let fit = linear_fit(&open)
            .ok_or_else(|| anyhow!("cannot fit: need at least two runs with a positive {}", spec.observable))?;
        let all = linear_fit(&pts);
        let doc = serde_json::json!({
            "a": fit.a, "b": fit.b, "a_std": fit.a_std, "b_std": fit.b_std,
            "model": format!("{} = a * {} + b", spec.observable, spec.label),
            "a_unit": format!("{}/{}", spec.observable_unit, spec.unit), "b_unit": spec.observable_unit,
            "points": open.len(),
            "excluded": format!("{} runs with {} <= 0 (closed)", pts.len() - open.len(), spec.observable),
            "all_runs": all.map(|f| serde_json::json!({"a": f.a, "b": f.b, "a_std": f.a_std, "b_std": f.b_std, "points": pts.len()})),
        });
        std::fs::write(out.join("fit.json"), serde_json::to_string_pretty(&doc)?)?;
        println!(
            "fit over the {} runs with {} > 0: {} = a·{} + b with a = {:.4e} ± {:.2e} {}/{}, b = {:.4} ± {:.3} {}",
            open.len(),
            spec.observable,
            spec.observable,
            spec.label,
            fit.a,
            fit.a_std,
            spec.observable_unit,
            spec.unit,
            fit.b,
            fit.b_std,
            spec.observable_unit
        );
        if let Some(f) = all {
            println!("fit over all {} runs: a = {:.4e} ± {:.2e}, b = {:.4} ± {:.3}", pts.len(), f.a, f.a_std, f.b, f.b_std);
        }
        let (lo, hi) = open.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| (l.min(p.0), h.max(p.0)));
        figure.push(Series {
            label: format!("fit (W > 0) a = {:.3e}, b = {:.3}", fit.a, fit.b),
            points: vec![(lo, fit.a * lo + fit.b), (hi, fit.a * hi + fit.b)],
            style: Style::Line,
        });
    }
    chart(
        &out.join(format!("{}.png", spec.observable)),
        &format!("{}: {} against {}", spec.name, spec.observable, spec.label),
        &format!("{} [{}]", spec.label, spec.unit),
        &format!("{} [{}]", spec.observable, spec.observable_unit),
        &figure,
        true,
    )?;
    if let Some(series) = &spec.series {
        let lines: Vec<Series> = results
            .iter()
            .map(|r| Series { label: format!("{} = {} {}", spec.label, r.parameter, spec.unit), points: r.series.clone(), style: Style::Line })
            .collect();
        chart(
            &out.join(format!("{series}.png")),
            &format!("{}: {series} against time", spec.name),
            "time since the stage began [s]",
            &if spec.series_unit.is_empty() { series.clone() } else { format!("{series} [{}]", spec.series_unit) },
            &lines,
            true,
        )?;
    }
    println!("wrote {}/sweep.csv{} and figures", out.display(), if spec.fit { ", fit.json" } else { "" });
    let failed = results.iter().filter(|r| r.status != "completed").count();
    Ok(if failed > 0 { 1 } else { 0 })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The textbook ordinary-least-squares standard errors, written independently of
    /// `linear_fit` in the raw-sum form: with D = nΣx² − (Σx)² and s² = SSR/(n − 2),
    /// σ_a² = n s²/D and σ_b² = s² Σx²/D.
    fn textbook(points: &[(f64, f64)]) -> (f64, f64, f64, f64) {
        let n = points.len() as f64;
        let (sx, sy) = points.iter().fold((0.0, 0.0), |(a, b), p| (a + p.0, b + p.1));
        let sxx: f64 = points.iter().map(|p| p.0 * p.0).sum();
        let sxy: f64 = points.iter().map(|p| p.0 * p.1).sum();
        let d = n * sxx - sx * sx;
        let a = (n * sxy - sx * sy) / d;
        let b = (sy * sxx - sx * sxy) / d;
        let ssr: f64 = points.iter().map(|p| (p.1 - a * p.0 - b).powi(2)).sum();
        let s2 = ssr / (n - 2.0);
        (a, b, (n * s2 / d).sqrt(), (s2 * sxx / d).sqrt())
    }

    fn close(x: f64, y: f64, rel: f64) -> bool {
        (x - y).abs() <= rel * y.abs()
    }

    #[test]
    fn linear_fit_recovers_a_line_and_its_uncertainty() {
        let pts: Vec<(f64, f64)> = (0..6).map(|k| (k as f64, 4.6 - 0.118 * k as f64)).collect();
        let f = linear_fit(&pts).unwrap();
        assert!((f.a + 0.118).abs() < 1e-12 && (f.b - 4.6).abs() < 1e-12);
        assert!(f.a_std < 1e-12 && f.b_std < 1e-12);
        // Residuals ±0.1 alternating on x = 0..5. By hand: Sxx = 17.5, Σ(x − x̄)e = −0.3,
        // SSR = 0.06 − 0.3²/17.5, s² = SSR/(6 − 2); σ_a = sqrt(s²/Sxx) = 0.027994,
        // σ_b = sqrt(s² (1/6 + 2.5²/17.5)) = 0.084757. Dividing by n or n − 1 instead of
        // n − 2 changes σ by 18 % or 11 %.
        let noisy: Vec<(f64, f64)> = pts.iter().enumerate().map(|(k, p)| (p.0, p.1 + if k % 2 == 0 { 0.1 } else { -0.1 })).collect();
        let g = linear_fit(&noisy).unwrap();
        let s2: f64 = (0.06 - 0.09 / 17.5) / 4.0;
        let (sa, sb) = ((s2 / 17.5).sqrt(), (s2 * (1.0 / 6.0 + 6.25 / 17.5)).sqrt());
        assert!((sa - 0.027994).abs() < 1e-6 && (sb - 0.084757).abs() < 1e-6, "hand values {sa} {sb}");
        assert!(close(g.a, -0.118 - 0.3 / 17.5, 1e-12), "{g:?}");
        assert!(close(g.a_std, sa, 1e-4) && close(g.b_std, sb, 1e-4), "{g:?} vs σ_a = {sa}, σ_b = {sb}");
        // Unevenly spaced points, values off the axis origin: the same against the
        // raw-sum textbook form.
        let uneven: Vec<(f64, f64)> = [(-40.0, 3.71), (-31.0, 3.02), (-22.5, 2.64), (-12.0, 1.98), (-9.0, 1.41), (-2.0, 1.12), (3.5, 0.61)].to_vec();
        let h = linear_fit(&uneven).unwrap();
        let (a, b, sa, sb) = textbook(&uneven);
        assert!(close(h.a, a, 1e-10) && close(h.b, b, 1e-10), "{h:?} vs a = {a}, b = {b}");
        assert!(close(h.a_std, sa, 1e-4) && close(h.b_std, sb, 1e-4), "{h:?} vs σ_a = {sa}, σ_b = {sb}");
        // Two points fit exactly and have no uncertainty estimate.
        let two = linear_fit(&[(0.0, 1.0), (1.0, 3.0)]).unwrap();
        assert!(close(two.a, 2.0, 1e-12) && two.a_std.is_nan() && two.b_std.is_nan(), "{two:?}");
    }

    #[test]
    fn shards_parse_and_refuse_nonsense() {
        assert_eq!(parse_shard("2/3").unwrap(), (2, 3));
        assert!(parse_shard("0/3").is_err() && parse_shard("4/3").is_err() && parse_shard("x").is_err());
    }
}
