//! The SAC agent: networks, targets, optimizers, and acting.
//!
//! All tensors live in one [`ParamStore`], in this order: actor, critic 1, critic 2,
//! target 1, target 2, log α, for SAC-Lag cost critic 1, 2, cost target 1, 2, λ, and
//! with `policy_average_tau` the actor's average last. Targets start as copies of the
//! critics, the average as a copy of the actor.

use rand::rngs::StdRng;
use rand::SeedableRng;

use crate::nn::{Adam, Matrix, ParamId, ParamStore};

use super::actor::Actor;
use super::critic::Critic;
use super::lagrangian::CostHead;
use super::update::UpdateWork;
use super::{SacConfig, SacError};

/// A soft actor-critic agent (see the module doc for the math).
#[derive(Debug)]
pub struct SacAgent {
    pub(crate) config: SacConfig,
    pub(crate) obs_dim: usize,
    pub(crate) action_dim: usize,
    pub(crate) store: ParamStore,
    pub(crate) actor: Actor,
    pub(crate) critics: [Critic; 2],
    pub(crate) targets: [Critic; 2],
    pub(crate) log_alpha: ParamId,
    pub(crate) actor_opt: Adam,
    pub(crate) critic_opts: [Adam; 2],
    pub(crate) alpha_opt: Adam,
    /// SAC-Lag's cost critics and multiplier (`config.lagrangian`).
    pub(crate) cost: Option<CostHead>,
    /// The Polyak average of the actor's weights (`config.policy_average_tau`), the
    /// deterministic policy's weights when present.
    pub(crate) policy_average: Option<Actor>,
    /// Critic updates done so far (the actor steps on every `policy_update_every`-th).
    pub(crate) updates: u64,
    /// Scratch of the update step (tapes, batch buffers); not part of the state.
    pub(crate) work: Box<UpdateWork>,
}

impl SacAgent {
    /// A new agent for `obs_dim` observations and `action_dim` actions in `[−1, 1]`,
    /// networks initialized from `rng`.
    pub fn new(
        obs_dim: usize,
        action_dim: usize,
        config: &SacConfig,
        rng: &mut StdRng,
    ) -> Result<Self, SacError> {
        config.validate()?;
        if obs_dim == 0 || action_dim == 0 {
            return Err(SacError::Mismatch(format!(
                "SAC needs at least one observation and one action (got {obs_dim} and {action_dim})"
            )));
        }
        let mut store = ParamStore::new();
        let actor = Actor::new(&mut store, obs_dim, action_dim, config, rng);
        let critics = [
            Critic::new(&mut store, "critic1", obs_dim, action_dim, config, rng),
            Critic::new(&mut store, "critic2", obs_dim, action_dim, config, rng),
        ];
        let targets = [
            Critic::new(&mut store, "target1", obs_dim, action_dim, config, rng),
            Critic::new(&mut store, "target2", obs_dim, action_dim, config, rng),
        ];
        for i in 0..2 {
            store.soft_update(targets[i].params(), critics[i].params(), 1.0);
        }
        let log_alpha = store.add(
            "log_alpha",
            Matrix::from_vec(1, 1, vec![(config.alpha as f32).ln()]),
        );
        let cost = config
            .lagrangian
            .as_ref()
            .map(|l| CostHead::new(&mut store, obs_dim, action_dim, config, l, rng));
        // Drawn from a stream of its own (and overwritten at once), so that turning the
        // average on changes no other initial weight nor the caller's `rng`.
        let policy_average = (config.policy_average_tau > 0.0).then(|| {
            let mut scratch = StdRng::seed_from_u64(0);
            let avg = Actor::named(
                &mut store,
                "actor_average",
                obs_dim,
                action_dim,
                config,
                &mut scratch,
            );
            store.soft_update(avg.params(), actor.params(), 1.0);
            avg
        });
        let adam =
            |ids: &[ParamId], store: &ParamStore| Adam::new(ids.to_vec(), store, config.adam);
        Ok(SacAgent {
            actor_opt: adam(actor.params(), &store),
            critic_opts: [
                adam(critics[0].params(), &store),
                adam(critics[1].params(), &store),
            ],
            alpha_opt: adam(&[log_alpha], &store),
            config: config.clone(),
            obs_dim,
            action_dim,
            store,
            actor,
            critics,
            targets,
            log_alpha,
            cost,
            policy_average,
            updates: 0,
            work: Box::default(),
        })
    }

    /// An agent with this structure and arbitrary weights, to be overwritten by a file.
    pub(crate) fn skeleton(
        obs_dim: usize,
        action_dim: usize,
        config: &SacConfig,
    ) -> Result<Self, SacError> {
        SacAgent::new(obs_dim, action_dim, config, &mut StdRng::seed_from_u64(0))
    }

    /// The deterministic policy `tanh μ(s)` (testing); `out` has `action_dim` entries.
    /// No tape; allocates nothing after the first call on a thread. With
    /// `policy_average_tau`, μ is the averaged actor's.
    pub fn act_deterministic(&self, obs: &[f32], out: &mut [f32]) {
        self.deterministic_actor()
            .mean_action(&self.store, obs, out);
    }

    /// The actor whose mean is the deterministic policy: the average, where there is one.
    pub fn deterministic_actor(&self) -> &Actor {
        self.policy_average.as_ref().unwrap_or(&self.actor)
    }

    /// A stochastic action `tanh(μ + σ ξ)`, `ξ ~ N(0, I)` from `rng` (exploration).
    pub fn act(&self, obs: &[f32], rng: &mut StdRng, out: &mut [f32]) {
        self.actor.sample_action(&self.store, obs, rng, out);
    }

    /// The current temperature α.
    pub fn alpha(&self) -> f64 {
        if self.config.auto_alpha {
            (self.store.value(self.log_alpha).as_slice()[0] as f64).exp()
        } else {
            self.config.alpha
        }
    }

    /// The Lagrange multiplier λ of SAC-Lag (`None` for plain SAC).
    pub fn lambda(&self) -> Option<f64> {
        self.cost.as_ref().map(|c| c.lambda(&self.store))
    }

    /// SAC-Lag: one step of λ on an episode's mean per-step cost (see
    /// [`lagrangian`](super::lagrangian)); the new λ. Plain SAC: nothing, `None`.
    pub fn update_multiplier(&mut self, mean_cost: f64) -> Option<f64> {
        let store = &mut self.store;
        self.cost
            .as_mut()
            .map(|c| c.step_multiplier(store, mean_cost))
    }

    pub fn config(&self) -> &SacConfig {
        &self.config
    }

    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    pub fn action_dim(&self) -> usize {
        self.action_dim
    }

    /// Critic updates done so far.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// Every tensor of the agent (actor, critics, targets, log α), by name.
    pub fn params(&self) -> &ParamStore {
        &self.store
    }

    pub fn actor(&self) -> &Actor {
        &self.actor
    }
}
