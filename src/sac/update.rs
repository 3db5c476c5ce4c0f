//! One SAC update, top to bottom in paper order: TD targets (eq. 27) → critic losses and
//! steps (eqs. 26, 30) → every `policy_update_every` updates the actor loss and step
//! (eqs. 28, 29) and, with automatic α, the temperature step → soft target update
//! (eq. 31).
//!
//! Parallelism: the two critics are independent in the target and in the critic step,
//! so with `SacConfig::parallel` each runs on its own thread (`std::thread::scope`) with
//! its own tape; all GEMMs stay single-threaded. Threads never share mutable state and
//! every reduction happens in a fixed order, so results are bit-identical either way.

use rand::rngs::StdRng;
use rand::Rng;
use rand_distr::StandardNormal;

use crate::nn::{Matrix, MlpWork, ParamId, ParamStore, Tape};

use super::actor::Actor;
use super::agent::SacAgent;
use super::critic::Critic;
use super::replay::Batch;

/// The losses of one update.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UpdateStats {
    /// `L(φ1) + L(φ2)` (eq. 26, both critics).
    pub critic_loss: f64,
    /// `L(θ)` (eq. 28), on updates with an actor step.
    pub actor_loss: Option<f64>,
    /// The temperature loss, with automatic α on actor steps.
    pub alpha_loss: Option<f64>,
    /// α used in this update.
    pub alpha: f64,
}

/// Per-critic scratch: a tape and the target's inference buffers.
#[derive(Debug, Default)]
pub(crate) struct CriticLane {
    tape: Tape,
    work: MlpWork,
    q_next: Matrix,
    /// The actor step: `Q_i(s, ã)`, a seed of ones, and `∂Q_i/∂ã` row by row.
    q_cur: Matrix,
    ones: Matrix,
    dq_da: Matrix,
}

/// Everything an update writes besides the agent's state: reused across updates.
#[derive(Debug, Default)]
pub(crate) struct UpdateWork {
    lanes: [CriticLane; 2],
    actor_tape: Tape,
    alpha_tape: Tape,
    actor_work: MlpWork,
    next_noise: Matrix,
    actor_noise: Matrix,
    next_action: Matrix,
    next_log_prob: Matrix,
    next_obs_action: Matrix,
    y: Matrix,
    log_prob: Matrix,
    dq_da: Matrix,
}

fn fill_normal(m: &mut Matrix, rows: usize, cols: usize, rng: &mut StdRng) {
    m.resize(rows, cols);
    m.as_mut_slice()
        .iter_mut()
        .for_each(|x| *x = rng.sample(StandardNormal));
}

