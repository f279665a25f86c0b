//! A run folder, as `esker run --out DIR` leaves it: `summary.json`, `observables.csv`,
//! the ParaView index and frames, the restart files.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};

use crate::table::{parse_lenient, Table};

/// The files of an earlier run in an output folder that a new run would overwrite or
/// leave stale: the CSV, the ParaView index and frames, the summary, the restart files.
pub fn earlier_outputs(out: &Path) -> Vec<PathBuf> {
    let mut found: Vec<PathBuf> = [
        "observables.csv",
        "observables.before-resume.csv",
        "series.pvd",
        "summary.json",
        "restart.esk",
        "restart.json",
        "restart.tmp",
        "restart.esk.new",
        "restart.json.new",
        "profiles.csv",
    ]
    .iter()
    .map(|n| out.join(n))
    .filter(|p| p.exists())
    .collect();
    if let Ok(entries) = std::fs::read_dir(out.join("snapshots")) {
        let mut frames: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| is_frame(p)).collect();
        frames.sort();
        found.extend(frames);
    }
    found
}

/// Whether a path names a field frame: `<what>_<digits>.vt?` (grains_00003.vtu,
/// fluid_00003.vti).
fn is_frame(p: &Path) -> bool {
    let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
    let stem = name.rsplit_once('.').map_or("", |(s, _)| s);
    let ext = name.rsplit_once('.').map_or("", |(_, e)| e);
    ext.starts_with("vt") && stem.rsplit_once('_').is_some_and(|(_, d)| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()))
}

/// `dir/summary.json`, if it is there and is JSON.
pub fn read_summary(dir: &Path) -> Option<serde_json::Value> {
    std::fs::read_to_string(dir.join("summary.json")).ok().and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
}

/// One line on the run whose results are in `out` (from its summary.json), for messages.
pub fn describe_run(out: &Path) -> String {
    match read_summary(out) {
        Some(v) => format!(
            "a run of `{}` ({} at t = {} s)",
            v["scenario"].as_str().unwrap_or("?"),
            v["status"].as_str().unwrap_or("?"),
            v["time"].as_f64().map_or("?".to_string(), |t| format!("{t:.4}"))
        ),
        None if out.join("restart.json").exists() => "an interrupted run".into(),
        None => "another run's files".into(),
    }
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
    observables: Table,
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
        let observables = parse_lenient(&csv).context("observables.csv")?;
        Ok(Self { summary, status, stage_start: t0, stage_end: t1, steady, window, observables })
    }

    fn col(&self, name: &str) -> Result<usize> {
        self.observables.column(name).ok_or_else(|| anyhow!("observable `{name}` is not in observables.csv"))
    }

    /// (time since the last stage began, value) of an observable over the last stage.
    pub fn series(&self, name: &str) -> Result<Vec<(f64, f64)>> {
        let c = self.col(name)?;
        Ok(self
            .observables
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_folder_gives_its_last_stage_and_steady_mean() {
        let dir = std::env::temp_dir().join(format!("esker-analysis-run-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("snapshots")).unwrap();
        std::fs::write(
            dir.join("summary.json"),
            r#"{"scenario":"s","status":"completed","time":1.0,"wall_time_s":2.5,
               "stages":[{"name":"a","start_time":0.0,"end_time":0.5,"steady":false},
                         {"name":"b","start_time":0.5,"end_time":1.0,"steady":true,"steady_reason":"steady at t = 1: w varied 0 ≤ 1 over the last 0.2 s"}]}"#,
        )
        .unwrap();
        std::fs::write(dir.join("observables.csv"), "time,stage,w\n0e0,a,9\n5e-1,b,1\n7e-1,b,\n8e-1,b,2\n1e0,b,4\n").unwrap();
        std::fs::write(dir.join("snapshots/grains_00000.vtu"), "").unwrap();
        std::fs::write(dir.join("snapshots/notes.txt"), "").unwrap();
        let r = RunFolder::read(&dir).unwrap();
        assert_eq!((r.stage_start, r.stage_end, r.window, r.wall_time_s()), (0.5, 1.0, 0.2, 2.5));
        assert_eq!(r.series("w").unwrap(), vec![(0.0, 1.0), (0.30000000000000004, 2.0), (0.5, 4.0)]);
        assert_eq!(r.steady_mean("w").unwrap(), 3.0);
        assert_eq!(r.time_to_steady(), Some(0.5));
        assert!(r.series("x").is_err());
        assert_eq!(describe_run(&dir), "a run of `s` (completed at t = 1.0000 s)");
        let files: Vec<String> = earlier_outputs(&dir).iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect();
        assert_eq!(files, ["observables.csv", "summary.json", "grains_00000.vtu"]);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
