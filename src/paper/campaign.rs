//! One job of a plan, run from the plan alone (`rl2 reproduce --plan P --job ID`): every
//! job is idempotent, it returns at once when its result file is there (a training
//! also checks that its directory holds this very job), so an executor may run a job
//! again after a crash, a cancel or a resubmission and only what is missing is done.

use std::path::Path;
use std::sync::Arc;

use crate::baseline;
use crate::env::Scenario;
use crate::llm::DesignerChoice;
use crate::refine::persist::{read_json, write_json, RunDir};
use crate::refine::{self, RefineError, RoundRecord, RunConfig, RunRecord};
use crate::sac::{self, Preset};

use super::demonstrations;
use super::jobs::{self, Freshness, Row, TrainingSource};
use super::plan::{Plan, PlannedJob, Task, SAC_LAG_ROW};

/// A plan with its scenario loaded once, for every job run in this process.
pub struct Campaign {
    pub plan: Plan,
    pub scenario: Arc<Scenario>,
}

/// What running a job did.
#[derive(Clone, Debug, PartialEq)]
pub enum JobRun {
    /// Its result was on disk already.
    AlreadyDone,
    /// It ran now; a line on what it found, for the progress output.
    Ran(String),
    /// It ran now on another's finished training (the same agent): it only tested.
    TookTraining(String),
}

impl Campaign {
    pub fn new(plan: Plan) -> Result<Campaign, RefineError> {
        let scenario = Arc::new(Scenario::load(&plan.settings.case_dir)?);
        Ok(Campaign { plan, scenario })
    }

    pub fn open(plan_file: &Path) -> Result<Campaign, RefineError> {
        Campaign::new(Plan::read(plan_file)?)
    }

    /// Runs `job` unless it is done; `progress` lets the RL2 run print its rounds.
    pub fn run_job(&self, job: &PlannedJob, progress: bool) -> Result<JobRun, RefineError> {
        match &job.task {
            Task::Train { row, round, seed } => self.train(job, row, *round, *seed),
            _ if self.plan.job_is_done(job) => Ok(JobRun::AlreadyDone),
            Task::Rl2Run => self.rl2_run(progress),
            Task::Misocp => self.misocp(job),
            Task::Optima => {
                let summary = super::comparators::optima(&self.scenario, &job.out_dir)?;
                write_json(&job.result, &summary)?;
                let inexact = summary.days.iter().filter(|d| !d.exact).count();
                Ok(JobRun::Ran(format!(
                    "optima: {} validation days ({inexact} not exact)",
                    summary.days.len()
                )))
            }
            Task::Mpc { forecast } => {
                let fine = self.plan.settings.comparators.mpc_fine_steps;
                let run = super::comparators::mpc(&self.scenario, forecast, fine, &job.out_dir)?;
                write_json(&job.result, &run)?;
                Ok(JobRun::Ran(format!(
                    "{}: test day {:.3} k, validation mean {:.3} k",
                    run.policy,
                    run.test.metrics.cost_k,
                    run.validation.iter().map(|d| d.metrics.cost_k).sum::<f64>()
                        / run.validation.len().max(1) as f64
                )))
            }
            Task::Report => {
                let outcome = super::collect::report(self)?;
                Ok(JobRun::Ran(format!(
                    "report: {} designs × {} seeds into {}",
                    outcome.designs.len(),
                    outcome.seeds.len(),
                    self.plan.settings.out_dir.display()
                )))
            }
        }
    }

