//! Rolling-horizon model predictive control: what a distribution operator runs instead
//! of a learned policy, as a [`Policy`] the environment judges exactly as it judges an
//! agent (its AC power flow, its cost, its violation counts).
//!
//! At every step the controller builds the DistFlow model ([`crate::baseline`]) over the
//! steps from now to the end of the day (or `horizon` steps), from the environment's true
//! state: the batteries' SOC, the DGs' last set-points (for the ramps), the step's
//! measured loads and PV; the steps ahead come from a [`Forecast`]. It solves the
//! relaxation in-process (Clarabel) and applies the first step's set-points. With
//! `replan_every` N > 1 it solves at every N-th step only and applies the plan's
//! set-points of the steps in between (the steps modelled one by one): a quarter of the
//! solves at N = 4, for a controller that sees each new measurement only when it
//! re-plans (`replan_offset` moves the solves to the steps offset + j·N). With
//! `fine_steps` the steps after them merge into blocks of `far_block_hours`, and with
//! [`FarModel::Balance`] those blocks drop the feeder and keep one energy balance each
//! (see [`crate::baseline::FarBalance`]): the settings are in [`MpcConfig`].
//!
//! The voltage band is soft in the controller's model (a slack of `slack_cost` k per pu²
//! of squared voltage), and so is each branch's capacity: a step whose hard band cannot be met from the measured state (a
//! load the forecast missed, against the DGs' ramp limits) must not stop the day. The
//! step is recorded with its slack, and the environment counts the violations as it
//! counts an agent's. A solve that fails (numerical trouble) holds the last set-points
//! and is recorded as a fallback.
//!
//! `mpc` sits above `env` and `baseline`: the MDP knows no optimiser.

mod config;
pub mod forecast;

use std::fmt;
use std::sync::Arc;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::baseline::{
    build_with, solve_in_process_with, BaselineError, DayData, FarBalance, ModelOptions,
};
use crate::env::{AdnEnv, Day, EnvError, Policy, Scenario, Setpoints};

pub use config::{FarModel, MpcConfig};
pub use forecast::{profile_forecast, DayAhead, Forecast};

/// k per pu² of squared voltage outside the band: a 0.001 pu violation (about 0.002 pu²)
/// costs 2 k, more than any one step's operating cost, so the slack is used only where
/// the band cannot be met.
pub const DEFAULT_SLACK_COST: f64 = 1000.0;

/// k per MVA² of apparent power squared above a branch's rating: 0.1 MVA over a 5 MVA
/// rating (about 1 MVA²) costs 100 k.
pub const DEFAULT_CAPACITY_SLACK_COST: f64 = 100.0;

/// Above this slack (pu² or MVA²), a step is recorded as relaxed (below it is solver
/// tolerance).
const SLACK_REPORTED: f64 = 1e-6;

#[derive(Debug)]
pub enum MpcError {
    UnknownForecast(String),
    BadHorizon(String),
    BadReplan(String),
    Baseline(BaselineError),
    Env(EnvError),
}

impl fmt::Display for MpcError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MpcError::UnknownForecast(s) => write!(
                f,
                "unknown MPC forecast `{s}`: use oracle, persistence, profile, blend:H (H > 0 hours) or \
                 noisy:SIGMA \
                 (SIGMA in [0, 1])"
            ),
            MpcError::BadHorizon(m) => write!(f, "MPC horizon: {m}"),
            MpcError::BadReplan(m) => write!(f, "MPC re-planning: {m}"),
            MpcError::Baseline(e) => write!(f, "MPC: {e}"),
            MpcError::Env(e) => write!(f, "MPC: {e}"),
        }
    }
}

impl std::error::Error for MpcError {}

impl From<BaselineError> for MpcError {
    fn from(e: BaselineError) -> Self {
        MpcError::Baseline(e)
    }
}

impl From<EnvError> for MpcError {
    fn from(e: EnvError) -> Self {
        MpcError::Env(e)
    }
}

/// What the controller did at one step.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct MpcStep {
    pub step: usize,
    /// Steps of the day the model covers (the current one included).
    pub horizon: usize,
    /// The model's periods: `horizon` less the far steps merged into blocks (0 where the
    /// step did not solve).
    pub periods: usize,
    /// Clarabel's status.
    pub status: String,
    /// Clarabel's own time, and the whole step's (model building included), s.
    pub solve_time_s: f64,
    pub wall_time_s: f64,
    /// The largest slack of the voltage band at the current step, pu² (0: band met).
    pub band_slack_pu2: f64,
    /// The largest slack of a branch's capacity at the current step, MVA² (0: met).
    pub capacity_slack_mva2: f64,
    /// Why the last set-points were held instead, when the solve gave nothing.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fallback: Option<String>,
    /// The step whose plan gave this step's set-points, when it did not solve itself
    /// (`replan_every` > 1).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub planned_at: Option<usize>,
}

