//! SAC on the ieee33 energy-management environment (`rl2::sac::adn`): a short training
//! with the fixed L2 penalty design and the default `rl2` preset (demonstrations from
//! the optimum of training days) beats the hand-written rule policy on the test day, and
//! a resumed training continues exactly like an uninterrupted one; and the `mpc-clone`
//! preset's teacher and cloning phase, on a few days, beat the rule policy too.
//!
//! The CI budget: the learning test uses a smaller network than the preset's (2 × 64
//! units, batch 128, 500 warm-up steps; 3 × 256 / batch 256 is the 500-episode run of
//! `rl2 train`) and the optimum of every 8th training day (42 days) as demonstrations,
//! so that 80 episodes (7,680 steps) and the solves fit in about half a minute of the
//! dev profile. Figures got with exactly this test (2016-02-04; rule policy 19.18 k,
//! constant 0 24.45 k, idle 26.12 k): seed 1 18.10 k, seed 2 17.97 k, seed 3 17.92 k,
//! each with 0 violations. The same network without demonstrations (the `rl2-no-demos`
//! preset) got 19.42, 20.66 and 19.09 k, so the test asks for less than the rule's
//! cost: a training that stops learning from its demonstrations fails it.

use std::path::Path;
use std::sync::Arc;

use rl2::env::{run_day, AdnEnv, ConstantPolicy, IdlePolicy, ObservationSet, RulePolicy, Scenario};
use rl2::mpc::MpcPolicy;
use rl2::penalty::{default_design, CompiledDesign};
use rl2::sac::{self, EpisodeLog, Preset, SacConfig, TrainConfig, CHECKPOINT_FILE};

/// The CI-sized learning test's demonstrations: the optimum of every this many-th
/// training day (42 of 335 days, a few seconds of solving).
const DEMO_EVERY: usize = 8;

fn l2_env() -> AdnEnv {
    l2_env_observing(ObservationSet::default())
}

/// ieee33 with the default L2 design, observed through `observation`.
fn l2_env_observing(observation: ObservationSet) -> AdnEnv {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/ieee33");
    let scenario = Arc::new(Scenario::load(&dir).expect("cases/ieee33 loads"));
    let penalty = CompiledDesign::compile(&default_design(), &scenario.limits())
        .expect("the default L2 design compiles");
    AdnEnv::with_observation(scenario, Arc::new(penalty), observation)
        .expect("the environment builds")
}

/// The preset without demonstrations with smaller networks (CI-sized) via `change`.
fn rl2_with(change: impl FnOnce(SacConfig) -> SacConfig) -> Preset {
    let base = Preset::rl2_no_demos();
    Preset {
        sac: change(base.sac.clone()),
        ..base
    }
}

/// `preset` trained on `env` for `episodes` with seed 1 and `demonstrations`, in memory.
fn train_seed1(
    env: &mut AdnEnv,
    preset: &Preset,
    episodes: usize,
    demonstrations: Arc<[sac::adn::Demonstration]>,
) -> sac::TrainOutcome {
    let cfg = TrainConfig {
        episodes,
        seed: 1,
        checkpoint_every: 0,
        out_dir: None,
        ..TrainConfig::default()
    };
    let options = sac::adn::TaskOptions {
        shield: None,
        demonstrations: Some(demonstrations),
    };
    sac::adn::train_with(env, preset, &cfg, options).unwrap()
}

