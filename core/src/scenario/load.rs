//! Loading a scenario: reading the file (bounded, UTF-8), parsing it with the
//! registry-seeded deserializer (a module's `params` are parsed by the factory its
//! `plugin` names), applying `--set` overrides and validating, with errors that name the
//! file, the line:column and the field path.
//!
//! May import the foundations (`crate::error`), the plugin registry (`crate::plugin`) and
//! the other parts of [`crate::scenario`]; nothing above.

use std::cell::RefCell;
use std::fmt;
use std::path::{Path, PathBuf};

use serde::de::{self, MapAccess, Visitor};
use serde::{Deserialize, Deserializer};

use super::overrides::{apply_overrides, split_path};
use super::schema::{GrainSource, KeySeed, ModuleSpec, Scenario};
use crate::error::{ScenarioError, SourceLocation};
use crate::plugin::{ModuleConfig, Registry};

thread_local! {
    static CURRENT_REGISTRY: RefCell<Option<Registry>> = const { RefCell::new(None) };
}

/// Marker that starts the message of an unknown-plugin parse error.
const UNKNOWN_PLUGIN: &str = "unknown plugin `";

struct RegistryGuard;
impl RegistryGuard {
    fn set(registry: &Registry) -> Self {
        CURRENT_REGISTRY.with(|r| *r.borrow_mut() = Some(registry.clone()));
        RegistryGuard
    }
}
impl Drop for RegistryGuard {
    fn drop(&mut self) {
        CURRENT_REGISTRY.with(|r| *r.borrow_mut() = None);
    }
}

impl<'de> Deserialize<'de> for ModuleSpec {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct ModuleVisitor;
        impl<'de> Visitor<'de> for ModuleVisitor {
            type Value = ModuleSpec;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a module `(plugin: \"name\", stages: Some([...]), params: (...))`")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<ModuleSpec, A::Error> {
                let mut plugin: Option<String> = None;
                let mut stages: Option<Option<Vec<String>>> = None;
                let mut params: Option<Box<dyn ModuleConfig>> = None;
                while let Some(key) = map.next_key_seed(KeySeed)? {
                    match key.as_str() {
                        "plugin" => {
                            if plugin.is_some() {
                                return Err(de::Error::duplicate_field("plugin"));
                            }
                            let name: String = map.next_value()?;
                            let known = CURRENT_REGISTRY.with(|r| {
                                r.borrow().as_ref().map(|reg| (reg.get(&name).is_some(), reg.names()))
                            });
                            match known {
                                Some((true, _)) => {}
                                Some((false, names)) => {
                                    return Err(de::Error::custom(format!(
                                        "{UNKNOWN_PLUGIN}{name}`; registered plugins: {names}"
                                    )))
                                }
                                None => return Err(de::Error::custom("no plugin registry is active")),
                            }
                            plugin = Some(name);
                        }
                        "stages" => {
                            if stages.is_some() {
                                return Err(de::Error::duplicate_field("stages"));
                            }
                            stages = Some(map.next_value()?);
                        }
                        "params" => {
                            let Some(name) = plugin.as_ref() else {
                                return Err(de::Error::custom("`plugin` must come before `params`"));
                            };
                            let factory = CURRENT_REGISTRY
                                .with(|r| r.borrow().as_ref().and_then(|reg| reg.get(name).cloned()))
                                .ok_or_else(|| de::Error::custom("no plugin registry is active"))?;
                            params = Some(map.next_value_seed(ParamsSeed(factory))?);
                        }
                        other => {
                            return Err(de::Error::unknown_field(other, &["plugin", "stages", "params"]));
                        }
                    }
                }
                let plugin = plugin.ok_or_else(|| de::Error::missing_field("plugin"))?;
                let params = match params {
                    Some(p) => p,
                    None => CURRENT_REGISTRY
                        .with(|r| r.borrow().as_ref().and_then(|reg| reg.get(&plugin).map(|f| f.default_config())))
                        .ok_or_else(|| de::Error::custom("no plugin registry is active"))?,
                };
                Ok(ModuleSpec { plugin, stages: stages.unwrap_or(None), params })
            }
        }
        deserializer.deserialize_struct("Module", &["plugin", "stages", "params"], ModuleVisitor)
    }
}

struct ParamsSeed(std::sync::Arc<dyn crate::plugin::PluginFactory>);

impl<'de> de::DeserializeSeed<'de> for ParamsSeed {
    type Value = Box<dyn ModuleConfig>;
    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<Self::Value, D::Error> {
        let mut erased = <dyn erased_serde::Deserializer>::erase(deserializer);
        self.0.parse(&mut erased).map_err(de::Error::custom)
    }
}

