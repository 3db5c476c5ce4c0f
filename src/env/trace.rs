//! Per-step traces of a day and their CSV form.

use std::io::{self, Write};

use serde::Serialize;

use super::adn::StepResult;
use super::mapping::Setpoints;
use super::scenario::Scenario;
use super::shield::{ShieldDecision, ShieldReason};

/// One step of a day, as written to the trace CSV.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct TraceRow {
    pub step: usize,
    /// Start of the step, `HH:MM`.
    pub time: String,
    pub setpoints: Setpoints,
    pub p0_mw: f64,
    pub q0_mvar: f64,
    pub loss_mw: f64,
    pub cost_k: f64,
    pub reward: f64,
    pub voltage_penalty: f64,
    pub branch_penalty: f64,
    pub final_reward: f64,
    pub vvr: f64,
    pub bvr: f64,
    pub min_vm_pu: f64,
    pub max_vm_pu: f64,
    /// SOC after the step.
    pub soc_frac: Vec<f64>,
    pub pf_failed: bool,
    /// What the safety shield did with the step's proposal, on a shielded run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shield: Option<ShieldDecision>,
    /// What an optimising controller (MPC) reported for the step.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub controller: Option<ControllerStep>,
}

/// An optimising controller's own account of a step, for the trace: how long it solved,
/// what its solver said, and whether it had to relax the voltage band to act at all.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ControllerStep {
    pub solve_time_s: f64,
    pub status: String,
    /// The band's slack the controller's model needed at this step, pu² (0: band met).
    pub band_slack_pu2: f64,
    /// The capacity's slack it needed, MVA² (0: every branch inside its rating).
    pub capacity_slack_mva2: f64,
    /// Why the controller held its last set-points, when it did.
    pub fallback: String,
}

/// The columns a controller's trace adds, after the shield's.
const CONTROLLER_COLUMNS: [&str; 5] = [
    "controller_solve_time_s",
    "controller_status",
    "controller_band_slack_pu2",
    "controller_capacity_slack_mva2",
    "controller_fallback",
];

impl TraceRow {
    pub fn from_step(r: &StepResult, scenario: &Scenario) -> TraceRow {
        let minute = (r.step as f64 * scenario.dt_h * 60.0).round() as usize;
        TraceRow {
            step: r.step,
            time: format!("{:02}:{:02}", minute / 60, minute % 60),
            setpoints: r.setpoints.clone(),
            p0_mw: r.p0_mw,
            q0_mvar: r.q0_mvar,
            loss_mw: r.loss_mw,
            cost_k: r.cost_k,
            reward: r.reward,
            voltage_penalty: r.voltage_penalty,
            branch_penalty: r.branch_penalty,
            final_reward: r.final_reward,
            vvr: r.vvr,
            bvr: r.bvr,
            min_vm_pu: r.min_vm_pu,
            max_vm_pu: r.max_vm_pu,
            soc_frac: r.soc_frac.clone(),
            pf_failed: r.pf_failed,
            shield: None,
            controller: None,
        }
    }
}

/// The CSV header: device columns carry the device number and bus (`dg1_p_mw_bus18`).
pub fn trace_csv_header(s: &Scenario) -> String {
    let dev = &s.devices;
    let mut cols: Vec<String> = vec!["step".into(), "time".into()];
    let dg = |q: &'static str| {
        dev.dgs
            .iter()
            .enumerate()
            .map(move |(k, d)| format!("dg{}_{q}_bus{}", k + 1, d.bus_id.0))
    };
    let bs = |q: &'static str| {
        dev.batteries
            .iter()
            .enumerate()
            .map(move |(k, b)| format!("bess{}_{q}_bus{}", k + 1, b.bus_id.0))
    };
    let pv = |q: &'static str| {
        dev.pvs
            .iter()
            .enumerate()
            .map(move |(k, p)| format!("pv{}_{q}_bus{}", k + 1, p.bus_id.0))
    };
    cols.extend(dg("p_mw"));
    cols.extend(dg("q_mvar"));
    cols.extend(bs("p_mw"));
    cols.extend(pv("p_mw"));
    cols.extend(pv("q_mvar"));
    for c in [
        "p0_mw",
        "q0_mvar",
        "loss_mw",
        "cost_k",
        "reward",
        "voltage_penalty",
        "branch_penalty",
        "final_reward",
    ] {
        cols.push(c.into());
    }
    for c in ["vvr", "bvr", "min_vm_pu", "max_vm_pu"] {
        cols.push(c.into());
    }
    cols.extend(bs("soc_frac"));
    cols.push("pf_failed".into());
    cols.join(",")
}

