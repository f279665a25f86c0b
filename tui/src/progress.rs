//! The progress bar of `esker run` on stderr: sim time, stage, steps/s, ETA. On a
//! terminal it is an `indicatif` bar redrawn in place; otherwise a line every 10 s (a
//! batch job's log).

use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

use esker_core::runner::{Observer, RunInfo, RunOutcome, Sample};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// Positions of the bar: the run's progress fraction in steps of 1e-4.
const BAR_LENGTH: u64 = 10_000;

/// Seconds between two lines when stderr is not a terminal.
const LOG_EVERY_S: f64 = 10.0;

/// Progress bar on stderr: sim time, stage, steps/s, ETA.
///
/// Rates and the ETA count from the first sample this process sees, so a resumed run
/// reports the speed of this process, not the steps of earlier ones over its wall time.
pub struct Progress {
    started: Instant,
    /// (steps, particle-steps, progress fraction) at the first sample.
    baseline: Option<(u64, u64, f64)>,
    last_line: Option<Instant>,
    tty: bool,
    bar: Option<ProgressBar>,
    total: f64,
    stages: usize,
    grains: usize,
}

impl Progress {
    /// A progress bar that redraws in place on a terminal and prints a line every 10 s otherwise.
    pub fn new() -> Self {
        Self {
            started: Instant::now(),
            baseline: None,
            last_line: None,
            tty: std::io::stderr().is_terminal(),
            bar: None,
            total: 0.0,
            stages: 0,
            grains: 0,
        }
    }

    /// The bar, made at the first sample (so nothing is drawn before the run starts).
    fn bar(&mut self) -> &ProgressBar {
        self.bar.get_or_insert_with(|| {
            let bar = ProgressBar::with_draw_target(Some(BAR_LENGTH), ProgressDrawTarget::stderr_with_hz(5));
            let style = ProgressStyle::with_template("[{bar:24}] {wide_msg}").expect("a valid template").progress_chars("#-");
            bar.set_style(style);
            bar
        })
    }

    /// The text after the bar.
    fn status(&self, s: &Sample<'_>, wall: f64) -> String {
        let (steps0, psteps0, progress0) = self.baseline.unwrap_or((s.steps, s.particle_steps, s.progress));
        let (steps_rate, psteps_rate, eta) = rates((steps0, psteps0, progress0), (s.steps, s.particle_steps, s.progress), wall);
        let rate = if self.grains > 0 {
            format!("{steps_rate:.0} steps/s | {psteps_rate:.2e} particle-steps/s")
        } else {
            format!("{} steps, {steps_rate:.1} steps/s | Δt {:.3e} s", s.steps, s.time_step)
        };
        format!(
            "{:5.1}% t = {:.4e}/{:.4e} s | stage {}/{} {} | {rate} | ETA {}",
            100.0 * s.progress,
            s.time,
            self.total,
            s.stage_index + 1,
            self.stages,
            s.stage,
            fmt_duration(eta)
        )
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
        if self.baseline.is_none() {
            self.baseline = Some((s.steps, s.particle_steps, s.progress));
            self.started = now;
        }
        let wall = self.started.elapsed().as_secs_f64();
        if self.tty {
            let status = self.status(s, wall);
            let bar = self.bar();
            bar.set_position((s.progress.clamp(0.0, 1.0) * BAR_LENGTH as f64).round() as u64);
            bar.set_message(status);
            return Ok(());
        }
        if self.last_line.is_some_and(|t| now.duration_since(t) < Duration::from_secs_f64(LOG_EVERY_S)) {
            return Ok(());
        }
        self.last_line = Some(now);
        let width = 24;
        let filled = (s.progress * width as f64).round() as usize;
        let bar: String = "#".repeat(filled) + &"-".repeat(width - filled.min(width));
        let mut err = std::io::stderr().lock();
        writeln!(err, "[{bar}] {}", self.status(s, wall))?;
        err.flush()
    }
    fn on_finish(&mut self, _o: &RunOutcome) -> std::io::Result<()> {
        // The last state stays on screen; what follows starts on a line of its own.
        if let Some(bar) = self.bar.take() {
            bar.abandon();
            eprintln!();
        }
        Ok(())
    }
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
