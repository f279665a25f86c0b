//! A stage of a run as a scenario writes it: its name, its duration and the steady test
//! that may end it early. The model trait ([`crate::model::Model::begin_stage`]) and the
//! executor take it as it is; the scenario schema re-exports it
//! (`esker_core::scenario::StageSpec`).
//!
//! A foundation: serde and std only, nothing of the crate.

use serde::{Deserialize, Serialize};

/// One stage of a run.
#[derive(Debug, Clone, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct StageSpec {
    /// Name (modules may be limited to stages by it).
    pub name: String,
    /// Simulated duration, s.
    pub duration: f64,
    /// Stop the stage early when it is steady.
    #[serde(default)]
    pub steady: Option<SteadySpec>,
}

/// Stop a stage when observables stop changing: every listed observable changes by less
/// than its tolerance over the trailing `window` (s), checked at each sample after
/// `min_time` into the stage.
#[derive(Debug, Clone, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SteadySpec {
    /// Trailing window, s.
    pub window: f64,
    /// Earliest stop, s after the stage began.
    #[serde(default)]
    pub min_time: f64,
    /// Observables and their absolute tolerances over the window (max − min).
    pub tolerances: Vec<(String, f64)>,
}
