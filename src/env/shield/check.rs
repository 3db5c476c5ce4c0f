//! The shield's check of one candidate action: the equipment clipping, the device
//! windows in action units, and the full AC power flow of the step with its
//! violations, cost and ramp-reserve shortfall.

use std::sync::Arc;

use crate::grid::Start;

use super::super::cost::step_cost;
use super::super::mapping::{inverse_affine, DeviceState, Setpoints};
use super::{ControlKind, Shield, ShieldReason, StepState};

/// The outcome of one power flow of a candidate action.
#[derive(Clone, Copy, Debug)]
pub(super) struct Check {
    pub converged: bool,
    /// Σ voltage excess outside the band (pu) + Σ branch excess over s_max (fraction);
    /// 0 exactly when every limit holds, ∞ when the power flow failed.
    pub excess: f64,
    /// How far the lowest next-step voltage of the ramp reserve falls below v_min (pu;
    /// ≤ 0 when the reserve is met). Only computed at points with no excess, else 0.
    pub reserve_shortfall_pu: f64,
    pub worst: Option<ShieldReason>,
    pub cost_k: f64,
}

impl Check {
    pub fn reserve_met(&self) -> bool {
        self.reserve_shortfall_pu <= 0.0
    }

    /// Inside every limit with the reserve met: nothing left to correct.
    pub fn on_target(&self) -> bool {
        self.excess == 0.0 && self.reserve_met()
    }
}

pub(super) fn device_state<'a>(state: &StepState<'a>) -> DeviceState<'a> {
    DeviceState {
        dg_p_prev_mw: state.dg_p_prev_mw,
        soc_frac: state.soc_frac,
        pv_available_mw: state.pv_available_mw,
    }
}

impl Shield {
    /// The action the environment would really apply: each component moved into its
    /// equipment window (eqs. 9–15) and mapped back to [−1, 1].
    pub(super) fn clipped_action(&mut self, state: &StepState<'_>, action: &[f64]) -> Vec<f64> {
        let dev = &self.scenario.devices;
        let sp = &mut self.setpoints;
        dev.action_to_setpoints(action, sp);
        dev.clip(&device_state(state), self.scenario.dt_h, sp);
        let mut x = action.to_vec();
        dev.setpoints_to_action(sp, &mut x);
        x
    }

    /// Each control's window of this step in action units (`self.lo`, `self.hi`, in the
    /// order of `self.controls`).
    pub(super) fn set_windows(&mut self, state: &StepState<'_>) {
        let dev = &self.scenario.devices;
        let dt_h = self.scenario.dt_h;
        self.lo.clear();
        self.hi.clear();
        for c in &self.controls {
            let (l, h) = match c.kind {
                ControlKind::DgP => {
                    let d = &dev.dgs[c.device];
                    let (a, b) = d.p_window_mw(state.dg_p_prev_mw[c.device]);
                    (
                        inverse_affine(a, d.p_min_mw, d.p_max_mw),
                        inverse_affine(b, d.p_min_mw, d.p_max_mw),
                    )
                }
                ControlKind::DgQ => (-1.0, 1.0),
                ControlKind::Battery => {
                    let b = &dev.batteries[c.device];
                    let (a, h) = b.p_window_mw(state.soc_frac[c.device], dt_h);
                    (
                        inverse_affine(a, b.p_min_mw, b.p_max_mw),
                        inverse_affine(h, b.p_min_mw, b.p_max_mw),
                    )
                }
                ControlKind::PvQ => {
                    let p = &dev.pvs[c.device];
                    let q = p.q_limit_mvar(state.pv_available_mw[c.device]);
                    (
                        inverse_affine(-q, -p.s_max_mva, p.s_max_mva),
                        inverse_affine(q, -p.s_max_mva, p.s_max_mva),
                    )
                }
            };
            self.lo.push(l.min(h));
            self.hi.push(h.max(l));
        }
    }

