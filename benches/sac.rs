//! SAC at the paper's sizes: the ieee33 environment's observation and action sizes (read
//! from `cases/ieee33`: 113 and 8), 3 × 256 ReLU networks, batch 256 (Table II).
//!
//! - `sac_update/pair_*`: two full updates (critic steps on both, one actor step, two
//!   target updates), so throughput in elements/s is updates/s with the actor on every
//!   second update. `parallel` = the batch's two shards on two threads (rayon's pool),
//!   `sequential` = one thread.
//! - `gemm/256x256x256`: the matrix layer's GEMM, throughput in FLOP/s (2·m·n·k).
//! - `gemm/skinny_*`: the last-layer shapes of the actor (256×256 · 256×16) and its
//!   transpose in the backward pass.
//! - `act_deterministic`: policy inference for one observation (the env loop).
//! - `cloning/units_*`: ten actor steps of the cloning phase (`bc_pretrain_updates`) on
//!   batches of 256 demonstrations, at the actor widths the distilled-MPC preset was
//!   screened with; throughput in actor steps/s.
//!
//! Run: `cargo bench --bench sac`. The PyTorch comparison at the same sizes, in the same
//! sitting: `python3 benches/compare/sac_torch.py 1` and `… 2` (threads).

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rl2::nn::{gemm, Matrix};
use rl2::sac::{Batch, ReplayBuffer, SacAgent, SacConfig};

mod shared;

/// Observation and action sizes of the shipped ieee33 environment.
fn ieee33_sizes() -> (usize, usize) {
    let env = shared::env_for("cases/ieee33");
    (env.observation_dim(), env.action_dim())
}

/// A 10,000-transition buffer of random transitions and eight batches of `size` from it.
fn batches(rng: &mut StdRng, size: usize, (obs, act): (usize, usize)) -> Vec<Batch> {
    let mut buf = ReplayBuffer::new(10_000, obs, act);
    for k in 0..10_000 {
        let o: Vec<f32> = (0..obs).map(|_| rng.random_range(-1.0..1.0)).collect();
        let a: Vec<f32> = (0..act).map(|_| rng.random_range(-1.0..1.0)).collect();
        let n: Vec<f32> = (0..obs).map(|_| rng.random_range(-1.0..1.0)).collect();
        buf.push(&o, &a, rng.random_range(-2.0..0.0), 0.0, &n, k % 96 == 95);
    }
    (0..8)
        .map(|_| {
            let mut b = Batch::default();
            buf.sample(rng, size, &mut b);
            b
        })
        .collect()
}

fn bench_update(c: &mut Criterion) {
    let sizes = ieee33_sizes();
    let mut g = c.benchmark_group("sac_update");
    g.sample_size(20).measurement_time(Duration::from_secs(8));
    g.throughput(Throughput::Elements(2));
    for (name, parallel) in [("pair_parallel", true), ("pair_sequential", false)] {
        let cfg = SacConfig {
            parallel,
            ..SacConfig::default()
        };
        let mut rng = StdRng::seed_from_u64(1);
        let mut agent = SacAgent::new(sizes.0, sizes.1, &cfg, &mut rng).unwrap();
        // Eight batches in turn (sampled beforehand, so sampling is not timed): fresh
        // data, as in training, rather than one batch learned by heart.
        let batches = batches(&mut rng, cfg.batch_size, sizes);
        let mut k = 0;
        g.bench_function(name, |bench| {
            bench.iter(|| {
                for _ in 0..2 {
                    black_box(agent.update(&batches[k % batches.len()], &mut rng, 1e-4));
                    k += 1;
                }
            })
        });
    }
    g.finish();
}

fn bench_gemm(c: &mut Criterion) {
    let mut g = c.benchmark_group("gemm");
    g.sample_size(30).measurement_time(Duration::from_secs(4));
    let fill = |r, c| Matrix::from_fn(r, c, |i, j| ((i * 31 + j * 17) % 97) as f32 * 0.01 - 0.5);
    for (name, m, k, n, ta) in [
        ("256x256x256", 256, 256, 256, false),
        ("skinny_256x256_256x16", 256, 256, 16, false),
        ("skinny_t_256x256_256x16", 256, 256, 16, true), // Xᵀ ḡ of the actor's last layer
    ] {
        let a = if ta { fill(k, m) } else { fill(m, k) };
        let b = fill(k, n);
        let mut dst = Matrix::zeros(m, n);
        g.throughput(Throughput::Elements((2 * m * n * k) as u64));
        g.bench_function(name, |bench| {
            bench.iter(|| {
                gemm(
                    &mut dst,
                    false,
                    black_box(&a),
                    ta,
                    black_box(&b),
                    false,
                    1.0,
                )
            })
        });
    }
    g.finish();
}

/// The trained policy's step: the default actor (3 × 256) and the 512-unit one of the
/// distilled MPC preset (README, "A policy distilled from MPC"), against an MPC step's
/// tenths of a second.
fn bench_inference(c: &mut Criterion) {
    let mut rng = StdRng::seed_from_u64(2);
    let (obs_dim, act_dim) = ieee33_sizes();
    for (name, hidden_units) in [("act_deterministic", 256), ("act_deterministic_512", 512)] {
        let config = SacConfig {
            hidden_units,
            ..SacConfig::default()
        };
        let agent = SacAgent::new(obs_dim, act_dim, &config, &mut rng).unwrap();
        let obs: Vec<f32> = (0..obs_dim).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut out = vec![0.0f32; act_dim];
        c.bench_function(name, |b| {
            b.iter(|| agent.act_deterministic(black_box(&obs), &mut out))
        });
    }
}

/// The cloning phase's actor steps, by width: what `mpc-clone`'s 30,000 steps cost.
fn bench_cloning(c: &mut Criterion) {
    let sizes = ieee33_sizes();
    let mut g = c.benchmark_group("cloning");
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    g.throughput(Throughput::Elements(10));
    for hidden_units in [256, 384, 512] {
        let cfg = SacConfig {
            hidden_units,
            ..SacConfig::default()
        };
        let mut rng = StdRng::seed_from_u64(3);
        let mut agent = SacAgent::new(sizes.0, sizes.1, &cfg, &mut rng).unwrap();
        let mut demos = ReplayBuffer::new(10_000, sizes.0, sizes.1);
        for _ in 0..10_000 {
            let o: Vec<f32> = (0..sizes.0).map(|_| rng.random_range(-1.0..1.0)).collect();
            let a: Vec<f32> = (0..sizes.1).map(|_| rng.random_range(-1.0..1.0)).collect();
            demos.push(&o, &a, 0.0, 0.0, &o, false);
        }
        g.bench_function(format!("units_{hidden_units}"), |bench| {
            bench.iter(|| black_box(agent.clone_demonstrations(&demos, 10, &mut rng, |_| ())))
        });
    }
    g.finish();
}

criterion_group!(
    benches,
    bench_update,
    bench_gemm,
    bench_inference,
    bench_cloning
);
criterion_main!(benches);
