//! The energy-management MDP (paper Section III.A) on one feeder.
//!
//! One episode is one day of `T` steps. A step:
//! 1. maps the action to set-points and applies the equipment constraints
//!    ([`mapping`](super::mapping));
//! 2. sets the bus loads `P_base,i · f_t · ε_i,t` (ε = 1 except on training days) and the
//!    device injections, and solves the AC power flow (warm start from the previous step;
//!    flat start at reset);
//! 3. computes the cost (eqs. 6–8) with `P_0` from the power flow, `r = −cost` (eq. 23),
//!    the penalties and `r' = β_r·r − ΣC_V/|N| − ΣC_brch/|E|` (eq. 24), VVR and BVR
//!    (eqs. 32–33), the SOC update (eq. 15) and the next observation.
//!
//! The episode is truncated after step `T` (`truncated = true`). If the power flow does
//! not converge, the episode is terminated (`terminated = pf_failed = true`): the step's
//! cost uses the lossless estimate `P_0 = ΣP_L − ΣP_gen`, both penalty terms are 0, and
//! `r' = β_r·r − pf_failure_penalty_per_step · (T − t)` for the failing step t
//! (0-based), i.e. as if each remaining step of the day carried that penalty, so that
//! crashing the grid is never cheaper than finishing the day. The observation then keeps
//! the last converged voltages (never NaN). A step after the episode ended is a no-op
//! that returns the last result again.
//!
//! Everything is allocated in `new`; `reset` and `step` only overwrite buffers.

use std::sync::Arc;

use rand::rngs::StdRng;
use rand::Rng;
use rand_distr::{Distribution, Normal};

use crate::grid::{PfOptions, PowerFlow, Start};

use super::days::Day;
use super::devices::clamp;
use super::error::EnvError;
use super::mapping::Setpoints;
use super::metrics::{DayMetrics, MetricsAcc};
use super::observation::{ObsInputs, ObservationLayout, ObservationSet};
use super::safety::SafetyPenalty;
use super::scenario::{DayProfile, Scenario};

mod step;

pub use step::StepResult;

/// Which day an episode runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DayChoice {
    /// A given day, noise-free.
    Named(Day),
    /// A training day drawn uniformly, with the scenario's load noise.
    Training,
}

/// The environment. `Send`; clone a scenario `Arc` to run several in parallel.
pub struct AdnEnv {
    scenario: Arc<Scenario>,
    penalty: Arc<dyn SafetyPenalty>,
    pf: PowerFlow,
    layout: ObservationLayout,
    day: Day,
    profile: DayProfile,
    /// Load multiplier per (step, bus), row-major by step.
    noise: Vec<f64>,
    t: usize,
    done: bool,
    soc: Vec<f64>,
    last: Setpoints,
    request: Setpoints,
    pv_avail_mw: Vec<f64>,
    pd_mw: Vec<f64>,
    qd_mvar: Vec<f64>,
    vm_pu: Vec<f64>,
    in_service: Vec<usize>,
    s_mva: Vec<f64>,
    obs: Vec<f64>,
    result: StepResult,
    metrics: MetricsAcc,
    observation: ObservationSet,
}

impl AdnEnv {
    /// Action length on the paper's feeders (2 DGs, 2 BESS, 2 PVs); in general use
    /// [`action_dim`](Self::action_dim).
    pub const ACTION_DIM: usize = 8;

    /// The environment with rl2's default observation ([`ObservationSet::Tariff`]).
    pub fn new(scenario: Arc<Scenario>, penalty: Arc<dyn SafetyPenalty>) -> Result<Self, EnvError> {
        Self::with_observation(scenario, penalty, ObservationSet::default())
    }

