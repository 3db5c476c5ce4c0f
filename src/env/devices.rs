//! Device models and their equipment constraints (paper eqs. 9–15).
//!
//! - DG (eqs. 9–11): `P_t ∈ [max(P_min, P_{t−1} − R), min(P_max, P_{t−1} + R)]`,
//!   `Q_t ∈ [Q_min, Q_max]`; `P_{−1}` = `p_initial_mw` (0 in the spec). If the ramp window
//!   and the rating do not overlap (possible only when `p_initial_mw` lies outside
//!   `[P_min, P_max]`), the set-point moves by the ramp towards the rating.
//! - PV (eq. 12): `P_t = P_av,t = S_max · g_t` (no curtailment),
//!   `|Q_t| ≤ √(S_max² − P_t²)`.
//! - BESS (eqs. 13–15), `P > 0` discharges, SOC as a fraction of `E` (MWh):
//!   discharge `SOC_t = SOC_{t−1} − P·Δt/(η·E)`, charge `SOC_t = SOC_{t−1} − η·P·Δt/E`.
//!   The largest feasible powers keeping `SOC_t ∈ [SOC_min, SOC_max]` are
//!   `P_dis,max = (SOC_{t−1} − SOC_min)·η·E/Δt` and
//!   `P_ch,max = (SOC_max − SOC_{t−1})·E/(η·Δt)`, so
//!   `P_t ∈ [max(P_min, −P_ch,max), min(P_max, P_dis,max)]`.

use crate::grid::{BusId, BusIdx, Network};

use super::error::EnvError;
use super::scenario_file::{BessFile, Checker, DgFile, PvFile};

/// A diesel generator (eqs. 6, 9–11).
#[derive(Clone, Debug, PartialEq)]
pub struct DgSpec {
    pub bus: BusIdx,
    pub bus_id: BusId,
    pub p_min_mw: f64,
    pub p_max_mw: f64,
    pub q_min_mvar: f64,
    pub q_max_mvar: f64,
    /// R_up = R_down (eq. 11), MW per step.
    pub ramp_mw_per_step: f64,
    /// P before the first step of a day.
    pub p_initial_mw: f64,
    /// ρ_DG (eq. 6), per kWh.
    pub cost_per_kwh: f64,
}

/// A PV inverter (eq. 12).
#[derive(Clone, Debug, PartialEq)]
pub struct PvSpec {
    pub bus: BusIdx,
    pub bus_id: BusId,
    pub s_max_mva: f64,
    /// Column of the profile file giving the per-unit available power.
    pub profile_column: String,
}

/// A battery (eqs. 7, 13–15). Positive power discharges into the grid.
#[derive(Clone, Debug, PartialEq)]
pub struct BessSpec {
    pub bus: BusIdx,
    pub bus_id: BusId,
    pub p_min_mw: f64,
    pub p_max_mw: f64,
    pub energy_mwh: f64,
    pub soc_min_frac: f64,
    pub soc_max_frac: f64,
    pub soc_initial_frac: f64,
    /// η of eq. (15), applied on both charge and discharge.
    pub efficiency: f64,
    pub cost_charge_per_kwh: f64,
    pub cost_discharge_per_kwh: f64,
}

/// Clamp that never panics and maps NaN to `lo` (`f64::clamp` panics on `lo > hi`).
#[inline]
pub(crate) fn clamp(x: f64, lo: f64, hi: f64) -> f64 {
    if x >= hi {
        hi
    } else if x > lo {
        x
    } else {
        lo
    }
}

impl DgSpec {
    /// The feasible active-power window after `p_prev_mw` (eqs. 9 and 11).
    pub fn p_window_mw(&self, p_prev_mw: f64) -> (f64, f64) {
        let lo = (p_prev_mw - self.ramp_mw_per_step).max(self.p_min_mw);
        let hi = (p_prev_mw + self.ramp_mw_per_step).min(self.p_max_mw);
        if lo <= hi {
            (lo, hi)
        } else if p_prev_mw < self.p_min_mw {
            let p = p_prev_mw + self.ramp_mw_per_step;
            (p, p)
        } else {
            let p = p_prev_mw - self.ramp_mw_per_step;
            (p, p)
        }
    }

