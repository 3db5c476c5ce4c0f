//! `rl2 run`: the main job, the multi-round RL2 loop (Algorithm 1).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::CliError;
use crate::env::{Scenario, Yardsticks};
use crate::llm::{ChatSettings, Designer, DesignerChoice, OutputFormat};
use crate::refine::{self, persist::read_json, RunConfig, RunRecord};
use crate::sac::{Preset, SacConfig};

/// The RL2 loop: a designer writes the penalty functions, SAC trains on them, the policy
/// is tested on the typical day, and the results go back to the designer; K rounds.
///
/// With no model endpoint configured (RL2_LLM_BASE_URL / an API key), the offline
/// designer (no language model) runs the same loop, so this works on a fresh machine.
/// Every round is written to the output directory as it ends; `--resume DIR` continues
/// a run at its first unfinished round.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario directory (holds scenario.json and the MATPOWER case).
    #[arg(long, default_value = "cases/ieee33")]
    pub case: PathBuf,
    /// Number of design rounds K.
    #[arg(long)]
    pub rounds: Option<usize>,
    /// Training episodes (days) per round.
    #[arg(long)]
    pub episodes: Option<usize>,
    /// Seed of every round's training (and of the offline designer's choices).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Training preset: rl2 (default; learns from the optimum of every training day as
    /// demonstrations), rl2-no-demos (no optimiser in the training), paper (Table II
    /// exactly), mpc-clone (MPC distilled into the actor, for one episode: see `rl2
    /// train --help`), or a preset file (see `rl2 train --help`).
    #[arg(long, value_name = "NAME|FILE")]
    pub preset: Option<String>,
    /// The operator's safety requirements in words.
    #[arg(long, conflicts_with = "request_file")]
    pub request: Option<String>,
    /// A file holding the operator's request.
    #[arg(long)]
    pub request_file: Option<PathBuf>,
    /// offline | openai | replay:FILE (a recorded dialogue.jsonl). Default: openai when
    /// RL2_LLM_BASE_URL or an API key is set, else offline.
    #[arg(long)]
    pub designer: Option<String>,
    /// Output directory (default results/<feeder>-seed<S>-<time>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Continue the run in DIR at its first unfinished round (settings come from its run.json).
    #[arg(long, value_name = "DIR", conflicts_with = "out")]
    pub resume: Option<PathBuf>,
    /// Demonstration preset: 3 rounds of 40 episodes, no validation days (a few minutes).
    #[arg(long)]
    pub quick: bool,
    /// A round is "good" when V + branch violation times on the typical day ≤ this.
    #[arg(long, default_value_t = 10)]
    pub threshold: u32,
    /// Designer answers per round until one passes self-verification.
    #[arg(long, default_value_t = 3)]
    pub max_attempts: usize,
    /// Use the prompt templates of DIR instead of the built-in ones.
    #[arg(long, value_name = "DIR")]
    pub prompts: Option<PathBuf>,
    /// Skip testing each round on the validation days.
    #[arg(long)]
    pub no_validation: bool,
    /// Checkpoint every N episodes (0: only at the end of a round's training).
    #[arg(long, default_value_t = 100)]
    pub checkpoint_every: usize,
    #[command(flatten)]
    pub llm: LlmArgs,
    /// No progress output.
    #[arg(long)]
    pub quiet: bool,
    /// Stop after this round (tests of --resume).
    #[arg(long, hide = true)]
    pub stop_after_round: Option<usize>,
}

