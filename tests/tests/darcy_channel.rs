//! The wet channel against the dry one (paper §3, Figs 6, 10, 11). Heavy: each run is
//! minutes of CPU (the first one also prepares and caches the dry channel), so the tests
//! are ignored by default; run them with
//! `cargo test --release -p esker-tests --test darcy_channel -- --ignored --test-threads 1`.
//!
//! The wet scenario starts from the final state of the dry run at the same N, so the
//! first sample's `channel_width` is the dry steady width W_dry.

use esker_core::build::build_model;
use esker_core::runner::{Executor, Observer, RunStatus, Sample};
use std::sync::{Arc, Mutex};

struct Widths(Arc<Mutex<Vec<f64>>>, usize);

impl Observer for Widths {
    fn on_start(&mut self, info: &esker_core::runner::RunInfo) -> std::io::Result<()> {
        self.1 = info.observables.iter().position(|o| o.name == "channel_width").expect("channel_width observable");
        Ok(())
    }
    fn on_sample(&mut self, s: &Sample<'_>) -> std::io::Result<()> {
        self.0.lock().unwrap().push(s.values[self.1]);
        Ok(())
    }
}

/// (W at the start = dry steady width, W at the end) of the quick wet channel at dp/dx.
fn wet_quick(dp_dx: f64) -> (f64, f64) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/wet-channel-quick.ron");
    let set = vec![format!("modules.channel-bc.gradient[0]={dp_dx}")];
    let loaded = esker_core::scenario::load(&path, &esker_tests::registry(), &set).expect("scenario loads");
    let model = build_model(&loaded).expect("builds");
    let w = Arc::new(Mutex::new(Vec::new()));
    let mut ex = Executor::new(model, loaded.scenario.clone(), None);
    ex.observe(Box::new(Widths(w.clone(), 0)));
    let out = ex.run();
    assert_eq!(out.status, RunStatus::Completed);
    let w = w.lock().unwrap();
    (w[0], *w.last().unwrap())
}

/// Mean grain diameter of the quick packing, m.
const D_MEAN: f64 = 0.02;

#[test]
#[ignore = "minutes of CPU; run with --ignored"]
fn wet_with_zero_gradient_keeps_the_dry_steady_width() {
    let (dry, wet) = wet_quick(0.0);
    assert!(dry > 0.1, "the dry run left a channel: W = {dry}");
    assert!((wet - dry).abs() <= D_MEAN, "W_wet = {wet} m vs W_dry = {dry} m");
}

#[test]
#[ignore = "minutes of CPU; run with --ignored"]
fn small_gradient_leaves_the_channel_and_a_large_one_flushes_it() {
    let (dry, small) = wet_quick(-0.1e3);
    assert!((small - dry).abs() <= D_MEAN, "dp/dx = -0.1 kPa/m: W = {small} m vs W_dry = {dry} m");
    let (_, large) = wet_quick(-10e3);
    assert!(large < 0.5 * dry, "dp/dx = -10 kPa/m should flush the channel: W = {large} m vs W_dry = {dry} m");
}
