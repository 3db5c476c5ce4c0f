//! Integration tests of `rl2::sac`: the tanh-Gaussian density, learning on a small
//! continuous-control task, determinism, checkpoints and resume.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rl2::sac::{
    resume, squashed_gaussian, train, Environment, EpisodeLog, SacAgent, SacConfig, SacError,
    StepOutcome, TrainConfig, CHECKPOINT_FILE, LOG_FILE,
};

/// A 1-D point mass driven to a goal: observation `[x, g]`, action `a ∈ [−1, 1]` moves
/// `x ← clip(x + 0.1 a, −1.5, 1.5)`, reward `−|x − g|`. Starts `x ~ U(−1, 1)`,
/// goals `g ~ U(−0.5, 0.5)`; 20 steps, then truncated (so the target must bootstrap).
/// Standing still earns about −10 per episode; the optimal policy about −1.9.
struct PointMass {
    x: f32,
    goal: f32,
    t: usize,
    dist_sum: f64,
}

impl PointMass {
    const STEPS: usize = 20;
    fn new() -> Self {
        PointMass {
            x: 0.0,
            goal: 0.0,
            t: 0,
            dist_sum: 0.0,
        }
    }
    fn start(&mut self, x: f32, goal: f32, obs: &mut [f32]) {
        (self.x, self.goal, self.t, self.dist_sum) = (x, goal, 0, 0.0);
        obs.copy_from_slice(&[x, goal]);
    }
}

