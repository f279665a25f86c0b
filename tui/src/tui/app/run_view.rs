//! The run screen's model: [`RunView`] holds everything the screen shows of one run
//! (what the run reported at its start, the history of every sample, the latest grain
//! and profile views, the current stage, the [`Phase`] the run is in and the [`View`]
//! chosen with Tab or the digits), and applies the [`WorkerMsg`]s of the simulation
//! thread to it.
//!
//! The history is kept whole (one column per observable, as long as the sample times) so
//! that the time series can be redrawn at any width; the grain and profile views are
//! only the latest ones. Which observables the two time-series panels show is decided
//! here too ([`DISPLACEMENT`], then [`WIDTH`] or [`RunView::extra_column`]), so that the
//! drawing and the keys agree on it.

use std::path::PathBuf;

use esker_core::model::{GrainView, ProfileView};
use esker_core::runner::{RunInfo, RunOutcome};

use super::super::worker::{SampleRec, WorkerMsg};
use super::RateMeter;

/// Observable plotted in the first time-series panel.
pub const DISPLACEMENT: &str = "mean_displacement";
/// Observable plotted in the second time-series panel when the scene has it.
pub const WIDTH: &str = "channel_width";

/// The run screen's main area.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum View {
    /// Time series on the left, the cross-section (or profiles) on the right.
    Overview,
    /// The time series, full width.
    Series,
    /// The cross-section of the grains, full size.
    Grains,
    /// Profiles along s (continuum models).
    Profiles,
}

impl View {
    /// All views, in `Tab` order.
    pub const ALL: [View; 4] = [View::Overview, View::Series, View::Grains, View::Profiles];

    /// Title for the header.
    pub fn title(self) -> &'static str {
        match self {
            View::Overview => "overview",
            View::Series => "time series",
            View::Grains => "cross-section",
            View::Profiles => "profiles",
        }
    }
}

/// Where the run is.
#[derive(Debug, Clone)]
pub enum Phase {
    /// The model is being built.
    Building,
    /// Running.
    Running,
    /// Paused by the user.
    Paused,
    /// A stop was asked for; the executor is writing its outputs.
    Stopping,
    /// The run ended.
    Done(Box<RunOutcome>),
    /// The model could not be built, or the simulation thread panicked.
    Failed(String),
}

impl Phase {
    /// Whether the simulation thread still runs.
    pub fn is_live(&self) -> bool {
        matches!(self, Phase::Building | Phase::Running | Phase::Paused | Phase::Stopping)
    }
}

/// Everything the run screen shows.
#[derive(Debug, Clone)]
pub struct RunView {
    /// The scenario file.
    pub path: PathBuf,
    /// Scenario name.
    pub name: String,
    /// Output folder.
    pub out_dir: PathBuf,
    /// What the run reported at its start.
    pub info: Option<RunInfo>,
    /// Sample times, s.
    pub times: Vec<f64>,
    /// Stage of each sample.
    pub stage_of: Vec<usize>,
    /// One column per observable, as long as `times`.
    pub columns: Vec<Vec<f64>>,
    /// The latest sample.
    pub last: Option<SampleRec>,
    /// Speed.
    pub rate: RateMeter,
    /// The latest grains.
    pub grains: Option<GrainView>,
    /// The latest profiles.
    pub profile: Option<ProfileView>,
    /// Current stage and its start time.
    pub stage: Option<(usize, String, f64)>,
    /// Where the run is.
    pub phase: Phase,
    /// The main area.
    pub view: View,
    /// Observable shown in the second panel when the scene has no channel width.
    pub extra: Option<usize>,
}

impl RunView {
    /// A run that is about to start.
    pub fn new(path: PathBuf, name: String, out_dir: PathBuf) -> Self {
        Self {
            path,
            name,
            out_dir,
            info: None,
            times: Vec::new(),
            stage_of: Vec::new(),
            columns: Vec::new(),
            last: None,
            rate: RateMeter::default(),
            grains: None,
            profile: None,
            stage: None,
            phase: Phase::Building,
            view: View::Overview,
            extra: None,
        }
    }

    /// Index of an observable by name.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.info.as_ref()?.observables.iter().position(|o| o.name == name)
    }

    /// The latest value of an observable.
    pub fn latest(&self, name: &str) -> Option<f64> {
        let c = self.column(name)?;
        self.columns.get(c)?.last().copied()
    }

    /// Observables whose name contains `residual` (fluid solvers report them).
    pub fn residuals(&self) -> Vec<(String, f64)> {
        let Some(info) = &self.info else { return Vec::new() };
        info.observables
            .iter()
            .enumerate()
            .filter(|(_, o)| o.name.contains("residual"))
            .filter_map(|(k, o)| Some((o.name.clone(), *self.columns.get(k)?.last()?)))
            .collect()
    }

    /// The stage spec of the current stage.
    pub fn current_stage_spec(&self) -> Option<&esker_core::scenario::StageSpec> {
        let (k, _, _) = self.stage.as_ref()?;
        self.info.as_ref()?.stages.get(*k)
    }

    /// The observable shown in the second panel when `channel_width` is absent: the one
    /// chosen with `o`, else the first the current stage's steady test watches, else
    /// `wall_stress_mean` (free of the aliased ringing of the instantaneous
    /// `wall_stress`), else `wall_stress`, else `kinetic_energy`, else the first.
    pub fn extra_column(&self) -> Option<usize> {
        let info = self.info.as_ref()?;
        if info.observables.is_empty() {
            return None;
        }
        if let Some(k) = self.extra {
            return Some(k.min(info.observables.len() - 1));
        }
        let steady = self.current_stage_spec().and_then(|s| s.steady.as_ref());
        steady
            .and_then(|ss| ss.tolerances.iter().find_map(|(n, _)| self.column(n).filter(|&c| Some(c) != self.column(DISPLACEMENT))))
            .or_else(|| self.column("wall_stress_mean"))
            .or_else(|| self.column("wall_stress"))
            .or_else(|| self.column("kinetic_energy"))
            .or(Some(0))
    }

    pub(super) fn apply(&mut self, msg: WorkerMsg) {
        match msg {
            WorkerMsg::Started(info) => {
                self.columns = vec![Vec::new(); info.observables.len()];
                self.info = Some(info);
                if matches!(self.phase, Phase::Building) {
                    self.phase = Phase::Running;
                }
            }
            WorkerMsg::Stage { index, name, time } => self.stage = Some((index, name, time)),
            WorkerMsg::Snapshot(s) => {
                for rec in s.samples {
                    self.times.push(rec.time);
                    self.stage_of.push(rec.stage_index);
                    for (c, v) in self.columns.iter_mut().zip(&rec.values) {
                        c.push(*v);
                    }
                    self.rate.push(&rec);
                    self.last = Some(rec);
                }
                if s.grains.is_some() {
                    self.grains = s.grains;
                }
                if s.profile.is_some() {
                    self.profile = s.profile;
                }
            }
            WorkerMsg::Finished(o) => self.phase = Phase::Done(o),
            WorkerMsg::Failed(m) => self.phase = Phase::Failed(m),
        }
    }
}
