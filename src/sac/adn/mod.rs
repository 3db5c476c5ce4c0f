//! SAC on the energy-management environment: the adapter from `env::AdnEnv` (f64,
//! physical) to the learner's `Environment` (f32) and the training and resume entry
//! points; the deterministic test of a trained agent on named days is `evaluate`.

mod demonstration;
mod evaluate;

pub use demonstration::Demonstration;
use evaluate::run_deterministic;
pub use evaluate::{check_agent, test_day, test_day_detail, validation_days, DayTest};

use std::path::Path;
use std::sync::Arc;

use rand::rngs::StdRng;

use crate::env::{
    ActionMap, AdnEnv, DayChoice, ObservationSet, SafetyPenalty, Scenario, Shield, ShieldSummary,
    StepState,
};

use super::reward_shaping::storage_potential_k;
use super::{
    Environment, Preset, ReplayBuffer, RewardShaping, SacError, StepOutcome, TrainConfig,
    TrainOutcome,
};

/// `AdnEnv` seen by the learner: training episodes are random training days with the
/// scenario's load noise; the reward is the final reward r' of eq. (24), transformed by
/// the [`RewardShaping`] (identity for the paper's preset). `evaluate` runs the test day.
/// Every step's constraint cost `c = VVR + BVR` goes with it; SAC-Lag
/// ([`AdnTask::for_preset`]) learns from the reward without the designed penalty.
pub struct AdnTask<'a> {
    env: &'a mut AdnEnv,
    shaping: RewardShaping,
    /// The learning reward subtracts the design's penalties (eq. 24); off for SAC-Lag,
    /// whose penalty is `λ c`: then it is `β_r r` (eq. 23), or on a failed power flow the
    /// scenario's failure value (which has no penalty term).
    penalised: bool,
    gamma: f64,
    /// The learner's n-step returns: the demonstrations are stored with the same n.
    n_step: usize,
    /// φ of the state before the next step (0 unless `storage_potential`).
    potential_k: f64,
    /// What the actor's components mean (the preset's `sac.action_map`).
    action_map: ActionMap,
    /// The learner's action, and the set-point action it maps to (eq. 22).
    raw: Vec<f64>,
    action: Vec<f64>,
    voltage_penalty_sum: f64,
    branch_penalty_sum: f64,
    reward_sum: f64,
    /// The safety layer of `rl2 train --shield` (see [`AdnTask::with_shield`]).
    shield: Option<Shield>,
    shield_summary: ShieldSummary,
    /// The days a demonstrator played ([`AdnTask::with_demonstrations`]).
    demonstrations: Arc<[Demonstration]>,
}

impl<'a> AdnTask<'a> {
    /// The task with the paper's plain reward r'.
    pub fn new(env: &'a mut AdnEnv) -> Self {
        Self::with_shaping(env, RewardShaping::default(), 0.99)
    }

    /// The task with a shaped learning reward; `gamma` is the learner's discount (the
    /// potential term is `γ φ' − φ`).
    pub fn with_shaping(env: &'a mut AdnEnv, shaping: RewardShaping, gamma: f64) -> Self {
        AdnTask {
            action_map: ActionMap::Setpoints,
            raw: vec![0.0; env.action_dim()],
            action: vec![0.0; env.action_dim()],
            env,
            shaping,
            penalised: true,
            gamma,
            n_step: 1,
            potential_k: 0.0,
            voltage_penalty_sum: 0.0,
            branch_penalty_sum: 0.0,
            reward_sum: 0.0,
            shield: None,
            shield_summary: ShieldSummary::default(),
            demonstrations: Arc::from(Vec::new()),
        }
    }

    /// Demonstrations for the learner: each day's set-points are played on that day
    /// (noise-free, as named days are) when the training starts, and the transitions,
    /// with this task's own reward, become [`Environment::demonstrations`].
    pub fn with_demonstrations(mut self, demonstrations: Arc<[Demonstration]>) -> Self {
        self.demonstrations = demonstrations;
        self
    }

    /// Safe exploration: every action, the random warm-up ones included, passes the
    /// shield before it is applied, and the replay buffer stores the corrected action
    /// with the transition it caused. The critic so learns Q of what the environment
    /// really did (storing the proposal would teach it that an unsafe action has the
    /// outcome of a safe one); the actor, whose proposals are corrected, learns to
    /// propose what the critic values, so its proposals drift towards the safe set
    /// where the correction is small. The test day of the evaluations runs shielded
    /// too.
    pub fn with_shield(mut self, shield: Shield) -> Self {
        self.shield = Some(shield);
        self
    }

