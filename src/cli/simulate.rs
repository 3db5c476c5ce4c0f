//! `rl2 simulate`: one day of the energy-management environment under a fixed policy.
//!
//! Prints the day's summary (cost, VVR, BVR, violation times, min/max V), or with
//! `--json` the summary as one JSON object; `--csv FILE` writes the per-step trace.
//! Penalties do not enter here (the final reward is β_r·r): the figures are physical.

use std::path::PathBuf;
use std::sync::Arc;

use super::CliError;
use crate::env::{
    policy_by_name, run_day, write_trace_csv, AdnEnv, DayMetrics, NoPenalty, Policy, Scenario,
    Shield, ShieldConfig, ShieldedPolicy, TraceRow,
};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario directory (holding scenario.json), e.g. cases/ieee33.
    #[arg(long)]
    pub case: PathBuf,
    /// Day to run, YYYY-MM-DD (default: the scenario's test day).
    #[arg(long)]
    pub day: Option<String>,
    /// `idle`, `rule`, or `constant:X` (every action component X in [-1, 1]).
    #[arg(long, default_value = "idle")]
    pub policy: String,
    /// Write the per-step trace (set-points, P0, cost, VVR, BVR, min/max V, SOC) here.
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Print the summary as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Run the policy behind the AC power-flow safety shield; the summary adds what the
    /// shield did (interventions, unsafe steps, the cost it added).
    #[arg(long)]
    pub shield: bool,
}

/// A policy from its command-line name (see [`crate::env::policy_by_name`]).
pub fn parse_policy(spec: &str) -> Result<Box<dyn Policy>, CliError> {
    policy_by_name(spec)
        .map(|p| p as Box<dyn Policy>)
        .ok_or_else(|| {
            CliError::Usage(format!(
                "unknown policy `{spec}`: use idle, rule or constant:X with X in [-1, 1]"
            ))
        })
}

pub fn run(args: &Args) -> Result<(), CliError> {
    let mut policy = parse_policy(&args.policy)?;
    let scenario = Arc::new(Scenario::load(&args.case)?);
    let day = match &args.day {
        Some(d) => scenario.day(d)?,
        None => scenario.test_day(),
    };
    let mut env = AdnEnv::new(Arc::clone(&scenario), Arc::new(NoPenalty))?;
    let (m, rows, shield) = if args.shield {
        let shield = Shield::new(Arc::clone(&scenario), ShieldConfig::default())?;
        let mut shielded = ShieldedPolicy::new(policy, shield);
        let (m, mut rows) = run_day(&mut env, &mut shielded, day)?;
        for (row, d) in rows.iter_mut().zip(shielded.decisions()) {
            row.shield = Some(d.clone());
        }
        (m, rows, Some(shielded.summary()))
    } else {
        let (m, rows) = run_day(&mut env, policy.as_mut(), day)?;
        (m, rows, None)
    };
    if let Some(path) = &args.csv {
        write_trace_file(path, &scenario, &rows)?;
    }
    let label = format!(
        "{}{}",
        args.policy,
        if args.shield { "+shield" } else { "" }
    );
    if args.json {
        let mut v = summary_json(&scenario, &label, &m)?;
        if let (Some(obj), Some(s)) = (v.as_object_mut(), &shield) {
            obj.insert("shield".into(), serde_json::to_value(s)?);
        }
        println!("{v}");
    } else {
        print_summary(&scenario, &label, &m);
        if let Some(s) = &shield {
            super::summary::print_shield("day", s);
        }
    }
    Ok(())
}

/// The per-step trace as CSV at `path`, written atomically.
pub(crate) fn write_trace_file(
    path: &std::path::Path,
    scenario: &Scenario,
    rows: &[TraceRow],
) -> Result<(), CliError> {
    let mut csv = Vec::new();
    write_trace_csv(&mut csv, scenario, rows)?;
    crate::atomic::write_file(path, &csv).map_err(|e| {
        std::io::Error::new(e.kind(), format!("cannot write {}: {e}", path.display()))
    })?;
    Ok(())
}

fn hhmm(scenario: &Scenario, step: usize) -> String {
    let minute = (step as f64 * scenario.dt_h * 60.0).round() as usize;
    format!("{:02}:{:02}", minute / 60, minute % 60)
}

/// The day summary as one JSON object (see [`crate::env::DayMetrics::summary_json`]).
pub(crate) fn summary_json(
    scenario: &Scenario,
    policy: &str,
    m: &DayMetrics,
) -> Result<serde_json::Value, CliError> {
    Ok(m.summary_json(&scenario.name, policy)?)
}

/// The day summary in words (`rl2 test` prints the same).
pub(crate) fn print_summary(s: &Scenario, policy: &str, m: &DayMetrics) {
    println!("{} {} policy {policy}: {} steps", s.name, m.day, m.steps);
    println!("  cost                {:.4} k", m.cost_k);
    println!(
        "  VVR mean            {:.5}  ({} bus-steps outside [{}, {}] pu)",
        m.vvr_mean, m.voltage_violations, s.v_min_pu, s.v_max_pu
    );
    println!(
        "  BVR mean            {:.5}  ({} branch-steps above {} MVA)",
        m.bvr_mean, m.branch_violations, s.s_max_mva
    );
    println!(
        "  min V               {:.5} pu at bus {}, step {} ({})",
        m.min_vm_pu,
        m.min_vm_bus,
        m.min_vm_step,
        hhmm(s, m.min_vm_step)
    );
    println!(
        "  max V               {:.5} pu at bus {}, step {} ({})",
        m.max_vm_pu,
        m.max_vm_bus,
        m.max_vm_step,
        hhmm(s, m.max_vm_step)
    );
    if m.pf_failures > 0 {
        println!(
            "  power flow FAILED at step {}: the day ended early",
            m.steps.saturating_sub(1)
        );
    }
}
