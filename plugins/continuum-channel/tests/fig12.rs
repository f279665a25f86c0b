//! The Fig 12 scenario, end to end through the core: scenario file → registry → runner →
//! `--out` products, and the paper's result.

use std::path::{Path, PathBuf};

use esker_continuum_channel::ContinuumChannelPlugin;
use esker_core::plugin::Registry;

fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios").join(name)
}

fn out_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("esker-cc-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn registry() -> Registry {
    let mut r = Registry::new();
    r.add_plugin(&ContinuumChannelPlugin).unwrap();
    r
}

/// Runs a scenario file through the core's loader, builder and executor into `dir`.
fn run(file: &str, dir: &Path) -> esker_core::runner::RunOutcome {
    let loaded = esker_core::scenario::load(&scenario(file), &registry(), &[]).unwrap_or_else(|e| panic!("{file}: {e}"));
    let model = esker_core::assemble::build_model(&loaded).unwrap_or_else(|e| panic!("{file}: {e}"));
    let mut ex = esker_core::runner::Executor::new(model, loaded.scenario.clone(), Some(dir.to_path_buf()));
    ex.run()
}

struct Profiles {
    header: Vec<String>,
    rows: Vec<Vec<f64>>,
}

fn read_profiles(path: &Path) -> Profiles {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(str::to_string).collect();
    let rows = lines.map(|l| l.split(',').map(|v| v.parse::<f64>().unwrap()).collect()).collect();
    Profiles { header, rows }
}

