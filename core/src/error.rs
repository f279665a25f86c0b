//! Typed errors of the core.
//!
//! Scenario errors carry the file, the line:column where known and the field path, so a
//! user can go straight to the mistake; model errors name the cause of a failed run and,
//! for numerical blow-ups, the fix to try.

use std::fmt;
use std::path::PathBuf;

/// Where in a scenario file something went wrong.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct SourceLocation {
    /// The scenario file (or `<string>` when parsed from memory).
    pub file: PathBuf,
    /// 1-based line and column, when known.
    pub line_col: Option<(usize, usize)>,
    /// Field path such as `modules[2].params.normal_stress`, when known.
    pub field: Option<String>,
}

impl fmt::Display for SourceLocation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some((l, c)) = self.line_col {
            write!(f, ":{l}:{c}")?;
        }
        if let Some(field) = &self.field {
            write!(f, " (field `{field}`)")?;
        }
        Ok(())
    }
}

/// An error in a scenario: cannot read it, cannot parse it, or it asks for something
/// impossible.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("cannot read scenario {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The RON text is malformed or does not match the schema.
    #[error("{location}: {message}")]
    Parse {
        /// Where.
        location: SourceLocation,
        /// What the parser said.
        message: String,
    },
    /// A module names a plugin nobody registered.
    #[error("{location}: unknown plugin `{name}`; registered plugins: {known}")]
    UnknownPlugin {
        /// Where.
        location: SourceLocation,
        /// The name asked for.
        name: String,
        /// Comma-separated registered names.
        known: String,
    },
    /// A parameter is outside its physical range.
    #[error("{location}: invalid value: {message}")]
    Invalid {
        /// Where.
        location: SourceLocation,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// The scenario file is larger than a scenario can be ([`crate::scenario::MAX_SCENARIO_BYTES`]),
    /// or it is not a file of text (e.g. `/dev/zero`): refused before it is read whole.
    #[error("cannot read scenario {path}: {message}")]
    Unreadable {
        /// The file.
        path: PathBuf,
        /// Why it is refused.
        message: String,
    },
    /// A `--set path=value` override could not be applied.
    #[error("--set {assignment}: {message}")]
    Override {
        /// The assignment as given.
        assignment: String,
        /// Why it failed.
        message: String,
    },
}

impl ScenarioError {
    /// The location of the error, when it has one.
    pub fn location(&self) -> Option<&SourceLocation> {
        match self {
            ScenarioError::Parse { location, .. }
            | ScenarioError::UnknownPlugin { location, .. }
            | ScenarioError::Invalid { location, .. } => Some(location),
            _ => None,
        }
    }
}

/// A parameter check that failed inside a module's configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamError {
    /// Field path inside the module's `params`, e.g. `normal_stress`.
    pub field: String,
    /// What is wrong and what is allowed.
    pub message: String,
}

impl ParamError {
    /// Creates a parameter error.
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self { field: field.into(), message: message.into() }
    }
}

/// A failure while building or running a model.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The scene cannot be assembled (e.g. two contact laws, no contact law with grains).
    #[error("cannot build the scene: {0}")]
    Setup(String),
    /// The integration became unstable; the message names the cause and the fix.
    #[error("numerical instability at t = {time:.6e} s (step {step}): {cause}. {hint}")]
    Unstable {
        /// Simulation time, s.
        time: f64,
        /// Step count.
        step: u64,
        /// What was detected.
        cause: String,
        /// What to change.
        hint: String,
    },
    /// A plugin reported an error while running.
    #[error("module `{module}` failed: {message}")]
    Module {
        /// The module's name.
        module: String,
        /// Its message.
        message: String,
    },
    /// Writing output or a checkpoint failed.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A checkpoint could not be decoded or does not belong to this scene.
    #[error("corrupt or incompatible checkpoint: {0}")]
    Checkpoint(String),
    /// Reading an input file (a run's summary or state) failed.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A stop was asked for ([`crate::runner::stop_all`]: SIGTERM, Ctrl-C) while the scene
    /// was being built, before any step ran; the message says in which phase.
    #[error("stopped while {0}")]
    Stopped(String),
    /// A finished run cannot be adopted as a preparation's state
    /// ([`crate::prepare::adopt_run`]); the message names the file and field.
    #[error("{0}")]
    Adopt(String),
}
