//! Soft actor-critic (Section III.C of the paper, eqs. 25–31; hyperparameters Table II),
//! on any [`Environment`].
//!
//! # The math
//!
//! Actor (eq. 25): an MLP maps `s` to `μ(s)` and a raw log-std `ρ(s)`;
//! `log σ = lo + ½(hi − lo)(tanh ρ + 1)` keeps it in `[lo, hi] = [−5, 2]` with a gradient
//! everywhere. The action is `a = tanh(u)`, `u = μ + σ ⊙ ξ`, `ξ ~ N(0, I)`, and
//!
//! ```text
//! log π(a|s) = Σ_j [ −½ ξ_j² − ½ log 2π − log σ_j − log(1 − tanh² u_j) ]
//! log(1 − tanh² u) = 2 (log 2 − u − softplus(−2u))      (exact, and stable for large |u|)
//! ```
//!
//! Critics (eqs. 26–27): twin networks `Q_φ1`, `Q_φ2` of `[s | a]` and their targets
//! `Q_φ'1`, `Q_φ'2`. For a batch `B` of `(s, a, r', s', d)`, with `a' ~ π(·|s')`,
//!
//! ```text
//! y = r' + γ (1 − d) [ min_i Q_φ'i(s', a') − α log π(a'|s') ]          (27)
//! L(φ_i) = 1/|B| Σ (Q_φi(s, a) − y)²                                    (26)
//! ```
//!
//! where `d = 1` only when the episode **terminated** (an absorbing state: no bootstrap);
//! an episode cut by a time limit (**truncated**) still bootstraps from `s'`.
//!
//! Actor loss (eq. 28), with `ã ~ π(·|s)` reparameterized and the critics frozen (their
//! weights get no gradient, but `∂Q/∂ã` flows back into the actor):
//! `L(θ) = 1/|B| Σ [ α log π(ã|s) − min_i Q_φi(s, ã) ]`.
//! Optional temperature loss (automatic α, off by default): with `α = exp(log α)`,
//! `L(α) = −1/|B| Σ α (log π(ã|s) + H̄)`, target entropy `H̄ = −|A|`.
//!
//! Gradient steps (eqs. 29–30) are Adam steps at a learning rate decayed exponentially
//! from 1e-3 to 1e-4 over the training run (per episode); the targets follow
//! `φ' ← τ φ + (1 − τ) φ'` with `τ = 5e-3` (eq. 31) after every critic update.
//!
//! One update, in paper order ([`SacAgent::update`]): targets `y` → both critic steps →
//! (every second update) actor step and α step → soft target update.
//!
//! With [`SacConfig::lagrangian`] the same update also fits a cost critic pair and adds
//! `λ Q_c` to the actor loss, and the training loop steps λ once per episode: the
//! SAC-Lagrangian of [`lagrangian`], sharing the networks, buffer and loop above.
//!
//! # Presets and the learning reward
//!
//! On the energy-management task a training is configured by a [`Preset`]: the
//! hyperparameters above, the [`RewardShaping`] of the learner's reward and the
//! observation set. `Preset::paper()` is Table II on the plain r' of eq. (24);
//! `Preset::rl2()`, the default, is the configuration the policy-quality study found best
//! (`results/study/README.md`); its choices and their measured effect are documented on
//! [`Preset::rl2`]. The shaping changes only what the learner is rewarded with (never
//! the ranking of policies); every test and table reports the physical cost.

mod actor;
pub mod adn;
mod agent;
mod checkpoint;
mod cloning;
mod critic;
mod ensemble;
pub mod lagrangian;
mod losses;
pub mod nstep;
mod preset;
mod replay;
pub mod reward_shaping;
mod train;
mod update;

use std::fmt;
use std::path::PathBuf;

use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};

use crate::env::ActionMap;
use crate::nn::{AdamConfig, NnError};

pub use actor::{squashed_gaussian, Actor};
pub use agent::SacAgent;
pub use critic::Critic;
pub use ensemble::{AgentEnsemble, DeterministicActor};
pub use lagrangian::{LagrangianConfig, MultiplierRule};
pub use preset::{Demonstrator, FarSteps, MpcDemonstrator, Preset, DEFAULT_KKT_REFINEMENT_ROUNDS};
pub use replay::{Batch, ReplayBuffer};
pub use reward_shaping::RewardShaping;
pub use train::{
    log_column, resume, train, EpisodeLog, TrainConfig, TrainOutcome, CHECKPOINT_FILE, LOG_FILE,
};
pub use update::UpdateStats;

