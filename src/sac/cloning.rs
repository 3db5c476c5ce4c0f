//! Behaviour cloning of the actor alone, before the first episode
//! (`SacConfig::bc_pretrain_updates`): Adam steps on the demonstrations' squared error
//! `Σ_rows ‖tanh μ(s) − a_demo‖² / B` of the deterministic action (the one the trained
//! policy is tested with), the critics untouched.
//!
//! Why a phase of its own: the study's cloning of MPC inside SAC's loop (an actor step
//! every second environment step, 7,200 in 150 episodes) costs 0.1 k a day more than
//! the MPC on the MPC's own days, and six times the actor steps took a tenth off that
//! (results/study/demo13): the clone was short of fitting, not of data or capacity. An
//! actor step alone is a fraction of a SAC update (no critics, no environment), so the
//! fitting is bought here instead of in episodes.

use rand::rngs::StdRng;

use crate::nn::{ExpDecay, Matrix, ParamStore, Tape};

use super::actor::Actor;
use super::agent::SacAgent;
use super::replay::{Batch, ReplayBuffer};
use super::update::{both, shard_grads};

/// How often (in actor steps) the cloning phase reports its progress.
pub const CLONING_PROGRESS_EVERY: usize = 1000;

/// One half of a cloning batch, on its own tape (the halves run on two threads as the
/// update's shards do, with the same bit-identity either way).
#[derive(Debug, Default)]
pub struct CloningShard {
    obs: Matrix,
    action: Matrix,
    pull: Matrix,
    tape: Tape,
}

impl CloningShard {
    /// The shard's gradient of `Σ ‖tanh μ(s) − a‖² / batch_size` on its tape; returns
    /// the shard's sum of squared errors.
    fn pass(&mut self, store: &ParamStore, actor: &Actor, batch_size: usize) -> f64 {
        let rows = self.obs.rows();
        if rows == 0 {
            return 0.0;
        }
        let mut g = self.tape.record(store);
        let s = g.input(&self.obs);
        let mean = actor.taped_mean_action(&mut g, s, true);
        let b = batch_size as f32;
        self.pull.resize(rows, self.action.cols());
        let mut sum = 0.0f64;
        let cloned = g.value(mean);
        for r in 0..rows {
            let (x, y) = (cloned.row(r), self.action.row(r));
            for ((p, &x), &y) in self.pull.row_mut(r).iter_mut().zip(x).zip(y) {
                let d = x - y;
                *p = 2.0 * d / b;
                sum += f64::from(d * d);
            }
        }
        // The gradient of Σ (tanh μ ⊙ G), G = 2 (tanh μ − a) / B held constant, is the
        // loss's.
        let gp = g.input(&self.pull);
        let surrogate = g.mul(mean, gp);
        let surrogate = g.sum(surrogate);
        g.backward(surrogate);
        sum
    }
}

/// The two shards of the cloning phase (reused across steps).
#[derive(Debug, Default)]
pub struct CloningWork {
    shards: [CloningShard; 2],
}

impl SacAgent {
    /// One Adam step of the actor at `lr` on `batch` (every row a demonstration): returns
    /// the batch's mean squared error per row before the step.
    pub fn clone_step(&mut self, batch: &Batch, work: &mut CloningWork, lr: f64) -> f64 {
        let rows = batch.obs.rows();
        if rows == 0 {
            return 0.0;
        }
        let split = rows.div_ceil(2);
        let [w0, w1] = &mut work.shards;
        for (w, range) in [(&mut *w0, 0..split), (&mut *w1, split..rows)] {
            w.obs.copy_rows_from(&batch.obs, range.clone());
            w.action.copy_rows_from(&batch.action, range);
        }
        let two = rows > split;
        let (store, actor) = (&self.store, &self.actor);
        let (e0, e1) = both(
            self.config.parallel && two,
            || w0.pass(store, actor, rows),
            || w1.pass(store, actor, rows),
        );
        let tapes = [Some(&w0.tape), two.then_some(&w1.tape)];
        let [params] = self.store.split_mut([self.actor.params()]);
        self.actor_opt
            .step_sharded(params, lr, |p| shard_grads(tapes, p));
        (e0 + e1) / rows as f64
    }

