//! The ice wall holds the prescribed effective normal stress: after settling, the
//! time-averaged stress the grains put on the wall is N within 1 %.

use esker_core::build::build_model;
use esker_core::runner::{Executor, Observer, RunStatus, Sample};
use std::sync::{Arc, Mutex};

struct Collect(Arc<Mutex<Vec<(f64, String, f64)>>>, usize);

impl Observer for Collect {
    fn on_start(&mut self, info: &esker_core::runner::RunInfo) -> std::io::Result<()> {
        self.1 = info.observables.iter().position(|o| o.name == "wall_stress").expect("wall_stress observable");
        Ok(())
    }
    fn on_sample(&mut self, s: &Sample<'_>) -> std::io::Result<()> {
        self.0.lock().unwrap().push((s.time, s.stage.to_string(), s.values[self.1]));
        Ok(())
    }
}

#[test]
fn time_averaged_wall_stress_equals_normal_stress_within_one_percent() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/wall-stress.ron");
    let loaded = esker_core::scenario::load(&path, &esker_tests::registry(), &[]).expect("scenario loads");
    let model = build_model(&loaded).expect("builds");
    let samples = Arc::new(Mutex::new(Vec::new()));
    let mut ex = Executor::new(model, loaded.scenario.clone(), None);
    ex.observe(Box::new(Collect(samples.clone(), 0)));
    let out = ex.run();
    assert_eq!(out.status, RunStatus::Completed);
    let samples = samples.lock().unwrap();
    let t_end = samples.last().unwrap().0;
    // Average over the second half of the load stage (after the wall has settled).
    let window: Vec<f64> =
        samples.iter().filter(|(t, st, _)| st == "load" && *t >= t_end - 0.15).map(|(_, _, v)| *v).collect();
    assert!(window.len() > 100);
    let mean = window.iter().sum::<f64>() / window.len() as f64;
    let n = 10e3;
    assert!(((mean - n) / n).abs() < 0.01, "mean wall stress {mean} Pa vs N = {n} Pa");
    // The wall actually carried load (not a trivially empty average).
    assert!(window.iter().all(|v| v.is_finite()) && window.iter().any(|v| *v > 0.5 * n));
}
