//! SAC-Lagrangian (`rl2::sac::lagrangian`) on a small constrained task: a point mass in
//! the plane must reach a goal whose direct path crosses a forbidden disc. Plain SAC
//! takes the direct path; SAC-Lag, with the same hyperparameters, goes around, keeping
//! the mean cost within its budget, and its multiplier λ rises while the constraint is
//! violated and falls once it holds. Checkpoints and resume of SAC-Lag runs continue
//! bit for bit like an uninterrupted run. On ieee33, a CI-sized SAC-Lag training keeps
//! the test day within its budget at a cost below the constant mid-range action.

use rand::rngs::StdRng;
use rand::Rng;
use rl2::sac::lagrangian::{COST_COLUMN, COST_CRITIC_LOSS_COLUMN, LAMBDA_COLUMN};
use rl2::sac::{
    log_column, resume, train, Environment, EpisodeLog, LagrangianConfig, MultiplierRule, SacAgent,
    SacConfig, StepOutcome, TrainConfig, CHECKPOINT_FILE,
};

/// Start `(−1, y₀)`, `y₀ ~ U(−0.05, 0.05)`, goal `(1, 0)`; the action `a ∈ [−1, 1]²`
/// moves `p ← clip(p + 0.1 a, −1.5, 1.5)`; reward `−|p − goal|`; cost 1 inside the disc
/// `|p| < 0.4` on the straight line, else 0; 30 steps, then truncated. The direct path
/// spends 8 of its 30 steps in the disc (mean cost 0.27); a path around it costs
/// about one unit of return.
struct Detour {
    p: [f32; 2],
    t: usize,
}

impl Detour {
    const STEPS: usize = 30;
    const RADIUS: f32 = 0.4;
    fn new() -> Self {
        Detour { p: [0.0; 2], t: 0 }
    }
    fn start(&mut self, y0: f32, obs: &mut [f32]) {
        (self.p, self.t) = ([-1.0, y0], 0);
        obs.copy_from_slice(&self.p);
    }
}

impl Environment for Detour {
    fn observation_dim(&self) -> usize {
        2
    }
    fn action_dim(&self) -> usize {
        2
    }
    fn reset(&mut self, rng: &mut StdRng, obs: &mut [f32]) {
        let y0 = rng.random_range(-0.05..0.05);
        self.start(y0, obs);
    }
    fn step(&mut self, action: &[f32], next_obs: &mut [f32]) -> StepOutcome {
        for (p, a) in self.p.iter_mut().zip(action) {
            *p = (*p + 0.1 * a).clamp(-1.5, 1.5);
        }
        self.t += 1;
        let [x, y] = self.p;
        let inside = (x * x + y * y).sqrt() < Self::RADIUS;
        next_obs.copy_from_slice(&self.p);
        StepOutcome {
            reward: -(((1.0 - x) * (1.0 - x) + y * y).sqrt() as f64),
            cost: if inside { 1.0 } else { 0.0 },
            terminated: false,
            truncated: self.t == Self::STEPS,
        }
    }
}

/// Mean return and mean per-step cost of a policy over 20 fixed starts.
fn evaluate(policy: impl Fn(&[f32], &mut [f32])) -> (f64, f64) {
    let mut env = Detour::new();
    let (mut obs, mut next, mut act) = ([0.0f32; 2], [0.0f32; 2], [0.0f32; 2]);
    let (mut ret, mut cost, mut steps) = (0.0, 0.0, 0usize);
    for k in 0..20 {
        env.start(-0.05 + 0.005 * k as f32, &mut obs);
        loop {
            policy(&obs, &mut act);
            let out = env.step(&act, &mut next);
            ret += out.reward;
            cost += out.cost;
            steps += 1;
            obs = next;
            if out.truncated {
                break;
            }
        }
    }
    (ret / 20.0, cost / steps as f64)
}

const BUDGET: f64 = 0.02;

