//! Parameter sets and states outside the model's stated range are reported, in the run's
//! output (`warnings.txt`, the core's log) and in `summary.json` (observables `warnings`,
//! `max_shields`, `eq15_extrapolated_length`, `discharge_speed`), without stopping the run
//! (issue 17, item 5).

use std::path::{Path, PathBuf};

use esker_continuum_channel::ContinuumChannelPlugin;
use esker_core::plugin::Registry;
use esker_core::runner::RunStatus;

fn scenario() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/continuum-channel.ron")
}

/// Runs the Fig 12 scenario for 6 h with `sets`; returns summary.json's `final` and the
/// text of warnings.txt ("" when absent).
fn run(tag: &str, sets: &[&str]) -> (serde_json::Value, String) {
    let dir = std::env::temp_dir().join(format!("esker-cc-warn-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let mut r = Registry::new();
    r.add_plugin(&ContinuumChannelPlugin).unwrap();
    let mut sets: Vec<String> = sets.iter().map(|s| format!("modules.continuum-channel.{s}")).collect();
    sets.push("stages[0].duration=21600".into());
    sets.push("modules.continuum-channel.figure.enabled=false".into());
    let loaded = esker_core::scenario::load(&scenario(), &r, &sets).unwrap_or_else(|e| panic!("{tag}: {e}"));
    let model = esker_core::assemble::build_model(&loaded).unwrap();
    let out = esker_core::runner::Executor::new(model, loaded.scenario.clone(), Some(dir.clone())).run();
    assert_eq!(out.status, RunStatus::Completed, "{tag}: a warning does not stop the run");
    assert!((out.time - 21600.0).abs() < 1e-6);
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let text = std::fs::read_to_string(dir.join("warnings.txt")).unwrap_or_default();
    std::fs::remove_dir_all(&dir).ok();
    (summary["final"].clone(), text)
}

#[test]
fn the_shipped_case_raises_none() {
    let (f, text) = run("none", &[]);
    assert_eq!(f["warnings"], 0.0);
    assert!(text.is_empty());
    assert!(f["max_shields"].as_f64().unwrap() < 1.0);
    assert_eq!(f["eq15_extrapolated_length"], 0.0);
    assert!(f["discharge_speed"].as_f64().unwrap() < 0.1);
}

#[test]
fn absurd_discharge_is_reported() {
    let (f, text) = run("q", &["head_discharge=1000"]);
    // 1000 m³/s through at most S_max(0) = b² tan30°/4 = 3.054 m²: ≥ 327 m/s.
    let speed = f["discharge_speed"].as_f64().unwrap();
    assert!((speed - 1000.005 / (0.25 * 4.6 * 4.6 * 30f64.to_radians().tan())).abs() < 0.1, "{speed}");
    assert!(text.contains("absurd_discharge") && text.contains("m/s"), "{text}");
    // The overpressure it causes holds the channel at S_max(N) with N < 0, where Eq 15 was
    // never fitted; and τ* is far beyond Meyer-Peter–Müller.
    assert!(text.contains("eq15_outside_fit"), "{text}");
    assert!(text.contains("shields_above_mpm_range"), "{text}");
    assert!(f["eq15_extrapolated_length"].as_f64().unwrap() > 0.0);
    // And a water pressure many times the overburden, which the ice could not hold down.
    assert!(text.contains("water_above_twice_overburden"), "{text}");
    assert!(f["min_effective_pressure"].as_f64().unwrap() < -1e6);
    assert_eq!(f["warnings"], 4.0);
}

#[test]
fn a_floor_above_the_cap_is_reported() {
    let (f, text) = run("floor", &["min_area=5"]);
    assert!(text.contains("min_area_above_max_area") && text.contains("S_min = 5 m²"), "{text}");
    assert_eq!(f["warnings"], 1.0);
    assert_eq!(f["channel_start"], 1000.0, "S pinned: no channel");
}

#[test]
fn strong_erosion_leaves_the_mpm_range() {
    let (f, text) = run("shields", &["melt.terminus=2e-3", "melt.head=1e-3", "initial_area=0.01"]);
    assert!(f["max_shields"].as_f64().unwrap() > 1.0);
    assert!(text.contains("shields_above_mpm_range") && text.contains("τ*"), "{text}");
}
