//! The terminal UI: a scenario browser and a run screen with live plots, the grain
//! cross-section and a status line (see `docs/tui.md`).
//!
//! - [`app`]: the state and key handling, independent of any terminal;
//! - [`estimate`]: grain counts and estimated costs of the browsed scenarios;
//! - [`ui`]: drawing it into a ratatui frame;
//! - [`worker`]: the simulation thread and its throttled snapshot stream.
//!
//! This file holds the terminal side: raw mode and the alternate screen (restored on exit
//! and on panic), the event loop, and the headless fallback when stdout is no terminal.

pub mod app;
pub mod estimate;
pub mod ui;
pub mod worker;

#[cfg(test)]
mod tests;

use std::io::{self, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use crossterm::event::{self, Event, KeyEventKind};
use crossterm::execute;
use crossterm::terminal::{disable_raw_mode, enable_raw_mode, EnterAlternateScreen, LeaveAlternateScreen};
use ratatui::backend::CrosstermBackend;
use ratatui::Terminal;

use crate::CmdResult;
use app::{App, Command, ScenarioEntry};
use worker::WorkerHandle;

/// What `esker tui` was asked for.
#[derive(Debug, Clone, Default)]
pub struct TuiOptions {
    /// A scenario file (run at once) or folder (browse it); default `scenarios/`.
    pub target: Option<PathBuf>,
    /// Output folder: for a single scenario the folder itself, for a browsed folder the
    /// parent of one folder per scenario. Default `runs/<scenario name>`.
    pub out: Option<PathBuf>,
    /// Worker threads (default: all cores).
    pub threads: Option<usize>,
    /// `--set PATH=VALUE` overrides applied to every scenario started.
    pub overrides: Vec<String>,
}

/// Default folder of scenarios.
pub const SCENARIO_DIR: &str = "scenarios";

/// Set in the environment, the UI panics after its first frame (tests check that the
/// terminal is restored on panic).
pub const TEST_PANIC_ENV: &str = "ESKER_TUI_TEST_PANIC";

/// Longest gap between two redraws caused by new data (the UI redraws on keys at once).
pub const FRAME_INTERVAL: Duration = Duration::from_millis(100);

/// `esker tui` (and `esker` alone): opens the UI, or runs headless when stdout is not a
/// terminal.
pub fn run(opts: TuiOptions) -> CmdResult {
    let target = opts.target.clone().unwrap_or_else(|| PathBuf::from(SCENARIO_DIR));
    if !io::stdout().is_terminal() {
        return fallback(&opts, &target);
    }
    let cores = opts.threads.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)).max(1);
    let mut app = if target.is_file() {
        let mut app = App::new(target.parent().map(Path::to_path_buf).unwrap_or_default(), Vec::new());
        app.single = true;
        app
    } else if target.is_dir() {
        App::new(target.clone(), scan(&target, &opts.overrides))
    } else {
        anyhow::bail!(
            "{} does not exist; name a scenario file or a folder of them (default: {SCENARIO_DIR}/ in the current folder)",
            target.display()
        );
    };
    app.cores = cores;
    // Engine messages (preparation progress, warnings) must not write over the screen:
    // keep them while the UI is open and print them when it closes.
    let held: std::sync::Arc<std::sync::Mutex<Vec<String>>> = Default::default();
    {
        let held = held.clone();
        esker_core::log::set_sink(Some(Box::new(move |m: &str| {
            if let Ok(mut v) = held.lock() {
                v.push(m.to_string());
            }
        })));
    }
    let result = run_ui(&opts, &target, &mut app);
    esker_core::log::set_sink(None);
    if let Ok(v) = held.lock() {
        for m in v.iter() {
            eprintln!("{m}");
        }
    }
    result
}

