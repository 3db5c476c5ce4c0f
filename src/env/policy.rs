//! Reference policies that need no learning, and [`run_day`].
//!
//! - [`IdlePolicy`]: DGs off (P = P_min = 0, Q = 0), batteries idle, PV at its available
//!   power with unity power factor (Q = 0). The "do nothing" floor.
//! - [`RulePolicy`], transparent rules a dispatcher would write down:
//!   - battery: charge at full power in the day's cheapest price hours (valley); in the
//!     dearest hours (peak) discharge the usable energy spread evenly over the peak steps
//!     still to come, `P = min(P_max, (SOC − SOC_min)·η·E / (n_peak_left·Δt))`;
//!     otherwise idle;
//!   - DG: full power when the buy price exceeds its cost per kWh, off otherwise (the
//!     ramp limit of the mapping makes it climb 0.2 MW per step);
//!   - reactive power (DG and PV): a linear volt-var droop on the device bus's voltage
//!     of the last power flow, `q = clamp((V_mid − V)/V_half, −1, 1)` with
//!     `V_mid = (V_min+V_max)/2`, `V_half = (V_max−V_min)/2`: full injection at
//!     `V ≤ V_min`, full absorption at `V ≥ V_max`. `q` scales `Q_max` (or `|Q_min|`) for
//!     a DG and the inverter's remaining circle `√(S_max² − P_av²)` for a PV.
//! - [`ConstantPolicy`]`(x)`: every action component equal to `x`.

use rand::rngs::StdRng;
use rand::SeedableRng;

use super::adn::{AdnEnv, DayChoice};
use super::days::Day;
use super::devices::clamp;
use super::error::EnvError;
use super::mapping::{inverse_affine, Setpoints};
use super::metrics::{DayMetrics, DaysSummary};
use super::safety::NoPenalty;
use super::scenario::Scenario;
use super::trace::TraceRow;
use std::sync::Arc;

/// A policy chooses the next action from the environment's current state.
pub trait Policy {
    /// Writes an action in [−1, 1]^n into `action` (length `env.action_dim()`).
    fn act(&mut self, env: &AdnEnv, action: &mut [f64]);
    fn name(&self) -> &str;
}

impl<P: Policy + ?Sized> Policy for Box<P> {
    fn act(&mut self, env: &AdnEnv, action: &mut [f64]) {
        (**self).act(env, action)
    }
    fn name(&self) -> &str {
        (**self).name()
    }
}

/// DGs off, batteries idle, PV at unity power factor.
#[derive(Clone, Copy, Debug, Default)]
pub struct IdlePolicy;

impl Policy for IdlePolicy {
    fn act(&mut self, env: &AdnEnv, action: &mut [f64]) {
        let dev = &env.scenario().devices;
        for (k, d) in dev.dgs.iter().enumerate() {
            action[dev.dg_p_slot(k)] = -1.0; // P_min
            action[dev.dg_q_slot(k)] = inverse_affine(0.0, d.q_min_mvar, d.q_max_mvar);
        }
        for (k, b) in dev.batteries.iter().enumerate() {
            action[dev.bess_slot(k)] = inverse_affine(0.0, b.p_min_mw, b.p_max_mw);
        }
        for k in 0..dev.pvs.len() {
            action[dev.pv_q_slot(k)] = 0.0; // middle of [−S_max, S_max]
        }
    }
    fn name(&self) -> &str {
        "idle"
    }
}

/// Every action component equal to the given value.
#[derive(Clone, Copy, Debug)]
pub struct ConstantPolicy(pub f64);

impl Policy for ConstantPolicy {
    fn act(&mut self, _env: &AdnEnv, action: &mut [f64]) {
        action.fill(self.0);
    }
    fn name(&self) -> &str {
        "constant"
    }
}

/// Price-driven battery and DG, volt-var droop for reactive power (see the module doc).
#[derive(Clone, Debug, Default)]
pub struct RulePolicy {
    sp: Setpoints,
}

impl RulePolicy {
    pub fn new() -> RulePolicy {
        RulePolicy::default()
    }
}

/// Droop output in [−1, 1]: +1 (inject) at or below V_min, −1 (absorb) at or above V_max.
fn droop(vm_pu: f64, v_min_pu: f64, v_max_pu: f64) -> f64 {
    let mid = 0.5 * (v_min_pu + v_max_pu);
    let half = 0.5 * (v_max_pu - v_min_pu);
    if half > 0.0 {
        clamp((mid - vm_pu) / half, -1.0, 1.0)
    } else {
        0.0
    }
}

