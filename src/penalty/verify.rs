//! Self-verification of a design (paper Section III.D.3, made concrete). A design passes
//! only if, for both penalties:
//!
//! 1. the formula parses and compiles;
//! 2. on a fine grid (V from 0.80 to 1.20 pu, S from 0 to 2·S_max) every value is finite
//!    and non-negative;
//! 3. it grows with the violation: non-decreasing as V moves away from the band on either
//!    side and as S rises above S_max, and on each side strictly larger somewhere outside the
//!    band than everywhere inside it;
//! 4. inside the band it is small compared with its value at a moderate violation: the
//!    ratio `max inside / value at the moderate violation` is at most
//!    [`VerifyOptions::max_inside_ratio`] (an operator who wants a shaped in-band penalty
//!    raises it).
//!
//! A failed check names itself and the inputs where it failed, in words a model can act on:
//! [`VerificationReport::feedback_text`] goes back to the model.

use super::report::{
    format_value, Check, CheckOutcome, CheckStatus, PenaltyReport, VerificationReport,
};
use super::{Limits, PenaltyDesign, PenaltyError, PenaltyKind, Program};

/// Grids and thresholds of the verification.
#[derive(Clone, Debug, PartialEq)]
pub struct VerifyOptions {
    /// Voltage grid: from, to (pu). Default 0.80–1.20.
    pub v_range_pu: (f64, f64),
    /// Branch grid: 0 to this multiple of S_max. Default 2.
    pub s_range_factor: f64,
    /// Grid intervals on each range. Default 800 (0.0005 pu steps for voltage).
    pub intervals: usize,
    /// A moderate voltage violation: this far beyond `v_min` or `v_max`. Default 0.05 pu.
    pub moderate_voltage_violation_pu: f64,
    /// A moderate overload: this fraction above `s_max`. Default 0.2 (S = 1.2·S_max).
    pub moderate_overload_frac: f64,
    /// Check 4 passes when max inside / value at a moderate violation ≤ this. Default 0.1.
    pub max_inside_ratio: f64,
}

impl Default for VerifyOptions {
    fn default() -> Self {
        VerifyOptions {
            v_range_pu: (0.80, 1.20),
            s_range_factor: 2.0,
            intervals: 800,
            moderate_voltage_violation_pu: 0.05,
            moderate_overload_frac: 0.2,
            max_inside_ratio: 0.1,
        }
    }
}

/// Verifies a design with the default [`VerifyOptions`].
pub fn verify(design: &PenaltyDesign, limits: &Limits) -> VerificationReport {
    verify_with(design, limits, &VerifyOptions::default())
}

/// Verifies a design with explicit options.
pub fn verify_with(
    design: &PenaltyDesign,
    limits: &Limits,
    options: &VerifyOptions,
) -> VerificationReport {
    let limits_problem = limits.check().err();
    let one = |kind: PenaltyKind, formula: &str| {
        if let Some(p) = &limits_problem {
            return skipped(kind, formula, format!("not verified: {p}"));
        }
        verify_penalty(kind, formula, limits, options)
    };
    let voltage = one(PenaltyKind::Voltage, &design.voltage_penalty.formula);
    let branch = one(PenaltyKind::Branch, &design.branch_penalty.formula);
    VerificationReport {
        passed: limits_problem.is_none() && voltage.passed() && branch.passed(),
        voltage,
        branch,
        limits_problem,
    }
}

fn skipped(kind: PenaltyKind, formula: &str, first: String) -> PenaltyReport {
    let mut checks = vec![CheckOutcome {
        check: Check::Compiles,
        status: CheckStatus::Failed,
        detail: first,
    }];
    for check in [
        Check::FiniteNonNegative,
        Check::GrowsWithViolation,
        Check::SmallInsideBand,
    ] {
        checks.push(CheckOutcome {
            check,
            status: CheckStatus::Skipped,
            detail: "not run (check 1 failed)".into(),
        });
    }
    PenaltyReport {
        kind,
        formula: formula.to_string(),
        checks,
        inside_ratio: None,
        program: None,
    }
}

/// The grid of inputs of one penalty, sorted, with the band edges and the moderate
/// violations on it exactly.
struct Grid {
    xs: Vec<f64>,
    ys: Vec<f64>,
}

fn grid(kind: PenaltyKind, limits: &Limits, o: &VerifyOptions) -> Vec<f64> {
    let (lo, hi) = match kind {
        PenaltyKind::Voltage => o.v_range_pu,
        PenaltyKind::Branch => (0.0, o.s_range_factor * limits.s_max_mva),
    };
    let n = o.intervals.max(1);
    let mut xs: Vec<f64> = (0..=n)
        .map(|i| lo + (hi - lo) * i as f64 / n as f64)
        .collect();
    match kind {
        PenaltyKind::Voltage => xs.extend([
            limits.v_min_pu,
            limits.v_max_pu,
            limits.v_min_pu - o.moderate_voltage_violation_pu,
            limits.v_max_pu + o.moderate_voltage_violation_pu,
        ]),
        PenaltyKind::Branch => xs.extend([
            limits.s_max_mva,
            limits.s_max_mva * (1.0 + o.moderate_overload_frac),
        ]),
    }
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    xs
}

