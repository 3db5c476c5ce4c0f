//! Where two JSON values differ, as dotted paths with both values: how a refusal names
//! the fields of two presets of one name that differ.

use serde_json::Value;

/// How many differing fields [`summary`] names.
const MAX_FIELDS_NAMED: usize = 4;

/// The differing fields of `there` and `here`, at most [`MAX_FIELDS_NAMED`] of them and
/// a count of the rest (`sac.bc_pretrain_updates: 20000 there, 40000 here`); `None` when
/// they are equal.
pub fn summary(there: &Value, here: &Value) -> Option<String> {
    let mut fields = Vec::new();
    field_differences(there, here, "", &mut fields);
    match fields.len() {
        0 => None,
        n if n <= MAX_FIELDS_NAMED => Some(fields.join(", ")),
        n => Some(format!(
            "{}, and {} more",
            fields[..MAX_FIELDS_NAMED].join(", "),
            n - MAX_FIELDS_NAMED
        )),
    }
}

/// The dotted paths where `there` and `here` differ, each with both values, in key order.
fn field_differences(there: &Value, here: &Value, path: &str, out: &mut Vec<String>) {
    match (there, here) {
        (Value::Object(x), Value::Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            for k in keys {
                let sub = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                match (x.get(k), y.get(k)) {
                    (Some(a), Some(b)) => field_differences(a, b, &sub, out),
                    (a, b) => {
                        let show = |v: Option<&Value>| v.map_or("absent".into(), Value::to_string);
                        out.push(format!("{sub}: {} there, {} here", show(a), show(b)));
                    }
                }
            }
        }
        (a, b) if a != b => out.push(format!("{path}: {a} there, {b} here")),
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_changed_or_missing_leaf_is_named() {
        let there = serde_json::json!({"name": "c", "sac": {"bc": 20000, "gamma": 0.99},
            "stride": 2});
        let here = serde_json::json!({"name": "c", "sac": {"bc": 40000, "gamma": 0.99},
            "obs": "calendar"});
        assert_eq!(
            summary(&there, &here).unwrap(),
            r#"obs: absent there, "calendar" here, sac.bc: 20000 there, 40000 here, stride: 2 there, absent here"#
        );
        assert_eq!(summary(&there, &there), None);
        let many = serde_json::json!({"a": 1, "b": 1, "c": 1, "d": 1, "e": 1, "f": 1});
        let other = serde_json::json!({"a": 2, "b": 2, "c": 2, "d": 2, "e": 2, "f": 2});
        let s = summary(&many, &other).unwrap();
        assert!(
            s.starts_with("a: 1 there, 2 here,") && s.ends_with("d: 1 there, 2 here, and 2 more"),
            "{s}"
        );
    }
}
