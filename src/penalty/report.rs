//! The outcome of a verification: per check and per penalty, the human report
//! (`Display`) and the text sent back to the model ([`VerificationReport::feedback_text`]).

use std::fmt;

use super::{PenaltyKind, Program};

/// The four checks, numbered as in the module documentation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Check {
    Compiles,
    FiniteNonNegative,
    GrowsWithViolation,
    SmallInsideBand,
}

impl Check {
    pub fn number(self) -> usize {
        self as usize + 1
    }

    pub fn title(self) -> &'static str {
        match self {
            Check::Compiles => "parses and compiles",
            Check::FiniteNonNegative => "finite and non-negative",
            Check::GrowsWithViolation => "grows with the violation",
            Check::SmallInsideBand => "small inside the band",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CheckStatus {
    Passed,
    Failed,
    /// Not run because the formula did not compile.
    Skipped,
}

/// The outcome of one check on one penalty; `detail` is written for the model.
#[derive(Clone, Debug, PartialEq)]
pub struct CheckOutcome {
    pub check: Check,
    pub status: CheckStatus,
    pub detail: String,
}

/// The verification of one penalty.
#[derive(Clone, Debug)]
pub struct PenaltyReport {
    pub kind: PenaltyKind,
    pub formula: String,
    pub checks: Vec<CheckOutcome>,
    /// Max inside the band / value at a moderate violation (check 4), when computable.
    pub inside_ratio: Option<f64>,
    /// The compiled program, when check 1 passed.
    pub program: Option<Program>,
}

impl PenaltyReport {
    pub fn passed(&self) -> bool {
        self.checks.iter().all(|c| c.status == CheckStatus::Passed)
    }
}

/// The verification of a design.
#[derive(Clone, Debug)]
pub struct VerificationReport {
    pub passed: bool,
    pub voltage: PenaltyReport,
    pub branch: PenaltyReport,
    /// Set when the limits themselves are unusable (then nothing else was checked).
    pub limits_problem: Option<String>,
}

/// A penalty value for people and models: plain decimals for ordinary magnitudes,
/// scientific notation for tiny and huge ones.
pub fn format_value(y: f64) -> String {
    if y.is_nan() {
        "NaN".into()
    } else if y.is_infinite() {
        if y > 0.0 {
            "inf".into()
        } else {
            "-inf".into()
        }
    } else if y == 0.0 {
        "0".into()
    } else if (1e-3..1e6).contains(&y.abs()) {
        // Six significant digits, trailing zeros dropped.
        let decimals = (5 - y.abs().log10().floor() as i32).clamp(0, 8) as usize;
        let s = format!("{y:.decimals$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        format!("{y:.4e}")
    }
}

impl VerificationReport {
    /// The text sent back to the model: what failed, where, and what to change.
    pub fn feedback_text(&self) -> String {
        if let Some(p) = &self.limits_problem {
            return format!(
                "The design could not be verified because the operating limits are unusable: {p}."
            );
        }
        if self.passed {
            return format!(
                "The self-verification passed all four checks for both penalties (in-band ratio: voltage {}, \
                 branch {}).",
                ratio_text(self.voltage.inside_ratio),
                ratio_text(self.branch.inside_ratio)
            );
        }
        let mut out = String::from(
            "The self-verification rejected your penalty design. Correct the problems below and answer again \
             with the complete JSON object (both penalties).\n",
        );
        let mut k = 0;
        for r in [&self.voltage, &self.branch] {
            for c in r.checks.iter().filter(|c| c.status == CheckStatus::Failed) {
                k += 1;
                out.push_str(&format!(
                    "{k}. {} (formula `{}`), check {} \"{}\" failed: {}\n",
                    r.kind.field(),
                    r.formula,
                    c.check.number(),
                    c.check.title(),
                    c.detail
                ));
            }
        }
        out
    }
}

fn ratio_text(r: Option<f64>) -> String {
    r.map_or("n/a".into(), |r| format!("{r:.3}"))
}

impl fmt::Display for VerificationReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(p) = &self.limits_problem {
            writeln!(f, "limits: {p}")?;
        }
        for r in [&self.voltage, &self.branch] {
            writeln!(
                f,
                "{} penalty ({}): {}",
                r.kind.noun(),
                r.kind.field(),
                r.formula
            )?;
            for c in &r.checks {
                let mark = match c.status {
                    CheckStatus::Passed => "pass",
                    CheckStatus::Failed => "FAIL",
                    CheckStatus::Skipped => "skip",
                };
                write!(f, "  [{mark}] {}. {}", c.check.number(), c.check.title())?;
                if c.check == Check::SmallInsideBand {
                    write!(f, " (in-band ratio {})", ratio_text(r.inside_ratio))?;
                }
                writeln!(f)?;
                if c.status == CheckStatus::Failed {
                    for line in c.detail.lines() {
                        writeln!(f, "         {line}")?;
                    }
                }
            }
        }
        write!(
            f,
            "verdict: {}",
            if self.passed { "PASSED" } else { "FAILED" }
        )
    }
}
