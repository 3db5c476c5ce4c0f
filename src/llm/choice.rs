//! Which designer a run uses: `--designer offline|openai|replay:FILE`, or, when the flag
//! is absent, the chat backend if an endpoint is configured and the offline designer if
//! not (so `rl2 run` works on a fresh machine with no network).

use std::fmt;
use std::path::PathBuf;
use std::str::FromStr;

use super::chat::{ChatConfig, ChatSettings};
use super::designer::Designer;
use super::error::LlmError;
use super::http::ChatDesigner;
use super::offline::OfflineDesigner;
use super::replay::ReplayDesigner;

/// The designer named on the command line.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum DesignerChoice {
    Offline,
    /// An OpenAI-compatible chat server (`openai`; `chat` is accepted too).
    Chat,
    Replay(PathBuf),
}

impl FromStr for DesignerChoice {
    type Err = LlmError;

    fn from_str(s: &str) -> Result<Self, LlmError> {
        match s.trim() {
            "offline" => Ok(DesignerChoice::Offline),
            "openai" | "chat" => Ok(DesignerChoice::Chat),
            other => match other.strip_prefix("replay:") {
                Some(path) if !path.is_empty() => Ok(DesignerChoice::Replay(PathBuf::from(path))),
                _ => Err(LlmError::Config {
                    setting: "--designer".into(),
                    detail: format!(
                        "{other:?} is not a designer; use offline, openai or replay:FILE \
                         (FILE a dialogue.jsonl of an earlier run)"
                    ),
                }),
            },
        }
    }
}

impl fmt::Display for DesignerChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DesignerChoice::Offline => f.write_str("offline"),
            DesignerChoice::Chat => f.write_str("openai"),
            DesignerChoice::Replay(p) => write!(f, "replay:{}", p.display()),
        }
    }
}

impl DesignerChoice {
    /// The choice when `--designer` is not given: chat if an endpoint is configured
    /// (flag or `RL2_LLM_BASE_URL`), else offline.
    pub fn default_for(settings: &ChatSettings) -> Self {
        if ChatConfig::endpoint_configured(settings) {
            DesignerChoice::Chat
        } else {
            DesignerChoice::Offline
        }
    }

    /// Builds the designer; the chat settings resolve over the process environment.
    pub fn open(&self, settings: &ChatSettings) -> Result<Box<dyn Designer>, LlmError> {
        Ok(match self {
            DesignerChoice::Offline => Box::new(OfflineDesigner::new()),
            DesignerChoice::Chat => Box::new(ChatDesigner::new(ChatConfig::from_env(settings)?)),
            DesignerChoice::Replay(path) => Box::new(ReplayDesigner::open(path)?),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn choices_parse_and_print_back() {
        for s in ["offline", "openai", "replay:results/run-1/dialogue.jsonl"] {
            assert_eq!(s.parse::<DesignerChoice>().unwrap().to_string(), s);
        }
        assert_eq!(
            "chat".parse::<DesignerChoice>().unwrap(),
            DesignerChoice::Chat
        );
        let e = "replay:".parse::<DesignerChoice>().unwrap_err().to_string();
        assert!(e.contains("--designer") && e.contains("replay:FILE"), "{e}");
    }

    #[test]
    fn an_explicit_endpoint_selects_chat() {
        let s = ChatSettings {
            base_url: Some("http://localhost:11434/v1".into()),
            ..Default::default()
        };
        assert_eq!(DesignerChoice::default_for(&s), DesignerChoice::Chat);
    }
}
