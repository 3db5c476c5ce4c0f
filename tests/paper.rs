//! `reproduce` in miniature: an RL2 run of two rounds, each design trained with two
//! seeds for a few episodes; every table and figure is written, the SVGs are well-formed
//! XML with one series per design, and the table has the expected rows.

use std::fs;
use std::path::{Path, PathBuf};

mod support;

use rl2::llm::OfflineDesigner;
use rl2::paper::{self, ReproduceConfig};
use rl2::refine;
use rl2::sac::LagrangianConfig;
use support::{case_dir, SameEveryRound};

/// A small well-formedness check: every tag closes in order, attributes are quoted,
/// and text holds no raw `<` or unescaped `&`.
fn assert_well_formed_xml(text: &str) {
    let mut stack: Vec<String> = Vec::new();
    let mut rest = text;
    while let Some(start) = rest.find('<') {
        let between = &rest[..start];
        for (i, _) in between.match_indices('&') {
            let tail = &between[i..];
            assert!(
                ["&amp;", "&lt;", "&gt;", "&quot;", "&apos;"]
                    .iter()
                    .any(|e| tail.starts_with(e)),
                "unescaped & in text: {tail:.40}"
            );
        }
        let end = rest[start..].find('>').expect("unclosed tag") + start;
        let tag = &rest[start + 1..end];
        rest = &rest[end + 1..];
        if tag.starts_with('?') || tag.starts_with('!') {
            continue;
        }
        if let Some(name) = tag.strip_prefix('/') {
            let open = stack.pop().expect("closing tag without opening");
            assert_eq!(open, name.trim(), "mismatched closing tag");
            continue;
        }
        let self_closing = tag.ends_with('/');
        let body = tag.trim_end_matches('/');
        let name = body
            .split_whitespace()
            .next()
            .expect("empty tag")
            .to_string();
        assert_eq!(
            body.matches('"').count() % 2,
            0,
            "unbalanced quotes in <{body}>"
        );
        if !self_closing {
            stack.push(name);
        }
    }
    assert!(stack.is_empty(), "unclosed tags: {stack:?}");
}

