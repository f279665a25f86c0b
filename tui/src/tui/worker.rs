//! The simulation thread: builds the model, runs it through an [`Executor`] (which also
//! writes the usual outputs) and sends throttled [`WorkerMsg`]s to the UI over an
//! [`mpsc`] channel. The UI steers it through [`WorkerHandle`], which forwards to the
//! executor's [`Control`]; the solver never waits for the UI.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;
use std::sync::mpsc::{self, Receiver, Sender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use esker_core::assemble::build_model;
use esker_core::model::{GrainView, Model, ProfileView};
use esker_core::runner::{Control, Executor, Observer, RunInfo, RunOutcome, Sample};
use esker_core::scenario::{LoadedScenario, StageSpec};

/// Name of the simulation thread (the panic hook tells it from the UI thread by it).
pub const THREAD_NAME: &str = "esker-sim";

/// Default gap between two snapshots sent to the UI (at most ~10 per wall-second).
pub const SEND_INTERVAL: Duration = Duration::from_millis(100);

/// One sample of the observables, owned (the executor's [`Sample`] borrows).
#[derive(Debug, Clone, PartialEq)]
pub struct SampleRec {
    /// Simulation time, s.
    pub time: f64,
    /// Stage index.
    pub stage_index: usize,
    /// Values, in the order of [`RunInfo::observables`].
    pub values: Vec<f64>,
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

impl SampleRec {
    /// Copies an executor sample.
    pub fn from_sample(s: &Sample<'_>) -> Self {
        Self {
            time: s.time,
            stage_index: s.stage_index,
            values: s.values.to_vec(),
            wall_s: s.wall_s,
            steps: s.steps,
            particle_steps: s.particle_steps,
            progress: s.progress,
            time_step: s.time_step,
        }
    }
}

/// A batch of samples since the last message, with the latest views of the model.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Snapshot {
    /// Every sample since the previous snapshot, oldest first.
    pub samples: Vec<SampleRec>,
    /// The grains, for grain models.
    pub grains: Option<GrainView>,
    /// Profiles along s, for continuum models.
    pub profile: Option<ProfileView>,
}

/// What the simulation thread tells the UI.
#[derive(Debug, Clone)]
pub enum WorkerMsg {
    /// The model was built and the run starts.
    Started(RunInfo),
    /// A stage starts at this simulation time.
    Stage {
        /// Stage index.
        index: usize,
        /// Stage name.
        name: String,
        /// Simulation time at its start, s.
        time: f64,
    },
    /// New samples and views.
    Snapshot(Snapshot),
    /// The run ended (completed, stopped or failed during the run); outputs are written.
    Finished(Box<RunOutcome>),
    /// The model could not be built, or the thread panicked.
    Failed(String),
}

/// Commands asked for before the executor existed (while the model was being built).
#[derive(Debug, Default)]
struct Early {
    paused: bool,
    stop: bool,
}

#[derive(Default)]
struct Shared {
    control: Option<Arc<Control>>,
    early: Early,
}

/// The UI's handle on a running simulation thread.
pub struct WorkerHandle {
    /// Messages from the simulation thread.
    pub rx: Receiver<WorkerMsg>,
    shared: Arc<Mutex<Shared>>,
    join: Option<JoinHandle<()>>,
}

impl WorkerHandle {
    fn with_control(&self, f: impl FnOnce(Option<&Control>, &mut Early)) {
        // A poisoned lock only means the sim thread panicked; the state is still usable.
        let mut g = self.shared.lock().unwrap_or_else(|e| e.into_inner());
        let Shared { control, early } = &mut *g;
        f(control.as_deref(), early);
    }

    /// Pauses or resumes the run.
    pub fn set_paused(&self, paused: bool) {
        self.with_control(|c, early| match c {
            Some(c) => c.set_paused(paused),
            None => early.paused = paused,
        });
    }

    /// While paused, runs one more sample interval.
    pub fn step_once(&self) {
        self.with_control(|c, _| {
            if let Some(c) = c {
                c.step_once();
            }
        });
    }

    /// Asks the run to stop; the executor writes its outputs and `restart.esk`.
    pub fn stop(&self) {
        self.with_control(|c, early| match c {
            Some(c) => c.stop(),
            None => early.stop = true,
        });
    }

    /// Whether the thread has ended.
    pub fn is_finished(&self) -> bool {
        self.join.as_ref().is_none_or(|j| j.is_finished())
    }

    /// Waits for the thread to end.
    pub fn join(&mut self) {
        if let Some(j) = self.join.take() {
            let _ = j.join();
        }
    }
}

/// The observer that feeds the UI: it keeps every sample and sends them in batches, at
/// most one batch per `interval` of wall time (always at once while paused, so single
/// steps show). Views of the model are only built when a batch goes out.
pub struct UiObserver {
    tx: Sender<WorkerMsg>,
    control: Arc<Control>,
    interval: Duration,
    last_send: Option<Instant>,
    pending: Vec<SampleRec>,
    send_now: bool,
}

impl UiObserver {
    /// An observer sending to `tx`; stops the run through `control` when the UI is gone.
    pub fn new(tx: Sender<WorkerMsg>, control: Arc<Control>, interval: Duration) -> Self {
        Self { tx, control, interval, last_send: None, pending: Vec::new(), send_now: false }
    }

    fn send(&mut self, msg: WorkerMsg) {
        if self.tx.send(msg).is_err() {
            // Nobody is watching any more: finish cleanly rather than run blind.
            self.control.stop();
        }
    }

    fn flush(&mut self) {
        if !self.pending.is_empty() {
            let samples = std::mem::take(&mut self.pending);
            self.send(WorkerMsg::Snapshot(Snapshot { samples, grains: None, profile: None }));
        }
    }
}

impl Observer for UiObserver {
    fn on_start(&mut self, info: &RunInfo) -> std::io::Result<()> {
        self.send(WorkerMsg::Started(info.clone()));
        Ok(())
    }
    fn on_stage(&mut self, index: usize, stage: &StageSpec, time: f64) -> std::io::Result<()> {
        self.flush();
        self.send(WorkerMsg::Stage { index, name: stage.name.clone(), time });
        Ok(())
    }
    fn on_sample(&mut self, sample: &Sample<'_>) -> std::io::Result<()> {
        self.pending.push(SampleRec::from_sample(sample));
        let due = self.last_send.is_none_or(|t| t.elapsed() >= self.interval);
        self.send_now = due || self.control.paused();
        Ok(())
    }
    fn on_model(&mut self, model: &dyn Model) {
        if !self.send_now {
            return;
        }
        self.send_now = false;
        self.last_send = Some(Instant::now());
        let samples = std::mem::take(&mut self.pending);
        let snap = Snapshot { samples, grains: model.grain_view(), profile: model.profile_view() };
        self.send(WorkerMsg::Snapshot(snap));
    }
    fn on_finish(&mut self, _outcome: &RunOutcome) -> std::io::Result<()> {
        self.flush();
        Ok(())
    }
}

/// The message of a panic payload (shared with the plugin boundary).
pub use esker_plugin_abi::panic_message;

/// Starts the simulation thread for `loaded`, writing outputs into `out`, on a pool of
/// `threads` workers (all cores by default).
pub fn spawn(loaded: LoadedScenario, out: PathBuf, threads: Option<usize>, interval: Duration) -> std::io::Result<WorkerHandle> {
    let (tx, rx) = mpsc::channel();
    let shared = Arc::new(Mutex::new(Shared::default()));
    let shared2 = shared.clone();
    let join = std::thread::Builder::new().name(THREAD_NAME.into()).spawn(move || {
        let tx2 = tx.clone();
        let r = catch_unwind(AssertUnwindSafe(|| body(loaded, out, threads, interval, tx, shared2)));
        if let Err(payload) = r {
            let mut msg = panic_message(&*payload);
            if let Some(loc) = super::take_panic_location() {
                msg = format!("{msg} ({loc})");
            }
            let _ = tx2.send(WorkerMsg::Failed(format!("the simulation panicked: {msg}")));
        }
    })?;
    Ok(WorkerHandle { rx, shared, join: Some(join) })
}

fn body(
    loaded: LoadedScenario,
    out: PathBuf,
    threads: Option<usize>,
    interval: Duration,
    tx: Sender<WorkerMsg>,
    shared: Arc<Mutex<Shared>>,
) {
    let pool = match crate::cmd::pool(threads) {
        Ok(p) => p,
        Err(e) => {
            let _ = tx.send(WorkerMsg::Failed(format!("{e:#}")));
            return;
        }
    };
    let model = match pool.install(|| build_model(&loaded)) {
        Ok(m) => m,
        Err(e) => {
            let _ = tx.send(WorkerMsg::Failed(format!("{}: {e}", loaded.path.display())));
            return;
        }
    };
    // Periodic and stop checkpoints as `esker run` saves them, so `esker run --resume`
    // can continue a run stopped in the TUI (or cut off with its SSH session).
    let writers = esker_core::output::run_writers(&out);
    let mut ex = Executor::with_writers(model, loaded.scenario.clone(), Some(out.clone()), writers);
    if let (Ok(key), Ok(scenario_key)) = (esker_core::prepare::run_key(&loaded), esker_core::prepare::cache_key(&loaded)) {
        let spec = esker_core::runner::CheckpointSpec {
            dir: out,
            interval_s: loaded.scenario.output.checkpoint_interval,
            resume: false,
            key,
            scenario_key,
        };
        ex = ex.with_checkpoints(spec);
    }
    let control = ex.control();
    {
        let mut g = shared.lock().unwrap_or_else(|e| e.into_inner());
        control.set_paused(g.early.paused);
        if g.early.stop {
            control.stop();
        }
        g.control = Some(control.clone());
    }
    ex.observe(Box::new(UiObserver::new(tx.clone(), control, interval)));
    let outcome = pool.install(|| ex.run());
    let final_view = Snapshot { samples: Vec::new(), grains: ex.model().grain_view(), profile: ex.model().profile_view() };
    let _ = tx.send(WorkerMsg::Snapshot(final_view));
    let _ = tx.send(WorkerMsg::Finished(Box::new(outcome)));
}
