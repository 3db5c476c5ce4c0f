//! One training job of a campaign: a design (or SAC-Lag) with one seed, trained,
//! tested on the typical day and the validation days (and behind the shield for the
//! final design), its result in `train/<row>-seed<N>/seed_run.json`.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::env::{
    AdnEnv, DayMetrics, DaysSummary, SafetyPenalty, Scenario, Shield, ShieldConfig, ShieldSummary,
};
use crate::penalty::{CompiledDesign, Limits, PenaltyDesign};
use crate::refine::{RefineError, RoundRecord};
use crate::report::TableRow;
use crate::sac::lagrangian::LAMBDA_COLUMN;
use crate::sac::{self, LagrangianConfig, Preset, TrainConfig};

use crate::refine::persist::{read_json, write_json};

/// A job's record of what it was asked (written when it starts).
pub const JOB_FILE: &str = "job.json";
/// A job's result (written when it ends; a re-run of reproduce reuses it).
pub const SEED_RUN_FILE: &str = "seed_run.json";
/// Episodes between a job's checkpoints.
const JOB_CHECKPOINT_EVERY: usize = 50;

/// One seed's training curve and test results.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SeedRun {
    pub seed: u64,
    pub episode_cost_k: Vec<f64>,
    pub episode_vvr: Vec<f64>,
    pub episode_reward: Vec<f64>,
    /// `(episode, test-day cost k)` of the deterministic policy at every evaluation
    /// episode of the training (`TrainConfig::evaluate_every`).
    pub evaluation_test_cost_k: Vec<(f64, f64)>,
    pub test: DayMetrics,
    pub validation_cost_k: Vec<f64>,
    pub validation_vvr: Vec<f64>,
    pub train_seconds: f64,
    /// The same policy behind the safety shield (the final design only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shielded: Option<ShieldedRun>,
    /// SAC-Lag's multiplier λ at the end of every episode (empty for SAC).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub episode_lambda: Vec<f64>,
    /// Whose training this job took instead of training again (`rl2-run/round-01`, or
    /// another row's job such as `train/init-seed2`): the same design, seed, episodes
    /// and preset train the same agent. Its `train_seconds` are that training's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub same_training_as: Option<String>,
}

/// A finished training that a job may take as its own: whose it is (a round of the RL2
/// run or another job) and its directory (`checkpoint.rl2`, `train.jsonl`).
#[derive(Clone, Debug)]
pub struct TrainingSource {
    pub label: String,
    pub train_dir: std::path::PathBuf,
}

/// A trained policy tested behind the AC power-flow safety shield.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ShieldedRun {
    pub test: DayMetrics,
    pub test_shield: ShieldSummary,
    pub validation: DaysSummary,
    pub validation_shield: ShieldSummary,
}

/// The design whose policies are also tested behind the shield.
pub const SHIELDED_DESIGN: &str = "Fin.";

/// One design (Init., Mid., Fin.) over all its seeds.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct DesignRuns {
    pub name: String,
    pub round: usize,
    pub design: PenaltyDesign,
    /// The SAC-Lag row: its constraint (the design then only fed the logged penalties).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lagrangian: Option<LagrangianConfig>,
    pub seeds: Vec<SeedRun>,
}

/// One row of trainings: a design (of a round) and the preset it trains with.
pub struct Row<'a> {
    pub name: &'a str,
    pub round: &'a RoundRecord,
    pub preset: Preset,
}

impl DesignRuns {
    pub fn table_row(&self, system: &str) -> TableRow {
        let col = |f: fn(&DayMetrics) -> f64| self.seeds.iter().map(|s| f(&s.test)).collect();
        TableRow {
            system: system.into(),
            design: self.name.clone(),
            cost_k: col(|m| m.cost_k),
            vvr: col(|m| m.vvr_mean),
            bvr: col(|m| m.bvr_mean),
            voltage_violations: col(|m| f64::from(m.voltage_violations)),
            branch_violations: col(|m| f64::from(m.branch_violations)),
            note: match &self.lagrangian {
                Some(l) => format!(
                    "SAC-Lagrangian, budget {} per step on VVR + BVR, no designed penalty",
                    l.cost_limit
                ),
                None => format!("round {}", self.round),
            },
        }
    }

