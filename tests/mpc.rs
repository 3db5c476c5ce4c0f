//! The MPC controller and the in-process optimum, as a user runs them: on a three-bus
//! feeder (fast enough to re-solve every step of a whole day in a test), through the
//! library and through `rl2 simulate --policy mpc:...`.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;

use rl2::baseline::{build, solve_in_process};
use rl2::env::{run_day, AdnEnv, NoPenalty, Policy, Scenario};
use rl2::mpc::{MpcConfig, MpcPolicy};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Slack 1 – 2 – 3 on 12.66 kV; bus 3's load pulls its voltage near the lower limit at
/// the evening peak, so the model's band binds.
const CASE: &str = "function mpc = three
mpc.version = '2';
mpc.baseMVA = 10;
mpc.bus = [
	1	3	0	0	0	0	1	1	0	12.66	1	1.1	0.9;
	2	1	1.0	0.4	0	0	1	1	0	12.66	1	1.1	0.9;
	3	1	2.5	1.0	0	0	1	1	0	12.66	1	1.1	0.9;
];
mpc.gen = [
	1	0	0	10	-10	1	100	1	10	0	0	0	0	0	0	0	0	0	0	0	0;
];
mpc.branch = [
	1	2	0.03	0.03	0	0	0	0	0	0	1	-360	360;
	2	3	0.05	0.04	0	0	0	0	0	0	1	-360	360;
];
";

fn scenario_json(profile: &Path, load_scale: f64) -> String {
    format!(
        r#"{{
  "name": "three", "case_file": "three.m",
  "v_min_pu": 0.95, "v_max_pu": 1.05, "s_max_mva": 5.0, "dt_h": 0.25, "steps": 96,
  "profiles": {{"file": "{}", "load_column": "mv_urban_pload", "scaling": "annual_max", "clock": "eu_summer_time"}},
  "tariff": {{"buy": [
      {{"from": "00:00", "to": "08:00", "price_per_kwh": 0.3}},
      {{"from": "08:00", "to": "18:00", "price_per_kwh": 1.0}},
      {{"from": "18:00", "to": "24:00", "price_per_kwh": 0.6}}],
    "sell_fraction_of_buy": 0.5}},
  "test_day": "2016-02-04",
  "validation_days": {{"list": ["2016-03-01"]}},
  "training_noise": {{"sigma": 0.03, "clip_min": 0.91, "clip_max": 1.09}},
  "dgs": [{{"bus": 3, "p_min_mw": 0.0, "p_max_mw": {dg}, "q_min_mvar": -0.4, "q_max_mvar": 0.6, "ramp_mw_per_step": 0.2, "p_initial_mw": 0.0, "cost_per_kwh": 0.55}}],
  "pvs": [{{"bus": 2, "s_max_mva": 1.0, "profile_column": "PV3"}}],
  "batteries": [{{"bus": 3, "p_min_mw": -0.5, "p_max_mw": 0.5, "energy_mwh": 2.0, "soc_min_frac": 0.1, "soc_max_frac": 0.9, "soc_initial_frac": 0.5, "efficiency": 0.95, "cost_charge_per_kwh": 0.02, "cost_discharge_per_kwh": 0.02}}]
}}"#,
        profile.display(),
        dg = 0.8 * load_scale.max(1.0),
    )
}

/// A scenario directory with the three-bus case; `load_scale` multiplies the loads.
fn write_scenario(dir: &Path, profile: &Path, load_scale: f64) -> Arc<Scenario> {
    let case = CASE
        .replace(
            "1.0\t0.4",
            &format!("{}\t{}", 1.0 * load_scale, 0.4 * load_scale),
        )
        .replace(
            "2.5\t1.0",
            &format!("{}\t{}", 2.5 * load_scale, 1.0 * load_scale),
        );
    std::fs::write(dir.join("three.m"), case).unwrap();
    std::fs::write(
        dir.join("scenario.json"),
        scenario_json(profile, load_scale),
    )
    .unwrap();
    Arc::new(Scenario::load(dir).unwrap())
}

/// The day's demonstration file is in the cache directory `dir` (a demonstrator's own).
fn assert_day_cached(cache: &std::path::Path, dir: &str, day: rl2::env::Day) {
    let file = cache.join(dir).join(format!("{day}.json"));
    assert!(file.is_file(), "{} missing", file.display());
}