/// A parsed scenario and where it came from.
#[derive(Debug, Clone)]
pub struct LoadedScenario {
    /// The scenario.
    pub scenario: Scenario,
    /// The file it was read from.
    pub path: PathBuf,
    /// The file's text (for locating fields in messages).
    pub text: String,
    /// The registry it was parsed with (preparation scenarios are parsed with it too).
    pub registry: Registry,
    /// The `--set` overrides applied.
    pub overrides: Vec<String>,
}

impl LoadedScenario {
    /// Folder of the scenario file.
    pub fn dir(&self) -> PathBuf {
        self.path.parent().map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from("."))
    }
}

/// Reads, parses and validates a scenario file, then applies `--set` overrides
/// (`path=value`, e.g. `modules.ice-wall.normal_stress=5e3` or `stages[1].duration=2`).
///
/// Parsing loads no shared library: the modules may name only plugins that `registry`
/// holds, so the libraries a scenario lists ([`listed_libraries`]) are registered into it
/// first (`esker_core::dynamic::register_scenario_libraries`, as the `esker` binary does).
pub fn load(path: &Path, registry: &Registry, overrides: &[String]) -> Result<LoadedScenario, ScenarioError> {
    let text = read_text(path)?;
    load_str(&text, path, registry, overrides)
}

/// The largest scenario (or sweep or study) file esker reads, bytes: 64 MiB, far above
/// any scenario (the shipped ones are a few kB; a list of a hundred thousand `Explicit`
/// grains is about 10 MB) and far below what would exhaust a machine.
pub const MAX_SCENARIO_BYTES: u64 = 64 << 20;

/// Reads a scenario (or sweep or study) file as text, at most [`MAX_SCENARIO_BYTES`]:
/// a larger file, or one that never ends (`/dev/zero`, a pipe that keeps writing), is
/// refused after reading that much, not read until memory runs out. Text that is not
/// UTF-8 is refused with the line:column of the first bad byte.
pub fn read_text(path: &Path) -> Result<String, ScenarioError> {
    use std::io::Read;
    let io = |source| ScenarioError::Io { path: path.to_path_buf(), source };
    let file = std::fs::File::open(path).map_err(io)?;
    if let Ok(meta) = file.metadata() {
        if meta.is_dir() {
            return Err(ScenarioError::Unreadable { path: path.to_path_buf(), message: "it is a folder, not a scenario file".into() });
        }
        if meta.is_file() && meta.len() > MAX_SCENARIO_BYTES {
            return Err(too_large(path, meta.len()));
        }
    }
    let mut bytes = Vec::new();
    file.take(MAX_SCENARIO_BYTES + 1).read_to_end(&mut bytes).map_err(io)?;
    if bytes.len() as u64 > MAX_SCENARIO_BYTES {
        return Err(too_large(path, bytes.len() as u64));
    }
    String::from_utf8(bytes).map_err(|e| {
        let good = e.utf8_error().valid_up_to();
        let text = String::from_utf8_lossy(&e.as_bytes()[..good]).into_owned();
        let (line, col) = line_col(&text, good);
        ScenarioError::Unreadable { path: path.to_path_buf(), message: format!("{line}:{col}: not UTF-8 text (byte {good})") }
    })
}

fn too_large(path: &Path, len: u64) -> ScenarioError {
    ScenarioError::Unreadable {
        path: path.to_path_buf(),
        message: format!(
            "more than {} MiB{} (the limit of a scenario file); is it a scenario?",
            MAX_SCENARIO_BYTES >> 20,
            if len > MAX_SCENARIO_BYTES + 1 { format!(" ({:.1} MiB)", len as f64 / (1u64 << 20) as f64) } else { String::new() }
        ),
    }
}

/// Like [`load`] from text already read; `path` names it in messages.
pub fn load_str(text: &str, path: &Path, registry: &Registry, overrides: &[String]) -> Result<LoadedScenario, ScenarioError> {
    let _guard = RegistryGuard::set(registry);
    let mut scenario = parse_ron(text, path)?;
    if !overrides.is_empty() {
        scenario = apply_overrides(&scenario, overrides)?;
    }
    let loaded = LoadedScenario {
        scenario,
        path: path.to_path_buf(),
        text: text.to_string(),
        registry: registry.clone(),
        overrides: overrides.to_vec(),
    };
    loaded.validate()?;
    Ok(loaded)
}

/// A plugin library that a scenario lists in its `plugins` field: the path resolved
/// against the scenario's folder, and where the listing is (for messages about a library
/// that does not load).
#[derive(Debug, Clone)]
pub struct ListedLibrary {
    /// The library file.
    pub path: PathBuf,
    /// The scenario file, the line:column of its `plugins` field and the entry
    /// (`plugins[k]`).
    pub location: SourceLocation,
}

