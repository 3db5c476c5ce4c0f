//! `rl2 train` and `rl2 test` through the binary: the files a training writes, the JSON
//! of a test, resume, and the messages on bad inputs.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const CASE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/cases/ieee33");

/// Runs rl2. A training that names no preset and does not resume gets `--preset
/// rl2-no-demos`: these tests are about the command's files and messages, not about
/// learning from the optimum of 335 training days (tests/mpc.rs runs the default's
/// demonstrations through `rl2 train` on a short scenario).
fn rl2(args: &[&str]) -> Output {
    let mut args = args.to_vec();
    let chosen = args
        .iter()
        .any(|a| matches!(*a, "--preset" | "--resume" | "--sac"));
    if args.first() == Some(&"train") && !chosen {
        args.extend(["--preset", "rl2-no-demos"]);
    }
    Command::new(env!("CARGO_BIN_EXE_rl2"))
        .args(&args)
        .output()
        .expect("the rl2 binary runs")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn ok(args: &[&str]) -> String {
    let out = rl2(args);
    assert!(
        out.status.success(),
        "rl2 {args:?} failed:\nstdout: {}\nstderr: {}",
        text(&out.stdout),
        text(&out.stderr)
    );
    text(&out.stdout)
}

/// Runs a command that must fail; returns its stderr.
fn fails(args: &[&str]) -> String {
    let out = rl2(args);
    assert!(
        !out.status.success(),
        "rl2 {args:?} should fail:\nstdout: {}",
        text(&out.stdout)
    );
    text(&out.stderr)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `rl2 train` of two episodes into `out` with the design file `penalty`, expected to
/// fail; returns stderr.
fn train_fails(out: &Path, penalty: &Path) -> String {
    fails(&[
        "train",
        "--case",
        CASE,
        "--episodes",
        "2",
        "--out",
        s(out),
        "--penalty",
        s(penalty),
    ])
}

/// Two warm-up episodes (no update: fast) into `dir`.
fn train_two(dir: &Path, extra: &[&str]) -> String {
    train_two_of_seed(dir, "3", extra)
}

/// Two warm-up episodes of seed `seed` into `dir`.
fn train_two_of_seed(dir: &Path, seed: &str, extra: &[&str]) -> String {
    let mut args = vec![
        "train",
        "--case",
        CASE,
        "--episodes",
        "2",
        "--seed",
        seed,
        "--out",
        s(dir),
        "--quiet",
    ];
    args.extend_from_slice(extra);
    ok(&args)
}

const SIMULATE_KEYS: [&str; 16] = [
    "day",
    "cost_k",
    "vvr_mean",
    "bvr_mean",
    "voltage_violations",
    "branch_violations",
    "min_vm_pu",
    "min_vm_bus",
    "min_vm_step",
    "max_vm_pu",
    "max_vm_bus",
    "max_vm_step",
    "steps",
    "pf_failures",
    "policy",
    "scenario",
];

#[test]
fn train_writes_its_files_and_test_prints_the_simulate_keys() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let stdout = train_two(&out, &[]);
    assert!(stdout.contains("cost"), "{stdout}");
    for f in ["train.jsonl", "checkpoint.rl2", "train.json", "design.json"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    // No temporary file is left behind by the atomic writes.
    let names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.ends_with(".tmp")), "{names:?}");

    let log = std::fs::read_to_string(out.join("train.jsonl")).unwrap();
    let lines: Vec<serde_json::Value> = log
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 2);
    assert_eq!(lines[1]["episode"], 2);
    assert!(lines[0]["cost_k"].as_f64().unwrap() > 0.0);
    // The deterministic policy's test day is logged every 10 episodes and after the last.
    assert!(lines[0].get("test_cost_k").is_none());
    let evaluated = lines[1]["test_cost_k"].as_f64().unwrap();

    let rec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("train.json")).unwrap()).unwrap();
    assert_eq!(rec["scenario"], "ieee33");
    assert_eq!(rec["seed"], 3);
    assert_eq!(rec["episodes"], 2);
    assert_eq!(rec["design_source"], "default L2");
    let vf = rec["design"]["voltage_penalty"]["formula"]
        .as_str()
        .unwrap();
    assert!(vf.contains("v_min - v"), "{vf}");
    assert!(rec["converged_reward"].as_f64().unwrap() < 0.0);
    assert_eq!(rec["test"]["day"], "2016-02-04");
    assert_eq!(rec["test"]["steps"], 96);
    assert_eq!(rec["test"]["cost_k"].as_f64().unwrap(), evaluated);

    // `--policy` takes the directory or the checkpoint itself.
    for policy in [out.clone(), out.join("checkpoint.rl2")] {
        let json = ok(&["test", "--case", CASE, "--policy", s(&policy), "--json"]);
        let v: serde_json::Value = serde_json::from_str(json.trim()).unwrap();
        for k in SIMULATE_KEYS {
            assert!(v.get(k).is_some(), "key {k} missing in {json}");
        }
        assert_eq!(v["day"], "2016-02-04");
        assert!(v["policy"].as_str().unwrap().starts_with("sac:"));
        // The test of `rl2 train` and of `rl2 test` are the same deterministic day.
        assert_eq!(v["cost_k"], rec["test"]["cost_k"]);
        // The default penalty is the one recorded beside the checkpoint.
        assert!(v["penalty"].as_str().unwrap().ends_with("train.json"));
        assert!(v["final_reward"].as_f64().unwrap() <= -v["cost_k"].as_f64().unwrap() + 1e-9);
    }
    // Same keys as `rl2 simulate --json`.
    let sim = ok(&["simulate", "--case", CASE, "--policy", "idle", "--json"]);
    let sim: serde_json::Value = serde_json::from_str(sim.trim()).unwrap();
    let test = ok(&[
        "test",
        "--case",
        CASE,
        "--policy",
        s(&out),
        "--day",
        "2016-07-01",
        "--json",
    ]);
    let test: serde_json::Value = serde_json::from_str(test.trim()).unwrap();
    assert_eq!(test["day"], "2016-07-01");
    for k in sim.as_object().unwrap().keys() {
        assert!(test.get(k).is_some(), "`rl2 test --json` lacks `{k}`");
    }
    let words = ok(&["test", "--case", CASE, "--policy", s(&out)]);
    assert!(words.contains("cost") && words.contains("VVR"), "{words}");
}

