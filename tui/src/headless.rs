//! Headless commands: run, validate, plugins, test.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{anyhow, Context, Result};
use esker_core::build::build_model;
use esker_core::runner::{Executor, Observer, RunInfo, RunOutcome, RunStatus, Sample};
use esker_core::scenario::{self, LoadedScenario};

use crate::CmdResult;

/// The registry of built-in plugins.
pub fn registry() -> esker_core::plugin::Registry {
    esker_plugins::builtin_registry()
}

/// Loads a scenario, turning errors into one readable paragraph, and admits it: what
/// the run would refuse is refused now (a scene larger than the machine's memory, module
/// combinations the scene builder refuses, expectations on observables the scene does
/// not have), before any grain is placed or any preparation runs.
pub fn load(path: &Path, overrides: &[String]) -> Result<LoadedScenario> {
    let loaded = scenario::load(path, &registry(), overrides).map_err(|e| anyhow!("{e}"))?;
    esker_core::admission::admit(&loaded).map_err(|e| anyhow!("{e}"))?;
    esker_core::admission::check_build(&loaded).map_err(|e| anyhow!("{e}"))?;
    Ok(loaded)
}

/// The files of an earlier run in an output folder that a new run would overwrite or
/// leave stale: the CSV, the ParaView index and frames, the summary, the restart files.
fn earlier_outputs(out: &Path) -> Vec<PathBuf> {
    let mut found: Vec<PathBuf> = [
        "observables.csv",
        "observables.before-resume.csv",
        "series.pvd",
        "summary.json",
        "restart.esk",
        "restart.json",
        "restart.tmp",
        "restart.esk.new",
        "restart.json.new",
        "profiles.csv",
    ]
    .iter()
    .map(|n| out.join(n))
    .filter(|p| p.exists())
    .collect();
    if let Ok(entries) = std::fs::read_dir(out.join("snapshots")) {
        let mut frames: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
                // Frames are `<what>_<5 digits>.vt?` (grains_00003.vtu, fluid_00003.vti).
                let stem = name.rsplit_once('.').map_or("", |(s, _)| s);
                let ext = name.rsplit_once('.').map_or("", |(_, e)| e);
                ext.starts_with("vt") && stem.rsplit_once('_').is_some_and(|(_, d)| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()))
            })
            .collect();
        frames.sort();
        found.extend(frames);
    }
    found
}

/// One line on the run whose results are in `out` (from its summary.json), for messages.
fn describe_run(out: &Path) -> String {
    let summary = std::fs::read_to_string(out.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
    match summary {
        Some(v) => format!(
            "a run of `{}` ({} at t = {} s)",
            v["scenario"].as_str().unwrap_or("?"),
            v["status"].as_str().unwrap_or("?"),
            v["time"].as_f64().map_or("?".to_string(), |t| format!("{t:.4}"))
        ),
        None if out.join("restart.json").exists() => "an interrupted run".into(),
        None => "another run's files".into(),
    }
}

/// Removes an earlier run's outputs from `out` (see [`earlier_outputs`]); returns how
/// many files went.
fn clear_outputs(out: &Path) -> Result<usize> {
    let files = earlier_outputs(out);
    for f in &files {
        std::fs::remove_file(f).with_context(|| format!("cannot remove {} of the earlier run", f.display()))?;
    }
    Ok(files.len())
}

/// Takes the output folder's lock (one writer per folder; see `esker_core::lock`),
/// creating the folder: a folder that cannot be written is refused here, before any
/// scene is built or preparation run.
fn lock_out(out: &Path) -> Result<esker_core::lock::Lock> {
    let lock = esker_core::lock::Lock::folder(out).map_err(|e| match e {
        esker_core::lock::LockError::Io { path, source } => {
            anyhow!("cannot write into the output folder {} ({}: {source})", out.display(), path.display())
        }
        busy => anyhow!("{busy}"),
    })?;
    if let Some(pid) = lock.took_over {
        eprintln!(
            "esker: {} was locked by pid {pid}, which no longer runs (killed?); taking the folder over",
            out.display()
        );
    }
    Ok(lock)
}

/// Whether an error is a stop asked for while the scene was being built.
fn is_stop(e: &anyhow::Error) -> bool {
    e.chain().any(|c| matches!(c.downcast_ref::<esker_core::error::ModelError>(), Some(esker_core::error::ModelError::Stopped(_))))
}

/// A thread pool with `threads` workers (all cores by default).
pub fn pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        if n == 0 {
            return Err(anyhow!("--threads must be at least 1"));
        }
        b = b.num_threads(n);
    }
    b.build().context("cannot start the worker threads")
}