/// The `plugins` field alone, read in a first light pass: the libraries must be
/// registered before the modules (which may name their plugins) are parsed.
#[derive(Deserialize)]
struct PluginsOnly {
    #[serde(default)]
    plugins: Vec<String>,
}

/// The `grains` field alone, read in a light pass for the preparations a scene starts
/// from (their libraries are registered with the scene's).
#[derive(Deserialize)]
struct GrainsOnly {
    #[serde(default)]
    grains: Option<GrainSource>,
}

/// The plugin libraries the scenario `text` (read from `path`) lists, then those of the
/// preparation scenarios its grains come from (`Prepared`, `Tiled`), and theirs in turn:
/// what a front end registers (see `crate::dynamic`) before it parses the scenario with
/// [`load_str`]. Only the `plugins` and `grains` fields are read, and nothing is loaded;
/// a file that does not parse here, or cannot be read, is left to the full parse to
/// report.
pub fn listed_libraries(text: &str, path: &Path) -> Vec<ListedLibrary> {
    let mut found = Vec::new();
    let mut seen = vec![path.to_path_buf()];
    list_libraries(text, path, &mut seen, &mut found);
    found
}

fn list_libraries(text: &str, path: &Path, seen: &mut Vec<PathBuf>, found: &mut Vec<ListedLibrary>) {
    let dir = path.parent().unwrap_or(Path::new(""));
    if let Ok(p) = ron::from_str::<PluginsOnly>(text) {
        let line_col = find_key(text, "plugins", 0).map(|p| line_col(text, p));
        found.extend(p.plugins.iter().enumerate().map(|(k, lib)| ListedLibrary {
            path: dir.join(lib),
            location: SourceLocation { file: path.to_path_buf(), line_col, field: Some(format!("plugins[{k}]")) },
        }));
    }
    let prep = match ron::from_str::<GrainsOnly>(text).map(|g| g.grains) {
        Ok(Some(GrainSource::Prepared(p))) => p.scenario,
        Ok(Some(GrainSource::Tiled(t))) => t.tile,
        _ => return,
    };
    let prep = dir.join(prep);
    if seen.contains(&prep) {
        return;
    }
    seen.push(prep.clone());
    if let Ok(text) = read_text(&prep) {
        list_libraries(&text, &prep, seen, found);
    }
}

fn parse_ron(text: &str, path: &Path) -> Result<Scenario, ScenarioError> {
    parse_ron_text(text, path)
}

/// Parses any RON document with the scenario loader's error reporting (file,
/// line:column, field path). Used for sweep and study files too.
pub fn parse_ron_text<T: serde::de::DeserializeOwned>(text: &str, path: &Path) -> Result<T, ScenarioError> {
    let mut de = ron::Deserializer::from_str(text).map_err(|e| ScenarioError::Parse {
        location: SourceLocation {
            file: path.to_path_buf(),
            line_col: Some((e.position.line, e.position.col)),
            field: None,
        },
        message: tidy_ron_message(e.code.to_string()),
    })?;
    let result: Result<T, serde_path_to_error::Error<ron::Error>> = serde_path_to_error::deserialize(&mut de);
    match result {
        Ok(s) => {
            de.end().map_err(|e| {
                let sp = de.span_error(e);
                ScenarioError::Parse {
                    location: SourceLocation {
                        file: path.to_path_buf(),
                        line_col: Some((sp.position.line, sp.position.col)),
                        field: None,
                    },
                    message: tidy_ron_message(format!("{} (trailing characters after the scenario)", sp.code)),
                }
            })?;
            Ok(s)
        }
        Err(err) => {
            let field = err.path().to_string();
            let field = field.trim_end_matches(".?").trim_end_matches('?').to_string();
            let field = if field == "." || field.is_empty() { None } else { Some(field) };
            let inner = err.into_inner();
            let sp = de.span_error(inner);
            let location = SourceLocation {
                file: path.to_path_buf(),
                line_col: Some((sp.position.line, sp.position.col)),
                field,
            };
            Err(classify(location, sp.code.to_string()))
        }
    }
}

/// ron 0.8 writes "Unexpected field named `x`in `Y`": the missing space is put back.
fn tidy_ron_message(message: String) -> String {
    message.replace("`in `", "` in `")
}

fn classify(location: SourceLocation, message: String) -> ScenarioError {
    let message = tidy_ron_message(message);
    if let Some(rest) = message.find(UNKNOWN_PLUGIN).map(|k| &message[k + UNKNOWN_PLUGIN.len()..]) {
        if let Some((name, tail)) = rest.split_once('`') {
            let known = tail.trim_start_matches("; registered plugins: ").trim_end_matches('"').to_string();
            return ScenarioError::UnknownPlugin { location, name: name.to_string(), known };
        }
    }
    ScenarioError::Parse { location, message }
}

