//! One SAC update, top to bottom in paper order: TD targets (eq. 27) → critic losses and
//! steps (eqs. 26, 30) → soft target update (eq. 31) → every `policy_update_every`
//! updates the actor loss and step (eqs. 28, 29) and, with automatic α, the temperature
//! step. (The target update comes before the actor step because nothing of the actor
//! step reads the targets: the order changes no number.)
//!
//! # Parallelism: two shards of the batch
//!
//! The batch is cut into two shards of rows (`[0, ⌈B/2⌉)` and the rest). Each shard
//! computes, on its own tapes, its TD targets and both critics' loss gradients, and on
//! actor steps the actor's; every loss is summed over the shard's rows and divided by the
//! *whole* batch size, so the two shards' gradients add up to the gradient of the batch
//! mean. The optimizer steps then split by network: critic `i`'s Adam (on shard 0's
//! gradient plus shard 1's, always in that order) and target `i`'s soft update run on
//! thread `i`. With `SacConfig::parallel` the shards (and the two critics' steps) run on
//! two threads (`std::thread::scope`), otherwise one after the other on one; threads
//! never share mutable state and every sum has a fixed order, so both give bit-identical
//! results. All GEMMs stay single-threaded (see `nn::matrix`).
//!
//! Why shards rather than one critic per thread: the actor's forward and backward
//! passes, a third of the work, then split in two as well. `cargo bench --bench sac`:
//! 94 updates/s with one critic per thread, 162 with the shards.

use rand::rngs::StdRng;
use rand::Rng;
use rand_distr::StandardNormal;

use crate::nn::{Adam, Matrix, MlpWork, ParamId, ParamSliceMut, ParamStore, Tape};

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

/// One shard of the batch: its rows, noise, tapes and buffers (reused across updates).
#[derive(Debug, Default)]
pub(crate) struct Shard {
    /// The shard's rows of the batch.
    pub(crate) batch: Batch,
    /// `ξ` of the next actions `a'` (TD target) and of the actor step's `ã`.
    pub(crate) next_noise: Matrix,
    pub(crate) actor_noise: Matrix,
    /// Critic `i`'s loss gradient; reused for `∂Q_i/∂ã` in the actor step (the critic
    /// gradients are spent by then).
    pub(crate) critic_tapes: [Tape; 2],
    pub(crate) actor_tape: Tape,
    work: MlpWork,
    next_action: Matrix,
    next_log_prob: Matrix,
    next_obs_action: Matrix,
    /// `Q'_i(s', a')` in the TD target, `Q_i(s, ã)` in the actor step.
    q: [Matrix; 2],
    dq_da: [Matrix; 2],
    ones: Matrix,
    pub(crate) y: Matrix,
    /// `G = −[picked] ∂Q_i/∂ã / B` of the actor step.
    pull: Matrix,
    /// `log π(ã|s)` of the actor step.
    pub(crate) log_prob: Matrix,
    critic_loss: [f32; 2],
}

impl Shard {
    fn rows(&self) -> usize {
        self.batch.obs.rows()
    }

    /// Shard 1 of a one-row batch: it takes no part (its tapes are never read).
    fn is_empty(&self) -> bool {
        self.rows() == 0
    }

    /// Copy rows `rows` of `batch`.
    fn load(&mut self, batch: &Batch, rows: std::ops::Range<usize>) {
        let b = &mut self.batch;
        b.obs.copy_rows_from(&batch.obs, rows.clone());
        b.action.copy_rows_from(&batch.action, rows.clone());
        b.reward.copy_rows_from(&batch.reward, rows.clone());
        b.next_obs.copy_rows_from(&batch.next_obs, rows.clone());
        b.done.copy_rows_from(&batch.done, rows);
    }

