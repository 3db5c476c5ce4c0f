//! `rl2 run` through the binary: a chat designer behind a real HTTP server on
//! 127.0.0.1 (the API key is sent and never written), an interrupted run resumed from
//! the command line, and bad arguments.

// The scripted server of the llm tests; this file uses only part of it.
#[allow(dead_code)]
#[path = "llm/server.rs"]
mod server;

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use server::{Reply, TestServer};

const SECRET: &str = "sk-test-SECRET-4711";

/// `rl2` with no model endpoint in its environment. The runs here pass `--preset
/// rl2-no-demos`: they test the loop's mechanics, not learning from the optimum of 335
/// training days (tests/sac_adn.rs and tests/mpc.rs test that).
fn rl2() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_rl2"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    for k in [
        "RL2_LLM_BASE_URL",
        "RL2_LLM_MODEL",
        "RL2_LLM_API_KEY",
        "OPENAI_API_KEY",
        "DASHSCOPE_API_KEY",
    ] {
        c.env_remove(k);
    }
    c
}

fn text(o: &Output) -> String {
    format!(
        "status {:?}\nstdout:\n{}\nstderr:\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn all_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            all_files(&p, out);
        } else {
            out.push(p);
        }
    }
}

const GOOD: &str = r#"{"voltage_penalty": {"formula": "100 * (max(0, v_min - v) + max(0, v - v_max))", "rationale": "L1 outside the band"},
 "branch_penalty": {"formula": "10 * max(0, s - s_max)", "rationale": "L1 above capacity"}}"#;
// Decreasing as the voltage falls below the band: verification must reject it.
const BAD: &str = r#"Here is my design: {"voltage_penalty": {"formula": "v - v_min", "rationale": "?"},
 "branch_penalty": {"formula": "max(0, s - s_max)", "rationale": "L1"}}"#;

#[test]
fn chat_designer_round_keeps_the_key_out_of_every_file() {
    let server = TestServer::start(vec![Reply::answer(BAD), Reply::answer(GOOD)]);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = rl2()
        .args([
            "run",
            "--preset",
            "rl2-no-demos",
            "--case",
            "cases/ieee33",
            "--rounds",
            "1",
            "--episodes",
            "1",
            "--designer",
            "openai",
        ])
        .args([
            "--llm-base-url",
            &server.base_url,
            "--llm-model",
            "test-model",
            "--no-validation",
            "--quiet",
        ])
        .arg("--out")
        .arg(&out)
        .env("RL2_LLM_API_KEY", SECRET)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let seen = server.seen();
    assert_eq!(seen.len(), 2, "one rejected answer, one accepted");
    assert_eq!(
        seen[0].header("authorization"),
        Some(format!("Bearer {SECRET}").as_str())
    );
    // The second request carries the verification report of the first answer.
    let second = seen[1].body.clone();
    assert!(second.contains("did not pass"), "{second}");

    let mut files = Vec::new();
    all_files(&out, &mut files);
    assert!(files.len() >= 6, "{files:?}");
    for f in &files {
        let bytes = fs::read(f).unwrap();
        let hay = String::from_utf8_lossy(&bytes);
        assert!(
            !hay.contains("SECRET-4711"),
            "the API key leaked into {}",
            f.display()
        );
    }
    assert!(
        !text(&o).contains("SECRET-4711"),
        "the API key leaked into the output"
    );
    let round: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("round-01/round.json")).unwrap())
            .unwrap();
    assert_eq!(round["design_attempts"], 2);
    assert!(round["designer"].as_str().unwrap().contains("test-model"));
    let dialogue = fs::read_to_string(out.join("dialogue.jsonl")).unwrap();
    assert!(
        dialogue.contains("Here is my design"),
        "the rejected attempt is kept"
    );
}

#[test]
fn interrupted_run_resumes_from_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = rl2()
        .args([
            "run",
            "--preset",
            "rl2-no-demos",
            "--case",
            "cases/ieee33",
            "--rounds",
            "2",
            "--episodes",
            "1",
            "--designer",
            "offline",
        ])
        .args([
            "--no-validation",
            "--quiet",
            "--stop-after-round",
            "1",
            "--seed",
            "5",
        ])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!o.status.success(), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("--resume"),
        "{}",
        text(&o)
    );
    let round1 = fs::read(out.join("round-01/round.json")).unwrap();
    let o = rl2()
        .args(["run", "--quiet", "--resume"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(fs::read(out.join("round-01/round.json")).unwrap(), round1);
    assert!(out.join("round-02/round.json").is_file());
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("best round"), "{stdout}");
    let run: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["seed"], 5);
    assert!(run["designer"]
        .as_str()
        .unwrap()
        .contains("offline designer (no language model)"));
}

