//! Tests of the UI without a terminal: a fake snapshot stream drives the [`App`], screens
//! are drawn into ratatui's `TestBackend` and compared (buffer text and insta snapshots),
//! keys are checked for the commands they give; plus the worker on a real tiny scene.

use std::path::PathBuf;
use std::time::Duration;

use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use esker_core::model::{GrainView, ObservableInfo, ProfileView};
use esker_core::runner::{RunInfo, RunOutcome, RunStatus};
use esker_core::scenario::{StageSpec, SteadySpec};
use ratatui::backend::TestBackend;
use ratatui::Terminal;

use super::app::{App, Command, Phase, ScenarioEntry, View};
use super::ui;
use super::worker::{self, SampleRec, Snapshot, WorkerMsg};

fn key(c: char) -> KeyEvent {
    KeyEvent::new(KeyCode::Char(c), KeyModifiers::NONE)
}

fn code(c: KeyCode) -> KeyEvent {
    KeyEvent::new(c, KeyModifiers::NONE)
}

fn ctrl_c() -> KeyEvent {
    KeyEvent::new(KeyCode::Char('c'), KeyModifiers::CONTROL)
}

/// Draws the app into a `w`×`h` test terminal and returns the text, one line per row.
fn screen(app: &App, w: u16, h: u16) -> String {
    let mut t = Terminal::new(TestBackend::new(w, h)).expect("test backend");
    t.draw(|f| ui::draw(f, app)).expect("draw");
    let buf = t.backend().buffer().clone();
    let mut out = String::new();
    for y in 0..h {
        let mut line = String::new();
        for x in 0..w {
            line.push_str(buf[(x, y)].symbol());
        }
        out.push_str(line.trim_end());
        out.push('\n');
    }
    out
}

fn obs(names: &[&str]) -> Vec<ObservableInfo> {
    names.iter().map(|n| ObservableInfo::new(*n, "1", "")).collect()
}

fn dem_info() -> RunInfo {
    RunInfo {
        scenario: "fake-box".into(),
        model: "dem".into(),
        observables: obs(&["kinetic_energy", "mean_displacement", "max_overlap", "wall_stress"]),
        grains: 4,
        stages: vec![
            StageSpec { name: "settle".into(), duration: 1.0, steady: None },
            StageSpec {
                name: "load".into(),
                duration: 1.0,
                steady: Some(SteadySpec { window: 0.2, min_time: 0.0, tolerances: vec![("wall_stress".into(), 50.0)] }),
            },
        ],
        total_duration: 2.0,
        resumed_at: None,
    }
}

fn rec(k: usize, stage: usize, values: Vec<f64>) -> SampleRec {
    let t = k as f64 * 0.05;
    SampleRec { time: t, stage_index: stage, values, wall_s: t * 10.0, steps: k as u64 * 1000, particle_steps: k as u64 * 4000, progress: t / 2.0, time_step: 1.5e-6 }
}

fn grains() -> GrainView {
    GrainView {
        xz: vec![[0.02, 0.02], [0.06, 0.02], [0.04, 0.05], [0.08, 0.03]],
        radius: vec![0.01; 4],
        vertical_displacement: vec![-0.002, -0.001, 0.0, 0.001],
        wall_height: Some(0.07),
        extent: [0.0, 0.1, 0.0, 0.12],
    }
}

/// A fake stream: start, 20 samples of `settle`, then `load` samples that converge.
fn dem_stream(load_samples: usize) -> Vec<WorkerMsg> {
    let mut m = vec![WorkerMsg::Started(dem_info()), WorkerMsg::Stage { index: 0, name: "settle".into(), time: 0.0 }];
    let settle: Vec<SampleRec> = (0..20).map(|k| rec(k, 0, vec![1e-3 / (k + 1) as f64, 1e-4 * k as f64, 0.01, f64::NAN])).collect();
    m.push(WorkerMsg::Snapshot(Snapshot { samples: settle, grains: Some(grains()), profile: None }));
    m.push(WorkerMsg::Stage { index: 1, name: "load".into(), time: 1.0 });
    let load: Vec<SampleRec> = (20..20 + load_samples)
        .map(|k| {
            let u = (k - 20) as f64;
            rec(k, 1, vec![1e-4, 1e-4 * u, 0.02, 1e4 + 2000.0 * (-u).exp()])
        })
        .collect();
    m.push(WorkerMsg::Snapshot(Snapshot { samples: load, grains: Some(grains()), profile: None }));
    m
}

fn running_app(load_samples: usize) -> App {
    let mut app = App::new(PathBuf::from("scenarios"), Vec::new());
    app.single = true;
    app.begin_run(PathBuf::from("scenarios/fake.ron"), "fake-box".into(), PathBuf::from("runs/fake-box"));
    for m in dem_stream(load_samples) {
        app.on_msg(m);
    }
    app
}

fn outcome(status: RunStatus) -> Box<RunOutcome> {
    Box::new(RunOutcome {
        status,
        steps: 30_000,
        particle_steps: 120_000,
        wall_time_s: 3.0,
        time: 1.5,
        final_values: Vec::new(),
        stages: Vec::new(),
        expectations: Vec::new(),
    })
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
    assert!(s.contains("must lie in (0, 1)"), "the validate error is shown inline: {s}");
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
    }];
    let app = App::new(PathBuf::from("scenarios"), entries);
    insta::assert_snapshot!("browser_80x24", screen(&app, 80, 24));
}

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