/// Progress bar on stderr: sim time, stage, steps/s, ETA.
///
/// Rates and the ETA count from the first sample this process sees, so a resumed run
/// reports the speed of this process, not the steps of earlier ones over its wall time.
pub struct Progress {
    started: Instant,
    /// (steps, particle-steps, progress fraction) at the first sample.
    baseline: Option<(u64, u64, f64)>,
    last_draw: Option<Instant>,
    tty: bool,
    total: f64,
    stages: usize,
    grains: usize,
}

impl Progress {
    /// A progress bar that redraws in place on a terminal and prints a line every 10 s otherwise.
    pub fn new() -> Self {
        Self { started: Instant::now(), baseline: None, last_draw: None, tty: std::io::stderr().is_terminal(), total: 0.0, stages: 0, grains: 0 }
    }
}

/// Steps/s, particle-steps/s and the ETA in s of a run that went from `from` to `to`
/// (steps, particle-steps, progress fraction) in `wall` seconds.
fn rates(from: (u64, u64, f64), to: (u64, u64, f64), wall: f64) -> (f64, f64, f64) {
    let w = wall.max(1e-9);
    let done = to.2 - from.2;
    let eta = if done > 0.0 && wall > 0.0 { wall * (1.0 - to.2) / done } else { f64::INFINITY };
    (to.0.saturating_sub(from.0) as f64 / w, to.1.saturating_sub(from.1) as f64 / w, eta)
}

fn fmt_duration(s: f64) -> String {
    if !s.is_finite() {
        return "--:--:--".into();
    }
    let s = s.max(0.0) as u64;
    format!("{:02}:{:02}:{:02}", s / 3600, (s / 60) % 60, s % 60)
}

impl Observer for Progress {
    fn on_start(&mut self, info: &RunInfo) -> std::io::Result<()> {
        self.total = info.total_duration;
        self.stages = info.stages.len();
        self.grains = info.grains;
        self.started = Instant::now();
        self.baseline = None;
        Ok(())
    }
    fn on_sample(&mut self, s: &Sample<'_>) -> std::io::Result<()> {
        let now = Instant::now();
        let (steps0, psteps0, progress0) = match self.baseline {
            Some(b) => b,
            None => {
                self.baseline = Some((s.steps, s.particle_steps, s.progress));
                self.started = now;
                (s.steps, s.particle_steps, s.progress)
            }
        };
        let every = if self.tty { 0.2 } else { 10.0 };
        if self.last_draw.is_some_and(|t| now.duration_since(t).as_secs_f64() < every) {
            return Ok(());
        }
        self.last_draw = Some(now);
        let wall = self.started.elapsed().as_secs_f64();
        let (steps_rate, psteps_rate, eta) =
            rates((steps0, psteps0, progress0), (s.steps, s.particle_steps, s.progress), wall);
        let width = 24;
        let filled = (s.progress * width as f64).round() as usize;
        let bar: String = "#".repeat(filled) + &"-".repeat(width - filled.min(width));
        let rate = if self.grains > 0 {
            format!("{steps_rate:.0} steps/s | {psteps_rate:.2e} particle-steps/s")
        } else {
            format!("{} steps, {steps_rate:.1} steps/s | Δt {:.3e} s", s.steps, s.time_step)
        };
        let line = format!(
            "[{bar}] {:5.1}% t = {:.4e}/{:.4e} s | stage {}/{} {} | {rate} | ETA {}",
            100.0 * s.progress,
            s.time,
            self.total,
            s.stage_index + 1,
            self.stages,
            s.stage,
            fmt_duration(eta)
        );
        let mut err = std::io::stderr().lock();
        if self.tty {
            write!(err, "\r\x1b[2K{line}")?;
        } else {
            writeln!(err, "{line}")?;
        }
        err.flush()
    }
    fn on_finish(&mut self, _o: &RunOutcome) -> std::io::Result<()> {
        if self.tty && self.last_draw.is_some() {
            eprintln!();
        }
        Ok(())
    }
}

