//! The JSON design a model returns, and its tolerant-then-strict extraction.
//!
//! Schema (documented for the model in `prompts/penalty-design.md`):
//!
//! ```json
//! {"voltage_penalty": {"formula": "<formula in v>", "rationale": "<why>"},
//!  "branch_penalty":  {"formula": "<formula in s>", "rationale": "<why>"}}
//! ```
//!
//! Tolerant where models are sloppy: prose before and after, a ```json fence, trailing
//! commas, other JSON objects in the prose (the last object with a penalty field wins).
//! Strict after: a missing `voltage_penalty`, `branch_penalty` or `formula`, or a value of
//! the wrong type, is an error that names the field. `rationale` may be left out (it is
//! then empty); extra fields are ignored.

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use super::PenaltyError;

/// One penalty function as the model wrote it.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct PenaltySpec {
    /// The formula in the penalty language (`v` in pu, or `s` in MVA).
    pub formula: String,
    /// The model's explanation (kept for the dialogue and the reports).
    pub rationale: String,
}

/// The two penalty functions of one design: `β_V C_V(V)` and `β_brch C_brch(S)` of eq. (24).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct PenaltyDesign {
    pub voltage_penalty: PenaltySpec,
    pub branch_penalty: PenaltySpec,
}

const FIELDS: [&str; 2] = ["voltage_penalty", "branch_penalty"];
/// Bounds the work on an adversarial answer full of braces.
const MAX_CANDIDATES: usize = 256;

/// Extracts a design from a model's answer: tolerant in finding the JSON object, strict in
/// checking it.
pub fn extract_design(answer: &str) -> Result<PenaltyDesign, PenaltyError> {
    let mut first_bad: Option<PenaltyError> = None;
    let mut chosen: Option<Map<String, Value>> = None;
    let mut any_object: Option<Map<String, Value>> = None;
    let bytes = answer.as_bytes();
    let mut start = 0;
    let mut attempts = 0;
    while let Some(off) = answer.get(start..).and_then(|s| s.find('{')) {
        let open = start + off;
        attempts += 1;
        if attempts > MAX_CANDIDATES {
            break;
        }
        let Some(close) = matching_brace(bytes, open) else {
            start = open + 1;
            continue;
        };
        let text = tidied_json(&answer[open..=close]);
        match serde_json::from_str::<Value>(&text) {
            Ok(Value::Object(map)) => {
                if FIELDS.iter().any(|f| map.contains_key(*f)) {
                    chosen = Some(map);
                } else if any_object.is_none() {
                    any_object = Some(map);
                }
                start = close + 1;
            }
            Ok(_) => start = close + 1,
            Err(e) => {
                if first_bad.is_none() {
                    first_bad = Some(bad_json(answer, open, &e));
                }
                // An inner object may still be the design (prose braces around it).
                start = open + 1;
            }
        }
    }
    let map = match (chosen, any_object, first_bad) {
        (Some(m), _, _) => m,
        (None, _, Some(e)) => return Err(e),
        (None, Some(m), None) => m,
        (None, None, None) => {
            return Err(PenaltyError::NoJson {
                detail: "there is no balanced `{ ... }` in it".into(),
            })
        }
    };
    Ok(PenaltyDesign {
        voltage_penalty: spec(&map, FIELDS[0])?,
        branch_penalty: spec(&map, FIELDS[1])?,
    })
}

fn spec(map: &Map<String, Value>, field: &str) -> Result<PenaltySpec, PenaltyError> {
    let value = map
        .get(field)
        .ok_or_else(|| PenaltyError::MissingField { path: field.into() })?;
    let obj = value.as_object().ok_or_else(|| PenaltyError::WrongType {
        path: field.into(),
        expected: "an object {\"formula\": \"...\", \"rationale\": \"...\"}",
        found: type_name(value),
    })?;
    let string = |key: &str, required: bool| -> Result<String, PenaltyError> {
        let path = format!("{field}.{key}");
        match obj.get(key) {
            None if required => Err(PenaltyError::MissingField { path }),
            None | Some(Value::Null) if !required => Ok(String::new()),
            Some(Value::String(s)) => Ok(s.clone()),
            Some(v) => Err(PenaltyError::WrongType {
                path,
                expected: "a string",
                found: type_name(v),
            }),
            None => Err(PenaltyError::MissingField { path }),
        }
    };
    Ok(PenaltySpec {
        formula: string("formula", true)?,
        rationale: string("rationale", false)?,
    })
}