    /// `updates` cloning steps on batches of `batch_size` rows drawn from `demos` (with
    /// `rng`), the learning rate decayed from `lr_start` to `lr_end`; the policy average,
    /// if any, starts from the cloned actor. `progress` hears the steps done (every
    /// [`CLONING_PROGRESS_EVERY`] and at the end). Returns the mean squared error per
    /// row of the last hundredth of the steps.
    pub fn clone_demonstrations(
        &mut self,
        demos: &ReplayBuffer,
        updates: usize,
        rng: &mut StdRng,
        mut progress: impl FnMut(usize),
    ) -> f64 {
        if updates == 0 || demos.is_empty() {
            return f64::NAN;
        }
        let schedule = ExpDecay {
            start: self.config.lr_start,
            end: self.config.lr_end,
            horizon: updates - 1,
        };
        let (mut batch, mut work) = (Batch::default(), CloningWork::default());
        let tail = (updates / 100).max(1);
        let mut tail_sum = 0.0;
        for k in 0..updates {
            demos.sample(rng, self.config.batch_size, &mut batch);
            let mse = self.clone_step(&batch, &mut work, schedule.at(k));
            if k + tail >= updates {
                tail_sum += mse;
            }
            if (k + 1) % CLONING_PROGRESS_EVERY == 0 || k + 1 == updates {
                progress(k + 1);
            }
        }
        if let Some(avg) = &self.policy_average {
            self.store
                .soft_update(avg.params(), self.actor.params(), 1.0);
        }
        tail_sum / tail as f64
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};

    use super::*;
    use crate::sac::SacConfig;

    /// Cloning a fixed map `s ↦ a` drives the deterministic action onto it: the error
    /// falls by orders of magnitude and the critics do not move.
    #[test]
    fn cloning_fits_the_demonstrations_and_leaves_the_critics() {
        let config = SacConfig {
            hidden_units: 32,
            hidden_layers: 2,
            batch_size: 64,
            lr_end: 1e-4,
            ..SacConfig::default()
        };
        let mut rng = StdRng::seed_from_u64(7);
        let mut agent = SacAgent::new(3, 2, &config, &mut rng).unwrap();
        let mut demos = ReplayBuffer::new(500, 3, 2);
        for _ in 0..500 {
            let s: Vec<f32> = (0..3).map(|_| rng.random_range(-1.0..1.0)).collect();
            let a = [0.8 * s[0], (0.5 * s[1] - 0.3 * s[2]).clamp(-0.9, 0.9)];
            demos.push(&s, &a, 0.0, 0.0, &s, false);
        }
        let critic_before = agent.critics[0].params().to_vec();
        let values = |agent: &SacAgent| -> Vec<Vec<f32>> {
            critic_before
                .iter()
                .map(|&p| agent.store.value(p).as_slice().to_vec())
                .collect()
        };
        let before = values(&agent);
        let mut batch = Batch::default();
        demos.sample(&mut rng, 500, &mut batch);
        let first = agent.clone_step(&batch, &mut CloningWork::default(), 0.0);
        let mut heard = Vec::new();
        let last = agent.clone_demonstrations(&demos, 2500, &mut rng, |k| heard.push(k));
        assert!(last < first / 50.0, "mse {first} → {last}");
        assert_eq!(heard, [1000, 2000, 2500]);
        assert_eq!(values(&agent), before, "a critic moved");
        let mut out = [0f32; 2];
        agent.act_deterministic(&[0.5, 0.2, -0.4], &mut out);
        assert!((out[0] - 0.4).abs() < 0.05, "{out:?}");
        assert!((out[1] - 0.22).abs() < 0.05, "{out:?}");
    }

    /// The two shards on two threads give the same actor, to the bit, as on one.
    #[test]
    fn cloning_is_the_same_on_one_thread_and_two() {
        let run = |parallel: bool| {
            let config = SacConfig {
                hidden_units: 16,
                hidden_layers: 2,
                batch_size: 33,
                parallel,
                ..SacConfig::default()
            };
            let mut rng = StdRng::seed_from_u64(11);
            let mut agent = SacAgent::new(4, 3, &config, &mut rng).unwrap();
            let mut demos = ReplayBuffer::new(100, 4, 3);
            for _ in 0..100 {
                let s: Vec<f32> = (0..4).map(|_| rng.random_range(-1.0..1.0)).collect();
                demos.push(&s, &[s[0], -s[1], 0.5], 0.0, 0.0, &s, false);
            }
            agent.clone_demonstrations(&demos, 50, &mut rng, |_| ());
            let mut out = [0f32; 3];
            agent.act_deterministic(&[0.1, 0.2, 0.3, 0.4], &mut out);
            out
        };
        assert_eq!(run(true), run(false));
    }
}