    /// The environment with a chosen observation set (an agent acts on the set it was
    /// trained with).
    pub fn with_observation(
        scenario: Arc<Scenario>,
        penalty: Arc<dyn SafetyPenalty>,
        observation: ObservationSet,
    ) -> Result<Self, EnvError> {
        let net = &scenario.network;
        let pf = PowerFlow::new(net, PfOptions::default()).map_err(EnvError::PowerFlow)?;
        let layout = ObservationLayout::new(&scenario, observation);
        let n = net.n_buses();
        let in_service: Vec<usize> = (0..net.n_branches())
            .filter(|&k| net.branches[k].in_service)
            .collect();
        let dev = &scenario.devices;
        let zero = dev.zero_setpoints();
        let result = StepResult {
            setpoints: zero.clone(),
            soc_frac: vec![0.0; dev.batteries.len()],
            ..StepResult::default()
        };
        let mut env = AdnEnv {
            pf,
            day: scenario.test_day(),
            profile: scenario.day_profile(scenario.test_day()),
            noise: vec![1.0; n * scenario.steps],
            t: 0,
            done: false,
            soc: vec![0.0; dev.batteries.len()],
            last: zero.clone(),
            request: zero,
            pv_avail_mw: vec![0.0; dev.pvs.len()],
            pd_mw: vec![0.0; n],
            qd_mvar: vec![0.0; n],
            vm_pu: vec![1.0; n],
            s_mva: vec![0.0; in_service.len()],
            in_service,
            obs: vec![0.0; layout.dim()],
            layout,
            result,
            metrics: MetricsAcc::default(),
            observation,
            scenario,
            penalty,
        };
        env.start_day(env.day);
        Ok(env)
    }

    pub fn action_dim(&self) -> usize {
        self.scenario.devices.action_dim()
    }

    pub fn observation_dim(&self) -> usize {
        self.obs.len()
    }

    /// The name of each observation entry (see [`observation`](super::observation)).
    pub fn observation_names(&self) -> Vec<String> {
        ObservationLayout::names(&self.scenario, self.observation)
    }

    /// The observation set of this environment.
    pub fn observation_set(&self) -> ObservationSet {
        self.observation
    }

    /// The observation length of `set` on `scenario` (to match an agent to its set).
    pub fn observation_dim_of(scenario: &Scenario, set: ObservationSet) -> usize {
        ObservationLayout::new(scenario, set).dim()
    }

    /// Starts an episode. `Named` days use no randomness; `Training` draws the day and
    /// then the noise, step-major, bus by bus. A day outside the profile data (from
    /// another scenario) runs as an all-zero profile; use [`Scenario::check_day`] first.
    pub fn reset(&mut self, day: DayChoice, rng: &mut StdRng) -> &[f64] {
        self.noise.fill(1.0);
        let day = match day {
            DayChoice::Named(d) => d,
            DayChoice::Training => {
                let days = self.scenario.training_days();
                let d = days[rng.random_range(0..days.len())];
                let nz = self.scenario.training_noise;
                if let Ok(normal) = Normal::new(1.0, nz.sigma) {
                    for e in &mut self.noise {
                        *e = clamp(normal.sample(rng), nz.clip_min, nz.clip_max);
                    }
                }
                d
            }
        };
        self.start_day(day);
        &self.obs
    }

    fn start_day(&mut self, day: Day) {
        let scn = Arc::clone(&self.scenario);
        self.day = day;
        scn.fill_day_profile(day, &mut self.profile);
        self.t = 0;
        self.done = false;
        self.metrics.reset();
        for (s, b) in self.soc.iter_mut().zip(&scn.devices.batteries) {
            *s = b.soc_initial_frac;
        }
        let last = &mut self.last;
        for (p, d) in last.dg_p_mw.iter_mut().zip(&scn.devices.dgs) {
            *p = d.p_initial_mw;
        }
        last.dg_q_mvar.fill(0.0);
        last.bess_p_mw.fill(0.0);
        last.pv_q_mvar.fill(0.0);
        self.set_loads_and_pv(0);
        self.last.pv_p_mw.copy_from_slice(&self.pv_avail_mw);
        self.set_injections_from_last();
        let ok = self.pf.solve(Start::Flat).is_ok();
        self.vm_pu.fill(1.0);
        self.result.loss_mw = 0.0;
        if ok {
            self.vm_pu.copy_from_slice(self.pf.vm_pu());
            self.result.loss_mw = self.pf.losses().0;
        }
        self.result.setpoints.copy_from(&self.last);
        self.result.soc_frac.copy_from_slice(&self.soc);
        self.fill_observation();
    }

