//! One SAC update, top to bottom in paper order: TD targets (eq. 27) → critic losses and
//! steps (eqs. 26, 30) → soft target update (eq. 31) → every `policy_update_every`
//! updates the actor loss and step (eqs. 28, 29) and, with automatic α, the temperature
//! step. (The target update comes before the actor step because nothing of the actor
//! step reads the targets: the order changes no number.) The losses are in `losses.rs`.
//!
//! SAC-Lag ([`lagrangian`](super::lagrangian)) is the same update with a second critic
//! pair: each shard also computes the cost targets and the cost critics' gradients, the
//! thread of critic `i` also steps cost critic `i` and its target, and the actor loss
//! gains `λ max_i Q_ψi`. λ itself steps once per episode, in the training loop.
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
use super::lagrangian::CostHead;
use super::losses::{
    actor_loss, alpha_loss, cost_targets, critic_loss, td_targets, BehaviourCloning, PullWork,
};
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
    /// SAC-Lag: `L(ψ1) + L(ψ2)`, both cost critics.
    pub cost_critic_loss: Option<f64>,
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
    /// gradients are spent by then). The same for the cost critics (SAC-Lag).
    pub(crate) critic_tapes: [Tape; 2],
    pub(crate) cost_tapes: [Tape; 2],
    pub(crate) actor_tape: Tape,
    pub(crate) work: MlpWork,
    pub(crate) next_action: Matrix,
    pub(crate) next_log_prob: Matrix,
    pub(crate) next_obs_action: Matrix,
    /// `Q'_i(s', a')` in the targets, `Q_i(s, ã)` and the pull `G` in the actor step.
    pub(crate) pull: PullWork,
    pub(crate) y: Matrix,
    /// SAC-Lag's cost targets `y_c`.
    pub(crate) y_cost: Matrix,
    /// `log π(ã|s)` of the actor step.
    pub(crate) log_prob: Matrix,
    critic_loss: [f32; 2],
    cost_loss: [f32; 2],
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
        b.cost.copy_rows_from(&batch.cost, rows.clone());
        b.next_obs.copy_rows_from(&batch.next_obs, rows.clone());
        b.done.copy_rows_from(&batch.done, rows.clone());
        if batch.horizon.rows() == batch.obs.rows() {
            b.horizon.copy_rows_from(&batch.horizon, rows.clone());
        } else {
            // A batch made by hand, without horizons: every transition is one step.
            b.horizon.resize(rows.len(), 1);
            b.horizon.fill(1.0);
        }
        if batch.demo.rows() == batch.obs.rows() {
            b.demo.copy_rows_from(&batch.demo, rows);
        } else {
            // A batch made by hand, without demonstration marks: none is one.
            b.demo.resize(rows.len(), 1);
            b.demo.fill(0.0);
        }
    }

    /// Eq. (27), then eq. (26) for both critics with their gradients on `critic_tapes`;
    /// with a cost head the same for the cost critics on `cost_tapes`.
    #[allow(clippy::too_many_arguments)]
    fn critic_pass(
        &mut self,
        store: &ParamStore,
        actor: &Actor,
        critics: &[Critic; 2],
        targets: &[Critic; 2],
        cost: Option<&CostHead>,
        gamma: f32,
        alpha: f32,
        batch_size: usize,
    ) {
        self.critic_loss = [0.0; 2];
        self.cost_loss = [0.0; 2];
        if self.is_empty() {
            return;
        }
        td_targets(self, store, actor, targets, gamma, alpha);
        let (b, y) = (&self.batch, &self.y);
        fit(
            &mut self.critic_tapes,
            &mut self.critic_loss,
            store,
            critics,
            b,
            y,
            batch_size,
        );
        if let Some(h) = cost {
            cost_targets(self, store, &h.targets, gamma);
            let (b, y) = (&self.batch, &self.y_cost);
            fit(
                &mut self.cost_tapes,
                &mut self.cost_loss,
                store,
                &h.critics,
                b,
                y,
                batch_size,
            );
        }
    }
}

