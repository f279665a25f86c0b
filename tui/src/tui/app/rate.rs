//! The speed of a run as the status line shows it: steps per wall second, grain-steps
//! per wall second and the time left, all measured over a trailing window of wall time
//! ([`RateMeter::WINDOW_S`]) rather than since the start, so that they follow a run that
//! speeds up or slows down (a stage that adds a module, grains that settle) and forget a
//! pause once it is reset.
//!
//! The meter is fed every [`SampleRec`] the run screen receives; it keeps the wall time,
//! step count, grain-step count and progress of the samples in the window, and answers
//! from the first and last of them.

use super::super::worker::SampleRec;

/// Steps/s and ETA over a trailing window of wall time.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RateMeter {
    points: std::collections::VecDeque<(f64, u64, u64, f64)>,
}

impl RateMeter {
    /// Trailing window, wall seconds.
    pub const WINDOW_S: f64 = 3.0;

    /// Records a sample.
    pub fn push(&mut self, s: &SampleRec) {
        self.points.push_back((s.wall_s, s.steps, s.particle_steps, s.progress));
        while self.points.len() > 2 && self.points.front().is_some_and(|p| s.wall_s - p.0 > Self::WINDOW_S) {
            self.points.pop_front();
        }
    }

    /// Forgets the window (after a pause, so the pause does not count as slowness).
    pub fn reset(&mut self) {
        self.points.clear();
    }

    fn span(&self) -> Option<(f64, f64, f64, f64)> {
        let a = self.points.front()?;
        let b = self.points.back()?;
        let dt = b.0 - a.0;
        (dt > 1e-6).then(|| (dt, (b.1 - a.1) as f64, (b.2 - a.2) as f64, b.3 - a.3))
    }

    /// Time steps per wall second.
    pub fn steps_per_s(&self) -> Option<f64> {
        self.span().map(|(dt, ds, _, _)| ds / dt)
    }

    /// Grain-steps per wall second.
    pub fn particle_steps_per_s(&self) -> Option<f64> {
        self.span().map(|(dt, _, dp, _)| dp / dt)
    }

    /// Wall seconds left at the current pace.
    pub fn eta_s(&self) -> Option<f64> {
        let (dt, _, _, dprog) = self.span()?;
        let left = 1.0 - self.points.back()?.3;
        (dprog > 0.0).then(|| left * dt / dprog)
    }
}
