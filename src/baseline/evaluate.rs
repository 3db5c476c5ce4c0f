//! The AC re-check of a MISOCP schedule: the set-points of every step go through
//! [`AdnEnv::step_setpoints`] on the named day (rl2's own Newton–Raphson power flow, the
//! env's equipment clipping and cost), so the optimum is measured by the same physics
//! and the same bookkeeping as the RL agents. Reported beside the env's [`DayMetrics`]:
//! how far the env had to clip the schedule (zero for a schedule that meets eqs. 9–15)
//! and how far the DistFlow voltages `√v` are from the AC ones.

use std::sync::Arc;

use rand::rngs::StdRng;
use rand::SeedableRng;
use serde::Serialize;

use crate::env::{AdnEnv, Day, DayChoice, DayMetrics, NoPenalty, Scenario, Setpoints};

use super::schedule::Schedule;
use super::BaselineError;

#[derive(Clone, Debug, Serialize)]
pub struct Evaluation {
    /// The env's day summary: cost, VVR, BVR, violation times, extreme voltages.
    pub metrics: DayMetrics,
    /// The day's operating cost by the AC power flow, k (= `metrics.cost_k`).
    pub ac_cost_k: f64,
    /// Per step: AC cost (k) and substation import (MW).
    pub step_cost_k: Vec<f64>,
    pub p0_ac_mw: Vec<f64>,
    /// The largest change the env's equipment clipping made to a set-point (MW or MVAr).
    pub max_clip: f64,
    /// max over steps and buses of |V_AC − √v_DistFlow|, pu.
    pub max_vm_diff_pu: f64,
    /// max over steps of |P0_AC − P0_DistFlow|, MW.
    pub max_p0_diff_mw: f64,
}

fn max_diff(a: &Setpoints, b: &Setpoints) -> f64 {
    let pairs = [
        (&a.dg_p_mw, &b.dg_p_mw),
        (&a.dg_q_mvar, &b.dg_q_mvar),
        (&a.bess_p_mw, &b.bess_p_mw),
        (&a.pv_q_mvar, &b.pv_q_mvar),
    ];
    pairs
        .iter()
        .flat_map(|(x, y)| x.iter().zip(y.iter()).map(|(p, q)| (p - q).abs()))
        .fold(0.0, f64::max)
}

/// Runs `schedule` through the env on `day` and measures it.
pub fn evaluate(
    scenario: Arc<Scenario>,
    day: Day,
    schedule: &Schedule,
) -> Result<Evaluation, BaselineError> {
    scenario.check_day(day)?;
    if schedule.setpoints.len() != scenario.steps {
        return Err(BaselineError::Evaluation {
            step: schedule.setpoints.len().min(scenario.steps),
            message: format!(
                "the schedule has {} steps, the day {}",
                schedule.setpoints.len(),
                scenario.steps
            ),
        });
    }
    let mut env = AdnEnv::new(scenario, Arc::new(NoPenalty))?;
    // A named day has no noise; the generator is never drawn from.
    env.reset(DayChoice::Named(day), &mut StdRng::seed_from_u64(0));
    let mut out = Evaluation {
        metrics: env.day_metrics(),
        ac_cost_k: 0.0,
        step_cost_k: Vec::with_capacity(schedule.setpoints.len()),
        p0_ac_mw: Vec::with_capacity(schedule.setpoints.len()),
        max_clip: 0.0,
        max_vm_diff_pu: 0.0,
        max_p0_diff_mw: 0.0,
    };
    for (t, sp) in schedule.setpoints.iter().enumerate() {
        let r = env.step_setpoints(sp);
        if r.pf_failed {
            return Err(BaselineError::Evaluation {
                step: t,
                message: format!(
                    "the AC power flow did not converge ({} iterations)",
                    r.pf_iterations
                ),
            });
        }
        out.max_clip = out.max_clip.max(max_diff(sp, &r.setpoints));
        out.step_cost_k.push(r.cost_k);
        out.p0_ac_mw.push(r.p0_mw);
        out.max_p0_diff_mw = out.max_p0_diff_mw.max((r.p0_mw - schedule.p0_mw[t]).abs());
        let vm_diff = env
            .vm_pu()
            .iter()
            .zip(&schedule.vm_pu[t])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        out.max_vm_diff_pu = out.max_vm_diff_pu.max(vm_diff);
    }
    out.metrics = env.day_metrics();
    out.ac_cost_k = out.metrics.cost_k;
    Ok(out)
}
