//! The paper's experiments (Section IV.C): the initial, an intermediate and the final
//! design of an RL2 run, each trained with several seeds and tested on the typical day
//! and the validation days; the MISOCP optimum checked with the AC power flow; the idle
//! and rule policies as floors; beside them SAC-Lagrangian, which learns its penalty
//! weight instead of taking a designed one (the Fin. row's preset otherwise). Writes
//! Table III (Markdown, CSV), the Fig. 4/5-style training curves, the validation-day
//! figure, the Fig. 3-style penalty figure and SAC-Lag's λ and VVR over training.
//!
//! The experiment is a campaign: a plan of idempotent jobs (`plan`), each runnable
//! alone from the plan (`campaign`), run by an executor: local threads (`local`) or
//! Slurm job arrays (`slurm`, with `status` from the result files and the queue).
//! The report job (`collect`) reads every result back from disk.
//!
//! This module sits above `refine`, `baseline` and `report`: it only orchestrates them.

mod campaign;
mod collect;
pub mod comparators;
pub mod demonstrations;
mod field_diff;
mod jobs;
mod local;
pub mod plan;
pub mod slurm;
pub mod status;
mod versus;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::env::{DayMetrics, Scenario};
use crate::refine::persist::read_json;
use crate::refine::{RefineError, RoundRecord};

pub use campaign::{Campaign, JobRun};
pub use jobs::{DesignRuns, Row, SeedRun, ShieldedRun, SHIELDED_DESIGN};
pub use plan::{
    CampaignSettings, ComparatorSettings, MisocpSettings, Plan, PlannedJob, Rl2RunSettings,
};

/// What `rl2 reproduce` needs.
#[derive(Clone, Debug)]
pub struct ReproduceConfig {
    pub case_dir: PathBuf,
    /// The RL2 run whose rounds give the Init., Mid. and Fin. designs.
    pub run_dir: PathBuf,
    /// The RL2 run the campaign makes in `run_dir` (`None`: `run_dir` holds a finished
    /// run, `--from`).
    pub rl2_run: Option<Rl2RunSettings>,
    pub out_dir: PathBuf,
    pub seeds: u64,
    pub episodes: usize,
    /// Worker threads of the local executor (seeds run in parallel).
    pub threads: usize,
    pub solve_misocp: bool,
    pub misocp_time_limit_s: f64,
    /// The command the tables print (see [`plan::campaign_command`]).
    pub command: String,
    pub progress: bool,
    /// The training preset of every seed run (and of the RL2 run when reproduce starts it).
    pub preset: crate::sac::Preset,
    /// The SAC-Lag row's constraint (`None`: no such row).
    pub sac_lag: Option<crate::sac::LagrangianConfig>,
    /// The MPC rows and the validation days' optima.
    pub comparators: ComparatorSettings,
    /// The design rows trained (see [`CampaignSettings::designs`]; `None`: all).
    pub designs: Option<Vec<String>>,
}

/// Everything `reproduce` measured, as written to `results.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ReproduceOutcome {
    pub rl2_version: String,
    pub scenario: String,
    pub command: String,
    /// The training preset of every seed run.
    pub preset: crate::sac::Preset,
    pub run_dir: String,
    pub seeds: Vec<u64>,
    pub episodes: usize,
    pub designs: Vec<DesignRuns>,
    pub misocp: Option<serde_json::Value>,
    pub idle: DayMetrics,
    pub rule: DayMetrics,
    /// MPC with the persistence forecast on the test day, shaped as `idle` and `rule`
    /// are: the operator's bar, where a reader looks for the fixed policies (the same
    /// day as `mpc[policy = "mpc:persistence"].test.metrics`; absent when the campaign
    /// ran no such MPC).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mpc_persistence: Option<DayMetrics>,
    /// MPC with the month's profile forecast on the test day, as `mpc_persistence`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mpc_profile: Option<DayMetrics>,
    /// The validation days' optima (absent without the comparators).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub optima: Option<comparators::OptimaSummary>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub mpc: Vec<comparators::MpcRun>,
    /// Every row of table3.md's "Against the optimum" (the learned rows, the MPC rows,
    /// the rule and the optimum) with its test-day and validation-day figures: the rows
    /// a reader compares, without walking `mpc`'s per-day records.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub against_optimum: Vec<versus::VersusRow>,
    /// Table III's rows as table3.md and table3.csv have them (Init. … Fin., SAC-Lag,
    /// the shield, MISOCP, the MPC rows, idle, rule), each with its per-seed test-day
    /// figures.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub table3: Vec<crate::report::TableRow>,
}

