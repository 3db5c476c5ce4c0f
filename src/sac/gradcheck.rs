//! Finite-difference checks of the SAC losses (critic, actor, α; SAC-Lag's cost critic
//! and the actor's `λ Q_c` term) and of the targets' handling of terminal transitions.
//! (The multiplier's gradient is checked in `lagrangian.rs`.)
//!
//! Small networks (2 × 8 ReLU), batch 5, f32, central differences with `h = 1e-3`.
//! ReLU and min kinks make single elements unreliable, so each parameter tensor is
//! compared as a whole: `‖g_fd − g_ad‖ ≤ 2e-2 · (‖g_fd‖ + ‖g_ad‖) + 1e-4`. A missing
//! term (say ∂Q/∂a in the actor loss, or a wrong sign) gives a relative error near 1.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

use super::*;
use crate::sac::losses::{
    actor_loss, alpha_loss, cost_targets, critic_loss, td_targets, BehaviourCloning,
};
use crate::sac::{LagrangianConfig, ReplayBuffer, SacConfig};

const H: f32 = 1e-3;

fn small_agent(auto_alpha: bool) -> (SacAgent, Batch, StdRng) {
    small_agent_with(auto_alpha, None)
}

/// SAC-Lag's small agent, λ = 0.8.
fn small_lag_agent() -> (SacAgent, Batch, StdRng) {
    let lag = LagrangianConfig {
        lambda_init: 0.8,
        ..LagrangianConfig::default()
    };
    small_agent_with(true, Some(lag))
}

fn small_agent_with(
    auto_alpha: bool,
    lagrangian: Option<LagrangianConfig>,
) -> (SacAgent, Batch, StdRng) {
    let cfg = SacConfig {
        hidden_layers: 2,
        hidden_units: 8,
        batch_size: 5,
        replay_capacity: 16,
        auto_alpha,
        lagrangian,
        ..SacConfig::default()
    };
    let mut rng = StdRng::seed_from_u64(11);
    let agent = SacAgent::new(3, 2, &cfg, &mut rng).unwrap();
    let mut buf = ReplayBuffer::new(16, 3, 2);
    for k in 0..16 {
        let o: Vec<f32> = (0..3).map(|_| rng.random_range(-1.0..1.0)).collect();
        let a: Vec<f32> = (0..2).map(|_| rng.random_range(-0.9..0.9)).collect();
        let n: Vec<f32> = (0..3).map(|_| rng.random_range(-1.0..1.0)).collect();
        buf.push(
            &o,
            &a,
            rng.random_range(-1.0..1.0),
            rng.random_range(0.0..0.5),
            &n,
            k % 5 == 0,
        );
    }
    let mut batch = Batch::default();
    buf.sample(&mut rng, 5, &mut batch);
    (agent, batch, rng)
}

fn normal(rows: usize, cols: usize, rng: &mut StdRng) -> Matrix {
    Matrix::from_fn(rows, cols, |_, _| rng.sample(StandardNormal))
}

/// Compare the tape's gradients of `ids` with central differences of `loss(store)`.
fn check(
    name: &str,
    store: &ParamStore,
    ids: &[ParamId],
    analytic: &Tape,
    mut loss: impl FnMut(&ParamStore) -> f32,
) {
    let mut probe = store.clone();
    for &p in ids {
        let ad = analytic
            .param_grad(p)
            .unwrap_or_else(|| panic!("{name}: no gradient for {}", store.name(p)));
        let (mut diff2, mut fd2, mut ad2) = (0.0f64, 0.0f64, 0.0f64);
        for e in 0..store.value(p).len() {
            let w0 = store.value(p).as_slice()[e];
            probe.value_mut(p).as_mut_slice()[e] = w0 + H;
            let up = loss(&probe) as f64;
            probe.value_mut(p).as_mut_slice()[e] = w0 - H;
            let down = loss(&probe) as f64;
            probe.value_mut(p).as_mut_slice()[e] = w0;
            let fd = (up - down) / (2.0 * H as f64);
            let a = ad.as_slice()[e] as f64;
            diff2 += (fd - a).powi(2);
            fd2 += fd * fd;
            ad2 += a * a;
        }
        let (diff, scale) = (diff2.sqrt(), fd2.sqrt() + ad2.sqrt());
        assert!(
            diff <= 2e-2 * scale + 1e-4,
            "{name}, {}: ‖fd − ad‖ = {diff:.3e}, ‖fd‖ + ‖ad‖ = {scale:.3e}",
            store.name(p)
        );
    }
}