#[test]
fn short_training_with_demonstrations_beats_the_rule_policy() {
    let mut env = l2_env();
    let day = env.scenario().day("2016-02-04").unwrap();
    let (idle, _) = run_day(&mut env, &mut IdlePolicy, day).unwrap();
    let (zero, _) = run_day(&mut env, &mut ConstantPolicy(0.0), day).unwrap();
    let (rule, _) = run_day(&mut env, &mut RulePolicy::new(), day).unwrap();

    // The default preset learns from the optimum of every training day; here of every
    // DEMO_EVERY-th one, solved in-process into a temporary cache.
    let preset = Preset::rl2();
    assert!(preset.sac.demo_fraction > 0.0);
    let sac = Preset {
        sac: SacConfig {
            hidden_layers: 2,
            hidden_units: 64,
            batch_size: 128,
            warmup_steps: 500,
            ..preset.sac.clone()
        },
        ..preset
    };
    let scenario = env.scenario_arc();
    let days: Vec<_> = scenario
        .training_days()
        .iter()
        .step_by(DEMO_EVERY)
        .copied()
        .collect();
    let cache = tempfile::tempdir().unwrap();
    let demos = rl2::paper::demonstrations::day_optima(&scenario, &days, cache.path(), 0.0, false)
        .expect("the optimum of the demonstration days");
    assert!(demos.demonstrations.len() * 10 >= days.len() * 9);
    let out = train_seed1(&mut env, &sac, 80, demos.demonstrations);
    assert_eq!(out.log.len(), 80);
    let t = sac::adn::test_day_detail(&out.agent, &mut env, day, None).unwrap();
    let m = &t.metrics;
    eprintln!(
        "test day {day}: idle {:.3} k ({} V viol.), constant 0 {:.3} k ({}), SAC {:.3} k ({} V, {} branch viol., VVR {:.2e}); converged reward {:.3}",
        idle.cost_k,
        idle.voltage_violations,
        zero.cost_k,
        zero.voltage_violations,
        m.cost_k,
        m.voltage_violations,
        m.branch_violations,
        m.vvr_mean,
        out.converged_reward
    );
    assert_eq!(m.steps, 96);
    assert_eq!(m.pf_failures, 0);
    assert!(
        m.cost_k < idle.cost_k,
        "SAC {} k ≥ idle {} k",
        m.cost_k,
        idle.cost_k
    );
    // An untrained network already acts near 0 (about constant 0's cost): ask for a
    // clear margin, so that passing needs learning (see the module doc for the figures).
    assert!(
        m.cost_k < zero.cost_k - 3.0,
        "SAC {} k is not 3 k below constant 0's {} k",
        m.cost_k,
        zero.cost_k
    );
    assert!(
        m.cost_k < rule.cost_k,
        "SAC {} k does not beat the rule policy's {} k",
        m.cost_k,
        rule.cost_k
    );
    assert!(
        m.voltage_violations <= 5,
        "{} violations",
        m.voltage_violations
    );
    // r' = r − penalties, summed over the day.
    assert!((t.reward + m.cost_k).abs() < 1e-9);
    assert!((t.final_reward - (t.reward - t.voltage_penalty - t.branch_penalty)).abs() < 1e-9);
}

/// The CI-sized clone test's teacher days: every this many-th training day (14 of 335).
const MPC_TEACHER_EVERY: usize = 24;

/// The `mpc-clone` preset's path end to end, CI-sized: its teacher (MPC with the profile
/// forecast, the far steps one balance each) run through every 24th training day, its
/// set-points cloned into a 2 × 64 actor before the one episode, which is warm-up (so the
/// agent tested is the clone). It must beat the rule policy on the test day and come
/// within 0.5 k of the teacher there: a clone that stopped fitting its teacher (a broken
/// cloning phase, demonstrations from the wrong observation, a teacher that no longer
/// plans) fails it. Figures got with exactly this test (2016-02-04): the rule 19.177 k, the
/// teacher 17.657 k, the clone 17.872 k with 0 violations; about 85 s of CPU, most of it the
/// teacher's 14 days.
#[test]
fn a_clone_of_mpc_from_a_few_days_beats_the_rule_policy() {
    let named = Preset::mpc_clone();
    let preset = Preset {
        sac: SacConfig {
            hidden_layers: 2,
            hidden_units: 64,
            bc_pretrain_updates: 4000,
            ..named.sac.clone()
        },
        demo_day_stride: MPC_TEACHER_EVERY,
        ..named.clone()
    };
    let mut env = l2_env_observing(preset.observation);
    let scenario = env.scenario_arc();
    let day = scenario.day("2016-02-04").unwrap();
    let (rule, _) = run_day(&mut env, &mut RulePolicy::new(), day).unwrap();
    let how = preset
        .demonstrator
        .mpc()
        .expect("mpc-clone's teacher is MPC");
    let teacher = rl2::paper::demonstrations::teacher_config(how, day).unwrap();
    let (mpc, _) = run_day(
        &mut env,
        &mut MpcPolicy::new(Arc::clone(&scenario), teacher),
        day,
    )
    .unwrap();

    let cache = tempfile::tempdir().unwrap();
    let set =
        rl2::paper::demonstrations::preset_demonstrations(&preset, &scenario, cache.path(), false)
            .expect("the teacher's days");
    assert_eq!(set.left_out, 0, "every teacher day solved");
    let out = train_seed1(&mut env, &preset, 1, set.demonstrations);
    let t = sac::adn::test_day_detail(&out.agent, &mut env, day, None).unwrap();
    let m = &t.metrics;
    eprintln!(
        "test day {day}: rule {:.3} k, the teacher {:.3} k, its clone {:.3} k ({} V, {} branch \
         viol.)",
        rule.cost_k, mpc.cost_k, m.cost_k, m.voltage_violations, m.branch_violations
    );
    assert_eq!(m.pf_failures, 0);
    assert!(
        m.cost_k < rule.cost_k,
        "the clone's {} k does not beat the rule policy's {} k",
        m.cost_k,
        rule.cost_k
    );
    assert!(
        m.cost_k < mpc.cost_k + 0.5,
        "the clone's {} k is not within 0.5 k of its teacher's {} k",
        m.cost_k,
        mpc.cost_k
    );
    assert!(
        m.voltage_violations <= 5,
        "{} violations",
        m.voltage_violations
    );
}

