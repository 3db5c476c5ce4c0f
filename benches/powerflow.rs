//! Power-flow benchmarks (criterion): what one environment step costs.
//!
//! * `warm/<case>`: one warm-start solve; the load alternates between 100 % and 99 % of
//!   the case's so that every solve does the Newton iterations of a 15-minute step (an
//!   unchanged load would converge in zero iterations). All radial feeders shipped, to
//!   show how the cost grows with the number of buses.
//! * `flat/case33bw`: one solve from a flat start.
//! * `meshed_warm/case33bw_tie_21_8`: warm solve with the tie 21–8 closed (sparse LU).
//! * `day96/case33bw`: a day of 96 steps (flat start, then warm), smooth load shape.
//!
//! Run: `cargo bench --bench powerflow`.

use std::hint::black_box;
use std::path::Path;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use rl2::grid::{BusId, Network, PfOptions, PowerFlow, Start};

fn load(rel: &str) -> Network {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("cases")
        .join(rel);
    Network::from_case_file(&path)
        .expect("shipped case")
        .network
}

fn set_load(pf: &mut PowerFlow, net: &Network, f: f64) {
    let (p, q) = pf.demand_mut();
    for (i, b) in net.buses.iter().enumerate() {
        p[i] = b.pd_mw * f;
        q[i] = b.qd_mvar * f;
    }
}

/// Warm solves alternating between two load levels.
fn bench_warm(c: &mut Criterion, group: &str, name: &str, net: &Network) {
    let mut g = c.benchmark_group(group);
    g.warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    let mut pf = PowerFlow::new(net, PfOptions::default()).unwrap();
    pf.solve(Start::Flat).unwrap();
    let mut k = 0u64;
    g.bench_function(BenchmarkId::from_parameter(name), |b| {
        b.iter(|| {
            k += 1;
            set_load(&mut pf, net, if k.is_multiple_of(2) { 1.0 } else { 0.99 });
            black_box(pf.solve(Start::Warm).unwrap())
        })
    });
    g.finish();
}

fn warm(c: &mut Criterion) {
    for (name, rel) in [
        ("case22", "case22.m"),
        ("case33bw", "ieee33/case33bw.m"),
        ("case69", "ieee69/case69.m"),
        ("case85", "case85.m"),
        ("case118zh", "case118zh.m"),
        ("case136ma", "case136ma.m"),
        ("case141", "case141.m"),
    ] {
        bench_warm(c, "warm", name, &load(rel));
    }
    let mut meshed = load("ieee33/case33bw.m");
    let (f, t) = (
        meshed.bus_idx(BusId(21)).unwrap(),
        meshed.bus_idx(BusId(8)).unwrap(),
    );
    let tie = meshed
        .branches
        .iter_mut()
        .find(|b| b.from == f && b.to == t)
        .unwrap();
    tie.in_service = true;
    bench_warm(c, "meshed_warm", "case33bw_tie_21_8", &meshed);
}

fn flat(c: &mut Criterion) {
    let net = load("ieee33/case33bw.m");
    let mut pf = PowerFlow::new(&net, PfOptions::default()).unwrap();
    let mut g = c.benchmark_group("flat");
    g.warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    g.bench_function("case33bw", |b| {
        b.iter(|| black_box(pf.solve(Start::Flat).unwrap()))
    });
    g.finish();
}

/// A smooth daily load shape: night trough ~0.55, evening peak 1.0 (15-min steps).
fn load_factor(step: usize) -> f64 {
    let h = step as f64 * 0.25;
    let day = (std::f64::consts::PI * (h - 4.0) / 20.0).sin().max(0.0);
    let evening = (-((h - 19.0) / 2.5).powi(2)).exp();
    0.55 + 0.3 * day + 0.15 * evening
}

fn day96(c: &mut Criterion) {
    let net = load("ieee33/case33bw.m");
    let mut pf = PowerFlow::new(&net, PfOptions::default()).unwrap();
    let factors: Vec<f64> = (0..96).map(load_factor).collect();
    let mut g = c.benchmark_group("day96");
    g.warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(3));
    g.bench_function("case33bw", |b| {
        b.iter(|| {
            let mut iterations = 0;
            for (t, &f) in factors.iter().enumerate() {
                set_load(&mut pf, &net, f);
                let start = if t == 0 { Start::Flat } else { Start::Warm };
                iterations += pf.solve(start).unwrap().iterations;
            }
            black_box(iterations)
        })
    });
    g.finish();
}

criterion_group!(benches, warm, flat, day96);
criterion_main!(benches);
