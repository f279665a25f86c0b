//! The [`Executor`]: runs a [`Model`] through a scenario's stages, samples observables,
//! writes field frames, stops stages that became steady, checks expectations and tells
//! [`Observer`]s (argmin's executor with observers and checkpoints).
//!
//! The executor can be steered from another thread through [`Control`] (pause, single
//! step, stop): the terminal UI runs the executor on its own thread and only ever sends
//! commands and receives samples.

use std::io;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

use serde_json::json;

use crate::error::ModelError;
use crate::model::{Model, ObservableInfo};
use crate::scenario::{Expectation, Scenario, StageSpec};

/// What observers learn when a run starts.
#[derive(Debug, Clone)]
pub struct RunInfo {
    /// Scenario name.
    pub scenario: String,
    /// Model kind.
    pub model: String,
    /// Observables, in the order of [`Sample::values`].
    pub observables: Vec<ObservableInfo>,
    /// Number of grains (0 for continuum models).
    pub grains: usize,
    /// The stages.
    pub stages: Vec<StageSpec>,
    /// Sum of stage durations, s.
    pub total_duration: f64,
    /// Simulation time of the checkpoint this run continues from (None: a fresh run).
    /// Writers keep what they wrote up to that time and append.
    pub resumed_at: Option<f64>,
}

/// One sample of the observables.
#[derive(Debug, Clone)]
pub struct Sample<'a> {
    /// Simulation time, s.
    pub time: f64,
    /// Stage name.
    pub stage: &'a str,
    /// Stage index.
    pub stage_index: usize,
    /// Values, in the order of [`RunInfo::observables`].
    pub values: &'a [f64],
    /// Wall-clock seconds since the run started.
    pub wall_s: f64,
    /// Time steps so far.
    pub steps: u64,
    /// Grain-steps so far.
    pub particle_steps: u64,
    /// Fraction of the planned simulated time done, 0..1.
    pub progress: f64,
    /// Current Δt, s.
    pub time_step: f64,
}

/// How a stage ended.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StageReport {
    /// Stage name.
    pub name: String,
    /// Simulation time at its start, s.
    pub start_time: f64,
    /// Simulation time at its end, s.
    pub end_time: f64,
    /// Why it ended early, if it became steady.
    pub steady: Option<String>,
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum RunStatus {
    /// Every stage ran to its end (or became steady).
    Completed,
    /// Stopped on request.
    Stopped,
    /// An error ended the run; the message says why.
    Failed(String),
}

/// One checked expectation.
#[derive(Debug, Clone, PartialEq)]
pub struct ExpectationResult {
    /// Human-readable statement of the expectation.
    pub description: String,
    /// Whether it held.
    pub passed: bool,
    /// What was measured.
    pub detail: String,
}

/// The end of a run.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    /// How it ended.
    pub status: RunStatus,
    /// Time steps taken.
    pub steps: u64,
    /// Grain-steps taken.
    pub particle_steps: u64,
    /// Wall-clock duration, s.
    pub wall_time_s: f64,
    /// Simulation time reached, s.
    pub time: f64,
    /// Final value of every observable.
    pub final_values: Vec<(String, f64)>,
    /// Per-stage reports.
    pub stages: Vec<StageReport>,
    /// Expectation results.
    pub expectations: Vec<ExpectationResult>,
}

impl RunOutcome {
    /// The final value of an observable.
    pub fn final_value(&self, name: &str) -> Option<f64> {
        self.final_values.iter().find(|(n, _)| n == name).map(|(_, v)| *v)
    }
}

/// Receives the run's events. Every hook has a default that does nothing.
pub trait Observer: Send {
    /// The run starts.
    fn on_start(&mut self, _info: &RunInfo) -> io::Result<()> {
        Ok(())
    }
    /// A stage starts.
    fn on_stage(&mut self, _index: usize, _stage: &StageSpec, _time: f64) -> io::Result<()> {
        Ok(())
    }
    /// A sample of the observables.
    fn on_sample(&mut self, _sample: &Sample<'_>) -> io::Result<()> {
        Ok(())
    }
    /// Field files were written (paths relative to the output folder).
    fn on_fields(&mut self, _time: f64, _files: &[PathBuf]) -> io::Result<()> {
        Ok(())
    }
    /// Live model views for displays; called at each sample with the model.
    fn on_model(&mut self, _model: &dyn Model) {}
    /// The run ended.
    fn on_finish(&mut self, _outcome: &RunOutcome) -> io::Result<()> {
        Ok(())
    }
}

static STOP_ALL: AtomicBool = AtomicBool::new(false);

