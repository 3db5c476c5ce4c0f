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

use super::cost::{step_cost, StepCost};
use super::days::Day;
use super::devices::clamp;
use super::error::EnvError;
use super::mapping::{DeviceState, Setpoints};
use super::metrics::{DayMetrics, MetricsAcc};
use super::observation::{ObsInputs, ObservationLayout};
use super::safety::SafetyPenalty;
use super::scenario::{DayProfile, Scenario};

/// Which day an episode runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DayChoice {
    /// A given day, noise-free.
    Named(Day),
    /// A training day drawn uniformly, with the scenario's load noise.
    Training,
}

/// What a step did. Vectors are sized once; a step overwrites them.
#[derive(Clone, Debug, Default)]
pub struct StepResult {
    /// 0-based index of the step this result describes.
    pub step: usize,
    /// C_DG + C_BESS + C_0, k.
    pub cost_k: f64,
    /// The parts of `cost_k`.
    pub cost: StepCost,
    /// r = −cost_k (eq. 23).
    pub reward: f64,
    /// Σ_i β_V C_V(V_i) / |N|, as subtracted in eq. (24).
    pub voltage_penalty: f64,
    /// Σ_ij β_brch C_brch(S_ij) / |E| over in-service branches.
    pub branch_penalty: f64,
    /// r' (eq. 24), or the failure value documented in the module.
    pub final_reward: f64,
    pub vvr: f64,
    pub bvr: f64,
    pub voltage_violations: u32,
    pub branch_violations: u32,
    /// P_0, Q_0 drawn from the upper grid (losses included).
    pub p0_mw: f64,
    pub q0_mvar: f64,
    pub loss_mw: f64,
    pub min_vm_pu: f64,
    pub max_vm_pu: f64,
    pub terminated: bool,
    pub truncated: bool,
    pub pf_failed: bool,
    pub pf_iterations: usize,
    /// The applied (clipped) set-points.
    pub setpoints: Setpoints,
    /// SOC after the step.
    pub soc_frac: Vec<f64>,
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
}

impl AdnEnv {
    /// Action length on the paper's feeders (2 DGs, 2 BESS, 2 PVs); in general use
    /// [`action_dim`](Self::action_dim).
    pub const ACTION_DIM: usize = 8;

    pub fn new(scenario: Arc<Scenario>, penalty: Arc<dyn SafetyPenalty>) -> Result<Self, EnvError> {
        let net = &scenario.network;
        let pf = PowerFlow::new(net, PfOptions::default()).map_err(EnvError::PowerFlow)?;
        let layout = ObservationLayout::new(&scenario);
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
        ObservationLayout::names(&self.scenario)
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
        if ok {
            self.vm_pu.copy_from_slice(self.pf.vm_pu());
        }
        self.result.setpoints.copy_from(&self.last);
        self.result.soc_frac.copy_from_slice(&self.soc);
        self.fill_observation();
    }

    /// Bus loads and PV availability of step `t` into the power flow and the buffers.
    fn set_loads_and_pv(&mut self, t: usize) {
        let scn = &self.scenario;
        let n = self.pd_mw.len();
        let f = self.profile.load_factor.get(t).copied().unwrap_or(0.0);
        let noise = &self.noise[(t * n).min(self.noise.len() - n)..][..n];
        let (pd, qd) = self.pf.demand_mut();
        for (i, b) in scn.network.buses.iter().enumerate() {
            self.pd_mw[i] = b.pd_mw * f * noise[i];
            self.qd_mvar[i] = b.qd_mvar * f * noise[i];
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
        let dev = &self.scenario.devices;
        let sp = &self.last;
        let (pg, qg) = self.pf.generation_mut();
        pg.fill(0.0);
        qg.fill(0.0);
        for (k, d) in dev.dgs.iter().enumerate() {
            pg[d.bus.0] += sp.dg_p_mw[k];
            qg[d.bus.0] += sp.dg_q_mvar[k];
        }
        for (k, p) in dev.pvs.iter().enumerate() {
            pg[p.bus.0] += sp.pv_p_mw[k];
            qg[p.bus.0] += sp.pv_q_mvar[k];
        }
        for (k, b) in dev.batteries.iter().enumerate() {
            pg[b.bus.0] += sp.bess_p_mw[k];
        }
    }

    fn fill_observation(&mut self) {
        let t = self.t.min(self.scenario.steps.saturating_sub(1));
        let buy = self
            .profile
            .buy_price_per_kwh
            .get(t)
            .copied()
            .unwrap_or(0.0);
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
            time_frac: self.t as f64 / self.scenario.steps as f64,
            buy_per_kwh: buy,
        };
        self.layout.fill(&inputs, &mut self.obs);
    }

    /// One step with an action in [−1, 1]^n (see [`mapping`](super::mapping)).
    pub fn step(&mut self, action: &[f64]) -> &StepResult {
        if !self.done {
            let mut req = std::mem::take(&mut self.request);
            self.scenario.devices.action_to_setpoints(action, &mut req);
            self.apply(&req);
            self.request = req;
        }
        &self.result
    }

    /// One step with physical set-points (`pv_p_mw` is ignored: PV runs at its available
    /// power). They are still clipped to the equipment constraints.
    pub fn step_setpoints(&mut self, sp: &Setpoints) -> &StepResult {
        if !self.done {
            let mut req = std::mem::take(&mut self.request);
            copy_sized(&mut req, sp);
            self.apply(&req);
            self.request = req;
        }
        &self.result
    }

