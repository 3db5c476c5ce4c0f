//! Any policy behind the shield, and the day's count of what the shield did.

use serde::{Deserialize, Serialize};

use super::super::adn::AdnEnv;
use super::super::policy::Policy;
use super::{Shield, ShieldDecision, StepState};

/// What the shield did over a day (or any run of steps).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ShieldSummary {
    pub steps: usize,
    /// Steps whose action the shield changed.
    pub interventions: usize,
    /// Steps where no corrected action inside the device limits removed the violation
    /// (the least-violating one was applied).
    pub unsafe_steps: usize,
    /// Mean ‖applied − proposal‖₂ over the interventions (action space).
    pub mean_action_distance: f64,
    /// Σ (applied − proposal) step cost, k.
    pub cost_change_k: f64,
    /// Power flows the shield solved, its checks included.
    pub power_flows: usize,
}

impl ShieldSummary {
    /// Adds the steps of `other` (another day).
    pub fn add(&mut self, other: &ShieldSummary) {
        let n = (self.interventions + other.interventions).max(1) as f64;
        self.mean_action_distance = (self.mean_action_distance * self.interventions as f64
            + other.mean_action_distance * other.interventions as f64)
            / n;
        self.steps += other.steps;
        self.interventions += other.interventions;
        self.unsafe_steps += other.unsafe_steps;
        self.cost_change_k += other.cost_change_k;
        self.power_flows += other.power_flows;
    }

    pub fn record(&mut self, d: &ShieldDecision) {
        self.steps += 1;
        self.power_flows += d.power_flows;
        if d.intervened {
            let n = self.interventions as f64;
            self.mean_action_distance =
                (self.mean_action_distance * n + d.action_distance) / (n + 1.0);
            self.interventions += 1;
            self.cost_change_k += d.cost_change_k;
        }
        if !d.safe {
            self.unsafe_steps += 1;
        }
    }
}

/// `inner`'s action, corrected by the shield before the environment applies it. The
/// decisions of the steps so far are kept (a day is 96 of them).
pub struct ShieldedPolicy<P> {
    inner: P,
    shield: Shield,
    name: String,
    decisions: Vec<ShieldDecision>,
}

impl<P: Policy> ShieldedPolicy<P> {
    pub fn new(inner: P, shield: Shield) -> Self {
        let name = format!("{}+shield", inner.name());
        ShieldedPolicy {
            inner,
            shield,
            name,
            decisions: Vec::new(),
        }
    }

    /// The decisions since the last [`take_decisions`](Self::take_decisions).
    pub fn decisions(&self) -> &[ShieldDecision] {
        &self.decisions
    }

    /// The decisions so far, leaving none (call between days).
    pub fn take_decisions(&mut self) -> Vec<ShieldDecision> {
        std::mem::take(&mut self.decisions)
    }

    /// The summary of the decisions so far.
    pub fn summary(&self) -> ShieldSummary {
        let mut s = ShieldSummary::default();
        for d in &self.decisions {
            s.record(d);
        }
        s
    }
}

impl<P: Policy> Policy for ShieldedPolicy<P> {
    fn act(&mut self, env: &AdnEnv, action: &mut [f64]) {
        self.inner.act(env, action);
        let d = self.shield.apply(&StepState::of(env), action);
        self.decisions.push(d);
    }
    fn name(&self) -> &str {
        &self.name
    }
}
