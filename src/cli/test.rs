//! `rl2 test`: the deterministic policy `tanh μ(s)` of a trained agent on a named day.
//!
//! Prints the day summary of `rl2 simulate` (or with `--json` the same JSON object, plus
//! the day's reward sums and where the agent and penalty came from). The penalty design
//! changes only the final reward r' (eq. 24), never the physical metrics; by default it
//! is the design recorded beside the checkpoint (train.json, then design.json; for a
//! round of `rl2 run`, the round's design.json), else the default L2 design of
//! `rl2 train`.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::files::{read_design_file, verified_penalty};
use super::simulate::{print_summary, summary_json, write_trace_file};
use super::summary::{print_shield, print_yardsticks};
use super::train::{default_design, DESIGN_FILE, RECORD_FILE};
use super::CliError;
use super::{fail, flat};
use crate::env::{split_by_price_window, NoPenalty, Scenario, Shield, ShieldConfig, Yardsticks};
use crate::penalty::PenaltyDesign;
use crate::sac::{self, AgentEnsemble, SacAgent, CHECKPOINT_FILE};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario directory (holding scenario.json), e.g. cases/ieee33.
    #[arg(long)]
    pub case: PathBuf,
    /// The agent: a checkpoint or agent file, or a `rl2 train --out` directory (its
    /// checkpoint.rl2). Given more than once, the agents act as one, each step's action
    /// the mean of their deterministic actions (an ensemble, e.g. a campaign's seeds of
    /// one preset); the penalty design is the first one's.
    #[arg(long, value_name = "CHECKPOINT|DIR", required = true)]
    pub policy: Vec<PathBuf>,
    /// Day to run, YYYY-MM-DD (default: the scenario's test day).
    #[arg(long)]
    pub day: Option<String>,
    /// Penalty design for r' (default: the one recorded beside the checkpoint, else the
    /// default L2 design).
    #[arg(long, value_name = "FILE")]
    pub penalty: Option<PathBuf>,
    /// Print the summary as one JSON object (the keys of `rl2 simulate --json`, plus
    /// final_reward, reward, voltage_penalty, branch_penalty, penalty, checkpoint,
    /// validation and yardsticks).
    #[arg(long)]
    pub json: bool,
    /// Write the per-step trace of the policy on the day (the columns of
    /// `rl2 simulate --csv`) to this file.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Write the dispatch figure (SVG: price, DG P, battery P and SOC, minimum voltage
    /// per step) of the policy beside the rule policy's on the same day.
    #[arg(long, value_name = "FILE")]
    pub figure: Option<PathBuf>,
    /// Add the MISOCP schedule of this `rl2 baseline --solve` result file (same day) to
    /// the figure.
    #[arg(long, value_name = "RESULT_JSON", requires = "figure")]
    pub misocp: Option<PathBuf>,
    /// Run the MPC with this forecast (persistence, profile, blend:H, oracle, noisy:SIGMA) on the
    /// same day: its schedule goes into --figure, and the day's cost is split by price
    /// window and device beside the agent's (what the agent pays more, and where).
    #[arg(long, value_name = "FORECAST")]
    pub mpc: Option<String>,
    /// Run the policy behind the AC power-flow safety shield (every action checked with
    /// the step's power flow and corrected when a limit would break); the summary adds
    /// the shield's interventions, its unsafe steps and the cost it added.
    #[arg(long)]
    pub shield: bool,
}

/// The checkpoint file named by `--policy`.
fn checkpoint_path(policy: &Path) -> Result<PathBuf, CliError> {
    if policy.is_dir() {
        let c = policy.join(CHECKPOINT_FILE);
        if !c.is_file() {
            return Err(fail(format!(
                "{}: no {CHECKPOINT_FILE} in this directory",
                policy.display()
            )));
        }
        Ok(c)
    } else {
        Ok(policy.to_path_buf())
    }
}

