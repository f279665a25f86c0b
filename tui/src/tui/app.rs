//! The UI state and its key handling, with no terminal in sight: the event loop feeds it
//! keys and [`WorkerMsg`]s and carries out the [`Command`]s it returns, and
//! [`super::ui::draw`] draws it into any ratatui frame (tests use `TestBackend`).

use std::path::{Path, PathBuf};

use crossterm::event::{KeyCode, KeyEvent, KeyEventKind, KeyModifiers};
use esker_core::model::{GrainView, ProfileView};
use esker_core::runner::{RunInfo, RunOutcome, RunStatus};
use esker_core::scenario::LoadedScenario;

use super::estimate::{self, Estimate};
use super::worker::{SampleRec, WorkerMsg};

/// Observable plotted in the first time-series panel.
pub const DISPLACEMENT: &str = "mean_displacement";
/// Observable plotted in the second time-series panel when the scene has it.
pub const WIDTH: &str = "channel_width";

/// A scenario file in the browser.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioEntry {
    /// The file.
    pub path: PathBuf,
    /// Scenario name (the file stem when it does not load).
    pub name: String,
    /// Its description.
    pub description: String,
    /// Modules, as `plugin` or `plugin (stage, stage)`.
    pub modules: Vec<String>,
    /// Stages as `name (duration s)`.
    pub stages: Vec<String>,
    /// Why it does not load or validate, if it does not.
    pub error: Option<String>,
    /// Its folder relative to the browsed one, `/`-separated (empty: the top level, shown
    /// as the "experiments" group).
    pub group: String,
    /// Grain count and cost (the default, no grains and no cost, for one that does not load).
    pub estimate: Estimate,
}

impl ScenarioEntry {
    /// The entry of a scenario that loaded and validated.
    pub fn from_loaded(path: &Path, l: &LoadedScenario) -> Self {
        let s = &l.scenario;
        Self {
            path: path.to_path_buf(),
            name: s.name.clone(),
            description: s.description.clone(),
            modules: s
                .modules
                .iter()
                .map(|m| match &m.stages {
                    Some(st) => format!("{} ({})", m.plugin, st.join(", ")),
                    None => m.plugin.clone(),
                })
                .collect(),
            stages: s.stages.iter().map(|st| format!("{} ({} s)", st.name, st.duration)).collect(),
            error: None,
            group: String::new(),
            estimate: estimate::estimate(l),
        }
    }

    /// The same entry in the group of `path`'s folder relative to `dir` (see [`group_of`]).
    pub fn in_dir(mut self, dir: &Path) -> Self {
        self.group = group_of(dir, &self.path);
        self
    }

    /// The entry of a scenario that failed to load or validate.
    pub fn from_error(path: &Path, error: String) -> Self {
        let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| path.display().to_string());
        Self {
            path: path.to_path_buf(),
            name,
            description: String::new(),
            modules: Vec::new(),
            stages: Vec::new(),
            error: Some(error),
            group: String::new(),
            estimate: Estimate::default(),
        }
    }
}

/// Title of the group of files directly in the browsed folder.
pub const TOP_GROUP: &str = "experiments";

/// The group of a scenario file: its folder relative to `dir`, `/`-separated, empty for
/// one directly in `dir` (or outside it).
pub fn group_of(dir: &Path, path: &Path) -> String {
    let Some(parent) = path.parent() else { return String::new() };
    let rel = parent.strip_prefix(dir).unwrap_or(Path::new(""));
    rel.components().map(|c| c.as_os_str().to_string_lossy().into_owned()).collect::<Vec<_>>().join("/")
}

/// The title a group is shown under: [`TOP_GROUP`] for the top level, else its folder.
pub fn group_title(group: &str) -> &str {
    if group.is_empty() {
        TOP_GROUP
    } else {
        group
    }
}

/// A row of the browser list.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Row {
    /// The heading of a group, by its folder (see [`group_of`]).
    Header(String),
    /// The entry with this index in [`App::entries`].
    Entry(usize),
}

/// Orders entries by group, the top level first and then the folders by name, keeping
/// the order within a group.
fn group_sort(entries: &mut [ScenarioEntry]) {
    entries.sort_by(|a, b| (!a.group.is_empty(), &a.group).cmp(&(!b.group.is_empty(), &b.group)));
}