impl Environment for PointMass {
    fn observation_dim(&self) -> usize {
        2
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn reset(&mut self, rng: &mut StdRng, obs: &mut [f32]) {
        let (x, g) = (rng.random_range(-1.0..1.0), rng.random_range(-0.5..0.5));
        self.start(x, g, obs);
    }
    fn step(&mut self, action: &[f32], next_obs: &mut [f32]) -> StepOutcome {
        assert!(
            (-1.0..=1.0).contains(&action[0]),
            "action {} outside [−1, 1]",
            action[0]
        );
        self.x = (self.x + 0.1 * action[0]).clamp(-1.5, 1.5);
        self.t += 1;
        let d = (self.x - self.goal).abs() as f64;
        self.dist_sum += d;
        next_obs.copy_from_slice(&[self.x, self.goal]);
        StepOutcome {
            reward: -d,
            cost: 0.0,
            terminated: false,
            truncated: self.t == Self::STEPS,
        }
    }
    fn episode_summary(&self) -> Vec<(&'static str, f64)> {
        vec![
            ("final_dist", (self.x - self.goal).abs() as f64),
            ("mean_dist", self.dist_sum / self.t as f64),
        ]
    }
}

/// Mean return of a policy over 50 fixed start/goal pairs.
fn evaluate(policy: impl Fn(&[f32], &mut [f32])) -> f64 {
    let mut rng = StdRng::seed_from_u64(12345);
    let mut env = PointMass::new();
    let (mut obs, mut next, mut act) = ([0.0f32; 2], [0.0f32; 2], [0.0f32; 1]);
    let mut total = 0.0;
    for _ in 0..50 {
        env.reset(&mut rng, &mut obs);
        loop {
            policy(&obs, &mut act);
            let out = env.step(&act, &mut next);
            total += out.reward;
            obs = next;
            if out.truncated {
                break;
            }
        }
    }
    total / 50.0
}

fn small_sac() -> SacConfig {
    SacConfig {
        hidden_layers: 2,
        hidden_units: 64,
        replay_capacity: 5_000,
        batch_size: 64,
        gamma: 0.9,
        warmup_steps: 200,
        ..SacConfig::default()
    }
}

#[test]
fn sac_learns_the_point_mass_task() {
    // 150 episodes = 3000 steps, 2800 updates (about a second in the dev profile).
    let cfg = TrainConfig {
        episodes: 150,
        seed: 7,
        ..TrainConfig::default()
    };
    let out = train(&mut PointMass::new(), &small_sac(), &cfg).unwrap();
    let learned = evaluate(|o, a| out.agent.act_deterministic(o, a));
    let idle = evaluate(|_, a| a[0] = 0.0);
    let oracle = evaluate(|o, a| a[0] = ((o[1] - o[0]) / 0.1).clamp(-1.0, 1.0));
    eprintln!(
        "point mass: learned {learned:.3}, idle {idle:.3}, oracle {oracle:.3}, converged {:.3}",
        out.converged_reward
    );
    assert!(
        idle < -8.0 && oracle > -2.5,
        "the task is not what the test assumes"
    );
    assert!(
        learned > -3.0,
        "SAC reached {learned:.3} (idle {idle:.3}, oracle {oracle:.3})"
    );
    assert!(
        out.converged_reward > -4.0,
        "converged training reward {:.3}",
        out.converged_reward
    );
    assert_eq!(out.log.len(), 150);
    assert_eq!(out.log.last().unwrap().summary[0].0, "final_dist");
}

fn tiny_sac() -> SacConfig {
    SacConfig {
        hidden_layers: 2,
        hidden_units: 16,
        replay_capacity: 300,
        batch_size: 16,
        warmup_steps: 30,
        auto_alpha: true,
        ..SacConfig::default()
    }
}

fn without_wall_time(log: &[EpisodeLog]) -> Vec<EpisodeLog> {
    log.iter()
        .cloned()
        .map(|e| EpisodeLog { wall_s: 0.0, ..e })
        .collect()
}

#[test]
fn same_seed_same_log_bit_for_bit_and_another_seed_differs() {
    let cfg = TrainConfig {
        episodes: 5,
        seed: 3,
        ..TrainConfig::default()
    };
    let a = train(&mut PointMass::new(), &tiny_sac(), &cfg).unwrap();
    let b = train(&mut PointMass::new(), &tiny_sac(), &cfg).unwrap();
    assert_eq!(without_wall_time(&a.log), without_wall_time(&b.log));
    assert_eq!(a.agent.params(), b.agent.params());
    let sequential = SacConfig {
        parallel: false,
        ..tiny_sac()
    };
    let c = train(&mut PointMass::new(), &sequential, &cfg).unwrap();
    assert_eq!(
        without_wall_time(&a.log),
        without_wall_time(&c.log),
        "threads changed the numbers"
    );
    let d = train(
        &mut PointMass::new(),
        &tiny_sac(),
        &TrainConfig { seed: 4, ..cfg },
    )
    .unwrap();
    assert_ne!(a.log[4].reward, d.log[4].reward);
}

#[test]
fn resume_continues_exactly_like_an_uninterrupted_run() {
    let dir = tempfile::tempdir().unwrap();
    let full_cfg = TrainConfig {
        episodes: 6,
        seed: 9,
        checkpoint_every: 0,
        ..TrainConfig::default()
    };
    let full = train(&mut PointMass::new(), &tiny_sac(), &full_cfg).unwrap();

    let part_cfg = TrainConfig {
        out_dir: Some(dir.path().into()),
        stop_after: Some(3),
        ..full_cfg.clone()
    };
    let part = train(&mut PointMass::new(), &tiny_sac(), &part_cfg).unwrap();
    assert_eq!(part.log.len(), 3);
    let ckpt = dir.path().join(CHECKPOINT_FILE);
    let rest_cfg = TrainConfig {
        out_dir: Some(dir.path().into()),
        ..full_cfg.clone()
    };
    let resumed = resume(&mut PointMass::new(), &ckpt, &rest_cfg).unwrap();

    assert_eq!(
        without_wall_time(&resumed.log),
        without_wall_time(&full.log)
    );
    assert_eq!(resumed.agent.params(), full.agent.params());
    assert_eq!(resumed.agent.updates(), full.agent.updates());
    let mut a1 = [0.0f32];
    let mut a2 = [0.0f32];
    resumed.agent.act_deterministic(&[0.3, -0.2], &mut a1);
    full.agent.act_deterministic(&[0.3, -0.2], &mut a2);
    assert_eq!(a1, a2);

    // The JSON-lines log covers the whole run, one object per episode.
    let text = std::fs::read_to_string(dir.path().join(LOG_FILE)).unwrap();
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 6);
    for key in [
        "episode",
        "reward",
        "final_dist",
        "mean_dist",
        "critic_loss",
        "actor_loss",
        "alpha",
        "wall_s",
    ] {
        assert!(
            lines[5].get(key).is_some(),
            "log line lacks {key}: {}",
            lines[5]
        );
    }
    assert_eq!(lines[5]["episode"], 6);
    assert_eq!(lines[5]["reward"].as_f64().unwrap(), full.log[5].reward);

