//! Sweeps: one scenario over a list of parameter values (the paper's N sweep, Figs 5 and
//! 7). The sweep file's schema, where each value's run folder lies
//! (`DIR/runs/<label>=<value>/`), what each run gives (the steady mean of the result
//! observable) and the `sweep.csv` table. Running the sweep is the binary's job
//! (`esker sweep`).

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Result};
use serde::Deserialize;

use crate::run_folder::RunFolder;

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
    /// A published line to draw beside the fit, e.g. the paper's Fig 7 fit.
    #[serde(default)]
    pub reference: Option<ReferenceLine>,
}

/// A straight line observable = a · parameter + b from elsewhere (a paper's fit), in the
/// sweep's units (`unit` for the parameter, `observable_unit` for the result), drawn
/// over the swept range for comparison and copied into `fit.json`.
#[derive(Debug, Clone, Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ReferenceLine {
    /// Legend label, e.g. `Damsgaard et al. 2017, Fig 7`.
    pub label: String,
    /// Slope, observable unit per parameter unit (m/kPa for Fig 7).
    pub a: f64,
    /// Intercept, observable unit (m for Fig 7).
    pub b: f64,
}

fn one() -> f64 {
    1.0
}

impl SweepSpec {
    /// Parses a sweep file's text (`path` for messages).
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        esker_core::scenario::parse_ron_text(text, path).map_err(|e| anyhow!("{e}"))
    }

    /// The scenario file, relative to the sweep file `file`.
    pub fn scenario_path(&self, file: &Path) -> PathBuf {
        file.parent().unwrap_or(Path::new(".")).join(&self.scenario)
    }

    /// The `--set` overrides of the run at `value`: the sweep's own, then the parameter.
    pub fn run_overrides(&self, value: f64) -> Vec<String> {
        let mut sets = self.overrides.clone();
        sets.push(format!("{}={value:e}", self.parameter));
        sets
    }

    /// The run folder of `value` under the sweep's output folder `out`.
    pub fn run_dir(&self, out: &Path, value: f64) -> PathBuf {
        // A label such as `dp/dx` must not nest folders.
        let label: String = self.label.chars().map(|c| if c.is_alphanumeric() || "-_.".contains(c) { c } else { '_' }).collect();
        out.join("runs").join(format!("{label}={value:e}"))
    }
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

/// Parses `i/n` (1-based).
pub fn parse_shard(s: &str) -> Result<(usize, usize)> {
    let (i, n) = s.split_once('/').ok_or_else(|| anyhow!("--shard expects i/n, e.g. 1/4"))?;
    let (i, n): (usize, usize) = (i.trim().parse()?, n.trim().parse()?);
    if n == 0 || i == 0 || i > n {
        bail!("--shard {s}: need 1 ≤ i ≤ n");
    }
    Ok((i, n))
}

