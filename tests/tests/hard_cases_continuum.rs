//! Hard cases of the continuum channel model through the scenario runner (issue 8): the
//! same scene files and `--set` paths a user runs, checked for a completed run, finite
//! observables, S inside [S_min, S_max] (`bound_violation`) and a conserved sediment
//! budget. The solver-level versions (budget terms, node values) are in
//! plugins/continuum-channel/tests/hard_cases.rs; this file adds the steep bed, melt
//! switching on and off with the day and the season, and absurd inputs that must run to the
//! end with warnings (issue 17), and checks each case end to end, including that a refused
//! parameter stops with a clear error.

use std::path::{Path, PathBuf};

use esker_core::assemble::build_model;
use esker_continuum_channel::ContinuumChannelModel;
use esker_core::runner::{Executor, RunOutcome, RunStatus};

fn scene() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join("hard").join("continuum.ron")
}

fn run(name: &str, sets: &[&str]) -> RunOutcome {
    run_with(name, sets, |_| ()).0
}

/// Node values at the end of a run: (S, S_max) at the head and at the terminus, and the
/// channel volume at the start, m² and m³.
struct Ends {
    head: (f64, f64),
    terminus: (f64, f64),
    initial_volume: f64,
}

fn ends(m: &ContinuumChannelModel) -> Ends {
    let s = m.solver();
    let (a, x) = (s.area(), s.max_area());
    let n = a.len();
    Ends { head: (a[0], x[0]), terminus: (a[n - 1], x[n - 1]), initial_volume: s.initial_volume() }
}

/// [`run`], and `probe` applied to the continuum model at the end.
fn run_with<T>(name: &str, sets: &[&str], probe: impl FnOnce(&ContinuumChannelModel) -> T) -> (RunOutcome, T) {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let loaded = esker_core::scenario::load(&scene(), &esker_tests::registry(), &sets).unwrap_or_else(|e| panic!("{name}: {e}"));
    let model = build_model(&loaded).unwrap_or_else(|e| panic!("{name}: {e}"));
    let mut ex = Executor::new(model, loaded.scenario.clone(), None);
    let out = ex.run();
    let probed = probe(ex.model().as_any().and_then(|a| a.downcast_ref::<ContinuumChannelModel>()).expect("a continuum model"));
    assert_eq!(out.status, RunStatus::Completed, "{name}");
    assert!((out.time - 172800.0).abs() < 1e-6, "{name}: ran to the end ({} s)", out.time);
    for (k, v) in &out.final_values {
        assert!(v.is_finite(), "{name}: {k} = {v}");
    }
    let f = |k: &str| out.final_value(k).unwrap_or_else(|| panic!("{name}: no {k}"));
    assert!(f("bound_violation") <= 1e-12, "{name}: S left [S_min, S_max] by {}", f("bound_violation"));
    let gross = 1.0 + f("sediment_exported").abs() + f("flank_collapse").abs() + f("floor_fill").abs();
    assert!(f("sediment_budget_error").abs() < 1e-9 * gross, "{name}: budget error {}", f("sediment_budget_error"));
    (out, probed)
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
    let (o, e) = run_with(
        "N < 0",
        &["modules.continuum-channel.melt.head=1e-3", "modules.continuum-channel.melt.terminus=2e-3", "modules.continuum-channel.initial_area=0.01"],
        ends,
    );
    // Erosion under the overpressure opens the channel: measured 902 m³ from 10 m³ after
    // 2 days; at least ten times the start.
    let v = o.final_value("channel_volume").unwrap();
    eprintln!("N < 0: channel volume {v:.1} m³ from {:.1} m³", e.initial_volume);
    assert!(v >= 10.0 * e.initial_volume, "erosion opens the channel: {v} m³ from {} m³", e.initial_volume);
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
    let (_, lo) = run_with("S(0) = S_min", &["modules.continuum-channel.initial_area=0.01"], ends);
    let (_, hi) = run_with("S(0) = 100 m² ≫ S_max", &["modules.continuum-channel.initial_area=100"], ends);
    let s_min = 0.01;
    for (name, e) in [("S(0) = S_min", &lo), ("S(0) = 100 m²", &hi)] {
        eprintln!("{name}: (S, S_max) at the head {:?}, at the terminus {:?} m²", e.head, e.terminus);
        // At the head the ice is thick, P_c high: the yield strength forbids a channel
        // (S_max < S_min), S sits on the S_min floor.
        assert!(e.head.0 == s_min && e.head.1 < s_min, "{name}: (S, S_max) = {:?} at the head", e.head);
    }
    // The oversized channel collapsed onto the plastic limit at the terminus, S = S_max < 100.
    assert!(hi.terminus.1 < 100.0 && (hi.terminus.0 - hi.terminus.1).abs() <= 1e-9 * hi.terminus.1, "collapsed to S_max: {:?}", hi.terminus);
    // The channel that starts at S_min erodes open at the terminus but stays below S_max.
    assert!(lo.terminus.0 > 1.5 * s_min && lo.terminus.0 <= lo.terminus.1, "S(0) = S_min: (S, S_max) = {:?} at the terminus", lo.terminus);
}

