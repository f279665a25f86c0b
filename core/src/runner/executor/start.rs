//! The start of a run: the checkpoint a resumed run continues from
//! ([`Executor::restore`]), the output folder and the file writers
//! ([`Executor::open_outputs`]), the run's [`Plan`] (observables, stages, sample and
//! frame intervals, checkpoint spacing, steps between looks at the control) and the stage
//! loop's first [`LoopState`], fresh or taken over from the checkpoint.

use std::time::Instant;

use super::{Executor, LoopState, Plan, STOP_CHECK_PARTICLE_STEPS};
use crate::observer::{RunInfo, RunStatus};
use crate::runner::checkpoint::{read_checkpoint, History, RunProgress};

impl Executor {
    /// The checkpoint a resumed run continues from (None: a fresh run), with the model
    /// restored to it and the history's columns mapped by name.
    pub(super) fn restore(&mut self) -> Result<Option<RunProgress>, String> {
        let Some(spec) = self.checkpoints.clone().filter(|c| c.resume) else { return Ok(None) };
        let (mut p, bytes) = read_checkpoint(&spec.dir, spec.key, &self.scenario.name)?;
        self.model.restore(&bytes).map_err(|e| format!("{}: {e}", spec.dir.join("restart.esk").display()))?;
        let t = self.model.time();
        if (t - p.time).abs() > 1e-9 * t.abs().max(1.0) {
            return Err(format!(
                "{}: restart.esk is at t = {t:e} s but restart.json at {:e} s (written by different runs)",
                spec.dir.display(),
                p.time
            ));
        }
        if p.stage_index >= self.scenario.stages.len() {
            return Err(format!("{}: stage {} is not in this scenario", spec.dir.display(), p.stage_index));
        }
        // The history's columns by name, before any writer touches the outputs.
        let current: Vec<String> = self.model.observable_names().into_iter().map(|n| n.name).collect();
        p.hist.map_to(&current).map_err(|e| format!("{}: {e}", spec.dir.join("restart.json").display()))?;
        crate::log::message(&format!(
            "esker: resuming `{}` from t = {:.6} s (stage `{}`) in {}",
            self.scenario.name,
            p.time,
            self.scenario.stages[p.stage_index].name,
            spec.dir.display()
        ));
        Ok(Some(p))
    }

    /// Creates the output folder and puts the file writers first among the observers.
    pub(super) fn open_outputs(&mut self) -> Result<(), String> {
        if let Some(d) = &self.out_dir {
            std::fs::create_dir_all(d).map_err(|e| format!("cannot create output folder {}: {e}", d.display()))?;
        }
        let writers = std::mem::take(&mut self.writers);
        self.file_writers = writers.len();
        self.observers.splice(0..0, writers);
        Ok(())
    }

    pub(super) fn plan(&self, resume: Option<&RunProgress>) -> Plan {
        let names = self.model.observable_names();
        let info = RunInfo {
            scenario: self.scenario.name.clone(),
            model: self.model.kind().to_string(),
            observables: names.clone(),
            grains: self.model.grain_count(),
            stages: self.scenario.stages.clone(),
            total_duration: self.scenario.stages.iter().map(|s| s.duration).sum(),
            resumed_at: resume.map(|p| p.time),
        };
        // Periodic checkpoints by simulated time too (`output.checkpoint_count` over the
        // planned duration), so a short run killed outright has something to resume.
        let sim_every = match self.scenario.output.checkpoint_count {
            0 => None,
            n => Some(info.total_duration / n as f64).filter(|e| *e > 0.0),
        };
        // Steps between looks at the control: `chunk_steps`, fewer in a large grain scene
        // so that a stop acts within about a second at any size (stepping is the same
        // whatever the chunks, a DEM scene's `advance` being a loop of single steps).
        let chunk = match info.grains as u64 {
            0 => self.chunk_steps,
            n => self.chunk_steps.min((STOP_CHECK_PARTICLE_STEPS / n).max(1)),
        };
        Plan {
            names,
            stages: self.scenario.stages.clone(),
            interval: self.scenario.output.interval,
            fields_interval: self.scenario.output.fields_interval,
            write_fields: self.scenario.output.fields && self.out_dir.is_some(),
            sim_every,
            chunk,
            info,
        }
    }

    /// The loop's state at the start: fresh, or taken over from the checkpoint.
    pub(super) fn loop_state(&self, started: Instant, plan: &Plan, resume: Option<&mut RunProgress>) -> LoopState {
        let mut st = LoopState {
            started,
            wall_before: 0.0,
            hist: History { names: Some(plan.names.iter().map(|n| n.name.clone()).collect()), ..History::default() },
            values: Vec::with_capacity(plan.names.len()),
            steps: 0,
            particle_steps: 0,
            reports: Vec::new(),
            frame: 0,
            last_frame_time: f64::NAN,
            last_checkpoint: Instant::now(),
            last_checkpoint_t: self.model.time(),
            elapsed_planned: 0.0,
            status: RunStatus::Completed,
            stop_target: None,
        };
        if let Some(p) = resume {
            st.hist = std::mem::take(&mut p.hist);
            st.steps = p.steps;
            st.particle_steps = p.particle_steps;
            st.reports = std::mem::take(&mut p.reports);
            st.frame = p.frame;
            st.last_frame_time = p.last_frame_time.unwrap_or(f64::NAN);
            st.wall_before = p.wall_s;
            st.last_checkpoint_t = p.time;
        }
        st
    }
}
