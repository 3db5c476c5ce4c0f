//! The action of eq. (22) and its map to physical set-points.
//!
//! Layout of the action vector `a ∈ [−1, 1]^n`, n = 2·n_DG + n_BESS + n_PV
//! (8 on the paper's feeders), devices in scenario order:
//!
//! | slice | quantity | affine range `[lo, hi]` |
//! | --- | --- | --- |
//! | `a[0 .. n_DG]` | DG P | `[P_min, P_max]` (eq. 9) |
//! | `a[n_DG .. 2·n_DG]` | DG Q | `[Q_min, Q_max]` (eq. 10) |
//! | next `n_BESS` | BESS P (+ = discharge) | `[P_min, P_max]` (eq. 13) |
//! | next `n_PV` | PV Q | `[−S_max, S_max]` |
//!
//! Each component is first clamped to [−1, 1] (a non-finite component counts as 0), then
//! mapped by `x = lo + (a + 1)/2 · (hi − lo)`, so −1 → lo, 0 → mid-range, +1 → hi.
//! The equipment constraints are then applied to the physical values (whether they came
//! from an action or from [`Setpoints`] given directly): DG P into its ramp window,
//! BESS P to the largest power keeping the SOC band, PV Q to the inverter circle at
//! `P = P_av` (see [`devices`](super::devices)). Only the clipped values are used.

use serde::{Deserialize, Serialize};

use crate::grid::Network;

use super::devices::{clamp, BessSpec, DgSpec, PvSpec};
use super::error::EnvError;
use super::scenario_file::{Checker, ScenarioFile};

/// Physical set-points, one entry per device in scenario order.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Setpoints {
    pub dg_p_mw: Vec<f64>,
    pub dg_q_mvar: Vec<f64>,
    /// Positive = discharge.
    pub bess_p_mw: Vec<f64>,
    /// Available PV power, applied as is (no curtailment); ignored on input.
    pub pv_p_mw: Vec<f64>,
    pub pv_q_mvar: Vec<f64>,
}

impl Setpoints {
    /// All zeros, sized for the given device counts.
    pub fn zeros(n_dg: usize, n_bess: usize, n_pv: usize) -> Setpoints {
        Setpoints {
            dg_p_mw: vec![0.0; n_dg],
            dg_q_mvar: vec![0.0; n_dg],
            bess_p_mw: vec![0.0; n_bess],
            pv_p_mw: vec![0.0; n_pv],
            pv_q_mvar: vec![0.0; n_pv],
        }
    }

    /// Copies `other` into `self` without allocating when the sizes agree.
    pub fn copy_from(&mut self, other: &Setpoints) {
        self.dg_p_mw.clone_from(&other.dg_p_mw);
        self.dg_q_mvar.clone_from(&other.dg_q_mvar);
        self.bess_p_mw.clone_from(&other.bess_p_mw);
        self.pv_p_mw.clone_from(&other.pv_p_mw);
        self.pv_q_mvar.clone_from(&other.pv_q_mvar);
    }
}

/// The controllable devices of a scenario.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Devices {
    pub dgs: Vec<DgSpec>,
    pub pvs: Vec<PvSpec>,
    pub batteries: Vec<BessSpec>,
}

/// The device state the constraints depend on.
pub struct DeviceState<'a> {
    /// DG active power of the previous step (`p_initial_mw` before the first).
    pub dg_p_prev_mw: &'a [f64],
    /// SOC before this step.
    pub soc_frac: &'a [f64],
    /// Available PV power this step.
    pub pv_available_mw: &'a [f64],
}

/// `a ∈ [−1, 1]` → `[lo, hi]`.
#[inline]
pub fn affine(a: f64, lo: f64, hi: f64) -> f64 {
    let a = if a.is_finite() {
        clamp(a, -1.0, 1.0)
    } else {
        0.0
    };
    lo + 0.5 * (a + 1.0) * (hi - lo)
}

/// The inverse of [`affine`], clamped to [−1, 1]; 0 for a degenerate range.
#[inline]
pub fn inverse_affine(x: f64, lo: f64, hi: f64) -> f64 {
    if hi > lo {
        clamp(2.0 * (x - lo) / (hi - lo) - 1.0, -1.0, 1.0)
    } else {
        0.0
    }
}

impl Devices {
    /// The devices of a scenario file, each entry checked against the case.
    pub(crate) fn from_file(
        f: &ScenarioFile,
        net: &Network,
        chk: &Checker<'_>,
    ) -> Result<Devices, EnvError> {
        let dgs = f.dgs.iter().enumerate();
        let pvs = f.pvs.iter().enumerate();
        let batteries = f.batteries.iter().enumerate();
        Ok(Devices {
            dgs: dgs
                .map(|(k, d)| DgSpec::from_file(k, d, net, chk))
                .collect::<Result<_, _>>()?,
            pvs: pvs
                .map(|(k, p)| PvSpec::from_file(k, p, net, chk))
                .collect::<Result<_, _>>()?,
            batteries: batteries
                .map(|(k, b)| BessSpec::from_file(k, b, net, chk))
                .collect::<Result<_, _>>()?,
        })
    }

