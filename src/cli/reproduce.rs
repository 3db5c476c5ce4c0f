//! `rl2 reproduce`: the paper's Table III and figures from one command, as a campaign
//! of jobs run here (the default), submitted to Slurm, or run one by one from its plan.

use std::path::{Path, PathBuf};

use super::CliError;
use crate::llm::{ChatSettings, DesignerChoice, ENV_BASE_URL, ENV_MODEL};
use crate::paper::slurm::{self, SlurmOptions, SubmitReport};
use crate::paper::{self, plan, Campaign, JobRun, Plan, ReproduceConfig, Rl2RunSettings};

/// Regenerates Table III (cost and VVR, mean and std over seeds, for the initial,
/// intermediate and final designs of an RL2 run, the MISOCP optimum and two policies
/// that need no learning) and the training-curve, validation-day and penalty figures.
///
/// Without --from, an RL2 run is made first (offline designer unless --designer says
/// otherwise) and its rounds are used.
///
/// The campaign is a plan of jobs (DIR/plan.json): the RL2 run, one training per design
/// and seed, the MISOCP, the report. Each job skips work whose result file exists, so
/// running the same command again does only what is missing. `--executor slurm` submits
/// the plan as one job array per stage; `--status DIR` and `--resubmit DIR` follow it.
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
    /// Training preset: rl2 (default; learns from the optimum of every training day as
    /// demonstrations), rl2-no-demos (no optimiser in the training), paper (Table II
    /// exactly), mpc-clone (MPC distilled into the actor, for one episode: see `rl2
    /// train --help`), or a preset file (see `rl2 train --help`).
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
    /// The MPC rows, one per forecast (comma-separated: persistence, profile, blend:H,
    /// oracle, noisy:SIGMA), each on the test day and every validation day; `none` for none.
    #[arg(long, default_value = "persistence,profile", value_name = "LIST")]
    pub mpc: String,
    /// Steps the MPC models one by one, the rest merged into hours (default: every step).
    #[arg(long, value_name = "N")]
    pub mpc_fine_steps: Option<usize>,
    /// No progress output.
    #[arg(long)]
    pub quiet: bool,
    /// Leave out the SAC-Lag row (SAC-Lagrangian on the plain cost reward under a budget
    /// on VVR + BVR, the Fin. row's preset otherwise) and its figure lagrangian.svg.
    #[arg(long)]
    pub no_sac_lag: bool,
    /// The rows of the RL2 run's designs to train (comma-separated: init, mid, fin;
    /// default all three). `--designs fin` trains the final design alone, for Fin., its
    /// shield row and SAC-Lag; a later campaign in the same directory with more rows
    /// takes the finished trainings.
    #[arg(long, value_name = "LIST")]
    pub designs: Option<String>,
    /// The SAC-Lag row's budget d on the mean per-step VVR + BVR [default: 1e-3].
    #[arg(long, value_name = "D", conflicts_with = "no_sac_lag")]
    pub cost_limit: Option<f64>,
    /// Write DIR/plan.json (every job with its command line, output directory, result
    /// file and the jobs it waits for) and run nothing.
    #[arg(long, conflicts_with = "executor")]
    pub plan_only: bool,
    /// Where the jobs run: here (local) or as Slurm job arrays (slurm).
    #[arg(long, value_enum, default_value_t = Executor::Local)]
    pub executor: Executor,
    /// The Slurm partition of every array (default: the cluster's).
    #[arg(long, value_name = "P")]
    pub slurm_partition: Option<String>,
    /// At most M tasks of an array run at once (`--array=...%M`).
    #[arg(long, value_name = "M")]
    pub slurm_max_parallel: Option<usize>,
    /// Each task's time limit in Slurm's format, e.g. 2:00:00 (default: the partition's).
    #[arg(long, value_name = "T")]
    pub slurm_time: Option<String>,
    /// With --executor slurm or --resubmit: write the batch scripts to DIR/slurm/ and
    /// print the sbatch commands, without submitting.
    #[arg(long)]
    pub dry_run: bool,
    /// Run one job of a plan (what each Slurm task runs); with --job.
    #[arg(long, value_name = "PLAN_JSON", requires = "job")]
    pub plan: Option<PathBuf>,
    /// The id of the job to run (`rl2-run`, `train/fin-seed1`, `misocp`, `report`).
    #[arg(long, value_name = "ID", requires = "plan")]
    pub job: Option<String>,
    /// Show each job of the campaign in DIR: done, running, pending, failed, not started.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["plan", "resubmit"])]
    pub status: Option<PathBuf>,
    /// Submit to Slurm again only the jobs of the campaign in DIR that are neither done
    /// nor queued (cancelling first the tasks left waiting on a failed one).
    #[arg(long, value_name = "DIR", conflicts_with = "plan")]
    pub resubmit: Option<PathBuf>,
}