fn sac(lagrangian: Option<LagrangianConfig>) -> SacConfig {
    SacConfig {
        hidden_layers: 2,
        hidden_units: 64,
        replay_capacity: 10_000,
        batch_size: 64,
        gamma: 0.9,
        warmup_steps: 300,
        lagrangian,
        ..SacConfig::default()
    }
}

/// λ steps by `1 · (c̄ − d)` per episode: about +0.3 while the direct path is taken,
/// −0.02 once the cost is 0.
fn lag() -> LagrangianConfig {
    LagrangianConfig {
        cost_limit: BUDGET,
        multiplier: MultiplierRule::GradientAscent { lr: 1.0 },
        ..LagrangianConfig::default()
    }
}

#[test]
fn sac_lag_goes_around_the_zone_that_plain_sac_crosses() {
    let cfg = TrainConfig {
        episodes: 200,
        seed: 3,
        ..TrainConfig::default()
    };
    let plain = train(&mut Detour::new(), &sac(None), &cfg).unwrap();
    let lagr = train(&mut Detour::new(), &sac(Some(lag())), &cfg).unwrap();
    let (plain_ret, plain_cost) = evaluate(|o, a| plain.agent.act_deterministic(o, a));
    let (lag_ret, lag_cost) = evaluate(|o, a| lagr.agent.act_deterministic(o, a));
    let (idle_ret, _) = evaluate(|_, a| a.fill(0.0));
    let lambda = log_column(&lagr.log, LAMBDA_COLUMN);
    let cost = log_column(&lagr.log, COST_COLUMN);
    eprintln!(
        "detour: plain SAC return {plain_ret:.2}, cost {plain_cost:.3}; SAC-Lag return \
         {lag_ret:.2}, cost {lag_cost:.3}; idle return {idle_ret:.2}"
    );
    assert!(
        plain_cost > 5.0 * BUDGET,
        "plain SAC should take the direct path"
    );
    assert!(lag_cost <= BUDGET, "SAC-Lag's mean cost {lag_cost}");
    // Seed 3 (dev profile): plain −19.91 at cost 0.267, SAC-Lag −29.95 at cost 0, idle
    // −60.01. The detour is wider than it needs to be (about −21 would do), but it is
    // far from standing still.
    assert!(lag_ret > idle_ret + 20.0, "SAC-Lag's return {lag_ret}");
    assert!(log_column(&plain.log, LAMBDA_COLUMN)
        .iter()
        .all(|l| l.is_nan()));

    // λ rises on every episode over the budget and falls on every one under it (unless
    // projected at 0); it stays 0 through the warm-up (no multiplier step without an
    // update).
    let first_step = lagr.log.iter().position(|e| e.updates > 0).unwrap();
    assert!(lambda[..first_step].iter().all(|&l| l == 0.0));
    for k in first_step.max(1)..lambda.len() {
        let (before, after) = (lambda[k - 1], lambda[k]);
        if cost[k] > BUDGET {
            assert!(
                after > before,
                "episode {}: cost {} but λ {before} → {after}",
                k + 1,
                cost[k]
            );
        } else if before > 0.0 {
            assert!(
                after < before,
                "episode {}: cost {} but λ {before} → {after}",
                k + 1,
                cost[k]
            );
        }
    }
    // The violating start pushes λ up, then it relaxes once the detour holds.
    let (peak_at, peak) = lambda
        .iter()
        .copied()
        .enumerate()
        .fold((0, 0.0), |m, (k, l)| if l > m.1 { (k, l) } else { m });
    let early = &cost[first_step..peak_at];
    assert!(
        peak > 1.0 && early.iter().filter(|&&c| c > BUDGET).count() >= 3,
        "peak λ {peak}"
    );
    assert!(
        lambda[lambda.len() - 1] < 0.5 * peak,
        "λ ends at {}",
        lambda[lambda.len() - 1]
    );
    let tail = &cost[cost.len() - 50..];
    let tail_mean = tail.iter().sum::<f64>() / 50.0;
    eprintln!(
        "peak λ {peak:.3} at episode {}; last 50 episodes' mean cost {tail_mean:.4}",
        peak_at + 1
    );
    assert!(
        tail_mean < 5.0 * BUDGET,
        "exploring episodes' mean cost {tail_mean}"
    );
}

