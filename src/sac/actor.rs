//! The tanh-squashed Gaussian policy (eq. 25) and its log-probability.
//!
//! One MLP `[obs, h, …, h, 2A]`: the first `A` outputs are the mean `μ`, the last `A` the
//! raw log-std `ρ`, mapped to `log σ = lo + ½(hi − lo)(tanh ρ + 1)`. Three forward paths
//! share this head: taped (the actor loss), batch inference (the target's `a'`), and one
//! row (acting in the environment).

use rand::rngs::StdRng;
use rand::Rng;
use rand_distr::StandardNormal;

use crate::nn::{softplus, Activation, Graph, Matrix, Mlp, MlpWork, ParamId, ParamStore, Var};

use super::SacConfig;

const HALF_LN_2PI: f32 = 0.918_938_5; // ½ log 2π

/// The policy network π_θ.
#[derive(Clone, Debug, PartialEq)]
pub struct Actor {
    net: Mlp,
    ids: Vec<ParamId>,
    action_dim: usize,
    log_std_min: f32,
    log_std_max: f32,
}

/// `log(1 − tanh² u) = 2 (log 2 − u − softplus(−2u))`.
fn log_one_minus_tanh2(u: f32) -> f32 {
    2.0 * (std::f32::consts::LN_2 - u - softplus(-2.0 * u))
}

/// One component of the tanh-Gaussian (eq. 25): for mean `μ`, log-std `log σ` and
/// noise `ξ`, returns `a = tanh(μ + σ ξ)` and its log-density
/// `−½ξ² − ½ log 2π − log σ − log(1 − a²)` (the change of variables `u ↦ tanh u`).
pub fn squashed_gaussian(mu: f32, log_std: f32, xi: f32) -> (f32, f32) {
    let u = mu + log_std.exp() * xi;
    (
        u.tanh(),
        -0.5 * xi * xi - HALF_LN_2PI - log_std - log_one_minus_tanh2(u),
    )
}

impl Actor {
    pub fn new(
        store: &mut ParamStore,
        obs_dim: usize,
        action_dim: usize,
        cfg: &SacConfig,
        rng: &mut StdRng,
    ) -> Self {
        Actor::named(store, "actor", obs_dim, action_dim, cfg, rng)
    }

    /// [`Actor::new`] with its tensors named `name…` (the policy average's copy).
    pub(crate) fn named(
        store: &mut ParamStore,
        name: &str,
        obs_dim: usize,
        action_dim: usize,
        cfg: &SacConfig,
        rng: &mut StdRng,
    ) -> Self {
        let mut sizes = vec![obs_dim];
        sizes.extend(std::iter::repeat_n(cfg.hidden_units, cfg.hidden_layers));
        sizes.push(2 * action_dim);
        let net = Mlp::new(store, name, &sizes, Activation::Relu, rng);
        Actor {
            ids: net.params(),
            net,
            action_dim,
            log_std_min: cfg.log_std_min as f32,
            log_std_max: cfg.log_std_max as f32,
        }
    }

    /// Weight and bias of every layer, in order.
    pub fn params(&self) -> &[ParamId] {
        &self.ids
    }

    pub fn action_dim(&self) -> usize {
        self.action_dim
    }

    fn log_std(&self, raw: f32) -> f32 {
        let half = 0.5 * (self.log_std_max - self.log_std_min);
        self.log_std_min + half * (raw.tanh() + 1.0)
    }

    /// Taped sample for a batch `obs: B × obs_dim` with fixed noise `ξ: B × A`:
    /// returns `(a, log π(a|s))` as `B × A` and `B × 1` nodes.
    pub fn sample(&self, g: &mut Graph, obs: Var, noise: &Matrix, trainable: bool) -> (Var, Var) {
        let (action, log_prob, _) = self.sample_parts(g, obs, noise, trainable);
        (action, log_prob)
    }

    /// [`Actor::sample`], plus the deterministic action `tanh μ(s)` (`B × A`): the one
    /// the trained policy acts with, which the behaviour-cloning term can pull on.
    pub fn sample_with_mean(
        &self,
        g: &mut Graph,
        obs: Var,
        noise: &Matrix,
        trainable: bool,
    ) -> (Var, Var, Var) {
        let (action, log_prob, mu) = self.sample_parts(g, obs, noise, trainable);
        let mean_action = g.tanh(mu);
        (action, log_prob, mean_action)
    }

    /// The deterministic action `tanh μ(s)` alone, taped (`B × A`): what behaviour
    /// cloning fits ([`crate::sac`]'s cloning phase).
    pub fn taped_mean_action(&self, g: &mut Graph, obs: Var, trainable: bool) -> Var {
        let out = self.net.forward(g, obs, trainable);
        let mu = g.slice_cols(out, 0, self.action_dim);
        g.tanh(mu)
    }

