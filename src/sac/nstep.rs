//! n-step returns: the transition stored for step t is
//! `(s_t, a_t, Σ_{k<m} γ^k r_{t+k}, Σ_{k<m} γ^k c_{t+k}, s_{t+m}, d_{t+m}, m)`, m = n but
//! at the end of an episode, where the last steps take what is left of it (m < n), so
//! that every step of an episode is stored once. The critic's target bootstraps with
//! γ^m ([`super::losses`]), which carries a reward back m steps per update instead of
//! one: on a day whose cheap night pays for its dear evening 40 steps later, the
//! one-step target needs 40 rounds of bootstrapping to connect the two.
//!
//! Off-policy, the rewards after step t are the behaviour policy's, not the current
//! actor's, and there is no importance correction: the bias that n-step DQN, Rainbow and
//! DQfD accept for the shorter credit path. It is smallest on the demonstrations, whose
//! actions the actor is cloned towards (DQfD's reason for its n-step loss on them).

use std::collections::VecDeque;

use super::ReplayBuffer;

/// The largest n accepted (a day has 96 steps; beyond that n-step is Monte Carlo).
pub const MAX_N_STEP: usize = 96;

#[derive(Clone, Debug)]
struct Pending {
    obs: Vec<f32>,
    action: Vec<f32>,
    reward: f64,
    cost: f64,
    /// Whether the step's transition is stored when its return is complete (a step
    /// without a label still adds its reward to the returns of the steps before it).
    keep: bool,
}

/// The last n − 1 steps of the running episode, not yet stored (the steps whose m-step
/// return is not complete yet).
#[derive(Clone, Debug)]
pub struct NStepWindow {
    n: usize,
    gamma: f64,
    pending: VecDeque<Pending>,
    /// Stored steps' buffers, reused so that a warmed-up training allocates nothing.
    spare: Vec<Pending>,
}

impl NStepWindow {
    /// `n` ≥ 1 steps per return (1: every step is stored as it comes), discount `gamma`.
    pub fn new(n: usize, gamma: f64) -> NStepWindow {
        NStepWindow {
            n: n.max(1),
            gamma,
            pending: VecDeque::with_capacity(n.max(1)),
            spare: Vec::new(),
        }
    }

    /// One step of the episode: stores in `replay` the transitions it completes (the one
    /// of n steps ago; at the end of the episode, `episode_over`, all that are left).
    /// `terminated` as for [`ReplayBuffer::push`].
    #[allow(clippy::too_many_arguments)]
    pub fn push(
        &mut self,
        replay: &mut ReplayBuffer,
        obs: &[f32],
        action: &[f32],
        reward: f64,
        cost: f64,
        next_obs: &[f32],
        terminated: bool,
        episode_over: bool,
    ) {
        let step = (obs, action, reward, cost, next_obs);
        self.push_kept(replay, step, terminated, episode_over, true);
    }

    /// As [`push`](Self::push), storing the step's own transition only when `keep`
    /// (a demonstrated step without a label: its reward still counts in the returns of
    /// the n − 1 steps before it).
    pub fn push_kept(
        &mut self,
        replay: &mut ReplayBuffer,
        (obs, action, reward, cost, next_obs): (&[f32], &[f32], f64, f64, &[f32]),
        terminated: bool,
        episode_over: bool,
        keep: bool,
    ) {
        if self.n == 1 {
            if keep {
                replay.push(obs, action, reward, cost, next_obs, terminated);
            }
            return;
        }
        let mut step = self.spare.pop().unwrap_or_else(|| Pending {
            obs: Vec::new(),
            action: Vec::new(),
            reward: 0.0,
            cost: 0.0,
            keep: true,
        });
        step.keep = keep;
        step.obs.clear();
        step.obs.extend_from_slice(obs);
        step.action.clear();
        step.action.extend_from_slice(action);
        (step.reward, step.cost) = (reward, cost);
        self.pending.push_back(step);
        if episode_over || terminated {
            while !self.pending.is_empty() {
                self.store_oldest(replay, next_obs, terminated);
            }
        } else if self.pending.len() == self.n {
            self.store_oldest(replay, next_obs, false);
        }
    }

    /// Stores the oldest pending step with the discounted sums of all pending steps,
    /// bootstrapping from `next_obs`, and drops it.
    fn store_oldest(&mut self, replay: &mut ReplayBuffer, next_obs: &[f32], terminated: bool) {
        let (mut reward, mut cost, mut discount) = (0.0, 0.0, 1.0);
        for p in &self.pending {
            reward += discount * p.reward;
            cost += discount * p.cost;
            discount *= self.gamma;
        }
        let m = self.pending.len();
        if let Some(first) = self.pending.pop_front() {
            if !first.keep {
                self.spare.push(first);
                return;
            }
            replay.push_with_horizon(
                &first.obs,
                &first.action,
                reward,
                cost,
                next_obs,
                terminated,
                m,
            );
            self.spare.push(first);
        }
    }

