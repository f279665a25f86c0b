//! The scenario browser's model: one [`ScenarioEntry`] per scenario file (its name,
//! description, modules and stages, or why it does not load, and its estimated cost),
//! the groups they fall in, and the [`Row`]s of the browser list.
//!
//! A group is a scenario file's folder relative to the browsed one, `/`-separated; the
//! files directly in the browsed folder form the top group, shown as [`TOP_GROUP`]. The
//! list shows the top group first, then the folders by name, each group's entries in
//! the order they were given (see [`group_sort`]), every group under a header row that
//! the selection never lands on.
//!
//! Nothing here draws: [`super::super::ui::browser`] turns these into lines, and
//! [`super::keys`] moves the selection.

use std::path::{Path, PathBuf};

use esker_core::scenario::LoadedScenario;

use super::super::estimate::{self, Estimate};

/// A scenario file in the browser.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioEntry {
    /// The file.
    pub path: PathBuf,
    /// Scenario name (the file stem when it does not load).
    pub name: String,
    /// Its description.
    pub description: String,
    /// Modules, as `plugin` or `plugin (stage, stage)`.
    pub modules: Vec<String>,
    /// Stages as `name (duration s)`.
    pub stages: Vec<String>,
    /// Why it does not load or validate, if it does not.
    pub error: Option<String>,
    /// Its folder relative to the browsed one, `/`-separated (empty: the top level, shown
    /// as the "experiments" group).
    pub group: String,
    /// Grain count and cost (the default, no grains and no cost, for one that does not load).
    pub estimate: Estimate,
}

impl ScenarioEntry {
    /// The entry of a scenario that loaded and validated.
    pub fn from_loaded(path: &Path, l: &LoadedScenario) -> Self {
        let s = &l.scenario;
        Self {
            path: path.to_path_buf(),
            name: s.name.clone(),
            description: s.description.clone(),
            modules: s
                .modules
                .iter()
                .map(|m| match &m.stages {
                    Some(st) => format!("{} ({})", m.plugin, st.join(", ")),
                    None => m.plugin.clone(),
                })
                .collect(),
            stages: s.stages.iter().map(|st| format!("{} ({} s)", st.name, st.duration)).collect(),
            error: None,
            group: String::new(),
            estimate: estimate::estimate(l),
        }
    }

    /// The same entry in the group of `path`'s folder relative to `dir` (see [`group_of`]).
    pub fn in_dir(mut self, dir: &Path) -> Self {
        self.group = group_of(dir, &self.path);
        self
    }

    /// The entry of a scenario that failed to load or validate.
    pub fn from_error(path: &Path, error: String) -> Self {
        let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| path.display().to_string());
        Self {
            path: path.to_path_buf(),
            name,
            description: String::new(),
            modules: Vec::new(),
            stages: Vec::new(),
            error: Some(error),
            group: String::new(),
            estimate: Estimate::default(),
        }
    }
}

/// Title of the group of files directly in the browsed folder.
pub const TOP_GROUP: &str = "experiments";

/// The group of a scenario file: its folder relative to `dir`, `/`-separated, empty for
/// one directly in `dir` (or outside it).
pub fn group_of(dir: &Path, path: &Path) -> String {
    let Some(parent) = path.parent() else { return String::new() };
    let rel = parent.strip_prefix(dir).unwrap_or(Path::new(""));
    rel.components().map(|c| c.as_os_str().to_string_lossy().into_owned()).collect::<Vec<_>>().join("/")
}

/// The title a group is shown under: [`TOP_GROUP`] for the top level, else its folder.
pub fn group_title(group: &str) -> &str {
    if group.is_empty() {
        TOP_GROUP
    } else {
        group
    }
}

/// A row of the browser list.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Row {
    /// The heading of a group, by its folder (see [`group_of`]).
    Header(String),
    /// The entry with this index in [`App::entries`].
    Entry(usize),
}

/// Orders entries by group, the top level first and then the folders by name, keeping
/// the order within a group.
pub(super) fn group_sort(entries: &mut [ScenarioEntry]) {
    entries.sort_by(|a, b| (!a.group.is_empty(), &a.group).cmp(&(!b.group.is_empty(), &b.group)));
}

/// The rate the estimates assume, in words: `3e6 particle-steps/s per core × 1 core`.
pub fn rate_legend(cores: usize) -> String {
    let cores = cores.max(1);
    format!("at {:.0e} particle-steps/s per core × {cores} core{}", estimate::RATE_PER_CORE, if cores == 1 { "" } else { "s" })
}
