//! One stage of a run ([`Executor::run_stage`]): begin (or resume) it in the model, then
//! sample ([`Executor::sample`]: observables to the observers, a field frame when one is
//! due, the stage's end and steady-state stop, a periodic checkpoint) and advance to the
//! next sample time ([`Executor::advance_to`], in chunks, looking at the control between
//! them for stop, pause and single step) until the stage is over or the run ends.

use super::{Executor, LoopState, Next, Plan, StageCursor};
use crate::observer::{RunStatus, Sample, StageReport};
use crate::runner::checkpoint::RunProgress;
use crate::runner::criteria::steady_reason;
use crate::scenario::StageSpec;

impl Executor {
    /// Runs stage `si` (from the checkpoint `resumed`, if it is the one a resumed run was
    /// in); false when the run ends here.
    pub(super) fn run_stage(&mut self, plan: &Plan, st: &mut LoopState, si: usize, stage: &StageSpec, resumed: Option<RunProgress>) -> bool {
        let resuming = resumed.is_some();
        let begun = if resuming { self.model.resume_stage(stage, si) } else { self.model.begin_stage(stage, si) };
        if let Err(e) = begun {
            st.status = RunStatus::Failed(e.to_string());
            return false;
        }
        let (t0, k, next_field, pending_target) = match resumed {
            Some(p) => (p.stage_start, p.k, p.next_field, p.target),
            None => (self.model.time(), 1u64, self.model.time(), None),
        };
        let report = StageReport { name: stage.name.clone(), start_time: t0, end_time: t0, steady: None };
        let mut cur = StageCursor { si, t0, end: t0 + stage.duration, k, next_field, pending_target, report };
        self.each(|o| o.on_stage(si, stage, t0));
        // A resumed stage has already sampled (and checked) the checkpoint's time.
        let mut skip_sample = resuming;
        loop {
            if !skip_sample {
                match self.sample(plan, st, stage, &mut cur) {
                    Next::Advance => {}
                    Next::StageDone => break,
                    Next::Abort => return false,
                }
            }
            skip_sample = false;
            // Advance to the next sample time, checking the control between chunks.
            let target = match cur.pending_target.take() {
                Some(t) => t,
                None => {
                    let t = (cur.t0 + cur.k as f64 * plan.interval).min(cur.end);
                    cur.k += 1;
                    t
                }
            };
            if !self.advance_to(plan, st, &mut cur, target) {
                return false;
            }
        }
        cur.report.end_time = self.model.time();
        st.reports.push(cur.report);
        st.elapsed_planned += stage.duration;
        true
    }

    /// Samples the observables, tells the observers, writes a field frame when one is
    /// due, tests the stage's end and stop rules and takes a periodic checkpoint.
    fn sample(&mut self, plan: &Plan, st: &mut LoopState, stage: &StageSpec, cur: &mut StageCursor) -> Next {
        let t = self.model.time();
        self.model.observables(&mut st.values);
        let total = plan.info.total_duration;
        let progress = if total > 0.0 { ((st.elapsed_planned + (t - cur.t0)) / total).clamp(0.0, 1.0) } else { 1.0 };
        let sample = Sample {
            time: t,
            stage: &stage.name,
            stage_index: cur.si,
            values: &st.values,
            wall_s: st.wall(),
            steps: st.steps,
            particle_steps: st.particle_steps,
            progress,
            time_step: self.model.time_step(),
        };
        for (k, o) in self.observers.iter_mut().enumerate() {
            if let Err(e) = o.on_sample(&sample) {
                if k < self.file_writers {
                    self.writer_error.get_or_insert_with(|| e.to_string());
                } else {
                    crate::log::message(&format!("warning: an output writer failed: {e}"));
                }
            }
            o.on_model(&*self.model);
        }
        if let Some(failed) = self.take_writer_error() {
            st.status = failed;
            return Next::Abort;
        }
        st.hist.times.push(t);
        st.hist.stage.push(cur.si);
        st.hist.values.push(st.values.clone());
        if plan.write_fields && (st.frame == 0 || plan.fields_interval.is_some_and(|_| t >= cur.next_field - 1e-12)) {
            match self.write_frame(st.frame) {
                Ok(()) => {
                    st.frame += 1;
                    st.last_frame_time = t;
                }
                Err(e) => {
                    st.status = RunStatus::Failed(e.to_string());
                    return Next::Abort;
                }
            }
            if let Some(fi) = plan.fields_interval {
                while cur.next_field <= t + 1e-12 {
                    cur.next_field += fi;
                }
            }
            if let Some(failed) = self.take_writer_error() {
                st.status = failed;
                return Next::Abort;
            }
        }
        if t >= cur.end - 1e-12 * cur.end.abs().max(1.0) {
            return Next::StageDone;
        }
        if let Some(ss) = &stage.steady {
            if let Some(reason) = steady_reason(ss, &plan.names, &st.hist, cur.si, cur.t0, t) {
                cur.report.steady = Some(reason);
                return Next::StageDone;
            }
        }
        self.periodic_checkpoint(plan, st, cur, t);
        Next::Advance
    }

    /// Steps the model to `target` in chunks, looking at the control between them (stop,
    /// pause, single step); false when the run ends here (stopped or failed).
    fn advance_to(&mut self, plan: &Plan, st: &mut LoopState, cur: &mut StageCursor, target: f64) -> bool {
        let mut single = false;
        while self.model.time() < target {
            if self.control.stop_requested() {
                st.status = RunStatus::Stopped;
                cur.report.end_time = self.model.time();
                st.stop_target = Some((cur.si, cur.t0, cur.k, target, cur.next_field));
                return false;
            }
            if self.control.paused() && !single {
                if self.control.take_single_step() {
                    single = true;
                } else {
                    std::thread::sleep(std::time::Duration::from_millis(20));
                    continue;
                }
            }
            match self.model.advance(target, plan.chunk) {
                Ok(r) => {
                    st.steps += r.steps;
                    st.particle_steps += r.particle_steps;
                }
                Err(e) => {
                    st.status = RunStatus::Failed(e.to_string());
                    cur.report.end_time = self.model.time();
                    st.reports.push(cur.report.clone());
                    self.record_final(&mut st.values, &mut st.hist, cur.si);
                    return false;
                }
            }
        }
        true
    }
}
