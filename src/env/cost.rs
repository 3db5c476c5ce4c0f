//! Operating cost of one step (paper eqs. 6–8, 23) in thousands ("k").
//!
//! The spec's unit: a step's cost = price [per kWh] · power [MW] · 1000 [kW/MW] · Δt [h],
//! reported in thousands, i.e. `cost_k = price · P_mw · Δt_h`
//! (1 MW bought for one 15-min step at 1.00 per kWh costs 0.25 k).
//!
//! - DG (eq. 6): `C_DG = ρ_DG · P_DG`.
//! - BESS (eq. 7): `C_BESS = ρ_dis · P` if `P ≥ 0` (discharge), `−ρ_ch · P` if `P < 0`;
//!   both are wear costs, never negative.
//! - Grid exchange (eq. 8): `C_0 = ρ_buy · P_0` if `P_0 ≥ 0` (import), `ρ_sell · P_0`
//!   otherwise (export earns, so `C_0 < 0`). `P_0` is the slack power of the AC power flow,
//!   losses included.
//! - Reward (eq. 23): `r = −(ΣC_DG + ΣC_BESS + C_0)`.

use super::devices::{BessSpec, DgSpec};
use super::mapping::Setpoints;

/// The cost of one step by part, in k.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepCost {
    pub dg_k: f64,
    pub bess_k: f64,
    pub grid_k: f64,
}

impl StepCost {
    /// `C_DG + C_BESS + C_0`.
    pub fn total_k(&self) -> f64 {
        self.dg_k + self.bess_k + self.grid_k
    }
}

/// eq. (6) for one DG.
#[inline]
pub fn dg_cost_k(dg: &DgSpec, p_mw: f64, dt_h: f64) -> f64 {
    dg.cost_per_kwh * p_mw * dt_h
}

/// eq. (7) for one battery.
#[inline]
pub fn bess_cost_k(b: &BessSpec, p_mw: f64, dt_h: f64) -> f64 {
    if p_mw >= 0.0 {
        b.cost_discharge_per_kwh * p_mw * dt_h
    } else {
        -b.cost_charge_per_kwh * p_mw * dt_h
    }
}

/// eq. (8).
#[inline]
pub fn grid_cost_k(p0_mw: f64, buy_per_kwh: f64, sell_per_kwh: f64, dt_h: f64) -> f64 {
    if p0_mw >= 0.0 {
        buy_per_kwh * p0_mw * dt_h
    } else {
        sell_per_kwh * p0_mw * dt_h
    }
}

/// The cost of a step with applied set-points `sp` and substation import `p0_mw`.
pub fn step_cost(
    dgs: &[DgSpec],
    batteries: &[BessSpec],
    sp: &Setpoints,
    p0_mw: f64,
    buy_per_kwh: f64,
    sell_per_kwh: f64,
    dt_h: f64,
) -> StepCost {
    let dg_k = dgs
        .iter()
        .zip(&sp.dg_p_mw)
        .map(|(d, &p)| dg_cost_k(d, p, dt_h))
        .sum();
    let bess_k = batteries
        .iter()
        .zip(&sp.bess_p_mw)
        .map(|(b, &p)| bess_cost_k(b, p, dt_h))
        .sum();
    StepCost {
        dg_k,
        bess_k,
        grid_k: grid_cost_k(p0_mw, buy_per_kwh, sell_per_kwh, dt_h),
    }
}

#[cfg(test)]
mod tests {
    use super::super::devices::tests::{bess, dg};
    use super::*;

    #[test]
    fn hand_computed_costs() {
        // The spec's example: 1 MW bought for one step at 1.00 → 0.25 k.
        assert_eq!(grid_cost_k(1.0, 1.0, 0.5, 0.25), 0.25);
        // Export of 0.4 MW at a sell price of 0.15 earns 0.4·0.15·0.25 = 0.015 k.
        assert!((grid_cost_k(-0.4, 0.3, 0.15, 0.25) + 0.015).abs() < 1e-15);
        // DG at 0.8 MW, 0.55 per kWh: 0.8·0.55·0.25 = 0.11 k.
        assert!((dg_cost_k(&dg(), 0.8, 0.25) - 0.11).abs() < 1e-15);
        // BESS: 0.5 MW either way at 0.02 costs 0.0025 k; never negative.
        assert!((bess_cost_k(&bess(), 0.5, 0.25) - 0.0025).abs() < 1e-15);
        assert!((bess_cost_k(&bess(), -0.5, 0.25) - 0.0025).abs() < 1e-15);

        let mut sp = Setpoints::zeros(2, 2, 0);
        sp.dg_p_mw = vec![0.2, 0.4];
        sp.bess_p_mw = vec![-0.5, 0.3];
        let c = step_cost(&[dg(), dg()], &[bess(), bess()], &sp, 2.0, 0.6, 0.3, 0.25);
        assert!((c.dg_k - 0.6 * 0.55 * 0.25).abs() < 1e-15);
        assert!((c.bess_k - 0.8 * 0.02 * 0.25).abs() < 1e-15);
        assert!((c.grid_k - 2.0 * 0.6 * 0.25).abs() < 1e-15);
        assert!((c.total_k() - (0.0825 + 0.004 + 0.3)).abs() < 1e-15);
    }
}