/// Run `f0` here and `f1` on a second thread (or both here when `!parallel`).
fn both<A: Send, B: Send>(
    parallel: bool,
    f0: impl FnOnce() -> A + Send,
    f1: impl FnOnce() -> B + Send,
) -> (A, B) {
    if !parallel {
        let a = f0();
        return (a, f1());
    }
    std::thread::scope(|s| {
        let h = s.spawn(f1);
        let a = f0();
        (a, h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
    })
}

/// `L(φ) = mean (Q_φ(s, a) − y)²` (eq. 26), recorded on `tape` with its backward pass.
pub(crate) fn critic_loss(
    tape: &mut Tape,
    store: &ParamStore,
    critic: &Critic,
    batch: &Batch,
    y: &Matrix,
) -> f32 {
    let mut g = tape.record(store);
    let s = g.input(&batch.obs);
    let a = g.input(&batch.action);
    let q = critic.q(&mut g, s, a, true);
    let yv = g.input(y);
    let d = g.sub(q, yv);
    let sq = g.square(d);
    let loss = g.mean(sq);
    g.backward(loss);
    g.scalar(loss)
}

/// Lane `i` of the actor step: `Q_i(s, ã)` with the critic frozen, and `∂Q_i/∂ã`
/// row by row (seed 1 on every row: the rows of an MLP are independent, so row `r` of
/// the vector–Jacobian product is the gradient of `Q_i(s_r, ã_r)` alone).
fn lane_q_grad(
    lane: &mut CriticLane,
    store: &ParamStore,
    critic: &Critic,
    obs: &Matrix,
    action: &Matrix,
) {
    let mut g = lane.tape.record(store);
    let s = g.input(obs);
    let a = g.input_with_grad(action);
    let q = critic.q(&mut g, s, a, false);
    lane.q_cur.copy_from(g.value(q));
    lane.ones.resize(obs.rows(), 1);
    lane.ones.fill(1.0);
    g.backward_with(q, &lane.ones);
    match lane.tape.grad(a) {
        Some(d) => lane.dq_da.copy_from(d),
        None => lane.dq_da.fill(0.0), // unreachable: a reaches q through the first layer
    }
}

/// `L(θ) = mean [α log π(ã|s) − min_i Q_φi(s, ã)]` (eq. 28), `ã` from noise `ξ`, the
/// critics frozen, `ξ = work.actor_noise`; gradients end on `work.actor_tape`,
/// `log π(ã|s)` in `work.log_prob`.
///
/// Split over three tapes so that the critics run in parallel: the actor tape records
/// `ã` and `log π`; each critic lane computes `Q_i` and `∂Q_i/∂ã`; the min picks, row by
/// row, the lane whose gradient counts (ties to critic 1, as in `Graph::min`), giving the
/// constant `G = ∂L/∂ã|_Q = −[picked] ∂Q_i/∂ã / B`. The actor tape then back-propagates
/// `mean(α log π) + Σ ã ⊙ G`, whose gradient in θ is exactly `∂L/∂θ`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn actor_loss(
    work: &mut UpdateWork,
    store: &ParamStore,
    actor: &Actor,
    critics: &[Critic; 2],
    obs: &Matrix,
    alpha: f32,
    parallel: bool,
) -> f32 {
    let UpdateWork {
        actor_tape,
        lanes,
        log_prob,
        dq_da,
        actor_noise: noise,
        ..
    } = work;
    let mut g = actor_tape.record(store);
    let s = g.input(obs);
    let (a, lp) = actor.sample(&mut g, s, noise, true);
    {
        let a_val = g.value(a);
        let [l0, l1] = &mut *lanes;
        both(
            parallel,
            || lane_q_grad(l0, store, &critics[0], obs, a_val),
            || lane_q_grad(l1, store, &critics[1], obs, a_val),
        );
    }
    let (rows, cols) = g.value(a).shape();
    dq_da.resize(rows, cols);
    let (q0, q1) = (lanes[0].q_cur.as_slice(), lanes[1].q_cur.as_slice());
    let mut min_q_sum = 0.0f64;
    let scale = -1.0 / rows as f32;
    for r in 0..rows {
        let pick = if q0[r] <= q1[r] { 0 } else { 1 };
        min_q_sum += q0[r].min(q1[r]) as f64;
        let src = lanes[pick].dq_da.row(r);
        dq_da
            .row_mut(r)
            .iter_mut()
            .zip(src)
            .for_each(|(d, &v)| *d = scale * v);
    }
    let gq = g.input(dq_da);
    let pull = g.mul(a, gq);
    let pull = g.sum(pull);
    let entropy = g.scale(lp, alpha);
    let entropy = g.mean(entropy);
    let surrogate = g.add(entropy, pull);
    g.backward(surrogate);
    log_prob.copy_from(g.value(lp));
    (g.scalar(entropy) as f64 - min_q_sum / rows as f64) as f32
}

/// `L(α) = −mean α (log π + H̄)` with `α = exp(log α)` and `log π` a constant.
pub(crate) fn alpha_loss(
    tape: &mut Tape,
    store: &ParamStore,
    log_alpha: ParamId,
    log_prob: &Matrix,
    target_entropy: f32,
) -> f32 {
    let mut g = tape.record(store);
    let la = g.param(log_alpha, true);
    let alpha = g.exp(la);
    let lp = g.input_fn(log_prob.rows(), 1, |c| {
        c.iter_mut()
            .zip(log_prob.as_slice())
            .for_each(|(c, &l)| *c = l + target_entropy);
    });
    let m = g.mul_scalar_var(lp, alpha);
    let mean = g.mean(m);
    let loss = g.neg(mean);
    g.backward(loss);
    g.scalar(loss)
}

