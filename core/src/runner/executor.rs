//! The [`Executor`]: runs a [`Model`] through a scenario's stages. A run is a sequence of
//! phases, each a function of its own: restore a checkpoint ([`Executor::restore`]),
//! open the outputs, then per stage ([`Executor::run_stage`]) sample
//! ([`Executor::sample`]), write field frames, test the stop rules, take periodic
//! checkpoints and advance to the next sample time ([`Executor::advance_to`]); at the
//! end, the stop checkpoint and the run's products ([`Executor::finish`]).
//!
//! The file writers are observers like any other, handed in by the front end
//! ([`Executor::with_writers`]); the executor only knows that their failure ends the run.

use std::io;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use super::checkpoint::{read_checkpoint, save_checkpoint, CheckpointSpec, History, RunProgress, PROGRESS_FORMAT};
use super::checkpoint::write_atomic;
use super::control::Control;
use super::criteria::{check_expectations, steady_reason};
use super::summary::write_summary;
use crate::error::ModelError;
use crate::model::{Model, ObservableInfo};
use crate::observer::{Observer, RunInfo, RunOutcome, RunStatus, Sample, StageReport};
use crate::scenario::{Scenario, StageSpec};
use crate::stop::ActiveRun;

/// Grain-steps between two looks at the control in a grain scene: about a third of a
/// second at the paper packing's 1.3e7 particle-steps/s on 2 cores (58,000 grains: 68
/// steps; up to 200 steps for small scenes).
const STOP_CHECK_PARTICLE_STEPS: u64 = 4_000_000;

/// Runs a model through a scenario.
pub struct Executor {
    model: Box<dyn Model>,
    scenario: Scenario,
    out_dir: Option<PathBuf>,
    observers: Vec<Box<dyn Observer>>,
    /// The run's own file writers, placed before the other observers when the run starts.
    writers: Vec<Box<dyn Observer>>,
    control: Arc<Control>,
    checkpoints: Option<CheckpointSpec>,
    /// Steps per `advance` call between control checks.
    pub chunk_steps: u64,
    /// How many of the first observers are the run's own file writers (CSV, ParaView
    /// index), whose failure (a full disk) ends the run instead of losing rows.
    file_writers: usize,
    /// The first failure of one of those writers.
    writer_error: Option<String>,
}

/// What a run follows, fixed when it starts.
struct Plan {
    names: Vec<ObservableInfo>,
    info: RunInfo,
    stages: Vec<StageSpec>,
    /// Sample interval, s.
    interval: f64,
    fields_interval: Option<f64>,
    write_fields: bool,
    /// Simulated time between periodic checkpoints (`output.checkpoint_count`).
    sim_every: Option<f64>,
    /// Steps per `advance` call between looks at the control.
    chunk: u64,
}

/// The stage loop's state across stages (what a checkpoint saves, and the counters).
struct LoopState {
    started: Instant,
    /// Wall time of the earlier processes of a resumed run, s.
    wall_before: f64,
    hist: History,
    values: Vec<f64>,
    steps: u64,
    particle_steps: u64,
    reports: Vec<StageReport>,
    frame: usize,
    last_frame_time: f64,
    last_checkpoint: Instant,
    last_checkpoint_t: f64,
    elapsed_planned: f64,
    status: RunStatus,
    /// Where a stopped run was: (stage, stage start, k, target, next field time).
    stop_target: Option<(usize, f64, u64, f64, f64)>,
}

impl LoopState {
    fn wall(&self) -> f64 {
        self.wall_before + self.started.elapsed().as_secs_f64()
    }
}

/// The stage being run.
struct StageCursor {
    si: usize,
    t0: f64,
    end: f64,
    /// Index of the next sample time, `t0 + k * interval`.
    k: u64,
    next_field: f64,
    /// The sample time a stopped run was advancing to.
    pending_target: Option<f64>,
    report: StageReport,
}

/// What comes after a sample.
enum Next {
    /// Advance to the next sample time.
    Advance,
    /// The stage is over (its end, or steady).
    StageDone,
    /// The run ends (status set).
    Abort,
}

impl Executor {
    /// Uses an existing control handle (so a UI can hold it before the model is built).
    pub fn with_control(mut self, control: Arc<Control>) -> Self {
        self.control = control;
        self
    }

    /// An executor for `model` following `scenario`, with `writers` as the run's file
    /// writers (see [`crate::output::run_writers`]): observers that come before all
    /// others and whose failure (a full disk) ends the run. `out_dir` (if any) is created
    /// and receives `snapshots/`, `summary.json` and `restart.esk`.
    pub fn with_writers(model: Box<dyn Model>, scenario: Scenario, out_dir: Option<PathBuf>, writers: Vec<Box<dyn Observer>>) -> Self {
        Self {
            model,
            scenario,
            out_dir,
            observers: Vec::new(),
            writers,
            control: Arc::new(Control::default()),
            checkpoints: None,
            chunk_steps: 200,
            file_writers: 0,
            writer_error: None,
        }
    }

