//! The step of [`AdnEnv`]: equipment constraints, power flow, cost, penalties, metrics,
//! SOC and the next observation (see the parent module's doc for the order and the
//! failure rule).

use std::sync::Arc;

use crate::grid::{GridError, Start};

use super::super::cost::{grid_cost_k, step_cost, StepCost};
use super::super::mapping::{DeviceState, Setpoints};
use super::AdnEnv;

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
    /// What buying the step's net load (Σ P_L − Σ P_av,PV, losses left out) at the
    /// step's price would cost with every device idle, k. No action changes it: the
    /// loads, the PV and the tariff are exogenous, so a learner may subtract it from
    /// the cost (an input-driven baseline) without changing which policy is best.
    pub exogenous_cost_k: f64,
    /// Σ_i β_V C_V(V_i) / |N|, as subtracted in eq. (24).
    pub voltage_penalty: f64,
    /// Σ_ij β_brch C_brch(S_ij) / |E| over in-service branches.
    pub branch_penalty: f64,
    /// r' (eq. 24), or the failure value documented in the module.
    pub final_reward: f64,
    pub vvr: f64,
    pub bvr: f64,
    /// The constraint cost of a constrained learner (SAC-Lagrangian):
    /// `c_t = VVR_t + BVR_t` (eqs. 32–33), so that a day's mean of `c_t` over its
    /// converged steps is the day's VVR + BVR. A failed power flow costs 1 (as if every
    /// bus were outside the band); the episode ends there, and the reward's failure rule
    /// keeps crashing the grid from being a way out of the constraint.
    pub constraint_cost: f64,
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

impl AdnEnv {
    /// One step with an action in [−1, 1]^n (see [`mapping`](crate::env::mapping)).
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
        let net_load_mw = self.pd_mw.iter().sum::<f64>() - self.pv_avail_mw.iter().sum::<f64>();
        let r = &mut self.result;
        r.step = t;
        r.exogenous_cost_k = grid_cost_k(net_load_mw, buy, sell, dt_h);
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
                let f = self.metrics.record(
                    t,
                    r.cost_k,
                    &self.vm_pu,
                    &self.s_mva,
                    scn.v_min_pu,
                    scn.v_max_pu,
                    scn.s_max_mva,
                );
                r.vvr = f.vvr;
                r.bvr = f.bvr;
                r.constraint_cost = f.vvr + f.bvr;
                r.voltage_violations = f.voltage_violations;
                r.branch_violations = f.branch_violations;
                r.min_vm_pu = f.min_vm_pu;
                r.max_vm_pu = f.max_vm_pu;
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
                    GridError::NotConverged { iterations, .. } => iterations,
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
                r.constraint_cost = 1.0;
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
