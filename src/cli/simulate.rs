//! `rl2 simulate`: one day of the energy-management environment under a fixed policy.
//!
//! Prints the day's summary (cost, VVR, BVR, violation times, min/max V), or with
//! `--json` the summary as one JSON object; `--csv FILE` writes the per-step trace.
//! Penalties do not enter here (the final reward is β_r·r): the figures are physical.

use std::path::PathBuf;
use std::sync::Arc;

use super::CliError;
use crate::env::{
    policy_by_name, run_day, write_trace_csv, AdnEnv, ControllerStep, DayMetrics, NoPenalty,
    Policy, Scenario, Shield, ShieldConfig, ShieldedPolicy, TraceRow,
};
use crate::mpc::{FarModel, MpcConfig, MpcPolicy, MpcSummary};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario directory (holding scenario.json), e.g. cases/ieee33.
    #[arg(long)]
    pub case: PathBuf,
    /// Day to run, YYYY-MM-DD (default: the scenario's test day).
    #[arg(long)]
    pub day: Option<String>,
    /// `idle`, `rule`, `constant:X` (every action component X in [-1, 1]), or
    /// `mpc:FORECAST`: rolling-horizon MPC on the DistFlow model, re-solved every step
    /// from the measured state, with FORECAST `persistence` (the step's load and PV held),
    /// `profile` (the mean of the training days of the same month and kind of day),
    /// `blend:H` (the profile plus the step's measured deviation from it, halving every H
    /// hours ahead), `oracle` (the day's true profiles) or `noisy:SIGMA` (the oracle with
    /// relative error SIGMA).
    #[arg(long, default_value = "idle")]
    pub policy: String,
    #[command(flatten)]
    pub mpc: MpcArgs,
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

/// The MPC's settings on the command line (`rl2 simulate --policy mpc:FORECAST`).
#[derive(Debug, Clone, PartialEq, clap::Args)]
pub struct MpcArgs {
    /// Steps in the MPC's model, the current one included (default: to the end of the
    /// day).
    #[arg(long)]
    pub horizon: Option<usize>,
    /// Steps the MPC models one by one, the rest of its horizon merged into hours (e.g. 8:
    /// about a quarter of the solve time). Default: every step on its own.
    #[arg(long, value_name = "N")]
    pub fine_steps: Option<usize>,
    /// The MPC solves every K steps only and follows its plan in between (at most
    /// --fine-steps): fewer solves for a controller that sees each measurement only when
    /// it re-plans. Default 1: a solve at every step.
    #[arg(long, value_name = "K", default_value_t = 1)]
    pub replan_every: usize,
    /// The MPC's far steps (after --fine-steps) merged into blocks of H hours instead of
    /// one: a smaller model of the far horizon. Default 1.
    #[arg(long, value_name = "H", default_value_t = 1)]
    pub far_block_hours: usize,
    /// Rounds of Clarabel's iterative refinement of each Newton step's linear solve, at
    /// most, in the MPC's solves: 1 gives the same days on ieee33 and ieee69 (to 1e-5 k)
    /// at 0.7–0.85 × the solve time; 0 made ieee69's days 0.01–0.03 k dearer. Default:
    /// Clarabel's 10.
    #[arg(long, value_name = "R", default_value_t = crate::baseline::CLARABEL_REFINEMENT_ROUNDS)]
    pub kkt_refinement_rounds: u32,
    /// What the MPC's far steps (after --fine-steps) model: `network` (the feeder, as
    /// the fine steps) or `balance` (one active-power balance each, the feeder's losses
    /// a quadratic in the devices' powers: no buses or branches there, a smaller model).
    #[arg(long, value_name = "MODEL", default_value = "network")]
    pub far_model: String,
}

impl Default for MpcArgs {
    /// The controller of the MPC rows: every step solved, the far steps in hours of the
    /// feeder, Clarabel's own effort.
    fn default() -> MpcArgs {
        MpcArgs {
            horizon: None,
            fine_steps: None,
            replan_every: 1,
            far_block_hours: 1,
            kkt_refinement_rounds: crate::baseline::CLARABEL_REFINEMENT_ROUNDS,
            far_model: "network".into(),
        }
    }
}

/// A policy from its command-line name (see [`crate::env::policy_by_name`]).
pub fn parse_policy(spec: &str) -> Result<Box<dyn Policy>, CliError> {
    policy_by_name(spec)
        .map(|p| p as Box<dyn Policy>)
        .ok_or_else(|| {
            CliError::Usage(format!(
                "unknown policy `{spec}`: use idle, rule, constant:X with X in [-1, 1], or mpc:FORECAST"
            ))
        })
}