    /// The "Fin. + shield" row: the test day behind the shield, with what the shield
    /// cost against the unshielded row and how often it intervened.
    pub fn shield_row(&self, system: &str) -> Option<TableRow> {
        let runs: Vec<(&SeedRun, &ShieldedRun)> = self
            .seeds
            .iter()
            .filter_map(|s| s.shielded.as_ref().map(|sh| (s, sh)))
            .collect();
        if runs.is_empty() {
            return None;
        }
        let col = |f: fn(&DayMetrics) -> f64| runs.iter().map(|(_, sh)| f(&sh.test)).collect();
        let n = runs.len() as f64;
        let mean = |f: &dyn Fn(&SeedRun, &ShieldedRun) -> f64| {
            runs.iter().map(|(s, sh)| f(s, sh)).sum::<f64>() / n
        };
        let extra_k = mean(&|s, sh| sh.test.cost_k - s.test.cost_k);
        let interventions = mean(&|_, sh| sh.test_shield.interventions as f64);
        let unsafe_steps = mean(&|_, sh| sh.test_shield.unsafe_steps as f64);
        let val_vvr = mean(&|_, sh| sh.validation.mean_vvr);
        let val_extra = mean(&|s, sh| {
            let plain =
                s.validation_cost_k.iter().sum::<f64>() / s.validation_cost_k.len().max(1) as f64;
            sh.validation.mean_cost_k - plain
        });
        Some(TableRow {
            system: system.into(),
            design: format!("{} + shield", self.name),
            cost_k: col(|m| m.cost_k),
            vvr: col(|m| m.vvr_mean),
            bvr: col(|m| m.bvr_mean),
            voltage_violations: col(|m| f64::from(m.voltage_violations)),
            branch_violations: col(|m| f64::from(m.branch_violations)),
            note: format!(
                "round {}; shield: {interventions:.1} interventions and {unsafe_steps:.1} unsafe \
                 steps per test day, {extra_k:+.3} k against {}; validation days: VVR \
                 {val_vvr:.2e}, {val_extra:+.3} k",
                self.round, self.name
            ),
        })
    }
}

/// What makes two trainings the same (the same agent, bit for bit): scenario, design
/// formulas, seed, episodes and preset; the row and round do not enter.
pub fn training_key(
    scenario: &Scenario,
    seed: u64,
    design: &PenaltyDesign,
    preset: &Preset,
    episodes: usize,
) -> serde_json::Value {
    serde_json::json!({
        "scenario": scenario.name,
        "voltage_penalty": design.voltage_penalty.formula,
        "branch_penalty": design.branch_penalty.formula,
        "seed": seed,
        "episodes": episodes,
        "preset": preset,
    })
}

/// What a job was asked to do, written to `job.json` when it starts: a re-run of
/// `reproduce` reuses a job's directory only for the same job.
fn job_key(scenario: &Scenario, seed: u64, row: &Row<'_>, episodes: usize) -> serde_json::Value {
    serde_json::json!({
        "scenario": scenario.name,
        "row": row.name,
        "round": row.round.round,
        "voltage_penalty": row.round.design.voltage_penalty.formula,
        "branch_penalty": row.round.design.branch_penalty.formula,
        "seed": seed,
        "episodes": episodes,
        "preset": row.preset,
    })
}

/// A job's finished result, when its directory holds one for this very job (`Ok(None)`
/// when it has none; an error when the directory belongs to another job).
fn finished_job(dir: &Path, key: &serde_json::Value) -> Result<Option<SeedRun>, RefineError> {
    let job_file = dir.join(JOB_FILE);
    if !job_file.is_file() {
        return Ok(None);
    }
    let recorded: serde_json::Value = read_json(&job_file)?;
    if &recorded != key {
        return Err(RefineError::Resume(format!(
            "{} holds another job ({}); remove the directory or reproduce into another --out",
            dir.display(),
            job_file.display()
        )));
    }
    // A result that does not read back (a NaN written as null, a file cut short by
    // a crash before the atomic rename existed) is redone, never trusted.
    Ok(read_json(&dir.join(SEED_RUN_FILE)).ok())
}

/// Whether a job found its result on disk, made it now, or made it now from another's
/// training (named).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Freshness {
    AlreadyDone,
    Trained,
    TookTraining(String),
}

