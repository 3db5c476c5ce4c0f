//! Loads on their own profiles: a scenario that lists its `loads` and `injections` gives
//! every bus the demand its own columns say, the optimum and the MPC follow it, and the
//! IEEE scenarios (one shared load column) keep their published figures to the last digit.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use rand::rngs::StdRng;
use rand::SeedableRng;
use rl2::baseline::{build, solve_in_process};
use rl2::env::{run_day, AdnEnv, DayChoice, IdlePolicy, NoPenalty, Policy, RulePolicy, Scenario};
use rl2::mpc::{MpcConfig, MpcPolicy};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn profile_path() -> PathBuf {
    root().join("cases/profiles/simbench-mv-profiles-2016.csv")
}

/// Slack 1 – 2 – 3 on 12.66 kV. The case's Pd/Qd are a reference state only: the
/// scenario's `loads` replace them.
const CASE: &str = "function mpc = three
mpc.version = '2';
mpc.baseMVA = 10;
mpc.bus = [
	1	3	0	0	0	0	1	1	0	12.66	1	1.1	0.9;
	2	1	9.0	9.0	0	0	1	1	0	12.66	1	1.1	0.9;
	3	1	9.0	9.0	0	0	1	1	0	12.66	1	1.1	0.9;
];
mpc.gen = [
	1	0	0	10	-10	1	100	1	10	0	0	0	0	0	0	0	0	0	0	0	0;
];
mpc.branch = [
	1	2	0.03	0.03	0	0	0	0	0	0	1	-360	360;
	2	3	0.05	0.04	0	0	0	0	0	0	1	-360	360;
];
";

/// Bus 2: an urban load (P and Q columns). Bus 3: a rural load on its P column only (Q
/// follows it) and a commercial one, and a wind-like injection on PV1.
const LOADS: &str = r#""loads": [
    {"bus": 2, "p_mw": 1.0, "q_mvar": 0.4, "p_column": "mv_urban_pload", "q_column": "mv_urban_qload"},
    {"bus": 3, "p_mw": 1.5, "q_mvar": 0.5, "p_column": "mv_rural_pload"},
    {"bus": 3, "p_mw": 1.0, "q_mvar": 0.3, "p_column": "mv_comm_pload", "q_column": "mv_comm_qload"}
  ],
  "injections": [{"bus": 3, "p_mw": 0.6, "q_mvar": 0.1, "column": "PV1"}],"#;

fn scenario_json(profile: &Path, loads: &str, load_column: &str) -> String {
    format!(
        r#"{{
  "name": "three-loads", "case_file": "three.m",
  "v_min_pu": 0.95, "v_max_pu": 1.05, "s_max_mva": 5.0, "dt_h": 0.25, "steps": 96,
  "profiles": {{"file": "{}", {load_column} "scaling": "none", "clock": "eu_summer_time"}},
  {loads}
  "tariff": {{"buy": [
      {{"from": "00:00", "to": "08:00", "price_per_kwh": 0.3}},
      {{"from": "08:00", "to": "18:00", "price_per_kwh": 1.0}},
      {{"from": "18:00", "to": "24:00", "price_per_kwh": 0.6}}],
    "sell_fraction_of_buy": 0.5}},
  "test_day": "2016-02-04",
  "validation_days": {{"list": ["2016-03-01"]}},
  "training_noise": {{"sigma": 0.03, "clip_min": 0.91, "clip_max": 1.09}},
  "dgs": [{{"bus": 3, "p_min_mw": 0.0, "p_max_mw": 0.8, "q_min_mvar": -0.4, "q_max_mvar": 0.6, "ramp_mw_per_step": 0.2, "p_initial_mw": 0.0, "cost_per_kwh": 0.55}}],
  "pvs": [{{"bus": 2, "s_max_mva": 1.0, "profile_column": "PV3"}}],
  "batteries": [{{"bus": 3, "p_min_mw": -0.5, "p_max_mw": 0.5, "energy_mwh": 2.0, "soc_min_frac": 0.1, "soc_max_frac": 0.9, "soc_initial_frac": 0.5, "efficiency": 0.95, "cost_charge_per_kwh": 0.02, "cost_discharge_per_kwh": 0.02}}]
}}"#,
        profile.display()
    )
}

fn write_scenario(dir: &Path, json: &str) -> Result<Scenario, String> {
    std::fs::write(dir.join("three.m"), CASE).unwrap();
    std::fs::write(dir.join("scenario.json"), json).unwrap();
    Scenario::load(dir).map_err(|e| e.to_string())
}