/// A day of the controller in figures.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct MpcSummary {
    pub forecast: String,
    pub steps: usize,
    pub solve_time_mean_s: f64,
    pub solve_time_max_s: f64,
    /// Σ of the steps' wall time (model building and solving), s.
    pub day_time_s: f64,
    /// Steps whose hard band or capacity could not be met in the model (a slack was
    /// used).
    pub relaxed_steps: usize,
    pub fallback_steps: usize,
}

/// The controller as a policy (see the module doc).
pub struct MpcPolicy {
    scenario: Arc<Scenario>,
    config: MpcConfig,
    name: String,
    day: Option<Day>,
    /// The day's noise-free data (the oracle's truth, the prices, the devices).
    base: Option<DayData>,
    ahead: DayAhead,
    log: Vec<MpcStep>,
    /// The last solve's set-points of its fine steps, from step `plan_from` on.
    plan: Vec<Setpoints>,
    plan_from: usize,
}

impl MpcPolicy {
    pub fn new(scenario: Arc<Scenario>, config: MpcConfig) -> MpcPolicy {
        let mut name = format!("mpc:{}", config.forecast.name());
        if let Some(h) = config.horizon {
            name.push_str(&format!("@{h}"));
        }
        MpcPolicy {
            scenario,
            config,
            name,
            day: None,
            base: None,
            ahead: DayAhead::default(),
            log: Vec::new(),
            plan: Vec::new(),
            plan_from: 0,
        }
    }

    /// The steps of the current (or last) day.
    pub fn log(&self) -> &[MpcStep] {
        &self.log
    }

    pub fn summary(&self) -> MpcSummary {
        let n = self.log.len();
        // The mean over the steps that solved (or tried to), not those that followed a plan.
        let solving = self.log.iter().filter(|s| s.planned_at.is_none()).count();
        let times = self.log.iter().map(|s| s.solve_time_s);
        MpcSummary {
            forecast: self.config.forecast.name(),
            steps: n,
            solve_time_mean_s: times.clone().sum::<f64>() / solving.max(1) as f64,
            solve_time_max_s: times.fold(0.0, f64::max),
            day_time_s: self.log.iter().map(|s| s.wall_time_s).sum(),
            relaxed_steps: self
                .log
                .iter()
                .filter(|s| {
                    s.band_slack_pu2 > SLACK_REPORTED || s.capacity_slack_mva2 > SLACK_REPORTED
                })
                .count(),
            fallback_steps: self.log.iter().filter(|s| s.fallback.is_some()).count(),
        }
    }

    fn start_day(&mut self, day: Day) -> Result<(), MpcError> {
        self.scenario.check_day(day)?;
        let base = DayData::from_scenario(&self.scenario, day)?;
        self.ahead = match self.config.forecast {
            Forecast::Profile | Forecast::Blend { .. } => profile_forecast(&self.scenario, day),
            Forecast::Noisy { sigma } => {
                forecast::noisy_forecast(&self.scenario.day_profile(day), day, sigma)
            }
            Forecast::Oracle | Forecast::Persistence => DayAhead::default(),
        };
        self.base = Some(base);
        self.day = Some(day);
        self.log.clear();
        self.plan.clear();
        Ok(())
    }