#[test]
fn critic_loss_gradient_matches_finite_differences() {
    let (agent, batch, mut rng) = small_agent(false);
    let y = normal(5, 1, &mut rng);
    let mut tape = Tape::new();
    for critic in &agent.critics {
        critic_loss(&mut tape, &agent.store, critic, &batch, &y, 5);
        let mut fd_tape = Tape::new();
        check("critic loss", &agent.store, critic.params(), &tape, |s| {
            critic_loss(&mut fd_tape, s, critic, &batch, &y, 5)
        });
    }
}

/// A shard holding all of `batch`, with actor noise `noise`.
fn whole_batch_shard(batch: &Batch, noise: &Matrix) -> Shard {
    Shard {
        batch: batch.clone(),
        actor_noise: noise.clone(),
        ..Shard::default()
    }
}

#[test]
fn actor_loss_gradient_matches_finite_differences_and_freezes_the_critics() {
    let (agent, batch, mut rng) = small_lag_agent();
    let noise = normal(5, 2, &mut rng);
    let (a, c) = (&agent.actor, &agent.critics);
    let Some(h) = agent.cost.as_ref() else {
        panic!("a SAC-Lag agent has a cost head")
    };
    // α = 0: the loss is −min Q(s, ã) alone, so only ∂Q/∂a through the frozen critics
    // carries gradient to θ; α = 0.5: both terms of eq. (28); then SAC-Lag's + λ max Q_c.
    // Last, the behaviour-cloning term on two demonstration rows of five, on the sampled
    // action and on the deterministic one.
    let mut demo_batch = batch.clone();
    demo_batch.demo = Matrix::from_vec(5, 1, vec![1.0, 0.0, 0.0, 1.0, 0.0]);
    let none = BehaviourCloning::default();
    let sampled = BehaviourCloning {
        weight: 0.7,
        on_mean: false,
    };
    let on_mean = BehaviourCloning {
        on_mean: true,
        ..sampled
    };
    let cases = [
        (0.0, None, none, &batch),
        (0.5, None, none, &batch),
        (0.5, Some((&h.critics, 0.8f32)), none, &batch),
        (0.5, None, sampled, &demo_batch),
        (0.5, None, on_mean, &demo_batch),
    ];
    for (alpha, cost, bc, batch) in cases {
        let mut shard = whole_batch_shard(batch, &noise);
        let loss = actor_loss(&mut shard, &agent.store, a, c, cost, alpha, bc, 5);
        for tape in shard.critic_tapes.iter().chain(&shard.cost_tapes) {
            for critic in c.iter().chain(&h.critics) {
                for &p in critic.params() {
                    assert!(
                        tape.param_grad(p).is_none(),
                        "frozen critic parameter {} got a gradient",
                        agent.store.name(p)
                    );
                }
            }
        }
        let mut fd_shard = whole_batch_shard(batch, &noise);
        let mut fd = |s: &ParamStore| actor_loss(&mut fd_shard, s, a, c, cost, alpha, bc, 5);
        // The split loss equals the direct formula mean(α log π − min Q [+ λ max Q_c])
        // [+ bc Σ_demo ‖ã − a‖² / B].
        assert_eq!(loss, fd(&agent.store));
        let direct = direct_actor_loss(&agent.store, a, c, cost, batch, &noise, alpha, bc);
        assert!(
            (loss - direct).abs() < 1e-5,
            "split loss {loss} vs single-tape loss {direct}"
        );
        check(
            &format!(
                "actor loss, α = {alpha}, cost term {}, bc {bc:?}",
                cost.is_some()
            ),
            &agent.store,
            a.params(),
            &shard.actor_tape,
            fd,
        );
    }
}

/// Rows `rows` of `m`.
fn rows_of(m: &Matrix, rows: std::ops::Range<usize>) -> Matrix {
    let mut out = Matrix::default();
    out.copy_rows_from(m, rows);
    out
}