    // Mismatched resumes are refused with a reason.
    let e = resume(
        &mut PointMass::new(),
        &ckpt,
        &TrainConfig {
            seed: 10,
            ..rest_cfg.clone()
        },
    )
    .unwrap_err();
    assert!(
        matches!(e, SacError::Mismatch(_)) && e.to_string().contains("seed 9"),
        "{e}"
    );
    let e = resume(
        &mut PointMass::new(),
        &ckpt,
        &TrainConfig {
            episodes: 2,
            ..rest_cfg
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("6 episodes done"), "{e}");
}

#[test]
fn n_step_training_resumes_exactly_and_differs_from_one_step() {
    // 20-step episodes, 5-step returns: the window holds steps across updates but is
    // empty at every checkpoint (between episodes), and the horizons go with the replay.
    let n_step = SacConfig {
        n_step: 5,
        ..tiny_sac()
    };
    let full_cfg = TrainConfig {
        episodes: 6,
        seed: 11,
        checkpoint_every: 0,
        ..TrainConfig::default()
    };
    let full = train(&mut PointMass::new(), &n_step, &full_cfg).unwrap();
    let one_step = train(&mut PointMass::new(), &tiny_sac(), &full_cfg).unwrap();
    assert_ne!(
        full.agent.params(),
        one_step.agent.params(),
        "n_step changed nothing"
    );
    assert_eq!(full.agent.updates(), one_step.agent.updates());

    let dir = tempfile::tempdir().unwrap();
    let part_cfg = TrainConfig {
        out_dir: Some(dir.path().into()),
        stop_after: Some(3),
        ..full_cfg.clone()
    };
    train(&mut PointMass::new(), &n_step, &part_cfg).unwrap();
    let rest_cfg = TrainConfig {
        out_dir: Some(dir.path().into()),
        ..full_cfg
    };
    let resumed = resume(
        &mut PointMass::new(),
        &dir.path().join(CHECKPOINT_FILE),
        &rest_cfg,
    )
    .unwrap();
    assert_eq!(
        without_wall_time(&resumed.log),
        without_wall_time(&full.log)
    );
    assert_eq!(resumed.agent.params(), full.agent.params());

    // An n_step out of range is refused by name.
    let e = train(
        &mut PointMass::new(),
        &SacConfig {
            n_step: 0,
            ..tiny_sac()
        },
        &TrainConfig::default(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("n_step"), "{e}");
}

#[test]
fn agent_file_round_trip_and_bad_files() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = TrainConfig {
        episodes: 3,
        seed: 2,
        out_dir: Some(dir.path().into()),
        ..TrainConfig::default()
    };
    let out = train(&mut PointMass::new(), &tiny_sac(), &cfg).unwrap();
    let path = dir.path().join("agent.rl2");
    out.agent.save(&path).unwrap();
    for file in [path.clone(), dir.path().join(CHECKPOINT_FILE)] {
        let back = SacAgent::load(&file).unwrap();
        assert_eq!(back.params(), out.agent.params());
        assert_eq!(back.config(), out.agent.config());
        assert_eq!(back.updates(), out.agent.updates());
    }
    // An agent file has no training state: resume says so.
    let e = resume(&mut PointMass::new(), &path, &cfg).unwrap_err();
    assert!(e.to_string().contains("without training state"), "{e}");
    // Truncated and foreign files give errors that name the file and the problem.
    let bytes = std::fs::read(&path).unwrap();
    let bad = dir.path().join("bad.rl2");
    std::fs::write(&bad, &bytes[..bytes.len() - 100]).unwrap();
    let msg = SacAgent::load(&bad).unwrap_err().to_string();
    assert!(msg.contains("bad.rl2") && msg.contains("corrupt"), "{msg}");
    std::fs::write(&bad, "not an agent").unwrap();
    let msg = SacAgent::load(&bad).unwrap_err().to_string();
    assert!(msg.contains("not an rl2 SAC agent"), "{msg}");
    let missing = SacAgent::load(&dir.path().join("missing.rl2")).unwrap_err();
    assert!(matches!(missing, SacError::File(_)), "{missing}");

    // With the policy average, the file holds it and the loaded agent acts with it.
    let averaged = SacConfig {
        policy_average_tau: 0.05,
        ..tiny_sac()
    };
    let out = train(&mut PointMass::new(), &averaged, &cfg).unwrap();
    out.agent.save(&path).unwrap();
    let back = SacAgent::load(&path).unwrap();
    assert_eq!(back.params(), out.agent.params());
    let obs = vec![0.25f32; back.obs_dim()];
    let (mut a, mut b) = (
        vec![0.0f32; back.action_dim()],
        vec![0.0; back.action_dim()],
    );
    back.act_deterministic(&obs, &mut a);
    out.agent
        .deterministic_actor()
        .mean_action(out.agent.params(), &obs, &mut b);
    assert_eq!(a, b);
    out.agent
        .actor()
        .mean_action(out.agent.params(), &obs, &mut b);
    assert_ne!(a, b, "the average is not the last actor");
}

#[test]
fn tanh_gaussian_log_prob_matches_the_closed_form_and_integrates_to_one() {
    // Closed form: p(a) = N(atanh a; μ, σ) / (1 − a²).
    for (mu, log_std) in [(0.3f32, -0.5f32), (-1.0, 0.2), (0.0, -2.0), (2.0, -1.0)] {
        for xi in [-2.5f32, -0.7, 0.0, 0.4, 1.9] {
            let (a, lp) = squashed_gaussian(mu, log_std, xi);
            let (a64, mu64, s64) = (a as f64, mu as f64, (log_std as f64).exp());
            let u = mu64 + s64 * xi as f64; // atanh a without the rounding of a near ±1
            let want = -0.5 * ((u - mu64) / s64).powi(2)
                - (s64 * (2.0 * std::f64::consts::PI).sqrt()).ln()
                - (1.0 - u.tanh().powi(2)).ln();
            assert!(
                (lp as f64 - want).abs() < 1e-4 * want.abs().max(1.0),
                "μ {mu} log σ {log_std} ξ {xi}: {lp} vs {want}"
            );
            assert!((a64 - u.tanh()).abs() < 1e-6);
        }
        // ∫ p(a) da over (−1, 1) = 1, midpoint rule on a fine grid of a, with
        // ξ = (atanh a − μ)/σ recovered from a.
        let n = 200_000;
        let sigma = (log_std as f64).exp();
        let integral: f64 = (0..n)
            .map(|k| {
                let a = -1.0 + (k as f64 + 0.5) * 2.0 / n as f64;
                let xi = ((a.atanh() - mu as f64) / sigma) as f32;
                (squashed_gaussian(mu, log_std, xi).1 as f64).exp() * 2.0 / n as f64
            })
            .sum();
        assert!(
            (integral - 1.0).abs() < 2e-3,
            "μ {mu} log σ {log_std}: ∫p = {integral}"
        );
    }
}

mod alloc_count {
    use std::alloc::{GlobalAlloc, Layout, System};
    use std::cell::Cell;

