//! Forcing from data and built-in cycles (issue 17, items 3-4): the melt schedule reaches
//! Eq 6 exactly, a profile CSV reproduces the built-in geometry, malformed files are refused
//! with file:line:column and field through the scenario loader, and the melt-season
//! scenario runs end to end.

use std::path::{Path, PathBuf};

use esker_continuum_channel::forcing::{Diurnal, MeltForcing, Seasonal};
use esker_continuum_channel::params::{ContinuumChannelParams, IceGeometry, MeltInput};
use esker_continuum_channel::solver::Inputs;
use esker_continuum_channel::{ChannelSolver, ContinuumChannelPlugin};
use esker_core::plugin::Registry;

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("esker-cc-forcing-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn solver(p: &ContinuumChannelParams, dir: &Path) -> ChannelSolver {
    assert!(p.check().is_empty(), "{:?}", p.check());
    let inputs = Inputs::load(p, dir).unwrap();
    ChannelSolver::with_inputs(p, p.closure_law(dir).unwrap(), inputs)
}

#[test]
fn the_schedule_scales_eq_6_at_the_end_of_each_step() {
    let dir = tmp("schedule");
    std::fs::write(dir.join("h.csv"), "time [h],melt_factor [1]\n0,1\n10,3\n").unwrap();
    let d = Diurnal { amplitude: 0.5, peak_hour: 15.0 };
    let season = Seasonal { start_day: 0.0, length_days: 2.0, base: 0.1 };
    let p = ContinuumChannelParams {
        nodes: 101,
        melt: MeltInput { head: 1e-6, terminus: 1e-5 },
        head_discharge: 2e-3,
        forcing: MeltForcing { seasonal: Some(season.clone()), diurnal: Some(d.clone()), hydrograph: Some("h.csv".into()), field: None },
        ..Default::default()
    };
    let mut s = solver(&p, &dir);
    assert!(s.forcing_varies());
    for hour in [1.0, 5.0, 9.5, 13.0, 30.0] {
        let t = hour * 3600.0;
        s.advance(t, u64::MAX).unwrap();
        // f = seasonal × diurnal × hydrograph (linear 1 → 3 over 10 h, then 3).
        let f = season.factor(t) * d.factor(t) * (1.0 + 0.2 * hour.min(10.0));
        let exact_l = f * (2e-3 + 0.5 * (1e-6 + 1e-5) * 1000.0);
        let q = s.discharge();
        assert!((q[0] - 2e-3 * f).abs() < 1e-15, "Q(0) at {hour} h");
        assert!((q[q.len() - 1] - exact_l).abs() < 1e-12 * exact_l, "Q(L) at {hour} h: {} vs {exact_l}", q[q.len() - 1]);
        assert!((s.melt()[50] - f * 5.5e-6).abs() < 1e-18);
    }
    assert_eq!(s.bound_violation(), 0.0);
    assert!(s.budget_error().abs() < 1e-12);
    // A head-discharge column replaces Q(0) and is not scaled.
    std::fs::write(dir.join("q.csv"), "time [d],head_discharge [l/s]\n0,5\n1,15\n").unwrap();
    let p = ContinuumChannelParams { forcing: MeltForcing { hydrograph: Some("q.csv".into()), ..Default::default() }, ..p };
    let mut s = solver(&p, &dir);
    s.advance(43200.0, u64::MAX).unwrap();
    assert!((s.discharge()[0] - 0.010).abs() < 1e-15, "{}", s.discharge()[0]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_melt_field_replaces_the_melt_shape() {
    let dir = tmp("field");
    std::fs::write(dir.join("f.csv"), "time [d],s [m],melt [m2/s]\n0,0,0\n0,1000,1e-5\n2,0,2e-5\n2,500,2e-5\n2,1000,2e-5\n").unwrap();
    let p = ContinuumChannelParams {
        nodes: 101,
        melt: MeltInput { head: 1.0, terminus: 1.0 }, // replaced by the field
        forcing: MeltForcing { field: Some("f.csv".into()), ..Default::default() },
        ..Default::default()
    };
    let mut s = solver(&p, &dir);
    // t = 0: ṁ = 1e-5 s/L, Q(L) = 5e-3 m³/s (trapezoid, exact for a linear ṁ).
    let last = |s: &ChannelSolver| *s.discharge().last().unwrap();
    assert!((last(&s) - 5e-3).abs() < 1e-15, "{}", last(&s));
    // t = 1 d: half way between the two times.
    s.advance(86400.0, u64::MAX).unwrap();
    assert!((last(&s) - (0.5 * 5e-3 + 0.5 * 2e-2)).abs() < 1e-15, "{}", last(&s));
    assert!((s.melt()[50] - 0.5 * (5e-6 + 2e-5)).abs() < 1e-20);
    // Past the last time: held.
    s.advance(4.0 * 86400.0, u64::MAX).unwrap();
    assert!((last(&s) - 2e-2).abs() < 1e-15);
    assert!(s.budget_error().abs() < 1e-12);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_profile_file_reproduces_the_built_in_geometry() {
    let dir = tmp("profile");
    // Linear ice 200 → 20 m over a bed falling 30 m: exact under linear interpolation.
    std::fs::write(dir.join("p.csv"), "# a comment\ns [km],bed [m],thickness [m]\n0,30,200\n0.25,22.5,155\n1,0,20\n").unwrap();
    let base = ContinuumChannelParams {
        nodes: 201,
        ice: IceGeometry::Linear { head_thickness: 200.0, terminus_thickness: 20.0 },
        bed: esker_continuum_channel::params::BedGeometry { head_elevation: 30.0, terminus_elevation: 0.0 },
        ..Default::default()
    };
    let built_in = solver(&base, &dir);
    let from_file = solver(&ContinuumChannelParams { profile: Some("p.csv".into()), ..base.clone() }, &dir);
    for i in 0..201 {
        assert!((built_in.ice_pressure()[i] - from_file.ice_pressure()[i]).abs() < 1e-9, "P_i at node {i}");
        assert!((built_in.topographic_gradient()[i] - from_file.topographic_gradient()[i]).abs() < 1e-9, "psi at node {i}");
        assert!((built_in.effective_pressure()[i] - from_file.effective_pressure()[i]).abs() < 1e-6, "P_c at node {i}");
        assert!((built_in.bed_elevation()[i] - from_file.bed_elevation()[i]).abs() < 1e-12);
    }
    std::fs::remove_dir_all(&dir).ok();
}

fn registry() -> Registry {
    let mut r = Registry::new();
    r.add_plugin(&ContinuumChannelPlugin).unwrap();
    r
}

fn scenarios() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios")
}

#[test]
fn malformed_files_are_refused_with_file_line_and_column() {
    let dir = tmp("bad");
    let text = std::fs::read_to_string(scenarios().join("continuum-melt-season.ron")).unwrap();
    let text = text.replace("../docs/dry-channel/fit.json", "fit.json");
    std::fs::write(dir.join("fit.json"), r#"{"a": -0.0578, "b": 1.35}"#).unwrap();
    std::fs::copy(scenarios().join("continuum-melt-season-profile.csv"), dir.join("continuum-melt-season-profile.csv")).unwrap();
    let path = dir.join("season.ron");
    std::fs::write(&path, &text).unwrap();
    for (file, content, expect) in [
        ("continuum-melt-season-melt.csv", "time [d],melt_factor [1]\n0,1\n5,one\n", "continuum-melt-season-melt.csv:3:3: field `melt_factor`: `one` is not a number"),
        ("continuum-melt-season-melt.csv", "time [d],melt [1]\n0,1\n", "continuum-melt-season-melt.csv:1:10: field `melt`: unknown column"),
        ("continuum-melt-season-profile.csv", "s [m],bed [m],surface [m]\n0,0,10\n1000,0,5\n", "continuum-melt-season-profile.csv:3:1: field `s`: the profile must reach the terminus"),
    ] {
        if file.ends_with("melt.csv") {
            std::fs::copy(scenarios().join("continuum-melt-season-profile.csv"), dir.join("continuum-melt-season-profile.csv")).unwrap();
        }
        std::fs::write(dir.join(file), content).unwrap();
        if file.ends_with("profile.csv") {
            std::fs::copy(scenarios().join("continuum-melt-season-melt.csv"), dir.join("continuum-melt-season-melt.csv")).unwrap();
        }
        let loaded = esker_core::scenario::load(&path, &registry(), &[]).unwrap();
        let e = esker_core::assemble::build_model(&loaded).err().expect("refused").to_string();
        assert!(e.contains(expect), "`{e}` should contain `{expect}`");
        assert!(e.contains(&dir.display().to_string()), "the full path: {e}");
    }
    // A missing file names itself.
    std::fs::remove_file(dir.join("continuum-melt-season-melt.csv")).unwrap();
    let loaded = esker_core::scenario::load(&path, &registry(), &[]).unwrap();
    let e = esker_core::assemble::build_model(&loaded).err().unwrap().to_string();
    assert!(e.contains("continuum-melt-season-melt.csv") && e.contains("cannot read"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_melt_season_scenarios_run_end_to_end() {
    for file in ["continuum-melt-season.ron", "continuum-melt-season-viscous.ron"] {
        let dir = tmp(file);
        // The first 3 days (the full 120 are the example's and the docs').
        let loaded = esker_core::scenario::load(&scenarios().join(file), &registry(), &["stages[0].duration=259200".into()]).unwrap();
        let model = esker_core::assemble::build_model(&loaded).unwrap();
        let out = esker_core::runner::Executor::new(model, loaded.scenario.clone(), Some(dir.clone())).run();
        assert_eq!(out.status, esker_core::runner::RunStatus::Completed, "{file}");
        assert_eq!(out.final_value("bound_violation"), Some(0.0));
        assert!(out.final_value("sediment_budget_error").unwrap().abs() < 1e-9);
        for f in ["season.png", "profiles.png", "profiles.csv", "summary.json"] {
            assert!(dir.join(f).exists(), "{file}: {f}");
        }
        // The scenario's forcing is in the discharge at every sample: Q(L) = ½ ṁ(L) L f(t),
        // f = seasonal (120 d, base 0.02) × diurnal (0.6, 15 h) × weather (1 before day 36).
        let obs = std::fs::read_to_string(dir.join("observables.csv")).unwrap();
        let mut lines = obs.lines();
        let head: Vec<&str> = lines.next().unwrap().split(',').collect();
        let k = head.iter().position(|h| *h == "terminus_discharge").unwrap();
        let season = Seasonal { start_day: 0.0, length_days: 120.0, base: 0.02 };
        let day = Diurnal { amplitude: 0.6, peak_hour: 15.0 };
        let mut n = 0;
        for l in lines {
            let r: Vec<&str> = l.split(',').collect();
            let time: f64 = r[0].parse().unwrap();
            let q: f64 = r[k].parse().unwrap();
            let exact = 0.5 * 3e-5 * 2000.0 * season.factor(time) * day.factor(time);
            assert!((q - exact).abs() < 1e-12 * exact.max(1e-9), "{file}: Q(L) at t = {time}: {q} vs {exact}");
            n += 1;
        }
        assert!(n >= 72, "hourly samples");
        std::fs::remove_dir_all(&dir).ok();
    }
}