/// Rows `rows` of every field of `batch`.
fn batch_rows(batch: &Batch, rows: std::ops::Range<usize>) -> Batch {
    Batch {
        obs: rows_of(&batch.obs, rows.clone()),
        action: rows_of(&batch.action, rows.clone()),
        reward: rows_of(&batch.reward, rows.clone()),
        cost: rows_of(&batch.cost, rows.clone()),
        next_obs: rows_of(&batch.next_obs, rows.clone()),
        done: rows_of(&batch.done, rows.clone()),
        horizon: rows_of(&batch.horizon, rows.clone()),
        demo: rows_of(&batch.demo, rows),
    }
}

#[test]
fn two_shards_gradients_add_up_to_the_whole_batch_gradient() {
    // The 1/B scaling of the shard losses: a shard divided by its own size instead of
    // the batch's would give shard gradients summing to about twice the batch gradient.
    let (agent, batch, mut rng) = small_agent(false);
    let noise = normal(5, 2, &mut rng);
    let y = normal(5, 1, &mut rng);
    let (a, c) = (&agent.actor, &agent.critics);
    let assert_sum = |name: &str, ids: &[ParamId], whole: &Tape, parts: [&Tape; 2]| {
        for &p in ids {
            let w = whole.param_grad(p).unwrap();
            let (g0, g1) = (
                parts[0].param_grad(p).unwrap(),
                parts[1].param_grad(p).unwrap(),
            );
            for ((x, u), v) in w.as_slice().iter().zip(g0.as_slice()).zip(g1.as_slice()) {
                assert!(
                    (x - (u + v)).abs() <= 1e-5 * (1.0 + x.abs()),
                    "{name}, {}: whole {x} vs shards {u} + {v}",
                    agent.store.name(p)
                );
            }
        }
    };
    let (b0, b1) = (batch_rows(&batch, 0..3), batch_rows(&batch, 3..5));
    let (y0, y1) = (rows_of(&y, 0..3), rows_of(&y, 3..5));
    let (mut whole, mut t0, mut t1) = (Tape::new(), Tape::new(), Tape::new());
    let l = critic_loss(&mut whole, &agent.store, &c[0], &batch, &y, 5);
    let l0 = critic_loss(&mut t0, &agent.store, &c[0], &b0, &y0, 5);
    let l1 = critic_loss(&mut t1, &agent.store, &c[0], &b1, &y1, 5);
    assert!(
        (l - (l0 + l1)).abs() < 1e-5,
        "critic loss {l} vs {l0} + {l1}"
    );
    assert_sum("critic loss", c[0].params(), &whole, [&t0, &t1]);

    let mut all = whole_batch_shard(&batch, &noise);
    let mut s0 = whole_batch_shard(&b0, &rows_of(&noise, 0..3));
    let mut s1 = whole_batch_shard(&b1, &rows_of(&noise, 3..5));
    let none = BehaviourCloning::default();
    let l = actor_loss(&mut all, &agent.store, a, c, None, 0.5, none, 5);
    let l0 = actor_loss(&mut s0, &agent.store, a, c, None, 0.5, none, 5);
    let l1 = actor_loss(&mut s1, &agent.store, a, c, None, 0.5, none, 5);
    assert!(
        (l - (l0 + l1)).abs() < 1e-5,
        "actor loss {l} vs {l0} + {l1}"
    );
    assert_sum(
        "actor loss",
        a.params(),
        &all.actor_tape,
        [&s0.actor_tape, &s1.actor_tape],
    );
}

