//! `rl2 train`: SAC on a scenario with one penalty design (eq. 24), with a progress bar,
//! a per-episode log, checkpoints and resume.
//!
//! The output directory holds, when the command ends:
//!
//! ```text
//! <out>/
//!   design.json     written first: the verified design and where it came from
//!   train.jsonl     one line per episode (reward r', cost, penalties, VVR, losses, …)
//!   checkpoint.rl2  the agent and the full training state (every N episodes and at the end)
//!   train.json      written last: the record of the run and the test-day metrics
//! ```
//!
//! `--method sac-lag` trains SAC-Lagrangian instead ([`crate::sac::lagrangian`]): the
//! reward has no designed penalty, λ·c with a learned λ takes its place, and the design
//! only feeds the logged penalty columns.
//!
//! Without `--penalty` the default L2 design is used: `C_V(v) = 1000·(max(0, v_min − v)² +
//! max(0, v − v_max)²)` and `C_brch(s) = max(0, s − s_max)²`, zero inside the limits and
//! quadratic outside ([`crate::penalty::default_design`]).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::demonstrations::{make_demonstrations, DemonstrationsRecord};
use super::files::{read_design_file, read_preset, verified_penalty, write_json};
use super::simulate::print_summary;
use super::summary::{print_shield, print_yardsticks};
use super::{fail, flat, CliError};
use crate::env::{
    AdnEnv, DayMetrics, DaysSummary, Scenario, Shield, ShieldConfig, ShieldSummary, Yardsticks,
};
pub use crate::penalty::default_design;
use crate::penalty::PenaltyDesign;
use crate::sac::adn::TaskOptions;
use crate::sac::{self, Preset, SacConfig, TrainConfig, CHECKPOINT_FILE, LOG_FILE};

/// The design file written at the start of a training, beside the checkpoint.
pub const DESIGN_FILE: &str = "design.json";
/// The record written at the end of a training.
pub const RECORD_FILE: &str = "train.json";

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario directory (holding scenario.json), e.g. cases/ieee33.
    #[arg(long)]
    pub case: PathBuf,
    /// Penalty design: the JSON of prompts/penalty-design.md (a model's answer), or a
    /// design.json / train.json written by rl2 (the design under its "design" key).
    /// Default: the L2 design (1000·(max(0, v_min−v)² + max(0, v−v_max)²), max(0, s−s_max)²);
    /// with --resume, the design recorded in --out.
    #[arg(long, value_name = "FILE")]
    pub penalty: Option<PathBuf>,
    /// Training episodes (days) of the whole run; with --resume, the new total.
    #[arg(long, default_value_t = 500)]
    pub episodes: usize,
    /// Seed of the run (network initialization, days, noise, exploration) [default: 1;
    /// with --resume, the recorded seed].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Output directory (design.json, train.jsonl, checkpoint.rl2, train.json).
    #[arg(long)]
    pub out: PathBuf,
    /// Write the checkpoint every N episodes (0: only at the end).
    #[arg(long, default_value_t = 50)]
    pub checkpoint_every: usize,
    /// Continue the training whose checkpoint is in --out, up to --episodes.
    #[arg(long)]
    pub resume: bool,
    /// Training preset: `rl2` (the default: the policy-quality study's best
    /// configuration, which learns from the optimum of every training day as
    /// demonstrations, made once per scenario and cached, see --demo-cache),
    /// `rl2-no-demos` (the same without demonstrations: no optimiser in the training),
    /// `paper` (Table II exactly, plain r'), `mpc-clone` (not reinforcement learning:
    /// MPC with the profile forecast run through every training day and cloned into a
    /// 512-unit actor; train it with --episodes 1), or a JSON file overlaying one of them
    /// (`{"base": "paper", "name": "...", "sac": {...}, "reward": {...}, "observation":
    /// "paper"|"tariff"|"calendar"|"storage"}`; `"sac": {"action_map": "balance"}` reads the
    /// swing DG relative to the feeder's balance point). Not with --resume: the recorded one
    /// is used.
    #[arg(long, value_name = "NAME|FILE", conflicts_with = "resume")]
    pub preset: Option<String>,
    /// SAC hyperparameters as JSON (every field of `SacConfig`; missing ones keep the
    /// paper's Table II values), replacing the preset's. Not with --resume.
    #[arg(long, value_name = "FILE", conflicts_with = "resume")]
    pub sac: Option<PathBuf>,
    /// Random-action steps before the first update [default: 1000, or the --sac file's].
    #[arg(long, conflicts_with = "resume")]
    pub warmup_steps: Option<usize>,
    /// Safe exploration: every action passes the AC power-flow safety shield before it
    /// is applied (and stored for learning); the test and validation days run shielded.
    /// Not with --resume: the recorded setting is used.
    #[arg(long, conflicts_with = "resume")]
    pub shield: bool,
    /// No progress bar or progress messages (the final summary is still printed).
    #[arg(long)]
    pub quiet: bool,
    /// `sac`: the paper's SAC on the penalised reward r' (eq. 24); `sac-lag`:
    /// SAC-Lagrangian on the plain cost reward r (eq. 23) under a budget on VVR + BVR,
    /// with a learned multiplier (the design then only feeds the logged penalty
    /// columns). Not with --resume: the recorded preset says.
    #[arg(long, value_enum, default_value_t = Method::Sac, conflicts_with = "resume")]
    pub method: Method,
    /// SAC-Lag's budget d on the mean per-step VVR + BVR [default: 1e-3].
    #[arg(long, value_name = "D", conflicts_with = "resume")]
    pub cost_limit: Option<f64>,
    /// Where a preset with demonstrations (`demo_fraction` above 0) keeps the optimum of
    /// each training day, one file per day, reused by later trainings of the same
    /// scenario [default: $RL2_CACHE_DIR, $XDG_CACHE_HOME/rl2 or ~/.cache/rl2, then
    /// demonstrations/<scenario>].
    #[arg(long, value_name = "DIR")]
    pub demo_cache: Option<PathBuf>,
}