fn run_ui(opts: &TuiOptions, target: &Path, app: &mut App) -> CmdResult {
    let (opts, target) = (opts.clone(), target.to_path_buf());
    let mut app = std::mem::replace(app, App::new(PathBuf::new(), Vec::new()));
    let mut worker: Option<WorkerHandle> = None;
    if app.single {
        // Load before taking the terminal, so a bad file is a plain error message.
        let loaded = crate::cmd::load(&target, &opts.overrides)?;
        start(&mut app, &mut worker, &opts, &target, loaded)?;
    }
    let result = {
        let mut term = TerminalGuard::enter().context("cannot set up the terminal")?;
        event_loop(&mut term.terminal, &mut app, &mut worker, &opts)
    };
    if let Some(w) = worker.as_mut() {
        if app.run.as_ref().is_none_or(|r| r.phase.is_live()) {
            // The terminal may be gone (SIGHUP): a failed write must not end the process
            // before the simulation has written its outputs.
            let _ = writeln!(io::stderr(), "esker: waiting for the simulation to stop and write its outputs…");
            w.stop();
        }
        w.join();
        // Messages that arrived after the loop ended (the final outcome).
        while let Ok(m) = w.rx.try_recv() {
            app.on_msg(m);
        }
    }
    if let Some(p) = take_panic_location() {
        eprintln!("esker: the simulation thread panicked at {p}");
    }
    result?;
    if let Some(line) = app.farewell() {
        println!("{line}");
    }
    Ok(match app.run.as_ref().map(|r| &r.phase) {
        Some(app::Phase::Done(o)) if o.status == esker_core::runner::RunStatus::Completed && o.expectations.iter().all(|e| e.passed) => 0,
        Some(_) => 1,
        None => 0,
    })
}

fn fallback(opts: &TuiOptions, target: &Path) -> CmdResult {
    if target.is_file() {
        // As in the UI, a new run of a scenario replaces the results of the last one
        // (`esker run` refuses that without --force); the folder lock still keeps two
        // runs apart.
        eprintln!(
            "esker: stdout is not a terminal, so the UI cannot open; running {} headless (as `esker run --force`: it replaces earlier results in its folder, as the UI does)",
            target.display()
        );
        crate::cmd::run::run_with(target, opts.out.clone(), opts.threads, &opts.overrides, false, false, true)
    } else {
        eprintln!(
            "esker: stdout is not a terminal, so the UI cannot open. To run a scenario without it use\n    esker run {}/settled-box-quick.ron\n(or `esker tui FILE.ron`, which falls back to that). `esker --help` lists the commands.",
            SCENARIO_DIR
        );
        Ok(2)
    }
}

/// Loads every scenario `*.ron` under `dir` (sorted, folders after files; sweep and study
/// files are skipped) into browser entries, each in the group of its folder and with its
/// estimated cost (see [`estimate`]).
pub fn scan(dir: &Path, overrides: &[String]) -> Vec<ScenarioEntry> {
    let mut files = Vec::new();
    collect(dir, &mut files, 0);
    files
        .iter()
        .map(|p| match crate::cmd::load(p, overrides) {
            Ok(l) => ScenarioEntry::from_loaded(p, &l).in_dir(dir),
            Err(e) => ScenarioEntry::from_error(p, format!("{e:#}")).in_dir(dir),
        })
        .collect()
}

fn collect(dir: &Path, out: &mut Vec<PathBuf>, depth: usize) {
    let Ok(rd) = std::fs::read_dir(dir) else { return };
    let mut entries: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
    entries.sort();
    out.extend(entries.iter().filter(|p| p.is_file() && crate::cmd::is_scenario_file(p)).cloned());
    if depth < 4 {
        for d in entries.iter().filter(|p| p.is_dir()) {
            collect(d, out, depth + 1);
        }
    }
}

fn out_dir(opts: &TuiOptions, app: &App, name: &str) -> PathBuf {
    match &opts.out {
        Some(o) if app.single => o.clone(),
        Some(o) => o.join(name),
        None => PathBuf::from("runs").join(name),
    }
}

fn start(
    app: &mut App,
    worker: &mut Option<WorkerHandle>,
    opts: &TuiOptions,
    path: &Path,
    loaded: esker_core::scenario::LoadedScenario,
) -> Result<()> {
    let name = loaded.scenario.name.clone();
    let out = out_dir(opts, app, &name);
    let w = worker::spawn(loaded, out.clone(), opts.threads, worker::SEND_INTERVAL).context("cannot start the simulation thread")?;
    *worker = Some(w);
    app.begin_run(path.to_path_buf(), name, out);
    Ok(())
}

fn apply(app: &mut App, worker: &mut Option<WorkerHandle>, opts: &TuiOptions, cmd: Command) {
    match cmd {
        Command::Run(path) => {
            if worker.as_ref().is_some_and(|w| !w.is_finished()) {
                app.notice = Some("a run is still going".into());
                return;
            }
            match crate::cmd::load(&path, &opts.overrides) {
                Ok(loaded) => {
                    if let Err(e) = start(app, worker, opts, &path, loaded) {
                        app.notice = Some(format!("{e:#}"));
                    }
                }
                Err(e) => app.notice = Some(format!("{e:#}")),
            }
        }
        Command::SetPaused(p) => {
            if let Some(w) = worker {
                w.set_paused(p);
            }
        }
        Command::Step => {
            if let Some(w) = worker {
                w.step_once();
            }
        }
        Command::Stop => {
            if let Some(w) = worker {
                w.stop();
            }
        }
        Command::Rescan => {
            let entries = scan(&app.dir, &opts.overrides);
            app.notice = Some(format!("reloaded {} scenarios", entries.len()));
            app.set_entries(entries);
        }
        Command::Quit => app.should_quit = true,
    }
}