    /// `p_mw` clipped into the ramp window ∩ rating.
    pub fn clip_p_mw(&self, p_prev_mw: f64, p_mw: f64) -> f64 {
        let (lo, hi) = self.p_window_mw(p_prev_mw);
        clamp(p_mw, lo, hi)
    }

    /// `q_mvar` clipped into `[Q_min, Q_max]` (eq. 10).
    pub fn clip_q_mvar(&self, q_mvar: f64) -> f64 {
        clamp(q_mvar, self.q_min_mvar, self.q_max_mvar)
    }
}

impl PvSpec {
    /// The inverter's reactive capability at active power `p_mw` (eq. 12).
    pub fn q_limit_mvar(&self, p_mw: f64) -> f64 {
        (self.s_max_mva * self.s_max_mva - p_mw * p_mw)
            .max(0.0)
            .sqrt()
    }

    /// `q_mvar` clipped to the inverter circle.
    pub fn clip_q_mvar(&self, p_mw: f64, q_mvar: f64) -> f64 {
        let lim = self.q_limit_mvar(p_mw);
        clamp(q_mvar, -lim, lim)
    }
}

impl BessSpec {
    /// The feasible power window at state of charge `soc_frac` (eqs. 13–15).
    pub fn p_window_mw(&self, soc_frac: f64, dt_h: f64) -> (f64, f64) {
        let e = self.energy_mwh;
        let dis_max = ((soc_frac - self.soc_min_frac) * self.efficiency * e / dt_h).max(0.0);
        let ch_max = ((self.soc_max_frac - soc_frac) * e / (self.efficiency * dt_h)).max(0.0);
        (self.p_min_mw.max(-ch_max), self.p_max_mw.min(dis_max))
    }

    /// `p_mw` clipped to the largest feasible power.
    pub fn clip_p_mw(&self, soc_frac: f64, p_mw: f64, dt_h: f64) -> f64 {
        let (lo, hi) = self.p_window_mw(soc_frac, dt_h);
        clamp(p_mw, lo, hi)
    }

    /// SOC after applying `p_mw` for `dt_h` (eq. 15). The result is clamped into the band
    /// only to remove rounding (a clipped power lands on the bound up to 1 ulp).
    pub fn next_soc_frac(&self, soc_frac: f64, p_mw: f64, dt_h: f64) -> f64 {
        let soc = if p_mw >= 0.0 {
            soc_frac - p_mw * dt_h / (self.efficiency * self.energy_mwh)
        } else {
            soc_frac - self.efficiency * p_mw * dt_h / self.energy_mwh
        };
        clamp(soc, self.soc_min_frac, self.soc_max_frac)
    }
}

/// The bus of a device entry: a bus of the case, not the slack.
fn device_bus(
    net: &Network,
    number: u32,
    field: &str,
    chk: &Checker<'_>,
) -> Result<(BusIdx, BusId), EnvError> {
    let id = BusId(number);
    let idx = net.bus_idx(id).ok_or_else(|| {
        let lo = net.buses.iter().map(|b| b.id.0).min().unwrap_or(0);
        let hi = net.buses.iter().map(|b| b.id.0).max().unwrap_or(0);
        EnvError::field(
            chk.path,
            field,
            format!(
                "bus {number} is not a bus of `{}` (buses {lo}–{hi})",
                net.name
            ),
        )
    })?;
    if idx == net.slack {
        return Err(EnvError::field(
            chk.path,
            field,
            format!("bus {number} is the slack bus; a device there has no effect"),
        ));
    }
    Ok((idx, id))
}