/// Where a campaign's jobs run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Executor {
    Local,
    Slurm,
}

pub fn run(args: &Args) -> Result<(), CliError> {
    if let Some(dir) = &args.status {
        print!("{}", paper::status::status_report(&Plan::read(dir)?)?);
        return Ok(());
    }
    if let Some(dir) = &args.resubmit {
        return resubmit(args, dir);
    }
    if let (Some(plan_file), Some(id)) = (&args.plan, &args.job) {
        return run_job(plan_file, id, !args.quiet);
    }
    if args.dry_run && args.executor != Executor::Slurm {
        return Err(CliError::Usage(
            "--dry-run goes with --executor slurm or --resubmit DIR".into(),
        ));
    }
    let cfg = config(args)?;
    let binary = std::env::current_exe().map_err(|e| {
        CliError::Usage(format!(
            "cannot find the path of the running rl2 binary: {e}"
        ))
    })?;
    let plan = cfg.plan(&binary)?;
    // Queued Slurm tasks read this plan and write these job directories.
    slurm::refuse_if_queued(&plan.settings.out_dir)?;
    let plan_file = plan.write()?;
    if args.plan_only {
        println!("wrote {}:", plan_file.display());
        for stage in plan.stages() {
            let ids: Vec<&str> = plan.stage_jobs(stage).map(|j| j.id.as_str()).collect();
            println!("  stage {stage}: {}", ids.join(", "));
        }
        println!(
            "run one job with `rl2 reproduce --plan {} --job ID`, or all of them with the \
             same command without --plan-only (add --executor slurm for Slurm)",
            plan_file.display()
        );
        return Ok(());
    }
    if args.executor == Executor::Slurm {
        let report = slurm::submit(&plan, &slurm_options(args, None), false, args.dry_run)?;
        print_submission(&plan, &report, args.dry_run);
        return Ok(());
    }
    let campaign = Campaign::new(plan)?;
    let outcome = paper::run_local(&campaign, cfg.threads, cfg.progress)?;
    let out = &campaign.plan.settings.out_dir;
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

/// The campaign the flags ask for.
fn config(args: &Args) -> Result<ReproduceConfig, CliError> {
    let feeder = args
        .case
        .file_name()
        .map_or("feeder".to_string(), |n| n.to_string_lossy().into_owned());
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("results/paper").join(&feeder));
    let argv: Vec<String> = std::env::args().collect();
    let (run_dir, rl2_run) = match &args.from {
        Some(d) => (d.clone(), None),
        // The run is kept beside the tables; an interrupted reproduce resumes it.
        None => (out.join("rl2-run"), Some(rl2_run_settings(args, &argv)?)),
    };
    let threads = args.threads.unwrap_or_else(|| {
        std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
    });
    Ok(ReproduceConfig {
        case_dir: args.case.clone(),
        run_dir,
        rl2_run,
        out_dir: out,
        seeds: args.seeds,
        episodes: args.episodes.unwrap_or(500),
        threads,
        solve_misocp: !args.no_misocp,
        misocp_time_limit_s: args.misocp_time_limit,
        command: plan::campaign_command(&argv),
        progress: !args.quiet,
        preset: super::files::read_preset(args.preset.as_deref())?,
        sac_lag: (!args.no_sac_lag).then(|| {
            let mut lag = crate::sac::LagrangianConfig::default();
            lag.cost_limit = args.cost_limit.unwrap_or(lag.cost_limit);
            lag
        }),
        comparators: comparators(args)?,
        designs: args.designs.as_deref().map(designs).transpose()?,
    })
}

/// The rows `--designs` names, in Table III's order.
fn designs(list: &str) -> Result<Vec<String>, CliError> {
    let named: Vec<String> = list
        .split(',')
        .map(|d| d.trim().to_lowercase())
        .filter(|d| !d.is_empty())
        .collect();
    for d in &named {
        if !plan::DESIGN_ROWS.iter().any(|r| plan::row_tag(r) == *d) {
            return Err(CliError::Usage(format!(
                "--designs: unknown design `{d}` (known: init, mid, fin)"
            )));
        }
    }
    if named.is_empty() {
        return Err(CliError::Usage(
            "--designs: name at least one of init, mid, fin".into(),
        ));
    }
    Ok(plan::DESIGN_ROWS
        .iter()
        .filter(|r| named.contains(&plan::row_tag(r)))
        .map(|r| r.to_string())
        .collect())
}