    /// The task a training with `preset` learns on: its reward shaping and discount, and
    /// for SAC-Lag (`preset.sac.lagrangian`) no designed penalty in the reward.
    pub fn for_preset(env: &'a mut AdnEnv, preset: &Preset) -> Self {
        AdnTask {
            penalised: preset.sac.lagrangian.is_none(),
            n_step: preset.sac.n_step,
            action_map: preset.sac.action_map,
            ..Self::with_shaping(env, preset.reward.clone(), preset.sac.gamma)
        }
    }

    fn start(&mut self, day: DayChoice, rng: &mut StdRng, obs: &mut [f32]) {
        self.voltage_penalty_sum = 0.0;
        self.branch_penalty_sum = 0.0;
        self.reward_sum = 0.0;
        self.shield_summary = ShieldSummary::default();
        let o = self.env.reset(day, rng);
        copy_obs(o, obs);
        self.potential_k = self.potential_now();
    }

    fn potential_now(&self) -> f64 {
        if self.shaping.storage_potential {
            storage_potential_k(self.env)
        } else {
            0.0
        }
    }
    pub fn env(&self) -> &AdnEnv {
        self.env
    }
}

fn copy_obs(src: &[f64], dst: &mut [f32]) {
    for (d, s) in dst.iter_mut().zip(src) {
        *d = *s as f32;
    }
}

impl Environment for AdnTask<'_> {
    fn observation_dim(&self) -> usize {
        self.env.observation_dim()
    }
    fn action_dim(&self) -> usize {
        self.env.action_dim()
    }
    fn reset(&mut self, rng: &mut StdRng, obs: &mut [f32]) {
        self.start(DayChoice::Training, rng, obs);
    }
    fn correct_action(&mut self, action: &mut [f32]) {
        let Some(shield) = self.shield.as_mut() else {
            return;
        };
        for (a, x) in self.raw.iter_mut().zip(action.iter()) {
            *a = f64::from(*x);
        }
        self.env
            .setpoint_action(self.action_map, &self.raw, &mut self.action);
        let d = shield.apply(&StepState::of(self.env), &mut self.action);
        if d.intervened {
            self.env
                .learner_action(self.action_map, &self.action, &mut self.raw);
            for (x, a) in action.iter_mut().zip(&self.raw) {
                *x = *a as f32;
            }
        }
        self.shield_summary.record(&d);
    }
    fn step(&mut self, action: &[f32], next_obs: &mut [f32]) -> StepOutcome {
        for (a, x) in self.raw.iter_mut().zip(action) {
            *a = f64::from(*x);
        }
        self.env
            .setpoint_action(self.action_map, &self.raw, &mut self.action);
        let beta_r = self.env.scenario().beta_r;
        let r = self.env.step(&self.action);
        let sh = &self.shaping;
        let mut learn = if self.penalised || r.pf_failed {
            r.final_reward
        } else {
            beta_r * r.reward
        };
        if sh.exogenous_baseline {
            learn += r.exogenous_cost_k;
        }
        let day_over = sh.day_end_terminal && r.truncated;
        let (terminated, truncated) = (r.terminated || day_over, r.truncated && !day_over);
        self.voltage_penalty_sum += r.voltage_penalty;
        self.branch_penalty_sum += r.branch_penalty;
        self.reward_sum += r.reward;
        let cost = r.constraint_cost;
        copy_obs(self.env.observation(), next_obs);
        if sh.storage_potential {
            let next = self.potential_now();
            learn += self.gamma * next - self.potential_k;
            self.potential_k = next;
        }
        StepOutcome {
            reward: self.shaping.scale * learn,
            cost,
            terminated,
            truncated,
        }
    }
    fn episode_summary(&self) -> Vec<(&'static str, f64)> {
        let m = self.env.day_metrics();
        let mut columns = vec![
            ("cost_k", m.cost_k),
            ("reward_r", self.reward_sum),
            ("voltage_penalty", self.voltage_penalty_sum),
            ("branch_penalty", self.branch_penalty_sum),
            ("vvr", m.vvr_mean),
            ("bvr", m.bvr_mean),
            ("voltage_violations", f64::from(m.voltage_violations)),
            ("branch_violations", f64::from(m.branch_violations)),
            ("pf_failures", f64::from(m.pf_failures)),
        ];
        if self.shield.is_some() {
            columns.push((
                "shield_interventions",
                self.shield_summary.interventions as f64,
            ));
            columns.push((
                "shield_unsafe_steps",
                self.shield_summary.unsafe_steps as f64,
            ));
        }
        columns
    }
    fn evaluate(&mut self, policy: &mut dyn FnMut(&[f32], &mut [f32])) -> Vec<(&'static str, f64)> {
        let day = self.env.scenario().test_day();
        let map = self.action_map;
        let t = run_deterministic(self.env, day, map, false, self.shield.as_mut(), policy);
        vec![
            ("test_cost_k", t.metrics.cost_k),
            ("test_vvr", t.metrics.vvr_mean),
            (
                "test_voltage_violations",
                f64::from(t.metrics.voltage_violations),
            ),
        ]
    }
    fn demonstrations(&mut self) -> Option<ReplayBuffer> {
        if self.demonstrations.is_empty() {
            return None;
        }
        let demos = Arc::clone(&self.demonstrations);
        Some(demonstration::play(self, &demos))
    }
}

