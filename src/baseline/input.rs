//! What the DistFlow model needs of a scenario day, as plain data in MW, MVAr and pu:
//! the radial feeder, the devices, and the day's loads, PV availability and prices.
//! `DayData::from_scenario` (in `from_env.rs`) fills it from an env `Scenario`; tests
//! build small ones by hand.

use serde::Serialize;

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BusData {
    /// The case's bus number.
    pub id: u32,
    /// Shunt conductance / susceptance at 1 pu (MW consumed, MVAr injected).
    pub gs_mw: f64,
    pub bs_mvar: f64,
}

/// An in-service branch between two bus indices, per-unit on `base_mva`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BranchData {
    pub from: usize,
    pub to: usize,
    pub r_pu: f64,
    pub x_pu: f64,
    /// Total line charging; lumped as shunts of b/2 at both ends.
    pub b_pu: f64,
    /// Index of the branch in the case (`network.branches`).
    pub case_index: usize,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DgData {
    pub bus: usize,
    pub p_min_mw: f64,
    pub p_max_mw: f64,
    pub q_min_mvar: f64,
    pub q_max_mvar: f64,
    pub ramp_mw_per_step: f64,
    pub p_initial_mw: f64,
    pub cost_per_kwh: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PvData {
    pub bus: usize,
    pub s_max_mva: f64,
    /// Available active power per step (no curtailment: P = P_av).
    pub p_available_mw: Vec<f64>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BessData {
    pub bus: usize,
    pub p_min_mw: f64,
    pub p_max_mw: f64,
    pub energy_mwh: f64,
    pub soc_min_frac: f64,
    pub soc_max_frac: f64,
    pub soc_initial_frac: f64,
    pub efficiency: f64,
    pub cost_charge_per_kwh: f64,
    pub cost_discharge_per_kwh: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DayData {
    pub case_name: String,
    pub day: String,
    pub base_mva: f64,
    pub buses: Vec<BusData>,
    pub slack: usize,
    pub slack_vm_pu: f64,
    pub branches: Vec<BranchData>,
    pub dgs: Vec<DgData>,
    pub pvs: Vec<PvData>,
    pub batteries: Vec<BessData>,
    pub steps: usize,
    pub dt_h: f64,
    pub v_min_pu: f64,
    pub v_max_pu: f64,
    pub s_max_mva: f64,
    /// Net demand of every bus, `[step][bus]` (MW, MVAr).
    pub load_p_mw: Vec<Vec<f64>>,
    pub load_q_mvar: Vec<Vec<f64>>,
    pub buy_price_per_kwh: Vec<f64>,
    pub sell_price_per_kwh: Vec<f64>,
    /// How many steps of `dt_h` each model step spans (empty: one each). A controller
    /// that looks to the end of the day merges the far steps into hours: a step of span
    /// n lasts n·dt_h, and a DG may ramp (n_prev + n)/2 times its ramp between the
    /// averages of two merged steps.
    pub step_span: Vec<usize>,
}

impl DayData {
    /// Steps of `dt_h` that model step `t` spans.
    pub fn span(&self, t: usize) -> usize {
        self.step_span.get(t).copied().unwrap_or(1).max(1)
    }

    /// Hours of model step `t`.
    pub fn step_hours(&self, t: usize) -> f64 {
        self.dt_h * self.span(t) as f64
    }
}