    /// Eq. (27), then eq. (26) for both critics with their gradients on `critic_tapes`.
    #[allow(clippy::too_many_arguments)]
    fn critic_pass(
        &mut self,
        store: &ParamStore,
        actor: &Actor,
        critics: &[Critic; 2],
        targets: &[Critic; 2],
        gamma: f32,
        alpha: f32,
        batch_size: usize,
    ) {
        self.critic_loss = [0.0; 2];
        if self.is_empty() {
            return;
        }
        td_targets(self, store, actor, targets, gamma, alpha);
        let tapes = self.critic_tapes.iter_mut().zip(&mut self.critic_loss);
        for ((tape, loss), critic) in tapes.zip(critics) {
            *loss = critic_loss(tape, store, critic, &self.batch, &self.y, batch_size);
        }
    }
}

/// The shards and what the update needs besides them: reused across updates.
#[derive(Debug, Default)]
pub(crate) struct UpdateWork {
    pub(crate) shards: [Shard; 2],
    alpha_tape: Tape,
    /// `log π(ã|s)` of the whole batch (the α step).
    log_prob: Matrix,
}

fn fill_normal(m: &mut Matrix, rows: usize, cols: usize, rng: &mut StdRng) {
    m.resize(rows, cols);
    m.as_mut_slice()
        .iter_mut()
        .for_each(|x| *x = rng.sample(StandardNormal));
}

/// Run `f0` and `f1`, on two threads of rayon's pool when `parallel` (a fork-join on
/// persistent threads: no spawn per call), else one after the other here.
fn both<A: Send, B: Send>(
    parallel: bool,
    f0: impl FnOnce() -> A + Send,
    f1: impl FnOnce() -> B + Send,
) -> (A, B) {
    if parallel {
        rayon::join(f0, f1)
    } else {
        let a = f0();
        (a, f1())
    }
}

/// `Σ_rows (Q_φ(s, a) − y)² / batch_size`: eq. (26) when `batch` is the whole batch, its
/// share of the batch mean when it is a shard. Recorded on `tape` with its backward pass.
pub(crate) fn critic_loss(
    tape: &mut Tape,
    store: &ParamStore,
    critic: &Critic,
    batch: &Batch,
    y: &Matrix,
    batch_size: usize,
) -> f32 {
    let mut g = tape.record(store);
    let s = g.input(&batch.obs);
    let a = g.input(&batch.action);
    let q = critic.q(&mut g, s, a, true);
    let yv = g.input(y);
    let d = g.sub(q, yv);
    let sq = g.square(d);
    let total = g.sum(sq);
    let loss = g.scale(total, 1.0 / batch_size as f32);
    g.backward(loss);
    g.scalar(loss)
}

/// `Q_i(s, ã)` with the critic frozen into `q`, and `∂Q_i/∂ã` row by row into `dq_da`
/// (seed 1 on every row: the rows of an MLP are independent, so row `r` of the
/// vector–Jacobian product is the gradient of `Q_i(s_r, ã_r)` alone).
#[allow(clippy::too_many_arguments)]
fn q_and_action_grad(
    tape: &mut Tape,
    store: &ParamStore,
    critic: &Critic,
    obs: &Matrix,
    action: &Matrix,
    ones: &Matrix,
    q: &mut Matrix,
    dq_da: &mut Matrix,
) {
    let mut g = tape.record(store);
    let s = g.input(obs);
    let a = g.input_with_grad(action);
    let qv = critic.q(&mut g, s, a, false);
    q.copy_from(g.value(qv));
    g.backward_with(qv, ones);
    match tape.grad(a) {
        Some(d) => dq_da.copy_from(d),
        None => dq_da.fill(0.0), // unreachable: a reaches q through the first layer
    }
}