#[test]
fn resume_continues_to_the_new_total_and_refuses_a_fresh_start() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    train_two(&out, &[]);
    let err = fails(&[
        "train",
        "--case",
        CASE,
        "--episodes",
        "3",
        "--out",
        s(&out),
        "--quiet",
    ]);
    assert!(err.contains("--resume") && err.contains(s(&out)), "{err}");
    // The seed comes from the recorded design.json.
    ok(&[
        "train",
        "--case",
        CASE,
        "--episodes",
        "3",
        "--out",
        s(&out),
        "--resume",
        "--quiet",
    ]);
    let log = std::fs::read_to_string(out.join("train.jsonl")).unwrap();
    assert_eq!(log.lines().count(), 3);
    let rec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("train.json")).unwrap()).unwrap();
    assert_eq!(
        (rec["episodes"].as_u64(), rec["seed"].as_u64()),
        (Some(3), Some(3))
    );

    let other = tmp.path().join("other.json");
    std::fs::write(
        &other,
        r#"{"voltage_penalty": {"formula": "50*max(0, v_min - v, v - v_max)"},
            "branch_penalty": {"formula": "max(0, s - s_max)"}}"#,
    )
    .unwrap();
    let err = fails(&[
        "train",
        "--case",
        CASE,
        "--episodes",
        "4",
        "--out",
        s(&out),
        "--resume",
        "--penalty",
        s(&other),
        "--quiet",
    ]);
    assert!(
        err.contains("other.json") && err.contains("design.json"),
        "{err}"
    );

    let empty = tmp.path().join("empty");
    let err = fails(&[
        "train",
        "--case",
        CASE,
        "--episodes",
        "2",
        "--out",
        s(&empty),
        "--resume",
        "--quiet",
    ]);
    assert!(err.contains("checkpoint.rl2"), "{err}");
}