    /// The model of the steps from `t` on, from the env's state and the forecast.
    fn horizon_data(&self, env: &AdnEnv, base: &DayData, t: usize) -> DayData {
        let h = self
            .config
            .horizon
            .unwrap_or(base.steps)
            .min(base.steps - t);
        // The step's measured bus loads, then the forecast's.
        let (pd_now, qd_now) = env.loads_mw();
        let pv_now = env.pv_available_mw();
        // `blend`: the weight of the measured deviation from the profile `i` steps ahead.
        let kept = |i: usize| match self.config.forecast {
            Forecast::Blend { half_life_h } => 0.5f64.powf(i as f64 * base.dt_h / half_life_h),
            _ => 0.0,
        };
        let blend = |profile: &[f64], profile_now: &[f64], now: &[f64], w: f64| -> Vec<f64> {
            let deviation = now.iter().zip(profile_now).map(|(m, p)| m - p);
            profile
                .iter()
                .zip(deviation)
                .map(|(p, e)| p + w * e)
                .collect()
        };
        let ahead = |s: usize| -> (Vec<f64>, Vec<f64>) {
            match self.config.forecast {
                Forecast::Oracle => (base.load_p_mw[s].clone(), base.load_q_mvar[s].clone()),
                Forecast::Persistence => (pd_now.to_vec(), qd_now.to_vec()),
                Forecast::Profile | Forecast::Noisy { .. } => (
                    self.ahead.load_p_mw[s].clone(),
                    self.ahead.load_q_mvar[s].clone(),
                ),
                Forecast::Blend { .. } => {
                    let w = kept(s - t);
                    (
                        blend(
                            &self.ahead.load_p_mw[s],
                            &self.ahead.load_p_mw[t],
                            pd_now,
                            w,
                        ),
                        blend(
                            &self.ahead.load_q_mvar[s],
                            &self.ahead.load_q_mvar[t],
                            qd_now,
                            w,
                        ),
                    )
                }
            }
        };
        let mut d = base.clone();
        d.day = format!("{}_t{t:03}", base.day);
        d.steps = h;
        let rows: Vec<(Vec<f64>, Vec<f64>)> = (0..h)
            .map(|i| {
                if i == 0 {
                    (pd_now.to_vec(), qd_now.to_vec())
                } else {
                    ahead(t + i)
                }
            })
            .collect();
        (d.load_p_mw, d.load_q_mvar) = rows.into_iter().unzip();
        for (k, pv) in d.pvs.iter_mut().enumerate() {
            let truth = &base.pvs[k].p_available_mw;
            let ahead_pv = |s: usize| match self.config.forecast {
                Forecast::Oracle => truth[s],
                Forecast::Persistence => pv_now[k],
                Forecast::Profile | Forecast::Noisy { .. } => {
                    self.ahead.pv_frac[k][s] * pv.s_max_mva
                }
                Forecast::Blend { .. } => {
                    let profile = |x: usize| self.ahead.pv_frac[k][x] * pv.s_max_mva;
                    let w = kept(s - t);
                    (profile(s) + w * (pv_now[k] - profile(t))).clamp(0.0, pv.s_max_mva)
                }
            };
            pv.p_available_mw = (0..h)
                .map(|i| if i == 0 { pv_now[k] } else { ahead_pv(t + i) })
                .collect();
        }
        d.buy_price_per_kwh = base.buy_price_per_kwh[t..t + h].to_vec();
        d.sell_price_per_kwh = base.sell_price_per_kwh[t..t + h].to_vec();
        for (g, p) in d.dgs.iter_mut().zip(&env.last_setpoints().dg_p_mw) {
            g.p_initial_mw = *p;
        }
        for (b, soc) in d.batteries.iter_mut().zip(env.soc_frac()) {
            b.soc_initial_frac = *soc;
        }
        if let Some(fine) = self.config.fine_steps {
            let per_hour = ((1.0 / d.dt_h).round() as usize).max(1);
            merge_far_steps(
                &mut d,
                t,
                fine,
                per_hour * self.config.far_block_hours.max(1),
            );
        }
        d
    }

    /// Solves the step's model: the set-points of its first `replan_every` steps (empty
    /// when the solve gave none) and the step's record.
    fn plan(
        &self,
        env: &AdnEnv,
        base: &DayData,
        t: usize,
    ) -> Result<(Vec<Setpoints>, MpcStep), MpcError> {
        let start = Instant::now();
        let data = self.horizon_data(env, base, t);
        let horizon = (0..data.steps).map(|i| data.span(i)).sum();
        let periods = data.steps;
        let far_balance = match (self.config.far_model, self.config.fine_steps) {
            (FarModel::Balance, Some(fine)) => Some(FarBalance {
                from_step: fine.max(1),
            }),
            _ => None,
        };
        let model = build_with(
            data,
            ModelOptions {
                voltage_slack: Some(self.config.slack_cost),
                capacity_slack: Some(DEFAULT_CAPACITY_SLACK_COST),
                far_balance,
            },
        )?;
        let solved = solve_in_process_with(&model, self.config.effort)?;
        let value = |k: &crate::baseline::VarId| solved.run.x.get(k.0).copied().unwrap_or(0.0);
        let band_slack_pu2 = model.steps[0]
            .v_slack
            .iter()
            .flatten()
            .map(value)
            .fold(0.0, f64::max);
        let capacity_slack_mva2 = model.steps[0].s_slack.iter().map(value).fold(0.0, f64::max);
        let mut record = MpcStep {
            step: t,
            horizon,
            periods,
            status: solved.run.status.clone(),
            solve_time_s: solved.run.solve_time_s,
            wall_time_s: 0.0,
            band_slack_pu2,
            capacity_slack_mva2,
            fallback: None,
            planned_at: None,
        };
        // The first steps of the plan are steps of the day one by one (merging starts
        // after `fine_steps`, and `replan_every` is at most that).
        let first: Vec<Setpoints> = solved
            .schedule
            .map(|s| {
                s.setpoints
                    .into_iter()
                    .take(self.config.replan_every.max(1))
                    .collect()
            })
            .unwrap_or_default();
        if first.is_empty() {
            record.fallback = Some(format!("Clarabel: {}", solved.run.status));
            record.band_slack_pu2 = 0.0;
            record.capacity_slack_mva2 = 0.0;
        }
        record.wall_time_s = start.elapsed().as_secs_f64();
        Ok((first, record))
    }
}