fn profile_path() -> PathBuf {
    root().join("cases/profiles/simbench-mv-profiles-2016.csv")
}

fn mpc(scenario: &Arc<Scenario>, spec: &str) -> MpcPolicy {
    MpcPolicy::new(Arc::clone(scenario), MpcConfig::parse(spec, None).unwrap())
}

#[test]
fn oracle_mpc_lands_on_the_optimum_of_the_day() {
    let dir = tempfile::tempdir().unwrap();
    let s = write_scenario(dir.path(), &profile_path(), 1.0);
    let day = s.test_day();
    let optimum = solve_in_process(&build(&s, day).unwrap()).unwrap();
    let exact = optimum.exactness.as_ref().unwrap();
    assert!(exact.exact, "{:?}", exact.finding);
    let opt_k = optimum.schedule.as_ref().unwrap().objective_k;

    let mut env = AdnEnv::new(Arc::clone(&s), Arc::new(NoPenalty)).unwrap();
    let mut oracle = mpc(&s, "mpc:oracle");
    let (m, _) = run_day(&mut env, &mut oracle, day).unwrap();
    let gap = (m.cost_k - opt_k) / opt_k;
    assert!(
        gap.abs() < 5e-3,
        "oracle MPC {} k vs optimum {opt_k} k",
        m.cost_k
    );
    assert_eq!(oracle.log().len(), 96);
    let sum = oracle.summary();
    assert_eq!((sum.steps, sum.fallback_steps), (96, 0));
    assert!(sum.solve_time_max_s >= sum.solve_time_mean_s && sum.solve_time_mean_s > 0.0);

    // Persistence is worse than the oracle (it cannot see the evening), but not by much,
    // and twice the same.
    let mut persistence = mpc(&s, "mpc:persistence");
    let (a, _) = run_day(&mut env, &mut persistence, day).unwrap();
    let (b, _) = run_day(&mut env, &mut persistence, day).unwrap();
    assert_eq!(a.cost_k, b.cost_k);
    assert!(a.cost_k >= m.cost_k - 1e-6, "{} < {}", a.cost_k, m.cost_k);
}

/// Re-planning every 4 steps: a quarter of the solves, the steps between applying the
/// last plan's set-points for them. With the oracle's forecast the plan is the day's
/// optimum from there on, so following it lands on the optimum as re-solving does.
#[test]
fn an_mpc_that_replans_every_four_steps_follows_its_plan_in_between() {
    let dir = tempfile::tempdir().unwrap();
    let s = write_scenario(dir.path(), &profile_path(), 1.0);
    let day = s.test_day();
    let optimum = solve_in_process(&build(&s, day).unwrap()).unwrap();
    let opt_k = optimum.schedule.as_ref().unwrap().objective_k;
    let config = MpcConfig::parse("mpc:oracle", None)
        .unwrap()
        .replanning_every(4)
        .unwrap();
    let mut hourly = MpcPolicy::new(Arc::clone(&s), config);
    let mut env = AdnEnv::new(Arc::clone(&s), Arc::new(NoPenalty)).unwrap();
    let (m, _) = run_day(&mut env, &mut hourly, day).unwrap();
    assert!(
        ((m.cost_k - opt_k) / opt_k).abs() < 5e-3,
        "oracle MPC every 4 steps {} k vs optimum {opt_k} k",
        m.cost_k
    );
    let log = hourly.log();
    assert_eq!(log.len(), 96);
    for (t, step) in log.iter().enumerate() {
        let want = (t % 4 != 0).then_some(t - t % 4);
        assert_eq!(step.planned_at, want, "step {t}");
        assert_eq!(step.fallback, None, "step {t}");
    }
    // The mean solve time is over the 24 solves, not diluted by the planned steps.
    let sum = hourly.summary();
    let solved: Vec<f64> = log
        .iter()
        .filter(|s| s.planned_at.is_none())
        .map(|s| s.solve_time_s)
        .collect();
    assert_eq!(solved.len(), 24);
    let mean = solved.iter().sum::<f64>() / 24.0;
    assert!((sum.solve_time_mean_s - mean).abs() < 1e-12);
    // Persistence that re-plans hourly sees each new measurement only on the hour: a
    // different controller, not the every-step one.
    let every = run_day(&mut env, &mut mpc(&s, "mpc:persistence"), day)
        .unwrap()
        .0;
    let config = MpcConfig::parse("mpc:persistence", None)
        .unwrap()
        .replanning_every(4)
        .unwrap();
    let (sparse, _) = run_day(&mut env, &mut MpcPolicy::new(Arc::clone(&s), config), day).unwrap();
    assert_ne!(sparse.cost_k, every.cost_k);
}

