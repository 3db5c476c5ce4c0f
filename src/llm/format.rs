//! What rl2 asks of a server's output (`response_format`), and the fallback when a
//! server rejects it.
//!
//! The steps, strongest first; a run starts at the first (or the one chosen with
//! `--llm-response-format` / `RL2_LLM_RESPONSE_FORMAT`) and moves one step down each
//! time a server rejects the field, never back up:
//!
//! | step | `response_format` sent | who documents it |
//! | --- | --- | --- |
//! | `json_schema` | `{"type": "json_schema", "json_schema": {"name": "penalty_design", "strict": true, "schema": S}}` | OpenAI, vLLM, Ollama ≥ 0.5, DashScope (some models), llama.cpp's `llama-server` |
//! | `json_object_schema` | `{"type": "json_object", "schema": S}` | llama-cpp-python's server (a grammar from S), llama.cpp's `llama-server` |
//! | `json_object` | `{"type": "json_object"}` | OpenAI (JSON mode), DashScope, Ollama, vLLM |
//! | `text` | nothing | every server |
//!
//! `S` is [`penalty::design_json_schema`](crate::penalty::design_json_schema). Whatever
//! the step, the answer goes through the same tolerant extraction and the same
//! verification: a schema only makes a parsable answer more likely.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use super::error::LlmError;
use crate::penalty::design_json_schema;

/// One step of the `response_format` ladder.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OutputFormat {
    JsonSchema,
    JsonObjectSchema,
    JsonObject,
    Text,
}

impl OutputFormat {
    pub const ALL: [OutputFormat; 4] = [
        OutputFormat::JsonSchema,
        OutputFormat::JsonObjectSchema,
        OutputFormat::JsonObject,
        OutputFormat::Text,
    ];

    pub fn name(self) -> &'static str {
        match self {
            OutputFormat::JsonSchema => "json_schema",
            OutputFormat::JsonObjectSchema => "json_object_schema",
            OutputFormat::JsonObject => "json_object",
            OutputFormat::Text => "text",
        }
    }

    /// The `response_format` field of a request, or none for plain text.
    pub fn response_format(self) -> Option<Value> {
        match self {
            OutputFormat::JsonSchema => Some(json!({
                "type": "json_schema",
                "json_schema": {
                    "name": "penalty_design",
                    "strict": true,
                    "schema": design_json_schema(),
                },
            })),
            OutputFormat::JsonObjectSchema => Some(json!({
                "type": "json_object",
                "schema": design_json_schema(),
            })),
            OutputFormat::JsonObject => Some(json!({"type": "json_object"})),
            OutputFormat::Text => None,
        }
    }

    /// The step after this one when a server rejects it.
    pub fn fallback(self) -> Option<OutputFormat> {
        match self {
            OutputFormat::JsonSchema => Some(OutputFormat::JsonObjectSchema),
            OutputFormat::JsonObjectSchema => Some(OutputFormat::JsonObject),
            OutputFormat::JsonObject => Some(OutputFormat::Text),
            OutputFormat::Text => None,
        }
    }
}

impl fmt::Display for OutputFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for OutputFormat {
    type Err = LlmError;

    fn from_str(s: &str) -> Result<Self, LlmError> {
        let s = s.trim();
        OutputFormat::ALL
            .into_iter()
            .find(|f| f.name() == s)
            .ok_or_else(|| LlmError::Config {
                setting: "--llm-response-format / RL2_LLM_RESPONSE_FORMAT".into(),
                detail: format!(
                    "{s:?} is not a response format; use json_schema, json_object_schema, \
                     json_object or text"
                ),
            })
    }
}

/// One step down the ladder, as `run.json` and the log record it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FormatChange {
    pub from: OutputFormat,
    /// `text` when nothing is left to try.
    pub to: OutputFormat,
    /// The HTTP status of the rejection.
    pub status: u16,
    /// The start of the server's body (redacted).
    pub server_said: String,
    /// The endpoint that rejected it.
    pub url: String,
}

impl fmt::Display for FormatChange {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} rejected response_format {} (HTTP {}: {}); asking with {} from now on",
            self.url, self.from, self.status, self.server_said, self.to
        )
    }
}

/// Whether a rejection body (lower case) blames the `response_format` field: it names
/// the field, one of its types, or the schema or grammar built from it. A rejection that
/// names none of these is the server's own error, not a reason to step down.
pub(crate) fn blames_response_format(lower_body: &str) -> bool {
    [
        "response_format",
        "json_schema",
        "json_object",
        "schema",
        "grammar",
    ]
    .iter()
    .any(|w| lower_body.contains(w))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ladder_goes_down_to_text_and_names_parse_back() {
        let mut f = OutputFormat::JsonSchema;
        let mut seen = vec![f];
        while let Some(next) = f.fallback() {
            assert!(next > f);
            f = next;
            seen.push(f);
        }
        assert_eq!(seen, OutputFormat::ALL);
        for f in OutputFormat::ALL {
            assert_eq!(f.name().parse::<OutputFormat>().unwrap(), f);
        }
        assert!("json".parse::<OutputFormat>().is_err());
    }

    #[test]
    fn response_formats_carry_the_design_schema() {
        let s = OutputFormat::JsonSchema.response_format().unwrap();
        assert_eq!(s["type"], "json_schema");
        assert_eq!(s["json_schema"]["schema"], design_json_schema());
        let o = OutputFormat::JsonObjectSchema.response_format().unwrap();
        assert_eq!(
            (o["type"].as_str(), &o["schema"]),
            (Some("json_object"), &design_json_schema())
        );
        assert_eq!(OutputFormat::Text.response_format(), None);
    }
}
