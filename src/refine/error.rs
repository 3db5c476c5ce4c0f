use std::fmt;
use std::path::PathBuf;

/// What can stop an RL2 run. The lower layers' errors are kept as sources.
#[derive(Debug)]
pub enum RefineError {
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    Json {
        path: PathBuf,
        message: String,
    },
    Env(crate::env::EnvError),
    Penalty(crate::penalty::PenaltyError),
    Llm(crate::llm::LlmError),
    /// The designer gave no design for a round (no answer passed verification, or the
    /// backend failed); everything it said is in the dialogue file.
    Design {
        round: usize,
        dialogue: PathBuf,
        run_dir: PathBuf,
        source: Box<crate::llm::LlmError>,
    },
    Sac(crate::sac::SacError),
    /// `--resume` of a directory whose run.json does not match, or is missing.
    Resume(String),
    /// A campaign of `rl2 reproduce` (its plan, a job, the Slurm executor) cannot go on;
    /// the message names the file, job or tool at fault and what to do.
    Campaign(String),
    /// The run was asked to stop after a number of rounds, or in a round's training
    /// after `(round, episodes)` (used to test resume).
    Stopped {
        after_round: usize,
        in_round: Option<(usize, usize)>,
    },
}

impl fmt::Display for RefineError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RefineError::Io { path, source } => write!(f, "{}: {source}", path.display()),
            RefineError::Json { path, message } => write!(f, "{}: {message}", path.display()),
            RefineError::Env(e) => write!(f, "{e}"),
            RefineError::Penalty(e) => write!(f, "{e}"),
            RefineError::Llm(e) => write!(f, "{e}"),
            RefineError::Design {
                round,
                dialogue,
                run_dir,
                source,
            } => write!(
                f,
                "round {round}: {source}\nevery request, answer and report of the round is in \
                 {}; to ask again from round {round} (with another model, endpoint or prompts \
                 if need be): rl2 run --resume {}",
                dialogue.display(),
                run_dir.display()
            ),
            RefineError::Sac(e) => write!(f, "{e}"),
            RefineError::Resume(m) => write!(f, "cannot resume: {m}"),
            RefineError::Campaign(m) => f.write_str(m),
            RefineError::Stopped {
                in_round: Some((round, episodes)),
                ..
            } => write!(
                f,
                "run stopped in round {round} after {episodes} training episodes as asked; \
                 continue it with --resume"
            ),
            RefineError::Stopped { after_round, .. } => write!(
                f,
                "run stopped after round {after_round} as asked; continue it with --resume"
            ),
        }
    }
}

impl std::error::Error for RefineError {}

impl From<crate::env::EnvError> for RefineError {
    fn from(e: crate::env::EnvError) -> Self {
        RefineError::Env(e)
    }
}
impl From<crate::penalty::PenaltyError> for RefineError {
    fn from(e: crate::penalty::PenaltyError) -> Self {
        RefineError::Penalty(e)
    }
}
impl From<crate::llm::LlmError> for RefineError {
    fn from(e: crate::llm::LlmError) -> Self {
        RefineError::Llm(e)
    }
}
impl From<crate::sac::SacError> for RefineError {
    fn from(e: crate::sac::SacError) -> Self {
        RefineError::Sac(e)
    }
}
