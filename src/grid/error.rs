//! The grid module's one error type: every message names the file and line at fault
//! (reader errors) or the figures a user needs (power-flow errors).

use std::fmt;
use std::path::PathBuf;

/// What went wrong while reading a case or solving a power flow.
#[derive(Debug)]
pub enum GridError {
    /// The case file could not be read at all.
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// A required matrix (`bus`, `gen`, `branch`) or scalar (`baseMVA`) is absent.
    /// `line` is the file's last line: where the reader gave up looking.
    MissingMatrix {
        file: String,
        line: usize,
        name: &'static str,
    },
    /// A matrix row has fewer columns than the reader needs.
    ShortRow {
        file: String,
        line: usize,
        matrix: &'static str,
        found: usize,
        needed: usize,
    },
    /// A matrix entry or scalar that is not a number.
    NotANumber {
        file: String,
        line: usize,
        token: String,
    },
    /// Text the reader cannot make sense of (unterminated matrix, bad assignment).
    Syntax {
        file: String,
        line: usize,
        message: String,
    },
    /// A gen or branch row refers to a bus number the bus matrix does not hold.
    UnknownBus {
        file: String,
        line: usize,
        matrix: &'static str,
        bus: i64,
    },
    /// Two bus rows with the same bus number.
    DuplicateBus { file: String, line: usize, bus: u32 },
    /// No bus of type 3 (reference) in the bus matrix.
    NoSlack { file: String, line: usize },
    /// A second bus of type 3.
    SecondSlack {
        file: String,
        line: usize,
        bus: u32,
        first: u32,
    },
    /// A bus with no in-service path to the slack bus.
    Islanded { file: String, line: usize, bus: u32 },
    /// A value outside what the model accepts (bus type, zero impedance, baseMVA ≤ 0, ...).
    BadValue {
        file: String,
        line: usize,
        message: String,
    },
    /// A `Network` built in code that the power flow cannot use.
    InvalidNetwork(String),
    /// Newton–Raphson stopped without meeting the tolerance (or hit a singular Jacobian
    /// or a non-finite value): the iterations done and the largest |mismatch| in pu.
    NotConverged {
        iterations: usize,
        max_mismatch_pu: f64,
    },
    /// A quantity of the converged point (a sensitivity) asked of a power flow whose
    /// last solve failed or that was never solved.
    NotSolved,
}

impl fmt::Display for GridError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use GridError::*;
        match self {
            // The cause follows via `source()` (the CLI prints the chain).
            Io { path, .. } => write!(f, "cannot read case file {}", path.display()),
            MissingMatrix { file, line, name } => write!(
                f,
                "{file}:{line}: no `mpc.{name} = ...` found in the file (reached line {line}); \
                 a MATPOWER case needs baseMVA, bus, gen and branch"
            ),
            ShortRow { file, line, matrix, found, needed } => write!(
                f,
                "{file}:{line}: row of mpc.{matrix} has {found} columns, at least {needed} are needed"
            ),
            NotANumber { file, line, token } => {
                write!(f, "{file}:{line}: `{token}` is not a number")
            }
            Syntax { file, line, message } => write!(f, "{file}:{line}: {message}"),
            UnknownBus { file, line, matrix, bus } => write!(
                f,
                "{file}:{line}: mpc.{matrix} row refers to bus {bus}, which is not in mpc.bus"
            ),
            DuplicateBus { file, line, bus } => {
                write!(f, "{file}:{line}: bus {bus} appears a second time in mpc.bus")
            }
            NoSlack { file, line } => write!(
                f,
                "{file}:{line}: mpc.bus has no slack bus (type 3); exactly one is needed"
            ),
            SecondSlack { file, line, bus, first } => write!(
                f,
                "{file}:{line}: bus {bus} is a second slack bus (type 3); bus {first} already is one"
            ),
            Islanded { file, line, bus } => write!(
                f,
                "{file}:{line}: bus {bus} is cut off from the slack bus (no in-service branch path)"
            ),
            BadValue { file, line, message } => write!(f, "{file}:{line}: {message}"),
            InvalidNetwork(m) => write!(f, "invalid network: {m}"),
            NotConverged { iterations, max_mismatch_pu } => write!(
                f,
                "power flow did not converge after {iterations} iterations \
                 (largest mismatch {max_mismatch_pu:.3e} pu); the load may be beyond the \
                 feeder's collapse point"
            ),
            NotSolved => write!(
                f,
                "the power flow has no converged solution to linearise; solve it first"
            ),
        }
    }
}

impl std::error::Error for GridError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            GridError::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}
