//! The [`Executor`]: runs a [`Model`] through a scenario's stages. A run is a sequence of
//! phases, each a function of its own: restore a checkpoint ([`Executor::restore`]),
//! open the outputs, then per stage ([`Executor::run_stage`]) sample
//! ([`Executor::sample`]), write field frames, test the stop rules, take periodic
//! checkpoints and advance to the next sample time ([`Executor::advance_to`]); at the
//! end, the stop checkpoint and the run's products ([`Executor::finish`]).
//!
//! The file writers are observers like any other, handed in by the front end
//! ([`Executor::with_writers`]); the executor only knows that their failure ends the run.
//!
//! The phases, one file each:
//!
//! - `start.rs`: restore a checkpoint, open the outputs, fix the run's plan and the stage
//!   loop's first state;
//! - `stage.rs`: one stage: sample, write frames, test the stop rules, advance the model
//!   in chunks while looking at the control;
//! - `saves.rs`: the periodic checkpoints and the one a stopped run leaves;
//! - `finish.rs`: the final frame, the model's products, `restart.esk`, the expectations
//!   and `summary.json`.
//!
//! This file holds the [`Executor`], the state the phases share (the plan, the loop's
//! state, the stage cursor) and the top of the run ([`Executor::run`]).

mod finish;
mod saves;
mod stage;
mod start;

use std::io;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use super::checkpoint::{CheckpointSpec, History};
use super::control::Control;
use crate::error::ModelError;
use crate::model::{Model, ObservableInfo};
use crate::observer::{Observer, RunInfo, RunOutcome, RunStatus, StageReport};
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
