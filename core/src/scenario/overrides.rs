//! `--set` overrides: `path=value` assignments applied to a parsed scenario through a JSON
//! tree and parsed back (so they get the same checks as the file), and the rules for
//! which assignments a run's key leaves out (stop rules, checkpoint settings).
//!
//! May import the foundations (`crate::error`) and the other parts of
//! [`crate::scenario`]; nothing above.

use super::load::find_key;
use super::schema::Scenario;
use crate::error::ScenarioError;

/// Applies `path=value` assignments through a JSON tree of the scenario and parses it
/// back, so overrides get the same checks as the file.
pub(super) fn apply_overrides(scenario: &Scenario, overrides: &[String]) -> Result<Scenario, ScenarioError> {
    let mut tree = serde_json::to_value(scenario)
        .map_err(|e| ScenarioError::Override { assignment: String::new(), message: e.to_string() })?;
    for assignment in overrides {
        let fail = |message: String| ScenarioError::Override { assignment: assignment.clone(), message };
        let (path, value) = assignment.split_once('=').ok_or_else(|| fail("expected `path=value`".into()))?;
        let value = override_value(value.trim()).map_err(|m| fail(format!("field `{}`: {m}", path.trim())))?;
        let slot = locate_json(&mut tree, path.trim()).map_err(fail)?;
        *slot = value;
    }
    let result: Result<Scenario, _> = serde_path_to_error::deserialize(tree);
    result.map_err(|e| {
        let field = e.path().to_string();
        let message = e.into_inner().to_string();
        ScenarioError::Override { assignment: overrides.join(" "), message: format!("field `{field}`: {message}") }
    })
}

/// The value of a `--set` assignment: JSON, else a RON number, else the text as a string.
/// A number that is not finite (`NaN`, `inf`, `1e400`, which JSON cannot hold and which
/// would reach the scenario as `null`) is refused with that reason.
fn override_value(text: &str) -> Result<serde_json::Value, String> {
    let number = |t: &str| ron::from_str::<f64>(t).ok().or_else(|| t.parse::<f64>().ok());
    match serde_json::from_str::<serde_json::Value>(text) {
        Ok(v) => Ok(v),
        Err(_) => match number(text) {
            Some(x) if x.is_finite() => Ok(serde_json::Value::from(x)),
            Some(x) => Err(format!(
                "`{text}` is not a finite number ({x}); every number in a scenario must be finite (write a string as \"{text}\" with the quotes)"
            )),
            None => Ok(serde_json::Value::String(text.to_string())),
        },
    }
}

/// Whether a `--set` assignment changes only where a run stops: a stage's `duration` or
/// its `steady` test (`stages[i].duration=...`, `stages[i].steady...`). Such changes
/// leave the trajectory up to any point the run has reached as it was, so a stopped run
/// may resume with them ([`crate::prepare::run_key`]), e.g. to run longer or to stop on a
/// test that tolerates one bin of an observable's resolution.
pub fn is_stop_rule(assignment: &str) -> bool {
    let path = assignment.split_once('=').map_or(assignment, |(p, _)| p).trim();
    let seg = split_path(path);
    seg.len() >= 3
        && seg[0] == "stages"
        && seg[1].starts_with('[')
        && (seg[2] == "steady" || (seg[2] == "duration" && seg.len() == 3))
}

/// Whether a `--set` assignment changes only when checkpoints are taken
/// (`output.checkpoint_interval`, `output.checkpoint_count`): it leaves the trajectory
/// and every output as they were, so it is not part of a run's key
/// ([`crate::prepare::run_key`], [`crate::prepare::cache_key`]).
pub fn is_checkpoint_setting(assignment: &str) -> bool {
    let path = assignment.split_once('=').map_or(assignment, |(p, _)| p).trim();
    matches!(path, "output.checkpoint_interval" | "output.checkpoint_count")
}