/// Every field but the wall time.
/// `s` with networks small enough that a few episodes run in seconds.
fn small(s: SacConfig) -> SacConfig {
    SacConfig {
        hidden_layers: 2,
        hidden_units: 32,
        batch_size: 32,
        replay_capacity: 1000,
        warmup_steps: 150,
        ..s
    }
}

/// A training of `episodes` into `dir`, checkpointed only at its end (or after
/// `stop_after` episodes).
fn run_in(dir: &Path, episodes: usize, seed: u64, stop_after: Option<usize>) -> TrainConfig {
    TrainConfig {
        episodes,
        seed,
        checkpoint_every: 0,
        out_dir: Some(dir.to_path_buf()),
        stop_after,
        ..TrainConfig::default()
    }
}

fn without_wall(log: &[EpisodeLog]) -> Vec<EpisodeLog> {
    log.iter()
        .map(|e| EpisodeLog {
            wall_s: 0.0,
            ..e.clone()
        })
        .collect()
}

#[test]
fn resume_on_the_adn_env_continues_like_an_uninterrupted_run() {
    // Small networks: the property does not depend on their size, and it runs in seconds.
    // The rl2 preset: its reward shaping (not in the checkpoint) must be carried over too.
    let sac = rl2_with(small);
    let tmp = tempfile::tempdir().unwrap();
    let whole_dir = tmp.path().join("whole");
    let cut_dir = tmp.path().join("cut");
    let cfg = |dir: &Path, stop_after| run_in(dir, 4, 7, stop_after);

    let mut env = l2_env();
    let whole = sac::adn::train(&mut env, &sac, &cfg(&whole_dir, None)).unwrap();

    // Interrupted after 2 episodes (updates have started: Adam, replay and targets are
    // part of the checkpoint), then resumed in a fresh environment.
    let mut env2 = l2_env();
    let first = sac::adn::train(&mut env2, &sac, &cfg(&cut_dir, Some(2))).unwrap();
    assert_eq!(first.log.len(), 2);
    assert!(
        first.agent.updates() > 0,
        "the checkpoint should hold updates"
    );
    let mut env3 = l2_env();
    let resumed = sac::adn::resume(
        &mut env3,
        &sac,
        &cut_dir.join(CHECKPOINT_FILE),
        &cfg(&cut_dir, None),
    )
    .unwrap();

    assert_eq!(without_wall(&resumed.log), without_wall(&whole.log));
    assert_eq!(resumed.agent.updates(), whole.agent.updates());
    let day = env.scenario().test_day();
    let a = sac::adn::test_day(&whole.agent, &mut env, day);
    let b = sac::adn::test_day(&resumed.agent, &mut env3, day);
    assert_eq!(a, b);
    // The log file on disk is the same too (except wall time).
    let read = |d: &Path| -> Vec<serde_json::Value> {
        std::fs::read_to_string(d.join(sac::LOG_FILE))
            .unwrap()
            .lines()
            .map(|l| {
                let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
                v.as_object_mut().unwrap().remove("wall_s");
                v
            })
            .collect()
    };
    assert_eq!(read(&whole_dir), read(&cut_dir));
}