/// The MPC of `--policy mpc:FORECAST`, or `None` for another policy.
pub(crate) fn parse_mpc(
    spec: &str,
    o: &MpcArgs,
    scenario: &Arc<Scenario>,
) -> Result<Option<MpcPolicy>, CliError> {
    if !spec.starts_with("mpc:") {
        let d = MpcArgs::default();
        if o.horizon.is_some()
            || o.replan_every != d.replan_every
            || o.far_block_hours != d.far_block_hours
            || o.kkt_refinement_rounds != d.kkt_refinement_rounds
            || o.far_model != d.far_model
        {
            return Err(CliError::Usage(
                "--horizon, --replan-every, --far-block-hours, --far-model and \
                 --kkt-refinement-rounds are the MPC's: use them with --policy mpc:FORECAST"
                    .into(),
            ));
        }
        return Ok(None);
    }
    let config = MpcConfig::parse_with(spec, o.horizon, o.fine_steps)
        .and_then(|c| c.replanning_every(o.replan_every))
        .and_then(|c| c.merging_far_hours(o.far_block_hours))
        .and_then(|c| c.modelling_far(FarModel::parse(&o.far_model)?))
        .map(|c| c.refining_kkt(o.kkt_refinement_rounds))
        .map_err(|e| CliError::Usage(e.to_string()))?;
    Ok(Some(MpcPolicy::new(Arc::clone(scenario), config)))
}

/// Runs the MPC on `day`: the day's metrics and its trace with the controller's columns.
pub(crate) fn run_mpc_day(
    env: &mut AdnEnv,
    mpc: &mut MpcPolicy,
    day: crate::env::Day,
) -> Result<(DayMetrics, Vec<TraceRow>), CliError> {
    let (m, mut rows) = run_day(env, mpc, day)?;
    for (row, s) in rows.iter_mut().zip(mpc.log()) {
        row.controller = Some(ControllerStep {
            solve_time_s: s.solve_time_s,
            status: s.status.clone(),
            band_slack_pu2: s.band_slack_pu2,
            capacity_slack_mva2: s.capacity_slack_mva2,
            fallback: s.fallback.clone().unwrap_or_default(),
        });
    }
    Ok((m, rows))
}

pub fn run(args: &Args) -> Result<(), CliError> {
    let scenario = Arc::new(Scenario::load(&args.case)?);
    let mpc = parse_mpc(&args.policy, &args.mpc, &scenario)?;
    let day = match &args.day {
        Some(d) => scenario.day(d)?,
        None => scenario.test_day(),
    };
    let mut env = AdnEnv::new(Arc::clone(&scenario), Arc::new(NoPenalty))?;
    if let Some(mut mpc) = mpc {
        if args.shield {
            return Err(CliError::Usage(
                "--shield corrects a learned policy's actions; the MPC plans inside the band itself"
                    .into(),
            ));
        }
        let (m, rows) = run_mpc_day(&mut env, &mut mpc, day)?;
        if let Some(path) = &args.csv {
            write_trace_file(path, &scenario, &rows)?;
        }
        let summary = mpc.summary();
        if args.json {
            let mut v = summary_json(&scenario, &args.policy, &m)?;
            if let Some(obj) = v.as_object_mut() {
                obj.insert("mpc".into(), serde_json::to_value(&summary)?);
            }
            println!("{v}");
        } else {
            print_summary(&scenario, &args.policy, &m);
            print_mpc(&summary);
        }
        return Ok(());
    }
    let mut policy = parse_policy(&args.policy)?;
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

/// The controller's lines of the summary.
pub(crate) fn print_mpc(s: &MpcSummary) {
    println!(
        "  MPC ({})        solve {:.3} s per step (worst {:.3} s), {:.1} s for the day",
        s.forecast, s.solve_time_mean_s, s.solve_time_max_s, s.day_time_s
    );
    if s.relaxed_steps > 0 || s.fallback_steps > 0 {
        println!(
            "  MPC relaxed        {} step(s) could not meet the hard band or a rating in the model; {} fallback(s)",
            s.relaxed_steps, s.fallback_steps
        );
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Flags {
        #[command(flatten)]
        mpc: MpcArgs,
    }

    /// `MpcArgs::default()` (the MPC rows' controller, and what `parse_mpc` takes as "no
    /// MPC flag given") is what clap gives without a flag.
    #[test]
    fn the_default_mpc_args_are_the_command_lines() {
        let parsed = Flags::try_parse_from(["rl2"]).unwrap().mpc;
        assert_eq!(parsed, MpcArgs::default());
        let changed = Flags::try_parse_from(["rl2", "--far-model", "balance"]).unwrap();
        assert_ne!(changed.mpc, MpcArgs::default());
    }
}
