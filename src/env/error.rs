//! The one error type of the env module. Every message names the file and, where there is
//! one, the field (`dgs[1].bus`) or the line of the profile file at fault, so that a user
//! can fix a scenario without reading Rust.

use std::fmt;
use std::path::PathBuf;

use crate::grid::GridError;

/// An error while loading a scenario or its profiles, or while setting up the environment.
#[derive(Debug)]
pub enum EnvError {
    /// A file could not be read.
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// `scenario.json` is not valid JSON or does not have the expected shape (serde's
    /// message names the unknown or missing field, with line and column).
    Json { path: PathBuf, message: String },
    /// A field of `scenario.json` holds a value that is not allowed.
    Field {
        path: PathBuf,
        field: String,
        message: String,
    },
    /// The profile file is malformed at a given line (1-based, the header is line 1).
    Profile {
        path: PathBuf,
        line: usize,
        message: String,
    },
    /// The scenario's case file could not be read by the grid module.
    Case { path: PathBuf, source: GridError },
    /// A date that is not `YYYY-MM-DD` or not a day of the profile data.
    Day { date: String, message: String },
    /// The power-flow engine could not be built for the scenario's network.
    PowerFlow(GridError),
}

impl EnvError {
    pub(crate) fn field(
        path: &std::path::Path,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        EnvError::Field {
            path: path.to_path_buf(),
            field: field.into(),
            message: message.into(),
        }
    }
}

impl fmt::Display for EnvError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EnvError::Io { path, source } => write!(f, "cannot read {}: {source}", path.display()),
            EnvError::Json { path, message } => write!(f, "{}: {message}", path.display()),
            EnvError::Field {
                path,
                field,
                message,
            } => {
                write!(f, "{}: field `{field}`: {message}", path.display())
            }
            EnvError::Profile {
                path,
                line,
                message,
            } => {
                write!(f, "{}: line {line}: {message}", path.display())
            }
            EnvError::Case { path, source } => {
                write!(f, "cannot load case file {}: {source}", path.display())
            }
            EnvError::Day { date, message } => write!(f, "day `{date}`: {message}"),
            EnvError::PowerFlow(e) => write!(f, "cannot set up the power flow: {e}"),
        }
    }
}

// No `source()`: each message already includes the underlying error's text, and the CLI
// prints the source chain, which would repeat it.
impl std::error::Error for EnvError {}
