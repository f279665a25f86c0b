//! The scenario browser: entries listed with their errors inline (Enter on one that
//! does not validate explains instead of running), the groups by folder with headers
//! the selection skips, and the cost estimates shown beside each entry, with the second
//! Enter (or `y`) a run estimated at over an hour asks for. The entries here are made
//! by hand, with the estimate of a lattice of the paper's grains, so that the screens
//! do not depend on the shipped scenarios (see [`super::estimate`] for those).

use std::path::PathBuf;

use crossterm::event::KeyCode;

use super::super::app::{App, Command, Row, ScenarioEntry};
use super::super::estimate::{Estimate, GrainCount, StepSource};
use super::{code, key, screen};

/// The Eq 13 step of the paper's grains (r = 8–12 mm, ρ = 2600, E = 7e8 Pa, ε = 0.07).
fn paper_step() -> f64 {
    let m = 2600.0 * 4.0 / 3.0 * std::f64::consts::PI * 0.008f64.powi(3);
    let k = std::f64::consts::PI * 7e8 * (0.012 + 0.012) / 4.0;
    0.07 * (m / k).sqrt()
}

/// The estimate of `n` paper grains run for `duration` s.
fn lattice_estimate(n: u64, duration: f64) -> Estimate {
    Estimate {
        grains: GrainCount::Exact(n),
        duration,
        time_step: Some((paper_step(), StepSource::Eq13 { safety_factor: 0.07, youngs_modulus: 7e8 })),
        preparations: Vec::new(),
    }
}

fn entry(group: &str, name: &str, estimate: Estimate) -> ScenarioEntry {
    let dir = if group.is_empty() { "scenarios".to_string() } else { format!("scenarios/{group}") };
    ScenarioEntry {
        path: format!("{dir}/{name}.ron").into(),
        name: name.into(),
        description: String::new(),
        modules: vec!["hookean-coulomb".into()],
        stages: vec![format!("main ({} s)", estimate.duration)],
        error: None,
        group: group.into(),
        estimate,
    }
}

#[test]
fn browser_lists_scenarios_with_inline_errors() {
    let entries = vec![
        ScenarioEntry {
            path: "scenarios/good.ron".into(),
            name: "good".into(),
            description: "A box of grains under the ice wall".into(),
            modules: vec!["hookean-coulomb".into(), "ice-wall (load)".into()],
            stages: vec!["settle (0.2 s)".into(), "load (0.3 s)".into()],
            error: None,
            group: String::new(),
            estimate: Estimate::default(),
        },
        ScenarioEntry::from_error(
            std::path::Path::new("scenarios/bad.ron"),
            "scenarios/bad.ron:12:5 (field `integration.safety_factor`): invalid value: safety factor ε = 2 must lie in (0, 1)".into(),
        ),
    ];
    let mut app = App::new(PathBuf::from("scenarios"), entries);
    let s = screen(&app, 80, 24);
    assert!(s.contains("✓ good"), "{s}");
    assert!(s.contains("✗ bad"), "{s}");
    assert!(s.contains("modules: hookean-coulomb, ice-wall (load)"), "{s}");
    assert_eq!(app.handle_key(code(KeyCode::Enter)), vec![Command::Run("scenarios/good.ron".into())]);
    assert!(app.handle_key(code(KeyCode::Down)).is_empty());
    let s = screen(&app, 80, 24);
    assert!(s.contains("does not validate"), "{s}");
    assert!(s.contains("safety factor ε = 2 must lie in"), "the validate error is shown inline: {s}");
    // Enter on an invalid scenario explains instead of running.
    assert!(app.handle_key(code(KeyCode::Enter)).is_empty());
    assert!(app.notice.as_deref().is_some_and(|n| n.contains("does not validate")));
    assert_eq!(app.handle_key(key('r')), vec![Command::Rescan]);
    assert_eq!(app.handle_key(key('q')), vec![Command::Quit]);
    assert!(app.should_quit);
}

#[test]
fn browser_screen_snapshot() {
    let entries = vec![ScenarioEntry {
        path: "scenarios/settled-box-quick.ron".into(),
        name: "settled-box-quick".into(),
        description: "1,000 grains settle under gravity, then the ice wall loads them with N = 10 kPa.".into(),
        modules: vec!["hookean-coulomb".into(), "gravity".into(), "lateral-walls".into(), "ice-wall (load)".into()],
        stages: vec!["settle (0.2 s)".into(), "load (0.3 s)".into()],
        error: None,
        group: String::new(),
        estimate: lattice_estimate(1000, 0.5),
    }];
    let app = App::new(PathBuf::from("scenarios"), entries);
    insta::assert_snapshot!("browser_80x24", screen(&app, 80, 24));
}