#[test]
fn helpers() {
    assert_eq!(ui::fmt_num(0.0), "0");
    assert_eq!(ui::fmt_num(1234.5), "1234");
    assert_eq!(ui::fmt_num(0.02269), "0.02269");
    assert_eq!(ui::fmt_num(1.5e-6), "1.50e-6");
    assert_eq!(ui::fmt_duration(3725.0), "01:02:05");
    assert_eq!(ui::dz_bucket(0.0, 1.0), 4);
    assert_eq!(ui::dz_bucket(-1.0, 1.0), 0);
    assert_eq!(ui::dz_bucket(5.0, 1.0), 8);
    assert_eq!(ui::dz_bucket(1.0, 0.0), 4);
    let xs: Vec<f64> = (0..10_000).map(|k| k as f64).collect();
    let ys: Vec<f64> = xs.iter().map(|x| if *x == 5000.0 { 100.0 } else { x.sin() }).collect();
    let d = ui::decimate(&xs, &ys, 50);
    assert!(d.len() <= 100 && d.iter().any(|p| p.1 == 100.0), "keeps the spike in {} points", d.len());
    let out = ui::surface_outline(&grains());
    assert_eq!(out.len(), 5);
    assert!((out[2].1 - 0.06).abs() < 1e-12, "{out:?}");
}

/// The tiny scene of the UI tests.
fn tiny() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios/tiny-box.ron")
}

#[test]
fn worker_streams_throttled_snapshots_and_writes_outputs() {
    let out = std::env::temp_dir().join(format!("esker-tui-worker-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let loaded = crate::cmd::load(&tiny(), &[]).expect("tiny scenario loads");
    let mut w = worker::spawn(loaded, out.clone(), Some(1), Duration::from_millis(100)).expect("spawn");
    let mut app = App::new(PathBuf::from("."), Vec::new());
    app.begin_run(tiny(), "tiny-box".into(), out.clone());
    let mut snapshots = 0;
    let mut samples = 0;
    loop {
        match w.rx.recv_timeout(Duration::from_secs(60)).expect("the worker answers") {
            WorkerMsg::Finished(o) => {
                assert_eq!(o.status, RunStatus::Completed);
                app.on_msg(WorkerMsg::Finished(o));
                break;
            }
            m => {
                if let WorkerMsg::Snapshot(s) = &m {
                    snapshots += 1;
                    samples += s.samples.len();
                }
                app.on_msg(m);
            }
        }
    }
    w.join();
    let run = app.run.as_ref().expect("run");
    assert_eq!(samples, run.times.len());
    assert!(samples >= 40, "every sample reaches the UI ({samples})");
    assert!(snapshots < samples, "snapshots are batched ({snapshots} for {samples} samples)");
    assert!(run.grains.as_ref().is_some_and(|g| g.xz.len() == 100));
    assert!(out.join("restart.esk").exists() && out.join("observables.csv").exists() && out.join("summary.json").exists());
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn worker_pauses_steps_and_stops_cleanly() {
    let out = std::env::temp_dir().join(format!("esker-tui-stop-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let loaded = crate::cmd::load(&tiny(), &["stages[0].duration=50".into()]).expect("tiny scenario loads");
    let mut w = worker::spawn(loaded, out.clone(), Some(1), Duration::from_millis(50)).expect("spawn");
    w.set_paused(true); // before the model exists: applied when it does
    let started = w.rx.recv_timeout(Duration::from_secs(30)).expect("started");
    assert!(matches!(started, WorkerMsg::Started(_)));
    // Paused: the first sample (t = 0) arrives, then nothing until a step.
    let mut last_t = 0.0;
    let deadline = std::time::Instant::now() + Duration::from_millis(600);
    while let Ok(m) = w.rx.recv_timeout(deadline.saturating_duration_since(std::time::Instant::now())) {
        if let WorkerMsg::Snapshot(s) = m {
            for r in s.samples {
                last_t = r.time;
            }
        }
    }
    assert_eq!(last_t, 0.0, "no progress while paused");
    w.step_once();
    let m = loop {
        match w.rx.recv_timeout(Duration::from_secs(10)).expect("a step gives a sample") {
            WorkerMsg::Snapshot(s) if !s.samples.is_empty() => break s,
            _ => {}
        }
    };
    assert!(m.samples.iter().any(|r| (r.time - 0.002).abs() < 1e-5), "one sample interval: {:?}", m.samples.iter().map(|r| r.time).collect::<Vec<_>>());
    assert!(m.grains.is_some(), "a paused step sends views at once");
    w.set_paused(false);
    std::thread::sleep(Duration::from_millis(200));
    w.stop();
    let o = loop {
        if let WorkerMsg::Finished(o) = w.rx.recv_timeout(Duration::from_secs(30)).expect("finishes") {
            break o;
        }
    };
    w.join();
    assert_eq!(o.status, RunStatus::Stopped);
    assert!(out.join("restart.esk").exists(), "a stop writes the restart point");
    let _ = std::fs::remove_dir_all(&out);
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
