//! The `dialogue.jsonl` line format: one JSON object per line, appended as things happen.
//!
//! ```text
//! {"round":1,"attempt":0,"role":"system","content":"<system prompt>"}
//! {"round":1,"attempt":1,"kind":"request","role":"user","content":"request 1 of round 1 ...","designer":"...","messages":[...]}
//! {"round":1,"attempt":1,"role":"assistant","content":"<raw answer>","designer":"...","response_format":"json_schema","design":{...}}
//! {"round":1,"attempt":1,"role":"user","content":"<verification report sent back>","passed":false}
//! {"round":1,"attempt":2,"kind":"verified","role":"user","content":"...","passed":true}
//! {"round":1,"attempt":2,"role":"user","content":"<reinforcement prompt of round 1>"}
//! ```
//!
//! `round` is the RL2 round; `attempt` numbers the designer's answers within a round (the
//! request, the answer and its report share one) and is 0 for the system prompt. Lines
//! without a `kind` are the messages of the dialogue the designer sees (`message`); the
//! other kinds are the record around them: `request` (what was sent, all of it, never a
//! key), `verified`, `error` (the designer failed: HTTP, timeout, ...), `format_change`
//! (a step down the `response_format` ladder) and `resume` (a resumed run asks the round
//! again from here: the lines of that round and later above the marker stay in the file
//! but are not sent again). An answer line names who answered (`designer`: backend,
//! model and endpoint, so a change of model between a run and its resume shows) and
//! carries the design it parsed to, or why it did not parse (`parse_error`).
//!
//! The reader also accepts lines that are a bare [`Message`] (`{"role":..,"content":..}`):
//! their round and attempt read as 0. A last line cut short by a crash (no newline, not
//! JSON) is ignored: every line is written whole with one append, so nothing before it
//! can be torn.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::error::LlmError;
use super::{Message, Role};
use crate::penalty::PenaltyDesign;

/// What a line of `dialogue.jsonl` records.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LineKind {
    /// A message of the dialogue the designer sees.
    #[default]
    Message,
    Request,
    Verified,
    Error,
    FormatChange,
    Resume,
}

impl LineKind {
    fn is_message(&self) -> bool {
        *self == LineKind::Message
    }
}

/// One line of `dialogue.jsonl`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DialogueLine {
    #[serde(default)]
    pub round: usize,
    #[serde(default)]
    pub attempt: usize,
    #[serde(default, skip_serializing_if = "LineKind::is_message")]
    pub kind: LineKind,
    pub role: Role,
    pub content: String,
    /// Who was asked or answered: backend, model and endpoint.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub designer: Option<String>,
    /// The `response_format` step of the request that got this answer.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub response_format: Option<String>,
    /// The model the server says answered (its `model` field), where it says one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub served_model: Option<String>,
    /// The design the answer parsed to.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub design: Option<PenaltyDesign>,
    /// Why the answer did not parse as a design.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub parse_error: Option<String>,
    /// On a report or `verified` line: whether the attempt passed verification.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub passed: Option<bool>,
    /// On a `request` line: every message sent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub messages: Option<Vec<Message>>,
}

impl DialogueLine {
    /// A message line of the dialogue.
    pub fn message(round: usize, attempt: usize, m: Message) -> Self {
        DialogueLine {
            round,
            attempt,
            role: m.role,
            content: m.content,
            ..Default::default()
        }
    }

    /// A record line of rl2's own (`kind` other than `message`).
    pub fn note(round: usize, attempt: usize, kind: LineKind, content: impl Into<String>) -> Self {
        DialogueLine {
            round,
            attempt,
            kind,
            role: Role::User,
            content: content.into(),
            ..Default::default()
        }
    }

    /// The line as written to the file, without the newline (JSON escapes every newline
    /// inside `content`, so one line is always one line).
    pub fn to_json(&self) -> String {
        // Strings, integers, booleans and a design of strings: serializing cannot fail.
        serde_json::to_string(self).expect("DialogueLine serializes")
    }