#[test]
fn browser_groups_entries_by_folder_and_navigation_skips_headers() {
    assert_eq!(super::super::app::group_of(std::path::Path::new("scenarios"), std::path::Path::new("scenarios/a.ron")), "");
    assert_eq!(super::super::app::group_of(std::path::Path::new("scenarios"), std::path::Path::new("scenarios/prep/b/c.ron")), "prep/b");
    // Given out of order: the top level first, then the folders by name, each keeping its order.
    let entries = vec![
        entry("studies", "s1", lattice_estimate(100, 0.1)),
        entry("", "quick", lattice_estimate(1000, 0.5)),
        entry("prep", "p1", lattice_estimate(70, 1.5)),
        entry("", "paper", lattice_estimate(58_000, 10.0)),
        entry("studies", "s2", lattice_estimate(100, 0.1)),
    ];
    let mut app = App::new(PathBuf::from("scenarios"), entries);
    let names: Vec<&str> = app.entries.iter().map(|e| e.name.as_str()).collect();
    assert_eq!(names, ["quick", "paper", "p1", "s1", "s2"]);
    assert_eq!(
        app.rows(),
        vec![
            Row::Header(String::new()),
            Row::Entry(0),
            Row::Entry(1),
            Row::Header("prep".into()),
            Row::Entry(2),
            Row::Header("studies".into()),
            Row::Entry(3),
            Row::Entry(4),
        ]
    );
    assert_eq!(app.selected_row(), Some(1), "the first entry is selected, not the header above it");
    app.handle_key(code(KeyCode::Down));
    app.handle_key(code(KeyCode::Down));
    assert_eq!((app.selected, app.selected_row()), (2, Some(4)), "down from the last experiment skips the prep/ header");
    app.handle_key(code(KeyCode::Up));
    assert_eq!(app.selected, 1);
    app.handle_key(code(KeyCode::End));
    assert_eq!(app.selected, 4);
    app.handle_key(code(KeyCode::Down));
    assert_eq!(app.selected, 4);
    app.handle_key(code(KeyCode::Home));
    app.handle_key(code(KeyCode::Up));
    assert_eq!(app.selected, 0, "up from the first entry stays on it");
    let s = screen(&app, 80, 24);
    for h in ["experiments", "prep/", "studies/"] {
        assert!(s.contains(h), "header {h}: {s}");
    }
    assert!(s.contains("time estimates at 3e6 particle-steps/s per core × 1 core; long: over 30 min"), "{s}");
    insta::assert_snapshot!("browser_groups_80x24", s);
    // Wider: the grain count shows in the list too.
    let s = screen(&app, 120, 30);
    assert!(s.contains("58k") && s.contains("37 h"), "{s}");
}

#[test]
fn long_runs_ask_for_confirmation_and_short_ones_start_at_once() {
    let quick = entry("", "quick", lattice_estimate(1000, 0.5));
    let paper = entry("", "paper", lattice_estimate(58_000, 10.0));
    let mid = entry("", "mid", lattice_estimate(10_000, 1.0));
    let (q, p) = (quick.path.clone(), paper.path.clone());
    assert!(!quick.estimate.is_long(1));
    assert!(mid.estimate.is_long(1) && !mid.estimate.needs_confirmation(1), "{:?}", mid.estimate.wall_s(1));
    assert!(paper.estimate.needs_confirmation(1));
    let mut app = App::new(PathBuf::from("scenarios"), vec![quick, paper, mid]);
    assert_eq!(app.handle_key(code(KeyCode::Enter)), vec![Command::Run(q)], "short: one Enter");
    app.handle_key(code(KeyCode::Down));
    assert!(screen(&app, 80, 24).contains("long"), "the long tag is shown");
    assert!(app.handle_key(code(KeyCode::Enter)).is_empty(), "long: the first Enter asks");
    assert_eq!(app.confirm.as_ref(), Some(&p));
    let s = screen(&app, 80, 24);
    assert!(app.notice.as_deref().is_some_and(|n| n.contains("estimated at ≈") && n.contains(" h ")), "{:?}", app.notice);
    assert!(s.contains("Enter or y"), "{s}");
    assert_eq!(app.handle_key(code(KeyCode::Enter)), vec![Command::Run(p.clone())], "the second Enter starts it");
    assert!(app.confirm.is_none());
    // `y` confirms too; Esc cancels without quitting; another key cancels and acts.
    app.handle_key(code(KeyCode::Enter));
    assert_eq!(app.handle_key(key('y')), vec![Command::Run(p.clone())]);
    app.handle_key(code(KeyCode::Enter));
    assert!(app.handle_key(code(KeyCode::Esc)).is_empty());
    assert!(!app.should_quit && app.confirm.is_none());
    assert!(app.handle_key(code(KeyCode::Enter)).is_empty());
    assert!(app.handle_key(code(KeyCode::Down)).is_empty());
    assert!(app.confirm.is_none() && app.selected == 2, "Down cancels and moves");
    assert_eq!(app.handle_key(code(KeyCode::Enter)), vec![Command::Run(app.entries[2].path.clone())], "long but under an hour: one Enter");
    // More cores make it shorter: on 64 cores the paper run is under an hour.
    app.cores = 64;
    app.selected = 1;
    assert_eq!(app.handle_key(code(KeyCode::Enter)), vec![Command::Run(p)]);
}
