//! The training loop on any [`Environment`]: episodes, warm-up, one update per step,
//! per-episode log (JSON lines), progress bar, checkpoints and resume.
//!
//! Randomness: network initialization draws from the stream `(seed, INIT)`; episode `e`
//! (0-based) draws everything — the environment's reset, warm-up actions, exploration
//! noise, batch indices and update noise — from its own stream `(seed, e)`. A checkpoint
//! between episodes therefore holds the complete RNG state in two integers, and a
//! resumed run continues bit for bit like an uninterrupted one (wall time aside).
//!
//! Learning rate: `ExpDecay { lr_start → lr_end over episodes − 1 }` at the episode
//! index, so episode 1 trains at 1e-3 and the last at 1e-4 (Table II).
//!
//! SAC-Lag: at the end of every episode that trained (no multiplier step while the whole
//! episode was warm-up), λ steps on the episode's mean per-step cost `c̄`; the log gains
//! the columns `constraint_cost` (`c̄`), `lambda` (after the step) and
//! `cost_critic_loss` (the episode's mean, `null` before the first update).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use crate::atomic::write_file as write_atomic;
use crate::nn::ExpDecay;

use super::agent::SacAgent;
use super::checkpoint::{load_state, save_state, TrainState};
use super::lagrangian::{COST_COLUMN, COST_CRITIC_LOSS_COLUMN, LAMBDA_COLUMN};
use super::nstep::NStepWindow;
use super::replay::{Batch, ReplayBuffer};
use super::{Environment, SacConfig, SacError};

/// File names inside `TrainConfig::out_dir`.
pub const CHECKPOINT_FILE: &str = "checkpoint.rl2";
pub const LOG_FILE: &str = "train.jsonl";

/// How long to train and where to write.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainConfig {
    /// Total episodes of the run (default 500); also the learning-rate horizon.
    pub episodes: usize,
    pub seed: u64,
    /// Checkpoint every this many episodes (0 = only at the end of the session).
    pub checkpoint_every: usize,
    /// Where `checkpoint.rl2` and `train.jsonl` go; `None` writes nothing.
    pub out_dir: Option<PathBuf>,
    /// Show a progress bar on stderr.
    pub progress: bool,
    /// An episode longer than this is truncated (guards environments that never end).
    pub max_episode_steps: usize,
    /// Stop this session after this many episodes (a checkpoint is written), leaving the
    /// rest of the run to [`resume`]; `None` runs to `episodes`.
    pub stop_after: Option<usize>,
    /// Run [`Environment::evaluate`] after every this many episodes and after the last
    /// (0 = never); its scores join that episode's log line.
    pub evaluate_every: usize,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            episodes: 500,
            seed: 1,
            checkpoint_every: 50,
            out_dir: None,
            progress: false,
            max_episode_steps: 100_000,
            stop_after: None,
            evaluate_every: 10,
        }
    }
}

/// One line of the training log.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeLog {
    /// 1-based.
    pub episode: usize,
    pub steps: usize,
    /// Σ of the step rewards (for the ADN: r').
    pub reward: f64,
    /// Ended by termination (else truncation).
    pub terminated: bool,
    /// The environment's `episode_summary` columns, its `evaluate` scores on
    /// evaluation episodes, and for SAC-Lag the `lagrangian::*_COLUMN`s.
    pub summary: Vec<(String, f64)>,
    /// Mean over this episode's updates (`None`: no update yet, warm-up).
    pub critic_loss: Option<f64>,
    pub actor_loss: Option<f64>,
    /// α at the end of the episode.
    pub alpha: f64,
    /// Learning rate of this episode.
    pub lr: f64,
    /// Critic updates so far (cumulative).
    pub updates: u64,
    /// Seconds since the start of the run (summed over resumed sessions).
    pub wall_s: f64,
}

impl EpisodeLog {
    /// One JSON object, keys in a fixed order (non-finite numbers become `null`).
    pub fn to_json_line(&self) -> String {
        fn num(x: f64) -> String {
            if x.is_finite() {
                format!("{x:?}")
            } else {
                "null".into()
            }
        }
        let opt = |x: Option<f64>| x.map_or("null".into(), num);
        let mut s = format!(
            "{{\"episode\":{},\"steps\":{},\"reward\":{},\"terminated\":{}",
            self.episode,
            self.steps,
            num(self.reward),
            self.terminated
        );
        for (k, v) in &self.summary {
            let _ = write!(s, ",{}:{}", serde_json::Value::from(k.as_str()), num(*v));
        }
        let _ = write!(
            s,
            ",\"critic_loss\":{},\"actor_loss\":{},\"alpha\":{},\"lr\":{},\"updates\":{},\"wall_s\":{}}}",
            opt(self.critic_loss),
            opt(self.actor_loss),
            num(self.alpha),
            num(self.lr),
            self.updates,
            num(self.wall_s)
        );
        s
    }
}