/// Eq. (28) (with SAC-Lag's `+ λ max_i Q_ψi` and the behaviour-cloning term) on one
/// tape, as the reference for the split computation.
#[allow(clippy::too_many_arguments)]
fn direct_actor_loss(
    store: &ParamStore,
    actor: &Actor,
    critics: &[Critic; 2],
    cost: Option<(&[Critic; 2], f32)>,
    batch: &Batch,
    noise: &Matrix,
    alpha: f32,
    bc: BehaviourCloning,
) -> f32 {
    let mut tape = Tape::new();
    let mut g = tape.record(store);
    let s = g.input(&batch.obs);
    let (a, lp, mean) = actor.sample_with_mean(&mut g, s, noise, true);
    let q1 = critics[0].q(&mut g, s, a, false);
    let q2 = critics[1].q(&mut g, s, a, false);
    let q = g.min(q1, q2);
    let weighted = g.scale(lp, alpha);
    let mut d = g.sub(weighted, q);
    if let Some((pair, lambda)) = cost {
        // max(x, y) = −min(−x, −y)
        let n1 = pair[0].q(&mut g, s, a, false);
        let n1 = g.neg(n1);
        let n2 = pair[1].q(&mut g, s, a, false);
        let n2 = g.neg(n2);
        let m = g.min(n1, n2);
        let qc = g.scale(m, -lambda);
        d = g.add(d, qc);
    }
    let mut loss = g.mean(d);
    if bc.weight > 0.0 {
        let (rows, cols) = batch.action.shape();
        let mask = Matrix::from_vec(
            rows,
            cols,
            (0..rows * cols)
                .map(|k| batch.demo.as_slice()[k / cols])
                .collect(),
        );
        let shown = g.input(&batch.action);
        let cloned = if bc.on_mean { mean } else { a };
        let diff = g.sub(cloned, shown);
        let sq = g.square(diff);
        let mask = g.input(&mask);
        let masked = g.mul(sq, mask);
        let total = g.sum(masked);
        let term = g.scale(total, bc.weight / rows as f32);
        loss = g.add(loss, term);
    }
    g.scalar(loss)
}

/// A shard of `batch` with its reward and cost targets computed (discount `gamma`).
fn cost_target_shard(agent: &SacAgent, batch: &Batch, rng: &mut StdRng, gamma: f32) -> Shard {
    let Some(h) = agent.cost.as_ref() else {
        panic!("a SAC-Lag agent has a cost head")
    };
    let mut w = Shard {
        batch: batch.clone(),
        next_noise: normal(batch.obs.rows(), 2, rng),
        ..Shard::default()
    };
    let (st, a, t) = (&agent.store, &agent.actor, &agent.targets);
    td_targets(&mut w, st, a, t, gamma, 0.04);
    cost_targets(&mut w, st, &h.targets, gamma);
    w
}

#[test]
fn cost_critic_loss_gradient_matches_finite_differences() {
    let (agent, mut batch, mut rng) = small_lag_agent();
    // Fresh inputs: on the shared batch, one row sits within h of a ReLU kink of cost
    // critic 2's first layer (units 6 and 7 off by 25 %), which says nothing of the loss.
    batch.obs = normal(5, 3, &mut rng);
    batch.next_obs = normal(5, 3, &mut rng);
    let w = cost_target_shard(&agent, &batch, &mut rng, 0.99);
    let mut tape = Tape::new();
    for critic in agent.cost.iter().flat_map(|h| &h.critics) {
        let l = critic_loss(&mut tape, &agent.store, critic, &batch, &w.y_cost, 5);
        assert!(l > 0.0);
        let mut fd_tape = Tape::new();
        check(
            "cost critic loss",
            &agent.store,
            critic.params(),
            &tape,
            |s| critic_loss(&mut fd_tape, s, critic, &batch, &w.y_cost, 5),
        );
    }
}

#[test]
fn cost_targets_take_the_pessimistic_critic_and_no_entropy() {
    let (agent, mut batch, mut rng) = small_lag_agent();
    for i in 0..5 {
        batch.done.as_mut_slice()[i] = (i % 2) as f32;
    }
    let w = cost_target_shard(&agent, &batch, &mut rng, 0.9);
    let Some(h) = agent.cost.as_ref() else {
        panic!("a SAC-Lag agent has a cost head")
    };
    let mut work = MlpWork::default();
    for i in 0..5 {
        let c = batch.cost.as_slice()[i];
        let got = w.y_cost.as_slice()[i];
        if i % 2 == 1 {
            assert_eq!(got, c, "terminated transition {i} must not bootstrap");
            continue;
        }
        let sa = Matrix::from_fn(1, 5, |_, j| w.next_obs_action.get(i, j));
        let q: Vec<f32> = h
            .targets
            .iter()
            .map(|t| t.q_batch(&agent.store, &sa, &mut work).as_slice()[0])
            .collect();
        let want = c + 0.9 * q[0].max(q[1]);
        assert!((got - want).abs() < 1e-5, "row {i}: {got} vs {want}");
    }
}