/// `text` without its checkpoint settings (`checkpoint_interval: ...`,
/// `checkpoint_count: ...`, with a comma that follows): what a run's key hashes, so
/// that these settings, which do not change the trajectory, do not change the key.
/// A text without them is returned as it is (the keys of existing scenarios stay).
pub fn without_checkpoint_settings(text: &str) -> String {
    let mut out = text.to_string();
    for key in ["checkpoint_interval", "checkpoint_count"] {
        while let Some(at) = find_key(&out, key, 0) {
            let bytes = out.as_bytes();
            let colon = at + out[at..].find(':').expect("find_key saw the colon");
            let mut depth = 0i32;
            let mut end = colon + 1;
            let mut comma = false;
            while end < bytes.len() {
                match bytes[end] {
                    b'(' | b'[' => depth += 1,
                    b')' | b']' if depth == 0 => break,
                    b')' | b']' => depth -= 1,
                    b',' if depth == 0 => {
                        end += 1;
                        comma = true;
                        break;
                    }
                    _ => {}
                }
                end += 1;
            }
            let mut start = at;
            if comma {
                // `a, checkpoint_interval: x, b` → `a, b`
                while end < bytes.len() && bytes[end].is_ascii_whitespace() {
                    end += 1;
                }
            } else {
                // `a, checkpoint_interval: x)` → `a)`
                while end > 0 && bytes[end - 1].is_ascii_whitespace() {
                    end -= 1;
                }
                while start > 0 && bytes[start - 1].is_ascii_whitespace() {
                    start -= 1;
                }
                if start > 0 && bytes[start - 1] == b',' {
                    start -= 1;
                }
            }
            out.replace_range(start..end, "");
        }
    }
    out
}

/// Splits `a.b[2].c` into segments `a`, `b`, `[2]`, `c`.
pub(super) fn split_path(path: &str) -> Vec<String> {
    let mut out = Vec::new();
    for part in path.split('.') {
        let mut rest = part;
        while let Some(k) = rest.find('[') {
            if k > 0 {
                out.push(rest[..k].to_string());
            }
            let end = rest[k..].find(']').map(|e| e + k).unwrap_or(rest.len() - 1);
            out.push(rest[k..=end].to_string());
            rest = &rest[end + 1..];
        }
        if !rest.is_empty() {
            out.push(rest.to_string());
        }
    }
    out
}

fn locate_json<'a>(tree: &'a mut serde_json::Value, path: &str) -> Result<&'a mut serde_json::Value, String> {
    let mut node = tree;
    let segments = split_path(path);
    if segments.is_empty() {
        return Err("empty path".into());
    }
    for seg in &segments {
        // Enum variants serialise as one-key objects ({"Lattice": {...}}, {"Some": ...}
        // does not occur in JSON); step through a lone variant key transparently.
        let variant = match &*node {
            serde_json::Value::Object(map) if map.len() == 1 && !map.contains_key(seg.as_str()) => {
                map.keys().next().filter(|k| k.chars().next().is_some_and(|c| c.is_ascii_uppercase())).cloned()
            }
            _ => None,
        };
        if let Some(k) = variant {
            node = node.get_mut(&k).expect("key exists");
        }
        node = if let Some(idx) = seg.strip_prefix('[').and_then(|s| s.strip_suffix(']')) {
            let k: usize = idx.parse().map_err(|_| format!("`{seg}` is not an index"))?;
            match node {
                serde_json::Value::Array(a) => {
                    let len = a.len();
                    a.get_mut(k).ok_or_else(|| format!("index {k} out of range (length {len})"))?
                }
                _ => return Err(format!("`{seg}` indexes something that is not a list")),
            }
        } else {
            match node {
                serde_json::Value::Object(map) => {
                    if !map.contains_key(seg.as_str()) {
                        let keys: Vec<_> = map.keys().cloned().collect();
                        return Err(format!("no field `{seg}`; fields here: {}", keys.join(", ")));
                    }
                    map.get_mut(seg.as_str()).expect("checked")
                }
                serde_json::Value::Array(list) => {
                    // `modules.ice-wall` picks the module of that plugin and steps into its params.
                    let pos = list
                        .iter()
                        .position(|m| m.get("plugin").and_then(|p| p.as_str()) == Some(seg.as_str()))
                        .ok_or_else(|| format!("no module with plugin `{seg}`"))?;
                    list[pos].get_mut("params").ok_or_else(|| format!("module `{seg}` has no params"))?
                }
                serde_json::Value::Null => return Err(format!("`{seg}`: the value here is None; set the whole field")),
                _ => return Err(format!("`{seg}` does not exist here")),
            }
        };
    }
    Ok(node)
}

#[cfg(test)]
mod tests {
    use super::is_stop_rule;

    #[test]
    fn stop_rules_are_a_stage_duration_or_its_steady_test() {
        for a in ["stages[0].duration=20", "stages[1].steady.min_time=3", "stages[0].steady.tolerances[0]=[\"channel_width\", 0.04]", " stages[2].steady = None"] {
            assert!(is_stop_rule(a), "{a}");
        }
        for a in ["seed=3", "stages[0].name=x", "modules[0].params.friction=0.3", "output.interval=0.1", "stages.duration=3", "stages[0].duration.x=1"] {
            assert!(!is_stop_rule(a), "{a}");
        }
    }
}