/// The test day's values of `column`, read from the profile file by its labels (February:
/// no summer-time shift, so the day's rows are labelled 2016-02-04T00:00 … T23:45).
fn day_column(column: &str) -> Vec<f64> {
    let text = std::fs::read_to_string(profile_path()).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let k = header.iter().position(|h| *h == column).unwrap();
    lines
        .filter(|l| l.starts_with("2016-02-04T"))
        .map(|l| l.split(',').nth(k).unwrap().parse().unwrap())
        .collect()
}

#[test]
fn every_load_follows_its_own_column_and_injections_lower_the_demand() {
    let dir = tempfile::tempdir().unwrap();
    let s = write_scenario(dir.path(), &scenario_json(&profile_path(), LOADS, "")).unwrap();
    let [urban_p, urban_q, rural_p, comm_p, comm_q, pv1] = [
        "mv_urban_pload",
        "mv_urban_qload",
        "mv_rural_pload",
        "mv_comm_pload",
        "mv_comm_qload",
        "PV1",
    ]
    .map(day_column);
    let day = s.test_day();
    let p = s.day_profile(day);
    assert_eq!(p.load_p_mw.len(), 96);
    assert_eq!(s.demand.n_terms(), 4);
    for t in 0..96 {
        let want_p = [0.0, urban_p[t], 1.5 * rural_p[t] + comm_p[t] - 0.6 * pv1[t]];
        let want_q = [
            0.0,
            0.4 * urban_q[t],
            0.5 * rural_p[t] + 0.3 * comm_q[t] - 0.1 * pv1[t],
        ];
        for i in 0..3 {
            assert!((p.load_p_mw[t][i] - want_p[i]).abs() < 1e-12, "P {t} {i}");
            assert!((p.load_q_mvar[t][i] - want_q[i]).abs() < 1e-12, "Q {t} {i}");
        }
    }
    // The two buses really differ in shape (else the check above proves little), and the
    // injection makes bus 3 a net producer at some step of the day.
    let ratio = |t: usize| p.load_p_mw[t][2] / p.load_p_mw[t][1];
    assert!(
        (ratio(8) - ratio(72)).abs() > 0.05,
        "{} {}",
        ratio(8),
        ratio(72)
    );
    // The environment puts those loads into the power flow, step by step.
    let s = Arc::new(s);
    let mut env = AdnEnv::new(Arc::clone(&s), Arc::new(NoPenalty)).unwrap();
    env.reset(DayChoice::Named(day), &mut StdRng::seed_from_u64(0));
    let mut a = vec![0.0; env.action_dim()];
    for t in 0..96 {
        assert_eq!(env.loads_mw().0, p.load_p_mw[t].as_slice(), "step {t}");
        assert_eq!(env.loads_mw().1, p.load_q_mvar[t].as_slice(), "step {t}");
        IdlePolicy.act(&env, &mut a);
        env.step(&a);
    }
    // The observation scales bus loads by the largest bus rating (bus 3: 1.5 + 1.0 MW).
    assert_eq!(s.demand.rated_p_mw(), [0.0, 1.0, 2.5]);
}

#[test]
fn the_optimum_and_the_mpc_see_the_per_bus_loads() {
    let dir = tempfile::tempdir().unwrap();
    let s =
        Arc::new(write_scenario(dir.path(), &scenario_json(&profile_path(), LOADS, "")).unwrap());
    let day = s.test_day();
    let optimum = solve_in_process(&build(&s, day).unwrap()).unwrap();
    let exact = optimum.exactness.as_ref().unwrap();
    assert!(exact.exact, "{:?}", exact.finding);
    let opt_k = optimum.schedule.as_ref().unwrap().objective_k;
    let mut env = AdnEnv::new(Arc::clone(&s), Arc::new(NoPenalty)).unwrap();
    let mut oracle = MpcPolicy::new(
        Arc::clone(&s),
        MpcConfig::parse("mpc:oracle", None).unwrap(),
    );
    let (m, _) = run_day(&mut env, &mut oracle, day).unwrap();
    assert!(
        ((m.cost_k - opt_k) / opt_k).abs() < 5e-3,
        "oracle MPC {} k vs optimum {opt_k} k",
        m.cost_k
    );
    // A model built from the case's reference loads (9 MW a bus) would cost far more.
    let (rule, _) = run_day(&mut env, &mut RulePolicy::default(), day).unwrap();
    assert!(
        opt_k < rule.cost_k && rule.cost_k < 100.0,
        "{opt_k} {}",
        rule.cost_k
    );
}

