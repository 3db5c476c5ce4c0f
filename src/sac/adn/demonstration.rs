//! Demonstrations for the learner: a demonstrator's set-points on named days (rl2's
//! use: the optimum of each training day, made by `paper`, which owns the optimiser),
//! played through the task so that each transition carries the task's own observation,
//! reward and discount, exactly as the agent's would (n-step returns too, with the
//! learner's n).

use rand::rngs::StdRng;
use rand::SeedableRng;

use crate::env::{Day, DayChoice, Setpoints};

use super::{AdnTask, Environment, ReplayBuffer};
use crate::sac::nstep::NStepWindow;

/// One day as a demonstrator played it: the set-points of every step.
#[derive(Clone, Debug, PartialEq)]
pub struct Demonstration {
    pub day: Day,
    /// What was applied at each step (what drives the day).
    pub setpoints: Vec<Setpoints>,
    /// What the demonstrator chose at each step, where that is not what was applied
    /// (DART's noise-driven days); `None`: the applied set-points are the labels. The
    /// stored transition carries the label as its action (for behaviour cloning) and
    /// the applied action's reward and next state.
    pub labels: Option<Vec<Setpoints>>,
    /// Which steps are demonstrated (an MPC that solves every K-th step only: its
    /// solved steps); the others drive the day and add their rewards to the n-step
    /// returns before them, but are not stored. `None`: every step.
    pub labelled: Option<Vec<bool>>,
}

/// The transitions of `demos` on `task` (its environment is left at the end of the last
/// day; a training resets it before its first episode).
pub(super) fn play(task: &mut AdnTask<'_>, demos: &[Demonstration]) -> ReplayBuffer {
    let (o, a) = (task.observation_dim(), task.action_dim());
    let capacity = demos
        .iter()
        .map(|d| d.setpoints.len())
        .sum::<usize>()
        .max(1);
    let mut buffer = ReplayBuffer::new(capacity, o, a);
    let (mut obs, mut next_obs) = (vec![0f32; o], vec![0f32; o]);
    let (mut action, mut raw) = (vec![0f64; a], vec![0f64; a]);
    let (mut action_f32, mut label_f32) = (vec![0f32; a], vec![0f32; a]);
    // The learner's own action for a set-point (its map, e.g. DG P relative to the
    // balance point), so that cloning it and the critic's Q read it as the actor's.
    let mut learner_action = |task: &AdnTask<'_>, sp: &Setpoints, out: &mut [f32]| {
        task.env
            .scenario()
            .devices
            .setpoints_to_action(sp, &mut action);
        task.env.learner_action(task.action_map, &action, &mut raw);
        for (x, v) in out.iter_mut().zip(&raw) {
            *x = *v as f32;
        }
    };
    let mut window = NStepWindow::new(task.n_step, task.gamma);
    for demo in demos {
        // A named day has no noise: the generator is never drawn from.
        task.start(
            DayChoice::Named(demo.day),
            &mut StdRng::seed_from_u64(0),
            &mut obs,
        );
        for (k, sp) in demo.setpoints.iter().enumerate() {
            learner_action(task, sp, &mut action_f32);
            let shown = match demo.labels.as_ref().and_then(|l| l.get(k)) {
                Some(label) => {
                    learner_action(task, label, &mut label_f32);
                    &label_f32
                }
                None => &action_f32,
            };
            let out = task.step(&action_f32, &mut next_obs);
            let last = k + 1 == demo.setpoints.len();
            let over = out.terminated || out.truncated || last;
            let keep = demo
                .labelled
                .as_ref()
                .is_none_or(|l| l.get(k).copied().unwrap_or(true));
            let step = (&obs[..], &shown[..], out.reward, out.cost, &next_obs[..]);
            window.push_kept(&mut buffer, step, out.terminated, over, keep);
            std::mem::swap(&mut obs, &mut next_obs);
            if over {
                break;
            }
        }
    }
    buffer
}
