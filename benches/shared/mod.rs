//! What several benches build the same way: a shipped scenario's environment, the
//! replayed rule-policy day, the group settings of calls that take seconds.
// Each bench binary compiles this module and uses a part of it.
#![allow(dead_code)]

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use criterion::measurement::WallTime;
use criterion::{BenchmarkGroup, Criterion, SamplingMode};

use rand::rngs::StdRng;
use rl2::env::{AdnEnv, DayChoice, Policy, RulePolicy, Scenario};
use rl2::penalty::{CompiledDesign, PenaltyDesign, PenaltySpec};

/// The environment of the shipped scenario `dir` (e.g. `cases/ieee33`) under a quadratic
/// voltage and a linear branch penalty.
pub fn env_for(dir: &str) -> AdnEnv {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let s = Arc::new(Scenario::load(&root.join(dir)).expect("shipped scenario loads"));
    let pen = bench_penalty(&s);
    AdnEnv::new(s, pen).expect("environment builds")
}

/// The quadratic voltage and linear branch penalty of [`env_for`], on `s`'s limits.
pub fn bench_penalty(s: &Scenario) -> Arc<CompiledDesign> {
    let spec = |f: &str| PenaltySpec {
        formula: f.into(),
        rationale: String::new(),
    };
    let design = PenaltyDesign {
        voltage_penalty: spec("1000 * max(0, v_min - v, v - v_max) ** 2"),
        branch_penalty: spec("10 * max(0, s - s_max) / s_max"),
    };
    Arc::new(CompiledDesign::compile(&design, &s.limits()).expect("formulas compile"))
}

/// The actions of one rule-policy training day on `env`, which benches replay so that
/// only `step` is timed; `env` is left reset to a fresh training day.
pub fn rule_day_actions(env: &mut AdnEnv, rng: &mut StdRng) -> Vec<Vec<f64>> {
    let mut policy = RulePolicy::new();
    let mut action = vec![0.0; env.action_dim()];
    env.reset(DayChoice::Training, rng);
    let mut day_actions = Vec::new();
    while !env.is_done() {
        policy.act(env, &mut action);
        day_actions.push(action.clone());
        env.step(&action);
    }
    env.reset(DayChoice::Training, rng);
    day_actions
}

/// The next step of the replayed `day` (a fresh training day after the last step): what
/// the step benches time. Returns the step's reward.
pub fn replayed_step(env: &mut AdnEnv, rng: &mut StdRng, day: &[Vec<f64>], k: &mut usize) -> f64 {
    if env.is_done() {
        env.reset(DayChoice::Training, rng);
        *k = 0;
    }
    let r = env.step(std::hint::black_box(&day[*k])).final_reward;
    *k += 1;
    r
}

/// A group for calls of seconds (the optimum, an MPC step): flat sampling (the same
/// iteration count in every sample) keeps the run to about ten iterations each, where
/// criterion's linear sampling asks for 55.
pub fn seconds_group<'a>(c: &'a mut Criterion, name: &str) -> BenchmarkGroup<'a, WallTime> {
    let mut g = c.benchmark_group(name);
    g.sample_size(10)
        .sampling_mode(SamplingMode::Flat)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(10));
    g
}