/// The model endpoint's settings; each falls back to its environment variable, then to
/// the paper's Table I.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct LlmArgs {
    /// Chat endpoint base URL (or RL2_LLM_BASE_URL), e.g. https://api.openai.com/v1.
    #[arg(long = "llm-base-url")]
    pub base_url: Option<String>,
    /// Model name (or RL2_LLM_MODEL), e.g. qwen-max.
    #[arg(long = "llm-model")]
    pub model: Option<String>,
    /// Sampling temperature (Table I: 0.8).
    #[arg(long = "llm-temperature")]
    pub temperature: Option<f64>,
    /// Nucleus sampling top-p (Table I: 0.8).
    #[arg(long = "llm-top-p")]
    pub top_p: Option<f64>,
    /// Largest answer in tokens.
    #[arg(long = "llm-max-tokens")]
    pub max_tokens: Option<u32>,
    /// Seconds to wait for one model answer.
    #[arg(long = "llm-timeout")]
    pub timeout: Option<f64>,
    /// The first response_format to ask with (or RL2_LLM_RESPONSE_FORMAT): json_schema
    /// (default), json_object_schema, json_object or text; a server that rejects it is
    /// asked one step further down.
    #[arg(long = "llm-response-format", value_name = "FORMAT")]
    pub response_format: Option<OutputFormat>,
}

pub fn run(args: &Args) -> Result<(), CliError> {
    let (mut cfg, designer_choice) = match &args.resume {
        Some(dir) => config_from_run(args, dir)?,
        None => config_from_args(args)?,
    };
    cfg.progress = !args.quiet;
    cfg.stop_after_round = args.stop_after_round;
    let mut designer = make_designer(designer_choice.as_deref(), &args.llm)?;
    let scenario = Arc::new(Scenario::load(&cfg.case_dir)?);
    cfg.demonstrations =
        crate::paper::demonstrations::for_preset(&cfg.preset, &scenario, cfg.progress)?;
    if cfg.progress {
        eprintln!(
            "rl2 run: {} rounds × {} episodes on {} with {} → {}",
            cfg.rounds,
            cfg.episodes,
            cfg.case_dir.display(),
            designer.label(),
            cfg.out_dir.display()
        );
    }
    let outcome = refine::run(&cfg, designer.as_mut())?;
    println!("{}", refine::summary_table(&outcome.rounds).trim_end());
    let day = scenario.test_day();
    let y = Yardsticks::compute(Arc::clone(&scenario), day)?;
    println!(
        "yardsticks on {day}: rule policy {:.2} k (VVR {:.5}), idle policy {:.2} k (VVR {:.5}); \
         validation days: rule {:.2} k, idle {:.2} k (mean of {})",
        y.rule.cost_k,
        y.rule.vvr_mean,
        y.idle.cost_k,
        y.idle.vvr_mean,
        y.rule_validation.mean_cost_k,
        y.idle_validation.mean_cost_k,
        y.rule_validation.days
    );
    println!("results: {}", outcome.dir.display());
    Ok(())
}

fn config_from_args(args: &Args) -> Result<(RunConfig, Option<String>), CliError> {
    let request = match (&args.request, &args.request_file) {
        (Some(r), _) => r.clone(),
        (None, Some(f)) => std::fs::read_to_string(f)
            .map_err(|e| CliError::Usage(format!("--request-file {}: {e}", f.display())))?,
        (None, None) => refine::DEFAULT_REQUEST.to_string(),
    };
    let (rounds, episodes) = if args.quick { (3, 40) } else { (5, 500) };
    let out = match &args.out {
        Some(o) => o.clone(),
        None => default_out_dir(&args.case, args.seed),
    };
    let designer = args.designer.clone();
    Ok((
        RunConfig {
            case_dir: args.case.clone(),
            out_dir: out,
            rounds: args.rounds.unwrap_or(rounds),
            episodes: args.episodes.unwrap_or(episodes),
            seed: args.seed,
            request,
            violation_threshold: args.threshold,
            max_design_attempts: args.max_attempts,
            prompts_dir: args.prompts.clone(),
            preset: super::files::read_preset(args.preset.as_deref())?,
            checkpoint_every: args.checkpoint_every,
            command: std::env::args().collect(),
            progress: true,
            resume: false,
            stop_after_round: None,
            stop_training_after: None,
            validate: !(args.no_validation || args.quick),
            demonstrations: None,
        },
        designer,
    ))
}

