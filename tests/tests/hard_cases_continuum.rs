//! Hard cases of the continuum channel model through the scenario runner (issue 8): the
//! same scene files and `--set` paths a user runs, checked for a completed run, finite
//! observables, S inside [S_min, S_max] (`bound_violation`) and a conserved sediment
//! budget. The solver-level versions (budget terms, node values) are in
//! plugins/continuum-channel/tests/hard_cases.rs; this file adds the steep bed and checks
//! each case end to end, including that a refused parameter stops with a clear error.

use std::path::{Path, PathBuf};

use esker_core::build::build_model;
use esker_core::runner::{Executor, RunOutcome, RunStatus};

fn scene() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join("hard").join("continuum.ron")
}

fn run(name: &str, sets: &[&str]) -> RunOutcome {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let loaded = esker_core::scenario::load(&scene(), &esker_tests::registry(), &sets).unwrap_or_else(|e| panic!("{name}: {e}"));
    let model = build_model(&loaded).unwrap_or_else(|e| panic!("{name}: {e}"));
    let out = Executor::new(model, loaded.scenario.clone(), None).run();
    assert_eq!(out.status, RunStatus::Completed, "{name}");
    assert!((out.time - 172800.0).abs() < 1e-6, "{name}: ran to the end ({} s)", out.time);
    for (k, v) in &out.final_values {
        assert!(v.is_finite(), "{name}: {k} = {v}");
    }
    let f = |k: &str| out.final_value(k).unwrap_or_else(|| panic!("{name}: no {k}"));
    assert!(f("bound_violation") <= 1e-12, "{name}: S left [S_min, S_max] by {}", f("bound_violation"));
    let gross = 1.0 + f("sediment_exported").abs() + f("flank_collapse").abs() + f("floor_fill").abs();
    assert!(f("sediment_budget_error").abs() < 1e-9 * gross, "{name}: budget error {}", f("sediment_budget_error"));
    out
}

#[test]
fn zero_melt_and_zero_discharge_at_the_head() {
    let o = run("no melt", &["modules.continuum-channel.melt.terminus=0"]);
    assert_eq!(o.final_value("terminus_discharge"), Some(0.0), "no water without melt");
    assert_eq!(o.final_value("sediment_exported"), Some(0.0));
    // Q → 0 at the head (the shipped default, stated here explicitly) with a tiny melt.
    run("Q(0) = 0", &["modules.continuum-channel.head_discharge=0", "modules.continuum-channel.melt.terminus=1e-9"]);
}

#[test]
fn overpressure_at_the_start() {
    // A small channel under a large melt cannot carry the water: N < 0 (P_c < 0) at once.
    let o = run(
        "N < 0",
        &["modules.continuum-channel.melt.head=1e-3", "modules.continuum-channel.melt.terminus=2e-3", "modules.continuum-channel.initial_area=0.01"],
    );
    assert!(o.final_value("max_area").unwrap() > 0.01, "erosion opens the channel");
}

#[test]
fn a_steep_bed() {
    // The bed falls 300 m over the 1 km channel (a 17° slope; the bed is linear, so this is
    // the steepest "step" the geometry can express) and rises 300 m in the adverse case.
    run("steep bed down", &["modules.continuum-channel.bed.head_elevation=300"]);
    run("steep bed up", &["modules.continuum-channel.bed.terminus_elevation=300", "modules.continuum-channel.melt.terminus=1e-4"]);
}

#[test]
fn s_starting_at_s_min_and_far_above_s_max() {
    let lo = run("S(0) = S_min", &["modules.continuum-channel.initial_area=0.01"]);
    assert!(lo.final_value("channel_start").unwrap() <= 1000.0);
    let hi = run("S(0) = 100 m² ≫ S_max", &["modules.continuum-channel.initial_area=100"]);
    assert!(hi.final_value("max_area").unwrap() < 100.0, "collapsed to S_max");
}

#[test]
fn a_refused_parameter_stops_before_the_run_with_its_name() {
    let e = esker_core::scenario::load(&scene(), &esker_tests::registry(), &["modules.continuum-channel.min_area=-1".to_string()])
        .err()
        .expect("a negative S_min is refused")
        .to_string();
    assert!(e.contains("min_area"), "{e}");
}
