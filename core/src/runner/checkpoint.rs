//! Checkpoints of a run: where and how often they are taken ([`CheckpointSpec`]), the
//! `restart.json` format of the stage loop's state ([`RunProgress`]) beside the model's
//! `restart.esk`, the sample history it carries, and atomic writes.

use std::io;
use std::path::{Path, PathBuf};

use crate::model::Model;
use crate::observer::StageReport;

/// Where and how often a run saves the point it can be resumed from.
#[derive(Debug, Clone)]
pub struct CheckpointSpec {
    /// Folder of `restart.esk` (the model) and `restart.json` (the run's progress).
    pub dir: PathBuf,
    /// Wall-clock seconds between checkpoints (None: only at a stop).
    pub interval_s: Option<f64>,
    /// Continue from the checkpoint in `dir` instead of starting afresh.
    pub resume: bool,
    /// Identity of the trajectory ([`crate::prepare::run_key`]: text, overrides other than
    /// stop rules, plugins, preparations), stored in `restart.json`: a checkpoint of
    /// another is refused.
    pub key: u64,
    /// Identity of the whole scenario, stop rules included ([`crate::prepare::cache_key`]),
    /// written into `summary.json` for `esker prepare --adopt`.
    pub scenario_key: u64,
}

/// The run's own state at a checkpoint (`restart.json`, next to the model's
/// `restart.esk`): enough to continue the stage loop where it was.
#[derive(serde::Serialize, serde::Deserialize)]
pub(crate) struct RunProgress {
    pub(crate) format: String,
    pub(crate) scenario: String,
    pub(crate) key: String,
    /// Model time of the checkpoint (checked against the restored model), s.
    pub(crate) time: f64,
    pub(crate) stage_index: usize,
    pub(crate) stage_start: f64,
    pub(crate) k: u64,
    /// The sample time being advanced to when the checkpoint was taken (after a stop);
    /// None: taken right after a sample.
    pub(crate) target: Option<f64>,
    pub(crate) next_field: f64,
    pub(crate) frame: usize,
    pub(crate) last_frame_time: Option<f64>,
    pub(crate) steps: u64,
    pub(crate) particle_steps: u64,
    pub(crate) wall_s: f64,
    pub(crate) reports: Vec<StageReport>,
    pub(crate) hist: History,
}

pub(crate) const PROGRESS_FORMAT: &str = "esker-run-progress-1";

/// Reads `dir/restart.json` and `dir/restart.esk` of a resumable run.
pub(crate) fn read_checkpoint(dir: &Path, key: u64, scenario: &str) -> Result<(RunProgress, Vec<u8>), String> {
    let jp = dir.join("restart.json");
    let text = std::fs::read_to_string(&jp).map_err(|e| {
        format!("nothing to resume in {}: no restart.json ({e}); the run finished or never reached a checkpoint", dir.display())
    })?;
    let p: RunProgress = serde_json::from_str(&text).map_err(|e| format!("{}: not a run checkpoint: {e}", jp.display()))?;
    if p.format != PROGRESS_FORMAT {
        return Err(format!("{}: written by another version of esker ({}); start the run again", jp.display(), p.format));
    }
    if p.key != format!("{key:016x}") || p.scenario != scenario {
        return Err(format!(
            "{}: the checkpoint belongs to another scenario or other overrides (`{}`, key {}; this run: `{scenario}`, key {key:016x}); start it again or use its own file and --set options (only stop rules, --set stages[i].duration=... and stages[i].steady..., may change)",
            jp.display(),
            p.scenario,
            p.key
        ));
    }
    let ep = dir.join("restart.esk");
    let bytes = std::fs::read(&ep).map_err(|e| format!("{}: {e}", ep.display()))?;
    Ok((p, bytes))
}

/// Writes `bytes` to `path` through a temporary file, so a crash never leaves half a file.
/// A failed write (a full disk) removes its temporary file and leaves `path` as it was.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let tmp = path.with_extension("tmp");
    let written = std::fs::write(&tmp, bytes).and_then(|()| std::fs::rename(&tmp, path));
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

/// Writes `dir/restart.esk` (the model) and then `dir/restart.json` (the run), each
/// atomically; a reader that finds the JSON finds the model state it belongs to.
///
/// Both files are written beside the old pair first (`restart.esk.new`,
/// `restart.json.new`) and renamed over it only when both are whole: a write that fails
/// (a full disk) removes the new files and leaves the last checkpoint as it was.
pub(crate) fn save_checkpoint(dir: &Path, model: &dyn Model, p: &RunProgress) -> io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let bytes = model.checkpoint().map_err(|e| io::Error::other(e.to_string()))?;
    let text = serde_json::to_string(p).map_err(io::Error::other)?;
    let (esk_new, json_new) = (dir.join("restart.esk.new"), dir.join("restart.json.new"));
    if let Err(e) = std::fs::write(&esk_new, &bytes).and_then(|()| std::fs::write(&json_new, text.as_bytes())) {
        let _ = std::fs::remove_file(&esk_new);
        let _ = std::fs::remove_file(&json_new);
        return Err(e);
    }
    let _ = std::fs::remove_file(dir.join("restart.json"));
    std::fs::rename(&esk_new, dir.join("restart.esk"))?;
    std::fs::rename(&json_new, dir.join("restart.json"))
}

