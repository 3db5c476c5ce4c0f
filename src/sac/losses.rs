//! The losses of one update on one shard of the batch (see `update.rs` for the shards):
//! TD targets (eq. 27) and the SAC-Lag cost targets, the critic loss (eq. 26, for reward
//! and cost critics alike), the actor loss (eq. 28, plus `λ Q_c` for SAC-Lag) and the
//! temperature loss. Each loss is summed over the shard's rows and divided by the whole
//! batch size.

use crate::nn::{Matrix, ParamId, ParamStore, Tape};

use super::actor::Actor;
use super::critic::Critic;
use super::replay::Batch;
use super::update::Shard;

/// Which member of a critic pair counts, row by row: the reward critics' min (clipped
/// double Q) or the cost critics' max (see `lagrangian.rs`). Ties go to critic 1, as in
/// `Graph::min`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Pick {
    Min,
    Max,
}

impl Pick {
    fn index(self, q0: f32, q1: f32) -> usize {
        let first = match self {
            Pick::Min => q0 <= q1,
            Pick::Max => q0 >= q1,
        };
        if first {
            0
        } else {
            1
        }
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

/// The buffers of the actor step's pull `G` (reused across updates).
#[derive(Debug, Default)]
pub(crate) struct PullWork {
    q: [Matrix; 2],
    dq_da: [Matrix; 2],
    ones: Matrix,
    /// `G = ∂L/∂ã` with the critics frozen.
    pull: Matrix,
    /// `∂L/∂ tanh μ(s)`: the behaviour-cloning term's pull when it acts on the mean.
    mean_pull: Matrix,
}

/// The actor loss's behaviour-cloning term `weight Σ_demo ‖x − a_demo‖² / B`, `x` the
/// sampled action `ã` (TD3+BC's deterministic actor has no other) or, with `on_mean`,
/// the deterministic action `tanh μ(s)` that the trained policy is tested with.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct BehaviourCloning {
    pub weight: f32,
    pub on_mean: bool,
}

/// Adds `scale · ∂Q_pick/∂ã` row by row to `w.pull`, `Q_pick` the member `pick` of the
/// frozen `pair` at `(s, ã)`, its gradients computed on `tapes`; returns `Σ_rows Q_pick`.
#[allow(clippy::too_many_arguments)]
fn pull_toward(
    tapes: &mut [Tape; 2],
    store: &ParamStore,
    pair: &[Critic; 2],
    pick: Pick,
    obs: &Matrix,
    action: &Matrix,
    w: &mut PullWork,
    scale: f32,
) -> f64 {
    for (i, tape) in tapes.iter_mut().enumerate() {
        let (q, d) = (&mut w.q[i], &mut w.dq_da[i]);
        q_and_action_grad(tape, store, &pair[i], obs, action, &w.ones, q, d);
    }
    let (q0, q1) = (w.q[0].as_slice(), w.q[1].as_slice());
    let mut picked_sum = 0.0f64;
    for r in 0..obs.rows() {
        let k = pick.index(q0[r], q1[r]);
        picked_sum += [q0[r], q1[r]][k] as f64;
        let src = w.dq_da[k].row(r);
        w.pull
            .row_mut(r)
            .iter_mut()
            .zip(src)
            .for_each(|(d, &v)| *d += scale * v);
    }
    picked_sum
}

/// This shard's part of `L(θ) = mean [α log π(ã|s) − min_i Q_φi(s, ã) + λ max_i
/// Q_ψi(s, ã)]` (eq. 28; the cost term only with `cost = Some((cost critics, λ))`), the
/// mean over the whole batch of `batch_size` rows, `ã` from `shard.actor_noise`, every
/// critic frozen; gradients end on `shard.actor_tape`, `log π(ã|s)` in `shard.log_prob`.
///
/// Split over several tapes: the actor tape records `ã` and `log π`; each critic's tape
/// computes `Q_i` and `∂Q_i/∂ã`; the min (max) picks, row by row, the critic whose
/// gradient counts, giving the constant `G = ∂L/∂ã|_Q = (−[picked] ∂Q_φi/∂ã + λ [picked]
/// ∂Q_ψi/∂ã) / B`. The actor tape then back-propagates `Σ α log π / B + Σ ã ⊙ G`, whose
/// gradient in θ is exactly this shard's share of `∂L/∂θ`.
///
/// With `bc.weight > 0` the loss gains the behaviour-cloning term `w Σ_demo ‖ã − a‖² / B`
/// over the batch's demonstration rows (`a` the demonstrator's action), as TD3+BC adds it
/// to the actor's loss; its gradient in `ã`, `2 w (ã − a) / B`, joins `G` on those rows.
/// With `bc.on_mean` the term is on `tanh μ(s)` instead, its gradient a second pull on
/// that node.
#[allow(clippy::too_many_arguments)]
pub(crate) fn actor_loss(
    shard: &mut Shard,
    store: &ParamStore,
    actor: &Actor,
    critics: &[Critic; 2],
    cost: Option<(&[Critic; 2], f32)>,
    alpha: f32,
    bc: BehaviourCloning,
    batch_size: usize,
) -> f32 {
    let Shard {
        batch,
        actor_tape,
        critic_tapes,
        cost_tapes,
        actor_noise,
        pull: w,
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
    let cloning = bc.weight > 0.0 && batch.demo.rows() == rows;
    let (a, lp, mean) = if cloning && bc.on_mean {
        let (a, lp, mean) = actor.sample_with_mean(&mut g, s, actor_noise, true);
        (a, lp, Some(mean))
    } else {
        let (a, lp) = actor.sample(&mut g, s, actor_noise, true);
        (a, lp, None)
    };
    w.ones.resize(rows, 1);
    w.ones.fill(1.0);
    let (_, cols) = g.value(a).shape();
    w.pull.resize(rows, cols);
    w.pull.fill(0.0);
    let b = batch_size as f32;
    let ac = g.value(a);
    let min_q_sum = pull_toward(
        critic_tapes,
        store,
        critics,
        Pick::Min,
        obs,
        ac,
        w,
        -1.0 / b,
    );
    let cost_sum = match cost {
        Some((pair, lambda)) => {
            lambda as f64 * pull_toward(cost_tapes, store, pair, Pick::Max, obs, ac, w, lambda / b)
        }
        None => 0.0,
    };
    let mut bc_sum = 0.0f64;
    if cloning {
        let coef = 2.0 * bc.weight / b;
        let (cloned, pull) = match mean {
            Some(m) => {
                w.mean_pull.resize(rows, cols);
                w.mean_pull.fill(0.0);
                (g.value(m), &mut w.mean_pull)
            }
            None => (ac, &mut w.pull),
        };
        for r in 0..rows {
            if batch.demo.as_slice()[r] <= 0.0 {
                continue;
            }
            let (x_row, shown) = (cloned.row(r), batch.action.row(r));
            for ((p, &x), &y) in pull.row_mut(r).iter_mut().zip(x_row).zip(shown) {
                let d = x - y;
                *p += coef * d;
                bc_sum += f64::from(d * d);
            }
        }
    }
    let gq = g.input(&w.pull);
    let pulled = g.mul(a, gq);
    let pulled = g.sum(pulled);
    let entropy = g.scale(lp, alpha);
    let entropy = g.sum(entropy);
    let entropy = g.scale(entropy, 1.0 / b);
    let mut surrogate = g.add(entropy, pulled);
    if let Some(m) = mean {
        let gm = g.input(&w.mean_pull);
        let cloned = g.mul(m, gm);
        let cloned = g.sum(cloned);
        surrogate = g.add(surrogate, cloned);
    }
    g.backward(surrogate);
    log_prob.copy_from(g.value(lp));
    let bc = f64::from(bc.weight) * bc_sum;
    (g.scalar(entropy) as f64 + (cost_sum - min_q_sum + bc) / batch_size as f64) as f32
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
/// `shard.y`, `a'` from `shard.next_noise` (kept in the shard for [`cost_targets`]).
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
    bootstrap(w, store, targets, Signal::Reward, gamma, alpha);
}

/// SAC-Lag's `y_c = c + γ (1 − d) max_i Q_ψ'i(s', a')` into `shard.y_cost`, with the
/// `a'` of the last [`td_targets`] on this shard.
pub(crate) fn cost_targets(
    shard: &mut Shard,
    store: &ParamStore,
    cost_targets: &[Critic; 2],
    gamma: f32,
) {
    bootstrap(shard, store, cost_targets, Signal::Cost, gamma, 0.0);
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Signal {
    Reward,
    Cost,
}

/// `y = x + γ^m (1 − d) [pick_i Q'_i(s', a') − α log π(a'|s')]` on `shard.next_obs_action`
/// (m the transition's steps, 1 but for n-step returns)
/// for the reward (`x = r'`, min, into `y`) or the cost (`x = c`, max, α = 0, into
/// `y_cost`).
fn bootstrap(
    w: &mut Shard,
    store: &ParamStore,
    targets: &[Critic; 2],
    signal: Signal,
    gamma: f32,
    alpha: f32,
) {
    for (q, t) in w.pull.q.iter_mut().zip(targets) {
        q.copy_from(t.q_batch(store, &w.next_obs_action, &mut w.work));
    }
    let (x, y, pick) = match signal {
        Signal::Reward => (&w.batch.reward, &mut w.y, Pick::Min),
        Signal::Cost => (&w.batch.cost, &mut w.y_cost, Pick::Max),
    };
    let rows = x.rows();
    y.resize(rows, 1);
    let (q0, q1) = (w.pull.q[0].as_slice(), w.pull.q[1].as_slice());
    for i in 0..rows {
        let q = [q0[i], q1[i]][pick.index(q0[i], q1[i])];
        let soft_v = q - alpha * w.next_log_prob.as_slice()[i];
        let not_done = 1.0 - w.batch.done.as_slice()[i];
        // γ^m for a transition of m steps (n-step returns); exactly γ for one step.
        // (A batch made by hand may have no horizons: one step each.)
        let m = w.batch.horizon.as_slice().get(i).copied().unwrap_or(1.0);
        let discount = if m == 1.0 {
            gamma
        } else {
            gamma.powi(m as i32)
        };
        y.as_mut_slice()[i] = x.as_slice()[i] + discount * not_done * soft_v;
    }
}