/// What one environment step reports.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepOutcome {
    pub reward: f64,
    /// The constraint cost `c` of the step (SAC-Lagrangian, [`lagrangian`]); 0 for a
    /// task without a constraint.
    pub cost: f64,
    /// The episode reached an absorbing state: the target does not bootstrap.
    pub terminated: bool,
    /// The episode was cut (time limit): the target bootstraps from the next observation.
    pub truncated: bool,
}

/// A continuous-control task with actions in `[−1, 1]^action_dim`.
///
/// For resumed training to continue exactly like an uninterrupted run, an episode must
/// depend only on the `rng` given to `reset` and on the actions (no state carried over
/// from earlier episodes).
pub trait Environment {
    fn observation_dim(&self) -> usize;
    fn action_dim(&self) -> usize;
    /// Start an episode; write the first observation.
    fn reset(&mut self, rng: &mut StdRng, obs: &mut [f32]);
    /// A safety layer's chance to replace the action about to be applied (the ADN's
    /// shield); the trainer applies and stores the corrected action. Default: none.
    fn correct_action(&mut self, _action: &mut [f32]) {}
    /// Apply `action` (each component in `[−1, 1]`); write the next observation.
    fn step(&mut self, action: &[f32], next_obs: &mut [f32]) -> StepOutcome;
    /// Extra columns of the per-episode log and progress bar (cost, VVR, …), read at
    /// the end of each episode.
    fn episode_summary(&self) -> Vec<(&'static str, f64)> {
        Vec::new()
    }
    /// Scores of a policy (`policy(obs, action)`), logged every
    /// `TrainConfig::evaluate_every` episodes: for the ADN, the deterministic policy on
    /// the test day. May use the environment freely; the next episode resets it.
    fn evaluate(
        &mut self,
        _policy: &mut dyn FnMut(&[f32], &mut [f32]),
    ) -> Vec<(&'static str, f64)> {
        Vec::new()
    }
    /// Transitions of a demonstrator (for the ADN, the optimum of training days) that
    /// `SacConfig::demo_fraction` mixes into every batch; read once when a training
    /// starts or resumes, so they must come out the same each time. Default: none.
    fn demonstrations(&mut self) -> Option<ReplayBuffer> {
        None
    }
}

