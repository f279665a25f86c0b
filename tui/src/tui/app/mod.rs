//! The UI state and its key handling, with no terminal in sight: the event loop feeds it
//! keys and [`WorkerMsg`]s and carries out the [`Command`]s it returns, and
//! [`super::ui::draw`] draws it into any ratatui frame (tests use `TestBackend`).
//!
//! The state is split by what it is about:
//! - [`entries`]: the scenario browser's entries, their groups and the rows of the list;
//! - [`run_view`]: the run screen (the history of samples, the latest views, the phase
//!   of the run and the view shown);
//! - [`rate`]: steps/s and the time left over a trailing window;
//! - [`keys`]: what each key does, and the [`Command`]s it gives.
//!
//! This file holds [`App`] itself, the whole state: the browser's entries and
//! selection, the run screen when a run was started, the help overlay, the notice line,
//! the pending confirmation of a long run, and whether to leave; and the few changes that
//! come from outside the keys (new entries after a rescan, a message of the simulation
//! thread) and the farewell line printed after the UI closes.
//!
//! Every item keeps its path `app::…` through the re-exports below.

use std::path::PathBuf;

use esker_core::runner::RunStatus;

use super::worker::WorkerMsg;

mod entries;
mod keys;
mod rate;
mod run_view;

pub use entries::*;
pub use keys::*;
pub use rate::*;
pub use run_view::*;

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