/// The `summary` column `key` of every episode of `log` (NaN where an episode lacks it).
pub fn log_column(log: &[EpisodeLog], key: &str) -> Vec<f64> {
    log.iter()
        .map(|e| {
            e.summary
                .iter()
                .find(|(k, _)| k == key)
                .map_or(f64::NAN, |(_, v)| *v)
        })
        .collect()
}

/// What a training run returns.
#[derive(Debug)]
pub struct TrainOutcome {
    pub agent: SacAgent,
    /// Every episode of the run so far (including sessions before a resume).
    pub log: Vec<EpisodeLog>,
    /// Mean episode reward over the last tenth of the episodes (at least one).
    pub converged_reward: f64,
}

/// The RNG of stream `stream` of a run seeded `seed` (independent streams).
fn stream_rng(seed: u64, stream: u64) -> StdRng {
    let mut s = [0u8; 32];
    s[..8].copy_from_slice(&seed.to_le_bytes());
    s[8..16].copy_from_slice(&stream.to_le_bytes());
    s[16..24].copy_from_slice(b"rl2-sac\0");
    StdRng::from_seed(s)
}

const INIT_STREAM: u64 = u64::MAX;
/// The behaviour-cloning phase's batches (`SacConfig::bc_pretrain_updates`).
const CLONING_STREAM: u64 = u64::MAX - 1;

/// The log column of the cloning phase's final squared error (on episode 1's line).
pub const CLONING_MSE_COLUMN: &str = "bc_pretrain_mse";

fn validate(cfg: &TrainConfig) -> Result<(), SacError> {
    if cfg.episodes == 0 || cfg.max_episode_steps == 0 || cfg.stop_after == Some(0) {
        return Err(SacError::Config(
            "TrainConfig: episodes, max_episode_steps and stop_after must be at least 1".into(),
        ));
    }
    Ok(())
}

/// Train a new agent on `env` for `cfg.episodes` episodes (or `cfg.stop_after`).
pub fn train<E: Environment>(
    env: &mut E,
    sac: &SacConfig,
    cfg: &TrainConfig,
) -> Result<TrainOutcome, SacError> {
    validate(cfg)?;
    let (o, a) = (env.observation_dim(), env.action_dim());
    let agent = SacAgent::new(o, a, sac, &mut stream_rng(cfg.seed, INIT_STREAM))?;
    let state = TrainState {
        agent,
        replay: ReplayBuffer::new(sac.replay_capacity, o, a),
        seed: cfg.seed,
        episodes_done: 0,
        total_steps: 0,
        planned_episodes: cfg.episodes,
        wall_s: 0.0,
        log: Vec::new(),
    };
    run(env, state, cfg)
}

/// Continue the run saved in `checkpoint` up to `cfg.episodes` (same seed required).
pub fn resume<E: Environment>(
    env: &mut E,
    checkpoint: &Path,
    cfg: &TrainConfig,
) -> Result<TrainOutcome, SacError> {
    validate(cfg)?;
    let mut st = load_state(checkpoint)?;
    let at = checkpoint.display();
    if st.seed != cfg.seed {
        return Err(SacError::Mismatch(format!(
            "{at} was trained with seed {}, not {}",
            st.seed, cfg.seed
        )));
    }
    if (env.observation_dim(), env.action_dim()) != (st.agent.obs_dim, st.agent.action_dim) {
        return Err(SacError::Mismatch(format!(
            "{at} is an agent for {} observations and {} actions; the environment has {} and {}",
            st.agent.obs_dim,
            st.agent.action_dim,
            env.observation_dim(),
            env.action_dim()
        )));
    }
    if cfg.episodes < st.episodes_done {
        return Err(SacError::Mismatch(format!(
            "{at} has {} episodes done, more than the {} asked",
            st.episodes_done, cfg.episodes
        )));
    }
    st.planned_episodes = cfg.episodes;
    run(env, st, cfg)
}