    /// Saves resumable checkpoints (see [`CheckpointSpec`]); with `resume`, continues the
    /// run from the one in `spec.dir`.
    pub fn with_checkpoints(mut self, spec: CheckpointSpec) -> Self {
        self.checkpoints = Some(spec);
        self
    }

    /// Adds an observer.
    pub fn observe(&mut self, o: Box<dyn Observer>) -> &mut Self {
        self.observers.push(o);
        self
    }

    /// The control handle (clone it to another thread).
    pub fn control(&self) -> Arc<Control> {
        self.control.clone()
    }

    /// The model (after a run: its final state).
    pub fn model(&self) -> &dyn Model {
        &*self.model
    }

    fn each(&mut self, mut f: impl FnMut(&mut dyn Observer) -> io::Result<()>) {
        for (k, o) in self.observers.iter_mut().enumerate() {
            if let Err(e) = f(&mut **o) {
                if k < self.file_writers {
                    self.writer_error.get_or_insert_with(|| e.to_string());
                } else {
                    crate::log::message(&format!("warning: an output writer failed: {e}"));
                }
            }
        }
    }

    /// The run's file writers' first failure, as the reason the run ends.
    fn take_writer_error(&mut self) -> Option<RunStatus> {
        self.writer_error.take().map(|e| {
            let dir = self.out_dir.as_ref().map(|d| d.display().to_string()).unwrap_or_default();
            RunStatus::Failed(format!("cannot write the outputs in {dir}: {e}"))
        })
    }

    /// Runs every stage and returns how it went. Errors inside the run end it with
    /// [`RunStatus::Failed`]; what was written so far stays.
    pub fn run(&mut self) -> RunOutcome {
        let _active = ActiveRun::start();
        let started = Instant::now();
        // A resumed run: restore the model and the loop's state first.
        let mut resume = match self.restore() {
            Ok(r) => r,
            Err(e) => return self.fail_early(started, e),
        };
        if let Err(e) = self.open_outputs() {
            return self.fail_early(started, e);
        }
        let plan = self.plan(resume.as_ref());
        let info = plan.info.clone();
        self.each(|o| o.on_start(&info));
        if let Some(failed) = self.take_writer_error() {
            return RunOutcome { status: failed, ..self.fail_early(started, String::new()) };
        }
        let mut st = self.loop_state(started, &plan, resume.as_mut());
        for (si, stage) in plan.stages.iter().enumerate() {
            let resumed = match &resume {
                Some(p) if p.stage_index > si => {
                    st.elapsed_planned += stage.duration;
                    continue;
                }
                Some(p) if p.stage_index == si => resume.take(),
                _ => None,
            };
            if !self.run_stage(&plan, &mut st, si, stage, resumed) {
                break;
            }
        }
        self.stop_checkpoint(&plan, &mut st);
        self.finish(&plan, st)
    }

    /// The checkpoint a resumed run continues from (None: a fresh run), with the model
    /// restored to it and the history's columns mapped by name.
    fn restore(&mut self) -> Result<Option<RunProgress>, String> {
        let Some(spec) = self.checkpoints.clone().filter(|c| c.resume) else { return Ok(None) };
        let (mut p, bytes) = read_checkpoint(&spec.dir, spec.key, &self.scenario.name)?;
        self.model.restore(&bytes).map_err(|e| format!("{}: {e}", spec.dir.join("restart.esk").display()))?;
        let t = self.model.time();
        if (t - p.time).abs() > 1e-9 * t.abs().max(1.0) {
            return Err(format!(
                "{}: restart.esk is at t = {t:e} s but restart.json at {:e} s (written by different runs)",
                spec.dir.display(),
                p.time
            ));
        }
        if p.stage_index >= self.scenario.stages.len() {
            return Err(format!("{}: stage {} is not in this scenario", spec.dir.display(), p.stage_index));
        }
        // The history's columns by name, before any writer touches the outputs.
        let current: Vec<String> = self.model.observable_names().into_iter().map(|n| n.name).collect();
        p.hist.map_to(&current).map_err(|e| format!("{}: {e}", spec.dir.join("restart.json").display()))?;
        crate::log::message(&format!(
            "esker: resuming `{}` from t = {:.6} s (stage `{}`) in {}",
            self.scenario.name,
            p.time,
            self.scenario.stages[p.stage_index].name,
            spec.dir.display()
        ));
        Ok(Some(p))
    }

    /// Creates the output folder and puts the file writers first among the observers.
    fn open_outputs(&mut self) -> Result<(), String> {
        if let Some(d) = &self.out_dir {
            std::fs::create_dir_all(d).map_err(|e| format!("cannot create output folder {}: {e}", d.display()))?;
        }
        let writers = std::mem::take(&mut self.writers);
        self.file_writers = writers.len();
        self.observers.splice(0..0, writers);
        Ok(())
    }

