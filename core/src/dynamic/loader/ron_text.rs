//! Parameters of a dynamic module as the RON text its plugin parses.
//!
//! A scenario's `params` for a dynamic module arrive as a plain-data tree (`ron::Value`,
//! possibly after a `--set` round trip through JSON); [`to_ron`] prints it as RON the
//! plugin's serde types read with implicit `Some`: maps with identifier keys as structs,
//! other maps as maps, sequences as lists, and a unit inside a struct or list as `None`.

/// RON text of a plain-data tree: maps with identifier keys as structs `(field: value)`
/// (other maps as `{key: value}`), sequences as `[..]`; inside a struct or list a unit
/// (how a `None` comes back from a `--set` round trip through JSON) is written `None`, and
/// the plugin parses with implicit `Some`.
pub fn to_ron(v: &ron::Value) -> String {
    let mut s = String::new();
    write_ron(v, &mut s, true);
    s
}

fn is_ident(k: &str) -> bool {
    let mut c = k.chars();
    matches!(c.next(), Some(ch) if ch.is_ascii_alphabetic() || ch == '_') && c.all(|ch| ch.is_ascii_alphanumeric() || ch == '_')
}

fn write_ron(v: &ron::Value, out: &mut String, top: bool) {
    use ron::Value;
    match v {
        Value::Unit => out.push_str(if top { "()" } else { "None" }),
        Value::Option(None) => out.push_str("None"),
        Value::Option(Some(x)) => {
            out.push_str("Some(");
            write_ron(x, out, false);
            out.push(')');
        }
        Value::Bool(b) => out.push_str(if *b { "true" } else { "false" }),
        Value::Number(ron::Number::Integer(i)) => out.push_str(&i.to_string()),
        Value::Number(ron::Number::Float(f)) => out.push_str(&format!("{:?}", f.get())),
        Value::Char(c) => out.push_str(&ron::to_string(c).unwrap_or_else(|_| format!("{c:?}"))),
        Value::String(s) => out.push_str(&ron::to_string(s).unwrap_or_else(|_| format!("{s:?}"))),
        Value::Seq(a) => {
            out.push('[');
            for (k, x) in a.iter().enumerate() {
                if k > 0 {
                    out.push_str(", ");
                }
                write_ron(x, out, false);
            }
            out.push(']');
        }
        Value::Map(m) => {
            let as_struct = m.keys().all(|k| matches!(k, Value::String(s) if is_ident(s)));
            out.push(if as_struct { '(' } else { '{' });
            for (k, (key, x)) in m.iter().enumerate() {
                if k > 0 {
                    out.push_str(", ");
                }
                match key {
                    Value::String(s) if as_struct => out.push_str(s),
                    other => write_ron(other, out, false),
                }
                out.push_str(": ");
                write_ron(x, out, false);
            }
            out.push(if as_struct { ')' } else { '}' });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_data_trees_print_as_ron() {
        let v: ron::Value = ron::from_str(r#"(e: 7e8, n: 3, name: "a\"b", opt: None, some: Some(2.5), list: [1.5, -2], inner: (x: 1))"#).unwrap();
        let text = to_ron(&v);
        let back: ron::Value = ron::from_str(&text).unwrap();
        assert_eq!(back, v, "{text}");
        // After a `--set` round trip through JSON, None comes back as a unit.
        let json = serde_json::to_value(&v).unwrap();
        let v2: ron::Value = serde_json::from_value(json).unwrap();
        let text2 = to_ron(&v2);
        assert!(text2.contains("opt: None") && text2.contains("some: 2.5"), "{text2}");
        assert_eq!(to_ron(&ron::Value::Unit), "()");
    }
}