#[test]
fn a_design_from_rl2_run_or_a_model_answer_is_accepted() {
    let tmp = tempfile::tempdir().unwrap();
    let design = r#"{"voltage_penalty": {"formula": "200*max(0, v_min - v, v - v_max)**2", "rationale": "L2"},
                     "branch_penalty": {"formula": "10*max(0, s/s_max - 1)", "rationale": "L1"}}"#;
    let answer = tmp.path().join("answer.md");
    std::fs::write(&answer, format!("My design:\n```json\n{design}\n```\n")).unwrap();
    let run_record = tmp.path().join("design.json");
    std::fs::write(
        &run_record,
        format!(r#"{{"rl2_version": "0.1.0", "round": 1, "design": {design}}}"#),
    )
    .unwrap();
    for (i, file) in [&answer, &run_record].into_iter().enumerate() {
        let out = tmp.path().join(format!("run{i}"));
        train_two(&out, &["--penalty", s(file), "--warmup-steps", "1000"]);
        let rec: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("train.json")).unwrap())
                .unwrap();
        assert_eq!(
            rec["design"]["branch_penalty"]["formula"],
            "10*max(0, s/s_max - 1)"
        );
        assert_eq!(rec["design_source"], s(file));
    }
}

#[test]
fn bad_inputs_fail_with_a_message_naming_the_file_or_field() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let ghost = tmp.path().join("no-such-design.json");
    let err = train_fails(&out, &ghost);
    assert!(err.contains("no-such-design.json"), "{err}");
    assert!(!out.join("checkpoint.rl2").exists());

    // Negative inside the band: fails check 2 (finite and non-negative); the report is shown.
    let failing = tmp.path().join("failing.json");
    std::fs::write(
        &failing,
        r#"{"voltage_penalty": {"formula": "v - 1", "rationale": ""},
            "branch_penalty": {"formula": "max(0, s - s_max)", "rationale": ""}}"#,
    )
    .unwrap();
    let err = train_fails(&out, &failing);
    assert!(
        err.contains("failing.json") && err.contains("verification"),
        "{err}"
    );
    assert!(err.contains("non-negative"), "the report is printed: {err}");
    assert!(!out.join("checkpoint.rl2").exists());

    let no_field = tmp.path().join("half.json");
    std::fs::write(&no_field, r#"{"voltage_penalty": {"formula": "v"}}"#).unwrap();
    let err = train_fails(&out, &no_field);
    assert!(
        err.contains("half.json") && err.contains("branch_penalty"),
        "{err}"
    );

    let junk = tmp.path().join("junk.rl2");
    std::fs::write(&junk, b"definitely not a checkpoint").unwrap();
    let err = fails(&["test", "--case", CASE, "--policy", s(&junk)]);
    assert!(err.contains("junk.rl2"), "{err}");
    // The message is said once, not repeated through the error's source chain.
    assert_eq!(err.matches("junk.rl2").count(), 1, "{err}");

    let missing: PathBuf = tmp.path().join("nothing-here");
    std::fs::create_dir_all(&missing).unwrap();
    let err = fails(&["test", "--case", CASE, "--policy", s(&missing)]);
    assert!(
        err.contains("nothing-here") && err.contains("checkpoint.rl2"),
        "{err}"
    );

    // A truncated checkpoint: the checksum or the reader names the file.
    let good = tmp.path().join("good");
    train_two(&good, &[]);
    let bytes = std::fs::read(good.join("checkpoint.rl2")).unwrap();
    let cut = tmp.path().join("cut.rl2");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let err = fails(&["test", "--case", CASE, "--policy", s(&cut)]);
    assert!(err.contains("cut.rl2"), "{err}");

    let err = fails(&[
        "test",
        "--case",
        CASE,
        "--policy",
        s(&good),
        "--day",
        "2015-13-40",
    ]);
    assert!(err.contains("2015-13-40"), "{err}");
    let err = fails(&[
        "test",
        "--case",
        CASE,
        "--policy",
        s(&good),
        "--day",
        "2019-03-01",
    ]);
    assert!(
        err.contains("2019-03-01") && err.contains("profile"),
        "{err}"
    );

    let err = fails(&[
        "test",
        "--case",
        CASE,
        "--policy",
        s(&good),
        "--penalty",
        s(&failing),
    ]);
    assert!(
        err.contains("failing.json") && err.contains("verification"),
        "{err}"
    );

    let bad_sac = tmp.path().join("sac.json");
    std::fs::write(&bad_sac, r#"{"hidden_unitz": 64}"#).unwrap();
    let err = fails(&[
        "train",
        "--case",
        CASE,
        "--episodes",
        "2",
        "--out",
        s(&out),
        "--sac",
        s(&bad_sac),
    ]);
    assert!(
        err.contains("sac.json") && err.contains("hidden_unitz"),
        "{err}"
    );
}

#[test]
fn test_finds_the_design_of_an_rl2_run_round() {
    let tmp = tempfile::tempdir().unwrap();
    let trained = tmp.path().join("trained");
    train_two(&trained, &[]);
    // The layout of `rl2 run`: round-NN/design.json and round-NN/train/checkpoint.rl2.
    let train_dir = tmp.path().join("round-01/train");
    std::fs::create_dir_all(&train_dir).unwrap();
    std::fs::copy(
        trained.join("checkpoint.rl2"),
        train_dir.join("checkpoint.rl2"),
    )
    .unwrap();
    let design = tmp.path().join("round-01/design.json");
    std::fs::write(
        &design,
        r#"{"round": 1, "design": {
             "voltage_penalty": {"formula": "1e6*max(0, v_min - v, v - v_max)**2", "rationale": ""},
             "branch_penalty": {"formula": "max(0, s - s_max)", "rationale": ""}}}"#,
    )
    .unwrap();
    let json = ok(&["test", "--case", CASE, "--policy", s(&train_dir), "--json"]);
    let v: serde_json::Value = serde_json::from_str(json.trim()).unwrap();
    assert_eq!(v["penalty"], s(&design));
}