/// SAC hyperparameters. `Default` = the paper's Table II, plus the choices it leaves
/// open (documented per field).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SacConfig {
    /// Hidden layers of the actor and of each critic (Table II: 3).
    pub hidden_layers: usize,
    /// Units per hidden layer (Table II: 256), ReLU.
    pub hidden_units: usize,
    /// Replay buffer size (Table II: 1e4); the oldest transition is overwritten.
    pub replay_capacity: usize,
    /// Batch size (Table II: 256), sampled uniformly with replacement.
    pub batch_size: usize,
    /// Discount γ (Table II: 0.99).
    pub gamma: f64,
    /// Target update rate τ = λ_φ' (Table II: 5e-3).
    pub tau: f64,
    /// Learning rate of actor and critics at the first episode (Table II: 1e-3) …
    pub lr_start: f64,
    /// … decayed exponentially to this at the last episode (Table II: 1e-4).
    pub lr_end: f64,
    /// Entropy temperature α (Table II: 0.04); the initial value when tuned.
    pub alpha: f64,
    /// Tune α automatically toward `target_entropy` (off in the paper).
    pub auto_alpha: bool,
    /// Target entropy of automatic α; `None` = −|A|.
    pub target_entropy: Option<f64>,
    /// Critic updates per environment step (Table II, value update frequency: 1).
    pub updates_per_step: usize,
    /// One actor (and α) update every this many critic updates (Table II: 2).
    pub policy_update_every: usize,
    /// Environment steps with uniformly random actions and no updates at the start
    /// (not in the paper; 1000 ≈ ten 96-step days fills a tenth of the buffer).
    pub warmup_steps: usize,
    /// The warm-up ends after this fraction of the run's episodes at the latest (1 = no
    /// cap, the paper preset). Keeps a long warm-up from eating a short run: 5,000 steps
    /// are a tenth of a 500-episode run but all of `rl2 run --quick`'s 40 episodes.
    pub warmup_max_fraction: f64,
    /// Bounds of log σ (the usual SAC choice; not in the paper).
    pub log_std_min: f64,
    pub log_std_max: f64,
    /// Adam constants (β1 0.9, β2 0.999, ε 1e-8).
    pub adam: AdamConfig,
    /// Run the update's two batch shards on two threads (the GEMMs themselves stay
    /// single-threaded; see `update.rs`).
    /// Results are bit-identical either way.
    pub parallel: bool,
    /// SAC-Lagrangian: a constraint on the mean per-step cost, cost critics and a learned
    /// multiplier ([`lagrangian`]); `None` (the paper) is plain SAC.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lagrangian: Option<LagrangianConfig>,
    /// The share of every batch drawn from the environment's demonstrations
    /// ([`Environment::demonstrations`]), kept apart from the replay ring so they are
    /// never overwritten, as in DDPGfD; 0 (the paper) = none.
    #[serde(skip_serializing_if = "is_zero")]
    pub demo_fraction: f64,
    /// The weight of the actor's behaviour-cloning term `‖ã − a_demo‖²` on the batch's
    /// demonstration rows (TD3+BC's term, here beside SAC's loss); 0 = none.
    #[serde(skip_serializing_if = "is_zero")]
    pub bc_weight: f64,
    /// Clone the demonstrations into the deterministic action `tanh μ(s)`, the one the
    /// trained policy is tested with, rather than into the sampled `ã`; false = `ã`.
    #[serde(skip_serializing_if = "is_false")]
    pub bc_on_mean: bool,
    /// Actor steps of behaviour cloning alone on the demonstrations before the first
    /// episode ([`cloning`]: the deterministic action's squared error, the learning rate
    /// decayed from `lr_start` to `lr_end` over them); 0 = none. Needs `demo_fraction`
    /// above 0 (the demonstrations are the environment's).
    #[serde(default, skip_serializing_if = "is_zero_usize")]
    pub bc_pretrain_updates: usize,
    /// Act, when deterministic, with a Polyak average of the actor's weights (after each
    /// actor step `θ̄ ← (1 − τ̄) θ̄ + τ̄ θ`) rather than with the last weights; this is τ̄,
    /// 0 = off. The average smooths the step-to-step wobble of the weights that the
    /// test-day cost shows late in a run; exploration keeps the live actor.
    #[serde(skip_serializing_if = "is_zero")]
    pub policy_average_tau: f64,
    /// n of n-step returns ([`nstep`]): each stored transition sums the discounted
    /// rewards of up to n steps and bootstraps from the state n steps on with γⁿ (the
    /// demonstrations too, as in DQfD); 1 (the paper) = the one-step target of eq. (27).
    #[serde(skip_serializing_if = "is_one")]
    pub n_step: usize,
    /// What the actor's components mean on the ADN task ([`crate::env::balance`]):
    /// `setpoints` (the paper, eq. 22), `setpoints_exact` (the same with the bounds at
    /// |a| ≥ 0.95), `balance` (the swing DG's P relative to the point where the feeder
    /// buys nothing) or `balance_deadband`. Part of the agent: `rl2 test` acts with the map
    /// the agent was trained with.
    #[serde(skip_serializing_if = "ActionMap::is_setpoints")]
    pub action_map: ActionMap,
}