#[test]
fn alpha_loss_gradient_matches_finite_differences() {
    let (agent, _, mut rng) = small_agent(true);
    let lp = normal(5, 1, &mut rng);
    let mut tape = Tape::new();
    alpha_loss(&mut tape, &agent.store, agent.log_alpha, &lp, -2.0);
    let mut fd_tape = Tape::new();
    check("alpha loss", &agent.store, &[agent.log_alpha], &tape, |s| {
        alpha_loss(&mut fd_tape, s, agent.log_alpha, &lp, -2.0)
    });
    // Closed form: ∂L/∂log α = −α mean(log π + H̄).
    let alpha = agent.store.value(agent.log_alpha).as_slice()[0].exp();
    let want = -alpha * (lp.as_slice().iter().sum::<f32>() / 5.0 - 2.0);
    let got = tape.param_grad(agent.log_alpha).unwrap().as_slice()[0];
    assert!((got - want).abs() < 1e-6, "{got} vs {want}");
}

#[test]
fn td_targets_bootstrap_with_gamma_to_the_steps_unless_terminated() {
    let (agent, mut batch, mut rng) = small_agent(false);
    let rows = batch.obs.rows();
    // Rows of 1, 2 and 3 steps (n-step returns): the discount is γ^m.
    let steps = |i: usize| (i / 2 % 3 + 1) as i32;
    for i in 0..rows {
        batch.done.as_mut_slice()[i] = (i % 2) as f32;
        batch.horizon.as_mut_slice()[i] = steps(i) as f32;
    }
    let mut w = Shard {
        batch: batch.clone(),
        next_noise: normal(rows, 2, &mut rng),
        ..Shard::default()
    };
    td_targets(
        &mut w,
        &agent.store,
        &agent.actor,
        &agent.targets,
        0.99,
        0.04,
    );
    let y = w.y.clone();
    // Independent evaluation of min_i Q'(s', a') − α log π(a'|s').
    let (mut a, mut lp, mut work) = (Matrix::default(), Matrix::default(), MlpWork::default());
    agent.actor.sample_batch(
        &agent.store,
        &batch.next_obs,
        &w.next_noise,
        &mut work,
        &mut a,
        &mut lp,
    );
    for i in 0..rows {
        let r = batch.reward.as_slice()[i];
        if i % 2 == 1 {
            assert_eq!(
                y.as_slice()[i],
                r,
                "terminated transition {i} must not bootstrap"
            );
        } else {
            let sa = Matrix::from_fn(1, 5, |_, j| {
                if j < 3 {
                    batch.next_obs.get(i, j)
                } else {
                    a.get(i, j - 3)
                }
            });
            let q: Vec<f32> = agent
                .targets
                .iter()
                .map(|t| t.q_batch(&agent.store, &sa, &mut work).as_slice()[0])
                .collect();
            let want = r + 0.99f32.powi(steps(i)) * (q[0].min(q[1]) - 0.04 * lp.as_slice()[i]);
            assert!(
                (y.as_slice()[i] - want).abs() < 1e-5,
                "row {i}: {} vs {want}",
                y.as_slice()[i]
            );
        }
    }
}

/// Four updates of `make()`'s agent, on two threads or one: the stats and the weights.
fn four_updates(
    make: fn() -> (SacAgent, Batch, StdRng),
    parallel: bool,
) -> (Vec<UpdateStats>, ParamStore) {
    let (mut agent, batch, _) = make();
    agent.config.parallel = parallel;
    let mut rng = StdRng::seed_from_u64(5);
    let stats: Vec<UpdateStats> = (0..4)
        .map(|_| agent.update(&batch, &mut rng, 1e-3))
        .collect();
    (stats, agent.store)
}

#[test]
fn parallel_and_sequential_updates_are_bit_identical() {
    let make = || small_agent(true);
    let (s1, p1) = four_updates(make, true);
    let (s2, p2) = four_updates(make, false);
    assert_eq!(s1, s2);
    assert_eq!(p1, p2);
    assert!(s1[0].actor_loss.is_some() && s1[1].actor_loss.is_none() && s1[2].alpha_loss.is_some());
    assert!(s1.iter().all(|s| s.cost_critic_loss.is_none()));
}