#[test]
fn bad_arguments_fail_with_a_message() {
    let o = rl2()
        .args(["run", "--designer", "bogus", "--case", "cases/ieee33"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("bogus"),
        "{}",
        text(&o)
    );

    let o = rl2()
        .args([
            "run",
            "--case",
            "cases/no-such-feeder",
            "--designer",
            "offline",
        ])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("no-such-feeder"),
        "{}",
        text(&o)
    );

    let dir = tempfile::tempdir().unwrap();
    let o = rl2()
        .args(["run", "--resume"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("not an rl2 run directory") && stderr.contains("run.json"),
        "{}",
        text(&o)
    );
}

fn lines_of(path: &Path) -> Vec<serde_json::Value> {
    fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn chat_run(server: &TestServer, model: &str) -> Command {
    let mut c = rl2();
    c.args([
        "run",
        "--preset",
        "rl2-no-demos",
        "--llm-base-url",
        &server.base_url,
        "--llm-model",
        model,
    ])
    .args(["--no-validation", "--quiet"])
    .env("RL2_LLM_API_KEY", SECRET);
    c
}

#[test]
fn a_round_whose_attempts_all_fail_keeps_every_answer_and_resumes_there() {
    let server = TestServer::start(vec![
        Reply::answer("nonsense one"),
        Reply::answer(BAD),
        Reply::answer("nonsense three"),
    ]);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = chat_run(&server, "small-model")
        .args(["--case", "cases/ieee33", "--rounds", "1", "--episodes", "1"])
        .args(["--designer", "openai", "--max-attempts", "3"])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!o.status.success(), "{}", text(&o));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("round 1:")
            && stderr.contains("dialogue.jsonl")
            && stderr.contains("last verification report")
            && stderr.contains("--resume"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(!out.join("round-01/round.json").exists());
    let dialogue = out.join("dialogue.jsonl");
    let before = fs::read(&dialogue).unwrap();
    let lines = lines_of(&dialogue);
    let of = |kind: &str, role: &str| -> Vec<&serde_json::Value> {
        lines
            .iter()
            .filter(|l| l["kind"].as_str().unwrap_or("message") == kind && l["role"] == role)
            .collect()
    };
    assert_eq!(of("request", "user").len(), 3);
    let answers = of("message", "assistant");
    let texts: Vec<&str> = answers
        .iter()
        .map(|a| a["content"].as_str().unwrap())
        .collect();
    assert_eq!(texts, ["nonsense one", BAD, "nonsense three"]);
    assert!(answers
        .iter()
        .all(|a| a["designer"].as_str().unwrap().contains("small-model")));
    assert!(answers[1]["design"].is_object() && answers[0]["parse_error"].is_string());
    // The three reports sent back (the last one too, for the record).
    assert_eq!(
        of("message", "user")
            .iter()
            .filter(|l| l["passed"] == false)
            .count(),
        3
    );
    // The run records the limits it judges against and the key nowhere.
    let run: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["limits"]["v_min_pu"], 0.95);
    assert!(!String::from_utf8_lossy(&before).contains("SECRET-4711"));

    // Resumed against another server and model: round 1 is asked again from its start.
    let server2 = TestServer::start(vec![Reply::answer(GOOD)]);
    let o = chat_run(&server2, "bigger-model")
        .arg("--resume")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(out.join("round-01/round.json").is_file());
    let after = fs::read(&dialogue).unwrap();
    assert!(
        after.starts_with(&before),
        "earlier attempts kept as they were"
    );
    let sent = server2.seen()[0].json();
    assert_eq!(
        sent["messages"].as_array().unwrap().len(),
        1,
        "only the system prompt: the failed attempts are not sent again"
    );
    let lines = lines_of(&dialogue);
    assert!(lines.iter().any(|l| l["kind"] == "resume"));
    let last_answer = lines
        .iter()
        .rev()
        .find(|l| l["role"] == "assistant")
        .unwrap();
    assert!(last_answer["designer"]
        .as_str()
        .unwrap()
        .contains("bigger-model"));
    assert!(lines.iter().any(|l| l["kind"] == "verified"));
    let mut files = Vec::new();
    all_files(&out, &mut files);
    for f in &files {
        let hay = String::from_utf8_lossy(&fs::read(f).unwrap()).into_owned();
        assert!(!hay.contains("SECRET-4711"), "key in {}", f.display());
    }
    // A replay of the recording serves the answer that was used, not the set-aside ones.
    let replay = rl2::llm::ReplayDesigner::open(&dialogue).unwrap();
    assert_eq!(replay.answers(), 1);
}
