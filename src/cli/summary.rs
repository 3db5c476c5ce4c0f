//! What the commands that test a policy print beside its day: the shield's line and the
//! idle and rule policies' yardsticks.

use crate::env::{DayMetrics, DaysSummary, ShieldSummary, Yardsticks};

/// What the shield did, in one line.
pub(crate) fn print_shield(label: &str, s: &ShieldSummary) {
    println!(
        "  shield ({label}) {} interventions in {} steps, {} unsafe; mean move {:.3} (action units), cost change {:+.3} k",
        s.interventions, s.steps, s.unsafe_steps, s.mean_action_distance, s.cost_change_k
    );
}

/// The agent beside the idle and rule policies, on the test day and the validation days.
pub(crate) fn print_yardsticks(test: &DayMetrics, validation: &DaysSummary, y: &Yardsticks) {
    println!(
        "  yardsticks          {:>14} {:>10} {:>10}   (cost k · VVR; validation: mean of {} days)",
        "agent", "rule", "idle", validation.days
    );
    let row = |label: &str, v: [f64; 3], digits: usize| {
        println!(
            "    {label:<17} {:>14.digits$} {:>10.digits$} {:>10.digits$}",
            v[0], v[1], v[2]
        );
    };
    row(
        "test day cost",
        [test.cost_k, y.rule.cost_k, y.idle.cost_k],
        2,
    );
    row(
        "test day VVR",
        [test.vvr_mean, y.rule.vvr_mean, y.idle.vvr_mean],
        5,
    );
    let (rv, iv) = (&y.rule_validation, &y.idle_validation);
    row(
        "validation cost",
        [validation.mean_cost_k, rv.mean_cost_k, iv.mean_cost_k],
        2,
    );
    row(
        "validation VVR",
        [validation.mean_vvr, rv.mean_vvr, iv.mean_vvr],
        5,
    );
}