/// The learner of `rl2 train`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Method {
    Sac,
    SacLag,
}

/// `train.json`: what was trained, how, and how the policy does on the test day.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TrainRecord {
    pub rl2_version: String,
    pub scenario: String,
    pub case_dir: String,
    pub seed: u64,
    pub episodes: usize,
    /// The design file, or "default L2".
    pub design_source: String,
    pub design: PenaltyDesign,
    pub sac: SacConfig,
    /// The preset the run was configured with (its `sac` is the same as `sac` above).
    pub preset: Preset,
    /// Mean episode reward r' over the last tenth of the episodes.
    pub converged_reward: f64,
    /// Environment steps of the whole run.
    pub env_steps: u64,
    /// Training seconds of the whole run (resumed sessions summed).
    pub wall_s: f64,
    pub steps_per_s: f64,
    /// The deterministic policy on the scenario's test day.
    pub test: DayMetrics,
    /// Σ r' over the test day.
    pub test_final_reward: f64,
    /// The deterministic policy over the scenario's validation days.
    pub validation: DaysSummary,
    /// The idle and rule policies on the same days.
    pub yardsticks: Yardsticks,
    /// The demonstrations of a preset with `demo_fraction` above 0 (None: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub demonstrations: Option<DemonstrationsRecord>,
    /// The safety shield of `--shield` (None: trained and tested unshielded).
    #[serde(default)]
    pub shield: Option<ShieldConfig>,
    /// What the shield did on the test day and over the validation days.
    #[serde(default)]
    pub test_shield: Option<ShieldSummary>,
    #[serde(default)]
    pub validation_shield: Option<ShieldSummary>,
}

fn same_formulas(a: &PenaltyDesign, b: &PenaltyDesign) -> bool {
    a.voltage_penalty.formula == b.voltage_penalty.formula
        && a.branch_penalty.formula == b.branch_penalty.formula
}

/// The design, its source label and the seed of this command (a resumed run takes both
/// from the design.json it recorded).
fn choose_design(
    args: &Args,
    scenario: &Scenario,
) -> Result<(PenaltyDesign, String, u64), CliError> {
    let given = match &args.penalty {
        Some(p) => Some((read_design_file(p)?, p.display().to_string())),
        None => None,
    };
    let recorded_path = args.out.join(DESIGN_FILE);
    // A fresh training, or a checkpoint with no design.json beside it (from `rl2 run`).
    if !args.resume || !recorded_path.is_file() {
        let (design, source) = given.unwrap_or_else(|| (default_design(), "default L2".into()));
        return Ok((design, source, args.seed.unwrap_or(1)));
    }
    let rec: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(&recorded_path)
            .map_err(|e| fail(format!("cannot read {}: {e}", recorded_path.display())))?,
    )
    .map_err(|e| fail(format!("{}: not valid JSON: {e}", recorded_path.display())))?;
    let recorded = read_design_file(&recorded_path)?;
    let at = recorded_path.display();
    if let Some(name) = rec.get("scenario").and_then(|v| v.as_str()) {
        if name != scenario.name {
            return Err(fail(format!(
                "{at}: field `scenario`: this training is on {name}, not on {}",
                scenario.name
            )));
        }
    }
    let seed = args
        .seed
        .or_else(|| rec.get("seed").and_then(serde_json::Value::as_u64))
        .unwrap_or(1);
    let source = rec
        .get("design_source")
        .and_then(|v| v.as_str())
        .unwrap_or("recorded")
        .to_string();
    match given {
        Some((d, p)) if !same_formulas(&d, &recorded) => Err(fail(format!(
            "{p}: not the penalty design this training started with ({at}); \
             resume without --penalty, or start a new training in another --out"
        ))),
        _ => Ok((recorded, source, seed)),
    }
}

