//! Criterion suite of the safety shield (`env::shield`): its added time per step when
//! the proposal is safe (one power-flow check), when it corrects an unsafe proposal
//! (the idle action at the ieee33 test day's peak load: a reactive-power correction),
//! and whole shielded test days (96 steps, the environment's own steps included).
//! Target: a shielded `rl2 test` day under 5 ms on ieee33.
//!
//! Run: `cargo bench --bench shield`.

use std::hint::black_box;
use std::path::Path;
use std::sync::Arc;

use criterion::{criterion_group, criterion_main, Criterion};
use rand::rngs::StdRng;
use rand::SeedableRng;
use rl2::env::shield::{Shield, ShieldConfig, ShieldedPolicy, StepState};
use rl2::env::{run_day, AdnEnv, DayChoice, IdlePolicy, Policy, RulePolicy};
use rl2::sac::adn::test_day_detail;
use rl2::sac::{Preset, SacAgent};

mod shared;
use shared::{bench_penalty, env_for};

fn bench_shield(c: &mut Criterion) {
    let mut env = env_for("cases/ieee33");
    let scn = env.scenario_arc();
    let day = scn.test_day();
    let mut shield = Shield::new(Arc::clone(&scn), ShieldConfig::default()).unwrap();
    let mut action = vec![0.0; env.action_dim()];

    // 00:00, light load: the idle action is safe and passes after one check.
    env.reset(DayChoice::Named(day), &mut StdRng::seed_from_u64(0));
    IdlePolicy.act(&env, &mut action);
    let safe = action.clone();
    c.bench_function("shield/check-safe/ieee33", |b| {
        b.iter(|| {
            let mut a = safe.clone();
            black_box(shield.apply(&StepState::of(&env), &mut a).intervened)
        })
    });

    // The day's peak load under idle: undervoltage, corrected with reactive power.
    let f: Vec<f64> = (scn.day_profile(day).load_p_mw.iter())
        .map(|row| row.iter().sum())
        .collect();
    let peak = (0..f.len()).max_by(|&a, &b| f[a].total_cmp(&f[b])).unwrap();
    env.reset(DayChoice::Named(day), &mut StdRng::seed_from_u64(0));
    for _ in 0..peak {
        IdlePolicy.act(&env, &mut action);
        env.step(&action);
    }
    IdlePolicy.act(&env, &mut action);
    let unsafe_idle = action.clone();
    assert!(
        shield
            .apply(&StepState::of(&env), &mut action.clone())
            .intervened
    );
    c.bench_function("shield/correct-peak/ieee33", |b| {
        b.iter(|| {
            let mut a = unsafe_idle.clone();
            black_box(shield.apply(&StepState::of(&env), &mut a).action_distance)
        })
    });

    for (name, dir) in [("ieee33", "cases/ieee33"), ("ieee69", "cases/ieee69")] {
        let mut env = env_for(dir);
        let scn = env.scenario_arc();
        let make = || Shield::new(Arc::clone(&scn), ShieldConfig::default()).unwrap();
        let mut idle = ShieldedPolicy::new(IdlePolicy, make());
        let mut rule = ShieldedPolicy::new(RulePolicy::new(), make());
        c.bench_function(&format!("shield/day-idle/{name}"), |b| {
            b.iter(|| {
                idle.take_decisions();
                black_box(
                    run_day(&mut env, &mut idle, scn.test_day())
                        .unwrap()
                        .0
                        .cost_k,
                )
            })
        });
        c.bench_function(&format!("shield/day-rule/{name}"), |b| {
            b.iter(|| {
                rule.take_decisions();
                black_box(
                    run_day(&mut env, &mut rule, scn.test_day())
                        .unwrap()
                        .0
                        .cost_k,
                )
            })
        });
    }
}

/// A trained policy's shielded test day, what the 5 ms target is about: `rl2 test
/// --shield`'s day (the policy, the shield, the environment's steps and the trace)
/// beside the same day unshielded. Checkpoints are not committed, so it runs only with
/// `RL2_BENCH_POLICY` set to an ieee33 checkpoint of the `rl2` preset, e.g.
/// `RL2_BENCH_POLICY=results/paper/ieee33/train/fin-seed1/checkpoint.rl2 cargo bench
/// --bench shield -- trained` after `rl2 reproduce --case cases/ieee33`.
fn bench_trained_policy(c: &mut Criterion) {
    let Ok(path) = std::env::var("RL2_BENCH_POLICY") else {
        eprintln!("shield/day-trained: skipped (set RL2_BENCH_POLICY to an ieee33 checkpoint)");
        return;
    };
    let agent = SacAgent::load(Path::new(&path)).expect("RL2_BENCH_POLICY loads");
    let scn = env_for("cases/ieee33").scenario_arc();
    let pen = bench_penalty(&scn);
    let mut env = AdnEnv::with_observation(Arc::clone(&scn), pen, Preset::rl2().observation)
        .expect("environment builds");
    let mut shield = Shield::new(Arc::clone(&scn), ShieldConfig::default()).unwrap();
    let day = scn.test_day();
    c.bench_function("shield/day-trained/ieee33", |b| {
        b.iter(|| {
            let t = test_day_detail(&agent, &mut env, day, Some(&mut shield)).unwrap();
            black_box(t.metrics.cost_k)
        })
    });
    c.bench_function("shield/day-trained-unshielded/ieee33", |b| {
        b.iter(|| {
            black_box(
                test_day_detail(&agent, &mut env, day, None)
                    .unwrap()
                    .metrics
                    .cost_k,
            )
        })
    });
}

criterion_group!(benches, bench_shield, bench_trained_policy);
criterion_main!(benches);
