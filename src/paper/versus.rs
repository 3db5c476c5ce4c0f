//! Table III against the optimum: every row's test-day cost as a multiple of the day's
//! optimum, and on the validation days the mean cost, the mean of the ratios to each
//! day's own optimum, and the VVR. The learned rows average their seeds; MPC, the rule
//! and the optimum are one run each.

use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use crate::env::DayMetrics;

use super::comparators::{MpcRun, OptimaSummary};
use super::jobs::DesignRuns;

/// One line of the comparison (also `results.json`'s `against_optimum`, named as the
/// tables name the rows).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VersusRow {
    pub name: String,
    pub test_cost_k: f64,
    pub test_ratio: Option<f64>,
    pub test_vvr: f64,
    pub validation_cost_k: Option<f64>,
    pub validation_ratio: Option<f64>,
    pub validation_vvr: Option<f64>,
    pub note: String,
}

fn mean(xs: impl Iterator<Item = f64>) -> Option<f64> {
    let (mut s, mut n) = (0.0, 0usize);
    for x in xs {
        s += x;
        n += 1;
    }
    (n > 0).then(|| s / n as f64)
}

/// What the comparison is read against: the test day's optimum (AC cost) and each
/// validation day's, in the scenario's order.
pub struct Optima<'a> {
    pub test_k: Option<f64>,
    pub validation: Option<&'a OptimaSummary>,
}

impl Optima<'_> {
    /// `cost / optimum`; none where the optimum is a net income (≤ 0 k): a ratio of
    /// costs of different signs measures nothing (−5 k against an optimum of −6 k is
    /// 0.83 ×, dearer than the optimum but "below" it).
    fn test_ratio(&self, cost_k: f64) -> Option<f64> {
        self.test_k.filter(|&o| o > 0.0).map(|o| cost_k / o)
    }

    /// Mean over days of `cost[d] / optimum[d]`; none when a day's optimum is a net
    /// income (see [`Optima::test_ratio`]).
    fn validation_ratio(&self, costs: &[f64]) -> Option<f64> {
        let opt = self.validation?;
        if opt.days.len() != costs.len() || self.income_days() > 0 {
            return None;
        }
        mean(costs.iter().zip(&opt.days).map(|(c, o)| c / o.ac_cost_k))
    }

    /// The validation days whose optimum earns rather than costs (≤ 0 k).
    pub fn income_days(&self) -> usize {
        self.validation
            .map_or(0, |o| o.days.iter().filter(|d| d.ac_cost_k <= 0.0).count())
    }
}

/// The rows of the learned designs (and Fin. behind the shield).
pub fn design_rows(designs: &[DesignRuns], optima: &Optima<'_>) -> Vec<VersusRow> {
    let mut rows = Vec::new();
    for d in designs {
        let test = mean(d.seeds.iter().map(|s| s.test.cost_k)).unwrap_or(f64::NAN);
        let ratios: Vec<f64> = d
            .seeds
            .iter()
            .filter_map(|s| optima.validation_ratio(&s.validation_cost_k))
            .collect();
        rows.push(VersusRow {
            name: d.name.clone(),
            test_cost_k: test,
            test_ratio: optima.test_ratio(test),
            test_vvr: mean(d.seeds.iter().map(|s| s.test.vvr_mean)).unwrap_or(f64::NAN),
            validation_cost_k: mean(d.seeds.iter().flat_map(|s| s.validation_cost_k.clone())),
            validation_ratio: mean(ratios.into_iter()),
            validation_vvr: mean(d.seeds.iter().flat_map(|s| s.validation_vvr.clone())),
            note: format!("{} seeds", d.seeds.len()),
        });
    }
    for d in designs {
        let shielded: Vec<_> = d.seeds.iter().filter_map(|s| s.shielded.as_ref()).collect();
        if shielded.is_empty() {
            continue;
        }
        let test = mean(shielded.iter().map(|s| s.test.cost_k)).unwrap_or(f64::NAN);
        let val = mean(shielded.iter().map(|s| s.validation.mean_cost_k));
        rows.push(VersusRow {
            name: format!("{} + shield", d.name),
            test_cost_k: test,
            test_ratio: optima.test_ratio(test),
            test_vvr: mean(shielded.iter().map(|s| s.test.vvr_mean)).unwrap_or(f64::NAN),
            validation_cost_k: val,
            // The shielded runs keep the validation days' mean, not each day's cost.
            validation_ratio: None,
            validation_vvr: mean(shielded.iter().map(|s| s.validation.mean_vvr)),
            note: format!(
                "{} seeds; per-day validation costs not kept",
                shielded.len()
            ),
        });
    }
    rows
}