/// The rule policy's set-points (as the environment applied them) on `days`: a
/// demonstrator that needs no solver.
fn rule_demonstrations(env: &mut AdnEnv, days: &[rl2::env::Day]) -> Vec<sac::adn::Demonstration> {
    use rand::SeedableRng;
    use rl2::env::{DayChoice, Policy};
    let mut out = Vec::new();
    for &day in days {
        env.reset(
            DayChoice::Named(day),
            &mut rand::rngs::StdRng::seed_from_u64(0),
        );
        let mut rule = RulePolicy::new();
        let mut action = vec![0.0; env.action_dim()];
        let mut setpoints = Vec::new();
        while !env.is_done() {
            rule.act(env, &mut action);
            env.step(&action);
            setpoints.push(env.last_setpoints().clone());
        }
        out.push(sac::adn::Demonstration {
            day,
            setpoints,
            labels: None,
            labelled: None,
        });
    }
    out
}

#[test]
fn demonstrations_pull_the_policy_toward_the_demonstrator_and_resume_exactly() {
    let sac = rl2_with(|s| SacConfig {
        demo_fraction: 0.5,
        bc_weight: 10.0,
        ..small(s)
    });
    let plain = rl2_with(|_| SacConfig {
        demo_fraction: 0.0,
        bc_weight: 0.0,
        ..sac.sac.clone()
    });
    let tmp = tempfile::tempdir().unwrap();
    let cfg = |dir: &Path, stop_after| run_in(dir, 6, 3, stop_after);
    let mut env = l2_env();
    let days: Vec<_> = env.scenario().training_days()[..3].to_vec();
    let demos: Arc<[sac::adn::Demonstration]> = Arc::from(rule_demonstrations(&mut env, &days));
    let with_demos = || sac::adn::TaskOptions {
        shield: None,
        demonstrations: Some(Arc::clone(&demos)),
    };

    // A preset that asks for demonstrations, given none, says so.
    let Err(err) = sac::adn::train(&mut env, &sac, &cfg(&tmp.path().join("none"), None)) else {
        panic!("a training without its demonstrations ran");
    };
    let err = err.to_string();
    assert!(err.contains("demo_fraction"), "{err}");

    let whole_dir = tmp.path().join("whole");
    let whole = sac::adn::train_with(&mut env, &sac, &cfg(&whole_dir, None), with_demos()).unwrap();
    let mut env2 = l2_env();
    let base = sac::adn::train(&mut env2, &plain, &cfg(&tmp.path().join("plain"), None)).unwrap();

    // How far each deterministic policy is from the demonstrator on its own days.
    let distance = |agent: &sac::SacAgent, env: &mut AdnEnv| -> f64 {
        use rand::SeedableRng;
        let (mut sum, mut n) = (0.0, 0usize);
        let mut want = vec![0.0; env.action_dim()];
        let mut got = vec![0f32; env.action_dim()];
        for demo in demos.iter() {
            env.reset(
                rl2::env::DayChoice::Named(demo.day),
                &mut rand::rngs::StdRng::seed_from_u64(0),
            );
            for sp in &demo.setpoints {
                let obs: Vec<f32> = env.observation().iter().map(|&x| x as f32).collect();
                agent.act_deterministic(&obs, &mut got);
                env.scenario().devices.setpoints_to_action(sp, &mut want);
                sum += want
                    .iter()
                    .zip(&got)
                    .map(|(w, g)| (w - f64::from(*g)).powi(2))
                    .sum::<f64>();
                n += 1;
                env.step_setpoints(sp);
            }
        }
        (sum / n as f64).sqrt()
    };
    let (d_demo, d_plain) = (
        distance(&whole.agent, &mut env),
        distance(&base.agent, &mut env2),
    );
    assert!(
        d_demo < 0.8 * d_plain,
        "behaviour cloning: RMS action distance to the demonstrator {d_demo:.3} with \
         demonstrations, {d_plain:.3} without"
    );

    // Cut after 3 episodes and resumed: the demonstrations are played again, not kept
    // in the checkpoint, and the run continues exactly.
    let cut_dir = tmp.path().join("cut");
    let mut env3 = l2_env();
    sac::adn::train_with(&mut env3, &sac, &cfg(&cut_dir, Some(3)), with_demos()).unwrap();
    let mut env4 = l2_env();
    let resumed = sac::adn::resume_with(
        &mut env4,
        &sac,
        &cut_dir.join(CHECKPOINT_FILE),
        &cfg(&cut_dir, None),
        with_demos(),
    )
    .unwrap();
    assert_eq!(without_wall(&resumed.log), without_wall(&whole.log));
}