/// The columns a shielded trace adds, after `pf_failed`.
const SHIELD_COLUMNS: [&str; 8] = [
    "shield_intervened",
    "shield_safe",
    "shield_reserve_met",
    "shield_stage",
    "shield_reason",
    "shield_reason_at",
    "shield_reason_value",
    "shield_action_distance",
];

/// The shield's columns of one row: the reason's kind, where (`bus 65`, `branch 3-4`) and
/// its value (the voltage, the apparent power, the recoverable next-step voltage).
fn shield_fields(d: &ShieldDecision) -> String {
    let flag = |b: bool| if b { "1" } else { "0" };
    let (kind, at, value) = match d.reason {
        None => ("", String::new(), String::new()),
        Some(ShieldReason::Undervoltage { bus, vm_pu }) => {
            ("undervoltage", format!("bus {bus}"), vm_pu.to_string())
        }
        Some(ShieldReason::Overvoltage { bus, vm_pu }) => {
            ("overvoltage", format!("bus {bus}"), vm_pu.to_string())
        }
        Some(ShieldReason::BranchOverload {
            from_bus,
            to_bus,
            s_mva,
        }) => (
            "branch_overload",
            format!("branch {from_bus}-{to_bus}"),
            s_mva.to_string(),
        ),
        Some(ShieldReason::PowerFlowFailed) => ("power_flow_failed", String::new(), String::new()),
        Some(ShieldReason::RampReserve { bus, vm_next_pu }) => {
            ("ramp_reserve", format!("bus {bus}"), vm_next_pu.to_string())
        }
    };
    let stage = match d.stage {
        None => "",
        Some(super::shield::ShieldStage::Reactive) => "reactive",
        Some(super::shield::ShieldStage::DgActive) => "dg_active",
        Some(super::shield::ShieldStage::Battery) => "battery",
    };
    format!(
        ",{},{},{},{stage},{kind},{at},{value},{}",
        flag(d.intervened),
        flag(d.safe),
        flag(d.reserve_met),
        d.action_distance
    )
}

/// Writes the header and one line per row; a shielded trace (any row with a shield
/// decision) adds the [`SHIELD_COLUMNS`].
pub fn write_trace_csv(w: &mut dyn Write, s: &Scenario, rows: &[TraceRow]) -> io::Result<()> {
    let shielded = rows.iter().any(|r| r.shield.is_some());
    let controlled = rows.iter().any(|r| r.controller.is_some());
    let mut header = trace_csv_header(s);
    if shielded {
        for c in SHIELD_COLUMNS {
            header.push(',');
            header += c;
        }
    }
    if controlled {
        for c in CONTROLLER_COLUMNS {
            header.push(',');
            header += c;
        }
    }
    writeln!(w, "{header}")?;
    for r in rows {
        let sp = &r.setpoints;
        let mut line = format!("{},{}", r.step, r.time);
        let flows = [
            r.p0_mw,
            r.q0_mvar,
            r.loss_mw,
            r.cost_k,
            r.reward,
            r.voltage_penalty,
            r.branch_penalty,
            r.final_reward,
        ];
        let safety = [r.vvr, r.bvr, r.min_vm_pu, r.max_vm_pu];
        let nums = sp
            .dg_p_mw
            .iter()
            .chain(&sp.dg_q_mvar)
            .chain(&sp.bess_p_mw)
            .chain(&sp.pv_p_mw)
            .chain(&sp.pv_q_mvar)
            .chain(&flows)
            .chain(&safety)
            .chain(&r.soc_frac);
        for v in nums {
            line.push(',');
            line += &v.to_string();
        }
        line += if r.pf_failed { ",1" } else { ",0" };
        if shielded {
            match &r.shield {
                Some(d) => line += &shield_fields(d),
                None => line += &",".repeat(SHIELD_COLUMNS.len()),
            }
        }
        if controlled {
            match &r.controller {
                // Status and reason are plain words; commas would split the column.
                Some(c) => {
                    line += &format!(
                        ",{},{},{},{},{}",
                        c.solve_time_s,
                        c.status.replace(',', ";"),
                        c.band_slack_pu2,
                        c.capacity_slack_mva2,
                        c.fallback.replace(',', ";")
                    )
                }
                None => line += &",".repeat(CONTROLLER_COLUMNS.len()),
            }
        }
        writeln!(w, "{line}")?;
    }
    Ok(())
}