/// Grain-steps between two looks at the control in a grain scene: about a third of a
/// second at the paper packing's 1.3e7 particle-steps/s on 2 cores (58,000 grains: 68
/// steps; up to 200 steps for small scenes).
const STOP_CHECK_PARTICLE_STEPS: u64 = 4_000_000;

/// Asks every run of this process to stop at its next check, as [`Control::stop`] does
/// for one: outputs, `summary.json` and `restart.esk` are written. For signal handlers
/// (Ctrl-C, SIGTERM, a dropped SSH session's SIGHUP); a preparation that is stopped is
/// not cached.
pub fn stop_all() {
    STOP_ALL.store(true, Ordering::SeqCst);
}

/// Whether [`stop_all`] was called.
pub fn stop_all_requested() -> bool {
    STOP_ALL.load(Ordering::SeqCst)
}

static RUNS_ACTIVE: AtomicU64 = AtomicU64::new(0);

/// Number of [`Executor::run`] calls in progress in this process; a run counts until its
/// outputs, `summary.json` and `restart.esk` are written (for a signal handler that must
/// not end the process before that).
pub fn runs_active() -> u64 {
    RUNS_ACTIVE.load(Ordering::SeqCst)
}

struct ActiveRun;

impl ActiveRun {
    fn start() -> Self {
        RUNS_ACTIVE.fetch_add(1, Ordering::SeqCst);
        ActiveRun
    }
}

impl Drop for ActiveRun {
    fn drop(&mut self) {
        RUNS_ACTIVE.fetch_sub(1, Ordering::SeqCst);
    }
}

/// Where and how often a run saves the point it can be resumed from.
#[derive(Debug, Clone)]
pub struct CheckpointSpec {
    /// Folder of `restart.esk` (the model) and `restart.json` (the run's progress).
    pub dir: PathBuf,
    /// Wall-clock seconds between checkpoints (None: only at a stop).
    pub interval_s: Option<f64>,
    /// Continue from the checkpoint in `dir` instead of starting afresh.
    pub resume: bool,
    /// Identity of the trajectory ([`crate::build::run_key`]: text, overrides other than
    /// stop rules, plugins, preparations), stored in `restart.json`: a checkpoint of
    /// another is refused.
    pub key: u64,
    /// Identity of the whole scenario, stop rules included ([`crate::build::cache_key`]),
    /// written into `summary.json` for `esker prepare --adopt`.
    pub scenario_key: u64,
}

/// The run's own state at a checkpoint (`restart.json`, next to the model's
/// `restart.esk`): enough to continue the stage loop where it was.
#[derive(serde::Serialize, serde::Deserialize)]
struct RunProgress {
    format: String,
    scenario: String,
    key: String,
    /// Model time of the checkpoint (checked against the restored model), s.
    time: f64,
    stage_index: usize,
    stage_start: f64,
    k: u64,
    /// The sample time being advanced to when the checkpoint was taken (after a stop);
    /// None: taken right after a sample.
    target: Option<f64>,
    next_field: f64,
    frame: usize,
    last_frame_time: Option<f64>,
    steps: u64,
    particle_steps: u64,
    wall_s: f64,
    reports: Vec<StageReport>,
    hist: History,
}

const PROGRESS_FORMAT: &str = "esker-run-progress-1";

/// Reads `dir/restart.json` and `dir/restart.esk` of a resumable run.
fn read_checkpoint(dir: &Path, key: u64, scenario: &str) -> Result<(RunProgress, Vec<u8>), String> {
    let jp = dir.join("restart.json");
    let text = std::fs::read_to_string(&jp).map_err(|e| {
        format!("nothing to resume in {}: no restart.json ({e}); the run finished or never reached a checkpoint", dir.display())
    })?;
    let p: RunProgress = serde_json::from_str(&text).map_err(|e| format!("{}: not a run checkpoint: {e}", jp.display()))?;
    if p.format != PROGRESS_FORMAT {
        return Err(format!("{}: written by another version of esker ({}); start the run again", jp.display(), p.format));
    }
    if p.key != format!("{key:016x}") || p.scenario != scenario {
        return Err(format!(
            "{}: the checkpoint belongs to another scenario or other overrides (`{}`, key {}; this run: `{scenario}`, key {key:016x}); start it again or use its own file and --set options (only stop rules, --set stages[i].duration=... and stages[i].steady..., may change)",
            jp.display(),
            p.scenario,
            p.key
        ));
    }
    let ep = dir.join("restart.esk");
    let bytes = std::fs::read(&ep).map_err(|e| format!("{}: {e}", ep.display()))?;
    Ok((p, bytes))
}

