//! One round's training: the agent trained on the round's settled design (continuing an
//! interrupted training of the same design from its checkpoint), tested on the typical
//! day (and the validation days), and the round's record.

use std::sync::Arc;
use std::time::Instant;

use crate::env::{AdnEnv, DayMetrics, SafetyPenalty, Scenario};
use crate::llm::Label;
use crate::penalty::CompiledDesign;
use crate::sac::{self, TrainConfig};

use super::persist::{write_json, RunDir};
use super::record::{RoundRecord, TestRecord, ValidationSummary};
use super::rounds::{say, RunConfig};
use super::RefineError;

/// A round whose design is settled, to be trained.
pub(super) struct RoundToTrain<'a> {
    pub(super) k: usize,
    pub(super) design: &'a crate::penalty::PenaltyDesign,
    pub(super) designer: String,
    /// Answers the design took.
    pub(super) attempt: usize,
    /// design.json held this very design before the round started (a killed run's).
    pub(super) same_as_interrupted: bool,
}

/// Trains the round's agent on its design (continuing an interrupted training of the
/// same design from its checkpoint) and tests it; writes `test.json`.
pub(super) fn train_round(
    cfg: &RunConfig,
    scenario: &Arc<Scenario>,
    dir: &RunDir,
    round: RoundToTrain<'_>,
) -> Result<RoundRecord, RefineError> {
    let RoundToTrain {
        k,
        design,
        designer,
        attempt,
        same_as_interrupted,
    } = round;
    let limits = scenario.limits();
    // A round killed mid-training continues from its checkpoint, but only with the
    // design it was training: a designer that answers differently this time (a
    // sampling model) starts the round's training afresh.
    let checkpoint = dir.train_dir(k).join(sac::CHECKPOINT_FILE);
    let resume_training = checkpoint.is_file() && same_as_interrupted;
    let penalty: Arc<dyn SafetyPenalty> = Arc::new(CompiledDesign::compile(design, &limits)?);
    say(
        cfg,
        &format!(
            "round {k}/{}: training SAC for {} episodes (seed {})",
            cfg.rounds, cfg.episodes, cfg.seed
        ),
    );
    let started = Instant::now();
    let train_cfg = TrainConfig {
        episodes: cfg.episodes,
        seed: cfg.seed,
        checkpoint_every: cfg.checkpoint_every,
        out_dir: Some(dir.train_dir(k)),
        progress: cfg.progress,
        stop_after: cfg
            .stop_training_after
            .and_then(|(round, episodes)| (round == k).then_some(episodes)),
        ..TrainConfig::default()
    };
    let mut env = AdnEnv::with_observation(scenario.clone(), penalty, cfg.preset.observation)?;
    let options = || sac::adn::TaskOptions {
        shield: None,
        demonstrations: cfg.demonstrations.clone(),
    };
    let outcome = if resume_training {
        say(
            cfg,
            &format!(
                "round {k}: continuing its training from {}",
                checkpoint.display()
            ),
        );
        sac::adn::resume_with(&mut env, &cfg.preset, &checkpoint, &train_cfg, options())?
    } else {
        sac::adn::train_with(&mut env, &cfg.preset, &train_cfg, options())?
    };
    if let Some(episodes) = train_cfg.stop_after.filter(|&e| e < cfg.episodes) {
        return Err(RefineError::Stopped {
            after_round: k - 1,
            in_round: Some((k, episodes)),
        });
    }
    // The training's own clock, summed over the sessions of a resumed round.
    let train_seconds = outcome
        .log
        .last()
        .map_or_else(|| started.elapsed().as_secs_f64(), |e| e.wall_s);

    let test = sac::adn::test_day(&outcome.agent, &mut env, scenario.test_day());
    let validation_days: Vec<DayMetrics> = if cfg.validate {
        scenario
            .validation_days()
            .iter()
            .map(|d| sac::adn::test_day(&outcome.agent, &mut env, *d))
            .collect()
    } else {
        Vec::new()
    };
    let violations = test.voltage_violations + test.branch_violations;
    let label = Label::from_violations(violations, cfg.violation_threshold);
    let rec = RoundRecord {
        rl2_version: crate::VERSION.to_string(),
        scenario: scenario.name.clone(),
        seed: cfg.seed,
        round: k,
        designer,
        design_attempts: attempt,
        design: design.clone(),
        label: label_text(label).to_string(),
        violation_threshold: cfg.violation_threshold,
        episodes: cfg.episodes,
        converged_reward: outcome.converged_reward,
        train_seconds,
        validation: ValidationSummary::from_days(&validation_days, cfg.violation_threshold),
        test: test.clone(),
        same_training_as_round: None,
    };
    write_json(
        &dir.test(k),
        &TestRecord {
            rl2_version: crate::VERSION.to_string(),
            scenario: scenario.name.clone(),
            seed: cfg.seed,
            round: k,
            design: design.clone(),
            typical_day: test,
            validation_days,
        },
    )?;
    Ok(rec)
}

fn label_text(l: Label) -> &'static str {
    match l {
        Label::Good => "good",
        Label::Bad => "bad",
    }
}
