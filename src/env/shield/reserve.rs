//! The ramp reserve (see the parent module's doc): the lowest voltage the next step
//! could still be brought to if every load rose by ρ = `reserve_load_rise_frac`, with
//! the best recovery then open to the devices.
//!
//! Linearised at the point x (the current solution) with the sensitivities S_ik =
//! ∂|V_i|/∂(action k) and D_i = ∂|V_i|/∂(every load × (1 + s)), the next-step voltage
//! of bus i after the recovery x* is
//!
//!   V'_i = V_i(x) + ρ·D_i + Σ_k S_ik (x*_k − x_k),
//!
//! where x* puts every DG's reactive power at Q_max, every inverter's and battery's at
//! the top of this step's window (the next window is not known; this one is the best
//! guess), and every DG's active power at min(z_k + R_k, 1), its ramp R_k above the
//! power z_k chosen now. Only that last term depends on the decision of this step, so
//! the reserve is a bound on the DGs' active power: linear (coefficient S_ik) while the
//! DG is at least one ramp below its rating, and constant (the rating is reachable
//! anyway) once it is not. The shortfall is max_i (v_min − V'_i).

use super::projection::HalfSpace;
use super::{ControlKind, Shield, StepState};

impl Shield {
    /// Visits, per horizon h = 1..=`reserve_steps` and bus i, the linearised V'_i =
    /// constant + coefficient · z over the controls (only the DGs' active powers have
    /// non-zero coefficients), at `x`: `visit(i, constant, coefficient)`. One buffer
    /// serves every row; the shield checks every step. After h steps the loads may have
    /// risen by (1 + ρ)^h − 1 and the DGs by h ramps: one step of reserve cannot see
    /// two steep rises in a row (ieee69, 2016-01-22 07:30–08:00: +26 % then +29 %),
    /// which the DGs then meet at full ramp a step too late.
    fn for_each_reserve_row(&self, x: &[f64], mut visit: impl FnMut(usize, f64, &[f64])) {
        let dev = &self.scenario.devices;
        let vm = self.pf.vm_pu();
        let mut coefficient = vec![0.0; self.controls.len()];
        for h in 1..=self.config.reserve_steps.max(1) {
            let rho = (1.0 + self.config.reserve_load_rise_frac).powi(h as i32) - 1.0;
            for (i, &vm_i) in vm.iter().enumerate() {
                let mut constant =
                    vm_i + rho * self.load_sensitivity.dvm_pu.get(i).copied().unwrap_or(0.0);
                coefficient.fill(0.0);
                for (k, c) in self.controls.iter().enumerate() {
                    let s = self.dvm_per_action(k, i);
                    let xk = x[c.slot];
                    match c.kind {
                        ControlKind::DgP => {
                            let ramp = h as f64 * dev.dgs[c.device].ramp_mw_per_step
                                / c.per_action.max(f64::MIN_POSITIVE);
                            if xk + ramp < 1.0 {
                                constant += s * (ramp - xk);
                                coefficient[k] = s;
                            } else {
                                constant += s * (1.0 - xk);
                            }
                        }
                        ControlKind::DgQ => constant += s * (1.0 - xk),
                        ControlKind::PvQ | ControlKind::Battery => {
                            constant += s * (self.hi[k] - xk)
                        }
                    }
                }
                visit(i, constant, &coefficient);
            }
        }
    }

    /// (shortfall pu, bus index, V'_i) at the bus (and horizon) of the largest shortfall, for the
    /// point `x` whose power flow is the current solution; None without sensitivities.
    pub(super) fn reserve_shortfall(
        &mut self,
        state: &StepState<'_>,
        x: &[f64],
    ) -> Option<(f64, usize, f64)> {
        self.refresh_sensitivities(state, x)?;
        let v_min = self.scenario.v_min_pu;
        let xc: Vec<f64> = self.controls.iter().map(|c| x[c.slot]).collect();
        let mut worst: Option<(f64, usize, f64)> = None;
        self.for_each_reserve_row(x, |bus, constant, coefficient| {
            let v_next = constant + coefficient.iter().zip(&xc).map(|(a, b)| a * b).sum::<f64>();
            // The last of equal shortfalls, as `Iterator::max_by` picks.
            if worst.is_none_or(|(shortfall, _, _)| (v_min - v_next).total_cmp(&shortfall).is_ge())
            {
                worst = Some((v_min - v_next, bus, v_next));
            }
        });
        worst
    }

    /// The reserve as rows −coefficient_i · z ≤ constant_i − (v_min + margin), for the
    /// buses that bind or nearly do. A row that no DG power inside the box `zhi` can
    /// meet is not returned: instead the DGs it involves are marked in `raise` (the
    /// caller pins them at the top of their windows, the most reserve there is), which
    /// keeps the projection's rows feasible.
    pub(super) fn reserve_rows(
        &self,
        x: &[f64],
        zhi: &[f64],
        raise: &mut [bool],
    ) -> Vec<HalfSpace> {
        let floor = self.scenario.v_min_pu + self.config.margin_vm_pu;
        let xc: Vec<f64> = self.controls.iter().map(|c| x[c.slot]).collect();
        let mut rows = Vec::new();
        let mut best = vec![0.0; xc.len()];
        self.for_each_reserve_row(x, |_, constant, coefficient| {
            let at =
                |z: &[f64]| constant + coefficient.iter().zip(z).map(|(a, b)| a * b).sum::<f64>();
            if at(&xc) >= floor + 0.005 || coefficient.iter().all(|&a| a == 0.0) {
                return;
            }
            // The most this row's V' can reach: each DG at the end of its window that
            // raises it.
            for ((b, &a), (&hi, &now)) in best.iter_mut().zip(coefficient).zip(zhi.iter().zip(&xc))
            {
                *b = if a > 0.0 { hi } else { now };
            }
            if at(&best) < floor {
                for (r, &a) in raise.iter_mut().zip(coefficient) {
                    *r |= a > 0.0;
                }
                return;
            }
            rows.push(HalfSpace {
                g: coefficient.iter().map(|a| -a).collect(),
                h: constant - floor,
            });
        });
        rows
    }
}