/// The rate the estimates assume, in words: `3e6 particle-steps/s per core × 1 core`.
pub fn rate_legend(cores: usize) -> String {
    let cores = cores.max(1);
    format!("at {:.0e} particle-steps/s per core × {cores} core{}", estimate::RATE_PER_CORE, if cores == 1 { "" } else { "s" })
}

/// What the event loop must do after a key.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// Start a run of this scenario file.
    Run(PathBuf),
    /// Pause (true) or resume (false) the run.
    SetPaused(bool),
    /// Run one more sample interval while paused.
    Step,
    /// Stop the run cleanly (outputs and restart point are written).
    Stop,
    /// Reload the scenario list.
    Rescan,
    /// Leave the program now.
    Quit,
}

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

/// Steps/s and ETA over a trailing window of wall time.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RateMeter {
    points: std::collections::VecDeque<(f64, u64, u64, f64)>,
}

impl RateMeter {
    /// Trailing window, wall seconds.
    pub const WINDOW_S: f64 = 3.0;

    /// Records a sample.
    pub fn push(&mut self, s: &SampleRec) {
        self.points.push_back((s.wall_s, s.steps, s.particle_steps, s.progress));
        while self.points.len() > 2 && self.points.front().is_some_and(|p| s.wall_s - p.0 > Self::WINDOW_S) {
            self.points.pop_front();
        }
    }

    /// Forgets the window (after a pause, so the pause does not count as slowness).
    pub fn reset(&mut self) {
        self.points.clear();
    }

    fn span(&self) -> Option<(f64, f64, f64, f64)> {
        let a = self.points.front()?;
        let b = self.points.back()?;
        let dt = b.0 - a.0;
        (dt > 1e-6).then(|| (dt, (b.1 - a.1) as f64, (b.2 - a.2) as f64, b.3 - a.3))
    }

    /// Time steps per wall second.
    pub fn steps_per_s(&self) -> Option<f64> {
        self.span().map(|(dt, ds, _, _)| ds / dt)
    }

    /// Grain-steps per wall second.
    pub fn particle_steps_per_s(&self) -> Option<f64> {
        self.span().map(|(dt, _, dp, _)| dp / dt)
    }