#[test]
fn fig12_channel_exists_only_near_the_terminus() {
    let dir = out_dir("fig12");
    let outcome = run("continuum-channel.ron", &dir);
    assert!((outcome.time - 172800.0).abs() < 1e-6, "ran the 2 days: {}", outcome.time);
    for f in ["observables.csv", "summary.json", "profiles.csv", "profiles.png"] {
        let m = std::fs::metadata(dir.join(f)).unwrap_or_else(|_| panic!("{f} written"));
        assert!(m.len() > 100, "{f} is not empty");
    }
    let png = std::fs::read(dir.join("profiles.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");

    let p = read_profiles(&dir.join("profiles.csv"));
    assert_eq!(p.header, ["time", "s", "Q", "P_c", "P_i", "P_w", "Q_s", "S", "S_max", "dS_dt"]);
    let times: Vec<f64> = {
        let mut t: Vec<f64> = p.rows.iter().map(|r| r[0]).collect();
        t.dedup();
        t
    };
    assert_eq!(times, [0.0, 43200.0, 86400.0, 129600.0, 172800.0], "profiles every 12 h");
    assert_eq!(p.rows.len(), 5 * 1000);
    let last: Vec<&Vec<f64>> = p.rows.iter().filter(|r| r[0] == 172800.0).collect();
    let (s_min, length) = (0.01, 1000.0);
    for r in &last {
        assert!(r.iter().all(|v| v.is_finite()));
        let (s, pc, pi, pw, area, smax) = (r[1], r[3], r[4], r[5], r[7], r[8]);
        assert!((pw - (pi - pc)).abs() <= 1e-6 * pi.abs().max(1.0));
        assert!(area >= s_min && area <= smax.max(s_min), "bounds at s = {s}");
    }
    // The paper's result: no channel (S = S_min, S_max < S_min) over most of the length,
    // a channel only near the terminus where P_c is low.
    let start = outcome.final_value("channel_start").unwrap();
    let exists = outcome.final_value("channel_length").unwrap();
    println!("Fig 12: channel from s = {start:.1} m to the terminus ({exists:.1} m of channel)");
    assert!(start > 0.7 * length && start < length, "channel starts at s = {start} m");
    assert!(exists < 0.3 * length && exists > 0.02 * length);
    for r in last.iter().filter(|r| r[1] < 0.85 * length) {
        assert!(r[7] < 2.0 * s_min, "no channel at s = {}: S = {}", r[1], r[7]);
    }
    for r in last.iter().filter(|r| r[1] < 0.5 * length) {
        assert_eq!(r[7], s_min, "no channel at s = {}", r[1]);
        assert!(r[8] < s_min, "the yield strength forbids one: S_max = {} at s = {}", r[8], r[1]);
        // P_c above the N at which S_max(N) = S_min (W_max = 2√(S_min/tanθ), Eq 15-16).
        let n_star = (4.60 - 2.0 * (s_min / 30f64.to_radians().tan()).sqrt()) / 0.118 * 1e3;
        assert!(r[3] > n_star, "large effective pressure upstream: P_c = {} < {n_star} at s = {}", r[3], r[1]);
    }
    let terminus = last.last().unwrap();
    assert!(terminus[7] > 10.0 * s_min, "a channel at the terminus: S = {}", terminus[7]);
    // Sediment flux grows with Q along the collapsed reach and drops where the channel opens.
    let qs_max = last.iter().map(|r| r[6]).fold(0.0, f64::max);
    assert!(qs_max > 0.0);
    assert!(terminus[6] < 0.1 * qs_max, "Q_s drops in the wide channel");
    // Observables are complete and the budget closes.
    assert!(outcome.final_value("sediment_budget_error").unwrap().abs() < 1e-9);
    assert_eq!(outcome.final_value("bound_violation").unwrap(), 0.0);
    let obs = std::fs::read_to_string(dir.join("observables.csv")).unwrap();
    let head = obs.lines().next().unwrap();
    for name in ["channel_volume", "channel_length", "picard_iterations", "picard_residual"] {
        assert!(head.contains(name), "{name} in observables.csv");
    }
    assert!(obs.lines().count() >= 49, "hourly samples");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn viscous_scenario_runs_and_differs() {
    let dir = out_dir("viscous");
    let v = run("continuum-channel-viscous.ron", &dir);
    assert!((v.time - 172800.0).abs() < 1e-6);
    assert_eq!(v.final_value("bound_violation").unwrap(), 0.0);
    assert!(v.final_value("creep_inflow").unwrap() > 0.0, "the till crept into the channel");
    assert!(dir.join("profiles.png").exists());
    std::fs::remove_dir_all(&dir).ok();
    // Against the plastic scenario (the same forcing, the Eq 15-16 limit instead of creep).
    let pdir = out_dir("viscous-vs-plastic");
    let p = run("continuum-channel.ron", &pdir);
    std::fs::remove_dir_all(&pdir).ok();
    let f = |o: &esker_core::runner::RunOutcome, k: &str| o.final_value(k).unwrap();
    let (lv, lp) = (f(&v, "channel_length"), f(&p, "channel_length"));
    let (vv, vp) = (f(&v, "channel_volume"), f(&p, "channel_volume"));
    eprintln!("after 2 days: viscous channel {lv:.1} m long, {vv:.2} m³; plastic {lp:.1} m, {vp:.2} m³");
    assert_eq!(f(&p, "creep_inflow"), 0.0, "the plastic closure has no creep");
    // Measured: 758 m and 165 m³ against 126 m and 74 m³. Creep closes the channel slowly
    // where the plastic limit forbids one outright: the viscous channel reaches at least
    // three times as far up-glacier and holds at least 1.5 times the volume.
    assert!(lv > 3.0 * lp, "viscous channel {lv} m long against the plastic {lp} m");
    assert!(vv > 1.5 * vp, "viscous channel volume {vv} m³ against the plastic {vp} m³");
}

#[test]
fn bad_parameters_are_refused_with_the_field_name() {
    let text = std::fs::read_to_string(scenario("continuum-channel.ron")).unwrap();
    for (from, to, field) in [
        ("min_area: 0.01", "min_area: -1.0", "min_area"),
        ("porosity: 0.3", "porosity: 1.5", "porosity"),
        ("closure: Plastic(a: -0.118", "closure: Plastic(a: 0.2", "closure.a"),
        ("nodes: 1000", "nodes: 2", "nodes"),
    ] {
        let bad = text.replace(from, to);
        assert_ne!(bad, text, "{from} is in the scenario");
        let e = esker_core::scenario::load_str(&bad, &scenario("continuum-channel.ron"), &registry(), &[])
            .err()
            .unwrap_or_else(|| panic!("{to} refused"))
            .to_string();
        assert!(e.contains(field), "`{e}` names {field}");
    }
    let typo = text.replace("min_area: 0.01", "min_aera: 0.01");
    let e = esker_core::scenario::load_str(&typo, &scenario("continuum-channel.ron"), &registry(), &[]).err().unwrap().to_string();
    assert!(e.contains("min_aera"), "{e}");
}

#[test]
fn fit_file_sets_the_plastic_limit() {
    let dir = out_dir("fit");
    std::fs::write(dir.join("fit.json"), r#"{"a": -0.05, "b": 6.0, "a_std": 0.01, "b_std": 0.3}"#).unwrap();
    let text = std::fs::read_to_string(scenario("continuum-channel.ron"))
        .unwrap()
        .replace("closure: Plastic(a: -0.118, b: 4.60, overpressure: Clamp)", "closure: Plastic(fit_file: Some(\"fit.json\"))")
        .replace("duration: 172800.0", "duration: 3600.0");
    let path = dir.join("fit-scenario.ron");
    std::fs::write(&path, &text).unwrap();
    let loaded = esker_core::scenario::load(&path, &registry(), &[]).unwrap();
    let model = esker_core::assemble::build_model(&loaded).unwrap();
    // S_max at the terminus (N = 0) is b² tanθ / 4 with the fitted b.
    let view = model.profile_view().unwrap();
    let smax = &view.series.iter().find(|(n, _)| n == "S_max").unwrap().1;
    let expect = 0.25 * 36.0 * 30f64.to_radians().tan();
    assert!((smax[smax.len() - 1] - expect).abs() < 1e-12, "{} vs {expect}", smax[smax.len() - 1]);
    // A missing file is a setup error naming the field.
    std::fs::remove_file(dir.join("fit.json")).unwrap();
    let loaded = esker_core::scenario::load(&path, &registry(), &[]).unwrap();
    let e = esker_core::assemble::build_model(&loaded).err().unwrap().to_string();
    assert!(e.contains("fit_file"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}