/// `y = r' + γ (1 − d) [min_i Q_φ'i(s', a') − α log π(a'|s')]` (eq. 27) into `y`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn td_targets(
    work: &mut UpdateWork,
    store: &ParamStore,
    actor: &Actor,
    targets: &[Critic; 2],
    batch: &Batch,
    gamma: f32,
    alpha: f32,
    parallel: bool,
) {
    let w = work;
    actor.sample_batch(
        store,
        &batch.next_obs,
        &w.next_noise,
        &mut w.actor_work,
        &mut w.next_action,
        &mut w.next_log_prob,
    );
    let (rows, o, a) = (
        batch.next_obs.rows(),
        batch.next_obs.cols(),
        w.next_action.cols(),
    );
    w.next_obs_action.resize(rows, o + a);
    for i in 0..rows {
        let row = w.next_obs_action.row_mut(i);
        row[..o].copy_from_slice(batch.next_obs.row(i));
        row[o..].copy_from_slice(w.next_action.row(i));
    }
    let sa = &w.next_obs_action;
    let [l0, l1] = &mut w.lanes;
    let run = |lane: &mut CriticLane, t: &Critic| {
        let q = t.q_batch(store, sa, &mut lane.work);
        lane.q_next.copy_from(q);
    };
    both(parallel, || run(l0, &targets[0]), || run(l1, &targets[1]));
    w.y.resize(rows, 1);
    let (q0, q1) = (w.lanes[0].q_next.as_slice(), w.lanes[1].q_next.as_slice());
    for i in 0..rows {
        let soft_v = q0[i].min(q1[i]) - alpha * w.next_log_prob.as_slice()[i];
        let not_done = 1.0 - batch.done.as_slice()[i];
        w.y.as_mut_slice()[i] = batch.reward.as_slice()[i] + gamma * not_done * soft_v;
    }
}

impl SacAgent {
    /// One update on `batch` at learning rate `lr` (noise from `rng`).
    pub fn update(&mut self, batch: &Batch, rng: &mut StdRng, lr: f64) -> UpdateStats {
        let SacAgent {
            config,
            store,
            actor,
            critics,
            targets,
            log_alpha,
            actor_opt,
            critic_opts,
            alpha_opt,
            updates,
            work,
            action_dim,
            ..
        } = self;
        let rows = batch.obs.rows();
        let alpha = if config.auto_alpha {
            store.value(*log_alpha).as_slice()[0].exp()
        } else {
            config.alpha as f32
        };
        let actor_step = *updates % config.policy_update_every as u64 == 0;
        // Noise in a fixed order: next actions, then (on actor steps) current actions.
        fill_normal(&mut work.next_noise, rows, *action_dim, rng);
        if actor_step {
            fill_normal(&mut work.actor_noise, rows, *action_dim, rng);
        }

        // Eq. (27): the TD targets, from the target critics.
        td_targets(
            work,
            store,
            actor,
            targets,
            batch,
            config.gamma as f32,
            alpha,
            config.parallel,
        );

        // Eqs. (26), (30): both critics, each on its own tape.
        let w = &mut **work;
        let (y, [l0, l1]) = (&w.y, &mut w.lanes);
        let st: &ParamStore = store;
        let (c0, c1) = (&critics[0], &critics[1]);
        let (loss0, loss1) = both(
            config.parallel,
            || critic_loss(&mut l0.tape, st, c0, batch, y),
            || critic_loss(&mut l1.tape, st, c1, batch, y),
        );
        critic_opts[0].step(store, &w.lanes[0].tape, lr);
        critic_opts[1].step(store, &w.lanes[1].tape, lr);

        // Eqs. (28), (29): the delayed actor step (and α), against the updated critics.
        let (mut actor_l, mut alpha_l) = (None, None);
        if actor_step {
            let l = actor_loss(w, store, actor, critics, &batch.obs, alpha, config.parallel);
            actor_opt.step(store, &w.actor_tape, lr);
            actor_l = Some(l as f64);
            if config.auto_alpha {
                let h = config.target_entropy_for(*action_dim) as f32;
                let l = alpha_loss(&mut w.alpha_tape, store, *log_alpha, &w.log_prob, h);
                alpha_opt.step(store, &w.alpha_tape, lr);
                alpha_l = Some(l as f64);
            }
        }

        // Eq. (31): soft target update.
        let tau = config.tau as f32;
        for i in 0..2 {
            store.soft_update(targets[i].params(), critics[i].params(), tau);
        }
        *updates += 1;
        UpdateStats {
            critic_loss: loss0 as f64 + loss1 as f64,
            actor_loss: actor_l,
            alpha_loss: alpha_l,
            alpha: alpha as f64,
        }
    }
}

#[cfg(test)]
#[path = "gradcheck.rs"]
mod gradcheck;