/// The environment an agent acts on: the scenario with the observation set whose length
/// is the agent's (the sets differ in length), so checkpoints of either set load.
pub fn env_for_agent<A: super::DeterministicActor + ?Sized>(
    scenario: Arc<Scenario>,
    penalty: Arc<dyn SafetyPenalty>,
    agent: &A,
) -> Result<AdnEnv, SacError> {
    let set = ObservationSet::ALL
        .into_iter()
        .find(|&s| AdnEnv::observation_dim_of(&scenario, s) == agent.obs_dim())
        .unwrap_or_default();
    let env = AdnEnv::with_observation(scenario, penalty, set)
        .map_err(|e| SacError::Mismatch(e.to_string()))?;
    check_agent(agent, &env)?;
    Ok(env)
}

/// `env` for `preset`: an error when its observation set is not the preset's.
fn check_preset(env: &AdnEnv, preset: &Preset) -> Result<(), SacError> {
    preset.validate()?;
    if env.observation_set() != preset.observation {
        return Err(SacError::Mismatch(format!(
            "the preset `{}` observes `{}`, the environment `{}` (build it with \
             AdnEnv::with_observation)",
            preset.name,
            preset.observation.name(),
            env.observation_set().name()
        )));
    }
    Ok(())
}

/// What a training adds to the plain task: the shield of safe exploration and the
/// demonstrations (both off by default).
#[derive(Default)]
pub struct TaskOptions {
    /// Every action passes the shield first (see [`AdnTask::with_shield`]).
    pub shield: Option<Shield>,
    /// Played into the demonstration buffer (see [`AdnTask::with_demonstrations`]);
    /// used where the preset's `demo_fraction` is above 0.
    pub demonstrations: Option<Arc<[Demonstration]>>,
}

/// Trains SAC on `env` (its scenario and penalty design, eq. 24) with `preset`'s
/// hyperparameters and reward shaping; `env` must have the preset's observation set.
pub fn train(
    env: &mut AdnEnv,
    preset: &Preset,
    cfg: &TrainConfig,
) -> Result<TrainOutcome, SacError> {
    train_with(env, preset, cfg, TaskOptions::default())
}

/// [`train`] with a shield and demonstrations ([`TaskOptions`]).
pub fn train_with(
    env: &mut AdnEnv,
    preset: &Preset,
    cfg: &TrainConfig,
    options: TaskOptions,
) -> Result<TrainOutcome, SacError> {
    let mut task = task_for(env, preset, options)?;
    super::train(&mut task, &preset.sac, cfg)
}

/// The learner's view of `env` under `preset`, with `options`.
fn task_for<'a>(
    env: &'a mut AdnEnv,
    preset: &Preset,
    options: TaskOptions,
) -> Result<AdnTask<'a>, SacError> {
    check_preset(env, preset)?;
    let mut task = AdnTask::for_preset(env, preset);
    if let Some(shield) = options.shield {
        task = task.with_shield(shield);
    }
    if let Some(demos) = options.demonstrations {
        task = task.with_demonstrations(demos);
    }
    Ok(task)
}