/// Writes `bytes` to `path` through a temporary file, so a crash never leaves half a file.
/// A failed write (a full disk) removes its temporary file and leaves `path` as it was.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let tmp = path.with_extension("tmp");
    let written = std::fs::write(&tmp, bytes).and_then(|()| std::fs::rename(&tmp, path));
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

/// Writes `dir/restart.esk` (the model) and then `dir/restart.json` (the run), each
/// atomically; a reader that finds the JSON finds the model state it belongs to.
///
/// Both files are written beside the old pair first (`restart.esk.new`,
/// `restart.json.new`) and renamed over it only when both are whole: a write that fails
/// (a full disk) removes the new files and leaves the last checkpoint as it was.
fn save_checkpoint(dir: &Path, model: &dyn Model, p: &RunProgress) -> io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let bytes = model.checkpoint().map_err(|e| io::Error::other(e.to_string()))?;
    let text = serde_json::to_string(p).map_err(io::Error::other)?;
    let (esk_new, json_new) = (dir.join("restart.esk.new"), dir.join("restart.json.new"));
    if let Err(e) = std::fs::write(&esk_new, &bytes).and_then(|()| std::fs::write(&json_new, text.as_bytes())) {
        let _ = std::fs::remove_file(&esk_new);
        let _ = std::fs::remove_file(&json_new);
        return Err(e);
    }
    let _ = std::fs::remove_file(dir.join("restart.json"));
    std::fs::rename(&esk_new, dir.join("restart.esk"))?;
    std::fs::rename(&json_new, dir.join("restart.json"))
}

/// Commands from another thread: pause, single step, stop.
#[derive(Debug, Default)]
pub struct Control {
    stop: AtomicBool,
    paused: AtomicBool,
    single_steps: AtomicU64,
}

impl Control {
    /// Asks the run to stop at the next check (outputs and a restart file are written).
    pub fn stop(&self) {
        self.stop.store(true, Ordering::SeqCst);
    }
    /// Whether a stop was asked for (for this run, or for all runs by [`stop_all`]).
    pub fn stop_requested(&self) -> bool {
        self.stop.load(Ordering::SeqCst) || STOP_ALL.load(Ordering::SeqCst)
    }
    /// Pauses or resumes.
    pub fn set_paused(&self, paused: bool) {
        self.paused.store(paused, Ordering::SeqCst);
    }
    /// Whether paused.
    pub fn paused(&self) -> bool {
        self.paused.load(Ordering::SeqCst)
    }
    /// While paused, allows one more sample interval to run.
    pub fn step_once(&self) {
        self.single_steps.fetch_add(1, Ordering::SeqCst);
    }
}

/// Runs a model through a scenario.
pub struct Executor {
    model: Box<dyn Model>,
    scenario: Scenario,
    out_dir: Option<PathBuf>,
    observers: Vec<Box<dyn Observer>>,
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

#[derive(serde::Serialize, serde::Deserialize)]
struct History {
    /// The observable of each column of `values`, so that a run resumed by an esker that
    /// reports other observables (a module gained one) maps the rows by name. None in
    /// checkpoints of older eskers.
    #[serde(default)]
    names: Option<Vec<String>>,
    times: Vec<f64>,
    stage: Vec<usize>,
    /// Observables not available in a stage are NaN, which JSON cannot hold: they are
    /// written as `null` and read back as NaN.
    #[serde(with = "nan_as_null")]
    values: Vec<Vec<f64>>,
}

impl History {
    /// Maps every row to the columns `current` by name (a column the row lacks is NaN)
    /// and records `current` as the names. A checkpoint without names must have rows of
    /// `current`'s width (the layout cannot be told otherwise).
    fn map_to(&mut self, current: &[String]) -> Result<(), String> {
        match self.names.take() {
            Some(old) => {
                if let Some(bad) = self.values.iter().find(|r| r.len() != old.len()) {
                    return Err(format!("a history row has {} values for {} observables", bad.len(), old.len()));
                }
                if old != current {
                    let index: Vec<Option<usize>> = current.iter().map(|n| old.iter().position(|o| o == n)).collect();
                    for row in self.values.iter_mut() {
                        *row = index.iter().map(|k| k.map_or(f64::NAN, |k| row[k])).collect();
                    }
                }
            }
            None => {
                if let Some(bad) = self.values.iter().find(|r| r.len() != current.len()) {
                    return Err(format!(
                        "written by an older esker that reported {} observables, not the {} this one reports ({}); resume it with the esker that wrote it, or start the run again",
                        bad.len(),
                        current.len(),
                        current.join(", ")
                    ));
                }
            }
        }
        self.names = Some(current.to_vec());
        Ok(())
    }
}

/// (De)serializes rows of f64 with NaN (and the infinities, which JSON cannot hold
/// either) as `null`, read back as NaN.
mod nan_as_null {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(rows: &[Vec<f64>], s: S) -> Result<S::Ok, S::Error> {
        let rows: Vec<Vec<Option<f64>>> =
            rows.iter().map(|r| r.iter().map(|v| v.is_finite().then_some(*v)).collect()).collect();
        rows.serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Vec<f64>>, D::Error> {
        let rows: Vec<Vec<Option<f64>>> = Vec::deserialize(d)?;
        Ok(rows.into_iter().map(|r| r.into_iter().map(|v| v.unwrap_or(f64::NAN)).collect()).collect())
    }
}

impl Executor {
    /// Uses an existing control handle (so a UI can hold it before the model is built).
    pub fn with_control(mut self, control: Arc<Control>) -> Self {
        self.control = control;
        self
    }