fn event_loop<W: Write>(
    terminal: &mut Terminal<CrosstermBackend<W>>,
    app: &mut App,
    worker: &mut Option<WorkerHandle>,
    opts: &TuiOptions,
) -> Result<()> {
    let mut redraw = true;
    let mut fresh_data = false;
    let mut last_draw = Instant::now() - FRAME_INTERVAL;
    loop {
        if let Some(w) = worker.as_mut() {
            while let Ok(m) = w.rx.try_recv() {
                app.on_msg(m);
                fresh_data = true;
            }
            if w.is_finished() && !app.run.as_ref().is_some_and(|r| r.phase.is_live()) {
                w.join();
            }
        }
        // A signal (SIGHUP from a dropped SSH session, SIGTERM) stopped the run: leave
        // once the simulation has ended, nobody may be there to press a key.
        if app.should_quit || (esker_core::runner::stop_all_requested() && worker.as_ref().is_none_or(|w| w.is_finished())) {
            return Ok(());
        }
        if redraw || (fresh_data && last_draw.elapsed() >= FRAME_INTERVAL) {
            terminal.draw(|f| ui::draw(f, app))?;
            if std::env::var_os(TEST_PANIC_ENV).is_some() {
                panic!("{TEST_PANIC_ENV} is set: panicking on the UI thread after the first frame");
            }
            last_draw = Instant::now();
            redraw = false;
            fresh_data = false;
        }
        let wait = if fresh_data { FRAME_INTERVAL.saturating_sub(last_draw.elapsed()) } else { Duration::from_millis(50) };
        if event::poll(wait.max(Duration::from_millis(5)))? {
            match event::read()? {
                Event::Key(k) if k.kind != KeyEventKind::Release => {
                    for c in app.handle_key(k) {
                        apply(app, worker, opts, c);
                    }
                    redraw = true;
                }
                Event::Resize(_, _) => {
                    terminal.autoresize()?;
                    redraw = true;
                }
                _ => {}
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// Terminal setup, restore and panics

static PANIC_LOCATION: Mutex<Option<String>> = Mutex::new(None);

/// The location of the last panic on a thread other than the UI's, if any (taken).
pub fn take_panic_location() -> Option<String> {
    PANIC_LOCATION.lock().unwrap_or_else(|e| e.into_inner()).take()
}

fn restore_terminal() {
    let _ = disable_raw_mode();
    let _ = execute!(io::stdout(), LeaveAlternateScreen, crossterm::cursor::Show);
}

/// Raw mode + alternate screen for its lifetime, with a panic hook that restores the
/// terminal before a panic on the UI thread is printed. Panics on other threads (the
/// simulation) are not printed over the screen: their location is kept for the run's
/// failure message.
struct TerminalGuard {
    terminal: Terminal<CrosstermBackend<io::Stdout>>,
}

impl TerminalGuard {
    fn enter() -> io::Result<Self> {
        let ui_thread = std::thread::current().id();
        let previous = std::sync::Arc::new(std::panic::take_hook());
        let prev = previous.clone();
        std::panic::set_hook(Box::new(move |info| {
            if std::thread::current().id() == ui_thread {
                restore_terminal();
                prev(info);
            } else {
                let loc = info.location().map(|l| format!("{}:{}", l.file(), l.line())).unwrap_or_default();
                *PANIC_LOCATION.lock().unwrap_or_else(|e| e.into_inner()) = Some(loc);
            }
        }));
        enable_raw_mode()?;
        let mut out = io::stdout();
        if let Err(e) = execute!(out, EnterAlternateScreen, crossterm::cursor::Hide) {
            restore_terminal();
            return Err(e);
        }
        let terminal = match Terminal::new(CrosstermBackend::new(out)) {
            Ok(t) => t,
            Err(e) => {
                restore_terminal();
                return Err(e);
            }
        };
        Ok(Self { terminal })
    }
}

impl Drop for TerminalGuard {
    fn drop(&mut self) {
        restore_terminal();
        let _ = self.terminal.show_cursor();
        // Later panics print normally again.
        let _ = std::panic::take_hook();
    }
}