/// `rl2 test` of the policy in `out` with a dispatch figure and a MISOCP schedule file.
fn figure_args<'a>(out: &'a Path, fig: &'a Path, misocp: &'a Path) -> Vec<&'a str> {
    let (out, fig, misocp) = (s(out), s(fig), s(misocp));
    vec![
        "test", "--case", CASE, "--policy", out, "--figure", fig, "--misocp", misocp,
    ]
}

/// `rl2 test --csv` writes the policy's per-step trace with the columns of
/// `rl2 simulate --csv`, its cost adds up to the summary's, and `--figure` draws the
/// dispatch beside the rule policy (and a MISOCP schedule given as a result file).
#[test]
fn test_writes_the_trace_and_the_dispatch_figure_with_yardsticks() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let stdout = train_two(&out, &[]);
    assert!(
        stdout.contains("yardsticks") && stdout.contains("rule"),
        "{stdout}"
    );
    let rec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("train.json")).unwrap()).unwrap();
    assert_eq!(rec["preset"]["name"], "rl2-no-demos");
    assert_eq!(rec["validation"]["days"], 30);
    assert!((rec["yardsticks"]["rule"]["cost_k"].as_f64().unwrap() - 19.18).abs() < 0.01);

    let csv = tmp.path().join("agent.csv");
    let fig = tmp.path().join("dispatch.svg");
    // A schedule in the shape `rl2 baseline --solve` writes: here the rule policy's own
    // set-points, so that the figure's third day is known without a solver.
    let sim_csv = tmp.path().join("rule.csv");
    ok(&[
        "simulate",
        "--case",
        CASE,
        "--policy",
        "rule",
        "--csv",
        s(&sim_csv),
    ]);
    let sim_text = std::fs::read_to_string(&sim_csv).unwrap();
    let json = ok(&[
        "test",
        "--case",
        CASE,
        "--policy",
        s(&out),
        "--json",
        "--csv",
        s(&csv),
        "--figure",
        s(&fig),
    ]);
    let v: serde_json::Value = serde_json::from_str(json.trim()).unwrap();
    let trace = std::fs::read_to_string(&csv).unwrap();
    let mut lines = trace.lines();
    assert_eq!(
        lines.next(),
        sim_text.lines().next(),
        "same header as simulate --csv"
    );
    let header: Vec<&str> = sim_text.lines().next().unwrap().split(',').collect();
    let cost_col = header.iter().position(|h| *h == "cost_k").unwrap();
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 96);
    let total: f64 = rows
        .iter()
        .map(|r| r.split(',').nth(cost_col).unwrap().parse::<f64>().unwrap())
        .sum();
    assert!((total - v["cost_k"].as_f64().unwrap()).abs() < 1e-6);
    assert_eq!(
        v["yardsticks"]["rule"]["cost_k"],
        rec["yardsticks"]["rule"]["cost_k"]
    );
    assert_eq!(v["validation"], rec["validation"]);
    let svg = std::fs::read_to_string(&fig).unwrap();
    for name in ["SAC policy #1", "rule policy #2", "buy price"] {
        assert!(
            svg.contains(&format!("data-name=\"{name}\"")),
            "{name} missing"
        );
    }
    assert!(!svg.contains("MISOCP"));
    let num = |x: &str| x.parse::<f64>().unwrap();
    let setpoints: Vec<serde_json::Value> = sim_text
        .lines()
        .skip(1)
        .map(|r| {
            let c: Vec<&str> = r.split(',').collect();
            serde_json::json!({
                "dg_p_mw": [num(c[2]), num(c[3])], "dg_q_mvar": [num(c[4]), num(c[5])],
                "bess_p_mw": [num(c[6]), num(c[7])], "pv_p_mw": [num(c[8]), num(c[9])],
                "pv_q_mvar": [num(c[10]), num(c[11])],
            })
        })
        .collect();
    let schedule = tmp.path().join("day.result.json");
    std::fs::write(
        &schedule,
        serde_json::json!({"day": "2016-02-04", "schedule": {"setpoints": setpoints}}).to_string(),
    )
    .unwrap();
    ok(&figure_args(&out, &fig, &schedule));
    let svg = std::fs::read_to_string(&fig).unwrap();
    assert!(
        svg.contains("data-name=\"MISOCP #2\""),
        "the schedule is drawn"
    );

    // A bad MISOCP file names itself and the field.
    let bad = tmp.path().join("bad.result.json");
    std::fs::write(
        &bad,
        r#"{"day": "2016-02-04", "schedule": {"setpoints": 3}}"#,
    )
    .unwrap();
    let err = fails(&figure_args(&out, &fig, &bad));
    assert!(
        err.contains("bad.result.json") && err.contains("schedule.setpoints"),
        "{err}"
    );
    // The figure of the failed command was not replaced by a partial one.
    assert_eq!(std::fs::read_to_string(&fig).unwrap(), svg);
}

