//! Deterministic actors for testing: one trained agent, or several acting as one.
//!
//! An ensemble's action is the mean of its members' deterministic actions `tanh μ_k(s)`.
//! Seeds of the same preset differ on days none of them trained on (a campaign's five
//! clones of one teacher spread by 0.01–0.02 k a day over the validation days); the mean of
//! their actions averages that part of the error out, at one forward pass per member
//! (microseconds each).

use crate::env::ActionMap;

use super::{SacAgent, SacError};

/// What the deterministic test of a policy needs: its sizes, how its actions read, and
/// its action in [−1, 1] for an observation.
pub trait DeterministicActor {
    fn obs_dim(&self) -> usize;
    fn action_dim(&self) -> usize;
    fn action_map(&self) -> ActionMap;
    /// `out` has `action_dim` entries, each in [−1, 1].
    fn act_deterministic(&self, obs: &[f32], out: &mut [f32]);
}

impl DeterministicActor for SacAgent {
    fn obs_dim(&self) -> usize {
        SacAgent::obs_dim(self)
    }
    fn action_dim(&self) -> usize {
        SacAgent::action_dim(self)
    }
    fn action_map(&self) -> ActionMap {
        self.config.action_map
    }
    fn act_deterministic(&self, obs: &[f32], out: &mut [f32]) {
        SacAgent::act_deterministic(self, obs, out)
    }
}

/// Agents of the same observation, action and action map acting as one: the mean of
/// their deterministic actions.
pub struct AgentEnsemble {
    members: Vec<SacAgent>,
}

impl AgentEnsemble {
    /// An error when `members` is empty or they do not act on the same task.
    pub fn new(members: Vec<SacAgent>) -> Result<Self, SacError> {
        let Some(first) = members.first() else {
            return Err(SacError::Mismatch(
                "an ensemble needs at least one agent".into(),
            ));
        };
        let shape = |a: &SacAgent| (a.obs_dim(), a.action_dim(), a.config.action_map);
        let want = shape(first);
        if let Some((k, other)) = members.iter().enumerate().find(|(_, a)| shape(a) != want) {
            let got = shape(other);
            return Err(SacError::Mismatch(format!(
                "ensemble member {} takes {} observations and gives {} actions under the \
                 `{:?}` action map; member 1 takes {}, gives {} under `{:?}`",
                k + 1,
                got.0,
                got.1,
                got.2,
                want.0,
                want.1,
                want.2
            )));
        }
        Ok(AgentEnsemble { members })
    }
}

impl DeterministicActor for AgentEnsemble {
    fn obs_dim(&self) -> usize {
        self.members[0].obs_dim()
    }
    fn action_dim(&self) -> usize {
        self.members[0].action_dim()
    }
    fn action_map(&self) -> ActionMap {
        self.members[0].config.action_map
    }
    fn act_deterministic(&self, obs: &[f32], out: &mut [f32]) {
        let (first, rest) = self
            .members
            .split_first()
            .expect("new() refuses no members");
        first.act_deterministic(obs, out);
        if rest.is_empty() {
            // One agent (every plain `rl2 test`): its own action, nothing allocated.
            return;
        }
        // A handful of actions per step: the scratch row is not worth keeping.
        let mut one = vec![0f32; out.len()];
        for agent in rest {
            agent.act_deterministic(obs, &mut one);
            for (o, x) in out.iter_mut().zip(&one) {
                *o += x;
            }
        }
        let n = self.members.len() as f32;
        for o in out.iter_mut() {
            *o /= n;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sac::SacConfig;
    use rand::rngs::StdRng;
    use rand::SeedableRng;

    fn agent(seed: u64, obs: usize, config: &SacConfig) -> SacAgent {
        SacAgent::new(obs, 3, config, &mut StdRng::seed_from_u64(seed)).unwrap()
    }

    /// A network small enough to build in microseconds.
    fn small() -> SacConfig {
        SacConfig {
            hidden_units: 16,
            hidden_layers: 2,
            ..SacConfig::default()
        }
    }

    #[test]
    fn the_ensembles_action_is_the_mean_of_its_members() {
        let config = small();
        let (a, b) = (agent(1, 5, &config), agent(2, 5, &config));
        let obs = [0.3f32, -0.2, 0.9, 0.0, -1.0];
        let (mut xa, mut xb, mut xe) = ([0f32; 3], [0f32; 3], [0f32; 3]);
        a.act_deterministic(&obs, &mut xa);
        b.act_deterministic(&obs, &mut xb);
        assert_ne!(xa, xb, "two seeds should act differently");
        let ensemble = AgentEnsemble::new(vec![a, b]).unwrap();
        ensemble.act_deterministic(&obs, &mut xe);
        for k in 0..3 {
            assert!(
                (xe[k] - (xa[k] + xb[k]) / 2.0).abs() < 1e-6,
                "{xe:?} {xa:?} {xb:?}"
            );
        }
        // One member acts as itself.
        let single = AgentEnsemble::new(vec![agent(1, 5, &config)]).unwrap();
        single.act_deterministic(&obs, &mut xe);
        assert_eq!(xe, xa);
    }

    #[test]
    fn members_of_other_tasks_are_refused() {
        let config = small();
        let e = AgentEnsemble::new(vec![agent(1, 5, &config), agent(2, 6, &config)]);
        let msg = e.err().expect("sizes differ").to_string();
        assert!(msg.contains("member 2 takes 6 observations"), "{msg}");
        let exact = SacConfig {
            action_map: ActionMap::SetpointsExact,
            ..config.clone()
        };
        let e = AgentEnsemble::new(vec![agent(1, 5, &config), agent(2, 5, &exact)]);
        assert!(e.is_err());
        assert!(AgentEnsemble::new(vec![]).is_err());
    }
}