/// `v = 0.9400 pu` or `s = 5.500 MVA`.
fn at(kind: PenaltyKind, x: f64) -> String {
    match kind {
        PenaltyKind::Voltage => format!("v = {x:.4} pu"),
        PenaltyKind::Branch => format!("s = {x:.4} MVA"),
    }
}

fn name(kind: PenaltyKind) -> &'static str {
    match kind {
        PenaltyKind::Voltage => "C_V",
        PenaltyKind::Branch => "C_brch",
    }
}

fn verify_penalty(
    kind: PenaltyKind,
    formula: &str,
    limits: &Limits,
    o: &VerifyOptions,
) -> PenaltyReport {
    let program = match Program::compile(formula, kind, limits) {
        Ok(p) => p,
        Err(PenaltyError::Formula(e)) => {
            return skipped(
                kind,
                formula,
                format!(
                    "column {}: {}\n{}",
                    e.column(),
                    e.message(),
                    e.caret_lines()
                ),
            )
        }
        Err(e) => return skipped(kind, formula, e.to_string()),
    };
    let xs = grid(kind, limits, o);
    let ys: Vec<f64> = xs.iter().map(|&x| program.eval(x)).collect();
    let g = Grid { xs, ys };
    let mut checks = vec![CheckOutcome {
        check: Check::Compiles,
        status: CheckStatus::Passed,
        detail: String::new(),
    }];
    checks.push(check_finite(kind, &g));
    checks.push(check_grows(kind, &g, limits));
    let (ratio, c4) = check_inside(kind, &g, &program, limits, o);
    checks.push(c4);
    PenaltyReport {
        kind,
        formula: formula.to_string(),
        checks,
        inside_ratio: ratio,
        program: Some(program),
    }
}

fn outcome(check: Check, failure: Option<String>) -> CheckOutcome {
    match failure {
        None => CheckOutcome {
            check,
            status: CheckStatus::Passed,
            detail: String::new(),
        },
        Some(detail) => CheckOutcome {
            check,
            status: CheckStatus::Failed,
            detail,
        },
    }
}

