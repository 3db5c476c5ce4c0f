//! The one error type of the baseline module. Every message names what a user can act
//! on: the file and line of a solution, the variable that is missing, the solver status.

use std::fmt;
use std::path::PathBuf;

/// Everything that can go wrong while building, exporting, solving, importing or
/// re-evaluating the MISOCP baseline.
#[derive(Debug)]
pub enum BaselineError {
    /// The network cannot be written as a branch flow (DistFlow) model.
    Unsupported(String),
    /// A name or a number the writers would put into a solver file is invalid.
    InvalidModel(String),
    /// Reading or writing a file failed.
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// A line of a solution file could not be read.
    SolutionSyntax {
        source_name: String,
        line: usize,
        message: String,
    },
    /// The solution file says there is no solution (SCIP: `no solution available`, or
    /// a status line such as `infeasible`).
    NoSolution { source_name: String, status: String },
    /// A variable the model needs is absent from a format that lists every variable.
    MissingVariable {
        source_name: String,
        name: String,
        format: &'static str,
        n_missing: usize,
    },
    /// A solution names a variable the model does not have: most likely the solution
    /// of another model (another day or case).
    UnknownVariable {
        source_name: String,
        line: usize,
        name: String,
    },
    /// A value the schedule needs is not a finite number (`+infinity`, `unknown`).
    NotFinite {
        source_name: String,
        name: String,
        token: String,
    },
    /// The objective recomputed from the file's values disagrees with the objective the
    /// file states: values are missing (a truncated file) or belong to another model.
    ObjectiveMismatch {
        source_name: String,
        stated: f64,
        recomputed: f64,
    },
    /// The values break a row of the model: variables are missing or from another model.
    ViolatesModel {
        source_name: String,
        row: String,
        amount: f64,
        zeros_omitted: bool,
    },
    /// A quadratic row is not a second-order cone the in-process solver can take.
    NotConic { row: String, why: String },
    /// No solver could be started.
    SolverNotInstalled { tried: String },
    /// The solver started but failed (could not read the file, crashed, ...).
    SolverFailed { solver: String, message: String },
    /// The env layer failed (scenario, day).
    Env(crate::env::EnvError),
    /// The AC re-evaluation could not run a step.
    Evaluation { step: usize, message: String },
}

impl fmt::Display for BaselineError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use BaselineError::*;
        match self {
            Unsupported(m) => write!(f, "the DistFlow model does not cover this network: {m}"),
            InvalidModel(m) => write!(f, "invalid MISOCP model: {m}"),
            Io { path, source } => write!(f, "{}: {source}", path.display()),
            SolutionSyntax {
                source_name,
                line,
                message,
            } => {
                write!(f, "{source_name}:{line}: {message}")
            }
            NoSolution {
                source_name,
                status,
            } => {
                write!(
                    f,
                    "{source_name}: the solver found no solution (status: {status})"
                )
            }
            MissingVariable {
                source_name,
                name,
                format,
                n_missing,
            } => write!(
                f,
                "{source_name}: variable `{name}` is missing ({n_missing} model variable(s) \
                 absent in all); a {format} solution file lists every variable, so the file \
                 is partial or belongs to another model (only SCIP's .sol format leaves out \
                 zeros)"
            ),
            UnknownVariable {
                source_name,
                line,
                name,
            } => write!(
                f,
                "{source_name}:{line}: variable `{name}` is not in the model: is this the \
                 solution of another case or day?"
            ),
            NotFinite {
                source_name,
                name,
                token,
            } => write!(
                f,
                "{source_name}: variable `{name}` has the value `{token}`, not a finite number"
            ),
            ObjectiveMismatch {
                source_name,
                stated,
                recomputed,
            } => write!(
                f,
                "{source_name}: the file states objective {stated}, but its values give \
                 {recomputed}: the file is truncated or belongs to another model"
            ),
            ViolatesModel {
                source_name,
                row,
                amount,
                zeros_omitted,
            } => {
                write!(
                    f,
                    "{source_name}: the values violate `{row}` of the model by {amount:.3e}"
                )?;
                if *zeros_omitted {
                    write!(f, "; SCIP's .sol format leaves out zeros, so a variable missing from a truncated file reads as 0")?;
                }
                write!(f, ": the file is partial or belongs to another model")
            }
            SolverNotInstalled { tried } => write!(
                f,
                "no MISOCP solver found (tried {tried}). Install SCIP's Python package with \
                 `python3 -m pip install pyscipopt` (about 10 s, bundles SCIP 10), or put a \
                 `scip` executable on the PATH; set RL2_PYTHON to choose the Python \
                 interpreter"
            ),
            SolverFailed { solver, message } => write!(f, "{solver} failed: {message}"),
            NotConic { row, why } => write!(
                f,
                "row `{row}` is not a second-order cone ({why}); solve this model through \
                 the solver files instead (`rl2 baseline --solver auto`)"
            ),
            Env(e) => write!(f, "{e}"),
            Evaluation { step, message } => {
                write!(f, "AC re-evaluation failed at step {step}: {message}")
            }
        }
    }
}

impl std::error::Error for BaselineError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            BaselineError::Io { source, .. } => Some(source),
            BaselineError::Env(e) => Some(e),
            _ => None,
        }
    }
}

impl BaselineError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        BaselineError::Io {
            path: path.into(),
            source,
        }
    }
}

impl From<crate::env::EnvError> for BaselineError {
    fn from(e: crate::env::EnvError) -> Self {
        BaselineError::Env(e)
    }
}
