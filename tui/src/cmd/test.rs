//! `esker test [PATHS...]`: every scenario with `expect` assertions under the paths, one
//! line per expectation and `N passed, M failed`.

use std::path::PathBuf;

use anyhow::{anyhow, Context, Result};
use esker_core::runner::RunStatus;

use super::{is_scenario_file, load};
use crate::CmdResult;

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
        let o = match super::run::execute(&loaded, &dir, threads, false) {
            Ok(o) => o,
            Err(e) => {
                failed += 1;
                println!("FAIL {}: scenario builds ({e})", loaded.scenario.name);
                continue;
            }
        };
        let (p, fl) = super::run::report_expectations(&loaded.scenario.name, &o);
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

