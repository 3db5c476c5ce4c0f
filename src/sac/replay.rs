//! The replay buffer: a ring of the last `capacity` transitions `(s, a, r', c, s', d, m)`
//! (`c` the constraint cost of SAC-Lag, 0 for plain SAC; `m` the steps from `s` to `s'`,
//! 1 unless the transition sums an n-step return, see [`super::nstep`]),
//! sampled uniformly with replacement into a reusable [`Batch`].

use rand::rngs::StdRng;
use rand::Rng;

use crate::nn::{BinReader, BinWriter, Matrix, NnError};

/// Fixed-capacity ring buffer of transitions (row-major f32 arrays).
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayBuffer {
    capacity: usize,
    obs_dim: usize,
    action_dim: usize,
    len: usize,
    /// Slot the next transition is written to.
    next: usize,
    obs: Vec<f32>,
    action: Vec<f32>,
    reward: Vec<f32>,
    cost: Vec<f32>,
    next_obs: Vec<f32>,
    /// 1 when the transition ended the episode by termination (no bootstrap), else 0.
    done: Vec<f32>,
    /// Steps from `s` to `s'` (the target bootstraps with γ^m).
    horizon: Vec<f32>,
}

/// A sampled batch, one transition per row. Buffers are reused between samples.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Batch {
    pub obs: Matrix,
    pub action: Matrix,
    /// `B × 1`.
    pub reward: Matrix,
    /// `B × 1`: the constraint cost `c`.
    pub cost: Matrix,
    pub next_obs: Matrix,
    /// `B × 1`: 1 = terminated.
    pub done: Matrix,
    /// `B × 1`: the steps m from `s` to `s'` (1 but for n-step returns); the target's
    /// discount is γ^m. A batch made by hand may leave it empty: every m is then 1.
    pub horizon: Matrix,
    /// `B × 1`: 1 = a demonstration, whose action is the demonstrator's (the actor's
    /// behaviour-cloning term reads these rows; see `SacConfig::bc_weight`).
    pub demo: Matrix,
}

