//! Agent files and training checkpoints: one versioned binary format (the `nn::io`
//! container: magic `RL2-SAC\n`, version, sections, FNV-1a checksum).
//!
//! ```text
//! agent     SacConfig as JSON · obs_dim · action_dim · ParamStore (actor, critics,
//!           targets, log α) · Adam ×4 (actor, critic 1, critic 2, α) · update count
//!           · SAC-Lag only: Adam ×2 (cost critic 1, 2) · PID integral · PID last cost
//! training  u8 flag, then: seed · episodes done · environment steps · planned episodes
//!           · wall seconds · replay buffer · SAC-Lag only: replay costs · n-step only
//!           (`n_step` > 1): replay horizons · the episode log so far
//! ```
//!
//! The SAC-Lag sections are there exactly when the recorded configuration has
//! `lagrangian` (its tensors are then in the `ParamStore`, whose structure follows from
//! the configuration); plain SAC files are byte for byte what they were before SAC-Lag,
//! so no version change was needed. The same holds for the n-step horizons.
//!
//! The RNG state is `(seed, episodes done)`: every episode draws from its own stream
//! derived from the two (see `train.rs`), and checkpoints are taken between episodes.
//! [`SacAgent::load`] reads the agent from either kind of file.

use std::path::Path;

use crate::atomic::write_file as write_atomic;
use crate::nn::{Adam, BinReader, BinWriter, ParamStore};

use super::agent::SacAgent;
use super::replay::ReplayBuffer;
use super::train::EpisodeLog;
use super::{SacConfig, SacError};

const MAGIC: &[u8; 8] = b"RL2-SAC\n";
const VERSION: u32 = 1;
const WHAT: &str = "an rl2 SAC agent or checkpoint file";

/// Everything needed to continue a training run exactly.
#[derive(Debug)]
pub(crate) struct TrainState {
    pub agent: SacAgent,
    pub replay: ReplayBuffer,
    pub seed: u64,
    pub episodes_done: usize,
    pub total_steps: u64,
    pub planned_episodes: usize,
    pub wall_s: f64,
    pub log: Vec<EpisodeLog>,
}

fn write_agent(w: &mut BinWriter, a: &SacAgent) {
    // Serializing a plain struct of numbers and bools cannot fail.
    w.str(&serde_json::to_string(&a.config).unwrap_or_default());
    w.u64(a.obs_dim as u64);
    w.u64(a.action_dim as u64);
    a.store.write_to(w);
    for opt in [
        &a.actor_opt,
        &a.critic_opts[0],
        &a.critic_opts[1],
        &a.alpha_opt,
    ] {
        opt.write_to(w);
    }
    w.u64(a.updates);
    if let Some(h) = &a.cost {
        for opt in &h.opts {
            opt.write_to(w);
        }
        w.f64(h.pid.integral);
        w.f64(h.pid.prev_cost);
    }
}

/// An optimizer for exactly `want`'s parameters (`name` for the error).
fn read_adam(
    r: &mut BinReader,
    store: &ParamStore,
    want: &Adam,
    name: &str,
) -> Result<Adam, SacError> {
    let o = Adam::read_from(r, store)?;
    if o.params() != want.params() {
        return Err(r
            .corrupt(format!(
                "the {name} optimizer covers other parameters than the {name} network"
            ))
            .into());
    }
    Ok(o)
}

fn read_agent(r: &mut BinReader) -> Result<SacAgent, SacError> {
    let json = r.str("SAC configuration")?;
    let config: SacConfig =
        serde_json::from_str(&json).map_err(|e| r.corrupt(format!("SAC configuration: {e}")))?;
    config.validate().map_err(|e| r.corrupt(e.to_string()))?;
    let obs_dim = r.u64("observation dimension")? as usize;
    let action_dim = r.u64("action dimension")? as usize;
    if obs_dim > 1 << 20 || action_dim > 1 << 20 {
        return Err(r
            .corrupt(format!("dimensions {obs_dim} × {action_dim}"))
            .into());
    }
    let mut agent = SacAgent::skeleton(obs_dim, action_dim, &config)?;
    let store = ParamStore::read_from(r)?;
    check_same_structure(r, &agent.store, &store)?;
    agent.store = store;
    let store = &agent.store;
    agent.actor_opt = read_adam(r, store, &agent.actor_opt, "actor")?;
    agent.critic_opts = [
        read_adam(r, store, &agent.critic_opts[0], "critic 1")?,
        read_adam(r, store, &agent.critic_opts[1], "critic 2")?,
    ];
    agent.alpha_opt = read_adam(r, store, &agent.alpha_opt, "α")?;
    agent.updates = r.u64("update count")?;
    if let Some(h) = &mut agent.cost {
        let store = &agent.store;
        h.opts = [
            read_adam(r, store, &h.opts[0], "cost critic 1")?,
            read_adam(r, store, &h.opts[1], "cost critic 2")?,
        ];
        h.pid.integral = r.f64("PID integral")?;
        h.pid.prev_cost = r.f64("PID last cost")?;
    }
    Ok(agent)
}

fn check_same_structure(
    r: &BinReader,
    want: &ParamStore,
    got: &ParamStore,
) -> Result<(), SacError> {
    if want.len() != got.len() {
        return Err(r
            .corrupt(format!(
                "{} parameter tensors, the configuration implies {}",
                got.len(),
                want.len()
            ))
            .into());
    }
    for id in want.ids() {
        let (wn, gn) = (want.name(id), got.name(id));
        let (ws, gs) = (want.value(id).shape(), got.value(id).shape());
        if wn != gn || ws != gs {
            return Err(r
                .corrupt(format!(
                    "parameter {} is {gn} {}×{}, the configuration implies {wn} {}×{}",
                    id.index(),
                    gs.0,
                    gs.1,
                    ws.0,
                    ws.1
                ))
                .into());
        }
    }
    Ok(())
}

