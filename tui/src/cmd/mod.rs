//! The subcommands, one file each: `run`, `validate`, `plugins`, `plot`, `render`,
//! `prepare`, `test`, `sweep`, `study` and `width` (`bench`, `export` and `tui` have theirs beside `cmd/`).
//! This file holds what several of them share: the registry, loading and admitting a
//! scenario, the worker pool.

pub mod plot;
pub mod plugins;
pub mod prepare;
pub mod render;
pub mod run;
pub mod study;
pub mod sweep;
pub mod test;
pub mod validate;
pub mod width;

use std::path::Path;

use anyhow::{anyhow, Context, Result};
use esker_core::scenario::{self, LoadedScenario};

/// The registry of built-in plugins.
pub fn registry() -> esker_core::plugin::Registry {
    esker_plugins::builtin_registry()
}

/// Loads a scenario, turning errors into one readable paragraph, and admits it: what
/// the run would refuse is refused now (a scene larger than the machine's memory, module
/// combinations the scene builder refuses, expectations on observables the scene does
/// not have), before any grain is placed or any preparation runs.
///
/// The plugin libraries the scenario (and its preparations) list are registered first,
/// in a light pass over their library lists; parsing then sees their plugins by name.
pub fn load(path: &Path, overrides: &[String]) -> Result<LoadedScenario> {
    let text = scenario::read_text(path).map_err(|e| anyhow!("{e}"))?;
    let mut registry = registry();
    esker_core::dynamic::register_scenario_libraries(&mut registry, &text, path).map_err(|e| anyhow!("{e}"))?;
    let loaded = scenario::load_str(&text, path, &registry, overrides).map_err(|e| anyhow!("{e}"))?;
    esker_core::admission::admit(&loaded).map_err(|e| anyhow!("{e}"))?;
    esker_core::assemble::check_build(&loaded).map_err(|e| anyhow!("{e}"))?;
    Ok(loaded)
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

/// Whether a path names a scenario: `*.ron` but not a sweep (`*.sweep.ron`) or a study
/// (`*.study.ron`) file.
pub fn is_scenario_file(p: &Path) -> bool {
    let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
    name.ends_with(".ron") && !name.ends_with(".sweep.ron") && !name.ends_with(".study.ron")
}
