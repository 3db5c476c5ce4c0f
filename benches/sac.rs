//! SAC at the paper's sizes: observation 60 (the ieee33 observation is about that),
//! 8 actions, 3 × 256 ReLU networks, batch 256 (Table II).
//!
//! - `sac_update/pair_*`: two full updates (critic steps on both, one actor step, two
//!   target updates), so throughput in elements/s is updates/s with the actor on every
//!   second update. `parallel` = the twin critics on two threads, `sequential` = one.
//! - `gemm/256x256x256`: the matrix layer's GEMM, throughput in FLOP/s (2·m·n·k).
//! - `gemm/skinny_*`: the last-layer shapes of the actor (256×256 · 256×16) and its
//!   transpose in the backward pass.
//! - `act_deterministic`: policy inference for one observation (the env loop).
//!
//! Run: `cargo bench --bench sac`.

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rl2::nn::{gemm, Matrix};
use rl2::sac::{Batch, ReplayBuffer, SacAgent, SacConfig};

const OBS: usize = 60;
const ACT: usize = 8;

fn batch(rng: &mut StdRng, size: usize) -> Batch {
    let mut buf = ReplayBuffer::new(10_000, OBS, ACT);
    for k in 0..10_000 {
        let o: Vec<f32> = (0..OBS).map(|_| rng.random_range(-1.0..1.0)).collect();
        let a: Vec<f32> = (0..ACT).map(|_| rng.random_range(-1.0..1.0)).collect();
        let n: Vec<f32> = (0..OBS).map(|_| rng.random_range(-1.0..1.0)).collect();
        buf.push(&o, &a, rng.random_range(-2.0..0.0), &n, k % 96 == 95);
    }
    let mut b = Batch::default();
    buf.sample(rng, size, &mut b);
    b
}

fn bench_update(c: &mut Criterion) {
    let mut g = c.benchmark_group("sac_update");
    g.sample_size(20).measurement_time(Duration::from_secs(8));
    g.throughput(Throughput::Elements(2));
    for (name, parallel) in [("pair_parallel", true), ("pair_sequential", false)] {
        let cfg = SacConfig {
            parallel,
            ..SacConfig::default()
        };
        let mut rng = StdRng::seed_from_u64(1);
        let mut agent = SacAgent::new(OBS, ACT, &cfg, &mut rng).unwrap();
        let b = batch(&mut rng, cfg.batch_size);
        g.bench_function(name, |bench| {
            bench.iter(|| {
                black_box(agent.update(&b, &mut rng, 1e-4));
                black_box(agent.update(&b, &mut rng, 1e-4));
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

fn bench_inference(c: &mut Criterion) {
    let mut rng = StdRng::seed_from_u64(2);
    let agent = SacAgent::new(OBS, ACT, &SacConfig::default(), &mut rng).unwrap();
    let obs: Vec<f32> = (0..OBS).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut out = [0.0f32; ACT];
    c.bench_function("act_deterministic", |b| {
        b.iter(|| agent.act_deterministic(black_box(&obs), &mut out))
    });
}

criterion_group!(benches, bench_update, bench_gemm, bench_inference);
criterion_main!(benches);
