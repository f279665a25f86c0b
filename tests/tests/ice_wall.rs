//! The ice wall holds the prescribed effective normal stress: after settling, the
//! time-averaged stress the grains put on the wall is N within 1 %.

use esker_core::assemble::build_model;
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

/// `wall_stress_mean` is the mean of the per-step wall stress since the previous sample:
/// stepping the loaded box one step at a time and reading the wall directly gives the
/// same number, which the instantaneous `wall_stress` is not.
#[test]
fn wall_stress_mean_averages_the_steps_since_the_previous_sample() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/wall-stress.ron");
    let loaded = esker_core::scenario::load(&path, &esker_tests::registry(), &[]).expect("scenario loads");
    let mut model = build_model(&loaded).expect("builds");
    let names: Vec<String> = model.observable_names().iter().map(|o| o.name.clone()).collect();
    let col = |n: &str| names.iter().position(|x| x == n).unwrap_or_else(|| panic!("no observable {n}"));
    let (inst, mean) = (col("wall_stress"), col("wall_stress_mean"));
    let stages = &loaded.scenario.stages;
    model.begin_stage(&stages[0], 0).unwrap();
    model.advance(stages[0].duration, u64::MAX).unwrap();
    model.begin_stage(&stages[1], 1).unwrap();
    // Into the load: the wall is placed on the highest grain and takes a while to press.
    model.advance(stages[0].duration + 0.05, u64::MAX).unwrap();
    let wall_stress = |m: &dyn esker_core::model::Model| {
        let scene = m.as_any().and_then(|a| a.downcast_ref::<esker_core::dem::DemScene>()).expect("a DEM scene");
        let w = &scene.world.walls.walls[scene.world.walls.find("ice").expect("the ice wall")];
        w.grain_stress()
    };
    let mut values = Vec::new();
    let mut differs = 0;
    for window in [1usize, 7, 40, 200] {
        model.observables(&mut values); // opens a new window
        let mut sum = 0.0;
        for _ in 0..window {
            model.advance(f64::INFINITY, 1).unwrap();
            sum += wall_stress(&*model);
        }
        values.clear();
        model.observables(&mut values);
        let expected = sum / window as f64;
        assert!(
            (values[mean] - expected).abs() <= 1e-9 * expected.abs().max(1.0),
            "window of {window} steps: wall_stress_mean {} vs the mean of the steps {expected}",
            values[mean]
        );
        assert_eq!(values[inst], wall_stress(&*model), "wall_stress is the last step's");
        if (values[inst] - values[mean]).abs() > 1e-6 * expected.abs() {
            differs += 1;
        }
        values.clear();
    }
    assert!(differs > 0, "the mean never differed from the instantaneous stress: not a test of averaging");
}