/// Runs a loaded scenario headless into `out`, replacing what an earlier run left there
/// (sweeps, studies and `esker test` regenerate their own folders); returns the outcome.
/// The folder is locked for the run: a second writer is refused.
pub fn execute(loaded: &LoadedScenario, out: &Path, threads: Option<usize>, progress: bool) -> Result<RunOutcome> {
    let _lock = lock_out(out)?;
    clear_outputs(out)?;
    execute_locked(loaded, out, threads, progress, false)
}

/// Runs into `out`, whose lock the caller holds, continuing the interrupted run there
/// when `resume` is set. Runs save a resumable checkpoint in `out` every
/// `output.checkpoint_interval` of wall time, `output.checkpoint_count` times over the
/// simulated time, and when stopped (`restart.esk` + `restart.json`).
fn execute_locked(loaded: &LoadedScenario, out: &Path, threads: Option<usize>, progress: bool, resume: bool) -> Result<RunOutcome> {
    let pool = pool(threads)?;
    let key = esker_core::build::run_key(loaded).map_err(|e| anyhow!("{}: {e}", loaded.path.display()))?;
    let scenario_key = esker_core::build::cache_key(loaded).map_err(|e| anyhow!("{}: {e}", loaded.path.display()))?;
    let model = pool.install(|| build_model(loaded)).map_err(|e| anyhow::Error::new(e).context(loaded.path.display().to_string()))?;
    let spec = esker_core::runner::CheckpointSpec {
        dir: out.to_path_buf(),
        interval_s: loaded.scenario.output.checkpoint_interval,
        resume,
        key,
        scenario_key,
    };
    let mut ex = Executor::new(model, loaded.scenario.clone(), Some(out.to_path_buf())).with_checkpoints(spec);
    if progress {
        ex.observe(Box::new(Progress::new()));
    }
    Ok(pool.install(|| ex.run()))
}

/// Prints expectation results; returns (passed, failed).
fn report_expectations(name: &str, o: &RunOutcome) -> (usize, usize) {
    let mut pass = 0;
    let mut fail = 0;
    for e in &o.expectations {
        if e.passed {
            pass += 1;
            println!("PASS {name}: {} ({})", e.description, e.detail);
        } else {
            fail += 1;
            println!("FAIL {name}: {} ({})", e.description, e.detail);
        }
    }
    (pass, fail)
}