#[test]
fn demonstrations_are_stored_with_the_learners_n_step_returns() {
    use rand::SeedableRng;
    use rl2::sac::Environment;
    let mut env = l2_env();
    let days: Vec<_> = env.scenario().training_days()[..2].to_vec();
    let demos: Arc<[sac::adn::Demonstration]> = Arc::from(rule_demonstrations(&mut env, &days));
    let buffer = |n_step: usize, env: &mut AdnEnv| {
        let preset = rl2_with(|s| SacConfig { n_step, ..s });
        sac::adn::AdnTask::for_preset(env, &preset)
            .with_demonstrations(Arc::clone(&demos))
            .demonstrations()
            .expect("two days of demonstrations")
    };
    let (one, three) = (buffer(1, &mut env), buffer(3, &mut env));
    assert_eq!(
        (one.len(), three.len()),
        (192, 192),
        "every step stored once"
    );
    // The same draws from both: slot k is step k in both (steps are stored in order).
    let (mut b1, mut b3) = (sac::Batch::default(), sac::Batch::default());
    one.sample(&mut rand::rngs::StdRng::seed_from_u64(5), 2000, &mut b1);
    three.sample(&mut rand::rngs::StdRng::seed_from_u64(5), 2000, &mut b3);
    assert_eq!((&b1.obs, &b1.action), (&b3.obs, &b3.action));
    let mut seen = [0usize; 4];
    for i in 0..2000 {
        let m = b3.horizon.get(i, 0) as usize;
        seen[m] += 1;
        assert_eq!(b1.horizon.get(i, 0), 1.0);
        if m == 1 {
            // A day's last step: nothing after it to sum.
            assert_eq!(b3.reward.get(i, 0), b1.reward.get(i, 0));
            assert_eq!(b3.next_obs.row(i), b1.next_obs.row(i));
        } else {
            assert_ne!(b3.next_obs.row(i), b1.next_obs.row(i), "row {i}: m = {m}");
        }
    }
    // Two steps of each day end short of 3 (m = 2 and 1); the other 94 have m = 3.
    assert!(seen[0] == 0 && seen[1] > 0 && seen[2] > 0, "{seen:?}");
    assert!(seen[3] > 25 * (seen[1] + seen[2]), "{seen:?}");
}