/// The row of one run on the test day and per validation day (MPC, the rule).
pub fn day_row(
    name: &str,
    test: &DayMetrics,
    validation: &[DayMetrics],
    optima: &Optima<'_>,
    note: String,
) -> VersusRow {
    let costs: Vec<f64> = validation.iter().map(|d| d.cost_k).collect();
    VersusRow {
        name: name.into(),
        test_cost_k: test.cost_k,
        test_ratio: optima.test_ratio(test.cost_k),
        test_vvr: test.vvr_mean,
        validation_cost_k: mean(costs.iter().copied()),
        validation_ratio: optima.validation_ratio(&costs),
        validation_vvr: mean(validation.iter().map(|d| d.vvr_mean)),
        note,
    }
}

/// The MPC's row, with its solve times in the note.
pub fn mpc_row(run: &MpcRun, optima: &Optima<'_>) -> VersusRow {
    let days: Vec<DayMetrics> = run.validation.iter().map(|d| d.metrics.clone()).collect();
    let c = &run.test.controller;
    let (v_mean, v_worst, v_day) = run.validation_solve_times();
    let note = format!(
        "solve {:.2} s per step (worst {:.2} s), {:.0} s per day on the test day; validation \
         {:.2} s (worst {:.2} s), {:.0} s per day{}",
        c.solve_time_mean_s,
        c.solve_time_max_s,
        c.day_time_s,
        v_mean,
        v_worst,
        v_day,
        match run.fine_steps {
            Some(n) => format!("; {n} steps modelled one by one, then hours"),
            None => String::new(),
        }
    );
    day_row(&mpc_label(run), &run.test.metrics, &days, optima, note)
}

/// `MPC (persistence)`.
pub fn mpc_label(run: &MpcRun) -> String {
    format!("MPC ({})", run.policy.trim_start_matches("mpc:"))
}

/// The optimum's own row: ratio 1 by definition, its VVR by the AC re-check.
pub fn optimum_row(test: Option<(f64, f64)>, optima: &Optima<'_>) -> Option<VersusRow> {
    let (cost, vvr) = test?;
    let v = optima.validation;
    let inexact = v.map_or(0, |o| o.days.iter().filter(|d| !d.exact).count());
    Some(VersusRow {
        name: "optimum".into(),
        test_cost_k: cost,
        test_ratio: Some(1.0),
        test_vvr: vvr,
        validation_cost_k: v.and_then(|o| mean(o.days.iter().map(|d| d.ac_cost_k))),
        validation_ratio: v.map(|_| 1.0),
        validation_vvr: v.and_then(|o| mean(o.days.iter().map(|d| d.vvr_mean))),
        note: match v {
            Some(o) => format!(
                "perfect foresight; validation days by {} ({inexact} of {} not exact)",
                o.solver,
                o.days.len()
            ),
            None => "perfect foresight".into(),
        },
    })
}

fn opt(x: Option<f64>, digits: usize) -> String {
    x.map_or("-".into(), |v| format!("{v:.digits$}"))
}

fn sci(x: Option<f64>) -> String {
    x.map_or("-".into(), |v| {
        if v == 0.0 {
            "0".into()
        } else {
            format!("{v:.1e}")
        }
    })
}

