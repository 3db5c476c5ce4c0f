//! `rl2 reproduce`: the paper's Table III and figures from one command.

use std::path::PathBuf;

use super::CliError;
use crate::paper::{self, ReproduceConfig};
use crate::refine::{self, RunConfig};

/// Regenerates Table III (cost and VVR, mean and std over seeds, for the initial,
/// intermediate and final designs of an RL2 run, the MISOCP optimum and two policies
/// that need no learning) and the training-curve, validation-day and penalty figures.
///
/// Without --from, an RL2 run is made first (offline designer unless --designer says
/// otherwise) and its rounds are used.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario directory.
    #[arg(long, default_value = "cases/ieee33")]
    pub case: PathBuf,
    /// Seeds per design (the paper uses 5).
    #[arg(long, default_value_t = 5)]
    pub seeds: u64,
    /// An RL2 run directory (results/<run-id>) whose rounds give the designs.
    #[arg(long, value_name = "RUN_DIR")]
    pub from: Option<PathBuf>,
    /// Training episodes per seed (the paper trains 500).
    #[arg(long)]
    pub episodes: Option<usize>,
    /// Training preset: rl2 (default), paper (Table II exactly), or a preset file (see
    /// `rl2 train --help`).
    #[arg(long, value_name = "NAME|FILE")]
    pub preset: Option<String>,
    /// Rounds of the RL2 run made when --from is not given.
    #[arg(long, default_value_t = 5)]
    pub rounds: usize,
    /// Designer of the RL2 run made when --from is not given (offline, openai,
    /// replay:FILE; default as for `rl2 run`).
    #[arg(long)]
    pub designer: Option<String>,
    /// Seed of the RL2 run made when --from is not given.
    #[arg(long, default_value_t = 1)]
    pub run_seed: u64,
    #[command(flatten)]
    pub llm: super::run::LlmArgs,
    /// Output directory (default results/paper/<feeder>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Worker threads; default: the available cores.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Skip the MISOCP baseline.
    #[arg(long)]
    pub no_misocp: bool,
    /// SCIP's time limit for the MISOCP, in seconds.
    #[arg(long, default_value_t = 900.0)]
    pub misocp_time_limit: f64,
    /// No progress output.
    #[arg(long)]
    pub quiet: bool,
    /// Leave out the SAC-Lag row (SAC-Lagrangian on the plain cost reward under a budget
    /// on VVR + BVR, the Fin. row's preset otherwise) and its figure lagrangian.svg.
    #[arg(long)]
    pub no_sac_lag: bool,
    /// The SAC-Lag row's budget d on the mean per-step VVR + BVR [default: 1e-3].
    #[arg(long, value_name = "D", conflicts_with = "no_sac_lag")]
    pub cost_limit: Option<f64>,
}

pub fn run(args: &Args) -> Result<(), CliError> {
    let feeder = args
        .case
        .file_name()
        .map_or("feeder".to_string(), |n| n.to_string_lossy().into_owned());
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("results/paper").join(&feeder));
    let episodes = args.episodes.unwrap_or(500);
    let preset = super::train::read_preset(args.preset.as_deref())?;
    // The command as a user types it: `rl2 …`, whatever path the binary was run from.
    let command = std::iter::once("rl2".to_string())
        .chain(std::env::args().skip(1))
        .map(|a| if a.contains(' ') { format!("{a:?}") } else { a })
        .collect::<Vec<_>>()
        .join(" ");
    let run_dir = match &args.from {
        Some(d) => d.clone(),
        None => {
            // The run is kept beside the tables; an interrupted reproduce resumes it.
            let run_dir = out.join("rl2-run");
            let mut designer = super::run::make_designer(args.designer.as_deref(), &args.llm)?;
            let run_cfg = RunConfig {
                case_dir: args.case.clone(),
                out_dir: run_dir.clone(),
                rounds: args.rounds,
                episodes,
                seed: args.run_seed,
                request: refine::DEFAULT_REQUEST.to_string(),
                violation_threshold: 10,
                max_design_attempts: 3,
                prompts_dir: None,
                preset: preset.clone(),
                // A killed reproduce continues a round's training from its checkpoint.
                checkpoint_every: 50,
                command: std::env::args().collect(),
                progress: !args.quiet,
                resume: run_dir.join("run.json").is_file(),
                stop_after_round: None,
                stop_training_after: None,
                validate: false,
            };
            refine::run(&run_cfg, designer.as_mut())?;
            run_dir
        }
    };
    let threads = args.threads.unwrap_or_else(|| {
        std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
    });
    let cfg = ReproduceConfig {
        case_dir: args.case.clone(),
        run_dir,
        out_dir: out.clone(),
        seeds: args.seeds,
        episodes,
        threads,
        solve_misocp: !args.no_misocp,
        misocp_time_limit_s: args.misocp_time_limit,
        command,
        progress: !args.quiet,
        preset: preset.clone(),
        sac_lag: (!args.no_sac_lag).then(|| {
            let mut lag = crate::sac::LagrangianConfig::default();
            lag.cost_limit = args.cost_limit.unwrap_or(lag.cost_limit);
            lag
        }),
    };
    let outcome = paper::reproduce(&cfg)?;
    let table = std::fs::read_to_string(out.join("table3.md")).unwrap_or_default();
    println!("{}", table.trim_end());
    println!(
        "wrote {}: table3.md, table3.csv, training.svg, validation.svg, penalties.svg, {}results.json ({} designs × {} seeds)",
        out.display(),
        if cfg.sac_lag.is_some() { "lagrangian.svg, " } else { "" },
        outcome.designs.len(),
        outcome.seeds.len()
    );
    Ok(())
}
