//! Tests of the UI without a terminal: a fake snapshot stream drives the [`App`], screens
//! are drawn into ratatui's `TestBackend` and compared (buffer text and insta snapshots),
//! keys are checked for the commands they give; plus the worker on a real tiny scene.
//!
//! - [`browser`]: the scenario browser (entries, groups, errors shown inline, the
//!   confirmation of long runs) and its snapshots;
//! - [`estimate`]: grain counts and costs of synthetic and shipped scenarios;
//! - [`run_screen`]: the run screen fed by the fake stream (plots, band, status, keys,
//!   views, help, continuum scenes, any terminal size) and its snapshot;
//! - [`formats`]: the pure pieces of the drawing (number formats, the displacement
//!   scale, decimation, the surface outline);
//! - [`worker`]: the simulation thread on `tui/tests/scenarios/tiny-box.ron`.
//!
//! This file holds what they share: keys, drawing an app into a test terminal and
//! reading the text back, and the fake stream of a small grain scene (its run info, its
//! samples, its grains, an app that has received it, an outcome to end it with). The
//! insta snapshots are in `snapshots/` beside these files, named by the module that
//! takes them.

use std::path::PathBuf;

use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use esker_core::model::{GrainView, ObservableInfo};
use esker_core::runner::{RunInfo, RunOutcome, RunStatus};
use esker_core::scenario::{StageSpec, SteadySpec};
use ratatui::backend::TestBackend;
use ratatui::Terminal;

use super::app::App;
use super::ui;
use super::worker::{SampleRec, Snapshot, WorkerMsg};

mod browser;
mod estimate;
mod formats;
mod run_screen;
mod worker;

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