impl Policy for MpcPolicy {
    fn act(&mut self, env: &AdnEnv, action: &mut [f64]) {
        let t = env.step_index();
        let dev = &env.scenario().devices;
        let hold = |action: &mut [f64]| dev.setpoints_to_action(env.last_setpoints(), action);
        if t == 0 || self.day != Some(env.day()) {
            if let Err(e) = self.start_day(env.day()) {
                self.base = None;
                self.log.push(fallback_step(t, e.to_string()));
                return hold(action);
            }
        }
        // start_day succeeded for this day (it retries every step until it does).
        let Some(base) = self.base.as_ref() else {
            return hold(action);
        };
        let since = t.wrapping_sub(self.plan_from);
        let every = self.config.replan_every.max(1);
        let offset = self.config.replan_offset % every;
        let solve_step = t == 0 || (t >= offset && (t - offset).is_multiple_of(every));
        if since > 0 && since < self.plan.len() && !solve_step {
            dev.setpoints_to_action(&self.plan[since], action);
            self.log.push(MpcStep {
                step: t,
                horizon: 0,
                periods: 0,
                status: "planned".into(),
                solve_time_s: 0.0,
                wall_time_s: 0.0,
                band_slack_pu2: 0.0,
                capacity_slack_mva2: 0.0,
                fallback: None,
                planned_at: Some(self.plan_from),
            });
            return;
        }
        self.plan.clear();
        match self.plan(env, base, t) {
            Ok((plan, record)) if !plan.is_empty() => {
                dev.setpoints_to_action(&plan[0], action);
                self.plan = plan;
                self.plan_from = t;
                self.log.push(record);
            }
            Ok((_, record)) => {
                hold(action);
                self.log.push(record);
            }
            Err(e) => {
                hold(action);
                self.log.push(fallback_step(t, e.to_string()));
            }
        }
    }

    fn name(&self) -> &str {
        &self.name
    }
}

/// Merges the steps of `d` (whose first step is step `t` of the day) after the first
/// `fine` into blocks of `per_hour` steps that end on the hour, each block the mean of
/// its steps (loads, PV, prices) spanning their time (see [`DayData::step_span`]).
fn merge_far_steps(d: &mut DayData, t: usize, fine: usize, per_hour: usize) {
    let h = d.steps;
    let mut groups: Vec<(usize, usize)> = Vec::new();
    let mut i = 0;
    while i < h {
        let len = if i < fine.max(1) {
            1
        } else {
            (per_hour - (t + i) % per_hour).min(h - i)
        };
        groups.push((i, len));
        i += len;
    }
    if groups.len() == h {
        return;
    }
    let mean = |v: &[f64]| -> Vec<f64> {
        groups
            .iter()
            .map(|&(a, n)| v[a..a + n].iter().sum::<f64>() / n as f64)
            .collect()
    };
    let mean_rows = |v: &[Vec<f64>]| -> Vec<Vec<f64>> {
        groups
            .iter()
            .map(|&(a, n)| {
                let mut row = v[a].clone();
                for r in &v[a + 1..a + n] {
                    row.iter_mut().zip(r).for_each(|(x, y)| *x += y);
                }
                row.iter_mut().for_each(|x| *x /= n as f64);
                row
            })
            .collect()
    };
    d.load_p_mw = mean_rows(&d.load_p_mw);
    d.load_q_mvar = mean_rows(&d.load_q_mvar);
    d.buy_price_per_kwh = mean(&d.buy_price_per_kwh);
    d.sell_price_per_kwh = mean(&d.sell_price_per_kwh);
    for pv in &mut d.pvs {
        pv.p_available_mw = mean(&pv.p_available_mw);
    }
    d.step_span = groups.iter().map(|g| g.1).collect();
    d.steps = groups.len();
}

fn fallback_step(t: usize, why: String) -> MpcStep {
    MpcStep {
        step: t,
        horizon: 0,
        periods: 0,
        status: "not solved".into(),
        solve_time_s: 0.0,
        wall_time_s: 0.0,
        band_slack_pu2: 0.0,
        capacity_slack_mva2: 0.0,
        fallback: Some(why),
        planned_at: None,
    }
}