    /// Steps not yet stored (0 between episodes).
    pub fn pending(&self) -> usize {
        self.pending.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sac::Batch;
    use rand::rngs::StdRng;
    use rand::SeedableRng;

    /// Every stored transition of a window, by its observation (the step index).
    fn stored(buf: &ReplayBuffer) -> Vec<(f32, f32, f32, f32, f32, f32)> {
        let mut batch = Batch::default();
        let mut rows = Vec::new();
        // Enough draws with replacement to see every one of a handful of slots.
        buf.sample(&mut StdRng::seed_from_u64(1), 4096, &mut batch);
        for i in 0..4096 {
            let row = (
                batch.obs.get(i, 0),
                batch.reward.get(i, 0),
                batch.cost.get(i, 0),
                batch.next_obs.get(i, 0),
                batch.done.get(i, 0),
                batch.horizon.get(i, 0),
            );
            if !rows.contains(&row) {
                rows.push(row);
            }
        }
        rows.sort_by(|a, b| a.0.total_cmp(&b.0));
        rows
    }

    #[test]
    fn a_truncated_episode_stores_every_step_with_what_is_left_of_it() {
        let (n, gamma) = (3, 0.5);
        let mut w = NStepWindow::new(n, gamma);
        let mut buf = ReplayBuffer::new(16, 1, 1);
        // Five steps, rewards 1, 2, 4, 8, 16, costs 1 each; s_t = t; truncated after 5.
        for t in 0..5 {
            let r = f64::from(1u32 << t);
            w.push(
                &mut buf,
                &[t as f32],
                &[0.0],
                r,
                1.0,
                &[t as f32 + 1.0],
                false,
                t == 4,
            );
            // The window holds the steps whose n-step return is still open.
            assert_eq!(w.pending(), if t == 4 { 0 } else { (t + 1).min(n - 1) });
        }
        assert_eq!(buf.len(), 5);
        let rows = stored(&buf);
        // s0: 1 + 0.5·2 + 0.25·4 = 3 → s3; s1: 2 + 2 + 2 = 6 → s4; s2: 4 + 4 + 4 = 12 → s5;
        // then the end: s3: 8 + 8 = 16 → s5 (m 2); s4: 16 → s5 (m 1).
        let want = [
            (0.0, 3.0, 1.75, 3.0, 0.0, 3.0),
            (1.0, 6.0, 1.75, 4.0, 0.0, 3.0),
            (2.0, 12.0, 1.75, 5.0, 0.0, 3.0),
            (3.0, 16.0, 1.5, 5.0, 0.0, 2.0),
            (4.0, 16.0, 1.0, 5.0, 0.0, 1.0),
        ];
        assert_eq!(rows, want);
    }

    #[test]
    fn termination_flushes_the_window_without_bootstrap() {
        let mut w = NStepWindow::new(4, 0.9);
        let mut buf = ReplayBuffer::new(8, 1, 1);
        w.push(&mut buf, &[0.0], &[0.0], 1.0, 0.0, &[1.0], false, false);
        w.push(&mut buf, &[1.0], &[0.0], 1.0, 0.0, &[2.0], true, true);
        let rows = stored(&buf);
        assert_eq!(
            rows,
            [
                (0.0, 1.9, 0.0, 2.0, 1.0, 2.0),
                (1.0, 1.0, 0.0, 2.0, 1.0, 1.0)
            ]
        );
    }

    #[test]
    fn one_step_stores_exactly_what_push_stores() {
        let mut w = NStepWindow::new(1, 0.99);
        let (mut a, mut b) = (ReplayBuffer::new(8, 2, 1), ReplayBuffer::new(8, 2, 1));
        for t in 0..6 {
            let (o, n) = ([t as f32, 1.0], [t as f32 + 1.0, 1.0]);
            let r = 0.3 * t as f64;
            w.push(&mut a, &o, &[0.5], r, 0.1, &n, t == 5, t == 5);
            b.push(&o, &[0.5], r, 0.1, &n, t == 5);
            assert_eq!(w.pending(), 0);
        }
        assert_eq!(a, b);
    }

    #[test]
    fn a_step_not_kept_is_not_stored_but_counts_in_the_returns_before_it() {
        for n in [1, 3] {
            let mut w = NStepWindow::new(n, 0.5);
            let mut buf = ReplayBuffer::new(16, 1, 1);
            // The same five steps as above; steps 1 and 3 carry no label.
            for t in 0..5 {
                let r = f64::from(1u32 << t);
                let step = (
                    &[t as f32][..],
                    &[0.0f32][..],
                    r,
                    1.0,
                    &[t as f32 + 1.0][..],
                );
                w.push_kept(&mut buf, step, false, t == 4, t % 2 == 0);
            }
            let states: Vec<f32> = stored(&buf).iter().map(|r| r.0).collect();
            assert_eq!(states, [0.0, 2.0, 4.0], "n = {n}");
            let returns: Vec<f32> = stored(&buf).iter().map(|r| r.1).collect();
            // s0's 3-step return still takes steps 1 and 2: 1 + 0.5·2 + 0.25·4 = 3.
            let want = if n == 1 {
                [1.0, 4.0, 16.0]
            } else {
                [3.0, 12.0, 16.0]
            };
            assert_eq!(returns, want, "n = {n}");
        }
    }
}
