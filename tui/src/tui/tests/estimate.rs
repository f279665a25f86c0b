//! Grain counts and costs of scenarios as the browser shows them: a temporary folder of
//! synthetic scenes (a lattice with the Eq 13 step, one with a given step, one prepared
//! from another, one tiled from it, one prepared from itself) checked number by number,
//! and the shipped `scenarios/` folder checked for its groups and for the paper runs
//! being long enough to ask before they start.

use std::path::PathBuf;

use super::super::app::{App, Row};
use super::super::estimate::{self, GrainCount, StepSource};
use super::screen;

/// A temp folder with a small lattice scene, one prepared from it, one tiled from it and
/// one prepared from itself.
fn synthetic_dir() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("esker-tui-estimate-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("prep")).expect("temp dir");
    let scene = |name: &str, grains: &str, extra: &str, duration: f64| {
        format!(
            r#"(
    name: "{name}",
    grains: Some({grains}),
    domain: Some((lo: (0.0, 0.0, 0.0), hi: (0.126, 0.126, 0.2), periodic: (true, true, false))),
    {extra}
    modules: [
        (plugin: "hookean-coulomb", params: (youngs_modulus: 7e7, friction: 0.5)),
        (plugin: "gravity"),
        (plugin: "lateral-walls", params: (faces: ["z-"])),
    ],
    stages: [(name: "settle", duration: {duration}), (name: "more", duration: {duration})],
    output: (interval: 0.01, fields_interval: None),
)"#
        )
    };
    let lattice = "Lattice((lo: (0.0, 0.0, 0.0), counts: (5, 5, 4), spacing: 0.0252, radius: (0.008, 0.012), density: 2600.0))";
    std::fs::write(dir.join("prep/bed.ron"), scene("bed", lattice, "integration: (safety_factor: 0.1),", 0.05)).unwrap();
    std::fs::write(dir.join("fixed.ron"), scene("fixed", lattice, "integration: (time_step: Some(1e-6)),", 0.5)).unwrap();
    std::fs::write(dir.join("on-bed.ron"), scene("on-bed", r#"Prepared((scenario: "prep/bed.ron"))"#, "", 1.0)).unwrap();
    std::fs::write(
        dir.join("tiled.ron"),
        scene("tiled", r#"Tiled((tile: "prep/bed.ron", columns: 3, rows: 2, flank_columns: 1, flank_rows: 1))"#, "", 1.0),
    )
    .unwrap();
    std::fs::write(dir.join("prep/self.ron"), scene("self", r#"Prepared((scenario: "self.ron"))"#, "", 1.0)).unwrap();
    dir
}

#[test]
fn estimate_counts_grains_and_cost_of_synthetic_scenarios() {
    let dir = synthetic_dir();
    let entries = super::super::scan(&dir, &[]);
    let by = |n: &str| entries.iter().find(|e| e.path.file_stem().is_some_and(|s| s == n)).unwrap_or_else(|| panic!("{n} in {entries:?}"));
    let step = |eps: f64, e: f64| {
        let m = 2600.0 * 4.0 / 3.0 * std::f64::consts::PI * 0.008f64.powi(3);
        eps * (m / (std::f64::consts::PI * e * 0.024 / 4.0)).sqrt()
    };
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs();

    // A lattice of 5 × 5 × 4 with Eq 13 (ε = 0.1, E = 7e7 Pa): 100 × 0.1 s / Δt.
    let bed = by("bed");
    assert!(bed.error.is_none(), "{:?}", bed.error);
    assert_eq!(bed.group, "prep");
    assert_eq!(bed.estimate.grains, GrainCount::Exact(100));
    assert!(close(bed.estimate.duration, 0.1));
    let (dt, src) = bed.estimate.time_step.clone().expect("Eq 13 step");
    assert!(close(dt, step(0.1, 7e7)), "{dt}");
    assert_eq!(src, StepSource::Eq13 { safety_factor: 0.1, youngs_modulus: 7e7 });
    assert!(close(bed.estimate.particle_steps().unwrap(), 100.0 * 0.1 / step(0.1, 7e7)));
    assert!(bed.estimate.preparations.is_empty());
    let wall = bed.estimate.wall_s(2).unwrap();
    assert!(close(wall, 100.0 * 0.1 / step(0.1, 7e7) / (2.0 * estimate::RATE_PER_CORE)));

    // A given time step is used as it is.
    let fixed = by("fixed");
    assert!(fixed.error.is_none(), "{:?}", fixed.error);
    assert_eq!(fixed.group, "");
    assert_eq!(fixed.estimate.time_step, Some((1e-6, StepSource::Given)));
    assert!(close(fixed.estimate.particle_steps().unwrap(), 100.0 * 1.0 / 1e-6));

    // Prepared: the bed's grains and radii, its own ε (default 0.07); the bed is not cached
    // in the temp folder, so it runs first and counts.
    let on = by("on-bed");
    assert_eq!(on.estimate.grains, GrainCount::Exact(100));
    assert!(close(on.estimate.time_step.as_ref().unwrap().0, step(0.07, 7e7)));
    assert_eq!(on.estimate.preparations.len(), 1);
    assert!(on.estimate.preparations[0].path.ends_with("prep/bed.ron"));
    let own = 100.0 * 2.0 / step(0.07, 7e7);
    assert!(close(on.estimate.particle_steps().unwrap(), own));
    assert!(close(on.estimate.total_particle_steps().unwrap(), own + bed.estimate.particle_steps().unwrap()));

    // Tiled 3 × 2 with the top row over one column only: 4 tiles of 100, about.
    assert_eq!(by("tiled").estimate.grains, GrainCount::About(400));

    // A preparation that names itself does not recurse for ever.
    let selfish = by("self");
    match (&selfish.error, &selfish.estimate.grains) {
        (Some(_), _) | (None, GrainCount::Unknown(_)) => {}
        other => panic!("a self-referring preparation: {other:?}"),
    }

    // Drawn: the grain count and the cost with the rate it assumes.
    let mut app = App::new(dir.clone(), entries.clone());
    app.selected = app.entries.iter().position(|e| e.name == "on-bed").unwrap();
    let s = screen(&app, 100, 30);
    assert!(s.contains("grains:  100"), "{s}");
    assert!(s.contains("particle-steps"), "{s}");
    assert!(s.contains("3e6 particle-steps/s per core"), "{s}");
    assert!(s.contains("prepare:"), "{s}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn shipped_scenarios_are_grouped_and_the_paper_runs_are_long() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let app = App::new(dir.clone(), super::super::scan(&dir, &[]));
    let groups: Vec<String> = app.rows().into_iter().filter_map(|r| if let Row::Header(g) = r { Some(g) } else { None }).collect();
    assert_eq!(groups.first().map(String::as_str), Some(""), "{groups:?}");
    assert!(groups.iter().any(|g| g == "prep") && groups.iter().any(|g| g == "studies"), "{groups:?}");
    let get = |n: &str| app.entries.iter().find(|e| e.name == n).unwrap_or_else(|| panic!("{n}"));
    let quick = get("settled-box-quick");
    assert_eq!(quick.estimate.grains, GrainCount::Exact(1000));
    assert!(!quick.estimate.is_long(1), "{:?}", quick.estimate.wall_s(1));
    let paper = get("dry-channel-paper");
    assert_eq!(paper.estimate.grains, GrainCount::About(58_000), "{:?}", paper.estimate);
    assert!(paper.estimate.needs_confirmation(2), "{:?}", paper.estimate.wall_s(2));
    assert!(get("dry-channel-quick").estimate.grains.value().is_some());
}
