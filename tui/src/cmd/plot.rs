//! `esker plot RUN_DIR OBSERVABLE... [--out DIR]`: a run's observables against time as
//! PNG figures, the y axis labelled with the observable's unit
//! (`esker_analysis::units`; the bare name for an observable of a plugin library).

use std::path::Path;

use anyhow::{anyhow, Context};
use esker_analysis::run_folder::read_summary;
use esker_analysis::table::read_observable_columns;
use esker_analysis::units::{axis_label, observable_unit};

use crate::CmdResult;

/// `esker plot RUN_DIR OBSERVABLE... [--out DIR]`: each observable of the run against
/// time, as `DIR/OBSERVABLE.png`.
pub fn plot(run: &Path, observables: &[String], out: Option<&Path>) -> CmdResult {
    let csv = run.join("observables.csv");
    let (header, cols) = read_observable_columns(&csv)?;
    let name = read_summary(run)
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
        crate::figures::chart(&file, &format!("{name}: {o}"), "time [s]", &axis_label(o, observable_unit(o)), &series, false)?;
        println!("{} ({} points)", file.display(), cols[c].len());
    }
    Ok(0)
}

