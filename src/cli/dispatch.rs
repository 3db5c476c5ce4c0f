//! The dispatch figure of `rl2 test --figure`: a trained policy's day beside the rule
//! policy's and, when given, the MISOCP schedule's (re-run through the environment, so
//! all are measured by the same AC power flow) and an MPC's day.

use std::path::Path;
use std::sync::Arc;

use rand::SeedableRng;

use super::fail;
use super::CliError;
use crate::env::{
    run_day, AdnEnv, Day, DayChoice, NoPenalty, RulePolicy, Scenario, Setpoints, TraceRow,
};
use crate::report::{dispatch_charts, render, DispatchDay};

/// A day's trace as the figure's series.
fn dispatch_day(name: &str, scenario: &Scenario, rows: &[TraceRow]) -> DispatchDay {
    let per = |pick: &dyn Fn(&TraceRow) -> &Vec<f64>, n: usize| -> Vec<Vec<f64>> {
        (0..n)
            .map(|k| {
                rows.iter()
                    .map(|r| pick(r).get(k).copied().unwrap_or(f64::NAN))
                    .collect()
            })
            .collect()
    };
    let dev = &scenario.devices;
    DispatchDay {
        name: name.to_string(),
        hour: rows.iter().map(|r| r.step as f64 * scenario.dt_h).collect(),
        dg_p_mw: per(&|r| &r.setpoints.dg_p_mw, dev.dgs.len()),
        bess_p_mw: per(&|r| &r.setpoints.bess_p_mw, dev.batteries.len()),
        soc_frac: per(&|r| &r.soc_frac, dev.batteries.len()),
        min_vm_pu: rows.iter().map(|r| r.min_vm_pu).collect(),
    }
}

/// The schedule of a `rl2 baseline` result file (`schedule.setpoints`) run through the
/// environment on `day`.
fn misocp_trace(
    scenario: &Arc<Scenario>,
    day: Day,
    path: &Path,
) -> Result<Vec<TraceRow>, CliError> {
    let at = path.display();
    let text = std::fs::read_to_string(path).map_err(|e| fail(format!("cannot read {at}: {e}")))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| fail(format!("{at}: not valid JSON: {e}")))?;
    if let Some(d) = v.get("day").and_then(|d| d.as_str()) {
        if d != day.to_string() {
            return Err(fail(format!(
                "{at}: field `day`: the schedule is for {d}, the figure for {day}"
            )));
        }
    }
    let setpoints: Vec<Setpoints> = v
        .pointer("/schedule/setpoints")
        .cloned()
        .map(serde_json::from_value)
        .ok_or_else(|| {
            fail(format!(
                "{at}: no field `schedule.setpoints` (a `rl2 baseline --solve` result)"
            ))
        })?
        .map_err(|e| fail(format!("{at}: field `schedule.setpoints`: {e}")))?;
    if setpoints.len() != scenario.steps {
        return Err(fail(format!(
            "{at}: field `schedule.setpoints`: {} steps, the day has {}",
            setpoints.len(),
            scenario.steps
        )));
    }
    let mut env = AdnEnv::new(Arc::clone(scenario), Arc::new(NoPenalty))?;
    env.reset(
        DayChoice::Named(day),
        &mut rand::rngs::StdRng::seed_from_u64(0),
    );
    Ok(setpoints
        .iter()
        .map(|sp| TraceRow::from_step(env.step_setpoints(sp), scenario))
        .collect())
}

/// The figure as SVG: `agent` (its trace on `day`), the rule policy, and the MISOCP
/// schedule of `misocp` if given.
pub(crate) fn dispatch_figure(
    scenario: &Arc<Scenario>,
    day: Day,
    agent: (&str, &[TraceRow]),
    misocp: Option<&Path>,
    mpc: Option<(&str, &[TraceRow])>,
) -> Result<String, CliError> {
    let mut env = AdnEnv::new(Arc::clone(scenario), Arc::new(NoPenalty))?;
    let (_, rule_rows) = run_day(&mut env, &mut RulePolicy::new(), day)?;
    let mut days = vec![
        dispatch_day(agent.0, scenario, agent.1),
        dispatch_day("rule policy", scenario, &rule_rows),
    ];
    if let Some(p) = misocp {
        days.push(dispatch_day(
            "MISOCP",
            scenario,
            &misocp_trace(scenario, day, p)?,
        ));
    }
    if let Some((name, rows)) = mpc {
        days.push(dispatch_day(name, scenario, rows));
    }
    let profile = scenario.day_profile(day);
    let price: Vec<(f64, f64)> = profile
        .buy_price_per_kwh
        .iter()
        .enumerate()
        .map(|(t, p)| (t as f64 * scenario.dt_h, *p))
        .collect();
    let title = format!("{} {day}: dispatch", scenario.name);
    Ok(render(&dispatch_charts(
        &title,
        &price,
        &days,
        (scenario.v_min_pu, scenario.v_max_pu),
    )))
}