/// The preset of a new training: `--preset`, with `--sac` and `--warmup-steps` on top.
fn preset_for(args: &Args) -> Result<Preset, CliError> {
    let mut preset = read_preset(args.preset.as_deref())?;
    if let Some(p) = &args.sac {
        let text = std::fs::read_to_string(p)
            .map_err(|e| fail(format!("cannot read {}: {e}", p.display())))?;
        preset.sac = serde_json::from_str::<SacConfig>(&text)
            .map_err(|e| fail(format!("{}: {e}", p.display())))?;
    }
    if let Some(w) = args.warmup_steps {
        preset.sac.warmup_steps = w;
    }
    match (args.method, args.cost_limit) {
        (Method::SacLag, d) => {
            let mut lag = preset.sac.lagrangian.take().unwrap_or_default();
            lag.cost_limit = d.unwrap_or(lag.cost_limit);
            preset.sac.lagrangian = Some(lag);
        }
        (Method::Sac, Some(_)) => {
            return Err(CliError::Usage(
                "--cost-limit is SAC-Lag's budget: pass --method sac-lag".into(),
            ))
        }
        (Method::Sac, None) => {}
    }
    preset.validate().map_err(flat)?;
    Ok(preset)
}

/// The preset recorded in `design.json` of a training being resumed (a training from
/// before presets were recorded ran the paper's).
fn recorded_preset(out: &Path) -> Result<Preset, CliError> {
    let path = out.join(DESIGN_FILE);
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Ok(Preset::paper());
    };
    let rec: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| fail(format!("{}: not valid JSON: {e}", path.display())))?;
    match rec.get("preset") {
        None => Ok(Preset::paper()),
        Some(v) => serde_json::from_value(v.clone())
            .map_err(|e| fail(format!("{}: field `preset`: {e}", path.display()))),
    }
}

/// The shield setting recorded in `design.json` of a training being resumed.
fn recorded_shield(out: &Path) -> Result<Option<ShieldConfig>, CliError> {
    let path = out.join(DESIGN_FILE);
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Ok(None);
    };
    let rec: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| fail(format!("{}: not valid JSON: {e}", path.display())))?;
    match rec.get("shield") {
        None | Some(serde_json::Value::Null) => Ok(None),
        Some(v) => serde_json::from_value(v.clone())
            .map(Some)
            .map_err(|e| fail(format!("{}: field `shield`: {e}", path.display()))),
    }
}

