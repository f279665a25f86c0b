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

use super::app::{App, Command, Phase, Row, ScenarioEntry, View};
use super::estimate::{self, Estimate, GrainCount, StepSource};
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
    assert_eq!(estimate::fmt_wall(30.0), "<1 min");
    assert_eq!(estimate::fmt_wall(125.0), "2 min");
    assert_eq!(estimate::fmt_wall(9000.0), "2.5 h");
    assert_eq!(estimate::fmt_wall(37.0 * 3600.0), "37 h");
    assert_eq!(estimate::fmt_wall(4.0 * 86400.0), "4.0 d");
    assert_eq!(estimate::fmt_count(58_000), "58,000");
    assert_eq!(estimate::fmt_count(1_234_567), "1,234,567");
    assert_eq!(estimate::fmt_count(999), "999");
    for (n, t) in [(950, "950"), (1000, "1k"), (1234, "1.2k"), (9999, "10k"), (58_000, "58k"), (999_999, "1M"), (1_300_000, "1.3M"), (13_000_000, "13M")] {
        assert_eq!(estimate::fmt_count_short(n), t);
    }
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

// ---------------------------------------------------------------------------------------
// Browser groups and cost estimates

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
fn browser_groups_entries_by_folder_and_navigation_skips_headers() {
    assert_eq!(super::app::group_of(std::path::Path::new("scenarios"), std::path::Path::new("scenarios/a.ron")), "");
    assert_eq!(super::app::group_of(std::path::Path::new("scenarios"), std::path::Path::new("scenarios/prep/b/c.ron")), "prep/b");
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
    let entries = super::scan(&dir, &[]);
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

#[test]
fn shipped_scenarios_are_grouped_and_the_paper_runs_are_long() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let app = App::new(dir.clone(), super::scan(&dir, &[]));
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
