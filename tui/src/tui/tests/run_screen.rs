//! The run screen, driven by the fake stream of a small grain scene (and, for the
//! continuum case, of a channel with profiles along s): what the screen shows (both
//! time-series panels, the cross-section, the status line), the steady band following
//! the stage's test, the keys (pause, step, resume, stop, quit, Ctrl-C, views, help) and
//! the commands they give, the way back to the browser, and drawing at any terminal
//! size without a panic.

use std::path::PathBuf;

use crossterm::event::KeyCode;
use esker_core::model::ProfileView;
use esker_core::runner::{RunInfo, RunStatus};
use esker_core::scenario::StageSpec;

use super::super::app::{App, Command, Phase, View};
use super::super::ui;
use super::super::worker::{Snapshot, WorkerMsg};
use super::{code, ctrl_c, dem_info, key, obs, outcome, rec, running_app, screen};

#[test]
fn run_screen_shows_both_plots_cross_section_and_status() {
    let app = running_app(10);
    let s = screen(&app, 80, 24);
    assert!(s.contains("mean_displacement (1)"), "{s}");
    assert!(s.contains("channel_width: not in this scene"), "{s}");
    assert!(s.contains("wall_stress (1) [o]"), "the second panel shows the steady-test observable: {s}");
    assert!(s.contains("cross-section x–z"), "{s}");
    assert!(s.contains("RUNNING"), "{s}");
    assert!(s.contains("stage 2/2 load"), "{s}");
    assert!(s.contains("Δt 1.5e-6 s") || s.contains("Δt 1.50e-6 s"), "{s}");
    assert!(s.contains("steps/s"), "{s}");
    assert!(s.contains("ETA"), "{s}");
    assert!(s.contains("Ek "), "{s}");
    assert!(s.contains("max overlap 0.02"), "{s}");
    assert!(s.contains("ice"), "the legend names the ice wall: {s}");
    assert!(!s.contains("residual"), "no fluid, no residual: {s}");
    insta::assert_snapshot!("run_80x24", s);
}

#[test]
fn steady_band_follows_the_stage_test() {
    // Early in the load stage the wall stress still varies by more than the tolerance.
    let app = running_app(3);
    let run = app.run.as_ref().expect("run");
    let c = run.column("wall_stress").expect("column");
    let b = ui::steady_band(run, c).expect("band");
    assert!(!b.holds && b.range > 50.0, "{b:?}");
    let s = screen(&app, 80, 24);
    assert!(s.contains("steady …"), "{s}");
    // Later it converged: the band holds and is drawn over the trailing window.
    let app = running_app(12);
    let run = app.run.as_ref().expect("run");
    let b = ui::steady_band(run, c).expect("band");
    assert!(b.holds, "{b:?}");
    assert!((b.t[1] - b.t[0] - 0.2).abs() < 1e-9, "{b:?}");
    assert!((b.v[1] - b.v[0] - 50.0).abs() < 1e-9, "{b:?}");
    assert!(screen(&app, 80, 24).contains("steady ✓"));
    // No band on an observable the test does not watch.
    assert!(ui::steady_band(run, run.column("mean_displacement").expect("column")).is_none());
}

