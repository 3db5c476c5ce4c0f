//! The Fig. 3-style picture of a run: each round's voltage penalty over V and branch
//! penalty over S, one colour per round, labelled with the round and its label.

use crate::penalty::{Limits, PenaltyKind, Program};
use crate::report::{self, PenaltyCurve};

use super::record::RoundRecord;
use super::RefineError;

const SAMPLES: usize = 301;

fn sample(program: &Program, lo: f64, hi: f64) -> Vec<(f64, f64)> {
    (0..SAMPLES)
        .map(|k| {
            let x = lo + (hi - lo) * k as f64 / (SAMPLES - 1) as f64;
            (x, program.eval(x))
        })
        .collect()
}

/// Two panels: voltage penalty over 0.85–1.15 pu with the allowed band shaded, branch
/// penalty over 0–2·S_max with S_max marked.
pub fn penalty_figure(rounds: &[RoundRecord], limits: &Limits) -> Result<String, RefineError> {
    let mut v_curves = Vec::new();
    let mut s_curves = Vec::new();
    for r in rounds {
        let label = format!("round {} ({})", r.round, r.label);
        let v = Program::compile(
            &r.design.voltage_penalty.formula,
            PenaltyKind::Voltage,
            limits,
        )?;
        let s = Program::compile(
            &r.design.branch_penalty.formula,
            PenaltyKind::Branch,
            limits,
        )?;
        v_curves.push(PenaltyCurve {
            label: label.clone(),
            points: sample(&v, 0.85, 1.15),
        });
        s_curves.push(PenaltyCurve {
            label,
            points: sample(&s, 0.0, 2.0 * limits.s_max_mva),
        });
    }
    let v_chart = report::penalty_evolution_chart(
        "Voltage penalty per bus, by round",
        "bus voltage V (pu)",
        "β_V·C_V(V)",
        &v_curves,
        Some((
            limits.v_min_pu,
            limits.v_max_pu,
            format!("allowed band {}–{} pu", limits.v_min_pu, limits.v_max_pu),
        )),
        None,
    );
    let s_chart = report::penalty_evolution_chart(
        "Branch penalty per branch, by round",
        "branch apparent power S (MVA)",
        "β_brch·C_brch(S)",
        &s_curves,
        None,
        Some((
            limits.s_max_mva,
            format!("S_max = {} MVA", limits.s_max_mva),
        )),
    );
    Ok(report::render(&[v_chart, s_chart]))
}