/// The comparison as a Markdown section (appended to table3.md); `income_days` of the
/// `days` validation days have an optimum that earns (their ratios are left out).
pub fn markdown(rows: &[VersusRow], days: usize, income_days: usize) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "\n## Against the optimum: the test day and the {days} validation days\n"
    );
    out.push_str(
        "| Row | Test cost (k) | × optimum | Test VVR | Validation mean cost (k) | mean × that day's optimum | Validation VVR | Note |\n",
    );
    out.push_str("|---|---|---|---|---|---|---|---|\n");
    for r in rows {
        let _ = writeln!(
            out,
            "| {} | {:.2} | {} | {} | {} | {} | {} | {} |",
            r.name,
            r.test_cost_k,
            opt(r.test_ratio, 3),
            sci(Some(r.test_vvr)),
            opt(r.validation_cost_k, 2),
            opt(r.validation_ratio, 3),
            sci(r.validation_vvr),
            r.note.replace('|', "/")
        );
    }
    out.push_str(
        "\nThe optimum is the perfect-foresight DistFlow optimum of each day, re-evaluated \
         with the AC power flow; MPC re-solves the same model every step from the measured \
         state with a forecast of the steps ahead; learned rows average their seeds.\n",
    );
    if income_days > 0 {
        let _ = writeln!(
            out,
            "\nOn {income_days} of the {days} validation days the optimum earns (a cost of \
             0 k or less): a ratio of costs says nothing there, so the ratio column is `-` \
             and the mean costs compare the rows (lower is better)."
        );
    }
    out
}

/// The comparison as CSV (full precision).
pub fn csv(rows: &[VersusRow]) -> String {
    let mut out = String::from(
        "row,test_cost_k,test_ratio,test_vvr,validation_cost_k,validation_ratio,validation_vvr\n",
    );
    let f = |x: Option<f64>| x.map_or(String::new(), |v| v.to_string());
    for r in rows {
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{}",
            r.name,
            r.test_cost_k,
            f(r.test_ratio),
            r.test_vvr,
            f(r.validation_cost_k),
            f(r.validation_ratio),
            f(r.validation_vvr)
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::paper::comparators::DayOptimum;

    fn optima(costs: &[f64]) -> OptimaSummary {
        OptimaSummary {
            solver: "test".into(),
            days: costs
                .iter()
                .enumerate()
                .map(|(k, &c)| DayOptimum {
                    day: format!("day {k}"),
                    objective_k: c,
                    ac_cost_k: c,
                    vvr_mean: 0.0,
                    exact: true,
                    finding: None,
                    solve_time_s: 0.0,
                })
                .collect(),
        }
    }

    #[test]
    fn ratios_to_the_optimum_only_where_every_optimum_is_a_cost() {
        let dear = optima(&[10.0, 20.0]);
        let o = Optima {
            test_k: Some(8.0),
            validation: Some(&dear),
        };
        assert_eq!(o.test_ratio(10.0), Some(1.25));
        assert_eq!(o.validation_ratio(&[11.0, 30.0]), Some((1.1 + 1.5) / 2.0));
        assert_eq!(o.income_days(), 0);

        // A day on which the optimum earns: −5 k against −6 k would read 0.83 ×.
        let earning = optima(&[10.0, -6.0]);
        let o = Optima {
            test_k: Some(-1.0),
            validation: Some(&earning),
        };
        assert_eq!(o.test_ratio(2.0), None);
        assert_eq!(o.validation_ratio(&[11.0, -5.0]), None);
        assert_eq!(o.income_days(), 1);
        let table = markdown(&[], 2, o.income_days());
        assert!(
            table.contains("On 1 of the 2 validation days the optimum earns"),
            "{table}"
        );
        assert!(!markdown(&[], 2, 0).contains("earns"));
    }
}