fn write_log(w: &mut BinWriter, log: &[EpisodeLog]) {
    let opt = |w: &mut BinWriter, v: Option<f64>| {
        w.u8(v.is_some() as u8);
        w.f64(v.unwrap_or(0.0));
    };
    w.u64(log.len() as u64);
    for e in log {
        w.u64(e.episode as u64);
        w.u64(e.steps as u64);
        w.f64(e.reward);
        w.u8(e.terminated as u8);
        opt(w, e.critic_loss);
        opt(w, e.actor_loss);
        w.f64(e.alpha);
        w.f64(e.lr);
        w.u64(e.updates);
        w.f64(e.wall_s);
        w.u32(e.summary.len() as u32);
        for (k, v) in &e.summary {
            w.str(k);
            w.f64(*v);
        }
    }
}

fn read_log(r: &mut BinReader) -> Result<Vec<EpisodeLog>, SacError> {
    fn opt(r: &mut BinReader, what: &str) -> Result<Option<f64>, SacError> {
        let some = r.u8(what)? != 0;
        let v = r.f64(what)?;
        Ok(some.then_some(v))
    }
    let n = r.u64("log length")?;
    let mut log = Vec::new();
    for _ in 0..n {
        let mut e = EpisodeLog {
            episode: r.u64("log episode")? as usize,
            steps: r.u64("log steps")? as usize,
            reward: r.f64("log reward")?,
            terminated: r.u8("log terminated")? != 0,
            critic_loss: opt(r, "log critic loss")?,
            actor_loss: opt(r, "log actor loss")?,
            alpha: r.f64("log alpha")?,
            lr: r.f64("log learning rate")?,
            updates: r.u64("log updates")?,
            wall_s: r.f64("log wall time")?,
            summary: Vec::new(),
        };
        for _ in 0..r.u32("log summary count")? {
            let k = r.str("log summary name")?;
            e.summary.push((k, r.f64("log summary value")?));
        }
        log.push(e);
    }
    Ok(log)
}

fn write_file(path: &Path, bytes: Vec<u8>) -> Result<(), SacError> {
    write_atomic(path, &bytes).map_err(|source| SacError::Io {
        path: path.into(),
        source,
    })
}

impl SacAgent {
    /// Save the agent (networks, targets, optimizers; no replay buffer).
    pub fn save(&self, path: &Path) -> Result<(), SacError> {
        let mut w = BinWriter::new(MAGIC, VERSION);
        write_agent(&mut w, self);
        w.u8(0);
        write_file(path, w.finish())
    }

    /// Load the agent from an agent file or a training checkpoint.
    pub fn load(path: &Path) -> Result<SacAgent, SacError> {
        let mut r = BinReader::open(path, MAGIC, WHAT, VERSION)?;
        read_agent(&mut r)
    }
}

pub(crate) fn save_state(path: &Path, st: &TrainState) -> Result<(), SacError> {
    let mut w = BinWriter::new(MAGIC, VERSION);
    write_agent(&mut w, &st.agent);
    w.u8(1);
    w.u64(st.seed);
    w.u64(st.episodes_done as u64);
    w.u64(st.total_steps);
    w.u64(st.planned_episodes as u64);
    w.f64(st.wall_s);
    st.replay.write_to(&mut w);
    if st.agent.cost.is_some() {
        st.replay.write_costs_to(&mut w);
    }
    if st.agent.config.n_step > 1 {
        st.replay.write_horizons_to(&mut w);
    }
    write_log(&mut w, &st.log);
    write_file(path, w.finish())
}

pub(crate) fn load_state(path: &Path) -> Result<TrainState, SacError> {
    let mut r = BinReader::open(path, MAGIC, WHAT, VERSION)?;
    let agent = read_agent(&mut r)?;
    if r.u8("training flag")? == 0 {
        return Err(SacError::Mismatch(format!(
            "{}: an agent file without training state (replay buffer, episode counter); resume needs a training checkpoint",
            path.display()
        )));
    }
    let seed = r.u64("seed")?;
    let episodes_done = r.u64("episodes done")? as usize;
    let total_steps = r.u64("environment steps")?;
    let planned_episodes = r.u64("planned episodes")? as usize;
    let wall_s = r.f64("wall time")?;
    let mut replay = ReplayBuffer::read_from(&mut r)?;
    if agent.cost.is_some() {
        replay.read_costs_from(&mut r)?;
    }
    if agent.config.n_step > 1 {
        replay.read_horizons_from(&mut r, agent.config.n_step)?;
    }
    let st = TrainState {
        agent,
        seed,
        episodes_done,
        total_steps,
        planned_episodes,
        wall_s,
        replay,
        log: read_log(&mut r)?,
    };
    r.expect_end()?;
    let rb = &st.replay;
    if (rb.obs_dim(), rb.action_dim()) != (st.agent.obs_dim, st.agent.action_dim) {
        return Err(r
            .corrupt("the replay buffer's dimensions differ from the agent's".into())
            .into());
    }
    if st.log.len() != st.episodes_done {
        return Err(r
            .corrupt(format!(
                "{} log entries for {} episodes",
                st.log.len(),
                st.episodes_done
            ))
            .into());
    }
    Ok(st)
}