    /// An executor for `model` following `scenario`; `out_dir` (if any) receives
    /// `observables.csv`, `series.pvd`, `snapshots/`, `summary.json` and `restart.esk`.
    pub fn new(model: Box<dyn Model>, scenario: Scenario, out_dir: Option<PathBuf>) -> Self {
        Self { model, scenario, out_dir, observers: Vec::new(), control: Arc::new(Control::default()), checkpoints: None, chunk_steps: 200, file_writers: 0, writer_error: None }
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
        let mut resume: Option<RunProgress> = None;
        if let Some(spec) = self.checkpoints.clone().filter(|c| c.resume) {
            let restored = read_checkpoint(&spec.dir, spec.key, &self.scenario.name).and_then(|(p, bytes)| {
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
                Ok(p)
            });
            // The history's columns by name, before any writer touches the outputs.
            let restored = restored.and_then(|mut p| {
                let current: Vec<String> = self.model.observable_names().into_iter().map(|n| n.name).collect();
                p.hist.map_to(&current).map_err(|e| format!("{}: {e}", spec.dir.join("restart.json").display()))?;
                Ok(p)
            });
            match restored {
                Ok(p) => {
                    crate::log::message(&format!(
                        "esker: resuming `{}` from t = {:.6} s (stage `{}`) in {}",
                        self.scenario.name,
                        p.time,
                        self.scenario.stages[p.stage_index].name,
                        spec.dir.display()
                    ));
                    resume = Some(p);
                }
                Err(e) => return self.fail_early(started, e),
            }
        }
        if let Some(d) = &self.out_dir {
            if let Err(e) = std::fs::create_dir_all(d) {
                return self.fail_early(started, format!("cannot create output folder {}: {e}", d.display()));
            }
            let dir = d.clone();
            self.observers.insert(0, Box::new(crate::output::CsvWriter::new(&dir)));
            self.observers.insert(1, Box::new(crate::output::PvdWriter::new(&dir)));
            self.file_writers = 2;
        }
        let names = self.model.observable_names();
        let info = RunInfo {
            scenario: self.scenario.name.clone(),
            model: self.model.kind().to_string(),
            observables: names.clone(),
            grains: self.model.grain_count(),
            stages: self.scenario.stages.clone(),
            total_duration: self.scenario.stages.iter().map(|s| s.duration).sum(),
            resumed_at: resume.as_ref().map(|p| p.time),
        };
        self.each(|o| o.on_start(&info));
        if let Some(failed) = self.take_writer_error() {
            return RunOutcome { status: failed, ..self.fail_early(started, String::new()) };
        }

        let mut hist = History { names: Some(names.iter().map(|n| n.name.clone()).collect()), times: Vec::new(), stage: Vec::new(), values: Vec::new() };
        let mut values = Vec::with_capacity(names.len());
        let mut steps = 0u64;
        let mut particle_steps = 0u64;
        let mut reports = Vec::new();
        let mut frame = 0usize;
        let mut last_frame_time = f64::NAN;
        let mut wall_before = 0.0;
        if let Some(p) = resume.as_mut() {
            hist = std::mem::replace(&mut p.hist, History { names: None, times: Vec::new(), stage: Vec::new(), values: Vec::new() });
            steps = p.steps;
            particle_steps = p.particle_steps;
            reports = std::mem::take(&mut p.reports);
            frame = p.frame;
            last_frame_time = p.last_frame_time.unwrap_or(f64::NAN);
            wall_before = p.wall_s;
        }
        let wall = |started: &Instant| wall_before + started.elapsed().as_secs_f64();
        let mut last_checkpoint = Instant::now();
        // Periodic checkpoints by simulated time too (`output.checkpoint_count` over the
        // planned duration), so a short run killed outright has something to resume.
        let sim_every = match self.scenario.output.checkpoint_count {
            0 => None,
            n => Some(info.total_duration / n as f64).filter(|e| *e > 0.0),
        };
        let mut last_checkpoint_t = resume.as_ref().map_or(self.model.time(), |p| p.time);
        let mut status = RunStatus::Completed;
        let interval = self.scenario.output.interval;
        let fields_interval = self.scenario.output.fields_interval;
        let write_fields = self.scenario.output.fields && self.out_dir.is_some();
        let mut elapsed_planned = 0.0;
        let stages = self.scenario.stages.clone();
        // Steps between looks at the control: `chunk_steps`, fewer in a large grain scene
        // so that a stop acts within about a second at any size (stepping is the same
        // whatever the chunks, a DEM scene's `advance` being a loop of single steps).
        let chunk = match info.grains as u64 {
            0 => self.chunk_steps,
            n => self.chunk_steps.min((STOP_CHECK_PARTICLE_STEPS / n).max(1)),
        };
        // The state of the stage being run, for checkpoints.
        let mut stop_target: Option<(usize, f64, u64, f64, f64)> = None;

        'stages: for (si, stage) in stages.iter().enumerate() {
            let resuming = match &resume {
                Some(p) if p.stage_index > si => {
                    elapsed_planned += stage.duration;
                    continue;
                }
                Some(p) => p.stage_index == si,
                None => false,
            };
            let begun = if resuming { self.model.resume_stage(stage, si) } else { self.model.begin_stage(stage, si) };
            if let Err(e) = begun {
                status = RunStatus::Failed(e.to_string());
                break;
            }
            let (t0, mut k, mut next_field, mut pending_target) = match resume.take().filter(|_| resuming) {
                Some(p) => (p.stage_start, p.k, p.next_field, p.target),
                None => (self.model.time(), 1u64, self.model.time(), None),
            };
            let end = t0 + stage.duration;
            self.each(|o| o.on_stage(si, stage, t0));
            let mut report = StageReport { name: stage.name.clone(), start_time: t0, end_time: t0, steady: None };
            // A resumed stage has already sampled (and checked) the checkpoint's time.
            let mut skip_sample = resuming;
            loop {
                if !skip_sample {
                    // Sample.
                    let t = self.model.time();
                    self.model.observables(&mut values);
                    let progress = if info.total_duration > 0.0 {
                        ((elapsed_planned + (t - t0)) / info.total_duration).clamp(0.0, 1.0)
                    } else {
                        1.0
                    };
                    let sample = Sample {
                        time: t,
                        stage: &stage.name,
                        stage_index: si,
                        values: &values,
                        wall_s: wall(&started),
                        steps,
                        particle_steps,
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
                        status = failed;
                        break 'stages;
                    }
                    hist.times.push(t);
                    hist.stage.push(si);
                    hist.values.push(values.clone());
                    if write_fields && (frame == 0 || fields_interval.is_some_and(|_| t >= next_field - 1e-12)) {
                        match self.write_frame(frame) {
                            Ok(()) => {
                                frame += 1;
                                last_frame_time = t;
                            }
                            Err(e) => {
                                status = RunStatus::Failed(e.to_string());
                                break 'stages;
                            }
                        }
                        if let Some(fi) = fields_interval {
                            while next_field <= t + 1e-12 {
                                next_field += fi;
                            }
                        }
                        if let Some(failed) = self.take_writer_error() {
                            status = failed;
                            break 'stages;
                        }
                    }
                    if t >= end - 1e-12 * end.abs().max(1.0) {
                        break;
                    }
                    if let Some(ss) = &stage.steady {
                        if let Some(reason) = steady_reason(ss, &names, &hist, si, t0, t) {
                            report.steady = Some(reason);
                            break;
                        }
                    }
                    // A periodic checkpoint, right after a sample.
                    if let Some(spec) = &self.checkpoints {
                        let by_wall = spec.interval_s.is_some_and(|i| last_checkpoint.elapsed().as_secs_f64() >= i);
                        let by_sim = sim_every.is_some_and(|e| t - last_checkpoint_t >= e * (1.0 - 1e-9));
                        if by_wall || by_sim {
                            let p = RunProgress {
                                format: PROGRESS_FORMAT.into(),
                                scenario: self.scenario.name.clone(),
                                key: format!("{:016x}", spec.key),
                                time: t,
                                stage_index: si,
                                stage_start: t0,
                                k,
                                target: None,
                                next_field,
                                frame,
                                last_frame_time: last_frame_time.is_finite().then_some(last_frame_time),
                                steps,
                                particle_steps,
                                wall_s: wall(&started),
                                reports: reports.clone(),
                                hist,
                            };
                            if let Err(e) = save_checkpoint(&spec.dir, &*self.model, &p) {
                                crate::log::message(&format!("warning: cannot write a checkpoint in {}: {e}", spec.dir.display()));
                            }
                            hist = p.hist;
                            last_checkpoint = Instant::now();
                            last_checkpoint_t = t;
                        }
                    }
                }
                skip_sample = false;
                // Advance to the next sample time, checking the control between chunks.
                let target = match pending_target.take() {
                    Some(t) => t,
                    None => {
                        let t = (t0 + k as f64 * interval).min(end);
                        k += 1;
                        t
                    }
                };
                let mut single = false;
                while self.model.time() < target {
                    if self.control.stop_requested() {
                        status = RunStatus::Stopped;
                        report.end_time = self.model.time();
                        stop_target = Some((si, t0, k, target, next_field));
                        break 'stages;
                    }
                    if self.control.paused() && !single {
                        if self.control.single_steps.load(Ordering::SeqCst) > 0 {
                            self.control.single_steps.fetch_sub(1, Ordering::SeqCst);
                            single = true;
                        } else {
                            std::thread::sleep(std::time::Duration::from_millis(20));
                            continue;
                        }
                    }
                    match self.model.advance(target, chunk) {
                        Ok(r) => {
                            steps += r.steps;
                            particle_steps += r.particle_steps;
                        }
                        Err(e) => {
                            status = RunStatus::Failed(e.to_string());
                            report.end_time = self.model.time();
                            reports.push(report.clone());
                            self.record_final(&mut values, &mut hist, si);
                            break 'stages;
                        }
                    }
                }
            }
            report.end_time = self.model.time();
            reports.push(report);
            elapsed_planned += stage.duration;
        }