pub fn run(args: &Args) -> Result<(), CliError> {
    if args.episodes == 0 {
        return Err(CliError::Usage("--episodes must be at least 1".into()));
    }
    let scenario = Arc::new(Scenario::load(&args.case)?);
    let checkpoint = args.out.join(CHECKPOINT_FILE);
    match (args.resume, checkpoint.is_file()) {
        (true, false) => {
            return Err(fail(format!(
                "{}: no {CHECKPOINT_FILE} to resume from",
                args.out.display()
            )))
        }
        (false, true) => {
            return Err(fail(format!(
                "{} already holds a training ({CHECKPOINT_FILE}); pass --resume to continue it \
                 or choose another --out",
                args.out.display()
            )))
        }
        _ => {}
    }
    let (design, source, seed) = choose_design(args, &scenario)?;
    let penalty = verified_penalty(&design, &source, &scenario)?;
    let (preset, shield_config) = if args.resume {
        (recorded_preset(&args.out)?, recorded_shield(&args.out)?)
    } else {
        (preset_for(args)?, args.shield.then(ShieldConfig::default))
    };
    let new_shield = || -> Result<Option<Shield>, CliError> {
        Ok(match shield_config {
            Some(c) => Some(Shield::new(Arc::clone(&scenario), c)?),
            None => None,
        })
    };
    std::fs::create_dir_all(&args.out)
        .map_err(|e| fail(format!("cannot create {}: {e}", args.out.display())))?;
    if !args.resume {
        write_json(
            &args.out.join(DESIGN_FILE),
            &serde_json::json!({
                "rl2_version": crate::VERSION,
                "scenario": scenario.name,
                "case_dir": args.case.display().to_string(),
                "seed": seed,
                "design_source": source,
                "design": design,
                "preset": preset,
                "shield": shield_config,
            }),
        )?;
    }
    if !args.quiet {
        let method = match &preset.sac.lagrangian {
            Some(l) => format!(
                "SAC-Lag (budget {} per step; penalty only logged:",
                l.cost_limit
            ),
            None => "SAC (penalty".into(),
        };
        eprintln!(
            "rl2 train: {} episodes of {method} {source}) on {} (seed {seed}, preset {}) → {}",
            args.episodes,
            scenario.name,
            preset.name,
            args.out.display()
        );
    }
    let cfg = TrainConfig {
        episodes: args.episodes,
        seed,
        checkpoint_every: args.checkpoint_every,
        out_dir: Some(args.out.clone()),
        progress: !args.quiet,
        ..TrainConfig::default()
    };
    let (demos, demo_record) = if preset.sac.demo_fraction > 0.0 {
        let (d, r) = make_demonstrations(
            &scenario,
            &preset,
            args.demo_cache.as_deref(),
            &args.out,
            args.quiet,
        )?;
        (Some(d), Some(r))
    } else {
        (None, None)
    };
    let mut env =
        AdnEnv::with_observation(Arc::clone(&scenario), Arc::new(penalty), preset.observation)?;
    let options = || -> Result<TaskOptions, CliError> {
        Ok(TaskOptions {
            shield: new_shield()?,
            demonstrations: demos.clone(),
        })
    };
    let outcome = if args.resume {
        sac::adn::resume_with(&mut env, &preset, &checkpoint, &cfg, options()?)
    } else {
        sac::adn::train_with(&mut env, &preset, &cfg, options()?)
    }
    .map_err(flat)?;
    let mut shield = new_shield()?;
    let test = sac::adn::test_day_detail(
        &outcome.agent,
        &mut env,
        scenario.test_day(),
        shield.as_mut(),
    )
    .map_err(flat)?;
    let (validation, validation_shield) =
        sac::adn::validation_days(&outcome.agent, &mut env, shield.as_mut()).map_err(flat)?;
    let yardsticks = Yardsticks::compute(Arc::clone(&scenario), scenario.test_day())?;
    let env_steps: u64 = outcome.log.iter().map(|e| e.steps as u64).sum();
    let wall_s = outcome.log.last().map_or(0.0, |e| e.wall_s);
    let record = TrainRecord {
        rl2_version: crate::VERSION.to_string(),
        scenario: scenario.name.clone(),
        case_dir: args.case.display().to_string(),
        seed,
        episodes: args.episodes,
        design_source: source,
        design,
        sac: outcome.agent.config().clone(),
        preset,
        converged_reward: outcome.converged_reward,
        env_steps,
        wall_s,
        steps_per_s: env_steps as f64 / wall_s.max(1e-9),
        test: test.metrics.clone(),
        test_final_reward: test.final_reward,
        validation,
        yardsticks,
        demonstrations: demo_record,
        shield: shield_config,
        test_shield: test.shield.clone(),
        validation_shield,
    };
    write_json(&args.out.join(RECORD_FILE), &record)?;
    println!(
        "trained {} episodes ({env_steps} steps) in {wall_s:.1} s, {:.0} steps/s; converged reward {:.4}",
        args.episodes, record.steps_per_s, record.converged_reward
    );
    print_summary(
        &scenario,
        &format!("sac ({})", checkpoint.display()),
        &test.metrics,
    );
    print_yardsticks(&test.metrics, &record.validation, &record.yardsticks);
    if let (Some(t), Some(v)) = (&record.test_shield, &record.validation_shield) {
        print_shield("test day", t);
        print_shield("validation days", v);
    }
    println!(
        "results: {} ({LOG_FILE}, {CHECKPOINT_FILE}, {RECORD_FILE})",
        args.out.display()
    );
    Ok(())
}