impl DgSpec {
    /// The DG of entry `k` of the file's `dgs`, checked.
    pub(crate) fn from_file(
        k: usize,
        d: &DgFile,
        net: &Network,
        chk: &Checker<'_>,
    ) -> Result<DgSpec, EnvError> {
        let n = |s: &str| format!("dgs[{k}].{s}");
        let (bus, bus_id) = device_bus(net, d.bus, &n("bus"), chk)?;
        chk.non_negative(&n("p_min_mw"), d.p_min_mw)?;
        chk.ordered(&n("p_min_mw"), d.p_min_mw, &n("p_max_mw"), d.p_max_mw)?;
        chk.ordered(
            &n("q_min_mvar"),
            d.q_min_mvar,
            &n("q_max_mvar"),
            d.q_max_mvar,
        )?;
        chk.non_negative(&n("ramp_mw_per_step"), d.ramp_mw_per_step)?;
        chk.within(&n("p_initial_mw"), d.p_initial_mw, 0.0, d.p_max_mw)?;
        chk.non_negative(&n("cost_per_kwh"), d.cost_per_kwh)?;
        Ok(DgSpec {
            bus,
            bus_id,
            p_min_mw: d.p_min_mw,
            p_max_mw: d.p_max_mw,
            q_min_mvar: d.q_min_mvar,
            q_max_mvar: d.q_max_mvar,
            ramp_mw_per_step: d.ramp_mw_per_step,
            p_initial_mw: d.p_initial_mw,
            cost_per_kwh: d.cost_per_kwh,
        })
    }
}

impl PvSpec {
    /// The PV inverter of entry `k` of the file's `pvs`, checked.
    pub(crate) fn from_file(
        k: usize,
        p: &PvFile,
        net: &Network,
        chk: &Checker<'_>,
    ) -> Result<PvSpec, EnvError> {
        let (bus, bus_id) = device_bus(net, p.bus, &format!("pvs[{k}].bus"), chk)?;
        chk.positive(&format!("pvs[{k}].s_max_mva"), p.s_max_mva)?;
        Ok(PvSpec {
            bus,
            bus_id,
            s_max_mva: p.s_max_mva,
            profile_column: p.profile_column.clone(),
        })
    }
}

impl BessSpec {
    /// The battery of entry `k` of the file's `batteries`, checked.
    pub(crate) fn from_file(
        k: usize,
        b: &BessFile,
        net: &Network,
        chk: &Checker<'_>,
    ) -> Result<BessSpec, EnvError> {
        let n = |s: &str| format!("batteries[{k}].{s}");
        let (bus, bus_id) = device_bus(net, b.bus, &n("bus"), chk)?;
        chk.non_positive(&n("p_min_mw"), b.p_min_mw)?;
        chk.non_negative(&n("p_max_mw"), b.p_max_mw)?;
        chk.positive(&n("energy_mwh"), b.energy_mwh)?;
        chk.within(&n("soc_min_frac"), b.soc_min_frac, 0.0, 1.0)?;
        chk.ordered(
            &n("soc_min_frac"),
            b.soc_min_frac,
            &n("soc_max_frac"),
            b.soc_max_frac,
        )?;
        chk.within(&n("soc_max_frac"), b.soc_max_frac, 0.0, 1.0)?;
        chk.within(
            &n("soc_initial_frac"),
            b.soc_initial_frac,
            b.soc_min_frac,
            b.soc_max_frac,
        )?;
        chk.within(&n("efficiency"), b.efficiency, f64::MIN_POSITIVE, 1.0)?;
        chk.non_negative(&n("cost_charge_per_kwh"), b.cost_charge_per_kwh)?;
        chk.non_negative(&n("cost_discharge_per_kwh"), b.cost_discharge_per_kwh)?;
        Ok(BessSpec {
            bus,
            bus_id,
            p_min_mw: b.p_min_mw,
            p_max_mw: b.p_max_mw,
            energy_mwh: b.energy_mwh,
            soc_min_frac: b.soc_min_frac,
            soc_max_frac: b.soc_max_frac,
            soc_initial_frac: b.soc_initial_frac,
            efficiency: b.efficiency,
            cost_charge_per_kwh: b.cost_charge_per_kwh,
            cost_discharge_per_kwh: b.cost_discharge_per_kwh,
        })
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) fn dg() -> DgSpec {
        DgSpec {
            bus: BusIdx(17),
            bus_id: BusId(18),
            p_min_mw: 0.0,
            p_max_mw: 0.8,
            q_min_mvar: -0.4,
            q_max_mvar: 0.6,
            ramp_mw_per_step: 0.2,
            p_initial_mw: 0.0,
            cost_per_kwh: 0.55,
        }
    }
    pub(crate) fn pv() -> PvSpec {
        PvSpec {
            bus: BusIdx(21),
            bus_id: BusId(22),
            s_max_mva: 1.0,
            profile_column: "PV3".into(),
        }
    }
    pub(crate) fn bess() -> BessSpec {
        BessSpec {
            bus: BusIdx(20),
            bus_id: BusId(21),
            p_min_mw: -0.5,
            p_max_mw: 0.5,
            energy_mwh: 2.0,
            soc_min_frac: 0.1,
            soc_max_frac: 0.9,
            soc_initial_frac: 0.5,
            efficiency: 0.95,
            cost_charge_per_kwh: 0.02,
            cost_discharge_per_kwh: 0.02,
        }
    }