/// `--preset paper` trains on the paper's observation; `rl2 test` finds the set from the
/// agent's size. A preset file overlays a base; a bad one names the file and field.
#[test]
fn presets_by_name_and_file() {
    let tmp = tempfile::tempdir().unwrap();
    let paper = tmp.path().join("paper");
    train_two(&paper, &["--preset", "paper"]);
    let rec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(paper.join("train.json")).unwrap()).unwrap();
    assert_eq!(rec["preset"]["name"], "paper");
    assert_eq!(rec["preset"]["observation"], "paper");
    assert_eq!(rec["sac"]["alpha"], 0.04);
    let json = ok(&["test", "--case", CASE, "--policy", s(&paper), "--json"]);
    let v: serde_json::Value = serde_json::from_str(json.trim()).unwrap();
    assert_eq!(v["cost_k"], rec["test"]["cost_k"]);

    let file = tmp.path().join("g95.json");
    std::fs::write(
        &file,
        r#"{"base": "paper", "name": "g95", "sac": {"gamma": 0.95}}"#,
    )
    .unwrap();
    let g = tmp.path().join("g");
    train_two(&g, &["--preset", s(&file)]);
    let rec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(g.join("train.json")).unwrap()).unwrap();
    assert_eq!(rec["sac"]["gamma"], 0.95);
    assert_eq!(rec["preset"]["name"], "g95");

    std::fs::write(&file, r#"{"reward": {"scael": 2}}"#).unwrap();
    let train_with = |preset: &str| {
        let out = tmp.path().join("never");
        let args = ["train", "--case", CASE, "--episodes", "2", "--out", s(&out)];
        fails(&[&args[..], &["--preset", preset]].concat())
    };
    let err = train_with(s(&file));
    assert!(err.contains("g95.json") && err.contains("scael"), "{err}");
    let err = train_with("fastest");
    assert!(
        err.contains("fastest") && err.contains("rl2, rl2-no-demos, paper, mpc-clone"),
        "{err}"
    );
}

