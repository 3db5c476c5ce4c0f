//! Result files of a run: atomic writes, the run directory layout, and what counts as
//! a finished round.
//!
//! ```text
//! results/<run-id>/
//!   run.json            the command, scenario, seeds, designer and model, rl2 version
//!   dialogue.jsonl      every message of the dialogue, one `DialogueLine` per line
//!   round-01/
//!     design.json       the verified penalty design of the round
//!     train/            the training log and the policy checkpoint
//!     test.json         the typical-day test (and the validation days)
//!     round.json        written last: the round's record; its presence marks the round done
//!   summary.md          the table of rounds, the best round, the penalty figure
//!   penalties.svg
//! ```

use std::fs;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::RefineError;

/// Writes `bytes` to `path` atomically (see [`crate::atomic`]), naming the file on failure.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), RefineError> {
    crate::atomic::write_file(path, bytes).map_err(|source| RefineError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Pretty JSON with a trailing newline, written atomically.
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<(), RefineError> {
    let mut text = serde_json::to_string_pretty(value).map_err(|e| RefineError::Json {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    text.push('\n');
    write_atomic(path, text.as_bytes())
}

/// Reads and parses a JSON file, naming the file on failure.
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, RefineError> {
    let text = fs::read_to_string(path).map_err(|source| RefineError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|e| RefineError::Json {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// The layout of one run's directory.
#[derive(Clone, Debug)]
pub struct RunDir {
    pub root: PathBuf,
}

impl RunDir {
    pub fn new(root: impl Into<PathBuf>) -> Self {
        RunDir { root: root.into() }
    }
    pub fn run_json(&self) -> PathBuf {
        self.root.join("run.json")
    }
    pub fn dialogue(&self) -> PathBuf {
        self.root.join("dialogue.jsonl")
    }
    pub fn summary_md(&self) -> PathBuf {
        self.root.join("summary.md")
    }
    pub fn penalties_svg(&self) -> PathBuf {
        self.root.join("penalties.svg")
    }
    /// `round-01`, `round-02`, ...: two digits keep a directory listing in round order.
    pub fn round(&self, k: usize) -> PathBuf {
        self.root.join(format!("round-{k:02}"))
    }
    pub fn round_record(&self, k: usize) -> PathBuf {
        self.round(k).join("round.json")
    }
    pub fn design(&self, k: usize) -> PathBuf {
        self.round(k).join("design.json")
    }
    pub fn test(&self, k: usize) -> PathBuf {
        self.round(k).join("test.json")
    }
    pub fn train_dir(&self, k: usize) -> PathBuf {
        self.round(k).join("train")
    }
    /// A round is finished when its record exists: it is the last file a round writes.
    pub fn round_done(&self, k: usize) -> bool {
        self.round_record(k).is_file()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_layout_sorts_and_marks_done() {
        let dir = tempfile::tempdir().unwrap();
        let run = RunDir::new(dir.path());
        assert!(run.round(3).ends_with("round-03"));
        assert!(!run.round_done(1));
        write_atomic(&run.round_record(1), b"{}").unwrap();
        assert!(run.round_done(1));
    }
}
