//! Penalty evaluation at the size of one environment step on the IEEE 69-bus feeder: the
//! voltage penalty over 69 buses plus the branch penalty over 68 branches, for a
//! piecewise-polynomial design (target: at most 1 µs). Also: the same through a loop of
//! single evaluations, compiling a design, and verifying one.
//!
//! Run: `cargo bench --bench penalty`.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use rl2::penalty::{verify, CompiledDesign, Limits, PenaltyDesign, PenaltySpec};

fn piecewise_design() -> PenaltyDesign {
    let spec = |f: &str| PenaltySpec {
        formula: f.into(),
        rationale: String::new(),
    };
    PenaltyDesign {
        voltage_penalty: spec(
            "if(v < v_min, 100*(v_min - v) + 5000*(v_min - v)**2, \
             if(v > v_max, 100*(v - v_max) + 5000*(v - v_max)**2, 0))",
        ),
        branch_penalty: spec("if(s > s_max, 20*(s/s_max - 1) + 200*(s/s_max - 1)**2, 0)"),
    }
}

fn step_inputs() -> (Vec<f64>, Vec<f64>) {
    // Voltages across and beyond the band, flows below and above the capacity.
    let vm_pu: Vec<f64> = (0..69).map(|i| 0.90 + 0.20 * i as f64 / 68.0).collect();
    let s_mva: Vec<f64> = (0..68).map(|i| 8.0 * i as f64 / 67.0).collect();
    (vm_pu, s_mva)
}

fn bench(c: &mut Criterion) {
    let limits = Limits::default();
    let design = piecewise_design();
    let compiled = CompiledDesign::compile(&design, &limits).unwrap();
    let (vm_pu, s_mva) = step_inputs();

    c.bench_function("penalty/step_69_buses_68_branches", |b| {
        b.iter(|| compiled.voltage.sum(black_box(&vm_pu)) + compiled.branch.sum(black_box(&s_mva)))
    });
    c.bench_function("penalty/step_eval_loop", |b| {
        b.iter(|| {
            let v: f64 = black_box(&vm_pu)
                .iter()
                .map(|&x| compiled.voltage.eval(x))
                .sum();
            let s: f64 = black_box(&s_mva)
                .iter()
                .map(|&x| compiled.branch.eval(x))
                .sum();
            v + s
        })
    });
    c.bench_function("penalty/compile_design", |b| {
        b.iter(|| CompiledDesign::compile(black_box(&design), &limits).unwrap())
    });
    c.bench_function("penalty/verify_design", |b| {
        b.iter(|| verify(black_box(&design), &limits).passed)
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