#[test]
fn a_refused_parameter_stops_before_the_run_with_its_name() {
    let e = esker_core::scenario::load(&scene(), &esker_tests::registry(), &["modules.continuum-channel.min_area=-1".to_string()])
        .err()
        .expect("a negative S_min is refused")
        .to_string();
    assert!(e.contains("min_area"), "{e}");
}

/// The hard scene with `forcing` inserted (the `--set` syntax takes scalars only), run like
/// [`run`]: written next to a temporary copy so that relative paths resolve there.
fn run_forced(name: &str, forcing: &str, sets: &[&str]) -> RunOutcome {
    let text = std::fs::read_to_string(scene()).unwrap();
    let anchor = "            head_discharge: 0.0,\n";
    assert!(text.contains(anchor));
    let text = text.replacen(anchor, &format!("{anchor}            forcing: {forcing},\n"), 1);
    let dir = std::env::temp_dir().join(format!("esker-hard-cc-{}-{}", name.replace(|c: char| !c.is_ascii_alphanumeric(), "-"), std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("continuum.ron");
    std::fs::write(&path, text).unwrap();
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let loaded = esker_core::scenario::load(&path, &esker_tests::registry(), &sets).unwrap_or_else(|e| panic!("{name}: {e}"));
    let model = build_model(&loaded).unwrap_or_else(|e| panic!("{name}: {e}"));
    let out = Executor::new(model, loaded.scenario.clone(), None).run();
    std::fs::remove_dir_all(&dir).ok();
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
fn melt_switching_on_and_off_with_the_day_and_the_season() {
    // Full diurnal amplitude (no melt at midnight) inside a one-day season with no melt
    // outside it, at 100x the shipped melt: Q jumps from 0 to 1.5 m³/s and back.
    let o = run_forced(
        "on-off melt",
        "(diurnal: Some((amplitude: 1.0, peak_hour: 12.0)), seasonal: Some((start_day: 0.5, length_days: 1.0, base: 0.0)))",
        &["modules.continuum-channel.melt.terminus=1e-3"],
    );
    assert_eq!(o.final_value("terminus_discharge"), Some(0.0), "no melt after the season");
    assert!(o.final_value("sediment_exported").unwrap() > 0.0, "the day's water moved sediment");
}

#[test]
fn absurd_inputs_run_to_the_end_with_warnings() {
    let o = run("Q(0) = 1000 m³/s", &["modules.continuum-channel.head_discharge=1000"]);
    assert!(o.final_value("warnings").unwrap() >= 3.0, "warned: {:?}", o.final_value("warnings"));
    assert!(o.final_value("discharge_speed").unwrap() > 100.0);
    let o = run("S_min > S_max", &["modules.continuum-channel.min_area=4", "modules.continuum-channel.initial_area=4"]);
    assert_eq!(o.final_value("warnings"), Some(1.0));
}
