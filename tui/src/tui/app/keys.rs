//! What the keys do: [`App::handle_key`] turns a key into a change of the state and the
//! [`Command`]s the event loop must carry out (start, pause, step or stop a run, reload
//! the folder, quit). Nothing here touches a terminal or the simulation thread.
//!
//! The order of precedence: a key release does nothing; Ctrl-C (or Ctrl-Q) stops a live
//! run cleanly and leaves when its outputs are written, and leaves at once when pressed
//! again or when no run is live; while the help overlay is open any key only closes it;
//! `?`, `h` and F1 open it. Otherwise the key goes to the browser (move the selection,
//! Enter to run, with a second Enter or `y` for a run estimated at over an hour, `r` to
//! reload, `q` or Esc to quit) or to the run screen (space or `p` to pause and resume,
//! `s`, `n` or `.` for a single step, `q` to stop and then to leave, Tab, the arrows
//! and the digits for the views, `o` for the observable of the second panel).

use std::path::PathBuf;

use crossterm::event::{KeyCode, KeyEvent, KeyEventKind, KeyModifiers};

use super::super::estimate;
use super::{rate_legend, App, Phase, View};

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

impl App {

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
}