#[test]
fn sac_lag_updates_are_bit_identical_in_parallel_and_move_the_cost_critics() {
    let (s1, p1) = four_updates(small_lag_agent, true);
    let (s2, p2) = four_updates(small_lag_agent, false);
    assert_eq!(s1, s2);
    assert_eq!(p1, p2);
    assert!(s1
        .iter()
        .all(|s| s.cost_critic_loss.is_some_and(f64::is_finite)));
    let (before, _, _) = small_lag_agent();
    let Some(h) = before.cost.as_ref() else {
        panic!("a SAC-Lag agent has a cost head")
    };
    for net in [&h.critics[0], &h.critics[1], &h.targets[0], &h.targets[1]] {
        let p = net.params()[0];
        assert_ne!(
            p1.value(p),
            before.store.value(p),
            "{} did not move",
            p1.name(p)
        );
    }
    // λ steps only in the training loop, once per episode.
    assert_eq!(p1.value(h.lambda), before.store.value(h.lambda));
}

#[test]
fn a_batch_of_one_row_updates_on_one_shard() {
    let run = |parallel: bool| {
        let (mut agent, batch, _) = small_agent(true);
        agent.config.parallel = parallel;
        let one = batch_rows(&batch, 0..1);
        let mut rng = StdRng::seed_from_u64(5);
        let stats: Vec<UpdateStats> = (0..3).map(|_| agent.update(&one, &mut rng, 1e-3)).collect();
        (stats, agent.store)
    };
    let ((s1, p1), (s2, p2)) = (run(true), run(false));
    assert_eq!(s1, s2);
    assert_eq!(p1, p2);
    let before = small_agent(true).0.store;
    assert_ne!(p1, before, "the update changed nothing");
    assert!(s1.iter().all(|s| s.critic_loss.is_finite()));
}

#[test]
fn the_policy_average_follows_the_actor_by_tau_and_is_the_deterministic_policy() {
    let cfg = |tau: f64| SacConfig {
        hidden_layers: 2,
        hidden_units: 8,
        batch_size: 5,
        replay_capacity: 16,
        policy_average_tau: tau,
        ..SacConfig::default()
    };
    let (_, batch, _) = small_agent(false);
    let obs = [0.3f32, -0.2, 0.7];
    // Off: no average tensors, and the same initial weights as with it on.
    let plain = SacAgent::new(3, 2, &cfg(0.0), &mut StdRng::seed_from_u64(5)).unwrap();
    let mut avg = SacAgent::new(3, 2, &cfg(0.25), &mut StdRng::seed_from_u64(5)).unwrap();
    assert_eq!(
        avg.store.len(),
        plain.store.len() + plain.actor.params().len()
    );
    for p in plain.store.ids() {
        assert_eq!(
            plain.store.value(p),
            avg.store.value(p),
            "{}",
            plain.store.name(p)
        );
    }
    let before: Vec<Matrix> = (avg.actor.params().iter())
        .map(|&p| avg.store.value(p).clone())
        .collect();
    // The first update steps the actor (update 0 is an actor step).
    avg.update(&batch, &mut StdRng::seed_from_u64(6), 1e-2);
    let Some(average) = avg.policy_average.as_ref() else {
        panic!("policy_average_tau > 0 keeps an average")
    };
    for ((&a, &m), old) in avg.actor.params().iter().zip(average.params()).zip(&before) {
        let (now, mean) = (avg.store.value(a), avg.store.value(m));
        assert_ne!(now, old, "the actor moved");
        for ((&x, &o), &y) in now
            .as_slice()
            .iter()
            .zip(old.as_slice())
            .zip(mean.as_slice())
        {
            assert!(
                (y - (0.75 * o + 0.25 * x)).abs() < 1e-6,
                "{y} vs the average"
            );
        }
    }
    let (mut live, mut det, mut of_avg) = ([0.0f32; 2], [0.0f32; 2], [0.0f32; 2]);
    avg.actor.mean_action(&avg.store, &obs, &mut live);
    average.mean_action(&avg.store, &obs, &mut of_avg);
    avg.act_deterministic(&obs, &mut det);
    assert_eq!(det, of_avg);
    assert_ne!(det, live);
}
