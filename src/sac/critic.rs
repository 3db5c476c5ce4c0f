//! A state-action value network `Q_φ([s | a])` (eq. 26): MLP `[obs + A, h, …, h, 1]`.

use rand::rngs::StdRng;

use crate::nn::{Activation, Graph, Matrix, Mlp, MlpWork, ParamId, ParamStore, Var};

use super::SacConfig;

/// One critic (or target critic).
#[derive(Clone, Debug, PartialEq)]
pub struct Critic {
    net: Mlp,
    ids: Vec<ParamId>,
}

impl Critic {
    pub fn new(
        store: &mut ParamStore,
        name: &str,
        obs_dim: usize,
        action_dim: usize,
        cfg: &SacConfig,
        rng: &mut StdRng,
    ) -> Self {
        let mut sizes = vec![obs_dim + action_dim];
        sizes.extend(std::iter::repeat_n(cfg.hidden_units, cfg.hidden_layers));
        sizes.push(1);
        let net = Mlp::new(store, name, &sizes, Activation::Relu, rng);
        Critic {
            ids: net.params(),
            net,
        }
    }

    /// Weight and bias of every layer, in order.
    pub fn params(&self) -> &[ParamId] {
        &self.ids
    }

    /// Taped `Q(s, a)`: `B × 1`. `trainable == false` freezes the critic (the actor loss).
    pub fn q(&self, g: &mut Graph, obs: Var, action: Var, trainable: bool) -> Var {
        let sa = g.concat_cols(obs, action);
        self.net.forward(g, sa, trainable)
    }

    /// Batch inference of `Q` on an already concatenated `[s | a]`.
    pub fn q_batch<'w>(
        &self,
        store: &ParamStore,
        obs_action: &Matrix,
        work: &'w mut MlpWork,
    ) -> &'w Matrix {
        self.net.infer(store, obs_action, work)
    }
}
