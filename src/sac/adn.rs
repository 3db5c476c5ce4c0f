//! SAC on the energy-management environment: the adapter from `env::AdnEnv` (f64,
//! physical) to the learner's `Environment` (f32), the training and resume entry points
//! and the deterministic test on a named day.

use std::path::Path;

use rand::rngs::StdRng;

use crate::env::{AdnEnv, Day, DayChoice, DayMetrics};

use super::{Environment, SacAgent, SacConfig, SacError, StepOutcome, TrainConfig, TrainOutcome};

/// `AdnEnv` seen by the learner: training episodes are random training days with the
/// scenario's load noise; the reward is the final reward r' of eq. (24).
pub struct AdnTask<'a> {
    env: &'a mut AdnEnv,
    action: Vec<f64>,
    voltage_penalty_sum: f64,
    branch_penalty_sum: f64,
    reward_sum: f64,
}

impl<'a> AdnTask<'a> {
    pub fn new(env: &'a mut AdnEnv) -> Self {
        AdnTask {
            action: vec![0.0; env.action_dim()],
            env,
            voltage_penalty_sum: 0.0,
            branch_penalty_sum: 0.0,
            reward_sum: 0.0,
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
        self.voltage_penalty_sum = 0.0;
        self.branch_penalty_sum = 0.0;
        self.reward_sum = 0.0;
        let o = self.env.reset(DayChoice::Training, rng);
        copy_obs(o, obs);
    }
    fn step(&mut self, action: &[f32], next_obs: &mut [f32]) -> StepOutcome {
        for (a, x) in self.action.iter_mut().zip(action) {
            *a = f64::from(*x);
        }
        let r = self.env.step(&self.action);
        let outcome = StepOutcome {
            reward: r.final_reward,
            terminated: r.terminated,
            truncated: r.truncated,
        };
        self.voltage_penalty_sum += r.voltage_penalty;
        self.branch_penalty_sum += r.branch_penalty;
        self.reward_sum += r.reward;
        copy_obs(self.env.observation(), next_obs);
        outcome
    }
    fn episode_summary(&self) -> Vec<(&'static str, f64)> {
        let m = self.env.day_metrics();
        vec![
            ("cost_k", m.cost_k),
            ("reward_r", self.reward_sum),
            ("voltage_penalty", self.voltage_penalty_sum),
            ("branch_penalty", self.branch_penalty_sum),
            ("vvr", m.vvr_mean),
            ("bvr", m.bvr_mean),
            ("voltage_violations", f64::from(m.voltage_violations)),
            ("branch_violations", f64::from(m.branch_violations)),
            ("pf_failures", f64::from(m.pf_failures)),
        ]
    }
}

/// Trains SAC on `env` (its scenario and penalty design, eq. 24).
pub fn train(
    env: &mut AdnEnv,
    sac: &SacConfig,
    cfg: &TrainConfig,
) -> Result<TrainOutcome, SacError> {
    let mut task = AdnTask::new(env);
    super::train(&mut task, sac, cfg)
}

/// Continues the training run saved in `checkpoint` on `env` up to `cfg.episodes`
/// (same seed; see [`super::resume`]). `env` must carry the same scenario and penalty
/// design as the interrupted run for the continuation to be the same.
pub fn resume(
    env: &mut AdnEnv,
    checkpoint: &Path,
    cfg: &TrainConfig,
) -> Result<TrainOutcome, SacError> {
    let mut task = AdnTask::new(env);
    super::resume(&mut task, checkpoint, cfg)
}

/// A test day under the deterministic policy: the physical metrics and the day's sums of
/// the reward terms of eq. (24) (the only figures the penalty design changes).
#[derive(Clone, Debug, PartialEq)]
pub struct DayTest {
    pub metrics: DayMetrics,
    /// Σ_t r' (eq. 24).
    pub final_reward: f64,
    /// Σ_t r = −cost (eq. 23).
    pub reward: f64,
    /// Σ_t Σ_i β_V C_V(V_i) / |N|.
    pub voltage_penalty: f64,
    /// Σ_t Σ_ij β_brch C_brch(S_ij) / |E|.
    pub branch_penalty: f64,
}

/// `Ok` when `agent` acts on `env`'s observations and actions.
pub fn check_agent(agent: &SacAgent, env: &AdnEnv) -> Result<(), SacError> {
    let want = (env.observation_dim(), env.action_dim());
    if (agent.obs_dim(), agent.action_dim()) == want {
        Ok(())
    } else {
        Err(SacError::Mismatch(format!(
            "the agent takes {} observations and gives {} actions; the scenario {} has {} and {}",
            agent.obs_dim(),
            agent.action_dim(),
            env.scenario().name,
            want.0,
            want.1
        )))
    }
}

/// Runs the deterministic policy (tanh of the mean) through `day`: the day's metrics and
/// reward sums (an episode that ends early on a power-flow failure counts as such).
pub fn test_day_detail(agent: &SacAgent, env: &mut AdnEnv, day: Day) -> Result<DayTest, SacError> {
    check_agent(agent, env)?;
    // A named day draws no noise: the generator is only there to satisfy `reset`.
    let mut rng = <StdRng as rand::SeedableRng>::seed_from_u64(0);
    let mut obs = vec![0f32; env.observation_dim()];
    let mut act32 = vec![0f32; env.action_dim()];
    let mut act = vec![0f64; env.action_dim()];
    let (mut final_reward, mut reward, mut voltage_penalty, mut branch_penalty) =
        (0.0, 0.0, 0.0, 0.0);
    copy_obs(env.reset(DayChoice::Named(day), &mut rng), &mut obs);
    loop {
        agent.act_deterministic(&obs, &mut act32);
        for (a, x) in act.iter_mut().zip(&act32) {
            *a = f64::from(*x);
        }
        let r = env.step(&act);
        final_reward += r.final_reward;
        reward += r.reward;
        voltage_penalty += r.voltage_penalty;
        branch_penalty += r.branch_penalty;
        let done = r.terminated || r.truncated;
        copy_obs(env.observation(), &mut obs);
        if done {
            break;
        }
    }
    Ok(DayTest {
        metrics: env.day_metrics(),
        final_reward,
        reward,
        voltage_penalty,
        branch_penalty,
    })
}

/// Runs the deterministic policy (tanh of the mean) through `day` and returns the day's
/// metrics (an episode that ends early on a power-flow failure counts as such).
///
/// # Panics
/// If the agent was built for other observation or action sizes than `env`'s (use
/// [`check_agent`] or [`test_day_detail`] on agents read from files).
pub fn test_day(agent: &SacAgent, env: &mut AdnEnv, day: Day) -> DayMetrics {
    match test_day_detail(agent, env, day) {
        Ok(t) => t.metrics,
        Err(e) => panic!("test_day: {e}"),
    }
}
