//! What `rl2 train` prints and records of the demonstrations a preset asks for (the
//! optimum of every training day; made by `paper::demonstrations`).

use std::path::Path;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::{flat, CliError};
use crate::env::Scenario;
use crate::paper::demonstrations;
use crate::sac;

/// Where a training's demonstrations came from.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct DemonstrationsRecord {
    /// What demonstrated: the in-process optimum (perfect foresight) of each day.
    pub source: String,
    pub days: usize,
    /// Training days without an exact optimum, left out.
    pub left_out: usize,
    /// Days solved by this command (the others came from the cache), and its seconds.
    pub solved_now: usize,
    pub wall_s: f64,
}

/// The demonstrations of a preset that learns from them (the optimum of every training
/// day, unless the preset names another demonstrator or a day stride).
pub(super) fn make_demonstrations(
    scenario: &Arc<Scenario>,
    preset: &sac::Preset,
    cache: Option<&Path>,
    fallback: &Path,
    quiet: bool,
) -> Result<(Arc<[sac::adn::Demonstration]>, DemonstrationsRecord), CliError> {
    let dir = cache
        .map(Path::to_path_buf)
        .or_else(|| demonstrations::default_cache_dir(scenario))
        .unwrap_or_else(|| fallback.join("demonstrations"));
    let source = match preset.demonstrator.mpc() {
        None => "in-process optimum of each training day (perfect foresight)".to_string(),
        Some(how) => {
            format!(
                "MPC with a {} forecast run through each training day{}{}{}{}",
                how.forecast,
                how.fine_steps
                    .map(|n| {
                        let blocks = match how.far_block_hours {
                            0 | 1 => "hours".to_string(),
                            h => format!("{h}-hour blocks"),
                        };
                        match how.far_model {
                            crate::sac::FarSteps::Network => {
                                format!(" ({n} fine steps, then {blocks})")
                            }
                            crate::sac::FarSteps::Balance => format!(
                                " ({n} fine steps, then {blocks} of one balance each, \
                                 the feeder's losses a quadratic in the devices' powers)"
                            ),
                        }
                    })
                    .unwrap_or_default(),
                if how.replan_every > 1 {
                    format!(
                        ", solved every {} steps (the solved steps demonstrated)",
                        how.replan_every
                    )
                } else {
                    String::new()
                },
                if how.action_noise > 0.0 {
                    format!(
                        ", driven with action noise σ {} and labelled with its own choice",
                        how.action_noise
                    )
                } else {
                    String::new()
                },
                if how.kkt_refinement_rounds == crate::baseline::CLARABEL_REFINEMENT_ROUNDS {
                    String::new()
                } else {
                    format!(
                        ", at most {} round(s) of Clarabel's iterative refinement",
                        how.kkt_refinement_rounds
                    )
                }
            )
        }
    };
    let stride = preset.demo_day_stride.max(1);
    let n_days = scenario.training_days().len().div_ceil(stride);
    if !quiet {
        eprintln!(
            "demonstrations: {source}, {n_days} of the {} training days (cache {})",
            scenario.training_days().len(),
            dir.display()
        );
    }
    let set =
        demonstrations::preset_demonstrations(preset, scenario, &dir, !quiet).map_err(flat)?;
    if !quiet {
        eprintln!(
            "demonstrations: {} days ({} solved now, {} left out{}) in {:.1} s",
            set.demonstrations.len(),
            set.solved,
            set.left_out,
            set.first_left_out
                .as_deref()
                .map(|w| format!(", first {w}"))
                .unwrap_or_default(),
            set.wall_s
        );
    }
    let record = DemonstrationsRecord {
        source,
        days: set.demonstrations.len(),
        left_out: set.left_out,
        solved_now: set.solved,
        wall_s: set.wall_s,
    };
    Ok((set.demonstrations, record))
}