/// The balance map (`sac.action_map` = `balance`, `rl2::env::balance`) from the
/// demonstrations to the agent's file: a demonstrator's set-points are stored as the
/// learner's own actions under the map (not as eq. 22's), and an agent trained with it
/// keeps the map in its checkpoint, so the deterministic test acts through it.
#[test]
fn balance_map_reaches_the_replay_buffer_and_the_agent_file() {
    use rand::SeedableRng;
    use rl2::env::{ActionMap, DayChoice};
    use rl2::sac::Environment;
    let mut env = l2_env();
    let day = env.scenario().training_days()[3];
    // DGs held at 0.3 MW: in the balance map that is a different action at every step.
    let mut sp = env.scenario().devices.zero_setpoints();
    sp.dg_p_mw.fill(0.3);
    let steps = env.scenario().steps;
    let demos: Arc<[sac::adn::Demonstration]> = Arc::from(vec![sac::adn::Demonstration {
        day,
        setpoints: vec![sp.clone(); steps],
        labels: None,
        labelled: None,
    }]);
    // What each step's learner action must be, beside the step's observation.
    let mut want: Vec<(Vec<f32>, Vec<f32>)> = Vec::new();
    env.reset(
        DayChoice::Named(day),
        &mut rand::rngs::StdRng::seed_from_u64(0),
    );
    let (mut a, mut raw) = (vec![0.0; 8], vec![0.0; 8]);
    let mut differ = 0;
    while !env.is_done() {
        let obs: Vec<f32> = env.observation().iter().map(|&x| x as f32).collect();
        env.scenario().devices.setpoints_to_action(&sp, &mut a);
        env.learner_action(ActionMap::Balance, &a, &mut raw);
        differ += usize::from((raw[1] - a[1]).abs() > 0.05); // DG 2 swings
        want.push((obs, raw.iter().map(|&x| x as f32).collect()));
        env.step_setpoints(&sp);
    }
    assert!(
        differ > steps / 2,
        "only {differ} steps where the maps differ"
    );
    let preset = rl2_with(|s| SacConfig {
        action_map: ActionMap::Balance,
        ..small(s)
    });
    let buffer = sac::adn::AdnTask::for_preset(&mut env, &preset)
        .with_demonstrations(Arc::clone(&demos))
        .demonstrations()
        .expect("a day of demonstrations");
    let mut batch = sac::Batch::default();
    buffer.sample(&mut rand::rngs::StdRng::seed_from_u64(2), 500, &mut batch);
    // The task replays the learner's action through the map, so its states agree with
    // the hand-made ones to rounding, not to the bit: each sampled row is matched to the
    // nearest step of the day.
    let gap = |x: &[f32], y: &[f32]| {
        x.iter()
            .zip(y)
            .map(|(a, b)| (a - b).abs())
            .fold(0f32, f32::max)
    };
    for i in 0..500 {
        let (obs, expect) = want
            .iter()
            .min_by(|p, q| gap(&p.0, batch.obs.row(i)).total_cmp(&gap(&q.0, batch.obs.row(i))))
            .unwrap();
        assert!(gap(obs, batch.obs.row(i)) < 1e-4, "row {i}: no such step");
        assert!(
            gap(expect, batch.action.row(i)) < 1e-4,
            "row {i}: {:?} against {expect:?}",
            batch.action.row(i)
        );
    }

    // Trained with the map, saved and read back: the file has it, and the test day runs
    // through it (the same actor read as eq. 22's set-points gives another day).
    let tmp = tempfile::tempdir().unwrap();
    let out = sac::adn::train(&mut env, &preset, &run_in(tmp.path(), 3, 5, None)).unwrap();
    let agent = sac::SacAgent::load(&tmp.path().join(CHECKPOINT_FILE)).unwrap();
    assert_eq!(agent.config().action_map, ActionMap::Balance);
    let test = env.scenario().test_day();
    let reported = sac::adn::test_day(&agent, &mut env, test);
    assert_eq!(reported, sac::adn::test_day(&out.agent, &mut env, test));
    let by_hand = |env: &mut AdnEnv, map: ActionMap| {
        env.reset(
            DayChoice::Named(test),
            &mut rand::rngs::StdRng::seed_from_u64(0),
        );
        let (mut act, mut raw, mut set) = (vec![0f32; 8], vec![0.0; 8], vec![0.0; 8]);
        while !env.is_done() {
            let obs: Vec<f32> = env.observation().iter().map(|&x| x as f32).collect();
            agent.act_deterministic(&obs, &mut act);
            for (r, x) in raw.iter_mut().zip(&act) {
                *r = f64::from(*x);
            }
            env.setpoint_action(map, &raw, &mut set);
            env.step(&set);
        }
        env.day_metrics().cost_k
    };
    assert_eq!(reported.cost_k, by_hand(&mut env, ActionMap::Balance));
    assert_ne!(reported.cost_k, by_hand(&mut env, ActionMap::Setpoints));
}

