//! Replays the assistant answers of a recorded dialogue, so a published run can be
//! re-trained exactly (`--designer replay:results/<run>/dialogue.jsonl`).
//!
//! When the recording names rounds, the answers are grouped by round (in ascending
//! round order, whatever the numbering starts at) and a request with `h` finished rounds
//! in its history is served from the `h`-th recorded round: a resumed run gets the
//! answers of the round it resumes at. Within a round, answers come in recorded order
//! (verification is deterministic, so the same attempts fail again). A recording of bare
//! messages is replayed in order.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::designer::{DesignRequest, Designer};
use super::dialogue::{live_indices, read_lines, DialogueLine};
use super::error::LlmError;
use super::Role;

/// A designer that answers from a recorded dialogue.
#[derive(Clone, Debug)]
pub struct ReplayDesigner {
    path: PathBuf,
    /// Answers per recorded round, in round order; one group when rounds are not recorded.
    rounds: Vec<Vec<String>>,
    /// The recorded round number of each group.
    round_numbers: Vec<usize>,
    by_round: bool,
    /// Answers already served per group.
    served: Vec<usize>,
    total_served: usize,
}

impl ReplayDesigner {
    /// Reads the recording; a file with no assistant answer is an error.
    pub fn open(path: &Path) -> Result<Self, LlmError> {
        let lines = read_lines(path)?;
        let by_round = lines.iter().any(|(named, _)| *named);
        let (_, lines): (Vec<bool>, Vec<DialogueLine>) = lines.into_iter().unzip();
        let mut groups: BTreeMap<usize, Vec<String>> = BTreeMap::new();
        // The answers of the dialogue as it went on (not those a resume set aside).
        let live = live_indices(&lines).into_iter().map(|i| &lines[i]);
        for line in live.filter(|l| l.role == Role::Assistant) {
            let key = if by_round { line.round } else { 0 };
            groups.entry(key).or_default().push(line.content.clone());
        }
        if groups.is_empty() {
            return Err(LlmError::DialogueRead {
                path: path.to_path_buf(),
                line: 0,
                detail: "no assistant answer to replay".into(),
            });
        }
        let round_numbers: Vec<usize> = groups.keys().copied().collect();
        let rounds: Vec<Vec<String>> = groups.into_values().collect();
        Ok(ReplayDesigner {
            path: path.to_path_buf(),
            round_numbers,
            served: vec![0; rounds.len()],
            rounds,
            by_round,
            total_served: 0,
        })
    }

    /// Recorded answers in all.
    pub fn answers(&self) -> usize {
        self.rounds.iter().map(Vec::len).sum()
    }
}

impl Designer for ReplayDesigner {
    fn label(&self) -> String {
        format!("replay of {}", self.path.display())
    }

    fn answer(&mut self, req: &DesignRequest) -> Result<String, LlmError> {
        let group = if self.by_round { req.history.len() } else { 0 };
        let exhausted = |detail: String| LlmError::ReplayExhausted {
            path: self.path.clone(),
            detail,
            served: self.total_served,
        };
        let Some(answers) = self.rounds.get(group) else {
            return Err(exhausted(format!(
                "round {} of the run is asked for, the recording holds {} round(s)",
                group + 1,
                self.rounds.len()
            )));
        };
        let Some(answer) = answers.get(self.served[group]) else {
            return Err(exhausted(if self.by_round {
                format!(
                    "recorded round {} holds {} answer(s), all served",
                    self.round_numbers[group],
                    answers.len()
                )
            } else {
                format!("all {} recorded answer(s) served", answers.len())
            }));
        };
        let answer = answer.clone();
        self.served[group] += 1;
        self.total_served += 1;
        Ok(answer)
    }
}
