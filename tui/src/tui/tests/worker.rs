//! The simulation thread on a real tiny scene (`tui/tests/scenarios/tiny-box.ron`, 100
//! grains): every sample reaches the UI in batched snapshots and the outputs are
//! written; a pause set before the model exists holds it at the first sample, a step
//! runs one sample interval and sends the views at once, and a stop ends the run
//! cleanly with its restart point.

use std::path::PathBuf;
use std::time::Duration;

use esker_core::runner::RunStatus;

use super::super::app::App;
use super::super::worker::{self, WorkerMsg};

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