        // A stopped run can be resumed from where it stopped; a finished one cannot.
        if let Some(spec) = &self.checkpoints {
            match (&status, stop_target) {
                (RunStatus::Stopped, Some((si, t0, k, target, next_field))) => {
                    let p = RunProgress {
                        format: PROGRESS_FORMAT.into(),
                        scenario: self.scenario.name.clone(),
                        key: format!("{:016x}", spec.key),
                        time: self.model.time(),
                        stage_index: si,
                        stage_start: t0,
                        k,
                        target: Some(target),
                        next_field,
                        frame,
                        last_frame_time: last_frame_time.is_finite().then_some(last_frame_time),
                        steps,
                        particle_steps,
                        wall_s: wall(&started),
                        reports: reports.clone(),
                        hist,
                    };
                    if let Err(e) = save_checkpoint(&spec.dir, &*self.model, &p) {
                        crate::log::message(&format!("warning: cannot write a checkpoint in {}: {e}", spec.dir.display()));
                    }
                    hist = p.hist;
                }
                // A failed run keeps its last periodic checkpoint: a failure to write (a
                // full disk) can be resumed from it once the cause is fixed.
                (RunStatus::Failed(_), _) => {}
                _ => {
                    let _ = std::fs::remove_file(spec.dir.join("restart.json"));
                }
            }
        }
        if matches!(status, RunStatus::Stopped) {
            // The stage that was interrupted, as far as it got.
            if let Some((si, t0, ..)) = stop_target {
                reports.push(StageReport { name: stages[si].name.clone(), start_time: t0, end_time: self.model.time(), steady: None });
            }
        }

