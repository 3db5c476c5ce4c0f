//! The language-model side of RL2: prompt templates, the [`Designer`] trait and its
//! backends, and the self-verification loop.
//!
//! # The dialogue (Algorithm 1, lines 3–11)
//!
//! The dialogue `history` is a list of [`Message`]s: the system prompt (SP-1..SP-6,
//! [`PromptSet::system`]) once, then per round k the designer's answer (the penalty
//! design, line 5–6) and the reinforcement prompt built from the round's results
//! (RP-1..RP-5, [`PromptSet::reinforcement`], lines 10–11). A designer maps the dialogue
//! to the next answer: `answer_k ~ LLM(history)`.
//!
//! # Self-verification (Section III.D.3)
//!
//! [`design_verified`] turns an answer into a [`PenaltyDesign`]: the answer is extracted
//! (`penalty::extract_design`) and verified (`penalty::verify`); on failure the
//! verification report (`VerificationReport::feedback_text`) goes back to the designer as
//! a user message and it answers again, at most `max_attempts` times
//! ([`DEFAULT_MAX_ATTEMPTS`] = 3). Every request, answer and report goes to a
//! [`Transcript`] as it happens ([`design_round`]; the run's `dialogue.jsonl`).
//!
//! # Backends
//!
//! - [`ChatDesigner`]: any OpenAI-compatible `POST {base_url}/chat/completions` server.
//! - [`OfflineDesigner`]: deterministic and rule-based, for a machine with no endpoint;
//!   it follows the four stages of Section IV.B and says "offline designer (no language
//!   model)" in every answer.
//! - [`ReplayDesigner`]: replays the answers of a recorded `dialogue.jsonl`
//!   ([`DialogueLine`]) so a published run can be re-trained exactly.
//!
//! ## Settings of the chat backend
//!
//! Flags win over environment variables. The API key is read from the environment only
//! (`RL2_LLM_API_KEY`, else `OPENAI_API_KEY`, else `DASHSCOPE_API_KEY`), sent as
//! `Authorization: Bearer <key>`, and never printed, logged or written to a file.
//!
//! | server | `RL2_LLM_BASE_URL` | `RL2_LLM_MODEL` | key |
//! | --- | --- | --- | --- |
//! | DashScope compatible mode (the paper's qwen-max) | `https://dashscope.aliyuncs.com/compatible-mode/v1` (international: `https://dashscope-intl.aliyuncs.com/compatible-mode/v1`) | `qwen-max` | `DASHSCOPE_API_KEY` |
//! | OpenAI | `https://api.openai.com/v1` | e.g. `gpt-4o` | `OPENAI_API_KEY` |
//! | vLLM (`vllm serve MODEL`) | `http://localhost:8000/v1` | the served model name | none, or `--api-key` of the server |
//! | Ollama | `http://localhost:11434/v1` | e.g. `qwen2.5:14b` (pulled first) | none |
//! | llama.cpp `llama-server` | `http://localhost:8080/v1` | any (the server serves one model) | none, or its `--api-key` |
//!
//! Defaults follow Table I: temperature 0.8, top_p 0.8. The design's shape is requested
//! with `response_format: {"type": "json_schema", ...}`; a server that rejects the field
//! (HTTP 400, 422 or 500 whose body blames it) is asked again one step down
//! (`json_object` with the schema, `json_object`, plain text; see `format.rs`), and the
//! run stays there. 429, 5xx and timeouts are retried with exponential backoff
//! (honouring `Retry-After`). See docs/llm-backends.md for the whole table.

mod chat;
mod choice;
mod designer;
mod dialogue;
mod error;
mod format;
mod http;
mod offline;
mod prompt;
mod protocol;
mod replay;
mod template;

use std::fmt;

use serde::{Deserialize, Serialize};

pub use chat::{
    ApiKey, ChatConfig, ChatSettings, ENV_API_KEYS, ENV_BASE_URL, ENV_MODEL, ENV_RESPONSE_FORMAT,
};
pub use choice::DesignerChoice;
pub use designer::{
    design_round, design_verified, AnswerMeta, DesignRequest, Designer, RoundAsk, Transcript,
    DEFAULT_MAX_ATTEMPTS,
};
pub use dialogue::{attempt_lines, live_indices, read_dialogue, DialogueLine, LineKind};
pub use error::LlmError;
pub use format::{FormatChange, OutputFormat};
pub use http::ChatDesigner;
pub use offline::{OfflineDesigner, OFFLINE_LABEL};
pub use prompt::{
    reinforcement_placeholders, system_placeholders, PromptSet, PENALTY_DOC_FILE,
    REINFORCEMENT_FILES, SYSTEM_FILES,
};
pub use replay::ReplayDesigner;

use crate::penalty;
use penalty::PenaltyDesign;

/// Who speaks a message (serialized in lower case, as the chat protocol wants).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    System,
    #[default]
    User,
    Assistant,
}

/// One message of the dialogue.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Message {
    pub role: Role,
    pub content: String,
}

impl Message {
    pub fn system(content: impl Into<String>) -> Self {
        Message {
            role: Role::System,
            content: content.into(),
        }
    }
    pub fn user(content: impl Into<String>) -> Self {
        Message {
            role: Role::User,
            content: content.into(),
        }
    }
    pub fn assistant(content: impl Into<String>) -> Self {
        Message {
            role: Role::Assistant,
            content: content.into(),
        }
    }
}

/// What the system prompt says about the scenario (SP-2, SP-3); filled by the caller
/// from the environment's scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScenarioFacts {
    pub feeder: String,
    pub n_buses: usize,
    pub n_branches: usize,
    /// One line per device, e.g. "diesel generator at bus 18: P 0–0.8 MW, Q −0.4–0.6 MVAr".
    pub devices: String,
    pub v_min_pu: f64,
    pub v_max_pu: f64,
    pub s_max_mva: f64,
    pub dt_h: f64,
    pub steps: usize,
    pub beta_r: f64,
}

/// The test results of a round on the typical day (RP-4).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TestFigures {
    pub cost_k: f64,
    pub vvr_mean: f64,
    pub bvr_mean: f64,
    pub voltage_violations: u32,
    pub branch_violations: u32,
}

impl TestFigures {
    /// Voltage plus branch violation times: the quantity the label compares (RP-2).
    pub fn violations_total(&self) -> u32 {
        self.voltage_violations + self.branch_violations
    }
}

/// The operator's verdict on a round's functions (RP-2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Label {
    Good,
    Bad,
}

impl Label {
    /// "good" when the violation times stay within the threshold, else "bad" (RP-2).
    pub fn from_violations(violations: u32, threshold: u32) -> Self {
        if violations > threshold {
            Label::Bad
        } else {
            Label::Good
        }
    }
}

impl fmt::Display for Label {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Label::Good => "good",
            Label::Bad => "bad",
        })
    }
}

/// Everything a finished round feeds back to the designer (RP-1..RP-4).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RoundFeedback {
    pub round: usize,
    pub design: PenaltyDesign,
    pub label: Label,
    pub threshold: u32,
    pub converged_reward: f64,
    pub test: TestFigures,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roles_and_labels_serialize_in_lower_case() {
        let m = Message::assistant("x");
        assert_eq!(
            serde_json::to_string(&m).unwrap(),
            r#"{"role":"assistant","content":"x"}"#
        );
        assert_eq!(serde_json::to_string(&Label::Bad).unwrap(), r#""bad""#);
    }

    #[test]
    fn label_compares_against_the_threshold_inclusively() {
        assert_eq!(Label::from_violations(10, 10), Label::Good);
        assert_eq!(Label::from_violations(11, 10), Label::Bad);
    }
}
