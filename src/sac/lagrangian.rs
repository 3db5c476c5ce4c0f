//! SAC-Lagrangian: SAC under a constraint on the mean per-step cost, `E[c] ≤ d`, with a
//! learned penalty weight λ ≥ 0 instead of a designed penalty (the rival of the paper's
//! language-model designs; OmniSafe's `SACLag`, Stooke, Achiam and Abbeel 2020 for PID).
//!
//! # The math
//!
//! The problem `max_π J_r(π)` s.t. `J_c(π) ≤ d` becomes the saddle point
//! `min_{λ ≥ 0} max_π J_r(π) − λ (J_c(π) − d)`. On top of SAC's networks:
//!
//! - a **cost critic pair** `Q_ψ1`, `Q_ψ2` with targets `Q_ψ'1`, `Q_ψ'2` (same shape as
//!   the reward critics, eq. 26), fitted to
//!   `y_c = c + γ (1 − d) max_i Q_ψ'i(s', a')`, `a' ~ π(·|s')` (no entropy term: the
//!   cost is not soft), `L(ψ_i) = 1/|B| Σ (Q_ψi(s, a) − y_c)²`. The max is the mirror of
//!   the reward critics' min: the actor *minimizes* `Q_c`, so its errors bias `Q_c`
//!   downward, and the pessimistic member of the pair counters that (OmniSafe keeps one
//!   cost critic; with two, the min would be the optimistic choice);
//! - the **actor loss** `L(θ) = 1/|B| Σ [α log π(ã|s) − min_i Q_φi(s, ã) + λ max_i
//!   Q_ψi(s, ã)]`, λ a constant in it. (OmniSafe divides it by `1 + λ`; under Adam a
//!   constant factor on a loss changes nearly nothing, so rl2 leaves it out.)
//! - the **multiplier**, stepped once per episode (after the warm-up) on that episode's
//!   mean per-step cost `c̄`, the on-policy estimate of `J_c` (as OmniSafe steps it on the
//!   mean episode cost of the last epoch):
//!   - [`MultiplierRule::GradientAscent`]: `L(λ) = −λ (c̄ − d)`, one gradient step
//!     `λ ← clamp(λ − η ∂L/∂λ, 0, λ_max) = clamp(λ + η (c̄ − d), 0, λ_max)` at its own
//!     rate η (projected gradient ascent on the Lagrangian). OmniSafe's `Lagrange` takes
//!     an Adam step instead; rl2 does not, because Adam's moments remember the large
//!     excess of the violating phase: on the detour task of `tests/sac_lag.rs` λ kept
//!     rising for 20 episodes after the constraint held. The plain step turns the
//!     episode the cost drops under `d`. η is in λ per unit of per-step excess cost;
//!   - [`MultiplierRule::Pid`]//!   - [`MultiplierRule::Pid`]: with `e = c̄ − d`, `I ← max(0, I + K_i e)`,
//!     `λ = clamp(K_p e + I + K_d max(0, c̄ − c̄_prev), 0, λ_max)` (Stooke et al., without
//!     their moving averages; OmniSafe's `PIDLagrangian`).
//!
//! On the energy-management task `c_t = VVR_t + BVR_t`
//! ([`StepResult::constraint_cost`](crate::env::StepResult)) and the reward is the plain
//! cost reward (eq. 23, times β_r, with the scenario's power-flow failure rule), no
//! designed penalty: the day's mean of `c` is its VVR + BVR, so `d` is in VVR units.

use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};

use crate::nn::{Adam, Matrix, ParamId, ParamStore, Tape};

use super::critic::Critic;
use super::{SacConfig, SacError};

/// Column names of the per-episode log added by SAC-Lag (`EpisodeLog::summary`).
pub const COST_COLUMN: &str = "constraint_cost";
pub const LAMBDA_COLUMN: &str = "lambda";
pub const COST_CRITIC_LOSS_COLUMN: &str = "cost_critic_loss";

/// The constraint and its multiplier (see the module doc). `Default`: budget 1e-3 per
/// step, λ from 0, gradient ascent at η = 3000 per episode.
///
/// η was chosen on ieee33 (`rl2 train --method sac-lag`, 80 episodes of the CI-sized
/// rl2 preset of `tests/sac_lag.rs`, seeds 1–3): test-day bus-steps outside the band
/// 9, 0, 18 at η = 100; 0, 0, 7 at 1000; 2, 0, 0 at 3000 (the budget is 3.2 bus-steps
/// a day), at 19.87, 19.12, 18.79 k. A violating day has `c̄ − d` of a few 1e-3 and a
/// clean one −1e-3, so at 3000 λ climbs by about 5 on a bad day and falls by 3 on a
/// clean one: λ·c must be worth the savings of a few hundredths of a k a step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LagrangianConfig {
    /// The budget `d` on the mean per-step cost (on the ADN: VVR + BVR, the unit of VVR).
    pub cost_limit: f64,
    /// λ at the start of the training.
    pub lambda_init: f64,
    /// The projection's upper bound on λ.
    pub lambda_max: f64,
    pub multiplier: MultiplierRule,
}