/// Every field but the wall time, with NaN (the cost critic's loss before its first
/// update) made comparable.
fn without_wall(log: &[EpisodeLog]) -> Vec<EpisodeLog> {
    log.iter()
        .map(|e| EpisodeLog {
            wall_s: 0.0,
            summary: e
                .summary
                .iter()
                .map(|(k, v)| (k.clone(), if v.is_nan() { -1.0 } else { *v }))
                .collect(),
            ..e.clone()
        })
        .collect()
}

#[test]
fn sac_lag_resumes_exactly_and_its_agent_file_keeps_lambda() {
    for multiplier in [
        MultiplierRule::GradientAscent { lr: 1.0 },
        MultiplierRule::Pid {
            kp: 1.0,
            ki: 0.5,
            kd: 0.5,
        },
    ] {
        let cfg = SacConfig {
            hidden_layers: 2,
            hidden_units: 16,
            replay_capacity: 300,
            batch_size: 16,
            warmup_steps: 40,
            lagrangian: Some(LagrangianConfig {
                lambda_init: 0.1,
                multiplier,
                ..lag()
            }),
            ..SacConfig::default()
        };
        let dir = tempfile::tempdir().unwrap();
        let full_cfg = TrainConfig {
            episodes: 6,
            seed: 5,
            checkpoint_every: 0,
            ..TrainConfig::default()
        };
        let full = train(&mut Detour::new(), &cfg, &full_cfg).unwrap();
        let part_cfg = TrainConfig {
            out_dir: Some(dir.path().into()),
            stop_after: Some(3),
            ..full_cfg.clone()
        };
        let part = train(&mut Detour::new(), &cfg, &part_cfg).unwrap();
        assert!(part.agent.updates() > 0);
        let ckpt = dir.path().join(CHECKPOINT_FILE);
        let rest_cfg = TrainConfig {
            out_dir: Some(dir.path().into()),
            ..full_cfg
        };
        let resumed = resume(&mut Detour::new(), &ckpt, &rest_cfg).unwrap();
        assert_eq!(without_wall(&resumed.log), without_wall(&full.log));
        assert_eq!(resumed.agent.params(), full.agent.params());
        assert_eq!(resumed.agent.lambda(), full.agent.lambda());
        let lambdas = log_column(&full.log, LAMBDA_COLUMN);
        assert!(
            lambdas.iter().all(|l| l.is_finite()) && lambdas[5] != 0.1,
            "{lambdas:?}"
        );

        // The JSON-lines log carries the SAC-Lag columns.
        let text = std::fs::read_to_string(dir.path().join(rl2::sac::LOG_FILE)).unwrap();
        let last: serde_json::Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
        for key in [COST_COLUMN, LAMBDA_COLUMN, COST_CRITIC_LOSS_COLUMN] {
            assert!(last[key].as_f64().is_some(), "{key} in {last}");
        }

        let file = dir.path().join("agent.rl2");
        full.agent.save(&file).unwrap();
        let back = SacAgent::load(&file).unwrap();
        assert_eq!(back.params(), full.agent.params());
        assert_eq!(back.lambda(), full.agent.lambda());
        assert_eq!(back.config(), full.agent.config());
    }
}