    fn rl2_run(&self, progress: bool) -> Result<JobRun, RefineError> {
        let s = &self.plan.settings;
        let Some(run) = &s.rl2_run else {
            return Err(RefineError::Campaign(format!(
                "{}: job `rl2-run` but no field `settings.rl2_run`",
                self.plan.path().display()
            )));
        };
        let chat = run.llm.clone();
        let mut designer = run.designer.parse::<DesignerChoice>()?.open(&chat)?;
        let cfg = RunConfig {
            case_dir: s.case_dir.clone(),
            out_dir: s.run_dir.clone(),
            rounds: run.rounds,
            episodes: s.episodes,
            seed: run.run_seed,
            request: refine::DEFAULT_REQUEST.to_string(),
            violation_threshold: 10,
            max_design_attempts: 3,
            prompts_dir: None,
            preset: s.preset.clone(),
            // A killed job continues a round's training from its checkpoint.
            checkpoint_every: 50,
            command: run.argv.clone(),
            progress,
            // An interrupted run resumes at its first unfinished round.
            resume: RunDir::new(&s.run_dir).run_json().is_file(),
            stop_after_round: None,
            stop_training_after: None,
            validate: false,
            demonstrations: None,
        };
        let scenario = Arc::new(Scenario::load(&cfg.case_dir)?);
        let cfg = RunConfig {
            demonstrations: demonstrations::for_preset(&cfg.preset, &scenario, progress)?,
            ..cfg
        };
        let outcome = refine::run(&cfg, designer.as_mut())?;
        Ok(JobRun::Ran(format!(
            "RL2 run: {} rounds in {}",
            outcome.rounds.len(),
            outcome.dir.display()
        )))
    }

    /// The round a training needs, with a hint when the RL2 run has not made it yet.
    pub fn round(&self, job_id: &str, round: usize) -> Result<RoundRecord, RefineError> {
        let run = RunDir::new(&self.plan.settings.run_dir);
        let file = run.round_record(round);
        if !file.is_file() {
            return Err(RefineError::Campaign(format!(
                "job `{job_id}` trains the design of round {round}, but {} does not exist: \
                 the RL2 run (job `rl2-run`) has not finished that round",
                file.display()
            )));
        }
        read_json(&file)
    }

    /// The preset a row trains with: the campaign's, with SAC-Lag's constraint for its row.
    fn row_preset(&self, row: &str) -> Preset {
        let s = &self.plan.settings;
        let mut preset = s.preset.clone();
        if row == SAC_LAG_ROW {
            preset.sac.lagrangian = s.sac_lag.clone();
        }
        preset
    }

    /// What a training job trains ([`jobs::training_key`]); None for the other jobs.
    /// Jobs with the same key train the same agent: the local executor runs them one
    /// after the other on one worker, and all but the first take its training.
    pub fn training_key(&self, job: &PlannedJob) -> Result<Option<serde_json::Value>, RefineError> {
        let Task::Train { row, round, seed } = &job.task else {
            return Ok(None);
        };
        let record = self.round(&job.id, *round)?;
        Ok(Some(self.key_of(&record, &self.row_preset(row), *seed)))
    }

    fn key_of(&self, record: &RoundRecord, preset: &Preset, seed: u64) -> serde_json::Value {
        jobs::training_key(
            &self.scenario,
            seed,
            &record.design,
            preset,
            self.plan.settings.episodes,
        )
    }

    fn train(
        &self,
        job: &PlannedJob,
        row: &str,
        round: usize,
        seed: u64,
    ) -> Result<JobRun, RefineError> {
        let s = &self.plan.settings;
        let record = self.round(&job.id, round)?;
        let row = Row {
            name: row,
            round: &record,
            preset: self.row_preset(row),
        };
        let limits = self.scenario.limits();
        let source = self.finished_training(job, &row, seed)?;
        let (run, fresh) = jobs::run_one(
            &self.scenario,
            &limits,
            seed,
            &row,
            s.episodes,
            &job.out_dir,
            source.as_ref(),
        )?;
        let result = format!(
            "{} seed {seed} done: cost {:.3} k, VVR {:.2e}, violations {}+{}",
            row.name,
            run.test.cost_k,
            run.test.vvr_mean,
            run.test.voltage_violations,
            run.test.branch_violations
        );
        Ok(match fresh {
            Freshness::AlreadyDone => JobRun::AlreadyDone,
            Freshness::Trained => JobRun::Ran(result),
            Freshness::TookTraining(label) => {
                JobRun::TookTraining(format!("{result} (the training of {label})"))
            }
        })
    }

