//! The bridge from env's `Scenario` to [`DayData`].

use crate::env::{Day, Scenario};

use super::input::*;
use super::BaselineError;

impl DayData {
    /// The day `day` of `scenario`, noise-free (the env's `day_profile`).
    pub fn from_scenario(scenario: &Scenario, day: Day) -> Result<DayData, BaselineError> {
        let net = &scenario.network;
        let mut branches = Vec::new();
        for (k, br) in net
            .branches
            .iter()
            .enumerate()
            .filter(|(_, b)| b.in_service)
        {
            let (a, b) = (net.buses[br.from.0].id, net.buses[br.to.0].id);
            if (br.tap_ratio - 1.0).abs() > 1e-12 || br.shift_deg != 0.0 {
                return Err(BaselineError::Unsupported(format!(
                    "branch {a}-{b} is a transformer (ratio {}, shift {} deg); the branch flow model here has lines only",
                    br.tap_ratio, br.shift_deg
                )));
            }
            branches.push(BranchData {
                from: br.from.0,
                to: br.to.0,
                r_pu: br.r_pu,
                x_pu: br.x_pu,
                b_pu: br.b_pu,
                case_index: k,
            });
        }
        let slack = net.slack.0;
        let slack_vm_pu = net
            .gens
            .iter()
            .find(|g| g.in_service && g.bus.0 == slack)
            .map_or(net.buses[slack].vm_pu, |g| g.vg_pu);
        let profile = scenario.day_profile(day);
        let pvs = scenario
            .pvs()
            .iter()
            .zip(&profile.pv_available_frac)
            .map(|(pv, frac)| PvData {
                bus: pv.bus.0,
                s_max_mva: pv.s_max_mva,
                p_available_mw: frac.iter().map(|g| pv.s_max_mva * g).collect(),
            })
            .collect();
        Ok(DayData {
            case_name: scenario.name.clone(),
            day: day.to_string(),
            base_mva: net.base_mva,
            buses: net
                .buses
                .iter()
                .map(|b| BusData {
                    id: b.id.0,
                    gs_mw: b.gs_mw,
                    bs_mvar: b.bs_mvar,
                })
                .collect(),
            slack,
            slack_vm_pu,
            branches,
            dgs: scenario
                .dgs()
                .iter()
                .map(|d| DgData {
                    bus: d.bus.0,
                    p_min_mw: d.p_min_mw,
                    p_max_mw: d.p_max_mw,
                    q_min_mvar: d.q_min_mvar,
                    q_max_mvar: d.q_max_mvar,
                    ramp_mw_per_step: d.ramp_mw_per_step,
                    p_initial_mw: d.p_initial_mw,
                    cost_per_kwh: d.cost_per_kwh,
                })
                .collect(),
            pvs,
            batteries: scenario
                .batteries()
                .iter()
                .map(|b| BessData {
                    bus: b.bus.0,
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
                .collect(),
            steps: scenario.steps,
            dt_h: scenario.dt_h,
            v_min_pu: scenario.v_min_pu,
            v_max_pu: scenario.v_max_pu,
            s_max_mva: scenario.s_max_mva,
            load_p_mw: profile.load_p_mw,
            load_q_mvar: profile.load_q_mvar,
            buy_price_per_kwh: profile.buy_price_per_kwh,
            sell_price_per_kwh: profile.sell_price_per_kwh,
            step_span: Vec::new(),
        })
    }
}

/// The DistFlow MISOCP of `day` of `scenario` (see [`super::distflow`]).
pub fn build(scenario: &Scenario, day: Day) -> Result<super::MisocpModel, BaselineError> {
    scenario.check_day(day)?;
    super::build_from_data(DayData::from_scenario(scenario, day)?)
}