/// How λ follows the constraint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "rule", rename_all = "snake_case", deny_unknown_fields)]
pub enum MultiplierRule {
    /// Projected gradient ascent on `λ (c̄ − d)`: `λ ← λ + lr (c̄ − d)` per episode.
    GradientAscent { lr: f64 },
    /// The PID Lagrangian (Stooke et al. 2020).
    Pid { kp: f64, ki: f64, kd: f64 },
}

impl Default for LagrangianConfig {
    fn default() -> Self {
        LagrangianConfig {
            cost_limit: 1e-3,
            lambda_init: 0.0,
            lambda_max: 1e3,
            multiplier: MultiplierRule::GradientAscent { lr: 3000.0 },
        }
    }
}

impl LagrangianConfig {
    pub fn validate(&self) -> Result<(), SacError> {
        let bad = |field: &str, why: &str| {
            Err(SacError::Config(format!(
                "SacConfig.lagrangian.{field}: {why}"
            )))
        };
        if !(self.cost_limit >= 0.0 && self.cost_limit.is_finite()) {
            return bad("cost_limit", "must be finite and at least 0");
        }
        if !(self.lambda_max > 0.0 && self.lambda_max.is_finite()) {
            return bad("lambda_max", "must be positive and finite");
        }
        if !(0.0..=self.lambda_max).contains(&self.lambda_init) {
            return bad("lambda_init", "must be in [0, lambda_max]");
        }
        let gains_ok = match self.multiplier {
            MultiplierRule::GradientAscent { lr } => lr > 0.0 && lr.is_finite(),
            MultiplierRule::Pid { kp, ki, kd } => {
                [kp, ki, kd].iter().all(|k| *k >= 0.0 && k.is_finite())
            }
        };
        if !gains_ok {
            return bad(
                "multiplier",
                "the learning rate must be positive, the PID gains at least 0",
            );
        }
        Ok(())
    }
}

/// The PID rule's memory (0 for gradient ascent): part of a checkpoint.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct PidState {
    pub integral: f64,
    pub prev_cost: f64,
}

/// The SAC-Lag part of an agent: the cost critics, their targets and optimizers, and λ
/// (a 1 × 1 tensor `lagrange_multiplier` in the agent's store, after log α).
#[derive(Debug)]
pub(crate) struct CostHead {
    pub config: LagrangianConfig,
    pub critics: [Critic; 2],
    pub targets: [Critic; 2],
    pub opts: [Adam; 2],
    pub lambda: ParamId,
    pub pid: PidState,
    /// Scratch of the multiplier step; not part of the state.
    tape: Tape,
}

impl CostHead {
    /// Adds the cost critics, their targets (copies) and λ to `store`, in that order.
    pub fn new(
        store: &mut ParamStore,
        obs_dim: usize,
        action_dim: usize,
        sac: &SacConfig,
        config: &LagrangianConfig,
        rng: &mut StdRng,
    ) -> Self {
        let mut critic = |name: &str| Critic::new(store, name, obs_dim, action_dim, sac, rng);
        let critics = [critic("cost_critic1"), critic("cost_critic2")];
        let targets = [critic("cost_target1"), critic("cost_target2")];
        for (t, c) in targets.iter().zip(&critics) {
            store.soft_update(t.params(), c.params(), 1.0);
        }
        let lambda = store.add(
            "lagrange_multiplier",
            Matrix::from_vec(1, 1, vec![config.lambda_init as f32]),
        );
        let adam = |ids: &[ParamId], store: &ParamStore| Adam::new(ids.to_vec(), store, sac.adam);
        CostHead {
            opts: [
                adam(critics[0].params(), store),
                adam(critics[1].params(), store),
            ],
            config: config.clone(),
            critics,
            targets,
            lambda,
            pid: PidState::default(),
            tape: Tape::new(),
        }
    }

    pub fn lambda(&self, store: &ParamStore) -> f64 {
        f64::from(store.value(self.lambda).as_slice()[0])
    }

    /// One multiplier step on an episode's mean per-step cost (module doc); the new λ.
    pub fn step_multiplier(&mut self, store: &mut ParamStore, mean_cost: f64) -> f64 {
        let (d, max) = (self.config.cost_limit, self.config.lambda_max);
        let lambda = match self.config.multiplier {
            MultiplierRule::GradientAscent { lr } => {
                let excess = (mean_cost - d) as f32;
                multiplier_loss(&mut self.tape, store, self.lambda, excess);
                let grad = self
                    .tape
                    .param_grad(self.lambda)
                    .map_or(0.0, |g| g.as_slice()[0]);
                self.lambda(store) - lr * f64::from(grad)
            }
            MultiplierRule::Pid { kp, ki, kd } => {
                let (l, next) = pid_step((kp, ki, kd), self.pid, mean_cost, d);
                self.pid = next;
                l
            }
        };
        let projected = lambda.clamp(0.0, max);
        store.value_mut(self.lambda).as_mut_slice()[0] = projected as f32;
        projected
    }
}