fn type_name(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

/// The index of the `}` that closes the `{` at `open`, skipping braces inside JSON strings.
fn matching_brace(bytes: &[u8], open: usize) -> Option<usize> {
    let mut depth = 0usize;
    let mut in_string = false;
    let mut escaped = false;
    for (i, &b) in bytes.iter().enumerate().skip(open) {
        if in_string {
            match (escaped, b) {
                (true, _) => escaped = false,
                (false, b'\\') => escaped = true,
                (false, b'"') => in_string = false,
                _ => {}
            }
            continue;
        }
        match b {
            b'"' => in_string = true,
            b'{' => depth += 1,
            b'}' => {
                depth -= 1;
                if depth == 0 {
                    return Some(i);
                }
            }
            _ => {}
        }
    }
    None
}

/// Replaces each comma that is followed (after white space) by `}` or `]` with a space,
/// outside strings, and each raw control character (a newline, a tab) inside a string
/// with a space: JSON forbids them there, and small models (and grammars built from a
/// schema) write them. Positions are kept, so serde_json's line and column still point
/// into the answer.
fn tidied_json(text: &str) -> String {
    let bytes = text.as_bytes();
    let mut out = bytes.to_vec();
    let mut in_string = false;
    let mut escaped = false;
    for (i, &b) in bytes.iter().enumerate() {
        if in_string {
            match (escaped, b) {
                (true, _) => escaped = false,
                (false, b'\\') => escaped = true,
                (false, b'"') => in_string = false,
                (false, c) if c < 0x20 => out[i] = b' ',
                _ => {}
            }
            continue;
        }
        if b == b'"' {
            in_string = true;
        } else if b == b',' {
            let next = bytes[i + 1..].iter().find(|c| !c.is_ascii_whitespace());
            if matches!(next, Some(b'}' | b']')) {
                out[i] = b' ';
            }
        }
    }
    // Only ASCII commas and control characters were replaced by ASCII spaces: still
    // valid UTF-8.
    String::from_utf8(out).unwrap_or_else(|_| text.to_string())
}

/// A serde_json error at a position inside the candidate starting at `open`, as a line
/// and column of the whole answer.
fn bad_json(answer: &str, open: usize, e: &serde_json::Error) -> PenaltyError {
    let before = &answer[..open];
    let lines_before = before.matches('\n').count();
    let col_offset = before.rsplit('\n').next().map_or(0, |l| l.chars().count());
    let line = lines_before + e.line();
    let column = if e.line() == 1 {
        col_offset + e.column()
    } else {
        e.column()
    };
    let detail = e.to_string();
    // serde_json appends " at line L column C" (relative to the candidate): drop it.
    let detail = detail
        .split(" at line ")
        .next()
        .unwrap_or(&detail)
        .to_string();
    PenaltyError::BadJson {
        line,
        column,
        detail,
    }
}

/// The JSON schema of a design, for servers that constrain their output to a schema
/// (OpenAI's `response_format: {"type": "json_schema"}` and its relatives). It allows what
/// [`extract_design`] reads and nothing more: both penalties, each with a `formula` and a
/// `rationale` string (`strict` mode wants every property required and no others).
pub fn design_json_schema() -> Value {
    let spec = |what: &str| {
        serde_json::json!({
            "type": "object",
            "properties": {
                "formula": {"type": "string", "description": what},
                "rationale": {"type": "string"},
            },
            "required": ["formula", "rationale"],
            "additionalProperties": false,
        })
    };
    serde_json::json!({
        "type": "object",
        "properties": {
            FIELDS[0]: spec("the voltage penalty, a formula in v (pu), v_min and v_max"),
            FIELDS[1]: spec("the branch penalty, a formula in s (MVA) and s_max"),
        },
        "required": FIELDS,
        "additionalProperties": false,
    })
}

/// The default voltage penalty `β_V C_V(v)`: quadratic outside `[v_min, v_max]`.
pub const DEFAULT_VOLTAGE_FORMULA: &str = "1000*(max(0, v_min - v)^2 + max(0, v - v_max)^2)";
/// The default branch penalty `β_brch C_brch(s)`: quadratic above `s_max`.
pub const DEFAULT_BRANCH_FORMULA: &str = "max(0, s - s_max)^2";

/// The default L2 design (zero inside the limits, quadratic outside). It passes
/// `penalty::verify` on any usable limits (a unit test checks it on the defaults).
pub fn default_design() -> PenaltyDesign {
    PenaltyDesign {
        voltage_penalty: PenaltySpec {
            formula: DEFAULT_VOLTAGE_FORMULA.into(),
            rationale: "rl2 default: zero inside [v_min, v_max], quadratic in the violation".into(),
        },
        branch_penalty: PenaltySpec {
            formula: DEFAULT_BRANCH_FORMULA.into(),
            rationale: "rl2 default: zero up to s_max, quadratic in the overload".into(),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"{"voltage_penalty": {"formula": "abs(v - 1)", "rationale": "L1"},
        "branch_penalty": {"formula": "max(0, s - s_max)", "rationale": "hinge"}}"#;

    #[test]
    fn plain_fenced_and_sloppy_answers_give_the_same_design() {
        let plain = extract_design(GOOD).unwrap();
        assert_eq!(plain.voltage_penalty.formula, "abs(v - 1)");
        assert_eq!(plain.branch_penalty.rationale, "hinge");
        let fenced =
            format!("Here is my design {{with care}}:\n```json\n{GOOD}\n```\nHope it helps.");
        assert_eq!(extract_design(&fenced).unwrap(), plain);
        let trailing = GOOD
            .replace("\"L1\"}", "\"L1\",}")
            .replace("\"hinge\"}}", "\"hinge\"},\n}");
        assert_ne!(trailing, GOOD);
        assert_eq!(extract_design(&trailing).unwrap(), plain);
        let raw_newline = GOOD.replace("\"hinge\"", "\"hin\nge\"");
        let d = extract_design(&raw_newline).unwrap();
        assert_eq!(d.branch_penalty.rationale, "hin ge");
        let braces_in_strings = GOOD.replace("\"L1\"", "\"a set {v} } of volts\"");
        assert_eq!(
            extract_design(&braces_in_strings)
                .unwrap()
                .voltage_penalty
                .rationale,
            "a set {v} } of volts"
        );
    }

    #[test]
    fn the_last_object_with_a_penalty_field_wins() {
        let old = GOOD.replace("abs(v - 1)", "old");
        let answer = format!("Previous: {old}\nNew: {GOOD}");
        assert_eq!(
            extract_design(&answer).unwrap().voltage_penalty.formula,
            "abs(v - 1)"
        );
    }

    #[test]
    fn strict_after_extraction_names_the_field() {
        let e = extract_design(r#"{"voltage_penalty": {"formula": "v"}}"#).unwrap_err();
        assert_eq!(
            e,
            PenaltyError::MissingField {
                path: "branch_penalty".into()
            }
        );
        let e = extract_design(r#"{"voltage_penalty": {"rationale": "x"}, "branch_penalty": {}}"#)
            .unwrap_err();
        assert_eq!(
            e,
            PenaltyError::MissingField {
                path: "voltage_penalty.formula".into()
            }
        );
        let e = extract_design(r#"{"voltage_penalty": "v", "branch_penalty": {}}"#).unwrap_err();
        assert!(
            matches!(e, PenaltyError::WrongType { ref path, found: "a string", .. } if path == "voltage_penalty")
        );
        let e = extract_design(r#"{"voltage_penalty": {"formula": 3}, "branch_penalty": {}}"#)
            .unwrap_err();
        assert!(
            matches!(e, PenaltyError::WrongType { ref path, found: "a number", .. } if path == "voltage_penalty.formula")
        );
        assert!(e.to_string().contains("voltage_penalty.formula"));
        // rationale is optional
        let d = extract_design(
            r#"{"voltage_penalty": {"formula": "v"}, "branch_penalty": {"formula": "s"}}"#,
        )
        .unwrap();
        assert_eq!(d.branch_penalty.rationale, "");
    }

    #[test]
    fn answers_without_json_say_so() {
        assert!(matches!(
            extract_design("I cannot help with that."),
            Err(PenaltyError::NoJson { .. })
        ));
        assert!(matches!(
            extract_design("{{{{"),
            Err(PenaltyError::NoJson { .. })
        ));
        let e =
            extract_design("text\n{\"voltage_penalty\": {\"formula\": \"v\" \"x\"}}").unwrap_err();
        match e {
            PenaltyError::BadJson { line, .. } => assert_eq!(line, 2),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn the_schema_requires_what_extraction_reads() {
        let schema = design_json_schema();
        assert_eq!(schema["required"], serde_json::json!(FIELDS));
        let v = &schema["properties"]["voltage_penalty"];
        assert_eq!(v["required"], serde_json::json!(["formula", "rationale"]));
        assert_eq!(v["additionalProperties"], false);
    }

    #[test]
    fn default_design_passes_verification() {
        for limits in [
            crate::penalty::Limits::new(0.95, 1.05, 5.0),
            crate::penalty::Limits::new(0.9, 1.1, 1.0),
            crate::penalty::Limits::new(0.97, 1.03, 20.0),
        ] {
            let r = crate::penalty::verify(&default_design(), &limits);
            assert!(r.passed, "{r}");
        }
    }

    #[test]
    fn default_design_values() {
        let limits = crate::penalty::Limits::new(0.95, 1.05, 5.0);
        let c = crate::penalty::CompiledDesign::compile(&default_design(), &limits).unwrap();
        assert_eq!(c.voltage.eval(1.0), 0.0);
        assert!((c.voltage.eval(0.93) - 1000.0 * 0.02f64.powi(2)).abs() < 1e-9);
        assert!((c.voltage.eval(1.06) - 1000.0 * 0.01f64.powi(2)).abs() < 1e-9);
        assert_eq!(c.branch.eval(4.0), 0.0);
        assert!((c.branch.eval(6.5) - 2.25).abs() < 1e-12);
    }
}
