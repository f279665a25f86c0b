//! `esker run SCENARIO [--out DIR] [--threads N] [--set ...] [--resume | --force]`: one
//! scenario headless, with a progress bar on stderr; and [`execute`], the headless run
//! that `esker test`, `esker sweep` and `esker study` share.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context, Result};
use esker_analysis::run_folder::{describe_run, earlier_outputs};
use esker_core::assemble::build_model;
use esker_core::runner::{Executor, RunOutcome, RunStatus};
use esker_core::scenario::LoadedScenario;

use super::{load, pool};
use crate::progress::Progress;
use crate::CmdResult;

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

/// Runs a loaded scenario headless into `out`, replacing what an earlier run left there
/// (sweeps, studies and `esker test` regenerate their own folders); returns the outcome.
/// The folder is locked for the run: a second writer is refused.
pub fn execute(loaded: &LoadedScenario, out: &Path, threads: Option<usize>, progress: bool) -> Result<RunOutcome> {
    let _lock = lock_out(out)?;
    clear_outputs(out)?;
    execute_locked(loaded, out, threads, progress, false)
}

/// Continues the interrupted run in `out` from its checkpoint (`restart.esk` +
/// `restart.json`), holding the folder's lock, as `esker run --resume` does.
pub fn execute_resume(loaded: &LoadedScenario, out: &Path, threads: Option<usize>, progress: bool) -> Result<RunOutcome> {
    let _lock = lock_out(out)?;
    execute_locked(loaded, out, threads, progress, true)
}

/// Runs into `out`, whose lock the caller holds, continuing the interrupted run there
/// when `resume` is set. Runs save a resumable checkpoint in `out` every
/// `output.checkpoint_interval` of wall time, `output.checkpoint_count` times over the
/// simulated time, and when stopped (`restart.esk` + `restart.json`).
fn execute_locked(loaded: &LoadedScenario, out: &Path, threads: Option<usize>, progress: bool, resume: bool) -> Result<RunOutcome> {
    let pool = pool(threads)?;
    let key = esker_core::prepare::run_key(loaded).map_err(|e| anyhow!("{}: {e}", loaded.path.display()))?;
    let scenario_key = esker_core::prepare::cache_key(loaded).map_err(|e| anyhow!("{}: {e}", loaded.path.display()))?;
    let model = pool.install(|| build_model(loaded)).map_err(|e| anyhow::Error::new(e).context(loaded.path.display().to_string()))?;
    let spec = esker_core::runner::CheckpointSpec {
        dir: out.to_path_buf(),
        interval_s: loaded.scenario.output.checkpoint_interval,
        resume,
        key,
        scenario_key,
    };
    let writers = esker_core::output::run_writers(out);
    let mut ex = Executor::with_writers(model, loaded.scenario.clone(), Some(out.to_path_buf()), writers).with_checkpoints(spec);
    if progress {
        ex.observe(Box::new(Progress::new()));
    }
    Ok(pool.install(|| ex.run()))
}

/// Prints expectation results; returns (passed, failed).
pub fn report_expectations(name: &str, o: &RunOutcome) -> (usize, usize) {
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