/// DART's demonstrations (`demonstrator.mpc_persistence.action_noise`): a day driven by
/// one set of set-points and labelled with another is stored with the labels as the
/// actions and everything else (observations, rewards, next states) as the applied
/// set-points made it.
#[test]
fn labelled_demonstrations_store_the_label_and_the_applied_path() {
    use rand::SeedableRng;
    use rl2::sac::Environment;
    let mut env = l2_env();
    let day = env.scenario().training_days()[5];
    let steps = env.scenario().steps;
    let mut applied = env.scenario().devices.zero_setpoints();
    applied.dg_p_mw.fill(0.3);
    let mut label = applied.clone();
    label.dg_p_mw.fill(0.6);
    label.bess_p_mw.fill(0.05);
    let preset = rl2_with(small);
    let buffer_of = |env: &mut AdnEnv, labels: Option<Vec<rl2::env::Setpoints>>| {
        let demos: Arc<[sac::adn::Demonstration]> = Arc::from(vec![sac::adn::Demonstration {
            day,
            setpoints: vec![applied.clone(); steps],
            labels,
            labelled: None,
        }]);
        sac::adn::AdnTask::for_preset(env, &preset)
            .with_demonstrations(demos)
            .demonstrations()
            .expect("a day of demonstrations")
    };
    let plain = buffer_of(&mut env, None);
    let labelled = buffer_of(&mut env, Some(vec![label.clone(); steps]));
    let mut want = vec![0.0; 8];
    env.scenario()
        .devices
        .setpoints_to_action(&label, &mut want);
    let (mut a, mut b) = (sac::Batch::default(), sac::Batch::default());
    plain.sample(&mut rand::rngs::StdRng::seed_from_u64(4), 200, &mut a);
    labelled.sample(&mut rand::rngs::StdRng::seed_from_u64(4), 200, &mut b);
    assert_eq!(a.obs.as_slice(), b.obs.as_slice());
    assert_eq!(a.next_obs.as_slice(), b.next_obs.as_slice());
    assert_eq!(a.reward.as_slice(), b.reward.as_slice());
    for i in 0..200 {
        for (x, y) in b.action.row(i).iter().zip(&want) {
            assert!((f64::from(*x) - y).abs() < 1e-6, "row {i}: {x} against {y}");
        }
        assert!(
            a.action.row(i) != b.action.row(i),
            "row {i}: the applied action"
        );
    }
}

/// An MPC demonstrator that solves every K-th step only: the steps that followed its
/// plan drive the day but are not stored, so the buffer holds the solved steps' rows,
/// each as the whole day's play made it.
#[test]
fn only_the_labelled_steps_of_a_demonstration_are_stored() {
    use rand::SeedableRng;
    use rl2::sac::Environment;
    let mut env = l2_env();
    let day = env.scenario().training_days()[3];
    let steps = env.scenario().steps;
    let mut sp = env.scenario().devices.zero_setpoints();
    sp.dg_p_mw.fill(0.4);
    let preset = rl2_with(small);
    let buffer_of = |env: &mut AdnEnv, labelled: Option<Vec<bool>>| {
        let demos: Arc<[sac::adn::Demonstration]> = Arc::from(vec![sac::adn::Demonstration {
            day,
            setpoints: vec![sp.clone(); steps],
            labels: None,
            labelled,
        }]);
        sac::adn::AdnTask::for_preset(env, &preset)
            .with_demonstrations(demos)
            .demonstrations()
            .expect("a day of demonstrations")
    };
    let every = buffer_of(&mut env, None);
    let solved: Vec<bool> = (0..steps).map(|k| k % 4 == 0).collect();
    let fourth = buffer_of(&mut env, Some(solved));
    assert_eq!(every.len(), steps);
    assert_eq!(fourth.len(), steps.div_ceil(4));
    let rows = |buf: &sac::ReplayBuffer| {
        let mut batch = sac::Batch::default();
        buf.sample(&mut rand::rngs::StdRng::seed_from_u64(9), 4000, &mut batch);
        let mut out: Vec<(Vec<f32>, Vec<f32>, f32)> = (0..4000)
            .map(|i| {
                (
                    batch.obs.row(i).to_vec(),
                    batch.next_obs.row(i).to_vec(),
                    batch.reward.get(i, 0),
                )
            })
            .collect();
        out.sort_by(|a, b| a.partial_cmp(b).expect("finite rows"));
        out.dedup();
        out
    };
    let (all, kept) = (rows(&every), rows(&fourth));
    assert_eq!(all.len(), steps, "every step's row drawn at least once");
    assert_eq!(kept.len(), steps.div_ceil(4));
    for row in &kept {
        assert!(
            all.contains(row),
            "a stored row the whole day's play did not make"
        );
    }
}