    /// Bus loads and PV availability of step `t` into the power flow and the buffers.
    fn set_loads_and_pv(&mut self, t: usize) {
        let scn = &self.scenario;
        let n = self.pd_mw.len();
        let noise = &self.noise[(t * n).min(self.noise.len() - n)..][..n];
        let (pd, qd) = self.pf.demand_mut();
        let (p_row, q_row) = match (
            self.profile.load_p_mw.get(t),
            self.profile.load_q_mvar.get(t),
        ) {
            (Some(p), Some(q)) => (p.as_slice(), q.as_slice()),
            _ => (&[][..], &[][..]),
        };
        for i in 0..n {
            self.pd_mw[i] = p_row.get(i).copied().unwrap_or(0.0) * noise[i];
            self.qd_mvar[i] = q_row.get(i).copied().unwrap_or(0.0) * noise[i];
            pd[i] = self.pd_mw[i];
            qd[i] = self.qd_mvar[i];
        }
        for (k, pv) in scn.devices.pvs.iter().enumerate() {
            let g = self
                .profile
                .pv_available_frac
                .get(k)
                .and_then(|v| v.get(t))
                .copied()
                .unwrap_or(0.0);
            self.pv_avail_mw[k] = pv.s_max_mva * g;
        }
    }

    /// Writes the injections of `self.last` into the power flow's generation arrays.
    fn set_injections_from_last(&mut self) {
        let (pg, qg) = self.pf.generation_mut();
        pg.fill(0.0);
        qg.fill(0.0);
        self.scenario.devices.add_injections(&self.last, pg, qg);
    }

    fn fill_observation(&mut self) {
        let inputs = ObsInputs {
            pd_mw: &self.pd_mw,
            qd_mvar: &self.qd_mvar,
            vm_pu: &self.vm_pu,
            dg_p_mw: &self.last.dg_p_mw,
            dg_q_mvar: &self.last.dg_q_mvar,
            pv_p_mw: &self.pv_avail_mw,
            pv_q_mvar: &self.last.pv_q_mvar,
            bess_p_mw: &self.last.bess_p_mw,
            soc_frac: &self.soc,
            step: self.t,
            steps: self.scenario.steps,
            buy_prices: &self.profile.buy_price_per_kwh,
            day: self.day,
        };
        self.layout.fill(&inputs, &mut self.obs);
    }

    /// The observation before the next step.
    pub fn observation(&self) -> &[f64] {
        &self.obs
    }

    /// The last result (also after the episode ended).
    pub fn last_result(&self) -> &StepResult {
        &self.result
    }

    /// The summary of the episode so far.
    pub fn day_metrics(&self) -> DayMetrics {
        let buses = &self.scenario.network.buses;
        self.metrics
            .summary(self.day.to_string(), |i| buses[i].id.0)
    }

    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// A shared handle on the scenario.
    pub fn scenario_arc(&self) -> Arc<Scenario> {
        Arc::clone(&self.scenario)
    }

    /// The day of the current episode.
    pub fn day(&self) -> Day {
        self.day
    }

    /// Index of the next step (0 after reset, `T` after the last).
    pub fn step_index(&self) -> usize {
        self.t
    }

    /// True once the episode is truncated or terminated.
    pub fn is_done(&self) -> bool {
        self.done
    }

    /// The current day's noise-free profile and prices.
    pub fn profile(&self) -> &DayProfile {
        &self.profile
    }

    /// Voltages of the last converged power flow (all buses, case order).
    pub fn vm_pu(&self) -> &[f64] {
        &self.vm_pu
    }

    /// Bus loads of the next step (noise included).
    pub fn loads_mw(&self) -> (&[f64], &[f64]) {
        (&self.pd_mw, &self.qd_mvar)
    }

    /// SOC before the next step.
    pub fn soc_frac(&self) -> &[f64] {
        &self.soc
    }

    /// Set-points applied at the previous step (the initial state after reset).
    pub fn last_setpoints(&self) -> &Setpoints {
        &self.last
    }

    /// The active losses of the last power flow (the last step's, or before the first
    /// step the initial state's), MW; 0 after a failed one.
    pub fn last_loss_mw(&self) -> f64 {
        self.result.loss_mw
    }

    /// Available PV power of the next step.
    pub fn pv_available_mw(&self) -> &[f64] {
        &self.pv_avail_mw
    }

    /// Loadings (MVA) of the in-service branches at the last converged power flow.
    pub fn branch_s_mva(&self) -> &[f64] {
        &self.s_mva
    }
}