    /// A finished training of the same agent as `job`'s, if there is one on disk: the
    /// RL2 run's round of the design (its seed, episodes and preset as recorded in
    /// run.json), else another job of the plan with the same [`training_key`] that is
    /// done. Its training is the job's, bit for bit, so the job takes it.
    fn finished_training(
        &self,
        job: &PlannedJob,
        row: &Row<'_>,
        seed: u64,
    ) -> Result<Option<TrainingSource>, RefineError> {
        let run_dir = RunDir::new(&self.plan.settings.run_dir);
        if let Some(k) = self.same_round_training(&run_dir, row, seed)? {
            return Ok(Some(TrainingSource {
                label: format!("rl2-run/round-{k:02}"),
                train_dir: run_dir.train_dir(k),
            }));
        }
        let key = self.key_of(row.round, &row.preset, seed);
        for twin in &self.plan.jobs {
            if twin.id == job.id || !twin.is_done() {
                continue;
            }
            if !twin.out_dir.join(sac::CHECKPOINT_FILE).is_file() {
                continue;
            }
            if self.training_key(twin)?.as_ref() == Some(&key) {
                return Ok(Some(TrainingSource {
                    label: twin.id.clone(),
                    train_dir: twin.out_dir.clone(),
                }));
            }
        }
        Ok(None)
    }

    /// The RL2 run's round that already trained `row` with `seed`: the same scenario,
    /// design, seed, episodes and preset (read from run.json), and its checkpoint still
    /// on disk.
    fn same_round_training(
        &self,
        run_dir: &RunDir,
        row: &Row<'_>,
        seed: u64,
    ) -> Result<Option<usize>, RefineError> {
        let record = row.round;
        if record.seed != seed
            || record.episodes != self.plan.settings.episodes
            || record.scenario != self.scenario.name
        {
            return Ok(None);
        }
        let Ok(run) = read_json::<RunRecord>(&run_dir.run_json()) else {
            return Ok(None);
        };
        let preset = serde_json::to_value(&row.preset)
            .map_err(|e| RefineError::Campaign(format!("the preset does not serialise: {e}")))?;
        let same_case = std::fs::canonicalize(&run.case_dir).ok()
            == std::fs::canonicalize(&self.plan.settings.case_dir).ok();
        if run.preset != preset || !same_case {
            return Ok(None);
        }
        let k = record.same_training_as_round.unwrap_or(record.round);
        Ok(run_dir
            .train_dir(k)
            .join(sac::CHECKPOINT_FILE)
            .is_file()
            .then_some(k))
    }

    /// The MISOCP of the test day, solved and checked with the AC power flow; its
    /// summary (or why there is none) is the job's result, so a solver that found no
    /// optimum is an outcome the report prints, not a failed job.
    fn misocp(&self, job: &PlannedJob) -> Result<JobRun, RefineError> {
        let Some(m) = &self.plan.settings.misocp else {
            return Err(RefineError::Campaign(format!(
                "{}: job `misocp` but no field `settings.misocp`",
                self.plan.path().display()
            )));
        };
        let day = self.scenario.test_day();
        let mut opts = baseline::RunOptions::default();
        opts.solver.time_limit_s = m.time_limit_s;
        // In-process first (about a second); SCIP's exact MISOCP only where the relaxation
        // is not exact.
        let mut outcome = baseline::run_day(self.scenario.clone(), day, &job.out_dir, &opts);
        if matches!(&outcome, Ok(o) if !o.is_optimal()) {
            opts.solver.choice = baseline::SolverChoice::Auto;
            outcome = baseline::run_day(self.scenario.clone(), day, &job.out_dir, &opts);
        }
        let summary = match outcome {
            Ok(outcome) if outcome.is_optimal() => outcome.summary_json(),
            Ok(outcome) => {
                let mut v = outcome.summary_json();
                let status = v["status"].as_str().unwrap_or("unknown").to_string();
                v["error"] = serde_json::json!(format!(
                    "the solver ended with status {status}, not an optimum"
                ));
                v
            }
            Err(e) => serde_json::json!({ "status": "not solved", "error": e.to_string() }),
        };
        write_json(&job.result, &summary)?;
        Ok(JobRun::Ran(format!(
            "MISOCP: {}",
            summary["status"].as_str().unwrap_or("unknown")
        )))
    }
}