/// Commands from another thread: pause, single step, stop.

#[derive(Default, serde::Serialize, serde::Deserialize)]
pub(crate) struct History {
    /// The observable of each column of `values`, so that a run resumed by an esker that
    /// reports other observables (a module gained one) maps the rows by name. None in
    /// checkpoints of older eskers.
    #[serde(default)]
    pub(crate) names: Option<Vec<String>>,
    pub(crate) times: Vec<f64>,
    pub(crate) stage: Vec<usize>,
    /// Observables not available in a stage are NaN, which JSON cannot hold: they are
    /// written as `null` and read back as NaN.
    #[serde(with = "nan_as_null")]
    pub(crate) values: Vec<Vec<f64>>,
}

impl History {
    /// Maps every row to the columns `current` by name (a column the row lacks is NaN)
    /// and records `current` as the names. A checkpoint without names must have rows of
    /// `current`'s width (the layout cannot be told otherwise).
    pub(crate) fn map_to(&mut self, current: &[String]) -> Result<(), String> {
        match self.names.take() {
            Some(old) => {
                if let Some(bad) = self.values.iter().find(|r| r.len() != old.len()) {
                    return Err(format!("a history row has {} values for {} observables", bad.len(), old.len()));
                }
                if old != current {
                    let index: Vec<Option<usize>> = current.iter().map(|n| old.iter().position(|o| o == n)).collect();
                    for row in self.values.iter_mut() {
                        *row = index.iter().map(|k| k.map_or(f64::NAN, |k| row[k])).collect();
                    }
                }
            }
            None => {
                if let Some(bad) = self.values.iter().find(|r| r.len() != current.len()) {
                    return Err(format!(
                        "written by an older esker that reported {} observables, not the {} this one reports ({}); resume it with the esker that wrote it, or start the run again",
                        bad.len(),
                        current.len(),
                        current.join(", ")
                    ));
                }
            }
        }
        self.names = Some(current.to_vec());
        Ok(())
    }
}

/// (De)serializes rows of f64 with NaN (and the infinities, which JSON cannot hold
/// either) as `null`, read back as NaN.
mod nan_as_null {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(rows: &[Vec<f64>], s: S) -> Result<S::Ok, S::Error> {
        let rows: Vec<Vec<Option<f64>>> =
            rows.iter().map(|r| r.iter().map(|v| v.is_finite().then_some(*v)).collect()).collect();
        rows.serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Vec<f64>>, D::Error> {
        let rows: Vec<Vec<Option<f64>>> = Vec::deserialize(d)?;
        Ok(rows.into_iter().map(|r| r.into_iter().map(|v| v.unwrap_or(f64::NAN)).collect()).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(n: &[&str]) -> Vec<String> {
        n.iter().map(|s| s.to_string()).collect()
    }

    /// A resumed history follows the resuming esker's columns by name: an observable a
    /// module gained in between (here `wall_stress_mean`, before `channel_width`) is NaN
    /// in the old rows, and `channel_width` stays `channel_width` (the steady test reads
    /// it by position).
    #[test]
    fn a_resumed_history_maps_its_columns_by_name() {
        let old = names(&["mean_displacement", "wall_stress", "channel_width"]);
        let mut h = History {
            names: Some(old.clone()),
            times: vec![0.0, 0.1],
            stage: vec![0, 0],
            values: vec![vec![0.0, 9e3, 4.6], vec![0.01, 1e4, 4.4]],
        };
        let json = serde_json::to_string(&h).unwrap();
        let now = names(&["mean_displacement", "wall_stress", "wall_stress_mean", "channel_width"]);
        h.map_to(&now).unwrap();
        assert_eq!(h.names.as_deref(), Some(&now[..]));
        assert_eq!(h.values[1][0], 0.01);
        assert_eq!(h.values[1][3], 4.4, "channel_width moved with its name");
        assert!(h.values[0][2].is_nan() && h.values[1][2].is_nan());
        // Through JSON (restart.json) the names survive.
        let mut back: History = serde_json::from_str(&json).unwrap();
        assert_eq!(back.names.as_deref(), Some(&old[..]));
        back.map_to(&old).unwrap();
        assert_eq!(back.values[0], vec![0.0, 9e3, 4.6]);

        // An older esker's history has no names: the same width is taken as it is, another
        // width is refused (its columns cannot be told), naming the counts.
        let legacy = r#"{"times":[0.0],"stage":[0],"values":[[1.0,2.0,3.0]]}"#;
        let mut l: History = serde_json::from_str(legacy).unwrap();
        assert!(l.names.is_none());
        l.map_to(&old).unwrap();
        assert_eq!(l.values[0], vec![1.0, 2.0, 3.0]);
        let mut l: History = serde_json::from_str(legacy).unwrap();
        let e = l.map_to(&now).unwrap_err();
        assert!(e.contains("3 observables") && e.contains("the 4"), "{e}");
        // Rows that do not match their own names are refused.
        let mut bad = History { names: Some(old.clone()), times: vec![0.0], stage: vec![0], values: vec![vec![1.0]] };
        assert!(bad.map_to(&now).is_err());
    }
}
