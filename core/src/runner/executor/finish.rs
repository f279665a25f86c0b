//! The end of a run ([`Executor::finish`]): the final field frame, the model's
//! end-of-run products, `restart.esk`, the scenario's expectations, `summary.json`, and
//! the [`RunOutcome`] the observers and the caller get.

use super::{Executor, LoopState, Plan};
use crate::observer::{RunOutcome, RunStatus};
use crate::runner::checkpoint::write_atomic;
use crate::runner::criteria::check_expectations;
use crate::runner::summary::write_summary;

impl Executor {
    /// The final frame, the model's end-of-run products, `restart.esk`, the expectations
    /// and `summary.json`; tells the observers.
    pub(super) fn finish(&mut self, plan: &Plan, st: LoopState) -> RunOutcome {
        let LoopState { hist, steps, particle_steps, reports, frame, last_frame_time, status, .. } = &st;
        if let Some(dir) = self.out_dir.clone() {
            if plan.write_fields && *frame > 0 && *last_frame_time != self.model.time() && !matches!(status, RunStatus::Failed(_)) {
                if let Err(e) = self.write_frame(*frame) {
                    crate::log::message(&format!("warning: cannot write the final frame: {e}"));
                }
            }
            match self.model.finish(&dir) {
                Ok(files) if !files.is_empty() => {
                    let t = self.model.time();
                    self.each(|o| o.on_fields(t, &files));
                }
                Ok(_) => {}
                Err(e) => crate::log::message(&format!("warning: {e}")),
            }
            if !matches!(status, RunStatus::Failed(_)) {
                match self.model.checkpoint() {
                    Ok(bytes) => {
                        if let Err(e) = write_atomic(&dir.join("restart.esk"), &bytes) {
                            crate::log::message(&format!("warning: cannot write restart.esk: {e}"));
                        }
                    }
                    Err(e) => crate::log::message(&format!("warning: {e}")),
                }
            }
        }
        let final_values: Vec<(String, f64)> = match hist.values.last() {
            Some(v) => plan.names.iter().zip(v).map(|(n, v)| (n.name.clone(), *v)).collect(),
            None => Vec::new(),
        };
        let expectations = check_expectations(&self.scenario.expect, &plan.names, hist, status, &self.scenario.stages);
        let outcome = RunOutcome {
            status: status.clone(),
            steps: *steps,
            particle_steps: *particle_steps,
            wall_time_s: st.wall(),
            time: self.model.time(),
            final_values,
            stages: reports.clone(),
            expectations,
        };
        if let Some(dir) = &self.out_dir {
            let key = self.checkpoints.as_ref().map(|c| c.scenario_key);
            if let Err(e) = write_summary(dir, &plan.info, &outcome, key) {
                crate::log::message(&format!("warning: cannot write summary.json: {e}"));
            }
        }
        self.each(|o| o.on_finish(&outcome));
        outcome
    }
}
