//! The shield's projection step: the step's voltages and branch loadings linearised at
//! the current point with the Newton Jacobian's sensitivities, and the nearest point
//! to the proposal inside the linearised limits and the device windows.

use super::projection::{nearest_point, HalfSpace};
use super::{Shield, ShieldStage, StepState};

/// Voltage rows are kept for buses within this distance (pu) of a limit: the others
/// cannot bind within one linearisation step, and fewer rows converge faster.
const NEAR_LIMIT_PU: f64 = 0.005;
/// Branch rows are kept above this fraction of s_max.
const NEAR_RATING_FRAC: f64 = 0.8;

impl Shield {
    /// The sensitivities of every control (and of the loads, for the ramp reserve) at
    /// `x`, whose power flow must be the current solution; None if it has none.
    pub(super) fn refresh_sensitivities(&mut self, state: &StepState<'_>, x: &[f64]) -> Option<()> {
        if self.sensitivity_at.as_deref() == Some(x) {
            return Some(());
        }
        for (c, s) in self.controls.iter().zip(self.sensitivity.iter_mut()) {
            self.pf.injection_sensitivity(c.bus, c.injection, s).ok()?;
        }
        if self.config.reserve_load_rise_frac > 0.0 {
            // d/ds of every load × (1 + s): the injections fall by the loads.
            let dp: Vec<f64> = state.pd_mw.iter().map(|p| -p).collect();
            let dq: Vec<f64> = state.qd_mvar.iter().map(|q| -q).collect();
            self.pf
                .direction_sensitivity(&dp, &dq, &mut self.load_sensitivity)
                .ok()?;
        }
        self.sensitivity_at = Some(x.to_vec());
        Some(())
    }

    /// ∂|V_i| per unit of control `k`'s action.
    pub(super) fn dvm_per_action(&self, k: usize, bus: usize) -> f64 {
        self.sensitivity[k].dvm_pu.get(bus).copied().unwrap_or(0.0) * self.controls[k].per_action
    }

    /// One projection of stage `stage` from the point `x` (the power flow's current
    /// solution) towards the proposal `x0`; None when the sensitivities cannot be had.
    pub(super) fn project(
        &mut self,
        state: &StepState<'_>,
        stage: ShieldStage,
        x0: &[f64],
        x: &[f64],
    ) -> Option<Vec<f64>> {
        self.refresh_sensitivities(state, x)?;
        let m = self.controls.len();
        let free: Vec<bool> = self.controls.iter().map(|c| c.stage <= stage).collect();
        // Variables: the controls; a control of a later stage is held at x.
        let xc: Vec<f64> = self.controls.iter().map(|c| x[c.slot]).collect();
        let z0: Vec<f64> = (0..m)
            .map(|k| {
                if free[k] {
                    x0[self.controls[k].slot]
                } else {
                    xc[k]
                }
            })
            .collect();
        let (mut zlo, mut zhi) = (self.lo.clone(), self.hi.clone());
        for k in (0..m).filter(|&k| !free[k]) {
            (zlo[k], zhi[k]) = (xc[k], xc[k]);
        }
        let scn = &self.scenario;
        let cfg = self.config;
        let mut rows = Vec::new();
        // Linearised: y(z) = y(x) + g·(z − x) within its limit, as g·z ≤ limit − y + g·x.
        let mut limit = |g: Vec<f64>, y: f64, bound: f64| {
            let gx: f64 = g.iter().zip(&xc).map(|(a, b)| a * b).sum();
            rows.push(HalfSpace {
                h: bound - y + gx,
                g,
            });
        };
        let (v_lo, v_hi) = (
            scn.v_min_pu + cfg.margin_vm_pu,
            scn.v_max_pu - cfg.margin_vm_pu,
        );
        for (i, &v) in self.pf.vm_pu().iter().enumerate() {
            let g: Vec<f64> = (0..m).map(|k| self.dvm_per_action(k, i)).collect();
            if v < v_lo + NEAR_LIMIT_PU {
                limit(g.iter().map(|a| -a).collect(), -v, -v_lo);
            }
            if v > v_hi - NEAR_LIMIT_PU {
                limit(g, v, v_hi);
            }
        }
        let flows = self.pf.branch_flows();
        let s_bound = scn.s_max_mva * (1.0 - cfg.margin_s_frac);
        for &br in &self.in_service {
            let s = flows[br].s_max_mva();
            if s > NEAR_RATING_FRAC * scn.s_max_mva {
                let g = (0..m)
                    .map(|k| {
                        self.sensitivity[k].ds_mva.get(br).copied().unwrap_or(0.0)
                            * self.controls[k].per_action
                    })
                    .collect();
                limit(g, s, s_bound);
            }
        }
        // The reserve rows bound only the DGs' active power (see `reserve`).
        if stage >= ShieldStage::DgActive && cfg.reserve_load_rise_frac > 0.0 {
            let mut raise = vec![false; m];
            rows.extend(self.reserve_rows(x, &zhi, &mut raise));
            for k in (0..m).filter(|&k| raise[k] && free[k]) {
                zlo[k] = zhi[k];
            }
        }
        let z = nearest_point(&z0, &rows, &zlo, &zhi);
        let mut out = x.to_vec();
        for (c, v) in self.controls.iter().zip(z) {
            out[c.slot] = v;
        }
        Some(out)
    }
}