/// `esker run [--resume] [--force]`. The output folder is locked for the run (a second
/// run into it is refused, naming the first's pid); a folder that holds an earlier run's
/// results is refused unless `resume` continues that run or `force` replaces it (its CSV,
/// summary, restart files and frames are removed first, so no stale frame stays).
#[allow(clippy::too_many_arguments)]
pub fn run_with(path: &Path, out: Option<PathBuf>, threads: Option<usize>, overrides: &[String], quiet: bool, resume: bool, force: bool) -> CmdResult {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
    if name.ends_with(".sweep.ron") {
        return Err(anyhow!("{} is a sweep file, not a scenario: run it with `esker sweep {}`", path.display(), path.display()));
    }
    if name.ends_with(".study.ron") {
        return Err(anyhow!("{} is a study file, not a scenario: run it with `esker study accuracy {}`", path.display(), path.display()));
    }
    let loaded = load(path, overrides)?;
    let out = out.unwrap_or_else(|| PathBuf::from("runs").join(&loaded.scenario.name));
    if resume && !out.join("restart.json").exists() {
        return Err(anyhow!(
            "nothing to resume in {}: no restart.json (the run finished, or never reached a checkpoint; runs save one every output.checkpoint_interval, output.checkpoint_count times over the run and when stopped)",
            out.display()
        ));
    }
    let _lock = lock_out(&out)?;
    if !resume {
        let earlier = earlier_outputs(&out);
        if !earlier.is_empty() && !force {
            return Err(anyhow!(
                "{} holds the results of {}; nothing was changed. `--resume` continues a stopped run, `--force` replaces it, or write elsewhere with another --out",
                out.display(),
                describe_run(&out)
            ));
        }
        if !earlier.is_empty() {
            let what = describe_run(&out);
            let n = clear_outputs(&out)?;
            eprintln!("esker: --force: removed {n} files of {what} from {}", out.display());
        }
    }
    eprintln!("esker: {} `{}` → {}", if resume { "resuming" } else { "running" }, loaded.scenario.name, out.display());
    let o = match execute_locked(&loaded, &out, threads, !quiet, resume) {
        Ok(o) => o,
        Err(e) if is_stop(&e) => {
            eprintln!("esker: {e:#}; the run itself did not start (nothing to resume: run it again)");
            return Ok(1);
        }
        Err(e) => return Err(e),
    };
    let rate = if o.particle_steps > 0 {
        format!(", {:.3e} particle-steps/s", o.particle_steps as f64 / o.wall_time_s.max(1e-9))
    } else {
        String::new()
    };
    for s in &o.stages {
        if let Some(r) = &s.steady {
            eprintln!("stage `{}` stopped early: {r}", s.name);
        }
    }
    let (_, failed) = report_expectations(&loaded.scenario.name, &o);
    match &o.status {
        RunStatus::Completed => {
            eprintln!(
                "done: {} steps to t = {:.4e} s in {:.2} s{rate}; outputs in {}",
                o.steps,
                o.time,
                o.wall_time_s,
                out.display()
            );
            Ok(if failed > 0 { 1 } else { 0 })
        }
        RunStatus::Stopped => {
            eprintln!("stopped at t = {:.4e} s; outputs and restart.esk in {}", o.time, out.display());
            Ok(1)
        }
        RunStatus::Failed(m) => {
            let written = std::fs::read_dir(&out)
                .map(|d| d.filter_map(|e| e.ok()).any(|e| e.file_name() != esker_core::lock::LOCK_FILE))
                .unwrap_or(false);
            if written {
                let resume = if out.join("restart.json").exists() {
                    " Its last checkpoint is kept: once the cause is fixed (e.g. space freed on a full disk), `esker run --resume` with the same options continues from it."
                } else {
                    ""
                };
                eprintln!("error: the run of {} failed: {m}\nOutputs written so far are in {}.{resume}", path.display(), out.display());
            } else {
                eprintln!("error: the run of {} failed: {m}\nNothing was written.", path.display());
            }
            Ok(1)
        }
    }
}

/// `--set` text of a study value: integers without an exponent (as `esker study` writes them).
fn study_value_text(v: f64) -> String {
    if v.fract() == 0.0 && v.abs() < 1e15 {
        format!("{}", v as i64)
    } else {
        format!("{v:e}")
    }
}

/// Loads every run of a sweep file as `esker sweep` would, with `overrides` added to each.
fn validate_sweep(p: &Path, overrides: &[String]) -> Result<String> {
    let text = scenario::read_text(p).map_err(|e| anyhow!("{e}"))?;
    let spec: crate::sweep::SweepSpec = scenario::parse_ron_text(&text, p).map_err(|e| anyhow!("{e}"))?;
    if spec.values.is_empty() {
        return Err(anyhow!("{}: the sweep lists no values (field `values`)", p.display()));
    }
    let file = p.parent().unwrap_or(Path::new(".")).join(&spec.scenario);
    for &v in &spec.values {
        let mut sets = spec.overrides.clone();
        sets.push(format!("{}={v:e}", spec.parameter));
        sets.extend(overrides.iter().cloned());
        load(&file, &sets).with_context(|| format!("{}: the run {} = {v:e}", p.display(), spec.parameter))?;
    }
    Ok(format!("sweep `{}`: {} runs of {} over `{}`", spec.name, spec.values.len(), file.display(), spec.parameter))
}