    #[test]
    fn dg_ramp_and_rating() {
        let g = dg();
        assert_eq!(g.clip_p_mw(0.0, 0.8), 0.2); // ramp up from 0
        assert_eq!(g.clip_p_mw(0.0, -0.3), 0.0); // rating floor
        assert_eq!(g.clip_p_mw(0.7, 0.8), 0.8); // rating ceiling inside the ramp
        assert!((g.clip_p_mw(0.7, 0.0) - 0.5).abs() < 1e-15); // ramp down
        assert_eq!(g.clip_p_mw(0.4, 0.45), 0.45); // inside: unchanged
        assert_eq!(g.clip_q_mvar(0.9), 0.6);
        assert_eq!(g.clip_q_mvar(-0.9), -0.4);
        assert_eq!(g.clip_p_mw(0.4, f64::NAN), 0.2); // NaN goes to the floor, no panic
        let g = DgSpec {
            p_min_mw: 0.3,
            ..dg()
        }; // start below a minimum: ramp towards it
        assert_eq!(g.p_window_mw(0.0), (0.2, 0.2));
    }

    #[test]
    fn pv_inverter_circle() {
        let p = pv();
        assert!((p.q_limit_mvar(0.6) - 0.8).abs() < 1e-15);
        assert!((p.clip_q_mvar(0.6, 1.0) - 0.8).abs() < 1e-15);
        assert!((p.clip_q_mvar(0.6, -1.0) + 0.8).abs() < 1e-15);
        assert_eq!(p.clip_q_mvar(0.6, 0.3), 0.3);
        assert_eq!(p.q_limit_mvar(1.0), 0.0);
    }

    #[test]
    fn bess_soc_both_directions_with_efficiency() {
        let b = bess();
        // Discharge 0.38 MW for 15 min: SOC falls by 0.38·0.25/(0.95·2) = 0.05.
        assert!((b.next_soc_frac(0.5, 0.38, 0.25) - 0.45).abs() < 1e-15);
        // Charge 0.4 MW for 15 min: SOC rises by 0.95·0.4·0.25/2 = 0.0475.
        assert!((b.next_soc_frac(0.5, -0.4, 0.25) - 0.5475).abs() < 1e-15);
        assert_eq!(b.next_soc_frac(0.5, 0.0, 0.25), 0.5);
    }

    #[test]
    fn bess_clipped_to_the_soc_band() {
        let b = bess();
        // Near empty: SOC 0.12 allows (0.02)·0.95·2/0.25 = 0.152 MW of discharge.
        let p = b.clip_p_mw(0.12, 0.5, 0.25);
        assert!((p - 0.152).abs() < 1e-12, "{p}");
        assert!((b.next_soc_frac(0.12, p, 0.25) - 0.1).abs() < 1e-12);
        // Near full: SOC 0.88 allows (0.02)·2/(0.95·0.25) = 0.168421 MW of charge.
        let p = b.clip_p_mw(0.88, -0.5, 0.25);
        assert!((p + 0.04 / 0.2375).abs() < 1e-12, "{p}");
        assert!((b.next_soc_frac(0.88, p, 0.25) - 0.9).abs() < 1e-12);
        // Mid band: only the rating binds.
        assert_eq!(b.clip_p_mw(0.5, 0.7, 0.25), 0.5);
        assert_eq!(b.clip_p_mw(0.5, -0.7, 0.25), -0.5);
        // At a bound: no further discharge / charge.
        assert_eq!(b.clip_p_mw(0.1, 0.3, 0.25), 0.0);
        assert_eq!(b.clip_p_mw(0.9, -0.3, 0.25), 0.0);
    }
}