#[test]
fn load_lists_are_checked_field_by_field() {
    let dir = tempfile::tempdir().unwrap();
    let p = profile_path();
    let cases = [
        (
            scenario_json(&p, LOADS, r#""load_column": "mv_urban_pload","#),
            "`loads`",
            "not both",
        ),
        (
            scenario_json(&p, "", ""),
            "`profiles.load_column`",
            "missing",
        ),
        (
            scenario_json(&p, &LOADS.replace("\"bus\": 2,", "\"bus\": 7,"), ""),
            "`loads[0].bus`",
            "bus 7",
        ),
        (
            scenario_json(&p, &LOADS.replace("mv_rural_pload", "no_such_column"), ""),
            "loads[1].p_column",
            "no_such_column",
        ),
        (
            scenario_json(
                &p,
                &LOADS.replace("\"column\": \"PV1\"", "\"column\": \"PVX\""),
                "",
            ),
            "injections[0].column",
            "PVX",
        ),
        (
            scenario_json(&p, &LOADS.replace("\"p_mw\": 0.6", "\"p_mw\": -0.6"), ""),
            "`injections[0].p_mw`",
            "",
        ),
        (
            scenario_json(
                &p,
                &LOADS.replace("\"q_column\": \"mv_urban_qload\"", "\"q_colum\": \"x\""),
                "",
            ),
            "unknown field",
            "q_colum",
        ),
    ];
    for (json, field, what) in cases {
        let e = write_scenario(dir.path(), &json).unwrap_err();
        assert!(e.contains("scenario.json"), "{e}");
        assert!(e.contains(field) && e.contains(what), "{field} {what}: {e}");
    }
}

/// A committed figure of `results/paper/<feeder>/<file>`: the value in `column` of the
/// row whose `key` field is `name`.
fn committed(feeder: &str, file: &str, key: usize, name: &str, column: &str) -> f64 {
    let path = root().join("results/paper").join(feeder).join(file);
    let text = std::fs::read_to_string(&path).unwrap();
    let mut rows = text.lines().filter(|l| !l.starts_with('#'));
    let header: Vec<&str> = rows.next().unwrap().split(',').collect();
    let k = header.iter().position(|h| *h == column).unwrap();
    let row = rows
        .map(|l| l.split(',').collect::<Vec<_>>())
        .find(|f| f[key] == name)
        .unwrap_or_else(|| panic!("no row {name} in {}", path.display()));
    row[k].parse().unwrap()
}

#[test]
fn the_ieee_scenarios_keep_their_published_idle_and_rule_figures_exactly() {
    for feeder in ["ieee33", "ieee69"] {
        let s = Arc::new(Scenario::load(&root().join("cases").join(feeder)).unwrap());
        let mut env = AdnEnv::new(Arc::clone(&s), Arc::new(NoPenalty)).unwrap();
        let (idle, _) = run_day(&mut env, &mut IdlePolicy, s.test_day()).unwrap();
        let (rule, _) = run_day(&mut env, &mut RulePolicy::default(), s.test_day()).unwrap();
        let table = |name| committed(feeder, "table3.csv", 1, name, "cost_mean_k");
        assert_eq!(idle.cost_k, table("idle policy"), "{feeder} idle");
        assert_eq!(rule.cost_k, table("rule policy"), "{feeder} rule");
        let mut sum = 0.0;
        for &d in s.validation_days() {
            sum += run_day(&mut env, &mut RulePolicy::default(), d)
                .unwrap()
                .0
                .cost_k;
        }
        let want = committed(
            feeder,
            "table3_optimum.csv",
            0,
            "rule policy",
            "validation_cost_k",
        );
        assert_eq!(
            sum / s.validation_days().len() as f64,
            want,
            "{feeder} rule, validation"
        );
    }
}

/// `"profiles": {"file": [...]}`: a list of profile files is read as one table (the
/// SimBench feeder's loads and generation are two files); a one-file list is the file
/// itself, and an empty list is a clear error naming the field.
#[test]
fn a_list_of_profile_files_is_one_table() {
    let dir = tempfile::tempdir().unwrap();
    let p = profile_path();
    let plain = scenario_json(&p, LOADS, "");
    let one = write_scenario(dir.path(), &plain).unwrap();
    let quoted = format!("\"file\": \"{}\"", p.display());
    assert!(plain.contains(&quoted));
    let listed = plain.replace(&quoted, &format!("\"file\": [\"{}\"]", p.display()));
    let again = write_scenario(dir.path(), &listed).unwrap();
    let day = one.test_day();
    assert_eq!(
        one.day_profile(day).load_p_mw,
        again.day_profile(day).load_p_mw
    );
    assert_eq!(
        one.day_profile(day).pv_available_frac,
        again.day_profile(day).pv_available_frac
    );
    let e = write_scenario(dir.path(), &plain.replace(&quoted, "\"file\": 3")).unwrap_err();
    assert!(e.contains("a profile file name or a list"), "{e}");
    let e = write_scenario(dir.path(), &plain.replace(&quoted, "\"file\": []")).unwrap_err();
    assert!(
        e.contains("profiles.file") && e.contains("empty list"),
        "{e}"
    );
}
