//! Who demonstrates the training days of a preset that learns from demonstrations: the
//! optimum of each day (perfect foresight) or an MPC run through it (no foresight), and
//! how the MPC runs. The demonstrations themselves are made by `paper::demonstrations`,
//! which owns the optimiser.

use serde::{Deserialize, Serialize};

use super::super::SacError;
use super::{is_one, is_zero, one};

/// Clarabel's own rounds of iterative refinement, the default of `kkt_refinement_rounds`
/// (`baseline::CLARABEL_REFINEMENT_ROUNDS`; written here so that `sac` does not import
/// the optimiser, and checked equal where both are known, in `paper::demonstrations`).
pub const DEFAULT_KKT_REFINEMENT_ROUNDS: u32 = 10;

fn clarabel_rounds() -> u32 {
    DEFAULT_KKT_REFINEMENT_ROUNDS
}

fn is_clarabel_rounds(x: &u32) -> bool {
    *x == DEFAULT_KKT_REFINEMENT_ROUNDS
}

/// What an MPC demonstrator's far steps (after `fine_steps`) model (`mpc::FarModel`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FarSteps {
    /// The feeder, as the fine steps do.
    #[default]
    Network,
    /// One active-power balance each, the feeder's losses a quadratic in the devices'
    /// powers: the same MPC days at 0.31–0.35 × the summed solve time (results/study,
    /// `demo18`).
    Balance,
}

/// Who demonstrates the training days (see [`Preset::demonstrator`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Demonstrator {
    /// The in-process optimum of the day (the DistFlow relaxation, whole-day profiles).
    #[default]
    Optimum,
    /// Rolling-horizon MPC with a persistence forecast, run through the day.
    MpcPersistence(MpcRun),
    /// The same with the profile forecast (the mean of the training days of the same
    /// month and kind of day): a function of the observation with the season and the
    /// kind of day in it (the `calendar` observation set). On a training day the
    /// profile includes that day itself, one of the twenty or so it averages.
    MpcProfile(MpcRun),
}

/// How an MPC demonstrator's controller runs through a day (either forecast's).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MpcRun {
    /// Steps modelled one by one, the rest merged into hours (`None`: every step).
    pub fine_steps: Option<usize>,
    /// DART (Laskey et al., "DART: noise injection for robust imitation learning",
    /// CoRL 2017): the day is driven by the MPC's set-point action plus Gaussian
    /// noise of this standard deviation (action units, clipped to [−1, 1]), so that
    /// it visits states off the MPC's own path, and each step is labelled with what
    /// the MPC chose there, not with what was applied. 0 = the MPC's own day.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub action_noise: f64,
    /// Steps between the MPC's solves (1: every step; at most `fine_steps`): the
    /// steps in between apply its plan and are not demonstrations (only a solve's
    /// own choices are labels; the solves staggered by day so that the days label
    /// every step of the day), for a quarter of the teaching time at 4 (its clone cost
    /// 0.15 k a day more on ieee33's validation days: results/study, `demo15`).
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub replan_every: usize,
    /// Hours in each merged block of the far horizon (after `fine_steps`; 1: hours).
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub far_block_hours: usize,
    /// Rounds of Clarabel's iterative refinement per KKT solve, at most (its default
    /// 10); 1 gives the same days at 0.7–0.85 × the teaching time
    /// (`baseline::ConicEffort`).
    #[serde(
        default = "clarabel_rounds",
        skip_serializing_if = "is_clarabel_rounds"
    )]
    pub kkt_refinement_rounds: u32,
    /// What the far steps model: `network` (the feeder) or `balance` (one balance each,
    /// the losses a quadratic in the devices' powers).
    #[serde(default, skip_serializing_if = "is_network")]
    pub far_model: FarSteps,
}

fn is_network(m: &FarSteps) -> bool {
    *m == FarSteps::Network
}

impl MpcRun {
    /// Every step modelled one by one for `fine_steps`, then hours; no noise, a solve at
    /// every step.
    pub fn fine(fine_steps: usize) -> MpcRun {
        MpcRun {
            fine_steps: Some(fine_steps),
            action_noise: 0.0,
            replan_every: 1,
            far_block_hours: 1,
            kkt_refinement_rounds: DEFAULT_KKT_REFINEMENT_ROUNDS,
            far_model: FarSteps::Network,
        }
    }
}

/// How an MPC demonstrator runs a training day (see [`Demonstrator`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MpcDemonstrator {
    /// The forecast: `persistence` or `profile` (see `mpc::Forecast`).
    pub forecast: &'static str,
    /// Steps modelled one by one, the rest merged into hours (`None`: every step).
    pub fine_steps: Option<usize>,
    /// DART's noise on the applied action (action units; 0 = none).
    pub action_noise: f64,
    /// Steps between solves (1: every step); only the solved steps are demonstrated.
    pub replan_every: usize,
    /// Hours in each merged block of the far horizon (1: hours).
    pub far_block_hours: usize,
    /// Rounds of Clarabel's iterative refinement per KKT solve, at most.
    pub kkt_refinement_rounds: u32,
    /// What the far steps model.
    pub far_model: FarSteps,
}

impl Demonstrator {
    pub fn is_optimum(&self) -> bool {
        *self == Demonstrator::Optimum
    }

    /// An MPC demonstrator's settings; `None` for the optimum.
    pub fn mpc(&self) -> Option<MpcDemonstrator> {
        let (forecast, run) = match *self {
            Demonstrator::Optimum => return None,
            Demonstrator::MpcPersistence(run) => ("persistence", run),
            Demonstrator::MpcProfile(run) => ("profile", run),
        };
        Some(MpcDemonstrator {
            forecast,
            fine_steps: run.fine_steps,
            action_noise: run.action_noise,
            replan_every: run.replan_every,
            far_block_hours: run.far_block_hours,
            kkt_refinement_rounds: run.kkt_refinement_rounds,
            far_model: run.far_model,
        })
    }

    /// The settings' ranges, as a preset's [`validate`](super::Preset::validate) checks them.
    pub fn validate(&self) -> Result<(), SacError> {
        if let Some(how) = self.mpc() {
            if how.fine_steps == Some(0) {
                return Err(SacError::Config(
                    "Preset.demonstrator: fine_steps must be at least 1".into(),
                ));
            }
            let most = how.fine_steps.unwrap_or(usize::MAX);
            if how.replan_every == 0 || how.replan_every > most {
                return Err(SacError::Config(format!(
                    "Preset.demonstrator: replan_every must be at least 1 and at most \
                     fine_steps ({}): the steps between solves follow the plan's fine steps",
                    how.fine_steps.map_or("unset".into(), |n| n.to_string())
                )));
            }
            if how.far_block_hours == 0
                || how.far_block_hours > 24
                || (how.far_block_hours > 1 && how.fine_steps.is_none())
            {
                return Err(SacError::Config(
                    "Preset.demonstrator: far_block_hours must be 1 to 24, and above 1 only \
                     with fine_steps (the steps after them are merged)"
                        .into(),
                ));
            }
            if how.far_model == FarSteps::Balance && how.fine_steps.is_none() {
                return Err(SacError::Config(
                    "Preset.demonstrator: far_model balance needs fine_steps (the steps \
                     after them are balanced)"
                        .into(),
                ));
            }
            if !(0.0..=1.0).contains(&how.action_noise) {
                return Err(SacError::Config(
                    "Preset.demonstrator: action_noise must be in [0, 1] \
                     (a standard deviation in action units)"
                        .into(),
                ));
            }
        }
        Ok(())
    }
}