/// The MPC rows of `--mpc` (each forecast checked now) and the validation optima (with
/// the MISOCP).
fn comparators(args: &Args) -> Result<paper::ComparatorSettings, CliError> {
    let mut forecasts = Vec::new();
    if args.mpc != "none" {
        for f in args.mpc.split(',').map(str::trim).filter(|f| !f.is_empty()) {
            crate::mpc::Forecast::parse(f).map_err(|e| CliError::Usage(format!("--mpc: {e}")))?;
            forecasts.push(f.to_string());
        }
    }
    if args.mpc_fine_steps == Some(0) {
        return Err(CliError::Usage(
            "--mpc-fine-steps 0: the MPC models at least its current step".into(),
        ));
    }
    Ok(paper::ComparatorSettings {
        mpc_forecasts: forecasts,
        mpc_fine_steps: args.mpc_fine_steps,
        validation_optima: !args.no_misocp,
    })
}

/// The RL2 run's settings, the designer and the endpoint resolved now: a job on a
/// node with another environment makes the same choice (the API key is not resolved:
/// it is read from each job's environment and never written down).
fn rl2_run_settings(args: &Args, argv: &[String]) -> Result<Rl2RunSettings, CliError> {
    let chat = args.llm.settings();
    let choice = match args.designer.as_deref() {
        Some(c) => c.parse::<DesignerChoice>()?,
        None => DesignerChoice::default_for(&chat),
    };
    let choice = match choice {
        DesignerChoice::Replay(file) => {
            DesignerChoice::Replay(std::path::absolute(&file).map_err(|e| {
                CliError::Usage(format!("--designer replay:{}: {e}", file.display()))
            })?)
        }
        c => c,
    };
    let env = |name: &str| std::env::var(name).ok().filter(|v| !v.trim().is_empty());
    Ok(Rl2RunSettings {
        rounds: args.rounds,
        designer: choice.to_string(),
        run_seed: args.run_seed,
        llm: ChatSettings {
            base_url: chat.base_url.clone().or_else(|| env(ENV_BASE_URL)),
            model: chat.model.clone().or_else(|| env(ENV_MODEL)),
            ..chat.clone()
        },
        argv: argv.to_vec(),
    })
}

/// `--plan P --job ID`: one job, at once if it is done.
fn run_job(plan_file: &Path, id: &str, progress: bool) -> Result<(), CliError> {
    let campaign = Campaign::open(plan_file)?;
    let job = campaign.plan.job(id)?;
    match campaign.run_job(job, progress)? {
        JobRun::AlreadyDone => println!("{id}: already done ({})", job.result.display()),
        JobRun::Ran(line) | JobRun::TookTraining(line) => println!("{id}: {line}"),
    }
    Ok(())
}

/// The flags' Slurm options, each falling back to the last submission's.
fn slurm_options(args: &Args, last: Option<&SlurmOptions>) -> SlurmOptions {
    let last = last.cloned().unwrap_or_default();
    SlurmOptions {
        partition: args.slurm_partition.clone().or(last.partition),
        max_parallel: args.slurm_max_parallel.or(last.max_parallel),
        time: args.slurm_time.clone().or(last.time),
    }
}

fn resubmit(args: &Args, dir: &Path) -> Result<(), CliError> {
    let plan = Plan::read(dir)?;
    let last = slurm::Submitted::read_if_any(&plan.settings.out_dir)?;
    let opts = slurm_options(args, last.as_ref().map(|s| &s.options));
    let report = slurm::submit(&plan, &opts, true, args.dry_run)?;
    print_submission(&plan, &report, args.dry_run);
    Ok(())
}

fn print_submission(plan: &Plan, report: &SubmitReport, dry_run: bool) {
    let out = &plan.settings.out_dir;
    if !dry_run {
        for task in &report.cancelled {
            println!("cancelled {task} (it waited on a job that failed)");
        }
    }
    if report.submitted.is_empty() {
        println!(
            "nothing to submit: {} jobs done, {} queued",
            report.skipped_done, report.skipped_queued
        );
    }
    if dry_run {
        println!(
            "# --dry-run: the scripts are in {}; to submit them:",
            out.join("slurm").display()
        );
        for c in &report.commands {
            println!("{c}");
        }
        return;
    }
    for s in &report.submitted {
        let ids: Vec<&str> = s.tasks.values().map(String::as_str).collect();
        println!(
            "submitted stage {} as Slurm job {} ({} tasks{}): {}",
            s.stage,
            s.slurm_job,
            s.tasks.len(),
            s.dependency
                .as_ref()
                .map_or_else(String::new, |d| format!(", after {d}")),
            ids.join(", ")
        );
    }
    if !report.submitted.is_empty() {
        println!(
            "left alone: {} done, {} queued; logs in {}; follow with `rl2 reproduce --status {}`",
            report.skipped_done,
            report.skipped_queued,
            out.join("slurm/logs").display(),
            out.display()
        );
    }
}
