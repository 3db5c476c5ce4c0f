//! The RL2 mechanism (paper Section III.B, Algorithm 1): a designer (a language model,
//! or the offline designer) writes the penalty functions; SAC trains on them; the policy
//! is tested on the typical day; the results go back to the designer as a
//! reinforcement prompt; K rounds.
//!
//! ```text
//! history ← system prompt                                  (Alg. 1, line 3)
//! for k in 1..=K:
//!     design ~ Designer(history), self-verified            (lines 5–6; Section III.D.3)
//!     π, training results ← SAC(env + design)              (lines 7–8)
//!     test results ← π on the typical day (+ validation)   (line 9)
//!     label ← good if V + branch violation times ≤ threshold (RP-2)
//!     history ← reinforcement prompt (RP-1..RP-5)          (lines 10–11)
//! ```
//!
//! Every round is persisted as it ends (see [`persist`]); `resume` continues at the first
//! unfinished round without touching the files of finished ones.
//!
//! Every round trains with the run's seed, so that rounds differ only by their penalty
//! design, not by their luck.

mod error;
mod figures;
pub mod persist;
mod record;
mod round_training;
mod rounds;
mod summary;
mod transcript;

pub use error::RefineError;
pub use figures::penalty_figure;
pub use record::{RoundRecord, RunRecord, ValidationSummary};
pub use rounds::{run, scenario_facts, RunConfig, RunOutcome, DEFAULT_REQUEST};
pub use summary::{best_round, summary_markdown, summary_table};
