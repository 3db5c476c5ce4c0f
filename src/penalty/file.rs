//! Designs from files, and a design checked and compiled in one call: the pieces every
//! front end (the command line, the Python package) shares, so that each reads a design
//! file and rejects a design exactly as `rl2 penalty check` does.

use std::fmt;
use std::path::{Path, PathBuf};

use super::{
    extract_design, verify, CompiledDesign, Limits, PenaltyDesign, PenaltyError, VerificationReport,
};

/// Why a design file gave no design. The message names the file (and the `design` field
/// of a recorded `design.json`).
#[derive(Debug)]
pub enum DesignFileError {
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    Design {
        path: PathBuf,
        /// `Some("design")` when the design came from a record's `design` field.
        field: Option<&'static str>,
        source: Box<PenaltyError>,
    },
}

impl fmt::Display for DesignFileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DesignFileError::Io { path, source } => {
                write!(f, "cannot read penalty design {}: {source}", path.display())
            }
            DesignFileError::Design {
                path,
                field: Some(field),
                source,
            } => write!(f, "{}: field `{field}`: {source}", path.display()),
            DesignFileError::Design {
                path,
                field: None,
                source,
            } => write!(f, "{}: {source}", path.display()),
        }
    }
}

// No `source()`: each message already includes the underlying error's text.
impl std::error::Error for DesignFileError {}

/// Reads a design file: a record written by rl2 (`design.json` of `rl2 run` or
/// `rl2 train`, `train.json`) with the design under `"design"`, or the JSON a model
/// returns (anything [`extract_design`] accepts: a ```json fence and prose around it are
/// tolerated).
pub fn read_design_file(path: &Path) -> Result<PenaltyDesign, DesignFileError> {
    let text = std::fs::read_to_string(path).map_err(|source| DesignFileError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let bad = |field, source| DesignFileError::Design {
        path: path.to_path_buf(),
        field,
        source: Box::new(source),
    };
    if let Ok(serde_json::Value::Object(map)) = serde_json::from_str(&text) {
        if let Some(d) = map.get("design") {
            return extract_design(&d.to_string()).map_err(|e| bad(Some("design"), e));
        }
    }
    extract_design(&text).map_err(|e| bad(None, e))
}

/// A design that cannot drive an environment.
#[derive(Debug)]
pub enum RejectedDesign {
    /// Verification failed; the report says which check and where.
    Failed(Box<VerificationReport>),
    /// A formula that verification passed but that did not compile (not expected:
    /// verification compiles both formulas first).
    Compile(Box<PenaltyError>),
}

impl fmt::Display for RejectedDesign {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RejectedDesign::Failed(report) => write!(f, "{report}"),
            RejectedDesign::Compile(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for RejectedDesign {}

/// Verifies `design` on `limits` (the checks of `rl2 penalty check`) and compiles it.
pub fn compile_verified(
    design: &PenaltyDesign,
    limits: &Limits,
) -> Result<CompiledDesign, RejectedDesign> {
    let report = verify(design, limits);
    if !report.passed {
        return Err(RejectedDesign::Failed(Box::new(report)));
    }
    CompiledDesign::compile(design, limits).map_err(|e| RejectedDesign::Compile(Box::new(e)))
}