/// The design of `--penalty`, else the one recorded beside `checkpoint`, else the default.
fn design_for(
    penalty: Option<&Path>,
    checkpoint: &Path,
) -> Result<(PenaltyDesign, String), CliError> {
    if let Some(p) = penalty {
        return Ok((read_design_file(p)?, p.display().to_string()));
    }
    let dir = checkpoint.parent().unwrap_or(Path::new("."));
    let mut candidates = vec![dir.join(RECORD_FILE), dir.join(DESIGN_FILE)];
    // `rl2 run` keeps a round's checkpoint in round-NN/train/ and its design in round-NN/.
    if dir.file_name().is_some_and(|n| n == "train") {
        if let Some(round) = dir.parent() {
            candidates.push(round.join(DESIGN_FILE));
        }
    }
    for p in candidates {
        if p.is_file() {
            return Ok((read_design_file(&p)?, p.display().to_string()));
        }
    }
    Ok((default_design(), "default L2".into()))
}

pub fn run(args: &Args) -> Result<(), CliError> {
    let scenario = Arc::new(Scenario::load(&args.case)?);
    let day = match &args.day {
        Some(d) => scenario.day(d)?,
        None => scenario.test_day(),
    };
    let checkpoints = args
        .policy
        .iter()
        .map(|p| checkpoint_path(p))
        .collect::<Result<Vec<_>, _>>()?;
    let members = checkpoints
        .iter()
        .map(|c| SacAgent::load(c).map_err(flat))
        .collect::<Result<Vec<_>, _>>()?;
    let agent = AgentEnsemble::new(members).map_err(flat)?;
    let checkpoint = &checkpoints[0];
    let (design, source) = design_for(args.penalty.as_deref(), checkpoint)?;
    let penalty = verified_penalty(&design, &source, &scenario)?;
    let mut env = sac::adn::env_for_agent(Arc::clone(&scenario), Arc::new(penalty), &agent)
        .map_err(|e| fail(format!("{}: {e}", checkpoint.display())))?;
    let mut shield = match args.shield {
        true => Some(Shield::new(Arc::clone(&scenario), ShieldConfig::default())?),
        false => None,
    };
    let t = sac::adn::test_day_detail(&agent, &mut env, day, shield.as_mut()).map_err(flat)?;
    if let Some(path) = &args.csv {
        write_trace_file(path, &scenario, &t.trace)?;
    }
    let profile = scenario.day_profile(day);
    let mpc_rows = match &args.mpc {
        Some(f) => {
            let spec = format!("mpc:{}", f.trim_start_matches("mpc:"));
            let mut mpc =
                super::simulate::parse_mpc(&spec, &super::simulate::MpcArgs::default(), &scenario)?
                    .ok_or_else(|| fail(format!("--mpc {f}: not an MPC forecast")))?;
            let mut plain = crate::env::AdnEnv::new(Arc::clone(&scenario), Arc::new(NoPenalty))?;
            let (_, rows) = super::simulate::run_mpc_day(&mut plain, &mut mpc, day)?;
            Some((spec, rows))
        }
        None => None,
    };
    if let Some(path) = &args.figure {
        let svg = super::dispatch::dispatch_figure(
            &scenario,
            day,
            ("SAC policy", &t.trace),
            args.misocp.as_deref(),
            mpc_rows.as_ref().map(|(n, r)| (n.as_str(), r.as_slice())),
        )?;
        crate::atomic::write_file(path, svg.as_bytes())
            .map_err(|e| fail(format!("cannot write {}: {e}", path.display())))?;
    }
    let (validation, validation_shield) =
        sac::adn::validation_days(&agent, &mut env, shield.as_mut()).map_err(flat)?;
    let yardsticks = Yardsticks::compute(Arc::clone(&scenario), day)?;
    let names: Vec<String> = checkpoints
        .iter()
        .map(|c| c.display().to_string())
        .collect();
    let policy = format!(
        "{}:{}{}",
        if names.len() > 1 {
            "sac-ensemble"
        } else {
            "sac"
        },
        names.join(","),
        if args.shield { "+shield" } else { "" }
    );
    if args.json {
        let mut v = summary_json(&scenario, &policy, &t.metrics)?;
        if let Some(obj) = v.as_object_mut() {
            obj.insert("final_reward".into(), t.final_reward.into());
            obj.insert("reward".into(), t.reward.into());
            obj.insert("voltage_penalty".into(), t.voltage_penalty.into());
            obj.insert("branch_penalty".into(), t.branch_penalty.into());
            obj.insert("penalty".into(), source.into());
            obj.insert("checkpoint".into(), checkpoint.display().to_string().into());
            if names.len() > 1 {
                obj.insert("ensemble".into(), names.clone().into());
            }
            obj.insert("validation".into(), serde_json::to_value(&validation)?);
            obj.insert("yardsticks".into(), serde_json::to_value(&yardsticks)?);
            if shield.is_some() {
                obj.insert("shield".into(), serde_json::to_value(&t.shield)?);
                obj.insert(
                    "validation_shield".into(),
                    serde_json::to_value(&validation_shield)?,
                );
            }
            if let Some((name, rows)) = &mpc_rows {
                let split = |r: &[crate::env::TraceRow]| {
                    split_by_price_window(
                        &scenario,
                        r,
                        &profile.buy_price_per_kwh,
                        &profile.sell_price_per_kwh,
                    )
                };
                obj.insert(
                    "versus".into(),
                    serde_json::json!({
                        "policy": name,
                        "cost_k": rows.iter().map(|r| r.cost_k).sum::<f64>(),
                        "agent_by_window": split(&t.trace),
                        "mpc_by_window": split(rows),
                    }),
                );
            }
        }
        println!("{v}");
    } else {
        print_summary(&scenario, &policy, &t.metrics);
        println!(
            "  final reward r'     {:.4}  (r = {:.4}, voltage penalty {:.4}, branch penalty {:.4}; penalty {source})",
            t.final_reward, t.reward, t.voltage_penalty, t.branch_penalty
        );
        print_yardsticks(&t.metrics, &validation, &yardsticks);
        if let (Some(ts), Some(vs)) = (&t.shield, &validation_shield) {
            print_shield("test day", ts);
            print_shield("validation days", vs);
        }
        if let Some((name, rows)) = &mpc_rows {
            print_versus(&scenario, &profile, &t.trace, name, rows);
        }
    }
    Ok(())
}