/// Reads one run folder: the result is the mean of the observable over the steady
/// window of the last stage (or over its last 10 % when it did not become steady).
pub fn read_run(dir: &Path, spec: &SweepSpec, value: f64) -> Result<RunResult> {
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

/// Every value's result from the run folders under `out`; an error lists the missing or
/// unreadable ones.
pub fn collect(out: &Path, spec: &SweepSpec) -> Result<Vec<RunResult>> {
    let found = gather(out, spec, false);
    if !found.left_out.is_empty() {
        bail!("missing or unreadable runs (run the missing shards first):\n{}", found.left_out.join("\n"));
    }
    Ok(found.results)
}

/// What [`gather`] found under a sweep's output folder.
#[derive(Debug, Clone)]
pub struct Gathered {
    /// The results of the runs taken, in the order of the sweep's values.
    pub results: Vec<RunResult>,
    /// One line per value left out: its folder and why (no folder, unreadable, or, when
    /// only completed runs are taken, its status and how far it got).
    pub left_out: Vec<String>,
}

/// The results of the run folders under `out`, in the order of the sweep's values.
/// With `completed_only`, a run whose status is not `completed` (still running,
/// stopped at a checkpoint, failed) is left out as well, with its status and the time it
/// reached: the partial merge of a campaign that is still going (`esker sweep --merge
/// --partial`), whose table and fit must not mix finished and unfinished runs.
pub fn gather(out: &Path, spec: &SweepSpec, completed_only: bool) -> Gathered {
    let mut results = Vec::new();
    let mut left_out = Vec::new();
    for &v in &spec.values {
        let dir = spec.run_dir(out, v);
        if !dir.is_dir() {
            left_out.push(format!("{}: not run yet (no folder)", dir.display()));
            continue;
        }
        match read_run(&dir, spec, v) {
            Ok(r) if completed_only && r.status != "completed" => {
                let reached = RunFolder::read(&dir).ok().and_then(|f| f.summary["time"].as_f64());
                let at = reached.map(|t| format!(" at t = {t:.4} s")).unwrap_or_default();
                left_out.push(format!("{}: not finished (status `{}`{at})", dir.display(), r.status));
            }
            Ok(r) => results.push(r),
            Err(e) => left_out.push(format!("{}: {e:#}", dir.display())),
        }
    }
    Gathered { results, left_out }
}

/// The `sweep.csv` table.
pub fn table_csv(spec: &SweepSpec, results: &[RunResult]) -> String {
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
    csv
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_parse_and_refuse_nonsense() {
        assert_eq!(parse_shard("2/3").unwrap(), (2, 3));
        assert!(parse_shard("0/3").is_err() && parse_shard("4/3").is_err() && parse_shard("x").is_err());
    }

    /// A run folder with a summary of `status` that reached `t_end` and a channel width
    /// of `w` throughout.
    fn fake_run(dir: &Path, status: &str, t_end: f64, w: f64) {
        std::fs::create_dir_all(dir).unwrap();
        let summary = format!(
            r#"{{"scenario":"s","status":"{status}","time":{t_end},"wall_time_s":1.0,
                "stages":[{{"name":"main","start_time":0.0,"end_time":{t_end},"steady":false}}]}}"#
        );
        std::fs::write(dir.join("summary.json"), summary).unwrap();
        std::fs::write(dir.join("observables.csv"), format!("time,stage,w\n0e0,main,{w}\n{t_end:e},main,{w}\n")).unwrap();
    }

    #[test]
    fn a_partial_gather_takes_only_the_completed_runs_and_says_why_it_left_the_others() {
        let out = std::env::temp_dir().join(format!("esker-analysis-sweep-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let text = r#"(name: "s", scenario: "x.ron", parameter: "p", values: [1.0, 2.0, 3.0, 4.0, 5.0], label: "N", observable: "w")"#;
        let spec = SweepSpec::parse(text, Path::new("s.sweep.ron")).unwrap();
        fake_run(&spec.run_dir(&out, 1.0), "completed", 2.0, 5.0);
        fake_run(&spec.run_dir(&out, 2.0), "stopped", 1.25, 7.0);
        fake_run(&spec.run_dir(&out, 4.0), "completed", 3.0, 2.0);
        // 3.0 has no folder; an empty folder has no summary.
        std::fs::create_dir_all(spec.run_dir(&out, 5.0)).unwrap();

        let all = gather(&out, &spec, false);
        assert_eq!(all.results.iter().map(|r| (r.parameter, r.value)).collect::<Vec<_>>(), [(1.0, 5.0), (2.0, 7.0), (4.0, 2.0)]);
        assert_eq!(all.left_out.len(), 2, "{:?}", all.left_out);
        assert!(all.left_out[1].contains("N=5e0") && all.left_out[1].contains("no summary.json"), "{:?}", all.left_out);

        let done = gather(&out, &spec, true);
        assert_eq!(done.results.iter().map(|r| (r.parameter, r.value)).collect::<Vec<_>>(), [(1.0, 5.0), (4.0, 2.0)]);
        assert_eq!(done.left_out.len(), 3, "{:?}", done.left_out);
        assert!(done.left_out[0].contains("N=2e0") && done.left_out[0].contains("not finished (status `stopped` at t = 1.2500 s)"), "{:?}", done.left_out);
        assert!(done.left_out[1].contains("N=3e0") && done.left_out[1].contains("not run yet (no folder)"), "{:?}", done.left_out);

        let err = collect(&out, &spec).unwrap_err().to_string();
        assert!(err.contains("missing or unreadable runs") && err.contains("N=3e0"), "{err}");
        let _ = std::fs::remove_dir_all(&out);
    }

    #[test]
    fn run_folders_do_not_nest_on_a_slash() {
        let text = r#"(name: "s", scenario: "x.ron", parameter: "p", values: [1.0], label: "dp/dx", observable: "w")"#;
        let spec = SweepSpec::parse(text, Path::new("s.sweep.ron")).unwrap();
        assert_eq!(spec.run_dir(Path::new("out"), -100.0), Path::new("out/runs/dp_dx=-1e2"));
        assert_eq!(spec.run_overrides(5e3), ["p=5e3"]);
        assert_eq!(spec.scenario_path(Path::new("a/s.sweep.ron")), Path::new("a/x.ron"));
    }
}
