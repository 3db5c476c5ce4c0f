//! The controller's settings: the forecast, the horizon and how the model is cut down
//! (fine steps, far blocks, a far balance), how often it re-plans, and Clarabel's effort.

use super::{Forecast, MpcError, DEFAULT_SLACK_COST};
use crate::baseline::ConicEffort;

/// What the controller's far steps (after `fine_steps`) model.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum FarModel {
    /// The feeder, as the fine steps do (buses, branches, band, ratings).
    #[default]
    Network,
    /// One active-power balance per far step, the feeder's losses a quadratic in the
    /// devices' powers ([`crate::baseline::FarBalance`]): the far horizon plans energy
    /// (the batteries' SOC, the DGs' ramps) without the buses and branches, a model of a
    /// few variables per far step instead of a few per bus and branch.
    Balance,
}

impl FarModel {
    /// From its command-line name, `network` or `balance`.
    pub fn parse(name: &str) -> Result<FarModel, MpcError> {
        match name {
            "network" => Ok(FarModel::Network),
            "balance" => Ok(FarModel::Balance),
            other => Err(MpcError::BadHorizon(format!(
                "far model `{other}`: use network or balance"
            ))),
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct MpcConfig {
    pub forecast: Forecast,
    /// Steps in the model, the current one included; `None`: to the end of the day.
    pub horizon: Option<usize>,
    pub slack_cost: f64,
    /// Steps modelled one by one from the current step on; the steps after them are
    /// merged into blocks of `far_block_hours` hours (aligned to the clock). `None`: every step on its own. Merging
    /// keeps the horizon to the end of the day at a quarter of the model's size.
    pub fine_steps: Option<usize>,
    /// Steps between solves (1: every step). The steps in between apply the last plan's
    /// set-points, so at most `fine_steps` when the far steps are merged.
    pub replan_every: usize,
    /// The solves fall on the steps `replan_offset + j·replan_every` (and on step 0), so
    /// that a set of days solved at different offsets covers every step of the day.
    pub replan_offset: usize,
    /// Hours in each merged block after the fine steps (1: hours; 2: two-hour blocks
    /// ending on even hours), for a smaller model of the far horizon.
    pub far_block_hours: usize,
    /// What the far steps model (the feeder, or one balance each).
    pub far_model: FarModel,
    /// Clarabel's effort per Newton step (default: its own settings).
    pub effort: ConicEffort,
}

impl MpcConfig {
    /// From `mpc:FORECAST` (or the bare forecast name) and an optional horizon.
    pub fn parse(spec: &str, horizon: Option<usize>) -> Result<MpcConfig, MpcError> {
        MpcConfig::parse_with(spec, horizon, None)
    }

    /// As [`parse`](Self::parse), with only the first `fine_steps` steps modelled one by
    /// one (`None`: every step).
    pub fn parse_with(
        spec: &str,
        horizon: Option<usize>,
        fine_steps: Option<usize>,
    ) -> Result<MpcConfig, MpcError> {
        let name = spec.strip_prefix("mpc:").unwrap_or(spec);
        if horizon == Some(0) {
            return Err(MpcError::BadHorizon(
                "0 steps: the model needs at least the current step".into(),
            ));
        }
        Ok(MpcConfig {
            forecast: Forecast::parse(name)?,
            horizon,
            slack_cost: DEFAULT_SLACK_COST,
            fine_steps,
            replan_every: 1,
            replan_offset: 0,
            far_block_hours: 1,
            far_model: FarModel::Network,
            effort: ConicEffort::default(),
        })
    }

    /// The same controller with at most `rounds` of Clarabel's iterative refinement per
    /// KKT solve (its default 10): 1 gives the same days at 0.7–0.85 × the solve time
    /// (see [`ConicEffort`]), 0 none.
    pub fn refining_kkt(self, rounds: u32) -> MpcConfig {
        MpcConfig {
            effort: ConicEffort {
                kkt_refinement_rounds: rounds,
            },
            ..self
        }
    }

    /// The same controller solving every `n` steps only (see the module doc).
    pub fn replanning_every(self, n: usize) -> Result<MpcConfig, MpcError> {
        if n == 0 {
            return Err(MpcError::BadReplan(
                "0 steps between solves: use 1 to solve at every step".into(),
            ));
        }
        if let Some(fine) = self.fine_steps {
            if n > fine {
                return Err(MpcError::BadReplan(format!(
                    "{n} steps between solves with {fine} fine steps: the plan has set-points \
                     step by step only for its fine steps, so re-plan at most every {fine}"
                )));
            }
        }
        Ok(MpcConfig {
            replan_every: n,
            ..self
        })
    }

    /// The same controller with the far steps (after `fine_steps`) merged into blocks of
    /// `hours` hours instead of one.
    pub fn merging_far_hours(self, hours: usize) -> Result<MpcConfig, MpcError> {
        if hours == 0 || hours > 24 {
            return Err(MpcError::BadHorizon(format!(
                "far blocks of {hours} hours: use 1 to 24"
            )));
        }
        if hours > 1 && self.fine_steps.is_none() {
            return Err(MpcError::BadHorizon(
                "far blocks need fine steps: the steps after the fine ones are merged".into(),
            ));
        }
        Ok(MpcConfig {
            far_block_hours: hours,
            ..self
        })
    }

    /// The same controller with its far steps modelled as `far` says.
    pub fn modelling_far(self, far: FarModel) -> Result<MpcConfig, MpcError> {
        if far == FarModel::Balance && self.fine_steps.is_none() {
            return Err(MpcError::BadHorizon(
                "a far balance needs fine steps: the steps after the fine ones are balanced".into(),
            ));
        }
        Ok(MpcConfig {
            far_model: far,
            ..self
        })
    }

    /// The same controller with its solves at steps `offset + j·replan_every` (and at
    /// step 0); `offset` below `replan_every`.
    pub fn replanning_from(self, offset: usize) -> Result<MpcConfig, MpcError> {
        if offset >= self.replan_every.max(1) {
            return Err(MpcError::BadReplan(format!(
                "offset {offset} with a solve every {every} steps: the offset must be below \
                 {every}",
                every = self.replan_every.max(1)
            )));
        }
        Ok(MpcConfig {
            replan_offset: offset,
            ..self
        })
    }
}