fn is_one(x: &usize) -> bool {
    *x == 1
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

fn is_zero_usize(x: &usize) -> bool {
    *x == 0
}

fn is_false(x: &bool) -> bool {
    !*x
}

impl Default for SacConfig {
    fn default() -> Self {
        SacConfig {
            hidden_layers: 3,
            hidden_units: 256,
            replay_capacity: 10_000,
            batch_size: 256,
            gamma: 0.99,
            tau: 5e-3,
            lr_start: 1e-3,
            lr_end: 1e-4,
            alpha: 0.04,
            auto_alpha: false,
            target_entropy: None,
            updates_per_step: 1,
            policy_update_every: 2,
            warmup_steps: 1000,
            warmup_max_fraction: 1.0,
            log_std_min: -5.0,
            log_std_max: 2.0,
            adam: AdamConfig::default(),
            parallel: true,
            lagrangian: None,
            demo_fraction: 0.0,
            bc_weight: 0.0,
            bc_on_mean: false,
            bc_pretrain_updates: 0,
            policy_average_tau: 0.0,
            n_step: 1,
            action_map: ActionMap::Setpoints,
        }
    }
}

impl SacConfig {
    /// Reject values that cannot train (with the field name).
    pub fn validate(&self) -> Result<(), SacError> {
        let bad =
            |field: &str, why: &str| Err(SacError::Config(format!("SacConfig.{field}: {why}")));
        if self.hidden_layers == 0 || self.hidden_units == 0 {
            return bad("hidden_layers/hidden_units", "must be at least 1");
        }
        if self.batch_size == 0 || self.replay_capacity < self.batch_size {
            return bad(
                "replay_capacity",
                "must be at least batch_size (and batch_size ≥ 1)",
            );
        }
        if !(0.0..=1.0).contains(&self.gamma) {
            return bad("gamma", "must be in [0, 1]");
        }
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return bad("tau", "must be in (0, 1]");
        }
        if !(self.lr_start > 0.0 && self.lr_end > 0.0) {
            return bad("lr_start/lr_end", "must be positive");
        }
        if !(self.alpha > 0.0 && self.alpha.is_finite()) {
            return bad("alpha", "must be positive");
        }
        if self.updates_per_step == 0 || self.policy_update_every == 0 {
            return bad("updates_per_step/policy_update_every", "must be at least 1");
        }
        if !(self.warmup_max_fraction > 0.0 && self.warmup_max_fraction <= 1.0) {
            return bad("warmup_max_fraction", "must be in (0, 1]");
        }
        if !(0.0..1.0).contains(&self.demo_fraction) {
            return bad("demo_fraction", "must be in [0, 1)");
        }
        if !(self.bc_weight >= 0.0 && self.bc_weight.is_finite()) {
            return bad("bc_weight", "must be 0 or positive");
        }
        if self.bc_pretrain_updates > 0 && self.demo_fraction <= 0.0 {
            return bad(
                "bc_pretrain_updates",
                "clones the demonstrations, so demo_fraction must be above 0",
            );
        }
        if !(0.0..=1.0).contains(&self.policy_average_tau) {
            return bad("policy_average_tau", "must be in [0, 1] (0 = off)");
        }
        if !(1..=nstep::MAX_N_STEP).contains(&self.n_step) {
            return bad(
                "n_step",
                &format!(
                    "must be in [1, {}] (1 = one-step targets)",
                    nstep::MAX_N_STEP
                ),
            );
        }
        if self.log_std_min.partial_cmp(&self.log_std_max) != Some(std::cmp::Ordering::Less) {
            return bad("log_std_min", "must be below log_std_max");
        }
        match &self.lagrangian {
            Some(l) => l.validate(),
            None => Ok(()),
        }
    }

    /// The target entropy of automatic α for `action_dim` actions.
    pub fn target_entropy_for(&self, action_dim: usize) -> f64 {
        self.target_entropy.unwrap_or(-(action_dim as f64))
    }
}

/// An error of the SAC layer.
#[derive(Debug)]
pub enum SacError {
    /// A configuration value that cannot work (names the field).
    Config(String),
    /// The environment, agent or checkpoint disagree (dimensions, seed, episodes).
    Mismatch(String),
    /// Reading or writing a checkpoint or parameter file.
    File(NnError),
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

impl fmt::Display for SacError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SacError::Config(m) | SacError::Mismatch(m) => f.write_str(m),
            SacError::File(e) => write!(f, "{e}"),
            SacError::Io { path, source } => write!(f, "{}: {source}", path.display()),
        }
    }
}

impl std::error::Error for SacError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            SacError::File(e) => Some(e),
            SacError::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

impl From<NnError> for SacError {
    fn from(e: NnError) -> Self {
        SacError::File(e)
    }
}