fn series_names(svg: &str) -> Vec<String> {
    svg.match_indices(r#"class="series" data-name=""#)
        .map(|(i, m)| {
            let s = &svg[i + m.len()..];
            s[..s.find('"').unwrap()].to_string()
        })
        .collect()
}

#[test]
fn tiny_reproduce_writes_every_table_and_figure() {
    let dir = tempfile::tempdir().unwrap();
    let run_dir = dir.path().join("run");
    let preset = support::tiny_preset();
    let run_cfg = support::tiny_run(&run_dir, 3, 3);
    refine::run(&run_cfg, &mut OfflineDesigner::new()).unwrap();

    let out = dir.path().join("paper");
    let cfg = ReproduceConfig {
        case_dir: case_dir(),
        run_dir,
        rl2_run: None,
        out_dir: out.clone(),
        seeds: 2,
        episodes: 2,
        threads: 2,
        // The test day's optimum comes in-process (a second, no solver to install); SCIP,
        // with this limit, only where the relaxation is not exact (on ieee33 it is).
        solve_misocp: true,
        misocp_time_limit_s: 2.0,
        command: "rl2 reproduce --seeds 2 --episodes 2".into(),
        progress: false,
        preset,
        sac_lag: Some(LagrangianConfig::default()),
        // The MPC and the validation optima take minutes on ieee33's 31 days: they are
        // tested on a small feeder (tests/mpc.rs) and their report on the committed
        // campaign (tests/comparators.rs).
        comparators: Default::default(),
        designs: None,
    };
    let outcome = paper::reproduce(&cfg).unwrap();
    assert_eq!(outcome.designs.len(), 4);
    assert!(outcome.designs.iter().all(|d| d.seeds.len() == 2));

    let table = fs::read_to_string(out.join("table3.md")).unwrap();
    for row in [
        "| Init. |",
        "| Mid. |",
        "| Fin. |",
        "| SAC-Lag |",
        "| idle policy |",
        "| rule policy |",
    ] {
        assert!(table.contains(row), "table lacks {row}:\n{table}");
    }
    let row = table
        .lines()
        .find(|l| l.contains("| MISOCP |"))
        .expect("MISOCP row");
    assert!(
        row.contains("| 17.42 |") && row.contains("AC re-check"),
        "{row}"
    );
    assert!(table.contains("rl2 reproduce --seeds 2 --episodes 2"));
    // The final design behind the safety shield, with what the shield did and cost.
    let shield_row = table
        .lines()
        .find(|l| l.contains("| Fin. + shield |"))
        .expect("Fin. + shield row");
    assert!(
        shield_row.contains("interventions") && shield_row.contains("against Fin."),
        "{shield_row}"
    );
    // A plain CSV, its header on line 1 (what pandas.read_csv or a spreadsheet takes),
    // a row per design.
    let csv = fs::read_to_string(out.join("table3.csv")).unwrap();
    assert!(csv.starts_with("system,design,seeds,cost_mean_k,"), "{csv}");
    assert!(csv.lines().count() >= 7, "{csv}");

    let training = fs::read_to_string(out.join("training.svg")).unwrap();
    assert_well_formed_xml(&training);
    let names = series_names(&training);
    // Three panels: the deterministic policy's test-day cost at the evaluation episodes
    // (here only the last, episode 2) with the MISOCP's line when it ran (in-process, it
    // finds the optimum in a second) and the rule policy's, then cost and VVR per
    // episode; one series per design (Init., Mid., Fin., SAC-Lag) in each.
    assert_eq!(names.len(), 14, "{names:?}");
    assert!(names[4].starts_with("MISOCP 17.42 k"), "{names:?}");
    assert!(names[5].starts_with("rule policy 19.18 k"), "{names:?}");
    assert!(training.contains("test-day cost of the deterministic policy (rl2-no-demos)"));
    let results: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(results["preset"]["name"], "rl2-no-demos");
    let evaluations = &results["designs"][0]["seeds"][0]["evaluation_test_cost_k"];
    assert_eq!(
        evaluations.as_array().map(Vec::len),
        Some(1),
        "{evaluations}"
    );
    assert_eq!(evaluations[0][0], 2.0);
    assert_eq!(
        evaluations[0][1], results["designs"][0]["seeds"][0]["test"]["cost_k"],
        "the last evaluation is the final test"
    );
    assert!(
        names.iter().any(|n| n.starts_with("Init.")) && names.iter().any(|n| n.starts_with("Fin."))
    );
    assert!(training.contains("episode") && training.contains("(k)"));

    let validation = fs::read_to_string(out.join("validation.svg")).unwrap();
    assert_well_formed_xml(&validation);
    // Cost and VVR per validation day, one series per design, and the rule's cost per day.
    assert_eq!(series_names(&validation).len(), 9);

    // SAC-Lag: λ per episode, then its VVR beside the Fin. row's.
    let lagrangian = fs::read_to_string(out.join("lagrangian.svg")).unwrap();
    assert_well_formed_xml(&lagrangian);
    let names = series_names(&lagrangian);
    assert_eq!(names.len(), 3, "{names:?}");
    assert!(
        names[0].starts_with("SAC-Lag") && names[1].starts_with("Fin."),
        "{names:?}"
    );

    let penalties = fs::read_to_string(out.join("penalties.svg")).unwrap();
    assert_well_formed_xml(&penalties);
    let rounds = series_names(&penalties);
    assert_eq!(rounds.len(), 6, "{rounds:?}");
    assert!(rounds[0].starts_with("round 1 ("));
    assert!(
        penalties.contains(r#"class="shade""#),
        "allowed band not shaded"
    );

    let results: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(results["rl2_version"], rl2::VERSION);
    assert_eq!(results["seeds"], serde_json::json!([1, 2]));
    // Only the final design is tested behind the shield; its runs record what it did.
    let designs = results["designs"].as_array().unwrap();
    for d in designs {
        let shielded = &d["seeds"][0]["shielded"];
        if d["name"] == "Fin." {
            assert_eq!(shielded["test_shield"]["steps"], 96, "{shielded}");
            assert_eq!(shielded["validation"]["days"], 30, "{shielded}");
        } else {
            assert!(shielded.is_null(), "{}", d["name"]);
        }
    }
    let lag = &results["designs"][3];
    assert_eq!(lag["name"], "SAC-Lag");
    assert_eq!(lag["lagrangian"]["cost_limit"], 1e-3);
    assert_eq!(lag["round"], results["designs"][2]["round"]);
    assert_eq!(
        lag["seeds"][0]["episode_lambda"].as_array().map(Vec::len),
        Some(2)
    );
    assert!(results["designs"][2]["seeds"][0]
        .get("episode_lambda")
        .is_none());

    // A re-run of the same reproduce reuses every finished job (its seed_run.json),
    // and redoes one whose result is missing from its checkpoint, to the same figures.
    let rows = |csv: &str| -> Vec<String> {
        csv.lines()
            .filter(|l| !l.contains("MISOCP"))
            .map(str::to_string)
            .collect()
    };
    let before = rows(&fs::read_to_string(out.join("table3.csv")).unwrap());
    let train = out.join("train");
    let fin1 = train.join("fin-seed1");
    assert!(fin1.join("job.json").is_file() && fin1.join("checkpoint.rl2").is_file());
    let kept = train.join("init-seed1").join("seed_run.json");
    let kept_at = fs::metadata(&kept).unwrap().modified().unwrap();
    fs::remove_file(fin1.join("seed_run.json")).unwrap();
    paper::reproduce(&cfg).unwrap();
    assert_eq!(
        rows(&fs::read_to_string(out.join("table3.csv")).unwrap()),
        before
    );
    assert_eq!(
        fs::metadata(&kept).unwrap().modified().unwrap(),
        kept_at,
        "init-seed1 was redone"
    );
    assert!(fin1.join("seed_run.json").is_file());
    // A training redone in another process (here: its result replaced, with a later
    // time) has nothing left to run here, and the report is made again from it.
    let seed_run = fin1.join("seed_run.json");
    let mut run: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(&seed_run).unwrap()).unwrap();
    run["test"]["cost_k"] = serde_json::json!(99.5);
    fs::write(&seed_run, serde_json::to_string(&run).unwrap()).unwrap();
    let later = fs::metadata(out.join("results.json"))
        .unwrap()
        .modified()
        .unwrap()
        + std::time::Duration::from_secs(60);
    fs::File::options()
        .write(true)
        .open(&seed_run)
        .unwrap()
        .set_modified(later)
        .unwrap();
    paper::reproduce(&cfg).unwrap();
    let again: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let fin = again["designs"]
        .as_array()
        .unwrap()
        .iter()
        .find(|d| d["name"] == "Fin.")
        .unwrap();
    assert_eq!(
        fin["seeds"][0]["test"]["cost_k"], 99.5,
        "the report was not made again"
    );
    // A job directory of another job (here: other episodes) is refused, not overwritten.
    let job = train.join("mid-seed2").join("job.json");
    let text = fs::read_to_string(&job).unwrap();
    fs::write(&job, text.replace("\"episodes\": 2", "\"episodes\": 7")).unwrap();
    let err = paper::reproduce(&cfg).unwrap_err().to_string();
    assert!(
        err.contains("mid-seed2") && err.contains("another job"),
        "{err}"
    );
}

/// A training job takes a finished training of the same agent instead of training it
/// again: the RL2 run's round of its design when its seed is the run's (seed 1 here),
/// else the first job of the same design and seed (Mid. and Fin. seed 2 take Init.
/// seed 2's). What it takes comes out exactly as a fresh training of the job does.
#[test]
fn a_job_takes_a_finished_training_of_the_same_agent() {
    let dir = tempfile::tempdir().unwrap();
    let run_dir = dir.path().join("run");
    let preset = support::tiny_preset();
    let run_cfg = support::tiny_run(&run_dir, 3, 1);
    refine::run(&run_cfg, &mut SameEveryRound).unwrap();
    let reproduce_into = |name: &str| {
        let out = dir.path().join(name);
        let cfg = ReproduceConfig {
            case_dir: case_dir(),
            run_dir: run_dir.clone(),
            rl2_run: None,
            out_dir: out.clone(),
            seeds: 2,
            episodes: 2,
            threads: 2,
            solve_misocp: false,
            misocp_time_limit_s: 1.0,
            command: "test".into(),
            progress: false,
            preset: preset.clone(),
            sac_lag: None,
            comparators: Default::default(),
            designs: None,
        };
        paper::reproduce(&cfg).unwrap();
        out
    };
    let read = |path: PathBuf| -> serde_json::Value {
        serde_json::from_str(&fs::read_to_string(&path).unwrap()).unwrap()
    };
    let seed_run = |out: &Path, job: &str| read(out.join("train").join(job).join("seed_run.json"));
    let taken = |out: &Path, job: &str| seed_run(out, job)["same_training_as"].clone();
    let log =
        |out: &Path, job: &str| fs::read(out.join("train").join(job).join("train.jsonl")).unwrap();

    let reused = reproduce_into("reused");
    let round_1 = read(run_dir.join("round-01/round.json"));
    let round_1_log = fs::read(run_dir.join("round-01/train/train.jsonl")).unwrap();
    for job in ["init-seed1", "mid-seed1", "fin-seed1"] {
        assert_eq!(taken(&reused, job), "rl2-run/round-01", "{job}");
        assert_eq!(seed_run(&reused, job)["test"], round_1["test"], "{job}");
        assert_eq!(log(&reused, job), round_1_log, "{job}");
    }
    assert!(taken(&reused, "init-seed2").is_null());
    for job in ["mid-seed2", "fin-seed2"] {
        assert_eq!(taken(&reused, job), "train/init-seed2", "{job}");
        assert_eq!(log(&reused, job), log(&reused, "init-seed2"), "{job}");
        assert_eq!(
            seed_run(&reused, job)["validation_cost_k"],
            seed_run(&reused, "init-seed2")["validation_cost_k"]
        );
    }
    // Seeds 1 and 2 are different agents.
    assert_ne!(log(&reused, "init-seed1"), log(&reused, "init-seed2"));

    // Without the round's checkpoint Init. seed 1 trains afresh, to the same figures,
    // and Mid. and Fin. seed 1 take its training.
    fs::remove_file(run_dir.join("round-01/train/checkpoint.rl2")).unwrap();
    let fresh = reproduce_into("fresh");
    assert!(taken(&fresh, "init-seed1").is_null());
    assert_eq!(taken(&fresh, "fin-seed1"), "train/init-seed1");
    let (a, b) = (
        seed_run(&reused, "fin-seed1"),
        seed_run(&fresh, "init-seed1"),
    );
    for field in [
        "test",
        "validation_cost_k",
        "validation_vvr",
        "episode_cost_k",
    ] {
        assert_eq!(a[field], b[field], "{field}");
    }
    let (a, b) = (
        seed_run(&reused, "fin-seed1"),
        seed_run(&fresh, "fin-seed1"),
    );
    assert_eq!(a["shielded"], b["shielded"]);
    assert_eq!(
        fs::read_to_string(reused.join("table3.csv")).unwrap(),
        fs::read_to_string(fresh.join("table3.csv")).unwrap()
    );
}