/// This shard's part of `L(θ) = mean [α log π(ã|s) − min_i Q_φi(s, ã)]` (eq. 28, the
/// mean over the whole batch of `batch_size` rows), `ã` from `shard.actor_noise`, the
/// critics frozen; gradients end on `shard.actor_tape`, `log π(ã|s)` in
/// `shard.log_prob`.
///
/// Split over three tapes: the actor tape records `ã` and `log π`; each critic tape
/// computes `Q_i` and `∂Q_i/∂ã`; the min picks, row by row, the critic whose gradient
/// counts (ties to critic 1, as in `Graph::min`), giving the constant
/// `G = ∂L/∂ã|_Q = −[picked] ∂Q_i/∂ã / B`. The actor tape then back-propagates
/// `Σ α log π / B + Σ ã ⊙ G`, whose gradient in θ is exactly this shard's share of
/// `∂L/∂θ`.
pub(crate) fn actor_loss(
    shard: &mut Shard,
    store: &ParamStore,
    actor: &Actor,
    critics: &[Critic; 2],
    alpha: f32,
    batch_size: usize,
) -> f32 {
    let Shard {
        batch,
        actor_tape,
        critic_tapes,
        actor_noise,
        q,
        dq_da,
        ones,
        pull,
        log_prob,
        ..
    } = shard;
    let obs = &batch.obs;
    let rows = obs.rows();
    if rows == 0 {
        log_prob.resize(0, 1);
        return 0.0;
    }
    let mut g = actor_tape.record(store);
    let s = g.input(obs);
    let (a, lp) = actor.sample(&mut g, s, actor_noise, true);
    ones.resize(rows, 1);
    ones.fill(1.0);
    for i in 0..2 {
        let (tape, q, d) = (&mut critic_tapes[i], &mut q[i], &mut dq_da[i]);
        q_and_action_grad(tape, store, &critics[i], obs, g.value(a), ones, q, d);
    }
    let (_, cols) = g.value(a).shape();
    pull.resize(rows, cols);
    let (q0, q1) = (q[0].as_slice(), q[1].as_slice());
    let mut min_q_sum = 0.0f64;
    let scale = -1.0 / batch_size as f32;
    for r in 0..rows {
        let pick = if q0[r] <= q1[r] { 0 } else { 1 };
        min_q_sum += q0[r].min(q1[r]) as f64;
        let src = dq_da[pick].row(r);
        pull.row_mut(r)
            .iter_mut()
            .zip(src)
            .for_each(|(d, &v)| *d = scale * v);
    }
    let gq = g.input(pull);
    let pulled = g.mul(a, gq);
    let pulled = g.sum(pulled);
    let entropy = g.scale(lp, alpha);
    let entropy = g.sum(entropy);
    let entropy = g.scale(entropy, 1.0 / batch_size as f32);
    let surrogate = g.add(entropy, pulled);
    g.backward(surrogate);
    log_prob.copy_from(g.value(lp));
    (g.scalar(entropy) as f64 - min_q_sum / batch_size as f64) as f32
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

/// `y = r' + γ (1 − d) [min_i Q_φ'i(s', a') − α log π(a'|s')]` (eq. 27) into
/// `shard.y`, `a'` from `shard.next_noise`.
pub(crate) fn td_targets(
    shard: &mut Shard,
    store: &ParamStore,
    actor: &Actor,
    targets: &[Critic; 2],
    gamma: f32,
    alpha: f32,
) {
    let w = shard;
    let batch = &w.batch;
    actor.sample_batch(
        store,
        &batch.next_obs,
        &w.next_noise,
        &mut w.work,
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
    for (q, t) in w.q.iter_mut().zip(targets) {
        q.copy_from(t.q_batch(store, &w.next_obs_action, &mut w.work));
    }
    w.y.resize(rows, 1);
    let (q0, q1) = (w.q[0].as_slice(), w.q[1].as_slice());
    for i in 0..rows {
        let soft_v = q0[i].min(q1[i]) - alpha * w.next_log_prob.as_slice()[i];
        let not_done = 1.0 - batch.done.as_slice()[i];
        w.y.as_mut_slice()[i] = batch.reward.as_slice()[i] + gamma * not_done * soft_v;
    }
}

/// The gradient of `p` on each shard's tape (`None` for no tape: an empty shard).
fn shard_grads(tapes: [Option<&Tape>; 2], p: ParamId) -> [Option<&Matrix>; 2] {
    tapes.map(|t| t.and_then(|t| t.param_grad(p)))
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
        let w = &mut **work;
        let split = rows.div_ceil(2);
        let [s0, s1] = &mut w.shards;
        s0.load(batch, 0..split);
        s1.load(batch, split..rows);
        let parallel = config.parallel && !s1.is_empty();
        // Noise in a fixed order: next actions, then (on actor steps) current actions,
        // shard 0's rows first (the order of one B × A fill).
        for s in [&mut *s0, &mut *s1] {
            let n = s.rows();
            fill_normal(&mut s.next_noise, n, *action_dim, rng);
        }
        if actor_step {
            for s in [&mut *s0, &mut *s1] {
                let n = s.rows();
                fill_normal(&mut s.actor_noise, n, *action_dim, rng);
            }
        }

        // Eqs. (27), (26), per shard.
        let (gamma, st) = (config.gamma as f32, &*store);
        let (a, c, t) = (&*actor, &*critics, &*targets);
        both(
            parallel,
            || s0.critic_pass(st, a, c, t, gamma, alpha, rows),
            || s1.critic_pass(st, a, c, t, gamma, alpha, rows),
        );
        let critic_loss = (0..2)
            .map(|i| s0.critic_loss[i] as f64 + s1.critic_loss[i] as f64)
            .sum();
        let s1_part = !s1.is_empty();

        // Eqs. (30), (31), per critic: Adam on the shards' summed gradient, then the
        // target's soft update.
        let tau = config.tau as f32;
        let [c0, c1, t0, t1] = store.split_mut([
            critics[0].params(),
            critics[1].params(),
            targets[0].params(),
            targets[1].params(),
        ]);
        let (s0, s1) = (&*s0, &*s1);
        let [o0, o1] = critic_opts;
        let step =
            |opt: &mut Adam, mut c: ParamSliceMut<'_>, mut t: ParamSliceMut<'_>, i: usize| {
                let tapes = [
                    Some(&s0.critic_tapes[i]),
                    s1_part.then_some(&s1.critic_tapes[i]),
                ];
                opt.step_sharded(c.reborrow(), lr, |p| shard_grads(tapes, p));
                t.soft_update_from(&c, tau);
            };
        both(parallel, || step(o0, c0, t0, 0), || step(o1, c1, t1, 1));

        // Eqs. (28), (29): the delayed actor step (and α), against the updated critics.
        let (mut actor_l, mut alpha_l) = (None, None);
        if actor_step {
            let [s0, s1] = &mut w.shards;
            let (st, a, c) = (&*store, &*actor, &*critics);
            let (l0, l1) = both(
                parallel,
                || actor_loss(s0, st, a, c, alpha, rows),
                || actor_loss(s1, st, a, c, alpha, rows),
            );
            let tapes = [Some(&s0.actor_tape), s1_part.then_some(&s1.actor_tape)];
            let [a_params] = store.split_mut([actor.params()]);
            actor_opt.step_sharded(a_params, lr, |p| shard_grads(tapes, p));
            actor_l = Some(l0 as f64 + l1 as f64);
            if config.auto_alpha {
                w.log_prob.resize(rows, 1);
                let (lp0, lp1) = w.log_prob.as_mut_slice().split_at_mut(split);
                lp0.copy_from_slice(s0.log_prob.as_slice());
                lp1.copy_from_slice(s1.log_prob.as_slice());
                let h = config.target_entropy_for(*action_dim) as f32;
                let l = alpha_loss(&mut w.alpha_tape, store, *log_alpha, &w.log_prob, h);
                alpha_opt.step(store, &w.alpha_tape, lr);
                alpha_l = Some(l as f64);
            }
        }

        *updates += 1;
        UpdateStats {
            critic_loss,
            actor_loss: actor_l,
            alpha_loss: alpha_l,
            alpha: alpha as f64,
        }
    }
}

#[cfg(test)]
#[path = "gradcheck.rs"]
mod gradcheck;