    /// `(a, log π(a|s), μ)`: the mean's tanh is taped only where it is used.
    fn sample_parts(
        &self,
        g: &mut Graph,
        obs: Var,
        noise: &Matrix,
        trainable: bool,
    ) -> (Var, Var, Var) {
        let a_dim = self.action_dim;
        assert_eq!(noise.cols(), a_dim, "Actor::sample: noise columns");
        let out = self.net.forward(g, obs, trainable);
        let mu = g.slice_cols(out, 0, a_dim);
        let raw = g.slice_cols(out, a_dim, a_dim);
        let half = 0.5 * (self.log_std_max - self.log_std_min);
        let t = g.tanh(raw);
        let t = g.scale(t, half);
        let log_std = g.add_scalar(t, self.log_std_min + half);
        let std = g.exp(log_std);
        let xi = g.input(noise);
        let spread = g.mul(std, xi);
        let u = g.add(mu, spread);
        let action = g.tanh(u);
        // log(1 − tanh² u) = −2 (u + softplus(−2u) − log 2)
        let m2u = g.scale(u, -2.0);
        let sp = g.softplus(m2u);
        let s = g.add(u, sp);
        let s = g.add_scalar(s, -std::f32::consts::LN_2);
        let log_det = g.scale(s, -2.0);
        let per_dim = g.add(log_std, log_det);
        let per_row = g.row_sum(per_dim);
        // The Gaussian part −½ξ² − ½log 2π does not depend on θ (ξ is fixed): a constant.
        let c = g.input_fn(noise.rows(), 1, |c| {
            for (i, ci) in c.iter_mut().enumerate() {
                *ci = noise
                    .row(i)
                    .iter()
                    .map(|x| -0.5 * x * x - HALF_LN_2PI)
                    .sum();
            }
        });
        let log_prob = g.sub(c, per_row);
        (action, log_prob, mu)
    }

    /// Batch inference (no tape): `action ← a`, `log_prob ← log π(a|s)` for noise `ξ`.
    pub fn sample_batch(
        &self,
        store: &ParamStore,
        obs: &Matrix,
        noise: &Matrix,
        work: &mut MlpWork,
        action: &mut Matrix,
        log_prob: &mut Matrix,
    ) {
        let a_dim = self.action_dim;
        let out = self.net.infer(store, obs, work);
        action.resize(obs.rows(), a_dim);
        log_prob.resize(obs.rows(), 1);
        for i in 0..obs.rows() {
            let (row, xi) = (out.row(i), noise.row(i));
            let mut lp = 0.0;
            for j in 0..a_dim {
                let (a, l) = squashed_gaussian(row[j], self.log_std(row[a_dim + j]), xi[j]);
                action.set(i, j, a);
                lp += l;
            }
            log_prob.as_mut_slice()[i] = lp;
        }
    }

    /// The deterministic action `tanh μ(s)` for one observation.
    pub fn mean_action(&self, store: &ParamStore, obs: &[f32], out: &mut [f32]) {
        self.head_row(store, obs, out, |mu, _| mu.tanh());
    }

    /// A stochastic action `tanh(μ + σ ξ)` for one observation, `ξ` drawn from `rng`.
    pub fn sample_action(
        &self,
        store: &ParamStore,
        obs: &[f32],
        rng: &mut StdRng,
        out: &mut [f32],
    ) {
        self.head_row(store, obs, out, |mu, log_std| {
            let xi: f32 = rng.sample(StandardNormal);
            (mu + log_std.exp() * xi).tanh()
        });
    }

    fn head_row(
        &self,
        store: &ParamStore,
        obs: &[f32],
        out: &mut [f32],
        mut f: impl FnMut(f32, f32) -> f32,
    ) {
        let a_dim = self.action_dim;
        assert_eq!(
            out.len(),
            a_dim,
            "actor: action buffer has {} entries, the agent has {a_dim}",
            out.len()
        );
        // Stack buffer for the common sizes, heap beyond (one allocation per call).
        let mut small = [0.0f32; 64];
        let mut big = Vec::new();
        let head: &mut [f32] = if 2 * a_dim <= small.len() {
            &mut small[..2 * a_dim]
        } else {
            big.resize(2 * a_dim, 0.0);
            &mut big
        };
        self.net.infer_row(store, obs, head);
        for j in 0..a_dim {
            out[j] = f(head[j], self.log_std(head[a_dim + j]));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::Tape;
    use rand::SeedableRng;

    #[test]
    fn taped_and_batch_paths_agree() {
        let mut rng = StdRng::seed_from_u64(1);
        let cfg = SacConfig {
            hidden_units: 16,
            hidden_layers: 2,
            ..SacConfig::default()
        };
        let mut store = ParamStore::new();
        let actor = Actor::new(&mut store, 4, 3, &cfg, &mut rng);
        let obs = Matrix::from_fn(6, 4, |i, j| ((i * 4 + j) as f32).sin());
        let noise = Matrix::from_fn(6, 3, |_, _| rng.sample(StandardNormal));
        let mut tape = Tape::new();
        let mut g = tape.record(&store);
        let o = g.input(&obs);
        let (a, lp) = actor.sample(&mut g, o, &noise, true);
        let (mut a2, mut lp2, mut work) =
            (Matrix::default(), Matrix::default(), MlpWork::default());
        actor.sample_batch(&store, &obs, &noise, &mut work, &mut a2, &mut lp2);
        for (x, y) in g.value(a).as_slice().iter().zip(a2.as_slice()) {
            assert!((x - y).abs() < 1e-5);
        }
        for (x, y) in g.value(lp).as_slice().iter().zip(lp2.as_slice()) {
            assert!((x - y).abs() < 1e-4, "{x} vs {y}");
        }
    }

    #[test]
    fn log_det_form_is_exact_and_finite_far_out() {
        for u in [-3.0f32, -0.5, 0.0, 0.7, 2.5] {
            let direct = (1.0 - u.tanh().powi(2)).ln();
            assert!((log_one_minus_tanh2(u) - direct).abs() < 1e-5, "u = {u}");
        }
        // Where 1 − tanh² u rounds to 0 in f32, the stable form stays finite: ≈ 2 log 2 − 2|u|.
        let far = log_one_minus_tanh2(40.0);
        assert!((far - (2.0 * std::f32::consts::LN_2 - 80.0)).abs() < 1e-3);
    }
}