impl LoadedScenario {
    /// Locates a field path in the file's text, best effort (1-based line, column).
    pub fn locate(&self, field: &str) -> Option<(usize, usize)> {
        let text = &self.text;
        let mut cursor = 0usize;
        let mut last: Option<usize> = None;
        let mut parent = String::new();
        for seg in split_path(field) {
            if let Some(idx) = seg.strip_prefix('[').and_then(|s| s.strip_suffix(']')) {
                let k: usize = idx.parse().ok()?;
                let marker = match parent.as_str() {
                    "modules" => "plugin",
                    "stages" => "name",
                    _ => return last.map(|p| line_col(text, p)),
                };
                for _ in 0..=k {
                    let p = find_key(text, marker, cursor)?;
                    cursor = p + marker.len();
                    last = Some(p);
                }
            } else {
                let p = find_key(text, &seg, cursor)?;
                cursor = p + seg.len();
                last = Some(p);
            }
            parent = seg;
        }
        last.map(|p| line_col(text, p))
    }

    /// Where a field is, or else where the nearest enclosing field that the text writes
    /// is (a parameter left at its default is named by its module's entry).
    pub(super) fn location(&self, field: &str) -> SourceLocation {
        let mut path = field.to_string();
        let line_col = loop {
            if let Some(lc) = self.locate(&path) {
                break Some(lc);
            }
            match path.rfind(['.', '[']) {
                Some(k) if k > 0 => path.truncate(k),
                _ => break None,
            }
        };
        SourceLocation { file: self.path.clone(), line_col, field: Some(field.to_string()) }
    }
}

pub(super) fn find_key(text: &str, key: &str, from: usize) -> Option<usize> {
    let bytes = text.as_bytes();
    let mut start = from;
    while let Some(p) = text.get(start..)?.find(key) {
        let at = start + p;
        let before_ok = at == 0 || !(bytes[at - 1].is_ascii_alphanumeric() || bytes[at - 1] == b'_');
        let after = text[at + key.len()..].trim_start();
        if before_ok && after.starts_with(':') {
            return Some(at);
        }
        start = at + key.len();
    }
    None
}

/// The 1-based line and column of a byte position in `text`.
pub(crate) fn line_col_of(text: &str, pos: usize) -> (usize, usize) {
    line_col(text, pos)
}

pub(super) fn line_col(text: &str, pos: usize) -> (usize, usize) {
    let before = &text[..pos];
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map(|k| pos - k).unwrap_or(pos + 1);
    (line, col)
}

#[cfg(test)]
mod tests {
    use super::*;

    const LISTS_A_LIBRARY: &str = r#"(
    name: "lists-a-library",
    plugins: ["nowhere/libmissing.so"],
    modules: [],
    stages: [(name: "main", duration: 1.0)],
)"#;

    /// Parsing loads no library: a scenario that lists one that does not exist parses
    /// (its modules name no plugin of it), and the light pass names the library with
    /// where the scenario lists it.
    #[test]
    fn parsing_loads_no_library_and_the_light_pass_lists_it() {
        let path = Path::new("scenarios/lists.ron");
        let loaded = load_str(LISTS_A_LIBRARY, path, &Registry::new(), &[]).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(loaded.scenario.plugins, ["nowhere/libmissing.so"]);
        let listed = listed_libraries(LISTS_A_LIBRARY, path);
        assert_eq!(listed.len(), 1);
        assert_eq!(listed[0].path, Path::new("scenarios/nowhere/libmissing.so"));
        assert_eq!(listed[0].location.file, path);
        assert_eq!(listed[0].location.line_col, Some((3, 5)));
        assert_eq!(listed[0].location.field.as_deref(), Some("plugins[0]"));
    }

    /// The libraries of the preparations a scene starts from are listed after its own,
    /// once each even when preparations name each other; a file that does not parse
    /// lists nothing.
    #[test]
    fn the_light_pass_follows_preparations() {
        let dir = std::env::temp_dir().join(format!("esker-listed-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let scene = |plugins: &str, grains: &str| format!("(name: \"s\", plugins: [{plugins}], grains: Some({grains}), modules: [], stages: [])");
        std::fs::write(dir.join("tile.ron"), scene("\"libtile.so\"", "Prepared((scenario: \"main.ron\"))")).unwrap();
        let main = scene("\"libmain.so\"", "Tiled((tile: \"tile.ron\", columns: 1, rows: 1, flank_columns: 0, flank_rows: 0))");
        std::fs::write(dir.join("main.ron"), &main).unwrap();
        let listed: Vec<PathBuf> = listed_libraries(&main, &dir.join("main.ron")).into_iter().map(|l| l.path).collect();
        assert_eq!(listed, [dir.join("libmain.so"), dir.join("libtile.so")]);
        assert!(listed_libraries("(name: ", &dir.join("main.ron")).is_empty());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