    /// Length of the action vector.
    pub fn action_dim(&self) -> usize {
        2 * self.dgs.len() + self.batteries.len() + self.pvs.len()
    }

    /// Index in the action of DG `k`'s active power.
    pub fn dg_p_slot(&self, k: usize) -> usize {
        k
    }

    /// Index in the action of DG `k`'s reactive power.
    pub fn dg_q_slot(&self, k: usize) -> usize {
        self.dgs.len() + k
    }

    /// Index in the action of battery `k`'s power.
    pub fn bess_slot(&self, k: usize) -> usize {
        2 * self.dgs.len() + k
    }

    /// Index in the action of PV `k`'s reactive power.
    pub fn pv_q_slot(&self, k: usize) -> usize {
        2 * self.dgs.len() + self.batteries.len() + k
    }

    /// Set-points sized for these devices, all zero.
    pub fn zero_setpoints(&self) -> Setpoints {
        Setpoints::zeros(self.dgs.len(), self.batteries.len(), self.pvs.len())
    }

    /// The affine map of the table above, before any constraint (`pv_p_mw` untouched).
    /// Missing components (a short action) count as 0.
    pub fn action_to_setpoints(&self, action: &[f64], out: &mut Setpoints) {
        let a = |k: usize| action.get(k).copied().unwrap_or(0.0);
        let nd = self.dgs.len();
        let nb = self.batteries.len();
        for (i, d) in self.dgs.iter().enumerate() {
            out.dg_p_mw[i] = affine(a(i), d.p_min_mw, d.p_max_mw);
            out.dg_q_mvar[i] = affine(a(nd + i), d.q_min_mvar, d.q_max_mvar);
        }
        for (i, b) in self.batteries.iter().enumerate() {
            out.bess_p_mw[i] = affine(a(2 * nd + i), b.p_min_mw, b.p_max_mw);
        }
        for (i, p) in self.pvs.iter().enumerate() {
            out.pv_q_mvar[i] = affine(a(2 * nd + nb + i), -p.s_max_mva, p.s_max_mva);
        }
    }

    /// The action that maps to `sp` (clamped to [−1, 1]); for policies that think in MW.
    pub fn setpoints_to_action(&self, sp: &Setpoints, action: &mut [f64]) {
        let nd = self.dgs.len();
        let nb = self.batteries.len();
        let mut put = |k: usize, v: f64| {
            if let Some(slot) = action.get_mut(k) {
                *slot = v;
            }
        };
        for (i, d) in self.dgs.iter().enumerate() {
            put(i, inverse_affine(sp.dg_p_mw[i], d.p_min_mw, d.p_max_mw));
            put(
                nd + i,
                inverse_affine(sp.dg_q_mvar[i], d.q_min_mvar, d.q_max_mvar),
            );
        }
        for (i, b) in self.batteries.iter().enumerate() {
            put(
                2 * nd + i,
                inverse_affine(sp.bess_p_mw[i], b.p_min_mw, b.p_max_mw),
            );
        }
        for (i, p) in self.pvs.iter().enumerate() {
            put(
                2 * nd + nb + i,
                inverse_affine(sp.pv_q_mvar[i], -p.s_max_mva, p.s_max_mva),
            );
        }
    }

    /// Adds the injections of the set-points to per-bus generation arrays (MW, MVAr):
    /// DG P and Q, PV P and Q, battery P (positive = discharge = generation).
    pub fn add_injections(&self, sp: &Setpoints, pg_mw: &mut [f64], qg_mvar: &mut [f64]) {
        for (k, d) in self.dgs.iter().enumerate() {
            pg_mw[d.bus.0] += sp.dg_p_mw[k];
            qg_mvar[d.bus.0] += sp.dg_q_mvar[k];
        }
        for (k, p) in self.pvs.iter().enumerate() {
            pg_mw[p.bus.0] += sp.pv_p_mw[k];
            qg_mvar[p.bus.0] += sp.pv_q_mvar[k];
        }
        for (k, b) in self.batteries.iter().enumerate() {
            pg_mw[b.bus.0] += sp.bess_p_mw[k];
        }
    }

