//! The RL2 loop end to end with the offline designer: files in place, resume after an
//! interruption leaves finished rounds byte-identical, and the run is reproducible.

use std::fs;
use std::path::Path;

mod support;

use rl2::llm::OfflineDesigner;
use rl2::refine::{self, RefineError, RunConfig};
use support::SameEveryRound;

fn config(out: &Path, rounds: usize) -> RunConfig {
    support::tiny_run(out, rounds, 7)
}

fn read(p: &Path) -> Vec<u8> {
    fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn two_rounds_write_every_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let outcome = refine::run(&config(&out, 2), &mut OfflineDesigner::new()).unwrap();
    assert_eq!(outcome.rounds.len(), 2);
    for f in ["run.json", "dialogue.jsonl", "summary.md", "penalties.svg"] {
        assert!(out.join(f).is_file(), "missing {f}");
    }
    for k in ["round-01", "round-02"] {
        for f in ["design.json", "test.json", "round.json"] {
            assert!(out.join(k).join(f).is_file(), "missing {k}/{f}");
        }
        assert!(out.join(k).join("train").is_dir(), "missing {k}/train");
    }
    let run: serde_json::Value = serde_json::from_slice(&read(&out.join("run.json"))).unwrap();
    assert_eq!(run["seed"], 7);
    assert_eq!(run["rl2_version"], rl2::VERSION);
    assert!(run["designer"]
        .as_str()
        .unwrap()
        .contains("offline designer (no language model)"));
    let round: serde_json::Value =
        serde_json::from_slice(&read(&out.join("round-02/round.json"))).unwrap();
    for key in ["seed", "scenario", "rl2_version", "design", "test", "label"] {
        assert!(round.get(key).is_some(), "round.json lacks {key}");
    }
    // The dialogue: system prompt first, then per round the answer and the
    // reinforcement prompt, in order.
    let dialogue = String::from_utf8(read(&out.join("dialogue.jsonl"))).unwrap();
    let roles: Vec<String> = dialogue
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["role"]
                .as_str()
                .unwrap()
                .to_string()
        })
        .collect();
    assert_eq!(roles.first().map(String::as_str), Some("system"));
    assert_eq!(roles.iter().filter(|r| *r == "assistant").count(), 2);
    let summary = fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        summary.contains("| 1 |") && summary.contains("| 2 |"),
        "{summary}"
    );
    assert!(summary.contains("penalties.svg"));
}

#[test]
fn resume_after_an_interruption_keeps_finished_rounds_byte_identical() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut cfg = config(&out, 2);
    cfg.stop_after_round = Some(1);
    match refine::run(&cfg, &mut OfflineDesigner::new()) {
        Err(RefineError::Stopped {
            after_round: 1,
            in_round: None,
        }) => {}
        other => panic!("expected a stop after round 1, got {other:?}"),
    }
    assert!(!out.join("round-02").exists());
    let files = [
        "round-01/design.json",
        "round-01/test.json",
        "round-01/round.json",
        "run.json",
    ];
    let before: Vec<Vec<u8>> = files.iter().map(|f| read(&out.join(f))).collect();
    let dialogue_before = read(&out.join("dialogue.jsonl"));

    // Starting again without --resume refuses to overwrite the run.
    cfg.stop_after_round = None;
    assert!(matches!(
        refine::run(&cfg, &mut OfflineDesigner::new()),
        Err(RefineError::Resume(_))
    ));

    cfg.resume = true;
    let outcome = refine::run(&cfg, &mut OfflineDesigner::new()).unwrap();
    assert_eq!(outcome.rounds.len(), 2);
    for (f, b) in files.iter().zip(&before) {
        assert_eq!(&read(&out.join(f)), b, "{f} changed on resume");
    }
    let dialogue_after = read(&out.join("dialogue.jsonl"));
    assert!(
        dialogue_after.starts_with(&dialogue_before),
        "round-1 dialogue rewritten"
    );
    assert!(out.join("round-02/round.json").is_file());

    // The resumed round 2 is the round 2 of an uninterrupted run.
    let straight = dir.path().join("straight");
    refine::run(&config(&straight, 2), &mut OfflineDesigner::new()).unwrap();
    let a: serde_json::Value =
        serde_json::from_slice(&read(&out.join("round-02/round.json"))).unwrap();
    let b: serde_json::Value =
        serde_json::from_slice(&read(&straight.join("round-02/round.json"))).unwrap();
    assert_eq!(a["design"], b["design"]);
    assert_eq!(a["test"], b["test"]);
}