    /// Whether the ramp reserve needs computing at the current solution. The voltage
    /// drops below the slack grow about in proportion to the load, so if even the drops
    /// scaled by 1 + ρ, with no recovery at all, keep every bus 5 mV above v_min, the
    /// reserve holds with room and its sensitivities are not worth their cost.
    fn reserve_may_bind(&self) -> bool {
        let rho = self.config.reserve_load_rise_frac;
        if rho <= 0.0 {
            return false;
        }
        let vm = self.pf.vm_pu();
        let v_slack = vm[self.scenario.network.slack.0];
        let v_low = vm.iter().copied().fold(f64::INFINITY, f64::min);
        v_slack - (1.0 + rho) * (v_slack - v_low) < self.scenario.v_min_pu + 0.005
    }

    /// The power flow of action `x` (inside its windows) for the step of `state`; at a
    /// point inside every limit, also the ramp reserve.
    pub(super) fn check(&mut self, state: &StepState<'_>, x: &[f64]) -> Check {
        let scn = Arc::clone(&self.scenario);
        let dev = &scn.devices;
        dev.action_to_setpoints(x, &mut self.setpoints);
        dev.clip(&device_state(state), scn.dt_h, &mut self.setpoints);
        let (pd, qd) = self.pf.demand_mut();
        pd.copy_from_slice(state.pd_mw);
        qd.copy_from_slice(state.qd_mvar);
        let (pg, qg) = self.pf.generation_mut();
        pg.fill(0.0);
        qg.fill(0.0);
        dev.add_injections(&self.setpoints, pg, qg);
        let generated_mw: f64 = pg.iter().sum();
        let cost = |p0_mw: f64, sp: &Setpoints| {
            let c = step_cost(
                &dev.dgs,
                &dev.batteries,
                sp,
                p0_mw,
                state.buy_per_kwh,
                state.sell_per_kwh,
                scn.dt_h,
            );
            c.total_k()
        };
        if self.pf.solve(Start::Warm).is_err() {
            // The environment's rule for a failed step: the lossless import estimate.
            let p0 = state.pd_mw.iter().sum::<f64>() - generated_mw;
            return Check {
                converged: false,
                excess: f64::INFINITY,
                reserve_shortfall_pu: 0.0,
                worst: Some(ShieldReason::PowerFlowFailed),
                cost_k: cost(p0, &self.setpoints),
            };
        }
        let net = &scn.network;
        let (v_min, v_max, s_max) = (scn.v_min_pu, scn.v_max_pu, scn.s_max_mva);
        let mut excess = 0.0;
        let mut worst: Option<(f64, ShieldReason)> = None;
        let mut note = |amount: f64, reason: ShieldReason| {
            excess += amount;
            if worst.is_none_or(|(w, _)| amount > w) {
                worst = Some((amount, reason));
            }
        };
        for (i, &v) in self.pf.vm_pu().iter().enumerate() {
            let bus = net.buses[i].id.0;
            if v < v_min {
                note(v_min - v, ShieldReason::Undervoltage { bus, vm_pu: v });
            } else if v > v_max {
                note(v - v_max, ShieldReason::Overvoltage { bus, vm_pu: v });
            }
        }
        let flows = self.pf.branch_flows();
        for &k in &self.in_service {
            let s = flows[k].s_max_mva();
            if s > s_max {
                let br = &net.branches[k];
                let (from_bus, to_bus) = (net.buses[br.from.0].id.0, net.buses[br.to.0].id.0);
                note(
                    (s - s_max) / s_max,
                    ShieldReason::BranchOverload {
                        from_bus,
                        to_bus,
                        s_mva: s,
                    },
                );
            }
        }
        let cost_k = cost(self.pf.slack_power().0, &self.setpoints);
        let mut check = Check {
            converged: true,
            excess,
            reserve_shortfall_pu: 0.0,
            worst: worst.map(|(_, r)| r),
            cost_k,
        };
        if excess == 0.0 && self.reserve_may_bind() {
            if let Some((shortfall, bus, vm_next_pu)) = self.reserve_shortfall(state, x) {
                check.reserve_shortfall_pu = shortfall;
                if shortfall > 0.0 {
                    let bus = net.buses[bus].id.0;
                    check.worst = Some(ShieldReason::RampReserve { bus, vm_next_pu });
                }
            }
        }
        check
    }
}