/// `--method sac-lag`: the record carries the constraint, the log λ and the mean cost,
/// resume continues it; `--cost-limit` alone is refused.
#[test]
fn sac_lag_method_records_its_budget_logs_lambda_and_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("lag");
    let err = fails(&[
        "train",
        "--case",
        CASE,
        "--out",
        s(&out),
        "--cost-limit",
        "0.002",
    ]);
    assert!(err.contains("--method sac-lag"), "{err}");
    train_two(&out, &["--method", "sac-lag", "--cost-limit", "0.002"]);
    let design: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("design.json")).unwrap()).unwrap();
    assert_eq!(design["preset"]["sac"]["lagrangian"]["cost_limit"], 0.002);
    ok(&[
        "train",
        "--case",
        CASE,
        "--episodes",
        "3",
        "--out",
        s(&out),
        "--resume",
        "--quiet",
    ]);
    let rec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("train.json")).unwrap()).unwrap();
    assert_eq!(rec["sac"]["lagrangian"]["cost_limit"], 0.002);
    let log = std::fs::read_to_string(out.join("train.jsonl")).unwrap();
    assert_eq!(log.lines().count(), 3);
    for line in log.lines() {
        let e: serde_json::Value = serde_json::from_str(line).unwrap();
        assert!(
            e["lambda"].is_number() && e["constraint_cost"].is_number(),
            "{e}"
        );
        assert!(e.get("cost_critic_loss").is_some(), "{e}");
    }
    // Plain SAC logs have none of SAC-Lag's columns and records no constraint.
    let plain = tmp.path().join("plain");
    train_two(&plain, &[]);
    let first = std::fs::read_to_string(plain.join("train.jsonl")).unwrap();
    assert!(!first.contains("lambda"), "{first}");
    let rec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(plain.join("train.json")).unwrap()).unwrap();
    assert!(rec["sac"].get("lagrangian").is_none());
}

/// `--shield` on simulate, train and test: the shielded runs report what the shield did,
/// the train record keeps the setting, and a resumed training keeps it too.
#[test]
fn the_shield_flag_on_simulate_train_and_test() {
    let json = |out: &str| -> serde_json::Value { serde_json::from_str(out.trim()).unwrap() };
    let plain = json(&ok(&[
        "simulate", "--case", CASE, "--policy", "idle", "--json",
    ]));
    let shielded = json(&ok(&[
        "simulate", "--case", CASE, "--policy", "idle", "--json", "--shield",
    ]));
    assert!(
        plain["voltage_violations"].as_u64().unwrap() > 200,
        "{plain}"
    );
    assert_eq!(shielded["voltage_violations"], 0, "{shielded}");
    assert_eq!(shielded["policy"], "idle+shield");
    let sh = &shielded["shield"];
    assert!(sh["interventions"].as_u64().unwrap() > 0, "{sh}");
    assert_eq!(sh["unsafe_steps"], 0, "{sh}");
    assert_eq!(sh["steps"], 96);

    // The shielded trace says per step what the shield did, and its count of
    // interventions and unsafe steps is the summary's.
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("idle-shield.csv");
    ok(&[
        "simulate",
        "--case",
        CASE,
        "--policy",
        "idle",
        "--shield",
        "--csv",
        s(&csv),
    ]);
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|c| *c == name).unwrap();
    let (intervened, safe, reason) = (
        col("shield_intervened"),
        col("shield_safe"),
        col("shield_reason"),
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 96);
    assert!(rows.iter().all(|r| r.len() == header.len()));
    let count = |i: usize, v: &str| rows.iter().filter(|r| r[i] == v).count() as u64;
    assert_eq!(
        count(intervened, "1"),
        sh["interventions"].as_u64().unwrap()
    );
    assert_eq!(count(safe, "0"), sh["unsafe_steps"].as_u64().unwrap());
    assert!(rows
        .iter()
        .filter(|r| r[intervened] == "1")
        .all(|r| !r[reason].is_empty()));
    let plain_csv = dir.path().join("idle.csv");
    ok(&[
        "simulate",
        "--case",
        CASE,
        "--policy",
        "idle",
        "--csv",
        s(&plain_csv),
    ]);
    let plain_text = std::fs::read_to_string(&plain_csv).unwrap();
    assert!(!plain_text.lines().next().unwrap().contains("shield_"));

    let out = dir.path().join("shielded");
    let printed = train_two(&out, &["--shield"]);
    assert!(printed.contains("shield (test day)"), "{printed}");
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("train.json")).unwrap()).unwrap();
    assert!(record["shield"].is_object(), "{}", record["shield"]);
    assert_eq!(record["test_shield"]["steps"], 96);
    let design: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("design.json")).unwrap()).unwrap();
    assert!(design["shield"].is_object());
    // Resuming keeps the recorded shield; the flag itself is refused with --resume.
    ok(&[
        "train",
        "--case",
        CASE,
        "--episodes",
        "3",
        "--out",
        s(&out),
        "--resume",
        "--quiet",
    ]);
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("train.json")).unwrap()).unwrap();
    assert!(record["shield"].is_object() && record["episodes"] == 3);
    let err = fails(&[
        "train",
        "--case",
        CASE,
        "--episodes",
        "4",
        "--out",
        s(&out),
        "--resume",
        "--shield",
    ]);
    assert!(err.contains("--shield"), "{err}");

    let tested = json(&ok(&[
        "test",
        "--case",
        CASE,
        "--policy",
        s(&out),
        "--json",
        "--shield",
    ]));
    assert_eq!(tested["shield"]["steps"], 96, "{tested}");
    assert_eq!(tested["validation_shield"]["steps"], 30 * 96);
    assert!(tested["policy"].as_str().unwrap().ends_with("+shield"));
    let unshielded = json(&ok(&[
        "test",
        "--case",
        CASE,
        "--policy",
        s(&out),
        "--json",
    ]));
    assert!(unshielded.get("shield").is_none());
}