/// A day's cost in one price window (a run of steps with the same buy price), by part:
/// where in the day and on which device two dispatches part ways.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct WindowSplit {
    /// `HH:MM–HH:MM`.
    pub window: String,
    pub buy_price_per_kwh: f64,
    /// DG energy (MWh) and its cost (k).
    pub dg_mwh: f64,
    pub dg_k: f64,
    /// Net battery discharge (MWh, + = discharge) and its wear cost (k).
    pub bess_mwh: f64,
    pub bess_k: f64,
    /// Net import at the substation (MWh) and its cost (k, export earns).
    pub grid_mwh: f64,
    pub grid_k: f64,
    /// The window's operating cost (k), as the environment booked it.
    pub total_k: f64,
}

/// Splits `rows` (a day's trace) by the price windows of `buy_price_per_kwh`.
pub fn split_by_price_window(
    scenario: &Scenario,
    rows: &[TraceRow],
    buy_price_per_kwh: &[f64],
    sell_price_per_kwh: &[f64],
) -> Vec<WindowSplit> {
    use super::cost::{bess_cost_k, dg_cost_k, grid_cost_k};
    let dt = scenario.dt_h;
    let dev = &scenario.devices;
    let hhmm = |t: usize| {
        let m = (t as f64 * dt * 60.0).round() as usize;
        format!("{:02}:{:02}", m / 60, m % 60)
    };
    let mut out: Vec<WindowSplit> = Vec::new();
    let mut start = 0;
    for (i, r) in rows.iter().enumerate() {
        let t = r.step;
        let buy = buy_price_per_kwh.get(t).copied().unwrap_or(0.0);
        let sell = sell_price_per_kwh.get(t).copied().unwrap_or(0.0);
        if out.last().is_none_or(|w| w.buy_price_per_kwh != buy) {
            if let Some(w) = out.last_mut() {
                w.window = format!("{}–{}", hhmm(start), hhmm(t));
            }
            start = t;
            out.push(WindowSplit {
                window: String::new(),
                buy_price_per_kwh: buy,
                dg_mwh: 0.0,
                dg_k: 0.0,
                bess_mwh: 0.0,
                bess_k: 0.0,
                grid_mwh: 0.0,
                grid_k: 0.0,
                total_k: 0.0,
            });
        }
        let w = out.last_mut().expect("pushed above");
        let sp = &r.setpoints;
        for (d, &p) in dev.dgs.iter().zip(&sp.dg_p_mw) {
            w.dg_mwh += p * dt;
            w.dg_k += dg_cost_k(d, p, dt);
        }
        for (b, &p) in dev.batteries.iter().zip(&sp.bess_p_mw) {
            w.bess_mwh += p * dt;
            w.bess_k += bess_cost_k(b, p, dt);
        }
        w.grid_mwh += r.p0_mw * dt;
        w.grid_k += grid_cost_k(r.p0_mw, buy, sell, dt);
        w.total_k += r.cost_k;
        if i + 1 == rows.len() {
            w.window = format!("{}–{}", hhmm(start), hhmm(t + 1));
        }
    }
    out
}