/// Loads every run of a study file as `esker study accuracy` would.
fn validate_study(p: &Path, overrides: &[String]) -> Result<String> {
    let text = scenario::read_text(p).map_err(|e| anyhow!("{e}"))?;
    let spec: crate::study::StudySpec = scenario::parse_ron_text(&text, p).map_err(|e| anyhow!("{e}"))?;
    if spec.knobs.is_empty() {
        return Err(anyhow!("{}: the study lists no knobs (field `knobs`)", p.display()));
    }
    let dir = p.parent().unwrap_or(Path::new("."));
    let mut runs = 0;
    for (k, knob) in spec.knobs.iter().enumerate() {
        let ctx = || format!("{}: knobs[{k}] (`{}`)", p.display(), knob.label);
        if knob.values.is_empty() {
            return Err(anyhow!("{}: lists no values", ctx()));
        }
        let mut sets = knob.overrides.clone();
        sets.extend(overrides.iter().cloned());
        if !knob.scenarios.is_empty() {
            if knob.scenarios.len() != knob.values.len() {
                return Err(anyhow!("{}: `scenarios` needs one file per value", ctx()));
            }
            for s in &knob.scenarios {
                load(&dir.join(s), &sets).with_context(ctx)?;
                runs += 1;
            }
        } else {
            for &v in &knob.values {
                let mut one = sets.clone();
                one.insert(knob.overrides.len(), format!("{}={}", knob.parameter, study_value_text(v)));
                load(&dir.join(&knob.scenario), &one).with_context(|| format!("{}, value {v}", ctx()))?;
                runs += 1;
            }
        }
    }
    Ok(format!("study `{}`: {} knobs, {runs} runs", spec.name, spec.knobs.len()))
}

/// `esker validate [--set PATH=VALUE]... FILE...`: scenario, sweep (`*.sweep.ron`) and
/// study (`*.study.ron`) files, each checked as the command that runs it would (every run
/// of a sweep or study), with the overrides applied to every scenario. Refuses what the
/// run would refuse before it does any work.
pub fn validate(paths: &[PathBuf], overrides: &[String]) -> CmdResult {
    let mut bad = 0;
    for p in paths {
        let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
        let special = if name.ends_with(".sweep.ron") {
            Some(validate_sweep(p, overrides))
        } else if name.ends_with(".study.ron") {
            Some(validate_study(p, overrides))
        } else {
            None
        };
        if let Some(r) = special {
            match r {
                Ok(what) => println!("ok: {} — {what}", p.display()),
                Err(e) => {
                    bad += 1;
                    println!("error: {e:#}");
                }
            }
            continue;
        }
        match load(p, overrides) {
            Ok(l) => {
                let s = &l.scenario;
                let mods: Vec<_> = s.modules.iter().map(|m| m.plugin.as_str()).collect();
                let stages: Vec<_> = s.stages.iter().map(|st| format!("{} ({} s)", st.name, st.duration)).collect();
                println!("ok: {} — `{}`: modules [{}], stages [{}]", p.display(), s.name, mods.join(", "), stages.join(", "));
            }
            Err(e) => {
                bad += 1;
                println!("error: {e}");
            }
        }
    }
    Ok(if bad > 0 { 1 } else { 0 })
}

/// `esker prepare PREP.ron [--ship]`: the preparation's final state, from the cache or
/// run now (and cached); with `--ship`, also written as a shipped packing next to the
/// scenario (`packings/NAME-KEY.packing`), which a fresh clone reads instead of
/// preparing again. Commit that file to share a long preparation. With `--adopt RUN_DIR`,
/// the final state of a completed `esker run` of the scenario becomes the cache entry.
pub fn prepare(path: &Path, ship: bool, adopt: Option<&Path>, threads: Option<usize>) -> CmdResult {
    let reg = registry();
    // Validate first, with the file and field in the message.
    load(path, &[])?;
    if let Some(run) = adopt {
        let file = esker_core::build::adopt_run(path, run, &reg).map_err(|e| anyhow!("cannot adopt {}: {e}", run.display()))?;
        println!("adopted: the final state of {} is {}'s cache entry {}", run.display(), path.display(), file.display());
    }
    let started = Instant::now();
    let world = pool(threads)?
        .install(|| esker_core::build::prepared_world(path, &reg))
        .map_err(|e| anyhow!("{}: {e}", path.display()))?;
    println!(
        "prepared: {} grains from {} ({:.1} s; cache {})",
        world.grains.len(),
        path.display(),
        started.elapsed().as_secs_f64(),
        esker_core::build::cache_path(path, &reg).map_err(|e| anyhow!("{e}"))?.display()
    );
    if ship {
        let file = esker_core::build::packing_path(path, &reg).map_err(|e| anyhow!("{e}"))?;
        let bytes = esker_core::build::encode_packing(&world).map_err(|e| anyhow!("{e}"))?;
        let dir = file.parent().expect("packing path has a folder");
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let tmp = file.with_extension("packing.tmp");
        std::fs::write(&tmp, &bytes).with_context(|| format!("writing {}", tmp.display()))?;
        std::fs::rename(&tmp, &file).with_context(|| format!("renaming {} to {}", tmp.display(), file.display()))?;
        println!("shipped packing: {} ({:.1} MB)", file.display(), bytes.len() as f64 / 1e6);
    }
    Ok(0)
}