    pub fn message_of(&self) -> Message {
        Message {
            role: self.role,
            content: self.content.clone(),
        }
    }
}

/// Numbers the messages of one round: each assistant answer opens the next attempt, and
/// the user message after it (its verification report) belongs to the same attempt.
/// System messages get attempt 0.
pub fn attempt_lines(round: usize, messages: &[Message]) -> Vec<DialogueLine> {
    let mut attempt = 0;
    messages
        .iter()
        .map(|m| {
            if m.role == Role::Assistant {
                attempt += 1;
            }
            let a = if m.role == Role::System { 0 } else { attempt };
            DialogueLine::message(round, a, m.clone())
        })
        .collect()
}

/// The indices of the lines that make the dialogue the designer sees: message lines,
/// without those that a later `resume` marker set aside (lines of its round and later
/// written before it).
pub fn live_indices(lines: &[DialogueLine]) -> Vec<usize> {
    let mut kept: Vec<usize> = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        match l.kind {
            LineKind::Resume => kept.retain(|&j| lines[j].round < l.round),
            LineKind::Message => kept.push(i),
            _ => {}
        }
    }
    kept
}

/// Reads a dialogue file; for each line, whether it named its round.
pub(crate) fn read_lines(path: &Path) -> Result<Vec<(bool, DialogueLine)>, LlmError> {
    let text = std::fs::read_to_string(path).map_err(|e| LlmError::DialogueRead {
        path: path.to_path_buf(),
        line: 0,
        detail: e.to_string(),
    })?;
    let mut out = Vec::new();
    let total = text.lines().count();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let parsed = serde_json::from_str::<serde_json::Value>(line).and_then(|v| {
            let named = v.get("round").is_some();
            serde_json::from_value::<DialogueLine>(v).map(|l| (named, l))
        });
        let (named, l) = match parsed {
            Ok(r) => r,
            // A crash during the last append: everything before it is whole.
            Err(_) if i + 1 == total && !text.ends_with('\n') => break,
            Err(e) => {
                return Err(LlmError::DialogueRead {
                    path: path.to_path_buf(),
                    line: i + 1,
                    detail: format!(
                        "{e} (expected {{\"round\":k,\"attempt\":a,\"role\":\"assistant\",\"content\":\"...\"}})"
                    ),
                })
            }
        };
        out.push((named, l));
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
    fn a_line_round_trips_on_one_line_and_a_message_line_stays_small() {
        let mut l = DialogueLine::message(1, 2, Message::assistant("two\nlines"));
        assert_eq!(
            l.to_json(),
            r#"{"round":1,"attempt":2,"role":"assistant","content":"two\nlines"}"#
        );
        l.designer = Some("m at u".into());
        l.passed = Some(false);
        let s = l.to_json();
        assert!(!s.contains('\n'));
        assert_eq!(serde_json::from_str::<DialogueLine>(&s).unwrap(), l);
    }

    #[test]
    fn bare_messages_bad_lines_and_a_torn_last_line() {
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
        std::fs::write(
            &p,
            "{\"role\":\"user\",\"content\":\"hi\"}\n{\"round\":1,\"ro",
        )
        .unwrap();
        assert_eq!(read_dialogue(&p).unwrap().len(), 1);
    }

    #[test]
    fn a_resume_marker_sets_aside_the_unfinished_round_only() {
        let m = |r, a, c: &str| DialogueLine::message(r, a, Message::user(c));
        let lines = [
            m(1, 0, "sys"),
            m(1, 1, "r1"),
            DialogueLine::note(2, 1, LineKind::Request, "req"),
            m(2, 1, "r2 try 1"),
            DialogueLine::note(2, 0, LineKind::Resume, "resumed"),
            m(2, 1, "r2 try 2"),
        ];
        let live: Vec<&str> = live_indices(&lines)
            .into_iter()
            .map(|i| lines[i].content.as_str())
            .collect();
        assert_eq!(live, ["sys", "r1", "r2 try 2"]);
    }
}
