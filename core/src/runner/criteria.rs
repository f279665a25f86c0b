//! When a stage is steady (the tolerances of its `steady` rule held over the window) and
//! whether a run met its scenario's `expect` list, both read from the sample history.

use super::checkpoint::History;
use crate::model::ObservableInfo;
use crate::observer::{ExpectationResult, RunStatus};
use crate::scenario::{Expectation, StageSpec};

pub(crate) fn steady_reason(
    ss: &crate::scenario::SteadySpec,
    names: &[ObservableInfo],
    hist: &History,
    si: usize,
    t0: f64,
    t: f64,
) -> Option<String> {
    if t - t0 < ss.min_time.max(ss.window) {
        return None;
    }
    let mut parts = Vec::new();
    for (name, tol) in &ss.tolerances {
        let col = names.iter().position(|n| &n.name == name)?;
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for k in (0..hist.times.len()).rev() {
            if hist.stage[k] != si || hist.times[k] < t - ss.window - 1e-12 {
                break;
            }
            let v = hist.values[k][col];
            if !v.is_finite() {
                return None;
            }
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if hi - lo > *tol {
            return None;
        }
        parts.push(format!("{name} varied {:.3e} ≤ {tol:.3e}", hi - lo));
    }
    Some(format!("steady at t = {t:.4} s: {} over the last {} s", parts.join(", "), ss.window))
}

pub(crate) fn check_expectations(
    expect: &[Expectation],
    names: &[ObservableInfo],
    hist: &History,
    status: &RunStatus,
    stages: &[StageSpec],
) -> Vec<ExpectationResult> {
    let col = |name: &str| names.iter().position(|n| n.name == name);
    let missing = |name: &str| ExpectationResult {
        description: format!("observable `{name}` exists"),
        passed: false,
        detail: format!("no observable `{name}`; available: {}", names.iter().map(|n| n.name.as_str()).collect::<Vec<_>>().join(", ")),
    };
    expect
        .iter()
        .map(|e| match e {
            Expectation::Final { observable, min, max } => {
                let Some(c) = col(observable) else { return missing(observable) };
                let v = hist.values.last().map(|v| v[c]).unwrap_or(f64::NAN);
                ExpectationResult {
                    description: format!("final {observable} in [{min:e}, {max:e}]"),
                    passed: v >= *min && v <= *max,
                    detail: format!("final {observable} = {v:e}"),
                }
            }
            Expectation::FinalMean { observable, window, min, max } => {
                let Some(c) = col(observable) else { return missing(observable) };
                let t_end = hist.times.last().copied().unwrap_or(0.0);
                let vals: Vec<f64> = hist
                    .times
                    .iter()
                    .zip(&hist.values)
                    .filter(|(t, _)| **t >= t_end - window - 1e-12)
                    .map(|(_, v)| v[c])
                    .collect();
                let mean = vals.iter().sum::<f64>() / vals.len().max(1) as f64;
                ExpectationResult {
                    description: format!("mean {observable} over the last {window} s in [{min:e}, {max:e}]"),
                    passed: !vals.is_empty() && mean >= *min && mean <= *max,
                    detail: format!("mean of {} samples = {mean:e}", vals.len()),
                }
            }
            Expectation::Always { observable, min, max, stage } => {
                let Some(c) = col(observable) else { return missing(observable) };
                let stage_idx = stage.as_ref().and_then(|s| stages.iter().position(|x| &x.name == s));
                let mut worst: Option<(f64, f64)> = None;
                for (k, v) in hist.values.iter().enumerate() {
                    if stage_idx.is_some_and(|s| hist.stage[k] != s) {
                        continue;
                    }
                    let x = v[c];
                    if x.is_nan() && stage_idx.is_none() {
                        continue;
                    }
                    if !(x >= *min && x <= *max) && worst.is_none() {
                        worst = Some((hist.times[k], x));
                    }
                }
                let scope = stage.as_ref().map(|s| format!(" during stage `{s}`")).unwrap_or_default();
                ExpectationResult {
                    description: format!("{observable} stays in [{min:e}, {max:e}]{scope}"),
                    passed: worst.is_none(),
                    detail: match worst {
                        None => format!("{} samples checked", hist.values.len()),
                        Some((t, x)) => format!("{observable} = {x:e} at t = {t:e} s"),
                    },
                }
            }
            Expectation::Finite => {
                let mut bad = None;
                let mut seen = vec![false; names.len()];
                'outer: for (k, v) in hist.values.iter().enumerate() {
                    for (c, x) in v.iter().enumerate() {
                        if x.is_infinite() || (x.is_nan() && seen[c]) {
                            bad = Some(format!("{} = {x} at t = {:e} s", names[c].name, hist.times[k]));
                            break 'outer;
                        }
                        if x.is_finite() {
                            seen[c] = true;
                        }
                    }
                }
                ExpectationResult {
                    description: "every observable stays finite".into(),
                    passed: bad.is_none(),
                    detail: bad.unwrap_or_else(|| format!("{} samples checked", hist.values.len())),
                }
            }
            Expectation::Completes => ExpectationResult {
                description: "the run completes".into(),
                passed: *status == RunStatus::Completed,
                detail: match status {
                    RunStatus::Completed => "completed".into(),
                    RunStatus::Stopped => "stopped on request".into(),
                    RunStatus::Failed(m) => m.clone(),
                },
            },
        })
        .collect()
}