/// The profile file with every value of `day` after its first step multiplied by
/// `factor` (loads and PV): the same present, another future.
fn profile_with_other_future(dir: &Path, day: &str, factor: f64) -> PathBuf {
    let text = std::fs::read_to_string(profile_path()).unwrap();
    let mut out = String::with_capacity(text.len());
    for line in text.lines() {
        let mut fields: Vec<String> = line.split(',').map(str::to_string).collect();
        let is_future = fields[0].starts_with(day) && !fields[0].ends_with("T00:00");
        if is_future {
            for f in fields.iter_mut().skip(1) {
                if let Ok(x) = f.parse::<f64>() {
                    *f = (x * factor).to_string();
                }
            }
        }
        out.push_str(&fields.join(","));
        out.push('\n');
    }
    let path = dir.join("profiles.csv");
    std::fs::write(&path, out).unwrap();
    path
}

/// The first action of `spec` on the test day.
fn first_action(s: &Arc<Scenario>, spec: &str) -> Vec<f64> {
    let mut env = AdnEnv::new(Arc::clone(s), Arc::new(NoPenalty)).unwrap();
    env.reset(
        rl2::env::DayChoice::Named(s.test_day()),
        &mut rand::SeedableRng::seed_from_u64(0),
    );
    let mut policy = mpc(s, spec);
    let mut action = vec![0.0; env.action_dim()];
    policy.act(&env, &mut action);
    action
}

#[test]
fn persistence_never_reads_a_future_load() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    // In February the file's labels are the env's clock (CET): the day's first step is
    // the row 2016-02-04T00:00. Scaled down, not up: the loads are scaled by the annual
    // maximum, which a larger future would move, and with it the present.
    let other = profile_with_other_future(b.path(), "2016-02-04", 0.7);
    let same = write_scenario(a.path(), &profile_path(), 1.0);
    let changed = write_scenario(b.path(), &other, 1.0);
    let p1 = first_action(&same, "mpc:persistence");
    let p2 = first_action(&changed, "mpc:persistence");
    assert_eq!(
        p1, p2,
        "persistence's first decision moved with the future profile"
    );
    // The oracle does read it: the check above can fail.
    assert_ne!(
        first_action(&same, "mpc:oracle"),
        first_action(&changed, "mpc:oracle")
    );
}

/// `mpc:blend:H`, the profile plus the measured deviation from it: like persistence, it
/// never reads the test day's future; with a half-life far below a step it is the
/// profile forecast; with 2 h it is neither the profile nor persistence.
#[test]
fn blend_reads_the_present_and_the_profile_only() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let other = profile_with_other_future(b.path(), "2016-02-04", 0.7);
    let same = write_scenario(a.path(), &profile_path(), 1.0);
    let changed = write_scenario(b.path(), &other, 1.0);
    let blend = first_action(&same, "mpc:blend:2");
    assert_eq!(blend, first_action(&changed, "mpc:blend:2"));
    assert_eq!(
        first_action(&same, "mpc:blend:0.000001"),
        first_action(&same, "mpc:profile")
    );
    assert_ne!(blend, first_action(&same, "mpc:profile"));
    assert_ne!(blend, first_action(&same, "mpc:persistence"));
}

/// `far_block_hours`: after the fine steps the model merges blocks of that many hours,
/// ending on the clock's multiples of them, and still reaches the end of the day. At
/// 00:00 with 4 fine steps: 4 + 23 hourly periods, 4 + 1 + 11 two-hour ones (01:00–02:00,
/// then 02:00–04:00 … 22:00–24:00), 4 + 1 for the whole rest of the day.
#[test]
fn far_blocks_of_hours_shrink_the_model_to_the_end_of_the_day() {
    let dir = tempfile::tempdir().unwrap();
    let s = write_scenario(dir.path(), &profile_path(), 1.0);
    let day = s.test_day();
    for (hours, periods) in [(1, 27), (2, 16), (24, 5)] {
        let config = MpcConfig::parse_with("persistence", None, Some(4))
            .and_then(|c| c.merging_far_hours(hours))
            .unwrap();
        let mut env = AdnEnv::new(Arc::clone(&s), Arc::new(NoPenalty)).unwrap();
        env.reset(
            rl2::env::DayChoice::Named(day),
            &mut <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(0),
        );
        let mut controller = MpcPolicy::new(Arc::clone(&s), config);
        let mut action = vec![0.0; env.action_dim()];
        controller.act(&env, &mut action);
        let first = &controller.log()[0];
        assert_eq!((first.horizon, first.periods), (96, periods), "{hours} h");
        assert!(first.fallback.is_none(), "{hours} h: {:?}", first.fallback);
    }
}