    /// Applies the equipment constraints (eqs. 9–15) to `sp` in place; sets
    /// `pv_p_mw` to the available power. Non-finite requests become the lower bound
    /// of their window, never NaN.
    pub fn clip(&self, state: &DeviceState<'_>, dt_h: f64, sp: &mut Setpoints) {
        for (i, d) in self.dgs.iter().enumerate() {
            sp.dg_p_mw[i] = d.clip_p_mw(state.dg_p_prev_mw[i], sp.dg_p_mw[i]);
            sp.dg_q_mvar[i] = d.clip_q_mvar(sp.dg_q_mvar[i]);
        }
        for (i, b) in self.batteries.iter().enumerate() {
            sp.bess_p_mw[i] = b.clip_p_mw(state.soc_frac[i], sp.bess_p_mw[i], dt_h);
        }
        for (i, p) in self.pvs.iter().enumerate() {
            let p_mw = state.pv_available_mw[i];
            sp.pv_p_mw[i] = p_mw;
            sp.pv_q_mvar[i] = p.clip_q_mvar(p_mw, sp.pv_q_mvar[i]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::devices::tests::{bess, dg, pv};
    use super::*;

    fn devices() -> Devices {
        Devices {
            dgs: vec![dg(), dg()],
            pvs: vec![pv(), pv()],
            batteries: vec![bess(), bess()],
        }
    }

    #[test]
    fn affine_map_and_inverse() {
        assert_eq!(affine(-1.0, -0.4, 0.6), -0.4);
        assert_eq!(affine(1.0, -0.4, 0.6), 0.6);
        assert!((affine(0.0, -0.4, 0.6) - 0.1).abs() < 1e-15);
        assert_eq!(affine(3.0, 0.0, 0.8), 0.8);
        assert_eq!(affine(f64::NAN, 0.0, 0.8), 0.4);
        for x in [-0.4, 0.0, 0.25, 0.6] {
            assert!((affine(inverse_affine(x, -0.4, 0.6), -0.4, 0.6) - x).abs() < 1e-15);
        }
        assert_eq!(inverse_affine(5.0, 0.0, 1.0), 1.0);
        assert_eq!(inverse_affine(5.0, 1.0, 1.0), 0.0);
    }

    #[test]
    fn action_layout_and_every_clipping_rule() {
        let dev = devices();
        assert_eq!(dev.action_dim(), 8);
        let mut sp = dev.zero_setpoints();
        //            DG P        DG Q        BESS P      PV Q
        let action = [1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -0.5];
        dev.action_to_setpoints(&action, &mut sp);
        assert_eq!(sp.dg_p_mw, vec![0.8, 0.0]);
        assert_eq!(sp.dg_q_mvar, vec![0.6, -0.4]);
        assert_eq!(sp.bess_p_mw, vec![0.5, -0.5]);
        assert_eq!(sp.pv_q_mvar, vec![1.0, -0.5]);
        let state = DeviceState {
            dg_p_prev_mw: &[0.0, 0.7],
            soc_frac: &[0.12, 0.88],
            pv_available_mw: &[0.6, 0.0],
        };
        dev.clip(&state, 0.25, &mut sp);
        assert_eq!(sp.dg_p_mw[0], 0.2); // ramp up from the initial 0
        assert!((sp.dg_p_mw[1] - 0.5).abs() < 1e-15); // ramp down from 0.7
        assert_eq!(sp.dg_q_mvar, vec![0.6, -0.4]); // inside the rating
        assert!((sp.bess_p_mw[0] - 0.152).abs() < 1e-12); // SOC floor
        assert!((sp.bess_p_mw[1] + 0.04 / 0.2375).abs() < 1e-12); // SOC ceiling
        assert_eq!(sp.pv_p_mw, vec![0.6, 0.0]); // available power, applied
        assert!((sp.pv_q_mvar[0] - 0.8).abs() < 1e-15); // inverter circle at P = 0.6
        assert_eq!(sp.pv_q_mvar[1], -0.5); // P = 0: the whole circle is free
    }

    #[test]
    fn setpoints_round_trip_through_the_action() {
        let dev = devices();
        let mut sp = dev.zero_setpoints();
        sp.dg_p_mw = vec![0.3, 0.0];
        sp.dg_q_mvar = vec![0.0, 0.2];
        sp.bess_p_mw = vec![-0.25, 0.1];
        sp.pv_q_mvar = vec![0.0, -0.3];
        let mut a = [9.0; 8];
        dev.setpoints_to_action(&sp, &mut a);
        let mut back = dev.zero_setpoints();
        dev.action_to_setpoints(&a, &mut back);
        for (x, y) in [
            (&sp.dg_p_mw, &back.dg_p_mw),
            (&sp.dg_q_mvar, &back.dg_q_mvar),
            (&sp.bess_p_mw, &back.bess_p_mw),
            (&sp.pv_q_mvar, &back.pv_q_mvar),
        ] {
            for (u, v) in x.iter().zip(y) {
                assert!((u - v).abs() < 1e-12);
            }
        }
    }
}