    fn plan(&self, resume: Option<&RunProgress>) -> Plan {
        let names = self.model.observable_names();
        let info = RunInfo {
            scenario: self.scenario.name.clone(),
            model: self.model.kind().to_string(),
            observables: names.clone(),
            grains: self.model.grain_count(),
            stages: self.scenario.stages.clone(),
            total_duration: self.scenario.stages.iter().map(|s| s.duration).sum(),
            resumed_at: resume.map(|p| p.time),
        };
        // Periodic checkpoints by simulated time too (`output.checkpoint_count` over the
        // planned duration), so a short run killed outright has something to resume.
        let sim_every = match self.scenario.output.checkpoint_count {
            0 => None,
            n => Some(info.total_duration / n as f64).filter(|e| *e > 0.0),
        };
        // Steps between looks at the control: `chunk_steps`, fewer in a large grain scene
        // so that a stop acts within about a second at any size (stepping is the same
        // whatever the chunks, a DEM scene's `advance` being a loop of single steps).
        let chunk = match info.grains as u64 {
            0 => self.chunk_steps,
            n => self.chunk_steps.min((STOP_CHECK_PARTICLE_STEPS / n).max(1)),
        };
        Plan {
            names,
            stages: self.scenario.stages.clone(),
            interval: self.scenario.output.interval,
            fields_interval: self.scenario.output.fields_interval,
            write_fields: self.scenario.output.fields && self.out_dir.is_some(),
            sim_every,
            chunk,
            info,
        }
    }

    /// The loop's state at the start: fresh, or taken over from the checkpoint.
    fn loop_state(&self, started: Instant, plan: &Plan, resume: Option<&mut RunProgress>) -> LoopState {
        let mut st = LoopState {
            started,
            wall_before: 0.0,
            hist: History { names: Some(plan.names.iter().map(|n| n.name.clone()).collect()), ..History::default() },
            values: Vec::with_capacity(plan.names.len()),
            steps: 0,
            particle_steps: 0,
            reports: Vec::new(),
            frame: 0,
            last_frame_time: f64::NAN,
            last_checkpoint: Instant::now(),
            last_checkpoint_t: self.model.time(),
            elapsed_planned: 0.0,
            status: RunStatus::Completed,
            stop_target: None,
        };
        if let Some(p) = resume {
            st.hist = std::mem::take(&mut p.hist);
            st.steps = p.steps;
            st.particle_steps = p.particle_steps;
            st.reports = std::mem::take(&mut p.reports);
            st.frame = p.frame;
            st.last_frame_time = p.last_frame_time.unwrap_or(f64::NAN);
            st.wall_before = p.wall_s;
            st.last_checkpoint_t = p.time;
        }
        st
    }

    /// Runs stage `si` (from the checkpoint `resumed`, if it is the one a resumed run was
    /// in); false when the run ends here.
    fn run_stage(&mut self, plan: &Plan, st: &mut LoopState, si: usize, stage: &StageSpec, resumed: Option<RunProgress>) -> bool {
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

    /// A periodic checkpoint, right after a sample at `t`, when one is due by wall time
    /// or by simulated time.
    fn periodic_checkpoint(&mut self, plan: &Plan, st: &mut LoopState, cur: &StageCursor, t: f64) {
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

    /// A stopped run saves where it stopped, to be resumed; a finished one removes its
    /// `restart.json`; a failed one keeps its last periodic checkpoint (a failure to
    /// write, a full disk, can be resumed from it once the cause is fixed). A stopped
    /// run's interrupted stage is reported as far as it got.
    fn stop_checkpoint(&mut self, plan: &Plan, st: &mut LoopState) {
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

    /// The final frame, the model's end-of-run products, `restart.esk`, the expectations
    /// and `summary.json`; tells the observers.
    fn finish(&mut self, plan: &Plan, st: LoopState) -> RunOutcome {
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

    fn record_final(&mut self, values: &mut Vec<f64>, hist: &mut History, si: usize) {
        self.model.observables(values);
        hist.times.push(self.model.time());
        hist.stage.push(si);
        hist.values.push(values.clone());
    }

    fn write_frame(&mut self, frame: usize) -> Result<(), ModelError> {
        let dir = self.out_dir.clone().expect("only called with an output folder");
        let files = self.model.write_fields(&dir, frame)?;
        let t = self.model.time();
        self.each(|o| o.on_fields(t, &files));
        Ok(())
    }

    fn fail_early(&mut self, started: Instant, msg: String) -> RunOutcome {
        RunOutcome {
            status: RunStatus::Failed(msg),
            steps: 0,
            particle_steps: 0,
            wall_time_s: started.elapsed().as_secs_f64(),
            time: self.model.time(),
            final_values: Vec::new(),
            stages: Vec::new(),
            expectations: Vec::new(),
        }
    }
}