/// The far steps as one balance each (`--far-model balance`): the same periods as the
/// network's far steps, none of the feeder's buses or branches there, and a day that
/// costs what the network model's day costs (on this feeder within 0.5 %; on ieee33 and
/// ieee69 the same to 0.02 k a day at about 0.4 × the solve time, results/study).
#[test]
fn a_far_balance_mpc_plans_the_day_of_the_network_mpc_with_a_smaller_model() {
    use rl2::mpc::FarModel;
    let dir = tempfile::tempdir().unwrap();
    let s = write_scenario(dir.path(), &profile_path(), 1.0);
    let day = s.test_day();
    let mut env = AdnEnv::new(Arc::clone(&s), Arc::new(NoPenalty)).unwrap();
    let mut days = Vec::new();
    for far in [FarModel::Network, FarModel::Balance] {
        let config = MpcConfig::parse_with("profile", None, Some(4))
            .and_then(|c| c.merging_far_hours(2))
            .and_then(|c| c.modelling_far(far))
            .unwrap();
        let mut controller = MpcPolicy::new(Arc::clone(&s), config);
        let (m, _) = run_day(&mut env, &mut controller, day).unwrap();
        let first = controller.log()[0].clone();
        assert_eq!((first.horizon, first.periods), (96, 16), "{far:?}");
        assert_eq!(controller.summary().fallback_steps, 0, "{far:?}");
        days.push(m.cost_k);
    }
    let gap = (days[1] - days[0]) / days[0];
    assert!(
        gap.abs() < 5e-3,
        "network {} k, balance {} k",
        days[0],
        days[1]
    );
    // A far balance without fine steps is refused: every step would be far.
    let unfine = MpcConfig::parse("profile", None).unwrap();
    let err = unfine.modelling_far(FarModel::Balance).unwrap_err();
    assert!(err.to_string().contains("needs fine steps"), "{err}");
}

fn rl2(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rl2"))
        .args(args)
        .output()
        .unwrap()
}