/// The columns of a run's `observables.csv`: the header's names and, per column, the
/// (time, value) points with a value (empty cells, not available in a stage, are left out).
fn read_observables(csv: &Path) -> Result<(Vec<String>, Vec<Vec<(f64, f64)>>)> {
    let text = std::fs::read_to_string(csv).with_context(|| format!("cannot read {}", csv.display()))?;
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap_or("").split(',').map(str::to_string).collect();
    if header.len() < 3 || header[0] != "time" || header[1] != "stage" {
        return Err(anyhow!("{}: line 1: not an esker observables.csv (expected `time,stage,...`)", csv.display()));
    }
    let mut cols = vec![Vec::new(); header.len()];
    for (k, line) in lines.enumerate() {
        let cells: Vec<&str> = line.split(',').collect();
        let bad = || anyhow!("{}: line {}: {} cells for {} columns", csv.display(), k + 2, cells.len(), header.len());
        if cells.len() != header.len() {
            return Err(bad());
        }
        let t: f64 = cells[0].parse().map_err(|_| anyhow!("{}: line {}: time `{}` is not a number", csv.display(), k + 2, cells[0]))?;
        for (c, cell) in cells.iter().enumerate().skip(2) {
            if cell.is_empty() {
                continue;
            }
            let v: f64 = cell.parse().map_err(|_| anyhow!("{}: line {}, column `{}`: `{cell}` is not a number", csv.display(), k + 2, header[c]))?;
            if v.is_finite() {
                cols[c].push((t, v));
            }
        }
    }
    Ok((header, cols))
}

/// `esker plot RUN_DIR OBSERVABLE... [--out DIR]`: each observable of the run against
/// time, as `DIR/OBSERVABLE.png`.
pub fn plot(run: &Path, observables: &[String], out: Option<&Path>) -> CmdResult {
    let csv = run.join("observables.csv");
    let (header, cols) = read_observables(&csv)?;
    let name = std::fs::read_to_string(run.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v["scenario"].as_str().map(str::to_string))
        .unwrap_or_else(|| run.display().to_string());
    let dir = out.unwrap_or(run);
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    for o in observables {
        let Some(c) = header.iter().skip(2).position(|h| h == o).map(|c| c + 2) else {
            return Err(anyhow!("{}: no observable `{o}`; available: {}", csv.display(), header[2..].join(", ")));
        };
        if cols[c].is_empty() {
            return Err(anyhow!("{}: `{o}` has no values", csv.display()));
        }
        let file = dir.join(format!("{o}.png"));
        let series = [crate::figures::Series { label: o.clone(), points: cols[c].clone(), style: crate::figures::Style::Line }];
        crate::figures::chart(&file, &format!("{name}: {o}"), "time [s]", o, &series, false)?;
        println!("{} ({} points)", file.display(), cols[c].len());
    }
    Ok(0)
}

fn print_factory(f: &dyn esker_core::plugin::PluginFactory) {
    println!("{} ({})\n    {}", f.name(), f.kind(), f.summary());
    println!("    parameters:");
    for line in f.parameter_docs().lines() {
        println!("      {line}");
    }
    println!("    defaults: {}", f.default_params_ron().replace('\n', "\n    "));
    println!();
}