/// Two warm-up episodes of seed `seed` into `dir`, with the preset `preset`.
fn train_seed(dir: &Path, seed: &str, preset: &str) {
    train_two_of_seed(dir, seed, &["--preset", preset]);
}

fn test_json(policies: &[&Path]) -> serde_json::Value {
    let mut args = vec!["test", "--case", CASE, "--json"];
    for p in policies {
        args.extend(["--policy", s(p)]);
    }
    serde_json::from_str(ok(&args).trim()).unwrap()
}

#[test]
fn several_policies_act_as_one_ensemble() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    train_seed(&a, "3", "rl2-no-demos");
    train_seed(&b, "4", "rl2-no-demos");
    let (ta, tb) = (test_json(&[&a]), test_json(&[&b]));
    assert_ne!(ta["cost_k"], tb["cost_k"], "two seeds, two policies");
    // An agent with itself averages to itself, to the last digit.
    let twice = test_json(&[&a, &a]);
    assert_eq!(twice["cost_k"], ta["cost_k"]);
    assert_eq!(twice["validation"], ta["validation"]);
    // Two agents: a third policy, named as an ensemble of both.
    let both = test_json(&[&a, &b]);
    assert_ne!(both["cost_k"], ta["cost_k"]);
    assert_ne!(both["cost_k"], tb["cost_k"]);
    let name = both["policy"].as_str().unwrap();
    assert!(name.starts_with("sac-ensemble:"), "{name}");
    let members = both["ensemble"].as_array().expect("the members are listed");
    assert_eq!(members.len(), 2);
    assert!(members[1].as_str().unwrap().contains("/b/"), "{members:?}");
    assert!(ta.get("ensemble").is_none());

    // An agent of another observation set cannot join: the member is named.
    let preset = tmp.path().join("calendar.json");
    std::fs::write(
        &preset,
        r#"{"base": "rl2-no-demos", "observation": "calendar"}"#,
    )
    .unwrap();
    let c = tmp.path().join("c");
    train_seed(&c, "5", s(&preset));
    let err = fails(&["test", "--case", CASE, "--policy", s(&a), "--policy", s(&c)]);
    assert!(err.contains("ensemble member 2 takes"), "{err}");
}