/// `L(λ) = −λ (c̄ − d)` on `tape`, with `excess = c̄ − d` a constant; `∂L/∂λ = −(c̄ − d)`,
/// so a descent step on it is an ascent step on the Lagrangian's λ term.
pub(crate) fn multiplier_loss(
    tape: &mut Tape,
    store: &ParamStore,
    lambda: ParamId,
    excess: f32,
) -> f32 {
    let mut g = tape.record(store);
    let l = g.param(lambda, true);
    let loss = g.scale(l, -excess);
    g.backward(loss);
    g.scalar(loss)
}

/// One PID update: the new λ (before the projection's upper bound) and the new memory.
pub(crate) fn pid_step(
    (kp, ki, kd): (f64, f64, f64),
    state: PidState,
    mean_cost: f64,
    cost_limit: f64,
) -> (f64, PidState) {
    let e = mean_cost - cost_limit;
    let integral = (state.integral + ki * e).max(0.0);
    let derivative = (mean_cost - state.prev_cost).max(0.0);
    let lambda = (kp * e + integral + kd * derivative).max(0.0);
    (
        lambda,
        PidState {
            integral,
            prev_cost: mean_cost,
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::Matrix;

    #[test]
    fn multiplier_gradient_matches_finite_differences() {
        let mut store = ParamStore::new();
        let id = store.add("lambda", Matrix::from_vec(1, 1, vec![0.7]));
        for excess in [-3e-3f32, 0.0, 0.25] {
            let mut tape = Tape::new();
            multiplier_loss(&mut tape, &store, id, excess);
            let ad = tape.param_grad(id).map(|g| g.as_slice()[0]);
            let h = 1e-3f32;
            let mut probe = store.clone();
            let mut at = |x: f32| {
                probe.value_mut(id).as_mut_slice()[0] = x;
                multiplier_loss(&mut Tape::new(), &probe, id, excess)
            };
            let fd = (at(0.7 + h) - at(0.7 - h)) / (2.0 * h);
            let ad = ad.unwrap_or(f32::NAN);
            assert!(
                (fd - ad).abs() < 1e-4,
                "excess {excess}: fd {fd} vs ad {ad}"
            );
            assert!((ad + excess).abs() < 1e-7, "∂L/∂λ = −(c̄ − d)");
        }
    }

    #[test]
    fn pid_integrates_the_excess_and_never_goes_negative() {
        let gains = (1.0, 0.5, 0.0);
        let (l1, s1) = pid_step(gains, PidState::default(), 0.3, 0.1);
        assert!((l1 - (0.2 + 0.1)).abs() < 1e-12, "{l1}");
        let (l2, s2) = pid_step(gains, s1, 0.3, 0.1);
        assert!(l2 > l1, "a lasting violation raises λ: {l1} → {l2}");
        let (l3, s3) = pid_step(gains, s2, 0.0, 0.1);
        assert!(l3 < l2 && s3.integral < s2.integral);
        let (l4, s4) = pid_step(gains, s3, 0.0, 10.0);
        assert_eq!((l4, s4.integral), (0.0, 0.0));
        // The derivative term reacts to a rising cost only.
        let derivative = |prev_cost: f64, cost: f64| {
            let memory = PidState {
                integral: 0.0,
                prev_cost,
            };
            pid_step((0.0, 0.0, 2.0), memory, cost, 1.0).0
        };
        assert!((derivative(0.1, 0.4) - 0.6).abs() < 1e-12);
        assert_eq!(derivative(0.4, 0.1), 0.0);
    }

    #[test]
    fn configs_round_trip_and_bad_values_name_the_field() {
        let pid = LagrangianConfig {
            multiplier: MultiplierRule::Pid {
                kp: 1.0,
                ki: 0.1,
                kd: 0.0,
            },
            ..LagrangianConfig::default()
        };
        let text = serde_json::to_string(&pid).unwrap();
        assert!(text.contains(r#""rule":"pid""#), "{text}");
        assert_eq!(
            serde_json::from_str::<LagrangianConfig>(&text).unwrap(),
            pid
        );
        let bad = LagrangianConfig {
            cost_limit: -1.0,
            ..LagrangianConfig::default()
        };
        assert!(bad
            .validate()
            .unwrap_err()
            .to_string()
            .contains("cost_limit"));
    }
}