impl Policy for RulePolicy {
    fn act(&mut self, env: &AdnEnv, action: &mut [f64]) {
        let scn = env.scenario();
        let dev = &scn.devices;
        if self.sp.dg_p_mw.len() != dev.dgs.len()
            || self.sp.bess_p_mw.len() != dev.batteries.len()
            || self.sp.pv_q_mvar.len() != dev.pvs.len()
        {
            self.sp = dev.zero_setpoints();
        }
        let prices = &env.profile().buy_price_per_kwh;
        let t = env.step_index().min(prices.len().saturating_sub(1));
        let buy = prices.get(t).copied().unwrap_or(0.0);
        let lo = prices.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = prices.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let valley = hi > lo && buy <= lo;
        let peak = hi > lo && buy >= hi;
        let peak_left = prices.iter().skip(t).filter(|&&p| p >= hi).count().max(1);
        let vm = env.vm_pu();
        let droop_at = |bus: usize| droop(vm[bus], scn.v_min_pu, scn.v_max_pu);

        for (k, d) in dev.dgs.iter().enumerate() {
            self.sp.dg_p_mw[k] = if buy > d.cost_per_kwh {
                d.p_max_mw
            } else {
                d.p_min_mw
            };
            let q = droop_at(d.bus.0);
            self.sp.dg_q_mvar[k] = if q >= 0.0 {
                q * d.q_max_mvar.max(0.0)
            } else {
                q * (-d.q_min_mvar).max(0.0)
            };
        }
        for (k, b) in dev.batteries.iter().enumerate() {
            let soc = env.soc_frac()[k];
            self.sp.bess_p_mw[k] = if valley {
                b.p_min_mw
            } else if peak {
                let usable_mwh = (soc - b.soc_min_frac).max(0.0) * b.energy_mwh * b.efficiency;
                b.p_max_mw.min(usable_mwh / (peak_left as f64 * scn.dt_h))
            } else {
                0.0
            };
        }
        for (k, p) in dev.pvs.iter().enumerate() {
            let p_av = env.pv_available_mw()[k];
            self.sp.pv_p_mw[k] = p_av;
            self.sp.pv_q_mvar[k] = droop_at(p.bus.0) * p.q_limit_mvar(p_av);
        }
        dev.setpoints_to_action(&self.sp, action);
    }
    fn name(&self) -> &str {
        "rule"
    }
}

/// A reference policy by name, as `rl2 simulate --policy` takes it: `idle`, `rule` or
/// `constant:X` with X in [−1, 1]. `None` for anything else.
pub fn policy_by_name(spec: &str) -> Option<Box<dyn Policy + Send>> {
    match spec {
        "idle" => Some(Box::new(IdlePolicy)),
        "rule" => Some(Box::new(RulePolicy::new())),
        _ => match spec.strip_prefix("constant:").map(str::parse::<f64>) {
            Some(Ok(x)) if (-1.0..=1.0).contains(&x) => Some(Box::new(ConstantPolicy(x))),
            _ => None,
        },
    }
}

/// Runs one whole named day under `policy`: the day's summary and its per-step trace.
/// Fails only if the profile data does not cover `day`.
pub fn run_day(
    env: &mut AdnEnv,
    policy: &mut dyn Policy,
    day: Day,
) -> Result<(DayMetrics, Vec<TraceRow>), EnvError> {
    env.scenario().check_day(day)?;
    // A named day draws nothing from the generator.
    env.reset(DayChoice::Named(day), &mut StdRng::seed_from_u64(0));
    let mut action = vec![0.0; env.action_dim()];
    let mut rows = Vec::with_capacity(env.scenario().steps);
    while !env.is_done() {
        policy.act(env, &mut action);
        env.step(&action);
        rows.push(TraceRow::from_step(env.last_result(), env.scenario()));
    }
    Ok((env.day_metrics(), rows))
}

/// The idle and rule policies on a day and over the scenario's validation days: the
/// yardsticks a learned policy's figures are read against.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Yardsticks {
    pub idle: DayMetrics,
    pub rule: DayMetrics,
    pub idle_validation: DaysSummary,
    pub rule_validation: DaysSummary,
}

impl Yardsticks {
    /// Runs both policies on `day` and on every validation day (noise-free).
    pub fn compute(scenario: Arc<Scenario>, day: Day) -> Result<Yardsticks, EnvError> {
        let mut env = AdnEnv::new(Arc::clone(&scenario), Arc::new(NoPenalty))?;
        let mut on = |policy: &mut dyn Policy| -> Result<(DayMetrics, DaysSummary), EnvError> {
            let (at_day, _) = run_day(&mut env, policy, day)?;
            let mut days = Vec::new();
            for d in scenario.validation_days() {
                days.push(run_day(&mut env, policy, *d)?.0);
            }
            Ok((at_day, DaysSummary::of(&days)))
        };
        let (idle, idle_validation) = on(&mut IdlePolicy)?;
        let (rule, rule_validation) = on(&mut RulePolicy::new())?;
        Ok(Yardsticks {
            idle,
            rule,
            idle_validation,
            rule_validation,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn droop_shape() {
        assert_eq!(droop(0.93, 0.95, 1.05), 1.0);
        assert_eq!(droop(1.07, 0.95, 1.05), -1.0);
        assert!(droop(1.0, 0.95, 1.05).abs() < 1e-12);
        assert!((droop(0.975, 0.95, 1.05) - 0.5).abs() < 1e-12);
    }
}