#[test]
fn keys_pause_step_resume_stop_and_quit() {
    let mut app = running_app(5);
    assert_eq!(app.handle_key(key(' ')), vec![Command::SetPaused(true)]);
    assert!(matches!(app.run.as_ref().expect("run").phase, Phase::Paused));
    assert!(screen(&app, 80, 24).contains("PAUSED"));
    assert!(screen(&app, 80, 24).contains("space resume"));
    assert_eq!(app.handle_key(key('s')), vec![Command::Step]);
    assert_eq!(app.handle_key(key(' ')), vec![Command::SetPaused(false)]);
    assert!(screen(&app, 80, 24).contains("RUNNING"));
    // A single step while running pauses first.
    assert_eq!(app.handle_key(key('s')), vec![Command::SetPaused(true), Command::Step]);
    assert_eq!(app.handle_key(key('p')), vec![Command::SetPaused(false)]);
    // Stop: the run writes its outputs; the screen says so until the outcome arrives.
    assert_eq!(app.handle_key(key('q')), vec![Command::Stop]);
    assert!(screen(&app, 80, 24).contains("STOPPING"));
    assert!(app.handle_key(key('q')).is_empty(), "a second q while stopping does nothing");
    assert!(app.handle_key(key(' ')).is_empty(), "no pausing while stopping");
    app.on_msg(WorkerMsg::Finished(outcome(RunStatus::Stopped)));
    let s = screen(&app, 80, 24);
    assert!(s.contains("STOPPED"), "{s}");
    assert!(s.contains("restart.esk"), "{s}");
    assert!(s.contains("q quit"), "{s}");
    assert_eq!(app.handle_key(key('q')), vec![Command::Quit]);
    assert!(app.farewell().is_some_and(|f| f.contains("stopped") && f.contains("runs/fake-box")));
}

#[test]
fn leaving_a_finished_run_returns_to_the_browser() {
    let mut app = running_app(5);
    app.single = false;
    app.on_msg(WorkerMsg::Finished(outcome(RunStatus::Completed)));
    assert!(screen(&app, 80, 24).contains("q back"));
    assert!(app.handle_key(key('q')).is_empty());
    assert!(app.run.is_none());
    assert!(screen(&app, 80, 24).contains("scenarios in scenarios"));
}

#[test]
fn ctrl_c_stops_cleanly_then_quits() {
    let mut app = running_app(5);
    assert_eq!(app.handle_key(ctrl_c()), vec![Command::Stop]);
    assert!(!app.should_quit);
    app.on_msg(WorkerMsg::Finished(outcome(RunStatus::Stopped)));
    assert!(app.should_quit, "leaves once the outputs are written");
    // Twice: at once.
    let mut app = running_app(5);
    app.handle_key(ctrl_c());
    assert_eq!(app.handle_key(ctrl_c()), vec![Command::Quit]);
    assert!(app.should_quit);
}

#[test]
fn views_switch_with_tab_and_digits() {
    let mut app = running_app(5);
    let view = |a: &App| a.run.as_ref().expect("run").view;
    app.handle_key(code(KeyCode::Tab));
    assert_eq!(view(&app), View::Series);
    let s = screen(&app, 80, 24);
    assert!(s.contains("mean_displacement") && !s.contains("cross-section"), "{s}");
    app.handle_key(key('3'));
    assert_eq!(view(&app), View::Grains);
    assert!(screen(&app, 80, 24).contains("cross-section x–z"));
    app.handle_key(key('4'));
    assert!(screen(&app, 80, 24).contains("this is a grain scene"));
    app.handle_key(code(KeyCode::Tab));
    assert_eq!(view(&app), View::Overview);
    app.handle_key(code(KeyCode::BackTab));
    assert_eq!(view(&app), View::Profiles);
    // `o` cycles the observable of the second panel.
    app.handle_key(key('1'));
    app.handle_key(key('o'));
    assert!(screen(&app, 80, 24).contains("kinetic_energy (1) [o]"));
}

#[test]
fn help_overlay_opens_and_any_key_closes_it() {
    let mut app = running_app(5);
    assert!(app.handle_key(key('?')).is_empty());
    let s = screen(&app, 80, 24);
    assert!(s.contains("esker keys") && s.contains("single step"), "{s}");
    assert!(app.handle_key(key(' ')).is_empty(), "the key only closes the overlay");
    assert!(!app.help);
    assert!(matches!(app.run.as_ref().expect("run").phase, Phase::Running));
}

