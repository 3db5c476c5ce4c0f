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
}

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
    let mut header = trace_csv_header(s);
    if shielded {
        for c in SHIELD_COLUMNS {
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
        writeln!(w, "{line}")?;
    }
    Ok(())
}
