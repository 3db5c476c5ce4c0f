//! The campaign's jobs for what an operator would run instead of a learned policy, and
//! for how far from optimal every row is on the held-out days:
//!
//! - `optima`: the in-process optimum (DistFlow relaxation, Clarabel, checked for
//!   exactness and re-evaluated with the AC power flow) of every validation day;
//! - `mpc/<forecast>`: the rolling-horizon MPC ([`crate::mpc`]) on the test day and on
//!   every validation day, with its solve times.
//!
//! Both write one file per day under their directory as each day ends (`days/<date>.json`)
//! and skip the days already there, so a killed job resumes at its first missing day;
//! `summary.json`, the job's done marker, is written last.

use std::path::Path;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::baseline;
use crate::env::{run_day, AdnEnv, Day, DayMetrics, NoPenalty, Scenario};
use crate::mpc::{MpcConfig, MpcPolicy, MpcSummary};
use crate::refine::persist::{read_json, write_json};
use crate::refine::RefineError;

/// The optimum of one day, as the report reads it.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct DayOptimum {
    pub day: String,
    /// The relaxation's objective, k (the MISOCP's optimum where `exact`).
    pub objective_k: f64,
    /// The schedule's cost by the AC power flow, k.
    pub ac_cost_k: f64,
    pub vvr_mean: f64,
    pub exact: bool,
    /// Where the relaxation is not exact, with the device and step.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub finding: Option<String>,
    pub solve_time_s: f64,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct OptimaSummary {
    pub solver: String,
    pub days: Vec<DayOptimum>,
}

/// One day of the MPC.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct MpcDay {
    pub metrics: DayMetrics,
    pub controller: MpcSummary,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct MpcRun {
    /// `mpc:<forecast>`.
    pub policy: String,
    /// `None`: every step of the horizon modelled on its own.
    pub fine_steps: Option<usize>,
    pub test: MpcDay,
    pub validation: Vec<MpcDay>,
}

impl MpcRun {
    /// Mean over the validation days of the mean solve time per step, and the worst.
    pub fn validation_solve_times(&self) -> (f64, f64, f64) {
        let n = self.validation.len().max(1) as f64;
        let mean = self
            .validation
            .iter()
            .map(|d| d.controller.solve_time_mean_s)
            .sum::<f64>()
            / n;
        let worst = self
            .validation
            .iter()
            .map(|d| d.controller.solve_time_max_s)
            .fold(0.0, f64::max);
        let day = self
            .validation
            .iter()
            .map(|d| d.controller.day_time_s)
            .sum::<f64>()
            / n;
        (mean, worst, day)
    }
}

/// A day's result from `dir/days/<day>.json`, or computed by `make` and written there.
fn cached_day<T: Serialize + serde::de::DeserializeOwned>(
    dir: &Path,
    day: Day,
    make: impl FnOnce() -> Result<T, RefineError>,
) -> Result<T, RefineError> {
    let file = dir.join("days").join(format!("{day}.json"));
    if let Ok(done) = read_json::<T>(&file) {
        return Ok(done);
    }
    let value = make()?;
    write_json(&file, &value)?;
    Ok(value)
}

fn baseline_error(day: Day, e: baseline::BaselineError) -> RefineError {
    RefineError::Campaign(format!("the optimum of {day}: {e}"))
}

/// The in-process optimum of `day`, re-evaluated with the AC power flow.
pub fn day_optimum(scenario: &Arc<Scenario>, day: Day) -> Result<DayOptimum, RefineError> {
    let model = baseline::build(scenario, day).map_err(|e| baseline_error(day, e))?;
    let solved = baseline::solve_in_process(&model).map_err(|e| baseline_error(day, e))?;
    let Some(schedule) = &solved.schedule else {
        return Err(RefineError::Campaign(format!(
            "the optimum of {day}: Clarabel ended with status {}",
            solved.run.status
        )));
    };
    let ev = baseline::evaluate(Arc::clone(scenario), day, schedule)
        .map_err(|e| baseline_error(day, e))?;
    let exactness = solved.exactness.as_ref();
    Ok(DayOptimum {
        day: day.to_string(),
        objective_k: schedule.objective_k,
        ac_cost_k: ev.ac_cost_k,
        vvr_mean: ev.metrics.vvr_mean,
        exact: exactness.is_some_and(|x| x.exact),
        finding: exactness.and_then(|x| x.finding.clone()),
        solve_time_s: solved.run.solve_time_s,
    })
}

/// The `optima` job: every validation day's optimum.
pub fn optima(scenario: &Arc<Scenario>, dir: &Path) -> Result<OptimaSummary, RefineError> {
    let mut days = Vec::new();
    for &day in scenario.validation_days() {
        days.push(cached_day(dir, day, || day_optimum(scenario, day))?);
    }
    Ok(OptimaSummary {
        solver: baseline::conic::CLARABEL.into(),
        days,
    })
}

/// The `mpc/<forecast>` job: the MPC on the test day and every validation day.
pub fn mpc(
    scenario: &Arc<Scenario>,
    forecast: &str,
    fine_steps: Option<usize>,
    dir: &Path,
) -> Result<MpcRun, RefineError> {
    let spec = format!("mpc:{forecast}");
    let config = MpcConfig::parse_with(&spec, None, fine_steps)
        .map_err(|e| RefineError::Campaign(e.to_string()))?;
    let mut env = AdnEnv::new(Arc::clone(scenario), Arc::new(NoPenalty))?;
    let mut one_day = |day: Day| -> Result<MpcDay, RefineError> {
        cached_day(dir, day, || {
            let mut policy = MpcPolicy::new(Arc::clone(scenario), config.clone());
            let (metrics, _) = run_day(&mut env, &mut policy, day)?;
            Ok(MpcDay {
                metrics,
                controller: policy.summary(),
            })
        })
    };
    let test = one_day(scenario.test_day())?;
    let mut validation = Vec::new();
    for &day in scenario.validation_days() {
        validation.push(one_day(day)?);
    }
    Ok(MpcRun {
        policy: spec,
        fine_steps,
        test,
        validation,
    })
}