/// A resumed run takes its settings from its own run.json, not from today's flags.
fn config_from_run(args: &Args, dir: &Path) -> Result<(RunConfig, Option<String>), CliError> {
    let run_json = dir.join("run.json");
    if !run_json.is_file() {
        return Err(CliError::Usage(format!(
            "--resume {}: not an rl2 run directory (it holds no run.json); give the \
             directory an `rl2 run` wrote, e.g. results/ieee33-seed1-<time>",
            dir.display()
        )));
    }
    let rec: RunRecord = read_json(&run_json)?;
    let preset = match serde_json::from_value::<Preset>(rec.preset.clone()) {
        Ok(p) => p,
        Err(_) => Preset {
            sac: serde_json::from_value::<SacConfig>(rec.preset.clone()).map_err(|e| {
                CliError::Usage(format!("{}/run.json: field `preset`: {e}", dir.display()))
            })?,
            ..Preset::paper()
        },
    };
    let designer = Some(match &args.designer {
        Some(d) => d.clone(),
        None => designer_choice_of(&rec.designer),
    });
    Ok((
        RunConfig {
            case_dir: PathBuf::from(&rec.case_dir),
            out_dir: dir.to_path_buf(),
            rounds: args.rounds.unwrap_or(rec.rounds),
            episodes: rec.episodes,
            seed: rec.seed,
            request: rec.request.clone(),
            violation_threshold: rec.violation_threshold,
            max_design_attempts: rec.max_design_attempts,
            prompts_dir: (rec.prompts != "built-in").then(|| PathBuf::from(&rec.prompts)),
            preset,
            checkpoint_every: args.checkpoint_every,
            command: rec.command.clone(),
            progress: true,
            resume: true,
            stop_after_round: None,
            stop_training_after: None,
            validate: !(args.no_validation || args.quick),
            demonstrations: None,
        },
        designer,
    ))
}

fn designer_choice_of(label: &str) -> String {
    if label.starts_with("offline") {
        "offline".into()
    } else if let Some(rest) = label.strip_prefix("replay of ") {
        format!("replay:{rest}")
    } else {
        "openai".into()
    }
}

impl LlmArgs {
    pub(crate) fn settings(&self) -> ChatSettings {
        ChatSettings {
            base_url: self.base_url.clone(),
            model: self.model.clone(),
            temperature: self.temperature,
            top_p: self.top_p,
            max_tokens: self.max_tokens,
            timeout_s: self.timeout,
            response_format: self.response_format,
        }
    }
}

/// The designer named on the command line (offline, openai or replay:FILE), or the
/// default: openai when an endpoint is configured, else offline.
pub(crate) fn make_designer(
    choice: Option<&str>,
    llm: &LlmArgs,
) -> Result<Box<dyn Designer>, CliError> {
    let settings = llm.settings();
    let choice = match choice {
        Some(c) => c.parse::<DesignerChoice>()?,
        None => DesignerChoice::default_for(&settings),
    };
    Ok(choice.open(&settings)?)
}

/// `results/<feeder>-seed<S>-<UTC time>`.
fn default_out_dir(case: &Path, seed: u64) -> PathBuf {
    let feeder = case
        .file_name()
        .map_or("run".to_string(), |n| n.to_string_lossy().into_owned());
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    PathBuf::from("results").join(format!("{feeder}-seed{seed}-{}", utc_stamp(secs)))
}

/// `YYYYMMDD-HHMMSS` in UTC (civil-from-days, Howard Hinnant's algorithm).
fn utc_stamp(secs: u64) -> String {
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        (rem % 3600) / 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::utc_stamp;

    #[test]
    fn utc_stamp_of_known_instants() {
        assert_eq!(utc_stamp(0), "19700101-000000");
        // 2026-12-13 21:55:33 UTC
        assert_eq!(utc_stamp(1_797_198_933), "20261213-215533");
    }
}