impl ReplayBuffer {
    pub fn new(capacity: usize, obs_dim: usize, action_dim: usize) -> Self {
        ReplayBuffer {
            capacity,
            obs_dim,
            action_dim,
            len: 0,
            next: 0,
            obs: vec![0.0; capacity * obs_dim],
            action: vec![0.0; capacity * action_dim],
            reward: vec![0.0; capacity],
            cost: vec![0.0; capacity],
            next_obs: vec![0.0; capacity * obs_dim],
            done: vec![0.0; capacity],
            horizon: vec![1.0; capacity],
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }

    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    pub fn action_dim(&self) -> usize {
        self.action_dim
    }

    /// Store a transition, overwriting the oldest when full. `terminated` (not
    /// `truncated`) marks an absorbing next state.
    pub fn push(
        &mut self,
        obs: &[f32],
        action: &[f32],
        reward: f64,
        cost: f64,
        next_obs: &[f32],
        terminated: bool,
    ) {
        self.push_with_horizon(obs, action, reward, cost, next_obs, terminated, 1);
    }

    /// [`push`](Self::push) of a transition whose `next_obs` is `horizon` steps after
    /// `obs` (`reward` and `cost` the discounted sums over those steps).
    #[allow(clippy::too_many_arguments)]
    pub fn push_with_horizon(
        &mut self,
        obs: &[f32],
        action: &[f32],
        reward: f64,
        cost: f64,
        next_obs: &[f32],
        terminated: bool,
        horizon: usize,
    ) {
        let (k, o, a) = (self.next, self.obs_dim, self.action_dim);
        self.obs[k * o..(k + 1) * o].copy_from_slice(obs);
        self.action[k * a..(k + 1) * a].copy_from_slice(action);
        self.reward[k] = reward as f32;
        self.cost[k] = cost as f32;
        self.next_obs[k * o..(k + 1) * o].copy_from_slice(next_obs);
        self.done[k] = if terminated { 1.0 } else { 0.0 };
        self.horizon[k] = horizon as f32;
        self.next = (k + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// Fill `batch` with `size` transitions drawn uniformly with replacement.
    ///
    /// # Panics
    /// If the buffer is empty.
    pub fn sample(&self, rng: &mut StdRng, size: usize, batch: &mut Batch) {
        assert!(self.len > 0, "ReplayBuffer::sample on an empty buffer");
        self.shape(size, batch);
        for i in 0..size {
            let k = rng.random_range(0..self.len);
            self.copy_row(k, i, batch, 0.0);
        }
    }

    /// [`ReplayBuffer::sample`] with its last `demo_rows` rows drawn from `demos`
    /// instead (marked in `batch.demo`), as DDPGfD mixes demonstrations into every
    /// batch; the draws from this buffer come first, so a batch without demonstration
    /// rows draws exactly what `sample` draws.
    ///
    /// # Panics
    /// If either buffer is empty where it is drawn from, or their shapes differ.
    pub fn sample_with_demos(
        &self,
        demos: &ReplayBuffer,
        rng: &mut StdRng,
        size: usize,
        demo_rows: usize,
        batch: &mut Batch,
    ) {
        assert_eq!(
            (self.obs_dim, self.action_dim),
            (demos.obs_dim, demos.action_dim)
        );
        let demo_rows = demo_rows.min(size);
        let own = size - demo_rows;
        assert!(
            own == 0 || self.len > 0,
            "ReplayBuffer::sample on an empty buffer"
        );
        assert!(
            demo_rows == 0 || demos.len > 0,
            "no demonstrations to sample"
        );
        self.shape(size, batch);
        for i in 0..own {
            let k = rng.random_range(0..self.len);
            self.copy_row(k, i, batch, 0.0);
        }
        for i in own..size {
            let k = rng.random_range(0..demos.len);
            demos.copy_row(k, i, batch, 1.0);
        }
    }

    fn shape(&self, size: usize, batch: &mut Batch) {
        let (o, a) = (self.obs_dim, self.action_dim);
        batch.obs.resize(size, o);
        batch.action.resize(size, a);
        batch.reward.resize(size, 1);
        batch.cost.resize(size, 1);
        batch.next_obs.resize(size, o);
        batch.done.resize(size, 1);
        batch.horizon.resize(size, 1);
        batch.demo.resize(size, 1);
    }

    /// Slot `k` into row `i` of `batch`, marked `demo`.
    fn copy_row(&self, k: usize, i: usize, batch: &mut Batch, demo: f32) {
        let (o, a) = (self.obs_dim, self.action_dim);
        batch
            .obs
            .row_mut(i)
            .copy_from_slice(&self.obs[k * o..(k + 1) * o]);
        batch
            .action
            .row_mut(i)
            .copy_from_slice(&self.action[k * a..(k + 1) * a]);
        batch.reward.as_mut_slice()[i] = self.reward[k];
        batch.cost.as_mut_slice()[i] = self.cost[k];
        batch
            .next_obs
            .row_mut(i)
            .copy_from_slice(&self.next_obs[k * o..(k + 1) * o]);
        batch.done.as_mut_slice()[i] = self.done[k];
        batch.horizon.as_mut_slice()[i] = self.horizon[k];
        batch.demo.as_mut_slice()[i] = demo;
    }

    /// Section of a checkpoint: dimensions, fill state and the filled slots.
    pub(crate) fn write_to(&self, w: &mut BinWriter) {
        for v in [
            self.capacity,
            self.obs_dim,
            self.action_dim,
            self.len,
            self.next,
        ] {
            w.u64(v as u64);
        }
        let n = self.len;
        w.f32s(&self.obs[..n * self.obs_dim]);
        w.f32s(&self.action[..n * self.action_dim]);
        w.f32s(&self.reward[..n]);
        w.f32s(&self.next_obs[..n * self.obs_dim]);
        w.f32s(&self.done[..n]);
    }

    /// The costs of the filled slots: a section of SAC-Lag checkpoints only (plain SAC
    /// files keep the layout they had before costs existed).
    pub(crate) fn write_costs_to(&self, w: &mut BinWriter) {
        w.f32s(&self.cost[..self.len]);
    }

    pub(crate) fn read_costs_from(&mut self, r: &mut BinReader) -> Result<(), NnError> {
        let n = self.len;
        self.cost[..n].copy_from_slice(&r.f32s(n, "replay costs")?);
        Ok(())
    }

    /// The steps m of the filled slots: a section of n-step checkpoints only (one-step
    /// files keep the layout they had before n-step returns).
    pub(crate) fn write_horizons_to(&self, w: &mut BinWriter) {
        w.f32s(&self.horizon[..self.len]);
    }

    pub(crate) fn read_horizons_from(
        &mut self,
        r: &mut BinReader,
        max_n_step: usize,
    ) -> Result<(), NnError> {
        let n = self.len;
        let h = r.f32s(n, "replay n-step horizons")?;
        if let Some(bad) = h
            .iter()
            .find(|&&m| !(m >= 1.0 && m <= max_n_step as f32 && m.fract() == 0.0))
        {
            return Err(r.corrupt(format!(
                "a replay transition spans {bad} steps (n_step is {max_n_step})"
            )));
        }
        self.horizon[..n].copy_from_slice(&h);
        Ok(())
    }

    pub(crate) fn read_from(r: &mut BinReader) -> Result<Self, NnError> {
        let mut dims = [0usize; 5];
        for (d, what) in
            dims.iter_mut()
                .zip(["capacity", "obs dim", "action dim", "length", "next slot"])
        {
            *d = r.u64(&format!("replay {what}"))? as usize;
        }
        let [capacity, obs_dim, action_dim, len, next] = dims;
        if len > capacity
            || next >= capacity.max(1)
            || capacity > 1 << 28
            || obs_dim > 1 << 20
            || action_dim > 1 << 20
        {
            return Err(r.corrupt(format!(
                "replay buffer state len {len}, next {next}, capacity {capacity}"
            )));
        }
        let mut b = ReplayBuffer::new(capacity, obs_dim, action_dim);
        b.len = len;
        b.next = next;
        b.obs[..len * obs_dim].copy_from_slice(&r.f32s(len * obs_dim, "replay observations")?);
        b.action[..len * action_dim].copy_from_slice(&r.f32s(len * action_dim, "replay actions")?);
        b.reward[..len].copy_from_slice(&r.f32s(len, "replay rewards")?);
        b.next_obs[..len * obs_dim]
            .copy_from_slice(&r.f32s(len * obs_dim, "replay next observations")?);
        b.done[..len].copy_from_slice(&r.f32s(len, "replay terminal flags")?);
        Ok(b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn ring_overwrites_oldest_and_samples_only_stored_rows() {
        let mut buf = ReplayBuffer::new(3, 1, 1);
        for k in 0..5 {
            let x = k as f32;
            buf.push(&[x], &[-x], k as f64, 2.0 * x as f64, &[x + 0.5], k == 4);
        }
        assert_eq!(buf.len(), 3);
        let mut rng = StdRng::seed_from_u64(0);
        let mut batch = Batch::default();
        buf.sample(&mut rng, 64, &mut batch);
        let mut seen = [false; 5];
        for i in 0..64 {
            let x = batch.obs.get(i, 0);
            assert!(x >= 2.0, "transition {x} should have been overwritten");
            assert_eq!(batch.action.get(i, 0), -x);
            assert_eq!(batch.reward.get(i, 0), x);
            assert_eq!(batch.cost.get(i, 0), 2.0 * x);
            assert_eq!(batch.next_obs.get(i, 0), x + 0.5);
            assert_eq!(batch.done.get(i, 0), if x == 4.0 { 1.0 } else { 0.0 });
            seen[x as usize] = true;
        }
        assert_eq!(seen, [false, false, true, true, true]);
    }

    #[test]
    fn demonstration_rows_come_last_and_are_marked() {
        let mut own = ReplayBuffer::new(8, 1, 1);
        let mut demos = ReplayBuffer::new(4, 1, 1);
        for k in 0..8 {
            own.push(&[k as f32], &[0.0], 0.0, 0.0, &[0.0], false);
        }
        for k in 0..4 {
            demos.push(&[100.0 + k as f32], &[1.0], 0.0, 0.0, &[0.0], false);
        }
        let mut batch = Batch::default();
        own.sample_with_demos(&demos, &mut StdRng::seed_from_u64(3), 16, 4, &mut batch);
        for i in 0..16 {
            let (x, d) = (batch.obs.get(i, 0), batch.demo.get(i, 0));
            if i < 12 {
                assert!(x < 8.0 && d == 0.0, "row {i}: {x} marked {d}");
            } else {
                assert!(x >= 100.0 && d == 1.0, "row {i}: {x} marked {d}");
                assert_eq!(batch.action.get(i, 0), 1.0);
            }
        }
        // No demonstration rows: the very draws of `sample`, every row unmarked.
        let mut plain = Batch::default();
        own.sample(&mut StdRng::seed_from_u64(9), 16, &mut plain);
        own.sample_with_demos(&demos, &mut StdRng::seed_from_u64(9), 16, 0, &mut batch);
        assert_eq!(batch, plain);
        assert!(plain.demo.as_slice().iter().all(|&d| d == 0.0));
    }
}
