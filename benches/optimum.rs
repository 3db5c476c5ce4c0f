//! Criterion suite of the day's optimum and of the MPC: the in-process solve of the
//! DistFlow relaxation (Clarabel, exactness check and schedule included) of the test day
//! on ieee33 and ieee69, and one MPC step at 00:00 (the longest horizon of the day: 96
//! steps to the end of it) with the persistence forecast, and the same step of the clone's
//! teacher (profile forecast, 4 fine steps, two-hour far blocks) at Clarabel's 10
//! refinement rounds and at 1. The SCIP path (the exact
//! MISOCP through the LP file, about 92 s and 373 s a day) runs with
//! `RL2_BENCH_SCIP=1` and pyscipopt installed.
//!
//! Run: `cargo bench --bench optimum`.

use std::hint::black_box;
use std::path::Path;
use std::sync::Arc;

use criterion::{criterion_group, criterion_main, Criterion};
use rand::rngs::StdRng;
use rand::SeedableRng;
use rl2::baseline::{build, solve_in_process, solve_with_scip, CLARABEL_REFINEMENT_ROUNDS};
use rl2::env::{AdnEnv, DayChoice, NoPenalty, Policy, Scenario};
use rl2::mpc::{FarModel, MpcConfig, MpcPolicy};

mod shared;
use shared::seconds_group;

fn scenario(dir: &str) -> Arc<Scenario> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    Arc::new(Scenario::load(&root.join(dir)).unwrap())
}

fn bench_optimum(c: &mut Criterion) {
    let mut g = seconds_group(c, "optimum");
    for feeder in ["ieee33", "ieee69"] {
        let s = scenario(&format!("cases/{feeder}"));
        let day = s.test_day();
        g.bench_function(format!("clarabel-day/{feeder}"), |b| {
            b.iter(|| {
                let model = build(&s, day).unwrap();
                black_box(solve_in_process(&model).unwrap().run.objective_k)
            })
        });
        let mut env = AdnEnv::new(Arc::clone(&s), Arc::new(NoPenalty)).unwrap();
        env.reset(DayChoice::Named(day), &mut StdRng::seed_from_u64(0));
        let mut action = vec![0.0; env.action_dim()];
        g.bench_function(format!("mpc-step-00h00/{feeder}"), |b| {
            b.iter(|| {
                let config = MpcConfig::parse("mpc:persistence", None).unwrap();
                let mut mpc = MpcPolicy::new(Arc::clone(&s), config);
                mpc.act(&env, &mut action);
                black_box(action[0])
            })
        });
        // The clone's teacher (profile forecast, 4 fine steps, two-hour far blocks) at
        // Clarabel's 10 refinement rounds and at 1, its far steps the feeder's or one
        // balance each.
        let teachers = [
            (CLARABEL_REFINEMENT_ROUNDS, FarModel::Network),
            (1, FarModel::Network),
            (1, FarModel::Balance),
        ];
        for (rounds, far) in teachers {
            let name = match far {
                FarModel::Network => format!("refine{rounds}"),
                FarModel::Balance => format!("refine{rounds}-far-balance"),
            };
            g.bench_function(format!("mpc-teacher-step-00h00/{feeder}/{name}"), |b| {
                b.iter(|| {
                    let config = MpcConfig::parse_with("mpc:profile", None, Some(4))
                        .and_then(|c| c.merging_far_hours(2))
                        .and_then(|c| c.modelling_far(far))
                        .unwrap()
                        .refining_kkt(rounds);
                    let mut mpc = MpcPolicy::new(Arc::clone(&s), config);
                    mpc.act(&env, &mut action);
                    black_box(action[0])
                })
            });
        }
        if std::env::var("RL2_BENCH_SCIP").as_deref() == Ok("1") {
            let dir = tempfile::tempdir().unwrap();
            let files = build(&s, day).unwrap().export(dir.path(), feeder).unwrap();
            g.bench_function(format!("scip-day/{feeder}"), |b| {
                b.iter(|| black_box(solve_with_scip(&files.lp, 900.0).unwrap().objective))
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench_optimum);
criterion_main!(benches);