/// Eq. (26) for each critic of `pair` against `y`, gradients on `tapes`.
fn fit(
    tapes: &mut [Tape; 2],
    losses: &mut [f32; 2],
    store: &ParamStore,
    pair: &[Critic; 2],
    batch: &Batch,
    y: &Matrix,
    batch_size: usize,
) {
    for ((tape, loss), critic) in tapes.iter_mut().zip(losses).zip(pair) {
        *loss = critic_loss(tape, store, critic, batch, y, batch_size);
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
pub(super) fn both<A: Send, B: Send>(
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

/// The gradient of `p` on each shard's tape (`None` for no tape: an empty shard).
pub(super) fn shard_grads(tapes: [Option<&Tape>; 2], p: ParamId) -> [Option<&Matrix>; 2] {
    tapes.map(|t| t.and_then(|t| t.param_grad(p)))
}

/// The reward or the cost critics' tapes of a shard.
type TapesOf = fn(&Shard) -> &[Tape; 2];

/// Eqs. (30), (31) for one critic: Adam on the shards' summed gradient (`tapes`), then
/// the target's soft update.
fn critic_step(
    opt: &mut Adam,
    mut critic: ParamSliceMut<'_>,
    mut target: ParamSliceMut<'_>,
    tapes: [Option<&Tape>; 2],
    lr: f64,
    tau: f32,
) {
    opt.step_sharded(critic.reborrow(), lr, |p| shard_grads(tapes, p));
    target.soft_update_from(&critic, tau);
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
            cost,
            policy_average,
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

        // Eqs. (27), (26), per shard (and the cost critics').
        let (gamma, st) = (config.gamma as f32, &*store);
        let (a, c, t, h) = (&*actor, &*critics, &*targets, cost.as_ref());
        both(
            parallel,
            || s0.critic_pass(st, a, c, t, h, gamma, alpha, rows),
            || s1.critic_pass(st, a, c, t, h, gamma, alpha, rows),
        );
        let sum2 = |l0: [f32; 2], l1: [f32; 2]| -> f64 {
            (0..2).map(|i| l0[i] as f64 + l1[i] as f64).sum()
        };
        let critic_loss = sum2(s0.critic_loss, s1.critic_loss);
        let cost_critic_loss = cost.is_some().then(|| sum2(s0.cost_loss, s1.cost_loss));
        let s1_part = !s1.is_empty();

        // Eqs. (30), (31), per critic on thread i: critic i (and cost critic i).
        let tau = config.tau as f32;
        let (s0, s1) = (&*s0, &*s1);
        let tapes = |pick: TapesOf, i: usize| [Some(&pick(s0)[i]), s1_part.then_some(&pick(s1)[i])];
        let (rt, ct): (TapesOf, TapesOf) = (|s| &s.critic_tapes, |s| &s.cost_tapes);
        let [o0, o1] = critic_opts;
        match cost {
            None => {
                let [c0, c1, t0, t1] = store.split_mut([
                    critics[0].params(),
                    critics[1].params(),
                    targets[0].params(),
                    targets[1].params(),
                ]);
                both(
                    parallel,
                    || critic_step(o0, c0, t0, tapes(rt, 0), lr, tau),
                    || critic_step(o1, c1, t1, tapes(rt, 1), lr, tau),
                );
            }
            Some(h) => {
                let [c0, c1, t0, t1, k0, k1, u0, u1] = store.split_mut([
                    critics[0].params(),
                    critics[1].params(),
                    targets[0].params(),
                    targets[1].params(),
                    h.critics[0].params(),
                    h.critics[1].params(),
                    h.targets[0].params(),
                    h.targets[1].params(),
                ]);
                let [p0, p1] = &mut h.opts;
                both(
                    parallel,
                    || {
                        critic_step(o0, c0, t0, tapes(rt, 0), lr, tau);
                        critic_step(p0, k0, u0, tapes(ct, 0), lr, tau);
                    },
                    || {
                        critic_step(o1, c1, t1, tapes(rt, 1), lr, tau);
                        critic_step(p1, k1, u1, tapes(ct, 1), lr, tau);
                    },
                );
            }
        }

        // Eqs. (28), (29): the delayed actor step (and α), against the updated critics.
        let (mut actor_l, mut alpha_l) = (None, None);
        if actor_step {
            let [s0, s1] = &mut w.shards;
            let (st, a, c) = (&*store, &*actor, &*critics);
            let pair = cost.as_ref().map(|h| (&h.critics, h.lambda(st) as f32));
            let bc = BehaviourCloning {
                weight: config.bc_weight as f32,
                on_mean: config.bc_on_mean,
            };
            let (l0, l1) = both(
                parallel,
                || actor_loss(s0, st, a, c, pair, alpha, bc, rows),
                || actor_loss(s1, st, a, c, pair, alpha, bc, rows),
            );
            let tapes = [Some(&s0.actor_tape), s1_part.then_some(&s1.actor_tape)];
            let [a_params] = store.split_mut([actor.params()]);
            actor_opt.step_sharded(a_params, lr, |p| shard_grads(tapes, p));
            if let Some(avg) = policy_average {
                store.soft_update(
                    avg.params(),
                    actor.params(),
                    config.policy_average_tau as f32,
                );
            }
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
            cost_critic_loss,
        }
    }
}

#[cfg(test)]
#[path = "gradcheck.rs"]
mod gradcheck;