#[test]
fn continuum_scene_shows_width_and_profiles() {
    let info = RunInfo {
        scenario: "channel".into(),
        model: "continuum-channel".into(),
        observables: obs(&["channel_width", "mean_displacement", "solver_residual"]),
        grains: 0,
        stages: vec![StageSpec { name: "main".into(), duration: 10.0, steady: None }],
        total_duration: 10.0,
        resumed_at: None,
    };
    let s: Vec<f64> = (0..50).map(|k| k as f64 * 100.0).collect();
    let series = |f: &dyn Fn(f64) -> f64| s.iter().map(|x| f(*x)).collect::<Vec<f64>>();
    let profile = ProfileView {
        s: s.clone(),
        series: vec![
            ("P_c".into(), series(&|x| 1e6 - 100.0 * x)),
            ("Q".into(), series(&|x| x / 100.0)),
            ("S".into(), series(&|x| 1.0 + x / 5000.0)),
            ("S_max".into(), series(&|_| 2.0)),
        ],
    };
    assert_eq!(ui::profile_groups(&profile), vec![vec![0], vec![1], vec![2, 3]]);
    let mut app = App::new(PathBuf::from("scenarios"), Vec::new());
    app.begin_run("c.ron".into(), "channel".into(), "runs/channel".into());
    app.on_msg(WorkerMsg::Started(info));
    app.on_msg(WorkerMsg::Stage { index: 0, name: "main".into(), time: 0.0 });
    let samples = (0..30).map(|k| rec(k, 0, vec![1.0 + 0.01 * k as f64, 0.0, 1e-9])).collect();
    app.on_msg(WorkerMsg::Snapshot(Snapshot { samples, grains: None, profile: Some(profile) }));
    let scr = screen(&app, 80, 24);
    assert!(scr.contains("channel_width (1)"), "{scr}");
    assert!(!scr.contains("not in this scene"), "{scr}");
    assert!(scr.contains("P_c along s"), "{scr}");
    assert!(scr.contains("solver_residual 1.00e-9"), "the fluid residual is in the status line: {scr}");
    app.handle_key(key('4'));
    let scr = screen(&app, 80, 24);
    assert!(scr.contains("Q along s") && scr.contains("S & S_max along s"), "{scr}");
    app.handle_key(key('3'));
    assert!(screen(&app, 80, 24).contains("No grains in this scene"));
}

#[test]
fn any_size_draws_without_panic() {
    let mut app = running_app(8);
    for (w, h) in [(80, 24), (120, 40), (200, 60), (60, 20), (40, 12), (20, 5), (1, 1)] {
        for v in ['1', '2', '3', '4', '?'] {
            app.handle_key(key(v));
            let _ = screen(&app, w, h);
            app.help = false;
        }
    }
    assert!(screen(&app, 30, 10).contains("80×24 recommended"));
    // Before the model exists.
    let mut app = App::new(PathBuf::from("scenarios"), Vec::new());
    app.begin_run("x.ron".into(), "x".into(), "runs/x".into());
    assert!(screen(&app, 80, 24).contains("BUILDING"));
    app.on_msg(WorkerMsg::Failed("x.ron: the scene has no grains".into()));
    let s = screen(&app, 80, 24);
    assert!(s.contains("FAILED") && s.contains("no grains"), "{s}");
}

/// Without channel_width and a steady test, the second panel shows the averaged wall
/// stress rather than the instantaneous one (which aliases the wall's ringing).
#[test]
fn second_panel_prefers_the_averaged_wall_stress() {
    let mut info = dem_info();
    info.observables = obs(&["kinetic_energy", "mean_displacement", "wall_stress", "wall_stress_mean"]);
    for s in info.stages.iter_mut() {
        s.steady = None;
    }
    let mut app = App::new(PathBuf::from("scenarios"), Vec::new());
    app.single = true;
    app.begin_run(PathBuf::from("scenarios/fake.ron"), "fake-box".into(), PathBuf::from("runs/fake-box"));
    app.on_msg(WorkerMsg::Started(info));
    let run = app.run.as_ref().expect("run");
    assert_eq!(run.extra_column(), run.column("wall_stress_mean"));
    assert!(run.extra_column().is_some());
}