#[test]
fn a_round_killed_mid_training_continues_from_its_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut cfg = config(&out, 2);
    cfg.episodes = 4;
    cfg.checkpoint_every = 1;
    cfg.stop_training_after = Some((2, 2));
    match refine::run(&cfg, &mut OfflineDesigner::new()) {
        Err(RefineError::Stopped {
            after_round: 1,
            in_round: Some((2, 2)),
        }) => {}
        other => panic!("expected a stop in round 2, got {other:?}"),
    }
    assert!(!out.join("round-02/round.json").exists());
    let log = fs::read_to_string(out.join("round-02/train/train.jsonl")).unwrap();
    assert_eq!(
        log.lines().count(),
        2,
        "two episodes logged before the stop"
    );
    let first_two = log;

    cfg.stop_training_after = None;
    cfg.resume = true;
    refine::run(&cfg, &mut OfflineDesigner::new()).unwrap();
    let log = fs::read_to_string(out.join("round-02/train/train.jsonl")).unwrap();
    assert_eq!(
        log.lines().count(),
        4,
        "the resumed round trained the other two"
    );
    // Continued, not trained again: the first two episodes' lines, wall clock included,
    // are the ones written before the stop.
    assert!(log.starts_with(&first_two), "round 2 was trained afresh");

    // The continued round is the round of an uninterrupted run: the same design and,
    // because the checkpoint holds the agent, the replay buffer and the random state,
    // the same policy and test day.
    let straight = dir.path().join("straight");
    let mut plain = config(&straight, 2);
    plain.episodes = 4;
    plain.checkpoint_every = 1;
    refine::run(&plain, &mut OfflineDesigner::new()).unwrap();
    let a: serde_json::Value =
        serde_json::from_slice(&read(&out.join("round-02/round.json"))).unwrap();
    let b: serde_json::Value =
        serde_json::from_slice(&read(&straight.join("round-02/round.json"))).unwrap();
    assert_eq!(a["design"], b["design"]);
    assert_eq!(a["test"], b["test"]);
    assert_eq!(a["converged_reward"], b["converged_reward"]);
}

/// A design seen before (same seed and episodes) reuses that round's training and
/// tests: training is deterministic, so it would only train the same agent again.
#[test]
fn a_repeated_design_reuses_the_earlier_rounds_training() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut cfg = config(&out, 3);
    cfg.validate = true;
    let outcome = refine::run(&cfg, &mut SameEveryRound).unwrap();
    assert_eq!(outcome.rounds.len(), 3);
    let (r1, r2, r3) = (&outcome.rounds[0], &outcome.rounds[1], &outcome.rounds[2]);
    assert_eq!(r1.same_training_as_round, None);
    assert_eq!(r2.same_training_as_round, Some(1));
    assert_eq!(r3.same_training_as_round, Some(1));
    assert_eq!((r2.round, r3.round), (2, 3));
    assert_eq!(r2.test, r1.test);
    assert_eq!(r2.train_seconds, 0.0);
    assert!(r3.design.voltage_penalty.rationale.ends_with("round 3"));
    assert_eq!(r3.validation, r1.validation);
    assert!(out.join("round-01/train/checkpoint.rl2").is_file());
    assert!(
        !out.join("round-02/train").exists(),
        "round 2 trained again"
    );
    let t1: serde_json::Value =
        serde_json::from_slice(&read(&out.join("round-01/test.json"))).unwrap();
    let t3: serde_json::Value =
        serde_json::from_slice(&read(&out.join("round-03/test.json"))).unwrap();
    assert_eq!(t3["round"], 3);
    assert_eq!(t3["typical_day"], t1["typical_day"]);
    assert_eq!(t3["validation_days"], t1["validation_days"]);
    // The reuse is what an honest retraining would give: a run of one round with the
    // same design and seed tests the same.
    let straight = dir.path().join("straight");
    let again = refine::run(&config(&straight, 1), &mut SameEveryRound).unwrap();
    assert_eq!(again.rounds[0].test, r1.test);
}
