//! The run's `dialogue.jsonl` as the designer loop's [`Transcript`], and the dialogue read
//! back when a run resumes.
//!
//! Each line is appended whole with one `write` on a file opened for appending, then
//! synced, before the loop goes on: a model's answer is on disk before it is verified,
//! and nothing already written is ever rewritten. (Rewriting the whole file atomically
//! per line would also be safe, but it grows with the square of the dialogue, whose
//! request lines repeat every message, and a bug in it could lose the evidence it is
//! there to keep.) A crash can at worst cut the last line short; the reader ignores
//! such a line.
//!
//! On resume the dialogue sent to the designer is the file's live messages of the
//! finished rounds; when the file also holds lines of the round being resumed (a round
//! whose attempts all failed, an interrupted training) a `resume` marker is appended, so
//! those lines stay for the record and are not sent again.

use std::fs::OpenOptions;
use std::io::Write;
use std::path::PathBuf;

use crate::llm::{self, DialogueLine, FormatChange, LineKind, LlmError, Message, Transcript};

use super::persist::{write_json, RunDir};
use super::record::RunRecord;
use super::RefineError;

/// Appends to a run's `dialogue.jsonl`, and records steps down the response-format
/// ladder in its `run.json` and the log.
pub struct DialogueFile {
    path: PathBuf,
    run_json: PathBuf,
    record: RunRecord,
    progress: bool,
}

impl DialogueFile {
    /// Opens the dialogue of the run in `dir` for round `first`; returns the messages the
    /// designer is to see (empty for a new run).
    pub fn open(
        dir: &RunDir,
        first: usize,
        record: RunRecord,
        progress: bool,
    ) -> Result<(Self, Vec<Message>), RefineError> {
        let mut file = DialogueFile {
            path: dir.dialogue(),
            run_json: dir.run_json(),
            record,
            progress,
        };
        if !file.path.is_file() {
            return Ok((file, Vec::new()));
        }
        let lines = llm::read_dialogue(&file.path)?;
        let live: Vec<Message> = llm::live_indices(&lines)
            .into_iter()
            .map(|i| &lines[i])
            .filter(|l| l.round < first)
            .map(DialogueLine::message_of)
            .collect();
        let set_aside = lines
            .iter()
            .filter(|l| l.round >= first && l.kind != LineKind::Resume)
            .count();
        if set_aside > 0 {
            file.append(&DialogueLine::note(
                first,
                0,
                LineKind::Resume,
                format!(
                    "run resumed: round {first} is asked again from its start; the {set_aside} \
                     line(s) of round {first} and later above stay for the record and are not \
                     sent again"
                ),
            ))?;
        }
        Ok((file, live))
    }

    pub fn path(&self) -> &PathBuf {
        &self.path
    }

    /// Appends one line: one write of the whole line and its newline, then a sync.
    pub fn append(&mut self, line: &DialogueLine) -> Result<(), RefineError> {
        let mut text = line.to_json();
        text.push('\n');
        let io = |source| RefineError::Io {
            path: self.path.clone(),
            source,
        };
        let mut f = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&self.path)
            .map_err(io)?;
        f.write_all(text.as_bytes()).map_err(io)?;
        f.sync_data().map_err(io)
    }
}

impl Transcript for DialogueFile {
    fn record(&mut self, line: DialogueLine) -> Result<(), LlmError> {
        self.append(&line).map_err(|e| LlmError::DialogueWrite {
            path: self.path.clone(),
            detail: e.to_string(),
        })
    }

    fn format_changed(&mut self, change: &FormatChange) -> Result<(), LlmError> {
        if self.progress {
            eprintln!("designer: {change}");
        }
        self.record.structured_output.push(change.clone());
        write_json(&self.run_json, &self.record).map_err(|e| LlmError::DialogueWrite {
            path: self.run_json.clone(),
            detail: e.to_string(),
        })
    }
}
