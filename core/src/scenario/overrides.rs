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
///
/// A value is JSON, else a number, else RON as the scenario file writes it
/// (`Some("fit.json")`, `None`, `Plastic(a: 1)`, `(min_time: 3)`: see [`ron_value`]),
/// else the text as a string (`name=foo`). Where the scenario does not take a value read
/// as RON for a field that holds a string, the text is tried as that string
/// (`name=None` names the scenario `None`). When
/// the result is refused, the message names the first assignment that made it so.
pub(super) fn apply_overrides(scenario: &Scenario, overrides: &[String]) -> Result<Scenario, ScenarioError> {
    let base = serde_json::to_value(scenario)
        .map_err(|e| ScenarioError::Override { assignment: String::new(), message: e.to_string() })?;
    // Each assignment's path and value, the plain-string reading where the value was read
    // as RON for a string field (another reading of the same text), and whether it was
    // read as RON.
    let mut parsed = Vec::with_capacity(overrides.len());
    let mut tree = base.clone();
    for assignment in overrides {
        let fail = |message: String| ScenarioError::Override { assignment: assignment.clone(), message };
        let (path, text) = assignment.split_once('=').ok_or_else(|| fail("expected `path=value`".into()))?;
        let (path, text) = (path.trim(), text.trim());
        let slot = locate_json(&mut tree, path).map_err(fail)?;
        let value = override_value(text, slot).map_err(|m| fail(format!("field `{path}`: {m}")))?;
        // Where the field holds a string now (a string field), the text as a string is
        // the reading to fall back on.
        let plain = serde_json::Value::String(text.to_string());
        let from_ron = value != plain && !is_json_or_number(text);
        let alternative = (slot.is_string() && from_ron).then_some(plain);
        *slot = value.clone();
        parsed.push((assignment, path, value, alternative, from_ron));
    }
    let deserialize = |tree: serde_json::Value| -> Result<Scenario, (String, String)> {
        serde_path_to_error::deserialize(tree).map_err(|e| (e.path().to_string(), e.into_inner().to_string()))
    };
    let first_error = match deserialize(tree) {
        Ok(s) => return Ok(s),
        Err(e) => e,
    };
    // The tree after the first `upto` assignments, with the plain-string readings where
    // `plain`; `None` where a path no longer leads anywhere.
    let build = |upto: usize, plain: bool| -> Option<serde_json::Value> {
        let mut tree = base.clone();
        for (_, path, value, alternative, _) in &parsed[..upto] {
            let chosen = if plain { alternative.as_ref().unwrap_or(value) } else { value };
            *locate_json(&mut tree, path).ok()? = chosen.clone();
        }
        Some(tree)
    };
    // The values read as RON that the scenario did not take: as plain strings.
    if parsed.iter().any(|p| p.3.is_some()) {
        if let Some(Ok(s)) = build(parsed.len(), true).map(deserialize) {
            return Ok(s);
        }
    }
    // Name the first assignment after which the scenario is refused.
    for (k, (assignment, _, value, _, from_ron)) in parsed.iter().enumerate() {
        if let Some(Err((field, message))) = build(k + 1, false).map(deserialize) {
            let read = if *from_ron { format!(" (the value read as RON: {value})") } else { String::new() };
            return Err(ScenarioError::Override {
                assignment: (*assignment).clone(),
                message: format!("field `{field}`: {message}{read}"),
            });
        }
    }
    let (field, message) = first_error;
    Err(ScenarioError::Override { assignment: overrides.join(" "), message: format!("field `{field}`: {message}") })
}

/// Whether `text` reads as JSON or as a number (readings that come before RON).
fn is_json_or_number(text: &str) -> bool {
    serde_json::from_str::<serde_json::Value>(text).is_ok() || ron::from_str::<f64>(text).is_ok() || text.parse::<f64>().is_ok()
}

