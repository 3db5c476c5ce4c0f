//! How rl2's costs grow with the feeder: the same seven measurements on every scenario,
//! from 33 to about 1,000 buses (the README's scaling table).
//!
//! Per scenario (`<name>` = the scenario's name):
//! * `scaling-pf/<name>`: one warm-start AC power flow of the scenario's network, the
//!   load alternating between 100 % and 99 % of the case's (Newton iterations of a
//!   15-minute step, as `benches/powerflow.rs` does);
//! * `scaling-pf-flat/<name>`: the same from a flat start (power-grid-model has no warm
//!   start: the comparison beside `benches/compare/pgm_powerflow.py`);
//! * `scaling-env/<name>`: one environment step (mapping, power flow, penalties,
//!   metrics, observation) under a replayed rule-policy day;
//! * `scaling-sac/<name>`: one SAC update (critics, and the actor every second update:
//!   the mean of a pair) at the scenario's observation and action sizes, batch 256,
//!   3 × 256 units, the two batch shards on two threads;
//! * `scaling-episode/<name>`: one training episode after the warm-up: 96 steps of a
//!   stochastic action, an environment step, a replay push and an update;
//! * `scaling-shield/<name>`: the shield's check of a safe proposal (one power flow);
//! * `scaling-optimum/<name>`: the in-process optimum of the test day (Clarabel);
//! * `scaling-mpc/<name>`: one MPC step at 00:00 (a 96-step horizon), persistence.
//!
//! The shipped ieee33, ieee69, case141 and simbench-mv-rural scenarios always run; more
//! scenario directories (e.g. the 1,000-bus feeder the SimBench importer stacks, see
//! the README) come from `RL2_SCALING_CASES`, `:`-separated. `RL2_SCALING_SKIP_SLOW=1`
//! leaves out the optimum and the MPC.
//!
//! Run: `cargo bench --bench scaling` (about 2 minutes a scenario).

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkGroup, Criterion};
use rand::rngs::StdRng;
use rand::SeedableRng;
use rl2::baseline::{build, solve_in_process};
use rl2::env::shield::{Shield, ShieldConfig, StepState};
use rl2::env::{AdnEnv, DayChoice, IdlePolicy, Policy, RulePolicy, Scenario};
use rl2::grid::{PfOptions, PowerFlow, Start};
use rl2::mpc::{MpcConfig, MpcPolicy};
use rl2::sac::{Batch, ReplayBuffer, SacAgent, SacConfig};

mod shared;
use shared::{bench_penalty, replayed_step, rule_day_actions, seconds_group};

fn scenario_dirs() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut dirs: Vec<PathBuf> = ["ieee33", "ieee69", "case141", "simbench-mv-rural"]
        .iter()
        .map(|d| root.join("cases").join(d))
        .collect();
    if let Ok(extra) = std::env::var("RL2_SCALING_CASES") {
        dirs.extend(
            extra
                .split(':')
                .filter(|s| !s.is_empty())
                .map(PathBuf::from),
        );
    }
    dirs
}

fn as_f32(x: &[f64]) -> Vec<f32> {
    x.iter().map(|&v| v as f32).collect()
}

fn quick<'a>(
    c: &'a mut Criterion,
    name: &str,
) -> BenchmarkGroup<'a, criterion::measurement::WallTime> {
    let mut g = c.benchmark_group(name);
    g.warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    g
}

