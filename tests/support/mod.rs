//! What the RL2-loop tests share: the ieee33 case, a tiny run of a few 2-episode rounds,
//! and a designer that repeats its design.

// Each test binary that includes this module uses a part of it.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use rl2::llm::{DesignRequest, Designer, LlmError};
use rl2::refine::{self, RunConfig};
use rl2::sac::{Preset, SacConfig};

pub fn case_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/ieee33")
}

/// The `rl2-no-demos` preset with a warm-up of one day, so that 2-episode trainings
/// learn. The loop's tests train without demonstrations: the optimum of 335 training
/// days is not what they test (tests/sac_adn.rs and tests/mpc.rs test those).
pub fn tiny_preset() -> Preset {
    Preset {
        sac: SacConfig {
            warmup_steps: 96,
            ..Preset::rl2_no_demos().sac
        },
        ..Preset::rl2_no_demos()
    }
}

/// An RL2 run of `rounds` rounds × 2 episodes on ieee33 into `out`.
pub fn tiny_run(out: &Path, rounds: usize, seed: u64) -> RunConfig {
    RunConfig {
        case_dir: case_dir(),
        out_dir: out.to_path_buf(),
        rounds,
        episodes: 2,
        seed,
        request: refine::DEFAULT_REQUEST.to_string(),
        violation_threshold: 10,
        max_design_attempts: 3,
        prompts_dir: None,
        preset: tiny_preset(),
        checkpoint_every: 0,
        command: vec!["test".into()],
        progress: false,
        resume: false,
        stop_after_round: None,
        stop_training_after: None,
        validate: false,
        demonstrations: None,
    }
}

/// A designer that answers the same formulas every round, in other words each time
/// (as the offline designer does once it holds a design).
pub struct SameEveryRound;

impl Designer for SameEveryRound {
    fn label(&self) -> String {
        "the same design every round".into()
    }
    fn answer(&mut self, req: &DesignRequest) -> Result<String, LlmError> {
        let round = req.history.len() + 1;
        Ok(format!(
            r#"{{"voltage_penalty": {{"formula": "100 * (max(v_min - v, 0) + max(v - v_max, 0))", "rationale": "L1, round {round}"}},
 "branch_penalty": {{"formula": "10 * max(s - s_max, 0)", "rationale": "L1, said again in round {round}"}}}}"#
        ))
    }
}