        // Final frame, end-of-run products and the restart point.
        if let Some(dir) = self.out_dir.clone() {
            if write_fields && frame > 0 && last_frame_time != self.model.time() && !matches!(status, RunStatus::Failed(_)) {
                if let Err(e) = self.write_frame(frame) {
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
            Some(v) => names.iter().zip(v).map(|(n, v)| (n.name.clone(), *v)).collect(),
            None => Vec::new(),
        };
        let expectations = check_expectations(&self.scenario.expect, &names, &hist, &status, &self.scenario.stages);
        let outcome = RunOutcome {
            status,
            steps,
            particle_steps,
            wall_time_s: wall(&started),
            time: self.model.time(),
            final_values,
            stages: reports,
            expectations,
        };
        if let Some(dir) = &self.out_dir {
            let key = self.checkpoints.as_ref().map(|c| c.scenario_key);
            if let Err(e) = write_summary(dir, &info, &outcome, key) {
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

fn steady_reason(
    ss: &crate::scenario::SteadySpec,
    names: &[ObservableInfo],
    hist: &History,
    si: usize,
    t0: f64,
    t: f64,
) -> Option<String> {
    if t - t0 < ss.min_time.max(ss.window) {
        return None;
    }
    let mut parts = Vec::new();
    for (name, tol) in &ss.tolerances {
        let col = names.iter().position(|n| &n.name == name)?;
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for k in (0..hist.times.len()).rev() {
            if hist.stage[k] != si || hist.times[k] < t - ss.window - 1e-12 {
                break;
            }
            let v = hist.values[k][col];
            if !v.is_finite() {
                return None;
            }
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if hi - lo > *tol {
            return None;
        }
        parts.push(format!("{name} varied {:.3e} ≤ {tol:.3e}", hi - lo));
    }
    Some(format!("steady at t = {t:.4} s: {} over the last {} s", parts.join(", "), ss.window))
}

fn check_expectations(
    expect: &[Expectation],
    names: &[ObservableInfo],
    hist: &History,
    status: &RunStatus,
    stages: &[StageSpec],
) -> Vec<ExpectationResult> {
    let col = |name: &str| names.iter().position(|n| n.name == name);
    let missing = |name: &str| ExpectationResult {
        description: format!("observable `{name}` exists"),
        passed: false,
        detail: format!("no observable `{name}`; available: {}", names.iter().map(|n| n.name.as_str()).collect::<Vec<_>>().join(", ")),
    };
    expect
        .iter()
        .map(|e| match e {
            Expectation::Final { observable, min, max } => {
                let Some(c) = col(observable) else { return missing(observable) };
                let v = hist.values.last().map(|v| v[c]).unwrap_or(f64::NAN);
                ExpectationResult {
                    description: format!("final {observable} in [{min:e}, {max:e}]"),
                    passed: v >= *min && v <= *max,
                    detail: format!("final {observable} = {v:e}"),
                }
            }
            Expectation::FinalMean { observable, window, min, max } => {
                let Some(c) = col(observable) else { return missing(observable) };
                let t_end = hist.times.last().copied().unwrap_or(0.0);
                let vals: Vec<f64> = hist
                    .times
                    .iter()
                    .zip(&hist.values)
                    .filter(|(t, _)| **t >= t_end - window - 1e-12)
                    .map(|(_, v)| v[c])
                    .collect();
                let mean = vals.iter().sum::<f64>() / vals.len().max(1) as f64;
                ExpectationResult {
                    description: format!("mean {observable} over the last {window} s in [{min:e}, {max:e}]"),
                    passed: !vals.is_empty() && mean >= *min && mean <= *max,
                    detail: format!("mean of {} samples = {mean:e}", vals.len()),
                }
            }
            Expectation::Always { observable, min, max, stage } => {
                let Some(c) = col(observable) else { return missing(observable) };
                let stage_idx = stage.as_ref().and_then(|s| stages.iter().position(|x| &x.name == s));
                let mut worst: Option<(f64, f64)> = None;
                for (k, v) in hist.values.iter().enumerate() {
                    if stage_idx.is_some_and(|s| hist.stage[k] != s) {
                        continue;
                    }
                    let x = v[c];
                    if x.is_nan() && stage_idx.is_none() {
                        continue;
                    }
                    if !(x >= *min && x <= *max) && worst.is_none() {
                        worst = Some((hist.times[k], x));
                    }
                }
                let scope = stage.as_ref().map(|s| format!(" during stage `{s}`")).unwrap_or_default();
                ExpectationResult {
                    description: format!("{observable} stays in [{min:e}, {max:e}]{scope}"),
                    passed: worst.is_none(),
                    detail: match worst {
                        None => format!("{} samples checked", hist.values.len()),
                        Some((t, x)) => format!("{observable} = {x:e} at t = {t:e} s"),
                    },
                }
            }
            Expectation::Finite => {
                let mut bad = None;
                let mut seen = vec![false; names.len()];
                'outer: for (k, v) in hist.values.iter().enumerate() {
                    for (c, x) in v.iter().enumerate() {
                        if x.is_infinite() || (x.is_nan() && seen[c]) {
                            bad = Some(format!("{} = {x} at t = {:e} s", names[c].name, hist.times[k]));
                            break 'outer;
                        }
                        if x.is_finite() {
                            seen[c] = true;
                        }
                    }
                }
                ExpectationResult {
                    description: "every observable stays finite".into(),
                    passed: bad.is_none(),
                    detail: bad.unwrap_or_else(|| format!("{} samples checked", hist.values.len())),
                }
            }
            Expectation::Completes => ExpectationResult {
                description: "the run completes".into(),
                passed: *status == RunStatus::Completed,
                detail: match status {
                    RunStatus::Completed => "completed".into(),
                    RunStatus::Stopped => "stopped on request".into(),
                    RunStatus::Failed(m) => m.clone(),
                },
            },
        })
        .collect()
}

fn json_num(v: f64) -> serde_json::Value {
    if v.is_finite() {
        json!(v)
    } else {
        serde_json::Value::Null
    }
}

/// Writes `dir/summary.json`. `key` is the run's scenario key
/// ([`crate::build::cache_key`]: its text, overrides and preparations), written as 16 hex
/// digits so that `esker prepare --adopt` can tell which scenario a finished run belongs to.
pub fn write_summary(dir: &Path, info: &RunInfo, o: &RunOutcome, key: Option<u64>) -> io::Result<()> {
    let mut fin = serde_json::Map::new();
    for (n, v) in &o.final_values {
        fin.insert(n.clone(), json_num(*v));
    }
    let (status, error) = match &o.status {
        RunStatus::Completed => ("completed", None),
        RunStatus::Stopped => ("stopped", None),
        RunStatus::Failed(m) => ("failed", Some(m.clone())),
    };
    let mut doc = json!({
        "scenario": info.scenario,
        "model": info.model,
        "status": status,
        "error": error,
        "steps": o.steps,
        "time": o.time,
        "wall_time_s": o.wall_time_s,
        "final": fin,
        "stages": o.stages.iter().map(|s| json!({
            "name": s.name, "start_time": s.start_time, "end_time": s.end_time,
            "steady": s.steady.is_some(), "steady_reason": s.steady,
        })).collect::<Vec<_>>(),
        "expectations": o.expectations.iter().map(|e| json!({
            "expectation": e.description, "passed": e.passed, "detail": e.detail,
        })).collect::<Vec<_>>(),
    });
    if let Some(k) = key {
        doc["key"] = json!(format!("{k:016x}"));
    }
    if info.grains > 0 {
        doc["grains"] = json!(info.grains);
        doc["particle_steps"] = json!(o.particle_steps);
        doc["particle_steps_per_s"] = json_num(o.particle_steps as f64 / o.wall_time_s.max(1e-9));
    }
    let text = serde_json::to_string_pretty(&doc).map_err(io::Error::other)?;
    write_atomic(&dir.join("summary.json"), text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(n: &[&str]) -> Vec<String> {
        n.iter().map(|s| s.to_string()).collect()
    }

    /// A resumed history follows the resuming esker's columns by name: an observable a
    /// module gained in between (here `wall_stress_mean`, before `channel_width`) is NaN
    /// in the old rows, and `channel_width` stays `channel_width` (the steady test reads
    /// it by position).
    #[test]
    fn a_resumed_history_maps_its_columns_by_name() {
        let old = names(&["mean_displacement", "wall_stress", "channel_width"]);
        let mut h = History {
            names: Some(old.clone()),
            times: vec![0.0, 0.1],
            stage: vec![0, 0],
            values: vec![vec![0.0, 9e3, 4.6], vec![0.01, 1e4, 4.4]],
        };
        let json = serde_json::to_string(&h).unwrap();
        let now = names(&["mean_displacement", "wall_stress", "wall_stress_mean", "channel_width"]);
        h.map_to(&now).unwrap();
        assert_eq!(h.names.as_deref(), Some(&now[..]));
        assert_eq!(h.values[1][0], 0.01);
        assert_eq!(h.values[1][3], 4.4, "channel_width moved with its name");
        assert!(h.values[0][2].is_nan() && h.values[1][2].is_nan());
        // Through JSON (restart.json) the names survive.
        let mut back: History = serde_json::from_str(&json).unwrap();
        assert_eq!(back.names.as_deref(), Some(&old[..]));
        back.map_to(&old).unwrap();
        assert_eq!(back.values[0], vec![0.0, 9e3, 4.6]);

        // An older esker's history has no names: the same width is taken as it is, another
        // width is refused (its columns cannot be told), naming the counts.
        let legacy = r#"{"times":[0.0],"stage":[0],"values":[[1.0,2.0,3.0]]}"#;
        let mut l: History = serde_json::from_str(legacy).unwrap();
        assert!(l.names.is_none());
        l.map_to(&old).unwrap();
        assert_eq!(l.values[0], vec![1.0, 2.0, 3.0]);
        let mut l: History = serde_json::from_str(legacy).unwrap();
        let e = l.map_to(&now).unwrap_err();
        assert!(e.contains("3 observables") && e.contains("the 4"), "{e}");
        // Rows that do not match their own names are refused.
        let mut bad = History { names: Some(old.clone()), times: vec![0.0], stage: vec![0], values: vec![vec![1.0]] };
        assert!(bad.map_to(&now).is_err());
    }
}