fn bench_scenario(c: &mut Criterion, dir: &Path) {
    let s = Arc::new(Scenario::load(dir).expect("scenario loads"));
    let name = s.name.clone();
    let mut env = AdnEnv::new(Arc::clone(&s), bench_penalty(&s)).expect("environment builds");
    let mut rng = StdRng::seed_from_u64(1);

    let net = &s.network;
    let mut pf = PowerFlow::new(net, PfOptions::default()).expect("power flow builds");
    pf.solve(Start::Flat)
        .expect("the case's own load converges");
    let mut k = 0u64;
    quick(c, "scaling-pf").bench_function(&name, |b| {
        b.iter(|| {
            k += 1;
            let f = if k.is_multiple_of(2) { 1.0 } else { 0.99 };
            let (p, q) = pf.demand_mut();
            for (i, bus) in net.buses.iter().enumerate() {
                p[i] = bus.pd_mw * f;
                q[i] = bus.qd_mvar * f;
            }
            black_box(pf.solve(Start::Warm).unwrap())
        })
    });

    // From a flat start, as power-grid-model solves every calculation (it has no warm
    // start): the fair comparison beside benches/compare/pgm_powerflow.py.
    quick(c, "scaling-pf-flat").bench_function(&name, |b| {
        b.iter(|| black_box(pf.solve(Start::Flat).unwrap()))
    });

    let mut rule = RulePolicy::new();
    let mut action = vec![0.0; env.action_dim()];
    let day_actions = rule_day_actions(&mut env, &mut rng);
    let mut k = 0;
    quick(c, "scaling-env").bench_function(&name, |b| {
        b.iter(|| black_box(replayed_step(&mut env, &mut rng, &day_actions, &mut k)))
    });

    let (obs_dim, act_dim) = (env.observation_dim(), env.action_dim());
    let cfg = SacConfig::default();
    let mut agent = SacAgent::new(obs_dim, act_dim, &cfg, &mut rng).expect("agent builds");
    // A buffer of real transitions (rule-policy days with training noise), as after the
    // warm-up.
    let mut replay = ReplayBuffer::new(cfg.replay_capacity, obs_dim, act_dim);
    while replay.len() < 20 * s.steps {
        env.reset(DayChoice::Training, &mut rng);
        while !env.is_done() {
            let obs = as_f32(env.observation());
            rule.act(&env, &mut action);
            let reward = env.step(&action).final_reward;
            let a = as_f32(&action);
            let next = as_f32(env.observation());
            replay.push(&obs, &a, reward, 0.0, &next, env.is_done());
        }
    }
    let mut batch = Batch::default();
    {
        let mut g = quick(c, "scaling-sac");
        g.sample_size(20).measurement_time(Duration::from_secs(4));
        g.bench_function(&name, |b| {
            b.iter(|| {
                replay.sample(&mut rng, cfg.batch_size, &mut batch);
                black_box(agent.update(&batch, &mut rng, 1e-4))
            })
        });
    }

    {
        let mut g = seconds_group(c, "scaling-episode");
        let mut act_a = vec![0.0f32; act_dim];
        g.bench_function(&name, |b| {
            b.iter(|| {
                env.reset(DayChoice::Training, &mut rng);
                while !env.is_done() {
                    let obs = as_f32(env.observation());
                    agent.act(&obs, &mut rng, &mut act_a);
                    let a: Vec<f64> = act_a.iter().map(|&x| f64::from(x)).collect();
                    let reward = env.step(&a).final_reward;
                    let next = as_f32(env.observation());
                    replay.push(&obs, &act_a, reward, 0.0, &next, env.is_done());
                    replay.sample(&mut rng, cfg.batch_size, &mut batch);
                    black_box(agent.update(&batch, &mut rng, 1e-4));
                }
            })
        });
    }

    let day = s.test_day();
    let mut shield = Shield::new(Arc::clone(&s), ShieldConfig::default()).expect("shield");
    env.reset(DayChoice::Named(day), &mut StdRng::seed_from_u64(0));
    rule.act(&env, &mut action);
    let safe = action.clone();
    quick(c, "scaling-shield").bench_function(&name, |b| {
        b.iter(|| {
            let mut a = safe.clone();
            black_box(shield.apply(&StepState::of(&env), &mut a).intervened)
        })
    });

    if std::env::var("RL2_SCALING_SKIP_SLOW").as_deref() == Ok("1") {
        return;
    }
    seconds_group(c, "scaling-optimum").bench_function(&name, |b| {
        b.iter(|| {
            let model = build(&s, day).unwrap();
            black_box(solve_in_process(&model).unwrap().run.objective_k)
        })
    });
    env.reset(DayChoice::Named(day), &mut StdRng::seed_from_u64(0));
    IdlePolicy.act(&env, &mut action);
    seconds_group(c, "scaling-mpc").bench_function(&name, |b| {
        b.iter(|| {
            let config = MpcConfig::parse("mpc:persistence", None).unwrap();
            let mut mpc = MpcPolicy::new(Arc::clone(&s), config);
            mpc.act(&env, &mut action);
            black_box(action[0])
        })
    });
}

fn bench_scaling(c: &mut Criterion) {
    for dir in scenario_dirs() {
        bench_scenario(c, &dir);
    }
}

criterion_group!(benches, bench_scaling);
criterion_main!(benches);
