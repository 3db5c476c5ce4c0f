//! The records a run writes: `run.json` once, `round.json` and `test.json` per round.
//! Each records the rl2 version, the scenario, the seed and (per round) the formulas.

use serde::{Deserialize, Serialize};

use crate::env::DayMetrics;
use crate::llm::FormatChange;
use crate::penalty::{Limits, PenaltyDesign};

/// `run.json`: what was asked, so that a resumed run continues the same experiment.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct RunRecord {
    pub rl2_version: String,
    /// The command line as typed (the API key is never part of it: it comes from the
    /// environment).
    pub command: Vec<String>,
    pub case_dir: String,
    pub scenario: String,
    pub seed: u64,
    pub rounds: usize,
    pub episodes: usize,
    pub violation_threshold: u32,
    pub max_design_attempts: usize,
    /// The designer's label, with the model and endpoint for a chat backend.
    pub designer: String,
    pub request: String,
    pub prompts: String,
    /// The training preset (`sac::Preset`). Runs before presets wrote a bare `SacConfig`
    /// under `sac`, which ran with the paper's reward and observation.
    #[serde(alias = "sac")]
    pub preset: serde_json::Value,
    /// The limits the designs are verified and the rounds judged against (the
    /// scenario's; absent in runs before they were recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub limits: Option<Limits>,
    /// Each step down the `response_format` ladder the designer took, in order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub structured_output: Vec<FormatChange>,
}

/// The policy's figures over the validation days.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct ValidationSummary {
    pub days: usize,
    pub cost_k_mean: f64,
    pub vvr_mean: f64,
    pub bvr_mean: f64,
    pub voltage_violations: u32,
    pub branch_violations: u32,
    pub safe_days: usize,
}

impl ValidationSummary {
    pub fn from_days(days: &[DayMetrics], threshold: u32) -> Self {
        let n = days.len().max(1) as f64;
        ValidationSummary {
            days: days.len(),
            cost_k_mean: days.iter().map(|d| d.cost_k).sum::<f64>() / n,
            vvr_mean: days.iter().map(|d| d.vvr_mean).sum::<f64>() / n,
            bvr_mean: days.iter().map(|d| d.bvr_mean).sum::<f64>() / n,
            voltage_violations: days.iter().map(|d| d.voltage_violations).sum(),
            branch_violations: days.iter().map(|d| d.branch_violations).sum(),
            safe_days: days
                .iter()
                .filter(|d| d.voltage_violations + d.branch_violations <= threshold)
                .count(),
        }
    }
}

/// `round.json`: the whole outcome of one round; written last, it marks the round done.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct RoundRecord {
    pub rl2_version: String,
    pub scenario: String,
    pub seed: u64,
    pub round: usize,
    pub designer: String,
    /// How many answers the designer needed until one passed verification.
    pub design_attempts: usize,
    pub design: PenaltyDesign,
    /// "good" or "bad" (RP-2).
    pub label: String,
    pub violation_threshold: u32,
    pub episodes: usize,
    /// Mean final reward r' of the last 10% of the training episodes (RP-3).
    pub converged_reward: f64,
    pub train_seconds: f64,
    pub test: DayMetrics,
    pub validation: ValidationSummary,
    /// The earlier round whose training and tests this round reused: the same design,
    /// seed and episodes train the same agent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub same_training_as_round: Option<usize>,
}

impl RoundRecord {
    pub fn violations(&self) -> u32 {
        self.test.voltage_violations + self.test.branch_violations
    }
    pub fn is_good(&self) -> bool {
        self.label == "good"
    }
}

/// `test.json`: the typical-day test and every validation day of one round.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct TestRecord {
    pub rl2_version: String,
    pub scenario: String,
    pub seed: u64,
    pub round: usize,
    pub design: PenaltyDesign,
    pub typical_day: DayMetrics,
    pub validation_days: Vec<DayMetrics>,
}
