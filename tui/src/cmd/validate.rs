//! `esker validate FILE... [--set PATH=VALUE]...`: scenario, sweep and study files checked
//! as the commands that run them would, without running anything.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context, Result};
use esker_analysis::study::{value_text, StudySpec};
use esker_analysis::sweep::SweepSpec;
use esker_core::scenario;

use super::load;
use crate::CmdResult;

/// Loads every run of a sweep file as `esker sweep` would, with `overrides` added to each.
fn validate_sweep(p: &Path, overrides: &[String]) -> Result<String> {
    let text = scenario::read_text(p).map_err(|e| anyhow!("{e}"))?;
    let spec = SweepSpec::parse(&text, p)?;
    if spec.values.is_empty() {
        return Err(anyhow!("{}: the sweep lists no values (field `values`)", p.display()));
    }
    let file = spec.scenario_path(p);
    for &v in &spec.values {
        let mut sets = spec.run_overrides(v);
        sets.extend(overrides.iter().cloned());
        load(&file, &sets).with_context(|| format!("{}: the run {} = {v:e}", p.display(), spec.parameter))?;
    }
    Ok(format!("sweep `{}`: {} runs of {} over `{}`", spec.name, spec.values.len(), file.display(), spec.parameter))
}

/// Loads every run of a study file as `esker study accuracy` would.
fn validate_study(p: &Path, overrides: &[String]) -> Result<String> {
    let text = scenario::read_text(p).map_err(|e| anyhow!("{e}"))?;
    let spec = StudySpec::parse(&text, p)?;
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
                one.insert(knob.overrides.len(), format!("{}={}", knob.parameter, value_text(v)));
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