fn check_finite(kind: PenaltyKind, g: &Grid) -> CheckOutcome {
    // Group the faults by kind, so that the model learns where each one happens.
    type Fault = (&'static str, fn(f64) -> bool);
    let groups: [Fault; 3] = [
        ("undefined (NaN)", f64::is_nan),
        ("infinite", f64::is_infinite),
        ("negative", |y: f64| y.is_finite() && y < 0.0),
    ];
    let mut parts = Vec::new();
    for (what, test) in groups {
        let bad: Vec<usize> = (0..g.xs.len()).filter(|&i| test(g.ys[i])).collect();
        let (Some(&first), Some(&last)) = (bad.first(), bad.last()) else {
            continue;
        };
        let place = if bad.len() == 1 {
            format!("at {}", at(kind, g.xs[first]))
        } else {
            format!(
                "at {} test inputs from {} to {}",
                bad.len(),
                at(kind, g.xs[first]),
                at(kind, g.xs[last])
            )
        };
        let example = bad
            .iter()
            .find(|&&i| g.ys[i].is_finite())
            .map_or(String::new(), |&i| {
                format!(
                    " (e.g. {}({:.4}) = {})",
                    name(kind),
                    g.xs[i],
                    format_value(g.ys[i])
                )
            });
        parts.push(format!("{what} {place}{example}"));
    }
    let failure = (!parts.is_empty()).then(|| {
        format!(
            "the penalty must be a finite number >= 0 at every input, but it is {}. Guard ln, log, sqrt, \
             division and fractional powers so that their argument stays valid (for example use \
             ln(1 + max(0, ...)) or max(0, ...)), and do not subtract a constant that makes the result negative.",
            parts.join("; ")
        )
    });
    outcome(Check::FiniteNonNegative, failure)
}

/// Relative slack for "non-decreasing", so that rounding noise is not a failure.
fn decreases(from: f64, to: f64) -> bool {
    to < from - 1e-9 * from.abs().max(to.abs())
}

fn check_grows(kind: PenaltyKind, g: &Grid, limits: &Limits) -> CheckOutcome {
    let n = g.xs.len();
    let (lo, hi) = match kind {
        PenaltyKind::Voltage => (limits.v_min_pu, limits.v_max_pu),
        PenaltyKind::Branch => (f64::NEG_INFINITY, limits.s_max_mva),
    };
    let inside: Vec<usize> = (0..n).filter(|&i| g.xs[i] >= lo && g.xs[i] <= hi).collect();
    let inside_max = inside
        .iter()
        .map(|&i| g.ys[i])
        .filter(|y| y.is_finite())
        .fold(f64::NEG_INFINITY, f64::max);
    let mut problems = Vec::new();
    // Walk outward from each band edge: (indices in walking order, words for the side).
    let below: Vec<usize> = (0..n).rev().filter(|&i| g.xs[i] <= lo).collect();
    let above: Vec<usize> = (0..n).filter(|&i| g.xs[i] >= hi).collect();
    let sides: Vec<(Vec<usize>, String)> = match kind {
        PenaltyKind::Voltage => vec![
            (
                below,
                format!("as the voltage falls below v_min = {:.4} pu", lo),
            ),
            (
                above,
                format!("as the voltage rises above v_max = {:.4} pu", hi),
            ),
        ],
        PenaltyKind::Branch => vec![(
            above,
            format!("as the power rises above s_max = {:.4} MVA", hi),
        )],
    };
    for (walk, words) in &sides {
        let finite_pairs = walk
            .windows(2)
            .filter(|w| g.ys[w[0]].is_finite() && g.ys[w[1]].is_finite());
        if let Some(w) = finite_pairs
            .clone()
            .find(|w| decreases(g.ys[w[0]], g.ys[w[1]]))
        {
            problems.push(format!(
                "it decreases {words}: {}({:.4}) = {} but {}({:.4}) = {}; a larger violation must never be \
                 penalised less",
                name(kind),
                g.xs[w[0]],
                format_value(g.ys[w[0]]),
                name(kind),
                g.xs[w[1]],
                format_value(g.ys[w[1]])
            ));
        }
        let outside_max = walk
            .get(1..)
            .unwrap_or(&[])
            .iter()
            .map(|&i| g.ys[i])
            .filter(|y| y.is_finite())
            .fold(f64::NEG_INFINITY, f64::max);
        if outside_max.is_finite() && inside_max.is_finite() && outside_max <= inside_max {
            problems.push(format!(
                "it never becomes larger {words} than it is inside the band: at most {} outside, but {} \
                 inside; a violation must be penalised more than any safe operating point",
                format_value(outside_max),
                format_value(inside_max)
            ));
        }
    }
    outcome(
        Check::GrowsWithViolation,
        (!problems.is_empty()).then(|| problems.join("; ")),
    )
}

fn check_inside(
    kind: PenaltyKind,
    g: &Grid,
    p: &Program,
    limits: &Limits,
    o: &VerifyOptions,
) -> (Option<f64>, CheckOutcome) {
    let (lo, hi, moderate) = match kind {
        PenaltyKind::Voltage => (
            limits.v_min_pu,
            limits.v_max_pu,
            vec![
                limits.v_min_pu - o.moderate_voltage_violation_pu,
                limits.v_max_pu + o.moderate_voltage_violation_pu,
            ],
        ),
        PenaltyKind::Branch => (
            0.0,
            limits.s_max_mva,
            vec![limits.s_max_mva * (1.0 + o.moderate_overload_frac)],
        ),
    };
    let (x_in, y_in) = (0..g.xs.len())
        .filter(|&i| g.xs[i] >= lo && g.xs[i] <= hi)
        .map(|i| (g.xs[i], g.ys[i]))
        .fold((lo, f64::NEG_INFINITY), |acc, (x, y)| {
            if y > acc.1 {
                (x, y)
            } else {
                acc
            }
        });
    // The weaker side decides (a penalty must deter both under- and over-voltage).
    let (x_mod, y_mod) = moderate.iter().map(|&x| (x, p.eval(x))).fold(
        (moderate[0], f64::INFINITY),
        |acc, (x, y)| if y < acc.1 || y.is_nan() { (x, y) } else { acc },
    );
    if !(y_in.is_finite() && y_mod.is_finite()) {
        let detail = "not computable: the penalty is not finite inside the band or at the moderate violation (see check 2)";
        return (None, outcome(Check::SmallInsideBand, Some(detail.into())));
    }
    let ratio = if y_in <= 0.0 {
        0.0
    } else if y_mod <= 0.0 {
        f64::INFINITY
    } else {
        y_in / y_mod
    };
    let failure = (ratio > o.max_inside_ratio).then(|| {
        format!(
            "inside the band the penalty reaches {} (at {}), which is {:.3} times its value {} at the moderate \
             violation {}; it should be at most {} times as large, so that safe operation is barely penalised \
             compared with a violation: make the penalty (close to) zero inside the band, or much steeper outside",
            format_value(y_in),
            at(kind, x_in),
            ratio,
            format_value(y_mod),
            at(kind, x_mod),
            o.max_inside_ratio
        )
    });
    (Some(ratio), outcome(Check::SmallInsideBand, failure))
}
