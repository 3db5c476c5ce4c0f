//! Criterion suite of the environment: one `step` (mapping, power flow, penalties,
//! metrics, observation) on ieee33 and ieee69, and a whole 96-step day (reset included).
//! Targets: ≤ 15 µs per step on ieee33, ≤ 30 µs on ieee69.
//!
//! Run: `cargo bench --bench env`.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use rand::rngs::StdRng;
use rand::SeedableRng;
use rl2::env::{DayChoice, Policy, RulePolicy};

mod shared;
use shared::{env_for, replayed_step, rule_day_actions};

fn bench_env(c: &mut Criterion) {
    for (name, dir) in [("ieee33", "cases/ieee33"), ("ieee69", "cases/ieee69")] {
        let mut env = env_for(dir);
        let mut rng = StdRng::seed_from_u64(1);
        let mut policy = RulePolicy::new();
        let mut action = vec![0.0; env.action_dim()];
        let day_actions = rule_day_actions(&mut env, &mut rng);
        let mut k = 0;
        c.bench_function(&format!("env/step/{name}"), |b| {
            b.iter(|| black_box(replayed_step(&mut env, &mut rng, &day_actions, &mut k)))
        });
        c.bench_function(&format!("env/day/{name}"), |b| {
            b.iter(|| {
                env.reset(DayChoice::Training, &mut rng);
                let mut total = 0.0;
                while !env.is_done() {
                    policy.act(&env, &mut action);
                    total += env.step(&action).final_reward;
                }
                black_box(total)
            })
        });
    }
}

criterion_group!(benches, bench_env);
criterion_main!(benches);
