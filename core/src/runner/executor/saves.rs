//! The checkpoints the executor takes: a periodic one right after a sample, when one is
//! due by wall time or by simulated time ([`Executor::periodic_checkpoint`]), and at the
//! end the one a stopped run leaves to be resumed ([`Executor::stop_checkpoint`]); both
//! write the stage loop's state as `restart.json` ([`Executor::progress`]) beside the
//! model's `restart.esk`. The format itself is [`crate::runner::checkpoint`]'s.

use std::time::Instant;

use super::{Executor, LoopState, Plan, StageCursor};
use crate::observer::{RunStatus, StageReport};
use crate::runner::checkpoint::{save_checkpoint, CheckpointSpec, RunProgress, PROGRESS_FORMAT};

impl Executor {
    /// A periodic checkpoint, right after a sample at `t`, when one is due by wall time
    /// or by simulated time.
    pub(super) fn periodic_checkpoint(&mut self, plan: &Plan, st: &mut LoopState, cur: &StageCursor, t: f64) {
        let Some(spec) = &self.checkpoints else { return };
        let by_wall = spec.interval_s.is_some_and(|i| st.last_checkpoint.elapsed().as_secs_f64() >= i);
        let by_sim = plan.sim_every.is_some_and(|e| t - st.last_checkpoint_t >= e * (1.0 - 1e-9));
        if by_wall || by_sim {
            let p = self.progress(spec, st, t, (cur.si, cur.t0, cur.k, None, cur.next_field));
            if let Err(e) = save_checkpoint(&spec.dir, &*self.model, &p) {
                crate::log::message(&format!("warning: cannot write a checkpoint in {}: {e}", spec.dir.display()));
            }
            st.hist = p.hist;
            st.last_checkpoint = Instant::now();
            st.last_checkpoint_t = t;
        }
    }

    /// The `restart.json` content at model time `time`, in stage `(si, t0, k, target,
    /// next_field)`; it takes the history, which the caller puts back after saving.
    fn progress(&self, spec: &CheckpointSpec, st: &mut LoopState, time: f64, at: (usize, f64, u64, Option<f64>, f64)) -> RunProgress {
        let (stage_index, stage_start, k, target, next_field) = at;
        RunProgress {
            format: PROGRESS_FORMAT.into(),
            scenario: self.scenario.name.clone(),
            key: format!("{:016x}", spec.key),
            time,
            stage_index,
            stage_start,
            k,
            target,
            next_field,
            frame: st.frame,
            last_frame_time: st.last_frame_time.is_finite().then_some(st.last_frame_time),
            steps: st.steps,
            particle_steps: st.particle_steps,
            wall_s: st.wall(),
            reports: st.reports.clone(),
            hist: std::mem::take(&mut st.hist),
        }
    }

    /// A stopped run saves where it stopped, to be resumed; a finished one removes its
    /// `restart.json`; a failed one keeps its last periodic checkpoint (a failure to
    /// write, a full disk, can be resumed from it once the cause is fixed). A stopped
    /// run's interrupted stage is reported as far as it got.
    pub(super) fn stop_checkpoint(&mut self, plan: &Plan, st: &mut LoopState) {
        if let Some(spec) = &self.checkpoints {
            match (&st.status, st.stop_target) {
                (RunStatus::Stopped, Some((si, t0, k, target, next_field))) => {
                    let p = self.progress(spec, st, self.model.time(), (si, t0, k, Some(target), next_field));
                    if let Err(e) = save_checkpoint(&spec.dir, &*self.model, &p) {
                        crate::log::message(&format!("warning: cannot write a checkpoint in {}: {e}", spec.dir.display()));
                    }
                    st.hist = p.hist;
                }
                (RunStatus::Failed(_), _) => {}
                _ => {
                    let _ = std::fs::remove_file(spec.dir.join("restart.json"));
                }
            }
        }
        if matches!(st.status, RunStatus::Stopped) {
            if let Some((si, t0, ..)) = st.stop_target {
                st.reports.push(StageReport { name: plan.stages[si].name.clone(), start_time: t0, end_time: self.model.time(), steady: None });
            }
        }
    }
}