/// `esker plugins [--load LIBRARY]...`: the built-in plugins, or what each library
/// provides (its names are checked against the built-in ones, as a scenario would).
pub fn plugins(load: &[PathBuf]) -> CmdResult {
    if !load.is_empty() {
        let mut r = registry();
        for path in load {
            let lib = esker_core::dynamic::register_library(&mut r, path).map_err(|e| anyhow!("{e}"))?;
            println!(
                "{}: library `{}` {} (esker plugin ABI {}), {} plugin(s)\n",
                lib.path.display(),
                lib.name,
                lib.version,
                esker_core::dynamic::ABI_VERSION,
                lib.factories.len()
            );
            for f in &lib.factories {
                print_factory(&**f);
            }
        }
        return Ok(0);
    }
    let r = registry();
    for f in r.iter() {
        print_factory(&**f);
    }
    Ok(0)
}

fn collect_scenarios(paths: &[PathBuf], out: &mut Vec<PathBuf>) -> Result<()> {
    for p in paths {
        if p.is_dir() {
            let mut entries: Vec<PathBuf> = std::fs::read_dir(p)
                .with_context(|| format!("cannot read {}", p.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .collect();
            entries.sort();
            let files: Vec<PathBuf> = entries.iter().filter(|e| e.is_file()).cloned().collect();
            let dirs: Vec<PathBuf> = entries.iter().filter(|e| e.is_dir()).cloned().collect();
            out.extend(files.into_iter().filter(|e| is_scenario_file(e)));
            collect_scenarios(&dirs, out)?;
        } else if p.exists() {
            out.push(p.clone());
        } else {
            return Err(anyhow!("{} does not exist", p.display()));
        }
    }
    Ok(())
}

/// Whether a path names a scenario: `*.ron` but not a sweep (`*.sweep.ron`) or a study
/// (`*.study.ron`) file.
pub fn is_scenario_file(p: &Path) -> bool {
    let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
    name.ends_with(".ron") && !name.ends_with(".sweep.ron") && !name.ends_with(".study.ron")
}

/// `esker test`.
pub fn test(paths: &[PathBuf], threads: Option<usize>, out: Option<PathBuf>) -> CmdResult {
    let paths = if paths.is_empty() { vec![PathBuf::from("scenarios")] } else { paths.to_vec() };
    let mut files = Vec::new();
    collect_scenarios(&paths, &mut files)?;
    let base = match out {
        Some(o) => o,
        None => std::env::temp_dir().join(format!("esker-test-{}", std::process::id())),
    };
    let (mut passed, mut failed) = (0, 0);
    for f in &files {
        let loaded = match load(f, &[]) {
            Ok(l) => l,
            Err(e) => {
                failed += 1;
                println!("FAIL {}: scenario loads ({e})", f.display());
                continue;
            }
        };
        if loaded.scenario.expect.is_empty() {
            continue;
        }
        let dir = base.join(&loaded.scenario.name);
        let o = match execute(&loaded, &dir, threads, false) {
            Ok(o) => o,
            Err(e) => {
                failed += 1;
                println!("FAIL {}: scenario builds ({e})", loaded.scenario.name);
                continue;
            }
        };
        let (p, fl) = report_expectations(&loaded.scenario.name, &o);
        passed += p;
        failed += fl;
        if let RunStatus::Failed(m) = &o.status {
            if !loaded.scenario.expect.iter().any(|e| matches!(e, esker_core::scenario::Expectation::Completes)) {
                println!("note {}: the run failed: {m}", loaded.scenario.name);
            }
        }
    }
    println!("{passed} passed, {failed} failed");
    Ok(if failed > 0 { 1 } else { 0 })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A resumed run counts only this process's steps: resuming at step 455,000 and taking
    /// 1,000 steps of 50 grains in 10 s is 100 steps/s, not 45,600.
    #[test]
    fn progress_rates_count_from_the_first_sample() {
        let (steps, psteps, eta) = rates((455_000, 455_000 * 50, 0.25), (456_000, 456_000 * 50, 0.5), 10.0);
        assert_eq!(steps, 100.0);
        assert_eq!(psteps, 5_000.0);
        // A quarter of the run took 10 s; half of it is left.
        assert!((eta - 20.0).abs() < 1e-12, "{eta}");
        // No progress yet: no ETA, and no division by zero.
        let (s0, _, e0) = rates((7, 7, 0.3), (7, 7, 0.3), 0.0);
        assert_eq!(s0, 0.0);
        assert!(e0.is_infinite());
    }
}
