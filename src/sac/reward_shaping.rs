//! What the learner is rewarded with on the energy-management task: the final reward r'
//! of eq. (24), optionally transformed in ways that leave the best policy unchanged.
//! Only training sees the transformed reward; every test, table and figure reports the
//! physical cost and violations.
//!
//! With `φ_t` the potential of the state before step t (below) and `b_t` the exogenous
//! cost of step t ([`StepResult::exogenous_cost_k`](crate::env::StepResult)):
//!
//! ```text
//! r̃_t = scale · ( r'_t + [b_t] + [γ φ_{t+1} − φ_t] )
//! ```
//!
//! - **Input-driven baseline** `b_t` (Mao et al., ICLR 2019): buying the step's net load
//!   at the step's price is a cost no action changes. Adding it back leaves the critic
//!   only the savings to learn (a few hundredths of a k per step instead of a quarter):
//!   the day's Q spread shrinks from about 25 k to about 7 k on ieee33, while the
//!   differences between actions stay the same.
//! - **Storage potential** (Ng, Harada and Russell 1999): `φ = Σ_k (SOC_k − SOC_min,k)
//!   · E_k · η_k · ρ̂_t`, the usable stored energy valued at the dearest buy price still
//!   to come today `ρ̂_t = max_{τ ≥ t} ρ_buy(τ)`, and `φ = 0` once the day is over (or the
//!   power flow failed). Charging at night is then rewarded at once instead of 8–12
//!   hours later; a potential-based term changes no policy's ranking.
//! - **Day end terminal**: the step after 23:45 is an absorbing state (no bootstrap).
//!   The day is the whole task (the next episode starts a new day at SOC 0.5), so the
//!   value past the last step is exactly 0; the default of the generic loop, a
//!   time-limit truncation, asks the critic to guess it.
//! - **Scale**: multiplies everything (with a fixed α this is the entropy weight's
//!   reciprocal: scale 10 with α = 0.04 is α = 0.004 on the unscaled reward).

use serde::{Deserialize, Serialize};

use crate::env::AdnEnv;

use super::SacError;

/// The transformations of the learning reward (see the module doc). `Default` is the
/// paper's plain r'.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RewardShaping {
    /// Multiplies the learning reward (paper: 1).
    pub scale: f64,
    /// Add back the exogenous cost of the step's net load.
    pub exogenous_baseline: bool,
    /// Potential-based shaping with the value of the stored energy.
    pub storage_potential: bool,
    /// The end of the day is terminal rather than a truncation.
    pub day_end_terminal: bool,
}

impl Default for RewardShaping {
    fn default() -> Self {
        RewardShaping {
            scale: 1.0,
            exogenous_baseline: false,
            storage_potential: false,
            day_end_terminal: false,
        }
    }
}

impl RewardShaping {
    pub fn validate(&self) -> Result<(), SacError> {
        if !(self.scale > 0.0 && self.scale.is_finite()) {
            return Err(SacError::Config(format!(
                "RewardShaping.scale: must be positive and finite (got {})",
                self.scale
            )));
        }
        Ok(())
    }

    /// True when the learner's reward is the paper's r' unchanged.
    pub fn is_identity(&self) -> bool {
        *self == RewardShaping::default()
    }
}

/// The storage potential φ of `env`'s state before its next step, in k.
pub fn storage_potential_k(env: &AdnEnv) -> f64 {
    if env.is_done() {
        return 0.0;
    }
    let t = env.step_index();
    let dearest = env
        .profile()
        .buy_price_per_kwh
        .get(t..)
        .unwrap_or(&[])
        .iter()
        .copied()
        .fold(0.0, f64::max);
    let usable_mwh: f64 = env
        .scenario()
        .devices
        .batteries
        .iter()
        .zip(env.soc_frac())
        .map(|(b, &soc)| (soc - b.soc_min_frac).max(0.0) * b.energy_mwh * b.efficiency)
        .sum();
    // price per kWh × MWh = thousands (the cost unit of `env::cost`).
    dearest * usable_mwh
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{DayChoice, NoPenalty, Scenario};
    use rand::SeedableRng;
    use std::sync::Arc;

    fn env() -> AdnEnv {
        let s = Arc::new(Scenario::load(std::path::Path::new("cases/ieee33")).unwrap());
        AdnEnv::new(s, Arc::new(NoPenalty)).unwrap()
    }

    #[test]
    fn potential_values_usable_energy_at_the_dearest_price_ahead() {
        let mut env = env();
        let mut rng = rand::rngs::StdRng::seed_from_u64(0);
        let day = env.scenario().test_day();
        env.reset(DayChoice::Named(day), &mut rng);
        // SOC 0.5 of 2 MWh, SOC_min 0.1, η 0.95, two batteries; 1.00/kWh is still ahead.
        let want = 2.0 * (0.5 - 0.1) * 2.0 * 0.95 * 1.0;
        assert!((storage_potential_k(&env) - want).abs() < 1e-9);
        // After 21:00 the dearest price left is 0.60 (21:00–22:00), after 22:00 0.30.
        // Action 0 is mid-range: batteries idle at 0 MW, so the SOC stays 0.5.
        let bess_idle = vec![0.0; env.action_dim()];
        while env.step_index() < 84 {
            env.step(&bess_idle);
        }
        let soc: f64 = env.soc_frac().iter().map(|s| s - 0.1).sum();
        assert!((storage_potential_k(&env) - soc * 2.0 * 0.95 * 0.6).abs() < 1e-9);
        while !env.is_done() {
            env.step(&bess_idle);
        }
        assert_eq!(storage_potential_k(&env), 0.0);
    }
}