/// The rounds used as Init., Mid. and Fin.: the first, the middle and the last round
/// (fewer rows when the run has fewer than three rounds).
pub fn pick_designs(rounds: &[RoundRecord]) -> Vec<(&'static str, &RoundRecord)> {
    plan::picked_rounds(rounds.len())
        .into_iter()
        .map(|(name, k)| (name, &rounds[k - 1]))
        .collect()
}

/// Reads the finished rounds of a run directory in order.
pub fn read_rounds(run_dir: &Path) -> Result<Vec<RoundRecord>, RefineError> {
    let run = crate::refine::persist::RunDir::new(run_dir);
    let mut rounds = Vec::new();
    while run.round_done(rounds.len() + 1) {
        rounds.push(read_json(&run.round_record(rounds.len() + 1))?);
    }
    if rounds.is_empty() {
        return Err(RefineError::Resume(format!(
            "{} holds no finished round (round-01/round.json)",
            run_dir.display()
        )));
    }
    Ok(rounds)
}

fn feeder_label(s: &Scenario) -> String {
    format!("{}-bus", s.network.n_buses())
}

fn absolute(path: &Path) -> Result<PathBuf, RefineError> {
    std::path::absolute(path).map_err(|source| RefineError::Io {
        path: path.to_path_buf(),
        source,
    })
}

impl ReproduceConfig {
    /// The campaign's plan; every job's command runs `binary`. The scenario is loaded
    /// (and a `--from` run read) here, so a bad case or run fails before anything runs.
    pub fn plan(&self, binary: &Path) -> Result<Plan, RefineError> {
        Scenario::load(&self.case_dir)?;
        let run_dir = absolute(&self.run_dir)?;
        let rounds = match &self.rl2_run {
            Some(run) => run.rounds,
            None => read_rounds(&run_dir)?.len(),
        };
        let settings = CampaignSettings {
            case_dir: absolute(&self.case_dir)?,
            out_dir: absolute(&self.out_dir)?,
            run_dir,
            seeds: self.seeds,
            episodes: self.episodes,
            preset: self.preset.clone(),
            sac_lag: self.sac_lag.clone(),
            misocp: self.solve_misocp.then_some(MisocpSettings {
                time_limit_s: self.misocp_time_limit_s,
            }),
            rl2_run: self.rl2_run.clone(),
            comparators: self.comparators.clone(),
            designs: self.designs.clone(),
        };
        Ok(Plan::new(self.command.clone(), settings, rounds, binary))
    }
}

/// Runs the whole experiment on this machine and writes its tables and figures into
/// `cfg.out_dir` (with its plan.json, so the same campaign can go on under Slurm).
pub fn reproduce(cfg: &ReproduceConfig) -> Result<ReproduceOutcome, RefineError> {
    let binary = std::env::current_exe().unwrap_or_else(|_| PathBuf::from("rl2"));
    let plan = cfg.plan(&binary)?;
    plan.write()?;
    let campaign = Campaign::new(plan)?;
    local::run(&campaign, cfg.threads, cfg.progress)
}

/// Runs the plan's jobs on this machine (`rl2 reproduce` with the local executor).
pub fn run_local(
    campaign: &Campaign,
    threads: usize,
    progress: bool,
) -> Result<ReproduceOutcome, RefineError> {
    local::run(campaign, threads, progress)
}

/// The results.json of a finished campaign.
fn read_outcome(plan: &Plan) -> Result<ReproduceOutcome, RefineError> {
    let report = plan.jobs.iter().find(|j| j.task == plan::Task::Report);
    let file = report.map_or_else(
        || plan.settings.out_dir.join(plan::RESULTS_FILE),
        |j| j.result.clone(),
    );
    read_json(&file)
}