/// Runs rl2, which must succeed; its standard output.
fn rl2_ok(args: &[&str]) -> Vec<u8> {
    let out = rl2(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

#[test]
fn bad_mpc_input_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    write_scenario(dir.path(), &profile_path(), 1.0);
    let case = dir.path().to_str().unwrap();
    // Each case: the arguments after `simulate --case DIR`, and what the error says.
    let cases: [(&str, &str); 13] = [
        ("--policy rule --far-block-hours 2", "are the MPC's"),
        (
            "--policy mpc:persistence --far-block-hours 2",
            "need fine steps",
        ),
        (
            "--policy mpc:persistence --fine-steps 4 --far-block-hours 0",
            "use 1 to 24",
        ),
        ("--policy mpc:perfect", "unknown MPC forecast `perfect`"),
        ("--policy mpc:persistence --horizon 0", "horizon"),
        ("--policy rule --horizon 4", "are the MPC's"),
        ("--policy rule --replan-every 2", "are the MPC's"),
        (
            "--policy mpc:persistence --fine-steps 4 --replan-every 5",
            "re-plan at most every 4",
        ),
        (
            "--policy mpc:persistence --replan-every 0",
            "0 steps between solves",
        ),
        ("--policy mpc:oracle --day 2017-05-01", "2017-05-01"),
        ("--policy rule --far-model balance", "are the MPC's"),
        (
            "--policy mpc:profile --far-model balance",
            "a far balance needs fine steps",
        ),
        (
            "--policy mpc:profile --fine-steps 4 --far-model copper",
            "far model `copper`: use network or balance",
        ),
    ];
    for (extra, needle) in cases {
        let mut args = vec!["simulate", "--case", case];
        args.extend(extra.split_whitespace());
        let out = rl2(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{extra:?} succeeded");
        assert!(err.contains(needle), "{extra:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

#[test]
fn a_step_the_hard_limits_cannot_meet_uses_the_slack_and_the_trace_says_so() {
    let dir = tempfile::tempdir().unwrap();
    // Loads 2.5× the base: at the evening peak no set-point keeps bus 3 above 0.95 pu
    // and the first branch inside its 5 MVA (the DG ramps 0.2 MW a step).
    write_scenario(dir.path(), &profile_path(), 2.5);
    let csv = dir.path().join("trace.csv");
    let stdout = rl2_ok(&[
        "simulate",
        "--case",
        dir.path().to_str().unwrap(),
        "--policy",
        "mpc:persistence",
        "--horizon",
        "8",
        "--csv",
        csv.to_str().unwrap(),
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_slice(&stdout).unwrap();
    assert!(v["mpc"]["relaxed_steps"].as_u64().unwrap() > 0, "{v}");
    assert!(v["voltage_violations"].as_u64().unwrap() > 0, "{v}");
    assert_eq!(v["steps"], 96, "the day ran to its end: {v}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|c| *c == name).unwrap();
    let (band, rating) = (
        col("controller_band_slack_pu2"),
        col("controller_capacity_slack_mva2"),
    );
    let relaxed = text
        .lines()
        .skip(1)
        .filter(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let num = |k: usize| f[k].parse::<f64>().unwrap();
            num(band) > 1e-6 || num(rating) > 1e-6
        })
        .count();
    assert_eq!(relaxed as u64, v["mpc"]["relaxed_steps"].as_u64().unwrap());
}

#[test]
fn rl2_test_puts_an_agent_beside_the_mpc_by_price_window() {
    let dir = tempfile::tempdir().unwrap();
    write_scenario(dir.path(), &profile_path(), 1.0);
    let case = dir.path().to_str().unwrap();
    let agent = dir.path().join("agent");
    rl2_ok(&[
        "train",
        "--case",
        case,
        "--episodes",
        "2",
        "--seed",
        "1",
        "--out",
        agent.to_str().unwrap(),
    ]);
    let figure = dir.path().join("dispatch.svg");
    let stdout = rl2_ok(&[
        "test",
        "--case",
        case,
        "--policy",
        agent.to_str().unwrap(),
        "--mpc",
        "persistence",
        "--figure",
        figure.to_str().unwrap(),
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_slice(&stdout).unwrap();
    let versus = &v["versus"];
    assert_eq!(versus["policy"], "mpc:persistence");
    // Three price windows in this tariff; each side's windows add up to its day.
    for (side, total) in [
        ("agent_by_window", v["cost_k"].as_f64().unwrap()),
        ("mpc_by_window", versus["cost_k"].as_f64().unwrap()),
    ] {
        let windows = versus[side].as_array().unwrap();
        assert_eq!(windows.len(), 3, "{side}: {windows:?}");
        assert_eq!(windows[0]["window"], "00:00–08:00");
        let sum: f64 = windows.iter().map(|w| w["total_k"].as_f64().unwrap()).sum();
        assert!((sum - total).abs() < 1e-9, "{side}: {sum} vs {total}");
        for w in windows {
            let parts = ["dg_k", "bess_k", "grid_k"].map(|k| w[k].as_f64().unwrap());
            let total_k = w["total_k"].as_f64().unwrap();
            assert!((parts.iter().sum::<f64>() - total_k).abs() < 1e-9, "{w}");
        }
    }
    let svg = std::fs::read_to_string(&figure).unwrap();
    assert!(
        svg.contains("mpc:persistence"),
        "the MPC's day is not in the figure"
    );
}

/// The default preset learns from demonstrations: `rl2 train` makes the optimum of every
/// training day itself, caches it per day, and a second training reads the cache; a
/// cache file that is not one (truncated, another scenario's) is solved again. (The
/// preset file only makes the networks small; the demonstrations are the default's.)
#[test]
fn rl2_train_makes_and_caches_the_demonstrations_of_every_training_day() {
    let dir = tempfile::tempdir().unwrap();
    let s = write_scenario(dir.path(), &profile_path(), 1.0);
    let case = dir.path().to_str().unwrap();
    let preset = dir.path().join("demo.json");
    std::fs::write(
        &preset,
        r#"{"base": "rl2", "name": "demo-test", "sac": {"hidden_layers": 1, "hidden_units": 16,
            "batch_size": 32, "replay_capacity": 500, "warmup_steps": 96}}"#,
    )
    .unwrap();
    let cache = dir.path().join("cache");
    let train = |out: &str| -> serde_json::Value {
        let out = dir.path().join(out);
        rl2_ok(&[
            "train",
            "--case",
            case,
            "--episodes",
            "2",
            "--out",
            out.to_str().unwrap(),
            "--preset",
            preset.to_str().unwrap(),
            "--demo-cache",
            cache.to_str().unwrap(),
            "--quiet",
        ]);
        let text = std::fs::read_to_string(out.join("train.json")).unwrap();
        serde_json::from_str(&text).unwrap()
    };
    let n = s.training_days().len() as u64;
    let first = train("a");
    let d = &first["demonstrations"];
    assert_eq!(
        d["days"].as_u64().unwrap() + d["left_out"].as_u64().unwrap(),
        n
    );
    assert!(d["days"].as_u64().unwrap() > n / 2, "{d}");
    assert_eq!(d["solved_now"], n);
    let default = rl2::sac::Preset::rl2();
    assert!(default.sac.demo_fraction > 0.0);
    assert_eq!(
        first["preset"]["sac"]["demo_fraction"],
        default.sac.demo_fraction
    );
    assert_eq!(std::fs::read_dir(&cache).unwrap().count() as u64, n);

    let day = s.training_days()[0].to_string();
    std::fs::write(cache.join(format!("{day}.json")), "{\"day\": ").unwrap();
    let second = train("b");
    assert_eq!(second["demonstrations"]["solved_now"], 1);
    assert_eq!(second["demonstrations"]["days"], d["days"]);
    // The same demonstrations and seed: the same training.
    assert_eq!(second["test"], first["test"]);
}

/// MPC persistence with 8 fine steps and no noise: the demonstrator of these tests.
const FINE8: rl2::paper::demonstrations::MpcDemonstrator =
    rl2::paper::demonstrations::MpcDemonstrator {
        forecast: "persistence",
        fine_steps: Some(8),
        action_noise: 0.0,
        replan_every: 1,
        far_block_hours: 1,
        kkt_refinement_rounds: rl2::baseline::CLARABEL_REFINEMENT_ROUNDS,
        far_model: rl2::sac::FarSteps::Network,
    };

/// MPC as a demonstrator (`"demonstrator": {"mpc_persistence": ...}` in a preset): a
/// training day run through the controller, its applied set-points cached per day;
/// replayed through the environment they cost what the controller's own run costs, and
/// a second call reads them from the cache instead of running the day again.
#[test]
fn mpc_demonstrations_replay_the_controllers_day_and_are_cached() {
    use rl2::env::DayChoice;
    use rl2::paper::demonstrations::day_mpc_runs;
    let dir = tempfile::tempdir().unwrap();
    let s = write_scenario(dir.path(), &profile_path(), 1.0);
    let day = s.training_days()[10];
    let cache = dir.path().join("cache");
    let set = day_mpc_runs(&s, &[day], &cache, FINE8, false).unwrap();
    assert_eq!(
        (set.demonstrations.len(), set.solved, set.left_out),
        (1, 1, 0)
    );
    let demo = &set.demonstrations[0];
    assert_eq!((demo.day, demo.setpoints.len()), (day, 96));
    assert_day_cached(&cache, "mpc-persistence-fine8", day);

    let mut env = AdnEnv::new(Arc::clone(&s), Arc::new(NoPenalty)).unwrap();
    let config = MpcConfig::parse_with("persistence", None, Some(8)).unwrap();
    let mut controller = MpcPolicy::new(Arc::clone(&s), config);
    let (own, _) = run_day(&mut env, &mut controller, day).unwrap();
    env.reset(
        DayChoice::Named(day),
        &mut <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(0),
    );
    for sp in &demo.setpoints {
        env.step_setpoints(sp);
    }
    let replayed = env.day_metrics().cost_k;
    assert!(
        (replayed - own.cost_k).abs() < 1e-9,
        "{replayed} against {}",
        own.cost_k
    );

    let again = day_mpc_runs(&s, &[day], &cache, FINE8, false).unwrap();
    assert_eq!(again.solved, 0, "read from the cache");
    assert_eq!(again.demonstrations[0], *demo);
}

/// DART's noise-driven MPC days (`action_noise` in a preset's MPC demonstrator): each
/// step's label is the controller's own choice at the state the noisy day reached, and
/// what was applied is that choice plus noise; the noisy days and the profile
/// forecast's days have cache directories of their own.
#[test]
fn noisy_mpc_demonstrations_label_the_controllers_own_choice() {
    use rl2::env::DayChoice;
    use rl2::paper::demonstrations::{day_mpc_runs, MpcDemonstrator};
    let dir = tempfile::tempdir().unwrap();
    let s = write_scenario(dir.path(), &profile_path(), 1.0);
    let day = s.training_days()[20];
    let cache = dir.path().join("cache");
    let how = MpcDemonstrator {
        action_noise: 0.2,
        ..FINE8
    };
    let set = day_mpc_runs(&s, &[day], &cache, how, false).unwrap();
    let demo = &set.demonstrations[0];
    let labels = demo.labels.as_ref().expect("a noisy day has labels");
    assert_eq!((demo.setpoints.len(), labels.len()), (96, 96));
    assert_day_cached(&cache, "mpc-persistence-fine8-noise0.2", day);

    let mut env = AdnEnv::new(Arc::clone(&s), Arc::new(NoPenalty)).unwrap();
    let config = MpcConfig::parse_with("persistence", None, Some(8)).unwrap();
    let mut controller = MpcPolicy::new(Arc::clone(&s), config);
    env.reset(
        DayChoice::Named(day),
        &mut <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(0),
    );
    let mut action = vec![0.0; env.action_dim()];
    let mut chosen = s.devices.zero_setpoints();
    let mut off_path = 0;
    for (applied, label) in demo.setpoints.iter().zip(labels) {
        controller.act(&env, &mut action);
        s.devices.action_to_setpoints(&action, &mut chosen);
        for (x, y) in chosen.bess_p_mw.iter().zip(&label.bess_p_mw) {
            assert!((x - y).abs() < 1e-9, "label {y} against the choice {x}");
        }
        for (x, y) in chosen.dg_p_mw.iter().zip(&label.dg_p_mw) {
            assert!((x - y).abs() < 1e-9, "label {y} against the choice {x}");
        }
        off_path += usize::from((applied.bess_p_mw[0] - label.bess_p_mw[0]).abs() > 1e-4);
        env.step_setpoints(applied);
    }
    assert!(off_path > 48, "only {off_path} steps off the MPC's choice");

    let profile = MpcDemonstrator {
        forecast: "profile",
        ..FINE8
    };
    let set = day_mpc_runs(&s, &[day], &cache, profile, false).unwrap();
    assert_eq!(set.demonstrations[0].setpoints.len(), 96);
    assert!(set.demonstrations[0].labels.is_none());
    assert_day_cached(&cache, "mpc-profile-fine8", day);
    // The far horizon in two-hour blocks: a day of its own, in a directory of its own.
    let blocks = MpcDemonstrator {
        far_block_hours: 2,
        ..profile
    };
    let set = day_mpc_runs(&s, &[day], &cache, blocks, false).unwrap();
    assert_eq!(set.solved, 1);
    assert_day_cached(&cache, "mpc-profile-fine8-far2h", day);
    // One round of Clarabel's iterative refinement instead of up to ten: a directory of
    // its own, and the same day's set-points to the solver's tolerance (the refinement
    // only polishes each Newton step's linear solve).
    let unrefined = MpcDemonstrator {
        kkt_refinement_rounds: 1,
        ..blocks
    };
    let quick = day_mpc_runs(&s, &[day], &cache, unrefined, false).unwrap();
    assert_day_cached(&cache, "mpc-profile-fine8-far2h-refine1", day);
    let (a, b) = (&set.demonstrations[0], &quick.demonstrations[0]);
    assert_eq!(a.setpoints.len(), b.setpoints.len());
    let mut largest = 0.0f64;
    for (x, y) in a.setpoints.iter().zip(&b.setpoints) {
        for (p, q) in x
            .dg_p_mw
            .iter()
            .zip(&y.dg_p_mw)
            .chain(x.bess_p_mw.iter().zip(&y.bess_p_mw))
        {
            largest = largest.max((p - q).abs());
        }
    }
    assert!(largest < 1e-4, "set-points {largest} MW apart");
    // The far steps as one balance each: a directory of its own.
    let balanced = MpcDemonstrator {
        far_model: rl2::sac::FarSteps::Balance,
        ..unrefined
    };
    let set = day_mpc_runs(&s, &[day], &cache, balanced, false).unwrap();
    assert_eq!((set.solved, set.demonstrations[0].setpoints.len()), (1, 96));
    assert_day_cached(&cache, "mpc-profile-fine8-far2h-refine1-farbalance", day);
}

/// An MPC demonstrator solving every 4th step (`replan_every` in a preset): the day is
/// the re-planning controller's own, its solves staggered by the day (day n since 1970
/// at the steps ≡ n mod 4, and step 0), and only its solved steps are demonstrations,
/// in a cache directory of their own; four consecutive days label every step.
#[test]
fn a_demonstrator_solving_every_fourth_step_demonstrates_its_solves_only() {
    use rl2::paper::demonstrations::{day_mpc_runs, MpcDemonstrator};
    let dir = tempfile::tempdir().unwrap();
    let s = write_scenario(dir.path(), &profile_path(), 1.0);
    let day = s.training_days()[30];
    let cache = dir.path().join("cache");
    let how = MpcDemonstrator {
        replan_every: 4,
        ..FINE8
    };
    let set = day_mpc_runs(&s, &[day], &cache, how, false).unwrap();
    let demo = &set.demonstrations[0];
    let labelled = demo.labelled.as_ref().expect("solved steps marked");
    let solved: Vec<usize> = (0..96).filter(|&k| labelled[k]).collect();
    let offset = day.days_since(rl2::env::Day::EPOCH).rem_euclid(4) as usize;
    let mut want: Vec<usize> = (offset..96).step_by(4).collect();
    if offset > 0 {
        want.insert(0, 0);
    }
    assert_eq!(solved, want, "day offset {offset}");
    assert_day_cached(&cache, "mpc-persistence-fine8-staggered4", day);

    // The controller itself with that offset: the same solves and the same day.
    let mut env = AdnEnv::new(Arc::clone(&s), Arc::new(NoPenalty)).unwrap();
    let config = MpcConfig::parse_with("persistence", None, Some(8))
        .and_then(|c| c.replanning_every(4))
        .and_then(|c| c.replanning_from(offset))
        .unwrap();
    let mut controller = MpcPolicy::new(Arc::clone(&s), config);
    let (own, _) = run_day(&mut env, &mut controller, day).unwrap();
    let solves: Vec<usize> = controller
        .log()
        .iter()
        .filter(|st| st.planned_at.is_none())
        .map(|st| st.step)
        .collect();
    assert_eq!(solves, want);
    env.reset(
        rl2::env::DayChoice::Named(day),
        &mut <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(0),
    );
    for sp in &demo.setpoints {
        env.step_setpoints(sp);
    }
    assert!((env.day_metrics().cost_k - own.cost_k).abs() < 1e-9);

    // Four consecutive days: every step of the day is solved on one of them.
    let days: Vec<_> = s
        .training_days()
        .windows(4)
        .find(|w| w[3].days_since(w[0]) == 3)
        .unwrap()
        .to_vec();
    let four = day_mpc_runs(&s, &days, &cache, how, false).unwrap();
    let mut covered = [false; 96];
    for d in four.demonstrations.iter() {
        for (k, on) in d.labelled.as_ref().unwrap().iter().enumerate() {
            covered[k] |= *on;
        }
    }
    assert!(covered.iter().all(|&c| c), "a step no day solved");
    let every4 = MpcConfig::parse("persistence", None)
        .and_then(|c| c.replanning_every(4))
        .unwrap();
    let refused = every4.replanning_from(4).unwrap_err().to_string();
    assert!(refused.contains("offset 4"), "{refused}");

    let again = day_mpc_runs(&s, &[day], &cache, how, false).unwrap();
    assert_eq!(again.solved, 0, "read from the cache");
    assert_eq!(again.demonstrations[0], *demo);
    // Every step solved: no mask.
    let every = day_mpc_runs(&s, &[day], &cache, FINE8, false).unwrap();
    assert!(every.demonstrations[0].labelled.is_none());
}