fn progress_bar(cfg: &TrainConfig, done: usize) -> ProgressBar {
    if !cfg.progress {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(cfg.episodes as u64);
    let style = ProgressStyle::with_template("{elapsed_precise} [{bar:25}] ep {pos}/{len}  {msg}")
        .unwrap_or_else(|_| ProgressStyle::default_bar());
    pb.set_style(style.progress_chars("=> "));
    pb.set_position(done as u64);
    pb
}

fn write_log(dir: &Path, log: &[super::EpisodeLog]) -> Result<(), SacError> {
    let mut text = String::new();
    for e in log {
        text.push_str(&e.to_json_line());
        text.push('\n');
    }
    let path = dir.join(LOG_FILE);
    write_atomic(&path, text.as_bytes()).map_err(|source| SacError::Io { path, source })
}

fn run<E: Environment>(
    env: &mut E,
    mut st: TrainState,
    cfg: &TrainConfig,
) -> Result<TrainOutcome, SacError> {
    let sac = st.agent.config.clone();
    let (o, a) = (st.agent.obs_dim, st.agent.action_dim);
    if let Some(dir) = &cfg.out_dir {
        std::fs::create_dir_all(dir).map_err(|source| SacError::Io {
            path: dir.clone(),
            source,
        })?;
    }
    let schedule = ExpDecay {
        start: sac.lr_start,
        end: sac.lr_end,
        horizon: cfg.episodes - 1,
    };
    let end = cfg
        .stop_after
        .map_or(cfg.episodes, |k| (st.episodes_done + k).min(cfg.episodes));
    let pb = progress_bar(cfg, st.episodes_done);
    let (started, wall0) = (Instant::now(), st.wall_s);
    let (mut obs, mut next_obs, mut action) = (vec![0.0f32; o], vec![0.0f32; o], vec![0.0f32; a]);
    let mut batch = Batch::default();
    let mut saved_at = None;
    // Episodes from this index on never warm up (see `SacConfig::warmup_max_fraction`).
    let warmup_episode_cap = (sac.warmup_max_fraction * cfg.episodes as f64).ceil() as usize;
    let demos = if sac.demo_fraction > 0.0 {
        match env.demonstrations() {
            Some(d) if !d.is_empty() => Some(d),
            _ => {
                return Err(SacError::Config(
                    "SacConfig.demo_fraction: the configuration mixes demonstrations into \
                     every batch, but the environment has none (rl2 train, rl2 run and rl2 \
                     reproduce make them for such a preset; a library caller passes them \
                     in sac::adn::TaskOptions; or set demo_fraction to 0)"
                        .into(),
                ))
            }
        }
    } else {
        None
    };
    let demo_rows = (sac.demo_fraction * sac.batch_size as f64).round() as usize;
    // A new run clones first (a checkpoint is taken after an episode, so a resumed run
    // has done this already).
    let mut cloning_mse = None;
    if let (Some(d), 0, true) = (&demos, st.episodes_done, sac.bc_pretrain_updates > 0) {
        let n = sac.bc_pretrain_updates;
        pb.set_message(format!("cloning the demonstrations: 0/{n} actor steps"));
        let mut rng = stream_rng(st.seed, CLONING_STREAM);
        cloning_mse = Some(st.agent.clone_demonstrations(d, n, &mut rng, |k| {
            pb.set_message(format!("cloning the demonstrations: {k}/{n} actor steps"))
        }));
    }
    // Empty between episodes, so a checkpoint (taken between episodes) needs none of it.
    let mut window = NStepWindow::new(sac.n_step, sac.gamma);
    while st.episodes_done < end {
        let e = st.episodes_done;
        let mut rng = stream_rng(st.seed, e as u64);
        let lr = schedule.at(e);
        let episode_start = Instant::now();
        env.reset(&mut rng, &mut obs);
        let (mut reward, mut cost, mut steps) = (0.0, 0.0, 0usize);
        let (mut critic_sum, mut actor_sum, mut n_critic, mut n_actor) = (0.0, 0.0, 0u32, 0u32);
        let mut cost_critic_sum = 0.0;
        let terminated = loop {
            let warming = e < warmup_episode_cap;
            if warming && st.total_steps < sac.warmup_steps as u64 {
                action
                    .iter_mut()
                    .for_each(|x| *x = rng.random_range(-1.0..=1.0));
            } else {
                st.agent.act(&obs, &mut rng, &mut action);
            }
            // The transition stored is the one that happened: the corrected action.
            env.correct_action(&mut action);
            let out = env.step(&action, &mut next_obs);
            if !(out.reward.is_finite() && out.cost.is_finite()) {
                return Err(SacError::Mismatch(format!(
                    "the environment returned reward {} and cost {} at episode {}, step {}",
                    out.reward,
                    out.cost,
                    e + 1,
                    steps + 1
                )));
            }
            steps += 1;
            st.total_steps += 1;
            reward += out.reward;
            cost += out.cost;
            let episode_over = out.terminated || out.truncated || steps >= cfg.max_episode_steps;
            window.push(
                &mut st.replay,
                &obs,
                &action,
                out.reward,
                out.cost,
                &next_obs,
                out.terminated,
                episode_over,
            );
            let warmed = !warming || st.total_steps > sac.warmup_steps as u64;
            if warmed && st.replay.len() >= sac.batch_size {
                for _ in 0..sac.updates_per_step {
                    match &demos {
                        Some(d) => st.replay.sample_with_demos(
                            d,
                            &mut rng,
                            sac.batch_size,
                            demo_rows,
                            &mut batch,
                        ),
                        None => st.replay.sample(&mut rng, sac.batch_size, &mut batch),
                    }
                    let s = st.agent.update(&batch, &mut rng, lr);
                    critic_sum += s.critic_loss;
                    cost_critic_sum += s.cost_critic_loss.unwrap_or(0.0);
                    n_critic += 1;
                    if let Some(l) = s.actor_loss {
                        actor_sum += l;
                        n_actor += 1;
                    }
                }
            }
            std::mem::swap(&mut obs, &mut next_obs);
            if episode_over {
                break out.terminated;
            }
        };
        st.episodes_done += 1;
        st.wall_s = wall0 + started.elapsed().as_secs_f64();
        let mean = |s: f64, n: u32| (n > 0).then(|| s / n as f64);
        let mut summary: Vec<(String, f64)> = env
            .episode_summary()
            .into_iter()
            .map(|(k, v)| (k.to_string(), v))
            .collect();
        if st.agent.cost.is_some() {
            let mean_cost = cost / steps.max(1) as f64;
            if n_critic > 0 {
                st.agent.update_multiplier(mean_cost);
            }
            let lambda = st.agent.lambda().unwrap_or(f64::NAN);
            let cost_critic = mean(cost_critic_sum, n_critic).unwrap_or(f64::NAN);
            summary.extend([
                (COST_COLUMN.to_string(), mean_cost),
                (LAMBDA_COLUMN.to_string(), lambda),
                (COST_CRITIC_LOSS_COLUMN.to_string(), cost_critic),
            ]);
        }
        if let Some(mse) = cloning_mse.take() {
            summary.push((CLONING_MSE_COLUMN.to_string(), mse));
        }
        let every = cfg.evaluate_every;
        if every > 0 && (st.episodes_done.is_multiple_of(every) || st.episodes_done == cfg.episodes)
        {
            let agent = &st.agent;
            let scores = env.evaluate(&mut |o, a| agent.act_deterministic(o, a));
            summary.extend(scores.into_iter().map(|(k, v)| (k.to_string(), v)));
        }
        let entry = super::EpisodeLog {
            episode: st.episodes_done,
            steps,
            reward,
            terminated,
            summary,
            critic_loss: mean(critic_sum, n_critic),
            actor_loss: mean(actor_sum, n_actor),
            alpha: st.agent.alpha(),
            lr,
            updates: st.agent.updates,
            wall_s: st.wall_s,
        };
        let mut msg = format!("reward {:.3}", entry.reward);
        for (k, v) in entry.summary.iter().take(4) {
            let _ = write!(msg, " | {k} {v:.4}");
        }
        let _ = write!(
            msg,
            " | {:.0} steps/s",
            steps as f64 / episode_start.elapsed().as_secs_f64().max(1e-9)
        );
        pb.set_message(msg);
        pb.set_position(st.episodes_done as u64);
        st.log.push(entry);
        if let Some(dir) = &cfg.out_dir {
            write_log(dir, &st.log)?;
            let due =
                cfg.checkpoint_every > 0 && st.episodes_done.is_multiple_of(cfg.checkpoint_every);
            if due || st.episodes_done == end {
                save_state(&dir.join(CHECKPOINT_FILE), &st)?;
                saved_at = Some(st.episodes_done);
            }
        }
    }
    if let (Some(dir), None) = (&cfg.out_dir, saved_at) {
        // A session with nothing left to run still leaves its checkpoint in `out_dir`.
        save_state(&dir.join(CHECKPOINT_FILE), &st)?;
    }
    pb.finish();
    let tail = st.log.len().div_ceil(10).max(1).min(st.log.len());
    let converged_reward = if tail == 0 {
        f64::NAN
    } else {
        st.log[st.log.len() - tail..]
            .iter()
            .map(|e| e.reward)
            .sum::<f64>()
            / tail as f64
    };
    Ok(TrainOutcome {
        agent: st.agent,
        log: st.log,
        converged_reward,
    })
}