/// Trains `row` with `seed` for `episodes` in `dir`, or returns the result a finished
/// run of this very job left there; an interrupted one resumes from its checkpoint.
/// With `same_training` (the caller has checked that it trained this design with this
/// seed, episodes and preset: the same [`training_key`]), its checkpoint and log are
/// copied in and the job only tests the agent: the training would come out bit for bit
/// the same.
pub fn run_one(
    scenario: &Arc<Scenario>,
    limits: &Limits,
    seed: u64,
    row: &Row<'_>,
    episodes: usize,
    dir: &Path,
    same_training: Option<&TrainingSource>,
) -> Result<(SeedRun, Freshness), RefineError> {
    let started = Instant::now();
    let key = job_key(scenario, seed, row, episodes);
    if let Some(done) = finished_job(dir, &key)? {
        return Ok((done, Freshness::AlreadyDone));
    }
    let penalty: Arc<dyn SafetyPenalty> =
        Arc::new(CompiledDesign::compile(&row.round.design, limits)?);
    let dir = dir.to_path_buf();
    std::fs::create_dir_all(&dir)
        .map_err(|e| RefineError::Resume(format!("cannot create {}: {e}", dir.display())))?;
    write_json(&dir.join(JOB_FILE), &key)?;
    let train_cfg = TrainConfig {
        episodes,
        seed,
        // A killed reproduce resumes each interrupted training from its checkpoint.
        checkpoint_every: JOB_CHECKPOINT_EVERY,
        out_dir: Some(dir.clone()),
        progress: false,
        ..TrainConfig::default()
    };
    let preset = &row.preset;
    let mut env = AdnEnv::with_observation(scenario.clone(), penalty, preset.observation)?;
    let checkpoint = dir.join(sac::CHECKPOINT_FILE);
    let mark = dir.join(SAME_TRAINING_MARK);
    let same_training_as: Option<String> = match same_training {
        Some(same) if !checkpoint.is_file() => {
            // The mark first: a job killed after the copy still knows where it came from.
            write_json(&mark, &same.label)?;
            copy_atomic(
                &same.train_dir.join(sac::LOG_FILE),
                &dir.join(sac::LOG_FILE),
            )?;
            copy_atomic(&same.train_dir.join(sac::CHECKPOINT_FILE), &checkpoint)?;
            Some(same.label.clone())
        }
        _ if mark.is_file() && checkpoint.is_file() => read_json(&mark)?,
        _ => None,
    };
    let options = || -> Result<sac::adn::TaskOptions, RefineError> {
        Ok(sac::adn::TaskOptions {
            shield: None,
            demonstrations: super::demonstrations::for_preset(preset, scenario, false)?,
        })
    };
    let outcome = if checkpoint.is_file() {
        sac::adn::resume_with(&mut env, preset, &checkpoint, &train_cfg, options()?)?
    } else {
        sac::adn::train_with(&mut env, preset, &train_cfg, options()?)?
    };
    // The training's own clock, summed over the sessions of a resumed job.
    let train_seconds = outcome
        .log
        .last()
        .map_or_else(|| started.elapsed().as_secs_f64(), |e| e.wall_s);
    let test = sac::adn::test_day(&outcome.agent, &mut env, scenario.test_day());
    let mut validation_cost_k = Vec::new();
    let mut validation_vvr = Vec::new();
    for d in scenario.validation_days() {
        let m = sac::adn::test_day(&outcome.agent, &mut env, *d);
        validation_cost_k.push(m.cost_k);
        validation_vvr.push(m.vvr_mean);
    }
    let shielded = if row.name == SHIELDED_DESIGN {
        Some(shielded_run(scenario, &outcome.agent, &mut env)?)
    } else {
        None
    };
    let column = |key: &str| sac::log_column(&outcome.log, key);
    let run = SeedRun {
        seed,
        episode_cost_k: column("cost_k"),
        evaluation_test_cost_k: outcome
            .log
            .iter()
            .filter_map(|e| {
                let c = e.summary.iter().find(|(k, _)| k == "test_cost_k")?;
                Some((e.episode as f64, c.1))
            })
            .collect(),
        episode_vvr: column("vvr"),
        episode_reward: outcome.log.iter().map(|e| e.reward).collect(),
        test,
        validation_cost_k,
        validation_vvr,
        train_seconds,
        episode_lambda: match preset.sac.lagrangian {
            Some(_) => column(LAMBDA_COLUMN),
            None => Vec::new(),
        },
        shielded,
        same_training_as: same_training_as.clone(),
    };
    write_json(&dir.join(SEED_RUN_FILE), &run)?;
    let freshness = match same_training_as {
        Some(label) => Freshness::TookTraining(label),
        None => Freshness::Trained,
    };
    Ok((run, freshness))
}

/// Marks a job directory whose checkpoint was copied from the RL2 run (so a resumed
/// job still records where its training came from).
const SAME_TRAINING_MARK: &str = "same_training_as.json";

/// Copies `from` to `to` through a temporary file and a rename.
fn copy_atomic(from: &Path, to: &Path) -> Result<(), RefineError> {
    let bytes = std::fs::read(from).map_err(|source| RefineError::Io {
        path: from.to_path_buf(),
        source,
    })?;
    crate::atomic::write_file(to, &bytes).map_err(|source| RefineError::Io {
        path: to.to_path_buf(),
        source,
    })
}

/// `agent` behind the shield on the test day and the validation days.
fn shielded_run(
    scenario: &Arc<Scenario>,
    agent: &sac::SacAgent,
    env: &mut AdnEnv,
) -> Result<ShieldedRun, RefineError> {
    let mut shield = Shield::new(Arc::clone(scenario), ShieldConfig::default())?;
    let t = sac::adn::test_day_detail(agent, env, scenario.test_day(), Some(&mut shield))?;
    let (validation, v_shield) = sac::adn::validation_days(agent, env, Some(&mut shield))?;
    Ok(ShieldedRun {
        test: t.metrics,
        test_shield: t.shield.unwrap_or_default(),
        validation,
        validation_shield: v_shield.unwrap_or_default(),
    })
}
