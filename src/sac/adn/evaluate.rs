//! A trained agent's deterministic test on named days (the typical day, the validation
//! days), optionally behind the safety shield: what `rl2 test`, the RL2 rounds and the
//! campaign's jobs report.

use rand::rngs::StdRng;

use crate::env::{
    ActionMap, AdnEnv, Day, DayChoice, DayMetrics, DaysSummary, Shield, ShieldSummary, StepState,
    TraceRow,
};

use super::super::{DeterministicActor, SacError};
use super::copy_obs;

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
    /// Every step of the day (the columns of `rl2 simulate --csv`); filled by
    /// [`test_day_detail`].
    pub trace: Vec<TraceRow>,
    /// What the shield did, on a shielded run.
    pub shield: Option<ShieldSummary>,
}

/// `Ok` when `agent` acts on `env`'s observations and actions.
pub fn check_agent<A: DeterministicActor + ?Sized>(
    agent: &A,
    env: &AdnEnv,
) -> Result<(), SacError> {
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
pub fn test_day_detail<A: DeterministicActor + ?Sized>(
    agent: &A,
    env: &mut AdnEnv,
    day: Day,
    shield: Option<&mut Shield>,
) -> Result<DayTest, SacError> {
    check_agent(agent, env)?;
    let map = agent.action_map();
    Ok(run_deterministic(
        env,
        day,
        map,
        true,
        shield,
        &mut |o, a| agent.act_deterministic(o, a),
    ))
}

/// `policy` (observation → action in [−1, 1], read under `map`) through `day`,
/// noise-free; the per-step trace only with `keep_trace` (the evaluations and validation
/// days need none).
pub(super) fn run_deterministic(
    env: &mut AdnEnv,
    day: Day,
    map: ActionMap,
    keep_trace: bool,
    mut shield: Option<&mut Shield>,
    policy: &mut dyn FnMut(&[f32], &mut [f32]),
) -> DayTest {
    let mut shield_summary = ShieldSummary::default();
    // A named day draws no noise: the generator is only there to satisfy `reset`.
    let mut rng = <StdRng as rand::SeedableRng>::seed_from_u64(0);
    let mut obs = vec![0f32; env.observation_dim()];
    let mut act32 = vec![0f32; env.action_dim()];
    let mut raw = vec![0f64; env.action_dim()];
    let mut act = vec![0f64; env.action_dim()];
    let (mut final_reward, mut reward, mut voltage_penalty, mut branch_penalty) =
        (0.0, 0.0, 0.0, 0.0);
    copy_obs(env.reset(DayChoice::Named(day), &mut rng), &mut obs);
    let mut trace = Vec::with_capacity(if keep_trace { env.scenario().steps } else { 0 });
    loop {
        policy(&obs, &mut act32);
        for (a, x) in raw.iter_mut().zip(&act32) {
            *a = f64::from(*x);
        }
        env.setpoint_action(map, &raw, &mut act);
        let decision = shield
            .as_deref_mut()
            .map(|shield| shield.apply(&StepState::of(env), &mut act));
        if let Some(d) = &decision {
            shield_summary.record(d);
        }
        env.step(&act);
        let r = env.last_result();
        if keep_trace {
            let mut row = TraceRow::from_step(r, env.scenario());
            row.shield = decision;
            trace.push(row);
        }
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
    DayTest {
        metrics: env.day_metrics(),
        final_reward,
        reward,
        voltage_penalty,
        branch_penalty,
        trace,
        shield: shield.is_some().then_some(shield_summary),
    }
}

/// Runs the deterministic policy (tanh of the mean) through `day` and returns the day's
/// metrics (an episode that ends early on a power-flow failure counts as such).
///
/// # Panics
/// If the agent was built for other observation or action sizes than `env`'s (use
/// [`check_agent`] or [`test_day_detail`] on agents read from files).
pub fn test_day<A: DeterministicActor + ?Sized>(
    agent: &A,
    env: &mut AdnEnv,
    day: Day,
) -> DayMetrics {
    if let Err(e) = check_agent(agent, env) {
        panic!("test_day: {e}");
    }
    let map = agent.action_map();
    run_deterministic(env, day, map, false, None, &mut |o, a| {
        agent.act_deterministic(o, a)
    })
    .metrics
}

/// The deterministic policy on every validation day of `env`'s scenario (behind
/// `shield` if given): the days' summary, and with a shield what it did over them.
pub fn validation_days<A: DeterministicActor + ?Sized>(
    agent: &A,
    env: &mut AdnEnv,
    mut shield: Option<&mut Shield>,
) -> Result<(DaysSummary, Option<ShieldSummary>), SacError> {
    check_agent(agent, env)?;
    let days = env.scenario().validation_days().to_vec();
    let mut total: Option<ShieldSummary> = shield.is_some().then(ShieldSummary::default);
    let mut metrics = Vec::with_capacity(days.len());
    let map = agent.action_map();
    for d in days {
        let t = run_deterministic(env, d, map, false, shield.as_deref_mut(), &mut |o, a| {
            agent.act_deterministic(o, a)
        });
        if let (Some(total), Some(s)) = (total.as_mut(), &t.shield) {
            total.add(s);
        }
        metrics.push(t.metrics);
    }
    Ok((DaysSummary::of(&metrics), total))
}
