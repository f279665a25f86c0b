//! `summary.json`: a run's status, counts, final observables, stages and expectations.

use std::io;
use std::path::Path;

use serde_json::json;

use super::checkpoint::write_atomic;
use crate::observer::{RunInfo, RunOutcome, RunStatus};

fn json_num(v: f64) -> serde_json::Value {
    if v.is_finite() {
        json!(v)
    } else {
        serde_json::Value::Null
    }
}

/// Writes `dir/summary.json`. `key` is the run's scenario key
/// ([`crate::prepare::cache_key`]: its text, overrides and preparations), written as 16 hex
/// digits so that `esker prepare --adopt` can tell which scenario a finished run belongs to.
pub fn write_summary(dir: &Path, info: &RunInfo, o: &RunOutcome, key: Option<u64>) -> io::Result<()> {
    let mut fin = serde_json::Map::new();
    for (n, v) in &o.final_values {
        fin.insert(n.clone(), json_num(*v));
    }
    let (status, error) = match &o.status {
        RunStatus::Completed => ("completed", None),
        RunStatus::Stopped => ("stopped", None),
        RunStatus::Failed(m) => ("failed", Some(m.clone())),
    };
    let mut doc = json!({
        "scenario": info.scenario,
        "model": info.model,
        "status": status,
        "error": error,
        "steps": o.steps,
        "time": o.time,
        "wall_time_s": o.wall_time_s,
        "final": fin,
        "stages": o.stages.iter().map(|s| json!({
            "name": s.name, "start_time": s.start_time, "end_time": s.end_time,
            "steady": s.steady.is_some(), "steady_reason": s.steady,
        })).collect::<Vec<_>>(),
        "expectations": o.expectations.iter().map(|e| json!({
            "expectation": e.description, "passed": e.passed, "detail": e.detail,
        })).collect::<Vec<_>>(),
    });
    // A scene with open faces: the grains it lost, beside the other counts.
    if let Some((_, lost)) = o.final_values.iter().find(|(n, _)| n == "grains_lost") {
        doc["grains_lost"] = json_num(*lost);
    }
    if let Some(k) = key {
        doc["key"] = json!(format!("{k:016x}"));
    }
    if info.grains > 0 {
        doc["grains"] = json!(info.grains);
        doc["particle_steps"] = json!(o.particle_steps);
        doc["particle_steps_per_s"] = json_num(o.particle_steps as f64 / o.wall_time_s.max(1e-9));
    }
    let text = serde_json::to_string_pretty(&doc).map_err(io::Error::other)?;
    write_atomic(&dir.join("summary.json"), text.as_bytes())
}