/// Continues the training run saved in `checkpoint` on `env` up to `cfg.episodes`
/// (same seed; see [`super::resume`]). `env` must carry the same scenario and penalty
/// design as the interrupted run for the continuation to be the same.
/// `preset` must be the one the run started with (its reward shaping is not in the
/// checkpoint; the SAC hyperparameters are, and those of the checkpoint are used).
pub fn resume(
    env: &mut AdnEnv,
    preset: &Preset,
    checkpoint: &Path,
    cfg: &TrainConfig,
) -> Result<TrainOutcome, SacError> {
    resume_with(env, preset, checkpoint, cfg, TaskOptions::default())
}

/// [`resume`] of a [`train_with`] run (pass the same options: the demonstrations are
/// played again, not kept in the checkpoint).
pub fn resume_with(
    env: &mut AdnEnv,
    preset: &Preset,
    checkpoint: &Path,
    cfg: &TrainConfig,
    options: TaskOptions,
) -> Result<TrainOutcome, SacError> {
    let mut task = task_for(env, preset, options)?;
    super::resume(&mut task, checkpoint, cfg)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::NoPenalty;
    use rand::SeedableRng;

    fn scenario() -> Arc<Scenario> {
        Arc::new(Scenario::load(Path::new("cases/ieee33")).unwrap())
    }

    /// The shaped reward is `scale · (r' + b + γ φ' − φ)` step by step, and the day's
    /// last step is terminal; checked against a second, plain environment on the same
    /// training day and actions.
    #[test]
    fn shaped_reward_is_the_documented_sum() {
        let s = scenario();
        let shaping = RewardShaping {
            scale: 3.0,
            exogenous_baseline: true,
            storage_potential: true,
            day_end_terminal: true,
        };
        let gamma = 0.9;
        let mut env = AdnEnv::new(s.clone(), Arc::new(NoPenalty)).unwrap();
        let mut plain = AdnEnv::new(s.clone(), Arc::new(NoPenalty)).unwrap();
        let mut task = AdnTask::with_shaping(&mut env, shaping, gamma);
        let mut obs = vec![0f32; task.observation_dim()];
        task.reset(&mut StdRng::seed_from_u64(5), &mut obs);
        plain.reset(DayChoice::Training, &mut StdRng::seed_from_u64(5));
        let mut next = obs.clone();
        let (mut shaped_sum, mut potential_sum) = (0.0, 0.0);
        for t in 0..s.steps {
            // Charge in the first half of the day, discharge after: SOC moves both ways.
            let bess = if t < 48 { -1.0 } else { 1.0 };
            let action = [0.3f32, -0.2, 0.0, 0.1, bess, bess, 0.2, -0.4];
            let phi = storage_potential_k(&plain);
            let r = plain.step(&action.map(f64::from)).clone();
            let phi_next = storage_potential_k(&plain);
            let out = task.step(&action, &mut next);
            let want = 3.0 * (r.final_reward + r.exogenous_cost_k + gamma * phi_next - phi);
            assert!(
                (out.reward - want).abs() < 1e-9,
                "step {t}: {} vs {want}",
                out.reward
            );
            assert_eq!(out.terminated, t + 1 == s.steps);
            assert!(!out.truncated);
            shaped_sum += out.reward;
            potential_sum += gamma * phi_next - phi;
        }
        assert_eq!(storage_potential_k(&plain), 0.0);
        assert!(
            potential_sum.abs() > 0.1,
            "the potential term did something"
        );
        assert!(shaped_sum.is_finite());
    }

    #[test]
    fn identity_shaping_is_the_papers_reward() {
        let s = scenario();
        let mut env = AdnEnv::new(s.clone(), Arc::new(NoPenalty)).unwrap();
        let mut plain = AdnEnv::new(s.clone(), Arc::new(NoPenalty)).unwrap();
        let mut task = AdnTask::new(&mut env);
        let mut obs = vec![0f32; task.observation_dim()];
        task.reset(&mut StdRng::seed_from_u64(1), &mut obs);
        plain.reset(DayChoice::Training, &mut StdRng::seed_from_u64(1));
        for t in 0..s.steps {
            let out = task.step(&[0.5; 8], &mut obs);
            let r = plain.step(&[0.5; 8]);
            assert_eq!(out.reward, r.final_reward);
            assert_eq!((out.terminated, out.truncated), (false, t + 1 == s.steps));
        }
    }
}
