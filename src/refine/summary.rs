//! The end-of-run table of rounds, and the choice of the best round.

use std::fmt::Write as _;

use super::record::{RoundRecord, ValidationSummary};

/// The best round: among the safe ("good") rounds the cheapest on the typical day; if no
/// round is safe, the one with the fewest violation times, then the cheapest.
pub fn best_round(rounds: &[RoundRecord]) -> Option<&RoundRecord> {
    let by_cost = |a: &&RoundRecord, b: &&RoundRecord| a.test.cost_k.total_cmp(&b.test.cost_k);
    rounds
        .iter()
        .filter(|r| r.is_good())
        .min_by(by_cost)
        .or_else(|| {
            rounds.iter().min_by(|a, b| {
                a.violations()
                    .cmp(&b.violations())
                    .then(a.test.cost_k.total_cmp(&b.test.cost_k))
            })
        })
}

/// A formula in short, for a table cell.
fn short(formula: &str, width: usize) -> String {
    let one_line: String = formula.split_whitespace().collect::<Vec<_>>().join(" ");
    if one_line.chars().count() <= width {
        one_line
    } else {
        let cut: String = one_line.chars().take(width.saturating_sub(1)).collect();
        format!("{cut}…")
    }
}

/// The table of rounds for the terminal.
pub fn summary_table(rounds: &[RoundRecord]) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:>5}  {:<34} {:<28} {:>9} {:>9} {:>9} {:>6} {:>6}  {:<5}",
        "round",
        "voltage penalty",
        "branch penalty",
        "cost (k)",
        "VVR",
        "BVR",
        "V.vio",
        "B.vio",
        "label"
    );
    for r in rounds {
        let _ = writeln!(
            out,
            "{:>5}  {:<34} {:<28} {:>9.3} {:>9.2e} {:>9.2e} {:>6} {:>6}  {:<5}",
            r.round,
            short(&r.design.voltage_penalty.formula, 34),
            short(&r.design.branch_penalty.formula, 28),
            r.test.cost_k,
            r.test.vvr_mean,
            r.test.bvr_mean,
            r.test.voltage_violations,
            r.test.branch_violations,
            r.label
        );
    }
    if let Some(b) = best_round(rounds) {
        let _ = writeln!(
            out,
            "best round: {} (rule: safe rounds first, then the cheapest on the typical day)",
            b.round
        );
    }
    out
}

/// The three validation columns; dashes when the run tested no validation day
/// (`rl2 run --no-validation` or `--quick`, and the run inside `rl2 reproduce`), rather
/// than a mean of nothing printed as a number.
fn validation_cells(v: &ValidationSummary) -> String {
    if v.days == 0 {
        return "— | — | —".into();
    }
    format!(
        "{:.3} | {:.2e} | {}/{}",
        v.cost_k_mean, v.vvr_mean, v.safe_days, v.days
    )
}

/// `summary.md`: the rounds, the best round, the validation days and the penalty figure.
pub fn summary_markdown(title: &str, designer: &str, rounds: &[RoundRecord]) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "# {title}\n");
    let _ = writeln!(out, "Designer: {designer}\n");
    out.push_str("| round | voltage penalty | branch penalty | cost (k) | VVR | BVR | V. viol. | B. viol. | label | validation cost (k) | validation VVR | safe validation days |\n");
    out.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for r in rounds {
        let _ = writeln!(
            out,
            "| {} | `{}` | `{}` | {:.3} | {:.2e} | {:.2e} | {} | {} | {} | {} |",
            r.round,
            short(&r.design.voltage_penalty.formula, 60).replace('|', "\\|"),
            short(&r.design.branch_penalty.formula, 60).replace('|', "\\|"),
            r.test.cost_k,
            r.test.vvr_mean,
            r.test.bvr_mean,
            r.test.voltage_violations,
            r.test.branch_violations,
            r.label,
            validation_cells(&r.validation),
        );
    }
    if let Some(b) = best_round(rounds) {
        let _ = writeln!(
            out,
            "\nBest round: **{}** (safe rounds first, then the cheapest on the typical day {}).",
            b.round, b.test.day
        );
        let _ = writeln!(
            out,
            "\nIts penalties:\n\n- voltage: `{}`\n  — {}\n- branch: `{}`\n  — {}",
            b.design.voltage_penalty.formula,
            b.design.voltage_penalty.rationale,
            b.design.branch_penalty.formula,
            b.design.branch_penalty.rationale
        );
    }
    out.push_str("\n![How the penalty functions evolved over the rounds](penalties.svg)\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validation_columns_say_dash_for_no_days_and_the_figures_otherwise() {
        assert_eq!(
            validation_cells(&ValidationSummary::from_days(&[], 0)),
            "— | — | —"
        );
        let some = ValidationSummary {
            days: 30,
            cost_k_mean: 21.5,
            vvr_mean: 1e-3,
            bvr_mean: 0.0,
            voltage_violations: 4,
            branch_violations: 0,
            safe_days: 27,
        };
        assert_eq!(validation_cells(&some), "21.500 | 1.00e-3 | 27/30");
    }
}