/// The agent's day against the MPC's, by price window and device: what the agent pays
/// more (+) or less (−), in k.
fn print_versus(
    scenario: &Scenario,
    profile: &crate::env::DayProfile,
    agent: &[crate::env::TraceRow],
    name: &str,
    mpc: &[crate::env::TraceRow],
) {
    let (buy, sell) = (&profile.buy_price_per_kwh, &profile.sell_price_per_kwh);
    let a = split_by_price_window(scenario, agent, buy, sell);
    let m = split_by_price_window(scenario, mpc, buy, sell);
    let total = |s: &[crate::env::WindowSplit]| s.iter().map(|w| w.total_k).sum::<f64>();
    println!(
        "  against {name}: {:.4} k against {:.4} k ({:+.4} k); by price window, agent − MPC:",
        total(&a),
        total(&m),
        total(&a) - total(&m)
    );
    println!("    window        price   DG MWh   DG k  battery MWh  battery k  grid MWh  grid k   total k");
    for (x, y) in a.iter().zip(&m) {
        println!(
            "    {:<12}  {:>5.2}  {:>+7.3}  {:>+6.3}  {:>+11.3}  {:>+9.3}  {:>+8.3}  {:>+6.3}  {:>+8.4}",
            x.window,
            x.buy_price_per_kwh,
            x.dg_mwh - y.dg_mwh,
            x.dg_k - y.dg_k,
            x.bess_mwh - y.bess_mwh,
            x.bess_k - y.bess_k,
            x.grid_mwh - y.grid_mwh,
            x.grid_k - y.grid_k,
            x.total_k - y.total_k
        );
    }
}