    /// Counts allocations made on the current thread (other tests run on other threads).
    pub struct Counting;

    thread_local! {
        pub static ALLOCS: Cell<u64> = const { Cell::new(0) };
    }

    unsafe impl GlobalAlloc for Counting {
        unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
            ALLOCS.with(|c| c.set(c.get() + 1));
            unsafe { System.alloc(layout) }
        }
        unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
            unsafe { System.dealloc(ptr, layout) }
        }
        unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
            ALLOCS.with(|c| c.set(c.get() + 1));
            unsafe { System.realloc(ptr, layout, new_size) }
        }
    }

    #[global_allocator]
    static GLOBAL: Counting = Counting;

    pub fn count() -> u64 {
        ALLOCS.with(|c| c.get())
    }
}

#[test]
fn a_warmed_up_update_and_inference_allocate_nothing() {
    use rl2::sac::{Batch, ReplayBuffer};
    let cfg = SacConfig {
        parallel: false,
        auto_alpha: true,
        ..tiny_sac()
    };
    let mut rng = StdRng::seed_from_u64(1);
    let mut agent = SacAgent::new(2, 1, &cfg, &mut rng).unwrap();
    let mut buf = ReplayBuffer::new(64, 2, 1);
    for k in 0..64 {
        let x = k as f32 / 64.0;
        buf.push(&[x, -x], &[x - 0.5], -(x as f64), 0.0, &[x, x], k % 7 == 0);
    }
    let mut batch = Batch::default();
    let mut act = [0.0f32];
    // Warm-up: two updates (one with an actor step, one without) size every buffer.
    for _ in 0..2 {
        buf.sample(&mut rng, cfg.batch_size, &mut batch);
        agent.update(&batch, &mut rng, 1e-3);
        agent.act_deterministic(&[0.1, 0.2], &mut act);
        agent.act(&[0.1, 0.2], &mut rng, &mut act);
    }
    let probe = alloc_count::count();
    std::hint::black_box(vec![0u8; 16]);
    assert!(
        alloc_count::count() > probe,
        "the counting allocator is not in place"
    );
    let before = alloc_count::count();
    for _ in 0..4 {
        buf.sample(&mut rng, cfg.batch_size, &mut batch);
        agent.update(&batch, &mut rng, 1e-3);
        agent.act_deterministic(&[0.1, 0.2], &mut act);
        agent.act(&[0.1, 0.2], &mut rng, &mut act);
    }
    assert_eq!(
        alloc_count::count() - before,
        0,
        "allocations in warmed-up updates"
    );
}

/// A warm-up longer than the run stops at `warmup_max_fraction` of its episodes: with
/// a cap of a half, the second half of 4 episodes updates (20 steps each); with no cap
/// (the paper preset's 1.0) nothing does.
#[test]
fn the_warm_up_ends_at_its_fraction_of_the_run() {
    let run = |fraction: f64| {
        let sac = SacConfig {
            warmup_steps: 1_000_000,
            warmup_max_fraction: fraction,
            ..tiny_sac()
        };
        let cfg = TrainConfig {
            episodes: 4,
            out_dir: None,
            ..TrainConfig::default()
        };
        train(&mut PointMass::new(), &sac, &cfg).unwrap()
    };
    assert_eq!(run(1.0).agent.updates(), 0);
    // Updates start once the buffer holds a batch: every step of episodes 3 and 4.
    assert_eq!(run(0.5).agent.updates(), 2 * PointMass::STEPS as u64);
    let bad = SacConfig {
        warmup_max_fraction: 0.0,
        ..tiny_sac()
    };
    let e = bad.validate().unwrap_err().to_string();
    assert!(e.contains("warmup_max_fraction"), "{e}");
}