/// The CI budget of `tests/sac_adn.rs` (2 × 64 units, batch 128, 500 warm-up steps, 80
/// episodes) with `--method sac-lag`'s defaults: budget 1e-3 per step, η = 3000. The
/// reward is the plain cost reward with the rl2 shaping; the L2 design in the
/// environment only feeds the logged penalty columns. Figures with exactly this
/// configuration (release build, 2016-02-04; constant 0 24.45 k, rule 19.18 k, the
/// budget 3.2 bus-steps): seed 1 19.87 k with 2 bus-steps outside the band, seed 2
/// 19.12 k (0), seed 3 18.79 k (0).
#[test]
fn ieee33_sac_lag_keeps_the_test_day_within_budget() {
    use rl2::env::{run_day, AdnEnv, ConstantPolicy, Scenario};
    use rl2::penalty::{default_design, CompiledDesign};
    use rl2::sac::Preset;
    use std::sync::Arc;

    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/ieee33");
    let scenario = Arc::new(Scenario::load(&dir).unwrap());
    let l2 = CompiledDesign::compile(&default_design(), &scenario.limits()).unwrap();
    // The preset these figures were measured with: no demonstrations.
    let base = Preset::rl2_no_demos();
    let preset = Preset {
        sac: SacConfig {
            hidden_layers: 2,
            hidden_units: 64,
            batch_size: 128,
            warmup_steps: 500,
            lagrangian: Some(LagrangianConfig::default()),
            ..base.sac.clone()
        },
        ..base
    };
    let mut env =
        AdnEnv::with_observation(scenario.clone(), Arc::new(l2), preset.observation).unwrap();
    let day = scenario.day("2016-02-04").unwrap();
    let (zero, _) = run_day(&mut env, &mut ConstantPolicy(0.0), day).unwrap();
    let cfg = TrainConfig {
        episodes: 80,
        seed: 1,
        checkpoint_every: 0,
        ..TrainConfig::default()
    };
    let out = rl2::sac::adn::train(&mut env, &preset, &cfg).unwrap();
    let t = rl2::sac::adn::test_day_detail(&out.agent, &mut env, day, None).unwrap();
    let m = &t.metrics;
    let budget = 1e-3;
    let lambda = log_column(&out.log, LAMBDA_COLUMN);
    eprintln!(
        "ieee33 {day}: SAC-Lag {:.3} k, VVR {:.2e} ({} bus-steps), BVR {:.2e}; constant 0 \
         {:.3} k; λ max {:.2}, last {:.2}",
        m.cost_k,
        m.vvr_mean,
        m.voltage_violations,
        m.bvr_mean,
        zero.cost_k,
        lambda.iter().copied().fold(0.0, f64::max),
        lambda[lambda.len() - 1]
    );
    assert_eq!((m.steps, m.pf_failures), (96, 0));
    assert!(m.vvr_mean + m.bvr_mean <= budget, "{m:?}");
    assert!(
        m.cost_k < zero.cost_k,
        "{} k vs constant 0's {} k",
        m.cost_k,
        zero.cost_k
    );
    // The multiplier worked: it rose above 0 at some point of the run.
    assert!(lambda.iter().any(|&l| l > 1.0), "{lambda:?}");
}

/// The step's constraint cost is VVR + BVR (eqs. 32–33), so a day's mean of it is the
/// day's VVR + BVR; checked on a day with violations (every device at its lower bound).
#[test]
fn the_days_mean_constraint_cost_is_its_vvr_plus_bvr() {
    use rl2::env::{AdnEnv, DayChoice, NoPenalty, Scenario};
    use std::sync::Arc;

    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/ieee33");
    let scenario = Arc::new(Scenario::load(&dir).unwrap());
    let mut env = AdnEnv::new(scenario.clone(), Arc::new(NoPenalty)).unwrap();
    let mut rng = <StdRng as rand::SeedableRng>::seed_from_u64(0);
    env.reset(DayChoice::Named(scenario.test_day()), &mut rng);
    let low = vec![-1.0; env.action_dim()];
    let (mut sum, mut steps) = (0.0, 0);
    loop {
        let r = env.step(&low);
        assert_eq!(r.constraint_cost, r.vvr + r.bvr);
        sum += r.constraint_cost;
        steps += 1;
        if r.terminated || r.truncated {
            break;
        }
    }
    let m = env.day_metrics();
    assert_eq!((steps, m.pf_failures), (96, 0));
    assert!(m.vvr_mean > 0.01, "the day should violate: {m:?}");
    assert!((sum / 96.0 - (m.vvr_mean + m.bvr_mean)).abs() < 1e-12);
}