    /// Wall seconds left at the current pace.
    pub fn eta_s(&self) -> Option<f64> {
        let (dt, _, _, dprog) = self.span()?;
        let left = 1.0 - self.points.back()?.3;
        (dprog > 0.0).then(|| left * dt / dprog)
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

    fn apply(&mut self, msg: WorkerMsg) {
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

/// The whole UI state.
#[derive(Debug, Clone)]
pub struct App {
    /// The scenario folder.
    pub dir: PathBuf,
    /// Its scenarios.
    pub entries: Vec<ScenarioEntry>,
    /// Selected entry.
    pub selected: usize,
    /// The run screen, when a run was started.
    pub run: Option<RunView>,
    /// Whether the help overlay is shown.
    pub help: bool,
    /// Leave the program when the run screen is left (started on one scenario file).
    pub single: bool,
    /// Leave as soon as the run has finished (Ctrl-C during a run).
    pub quit_when_done: bool,
    /// Leave now.
    pub should_quit: bool,
    /// A one-line notice (errors starting a run, hints).
    pub notice: Option<String>,
    /// Cores the cost estimates assume (`--threads`, else all; 1 in tests).
    pub cores: usize,
    /// A long scenario whose start waits for a second Enter (or `y`).
    pub confirm: Option<PathBuf>,
}

impl App {
    /// The browser on `dir` with these entries (ordered by group, see [`App::rows`]).
    pub fn new(dir: PathBuf, mut entries: Vec<ScenarioEntry>) -> Self {
        group_sort(&mut entries);
        Self {
            dir,
            entries,
            selected: 0,
            run: None,
            help: false,
            single: false,
            quit_when_done: false,
            should_quit: false,
            notice: None,
            cores: 1,
            confirm: None,
        }
    }

    /// The rows of the browser list: each group's header, then its entries. Headers are
    /// never selected: up and down move between entries.
    pub fn rows(&self) -> Vec<Row> {
        let mut rows = Vec::new();
        let mut last: Option<&str> = None;
        for (k, e) in self.entries.iter().enumerate() {
            if last != Some(e.group.as_str()) {
                rows.push(Row::Header(e.group.clone()));
                last = Some(e.group.as_str());
            }
            rows.push(Row::Entry(k));
        }
        rows
    }

    /// The row of the selected entry in [`App::rows`].
    pub fn selected_row(&self) -> Option<usize> {
        self.rows().iter().position(|r| *r == Row::Entry(self.selected))
    }

    /// Shows the run screen for a run about to start.
    pub fn begin_run(&mut self, path: PathBuf, name: String, out_dir: PathBuf) {
        self.notice = None;
        self.run = Some(RunView::new(path, name, out_dir));
    }

    /// Replaces the scenario list, keeping the selection where it can.
    pub fn set_entries(&mut self, entries: Vec<ScenarioEntry>) {
        let sel = self.entries.get(self.selected).map(|e| e.path.clone());
        let mut entries = entries;
        group_sort(&mut entries);
        self.entries = entries;
        self.confirm = None;
        self.selected = sel.and_then(|p| self.entries.iter().position(|e| e.path == p)).unwrap_or(0);
    }

    /// Applies a message from the simulation thread.
    pub fn on_msg(&mut self, msg: WorkerMsg) {
        let Some(run) = &mut self.run else { return };
        run.apply(msg);
        if !run.phase.is_live() {
            // The "stopping…" notice is over; the status line now tells the outcome.
            self.notice = None;
            if self.quit_when_done {
                self.should_quit = true;
            }
        }
    }

    /// Handles a key; returns what the event loop must do.
    pub fn handle_key(&mut self, key: KeyEvent) -> Vec<Command> {
        if key.kind == KeyEventKind::Release {
            return Vec::new();
        }
        let ctrl = key.modifiers.contains(KeyModifiers::CONTROL);
        if ctrl && matches!(key.code, KeyCode::Char('c') | KeyCode::Char('q')) {
            return self.interrupt();
        }
        if self.help {
            // Any key closes the overlay; it does nothing else.
            self.help = false;
            return Vec::new();
        }
        if matches!(key.code, KeyCode::Char('?') | KeyCode::Char('h') | KeyCode::F(1)) {
            self.help = true;
            return Vec::new();
        }
        if self.run.is_some() {
            self.run_key(key)
        } else {
            self.browser_key(key)
        }
    }

    /// Ctrl-C: stop the run and leave when it has written its outputs; a second Ctrl-C
    /// while it is stopping leaves at once.
    fn interrupt(&mut self) -> Vec<Command> {
        match &mut self.run {
            Some(run) if run.phase.is_live() => {
                if self.quit_when_done {
                    self.should_quit = true;
                    return vec![Command::Quit];
                }
                self.quit_when_done = true;
                run.phase = Phase::Stopping;
                self.notice = Some("stopping: writing outputs and restart.esk (Ctrl-C again to quit at once)".into());
                vec![Command::Stop]
            }
            _ => {
                self.should_quit = true;
                vec![Command::Quit]
            }
        }
    }

    fn browser_key(&mut self, key: KeyEvent) -> Vec<Command> {
        if let Some(path) = self.confirm.take() {
            match key.code {
                KeyCode::Enter | KeyCode::Char('y') | KeyCode::Char('Y') => {
                    self.notice = None;
                    return vec![Command::Run(path)];
                }
                KeyCode::Esc | KeyCode::Char('n') | KeyCode::Char('N') => {
                    self.notice = Some("not started".into());
                    return Vec::new();
                }
                // Any other key cancels and does what it does.
                _ => self.notice = None,
            }
        }
        let n = self.entries.len();
        match key.code {
            KeyCode::Char('q') | KeyCode::Esc => {
                self.should_quit = true;
                vec![Command::Quit]
            }
            KeyCode::Up | KeyCode::Char('k') => {
                self.selected = self.selected.saturating_sub(1);
                Vec::new()
            }
            KeyCode::Down | KeyCode::Char('j') => {
                if n > 0 {
                    self.selected = (self.selected + 1).min(n - 1);
                }
                Vec::new()
            }
            KeyCode::Home | KeyCode::Char('g') => {
                self.selected = 0;
                Vec::new()
            }
            KeyCode::End | KeyCode::Char('G') => {
                self.selected = n.saturating_sub(1);
                Vec::new()
            }
            KeyCode::Char('r') => vec![Command::Rescan],
            KeyCode::Enter => match self.entries.get(self.selected) {
                None => {
                    self.notice = Some(format!("no scenarios in {}", self.dir.display()));
                    Vec::new()
                }
                Some(e) if e.error.is_some() => {
                    self.notice = Some(format!("`{}` does not validate; fix the file and press r to reload", e.name));
                    Vec::new()
                }
                Some(e) if e.estimate.needs_confirmation(self.cores) => {
                    let wall = e.estimate.wall_s(self.cores).map(estimate::fmt_wall).unwrap_or_default();
                    self.notice = Some(format!(
                        "`{}` is estimated at ≈ {wall} ({}); Enter or y starts it, any other key cancels",
                        e.name,
                        rate_legend(self.cores)
                    ));
                    self.confirm = Some(e.path.clone());
                    Vec::new()
                }
                Some(e) => vec![Command::Run(e.path.clone())],
            },
            _ => Vec::new(),
        }
    }

    fn run_key(&mut self, key: KeyEvent) -> Vec<Command> {
        let single = self.single;
        let Some(run) = &mut self.run else { return Vec::new() };
        match key.code {
            KeyCode::Char(' ') | KeyCode::Char('p') => match run.phase {
                Phase::Running => {
                    run.phase = Phase::Paused;
                    vec![Command::SetPaused(true)]
                }
                Phase::Paused => {
                    run.phase = Phase::Running;
                    run.rate.reset();
                    vec![Command::SetPaused(false)]
                }
                _ => Vec::new(),
            },
            KeyCode::Char('s') | KeyCode::Char('n') | KeyCode::Char('.') => match run.phase {
                Phase::Running => {
                    run.phase = Phase::Paused;
                    vec![Command::SetPaused(true), Command::Step]
                }
                Phase::Paused => vec![Command::Step],
                _ => Vec::new(),
            },
            KeyCode::Char('q') | KeyCode::Esc => {
                if run.phase.is_live() {
                    if key.code == KeyCode::Esc {
                        return Vec::new();
                    }
                    if matches!(run.phase, Phase::Stopping) {
                        self.notice = Some("stopping: the run is writing its outputs (Ctrl-C twice to quit at once)".into());
                        return Vec::new();
                    }
                    run.phase = Phase::Stopping;
                    self.notice = Some("stopping: writing outputs and restart.esk".into());
                    vec![Command::Stop]
                } else if single {
                    self.should_quit = true;
                    vec![Command::Quit]
                } else {
                    self.run = None;
                    self.notice = None;
                    Vec::new()
                }
            }
            KeyCode::Tab | KeyCode::Right => {
                let k = View::ALL.iter().position(|v| *v == run.view).unwrap_or(0);
                run.view = View::ALL[(k + 1) % View::ALL.len()];
                Vec::new()
            }
            KeyCode::BackTab | KeyCode::Left => {
                let k = View::ALL.iter().position(|v| *v == run.view).unwrap_or(0);
                run.view = View::ALL[(k + View::ALL.len() - 1) % View::ALL.len()];
                Vec::new()
            }
            KeyCode::Char(c @ '1'..='4') => {
                run.view = View::ALL[(c as u8 - b'1') as usize];
                Vec::new()
            }
            KeyCode::Char('o') => {
                let n = run.info.as_ref().map(|i| i.observables.len()).unwrap_or(0);
                if n > 0 {
                    let cur = run.extra_column().unwrap_or(0);
                    run.extra = Some((cur + 1) % n);
                }
                Vec::new()
            }
            _ => Vec::new(),
        }
    }

    /// A one-line description of how the last run ended, for the shell after the UI closes.
    pub fn farewell(&self) -> Option<String> {
        let run = self.run.as_ref()?;
        Some(match &run.phase {
            Phase::Done(o) => {
                let what = match &o.status {
                    RunStatus::Completed => "completed".to_string(),
                    RunStatus::Stopped => "stopped".to_string(),
                    RunStatus::Failed(m) => format!("failed ({m})"),
                };
                let restart = if matches!(o.status, RunStatus::Failed(_)) { "" } else { " and restart.esk" };
                format!(
                    "esker: `{}` {what} at t = {:.4e} s after {} steps; outputs{restart} in {}",
                    run.name,
                    o.time,
                    o.steps,
                    run.out_dir.display()
                )
            }
            Phase::Failed(m) => format!("esker: `{}` ({}) failed: {m}", run.name, run.path.display()),
            _ => format!("esker: left `{}` while it was still running; outputs in {} may be incomplete", run.name, run.out_dir.display()),
        })
    }
}
