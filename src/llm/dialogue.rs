//! The `dialogue.jsonl` line format: one JSON object per line,
//! `{"round":k,"attempt":a,"role":"system|user|assistant","content":"..."}`.
//!
//! `round` is the RL2 round the message belongs to (the writer's numbering); `attempt`
//! numbers the designer's answers within a round (1, 2, ... for each answer and the
//! verification report that follows it) and is 0 for messages of no attempt (the system
//! prompt, the reinforcement prompt). The reader also accepts lines that are a bare
//! [`Message`] (`{"role":..,"content":..}`): their round and attempt read as 0.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::error::LlmError;
use super::{Message, Role};

/// One line of `dialogue.jsonl`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DialogueLine {
    pub round: usize,
    pub attempt: usize,
    pub role: Role,
    pub content: String,
}

impl DialogueLine {
    /// The line as written to the file, without the newline (JSON escapes every newline
    /// inside `content`, so one message is always one line).
    pub fn to_json(&self) -> String {
        // Serializing plain strings and integers cannot fail.
        serde_json::to_string(self).expect("DialogueLine serializes")
    }

    pub fn message(&self) -> Message {
        Message {
            role: self.role,
            content: self.content.clone(),
        }
    }
}

/// Numbers the messages that [`design_verified`](super::design_verified) appended in one
/// round: each assistant answer opens the next attempt, and the user message after it
/// (its verification report) belongs to the same attempt. System messages get attempt 0.
pub fn attempt_lines(round: usize, messages: &[Message]) -> Vec<DialogueLine> {
    let mut attempt = 0;
    messages
        .iter()
        .map(|m| {
            if m.role == Role::Assistant {
                attempt += 1;
            }
            DialogueLine {
                round,
                attempt: if m.role == Role::System { 0 } else { attempt },
                role: m.role,
                content: m.content.clone(),
            }
        })
        .collect()
}

/// A line as read, remembering whether it carried a round number.
#[derive(Deserialize)]
struct RawLine {
    round: Option<usize>,
    attempt: Option<usize>,
    role: Role,
    content: String,
}

/// Reads a dialogue file; for each line, whether it named its round.
pub(crate) fn read_lines(path: &Path) -> Result<Vec<(bool, DialogueLine)>, LlmError> {
    let text = std::fs::read_to_string(path).map_err(|e| LlmError::DialogueRead {
        path: path.to_path_buf(),
        line: 0,
        detail: e.to_string(),
    })?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let raw: RawLine = serde_json::from_str(line).map_err(|e| LlmError::DialogueRead {
            path: path.to_path_buf(),
            line: i + 1,
            detail: format!(
                "{e} (expected {{\"round\":k,\"attempt\":a,\"role\":\"assistant\",\"content\":\"...\"}})"
            ),
        })?;
        out.push((
            raw.round.is_some(),
            DialogueLine {
                round: raw.round.unwrap_or(0),
                attempt: raw.attempt.unwrap_or(0),
                role: raw.role,
                content: raw.content,
            },
        ));
    }
    Ok(out)
}

/// Reads a `dialogue.jsonl` file (round and attempt read as 0 where a line has none).
pub fn read_dialogue(path: &Path) -> Result<Vec<DialogueLine>, LlmError> {
    Ok(read_lines(path)?.into_iter().map(|(_, l)| l).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn attempts_are_numbered_by_answers() {
        let msgs = [
            Message::assistant("a1"),
            Message::user("report 1"),
            Message::assistant("a2"),
        ];
        let lines = attempt_lines(3, &msgs);
        let attempts: Vec<usize> = lines.iter().map(|l| l.attempt).collect();
        assert_eq!(attempts, [1, 1, 2]);
        assert!(lines.iter().all(|l| l.round == 3));
    }

    #[test]
    fn a_line_round_trips_on_one_line() {
        let l = DialogueLine {
            round: 1,
            attempt: 2,
            role: Role::Assistant,
            content: "two\nlines".into(),
        };
        let s = l.to_json();
        assert!(!s.contains('\n'));
        assert_eq!(serde_json::from_str::<DialogueLine>(&s).unwrap(), l);
    }

    #[test]
    fn bare_messages_and_bad_lines() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.jsonl");
        std::fs::write(&p, "{\"role\":\"user\",\"content\":\"hi\"}\n\n{\"round\":2,\"role\":\"assistant\",\"content\":\"x\"}\n").unwrap();
        let lines = read_lines(&p).unwrap();
        assert_eq!(lines.len(), 2);
        assert!(!lines[0].0 && lines[1].0);
        assert_eq!(lines[1].1.round, 2);
        std::fs::write(&p, "{\"role\":\"user\",\"content\":\"hi\"}\nnot json\n").unwrap();
        let e = read_dialogue(&p).unwrap_err().to_string();
        assert!(e.contains("d.jsonl:2:"), "{e}");
    }
}