/// The value of a `--set` assignment whose field holds `slot` now: JSON, else a RON
/// number, else RON ([`ron_value`]), else the text as a string. A number that is not
/// finite (`NaN`, `inf`, `1e400`, which JSON cannot hold and which would reach the
/// scenario as `null`) is refused with that reason.
fn override_value(text: &str, slot: &serde_json::Value) -> Result<serde_json::Value, String> {
    let number = |t: &str| ron::from_str::<f64>(t).ok().or_else(|| t.parse::<f64>().ok());
    match serde_json::from_str::<serde_json::Value>(text) {
        Ok(v) => Ok(v),
        Err(_) => match number(text) {
            Some(x) if x.is_finite() => Ok(serde_json::Value::from(x)),
            Some(x) => Err(format!(
                "`{text}` is not a finite number ({x}); every number in a scenario must be finite (write a string as \"{text}\" with the quotes)"
            )),
            None => match ron_value(text, slot) {
                Ok(Some(v)) => Ok(v),
                Ok(None) => Ok(serde_json::Value::String(text.to_string())),
                Err(m) => Err(m),
            },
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

/// `text` read as a RON value and written as the scenario's JSON tree holds it (`None`
/// is `null`, `Some(x)` is `x`, a unit variant `Clamp` is `"Clamp"`, a variant
/// `Plastic(a: 1)` is `{"Plastic": {"a": 1}}`), or `None` when `text` is not RON.
/// `slot`, the value the field holds now, tells a named struct (`Name(a: 1)`, whose
/// name JSON drops) from an enum variant, and a one-element tuple from a newtype.
/// Refuses (with the reason) RON whose numbers are not finite.
fn ron_value(text: &str, slot: &serde_json::Value) -> Result<Option<serde_json::Value>, String> {
    let mut p = RonReader { text, at: 0 };
    match p.value(slot) {
        Ok(v) => {
            p.skip_ws();
            Ok((p.at == text.len()).then_some(v))
        }
        Err(RonError::NotRon) => Ok(None),
        Err(RonError::NotFinite(n)) => Err(format!("`{n}` is not a finite number; every number in a scenario must be finite")),
    }
}

/// Why [`RonReader`] stopped.
enum RonError {
    /// The text is not RON (it is then read as a plain string).
    NotRon,
    /// A number that is not finite.
    NotFinite(String),
}

/// A reader of the RON values a `--set` assignment may give, into JSON.
struct RonReader<'a> {
    text: &'a str,
    at: usize,
}

impl<'a> RonReader<'a> {
    fn rest(&self) -> &'a str {
        &self.text[self.at..]
    }
    fn skip_ws(&mut self) {
        let rest = self.rest();
        self.at += rest.len() - rest.trim_start().len();
    }
    fn eat(&mut self, c: char) -> bool {
        self.skip_ws();
        let hit = self.rest().starts_with(c);
        if hit {
            self.at += c.len_utf8();
        }
        hit
    }
    fn ident(&mut self) -> Option<&'a str> {
        self.skip_ws();
        let rest = self.rest();
        let len = rest.find(|c: char| !(c.is_ascii_alphanumeric() || c == '_')).unwrap_or(rest.len());
        if len == 0 || rest.as_bytes()[0].is_ascii_digit() {
            return None;
        }
        let start = self.at;
        self.at += len;
        Some(&self.text[start..start + len])
    }

    fn value(&mut self, slot: &serde_json::Value) -> Result<serde_json::Value, RonError> {
        use serde_json::Value;
        self.skip_ws();
        let rest = self.rest();
        let first = rest.chars().next().ok_or(RonError::NotRon)?;
        if first == '"' {
            return self.string().map(Value::String);
        }
        if first.is_ascii_digit() || matches!(first, '-' | '+' | '.') {
            return self.number();
        }
        if self.eat('[') {
            let mut items = Vec::new();
            while !self.eat(']') {
                items.push(self.value(slot.get(items.len()).unwrap_or(&Value::Null))?);
                if !self.eat(',') && !self.rest().trim_start().starts_with(']') {
                    return Err(RonError::NotRon);
                }
            }
            return Ok(Value::Array(items));
        }
        if self.eat('{') {
            let mut map = serde_json::Map::new();
            while !self.eat('}') {
                let key = match self.value(&Value::Null)? {
                    Value::String(k) => k,
                    other => other.to_string(),
                };
                if !self.eat(':') {
                    return Err(RonError::NotRon);
                }
                let v = self.value(slot.get(&key).unwrap_or(&Value::Null))?;
                map.insert(key, v);
                if !self.eat(',') && !self.rest().trim_start().starts_with('}') {
                    return Err(RonError::NotRon);
                }
            }
            return Ok(Value::Object(map));
        }
        if self.rest().starts_with('(') {
            return self.parens(slot);
        }
        let name = self.ident().ok_or(RonError::NotRon)?.to_string();
        match name.as_str() {
            "true" => return Ok(Value::Bool(true)),
            "false" => return Ok(Value::Bool(false)),
            "None" => return Ok(Value::Null),
            "inf" | "NaN" => return Err(RonError::NotFinite(name)),
            _ => {}
        }
        self.skip_ws();
        if !self.rest().starts_with('(') {
            // A unit variant (`Clamp`), which JSON writes as its name.
            return Ok(Value::String(name));
        }
        if name == "Some" {
            // JSON writes `Some(x)` as `x`.
            self.eat('(');
            let v = self.value(slot)?;
            self.eat(',');
            return if self.eat(')') { Ok(v) } else { Err(RonError::NotRon) };
        }
        // A struct's name, which JSON drops, when the field holds a struct (an object that
        // is not one variant); else an enum variant, `{"Name": ...}`.
        let is_variant = |map: &serde_json::Map<String, Value>| {
            map.len() == 1 && map.keys().next().is_some_and(|k| k.starts_with(|c: char| c.is_ascii_uppercase()))
        };
        match slot {
            Value::Object(map) if !is_variant(map) => self.parens(slot),
            _ => {
                let inner = slot.get(&name).unwrap_or(&Value::Null);
                let v = self.parens(inner)?;
                let mut map = serde_json::Map::new();
                map.insert(name, v);
                Ok(Value::Object(map))
            }
        }
    }

    /// `(a: 1, b: 2)` (an object), `(1, 2)` (a list), `(x)` (`x`, or `[x]` where the
    /// field holds a list) or `()` (`null`).
    fn parens(&mut self, slot: &serde_json::Value) -> Result<serde_json::Value, RonError> {
        use serde_json::Value;
        if !self.eat('(') {
            return Err(RonError::NotRon);
        }
        // Fields when the first item is `name:`.
        let save = self.at;
        let named = self.ident().is_some() && self.eat(':');
        self.at = save;
        let mut fields = serde_json::Map::new();
        let mut items = Vec::new();
        while !self.eat(')') {
            if named {
                let key = self.ident().ok_or(RonError::NotRon)?.to_string();
                if !self.eat(':') {
                    return Err(RonError::NotRon);
                }
                let v = self.value(slot.get(&key).unwrap_or(&Value::Null))?;
                fields.insert(key, v);
            } else {
                items.push(self.value(slot.get(items.len()).unwrap_or(&Value::Null))?);
            }
            if !self.eat(',') && !self.rest().trim_start().starts_with(')') {
                return Err(RonError::NotRon);
            }
        }
        Ok(if named {
            Value::Object(fields)
        } else if items.is_empty() {
            Value::Null
        } else if items.len() == 1 && !slot.is_array() {
            items.pop().expect("one item")
        } else {
            Value::Array(items)
        })
    }

    /// A `"..."` string with RON's escapes.
    fn string(&mut self) -> Result<String, RonError> {
        let rest = self.rest();
        let mut escaped = false;
        for (k, c) in rest.char_indices().skip(1) {
            match c {
                _ if escaped => escaped = false,
                '\\' => escaped = true,
                '"' => {
                    let token = &rest[..=k];
                    let s = ron::from_str::<String>(token).map_err(|_| RonError::NotRon)?;
                    self.at += k + 1;
                    return Ok(s);
                }
                _ => {}
            }
        }
        Err(RonError::NotRon)
    }

    /// A number: an integer where it is one, else a finite float.
    fn number(&mut self) -> Result<serde_json::Value, RonError> {
        let rest = self.rest();
        let len = rest.find(|c: char| !(c.is_ascii_alphanumeric() || matches!(c, '-' | '+' | '.' | '_'))).unwrap_or(rest.len());
        let token = &rest[..len];
        self.at += len;
        if let Ok(i) = ron::from_str::<i64>(token) {
            return Ok(i.into());
        }
        match ron::from_str::<f64>(token) {
            Ok(x) if x.is_finite() => Ok(x.into()),
            Ok(_) => Err(RonError::NotFinite(token.to_string())),
            Err(_) => Err(RonError::NotRon),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{is_stop_rule, override_value, ron_value};
    use serde_json::json;

    #[test]
    fn ron_values_read_as_the_json_tree_holds_them() {
        let null = serde_json::Value::Null;
        let cases = [
            (r#"Some("x")"#, json!("x")),
            ("None", json!(null)),
            ("Some(3)", json!(3)),
            ("Some((min_time: 3.5, tolerances: [(\"w\", 0.04)],))", json!({"min_time": 3.5, "tolerances": [["w", 0.04]]})),
            ("Clamp", json!("Clamp")),
            ("Viscous(viscosity: 2e10)", json!({"Viscous": {"viscosity": 2e10}})),
            ("Lattice((spacing: 0.03))", json!({"Lattice": {"spacing": 0.03}})),
            ("(1, -2.5, 3)", json!([1, -2.5, 3])),
            ("{\"a\": Some(true)}", json!({"a": true})),
            ("()", json!(null)),
        ];
        for (text, want) in cases {
            assert_eq!(ron_value(text, &null), Ok(Some(want)), "{text}");
        }
        // Not RON: read as a plain string by the caller.
        for text in ["a b", "../fit.json", "x.json", "Some(\"x\"", "(a: 1", "2024-run", "a,b"] {
            assert_eq!(ron_value(text, &null), Ok(None), "{text}");
        }
        // A named struct where the field holds a struct (its name is dropped), and a
        // one-element tuple where it holds a list.
        assert_eq!(ron_value("Steady(min_time: 1)", &json!({"min_time": 0, "x": 1})), Ok(Some(json!({"min_time": 1}))));
        assert_eq!(ron_value("(5)", &json!([1])), Ok(Some(json!([5]))));
        assert_eq!(ron_value("(5)", &null), Ok(Some(json!(5))));
        // Numbers that are not finite are refused, not read as strings.
        for text in ["Some(1e400)", "[1, inf]", "(a: NaN)"] {
            assert!(ron_value(text, &null).unwrap_err().contains("not a finite number"), "{text}");
        }
    }

    #[test]
    fn override_values_are_json_then_numbers_then_ron_then_strings() {
        let null = serde_json::Value::Null;
        assert_eq!(override_value("[1, 2]", &null), Ok(json!([1, 2])));
        assert_eq!(override_value("\"None\"", &null), Ok(json!("None")));
        assert_eq!(override_value(r#"Some("fit.json")"#, &null), Ok(json!("fit.json")));
        assert_eq!(override_value("foo", &null), Ok(json!("foo")));
        assert_eq!(override_value("foo bar", &null), Ok(json!("foo bar")));
        assert!(override_value("inf", &null).unwrap_err().contains("not a finite number"));
    }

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