    fn apply(&mut self, req: &Setpoints) {
        let scn = Arc::clone(&self.scenario);
        let t = self.t;
        let dt_h = scn.dt_h;
        // 1. Equipment constraints, against the state before the step.
        let sp = &mut self.result.setpoints;
        sp.copy_from(req);
        let state = DeviceState {
            dg_p_prev_mw: &self.last.dg_p_mw,
            soc_frac: &self.soc,
            pv_available_mw: &self.pv_avail_mw,
        };
        scn.devices.clip(&state, dt_h, sp);
        // 2. Power flow (the step-t loads are already in place).
        self.last.copy_from(&self.result.setpoints);
        self.set_injections_from_last();
        let buy = self
            .profile
            .buy_price_per_kwh
            .get(t)
            .copied()
            .unwrap_or(0.0);
        let sell = self
            .profile
            .sell_price_per_kwh
            .get(t)
            .copied()
            .unwrap_or(0.0);
        let solved = self.pf.solve(Start::Warm);
        let r = &mut self.result;
        r.step = t;
        match solved {
            Ok(conv) => {
                r.pf_failed = false;
                r.pf_iterations = conv.iterations;
                self.vm_pu.copy_from_slice(self.pf.vm_pu());
                let flows = self.pf.branch_flows();
                for (s, &k) in self.s_mva.iter_mut().zip(&self.in_service) {
                    *s = flows[k].s_max_mva();
                }
                let (p0, q0) = self.pf.slack_power();
                r.p0_mw = p0;
                r.q0_mvar = q0;
                r.loss_mw = self.pf.losses().0;
                // 3. Cost, reward, penalties, metrics.
                r.cost = step_cost(
                    &scn.devices.dgs,
                    &scn.devices.batteries,
                    &r.setpoints,
                    p0,
                    buy,
                    sell,
                    dt_h,
                );
                r.cost_k = r.cost.total_k();
                r.reward = -r.cost_k;
                let n_bus = self.vm_pu.len().max(1) as f64;
                let n_br = self.s_mva.len().max(1) as f64;
                r.voltage_penalty = self.penalty.voltage_sum(&self.vm_pu) / n_bus;
                r.branch_penalty = self.penalty.branch_sum(&self.s_mva) / n_br;
                r.final_reward = scn.beta_r * r.reward - r.voltage_penalty - r.branch_penalty;
                let (vvr, bvr) = self.metrics.record(
                    t,
                    r.cost_k,
                    &self.vm_pu,
                    &self.s_mva,
                    scn.v_min_pu,
                    scn.v_max_pu,
                    scn.s_max_mva,
                );
                r.vvr = vvr;
                r.bvr = bvr;
                r.voltage_violations =
                    super::metrics::voltage_violations(&self.vm_pu, scn.v_min_pu, scn.v_max_pu);
                r.branch_violations = super::metrics::branch_violations(&self.s_mva, scn.s_max_mva);
                r.min_vm_pu = self.vm_pu.iter().copied().fold(f64::INFINITY, f64::min);
                r.max_vm_pu = self.vm_pu.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                // SOC (eq. 15).
                for (k, b) in scn.devices.batteries.iter().enumerate() {
                    self.soc[k] = b.next_soc_frac(self.soc[k], r.setpoints.bess_p_mw[k], dt_h);
                }
                r.soc_frac.copy_from_slice(&self.soc);
                self.t += 1;
                r.terminated = false;
                r.truncated = self.t >= scn.steps;
                self.done = r.truncated;
                if !self.done {
                    self.set_loads_and_pv(self.t);
                }
            }
            Err(e) => {
                r.pf_failed = true;
                r.pf_iterations = match e {
                    crate::grid::GridError::NotConverged { iterations, .. } => iterations,
                    _ => 0,
                };
                let (pg, _) = self.pf.generation_mut();
                let p0 = self.pd_mw.iter().sum::<f64>() - pg.iter().sum::<f64>();
                r.p0_mw = p0;
                r.q0_mvar = 0.0;
                r.loss_mw = 0.0;
                r.cost = step_cost(
                    &scn.devices.dgs,
                    &scn.devices.batteries,
                    &r.setpoints,
                    p0,
                    buy,
                    sell,
                    dt_h,
                );
                r.cost_k = r.cost.total_k();
                r.reward = -r.cost_k;
                r.voltage_penalty = 0.0;
                r.branch_penalty = 0.0;
                r.final_reward = scn.beta_r * r.reward
                    - scn.pf_failure_penalty_per_step * (scn.steps - t) as f64;
                r.vvr = 0.0;
                r.bvr = 0.0;
                r.voltage_violations = 0;
                r.branch_violations = 0;
                self.metrics.record_failure(r.cost_k);
                r.soc_frac.copy_from_slice(&self.soc);
                r.terminated = true;
                r.truncated = false;
                self.done = true;
            }
        }
        self.fill_observation();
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

    /// Available PV power of the next step.
    pub fn pv_available_mw(&self) -> &[f64] {
        &self.pv_avail_mw
    }

    /// Loadings (MVA) of the in-service branches at the last converged power flow.
    pub fn branch_s_mva(&self) -> &[f64] {
        &self.s_mva
    }
}

/// Copies `src` into `dst` entry by entry, leaving missing entries at 0 and ignoring
/// extra ones, so a wrongly sized input never changes the buffers' sizes.
fn copy_sized(dst: &mut Setpoints, src: &Setpoints) {
    fn copy(d: &mut [f64], s: &[f64]) {
        for (k, x) in d.iter_mut().enumerate() {
            *x = s.get(k).copied().unwrap_or(0.0);
        }
    }
    copy(&mut dst.dg_p_mw, &src.dg_p_mw);
    copy(&mut dst.dg_q_mvar, &src.dg_q_mvar);
    copy(&mut dst.bess_p_mw, &src.bess_p_mw);
    copy(&mut dst.pv_p_mw, &src.pv_p_mw);
    copy(&mut dst.pv_q_mvar, &src.pv_q_mvar);
}
