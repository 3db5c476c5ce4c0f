//! Prompt rendering and loading.

use std::path::{Path, PathBuf};

use rl2::llm::{
    reinforcement_placeholders, system_placeholders, Label, LlmError, PromptSet, RoundFeedback,
    ScenarioFacts, TestFigures, PENALTY_DOC_FILE, REINFORCEMENT_FILES, SYSTEM_FILES,
};
use rl2::penalty::{PenaltyDesign, PenaltySpec};

pub fn facts() -> ScenarioFacts {
    ScenarioFacts {
        feeder: "IEEE 33-bus (case33bw)".into(),
        n_buses: 33,
        n_branches: 32,
        devices: "diesel generator at bus 18\ndiesel generator at bus 33\nPV at bus 22".into(),
        v_min_pu: 0.95,
        v_max_pu: 1.05,
        s_max_mva: 5.0,
        dt_h: 0.25,
        steps: 96,
        beta_r: 1.0,
    }
}

pub fn feedback(round: usize, label: Label, voltage_violations: u32) -> RoundFeedback {
    RoundFeedback {
        round,
        design: PenaltyDesign {
            voltage_penalty: PenaltySpec {
                formula: "10 * max(v_min - v, 0)".into(),
                rationale: "linear below the band".into(),
            },
            branch_penalty: PenaltySpec {
                formula: "3 * max(s - s_max, 0)".into(),
                rationale: "linear above capacity".into(),
            },
        },
        label,
        threshold: 10,
        converged_reward: -41.257,
        test: TestFigures {
            cost_k: 57.125,
            vvr_mean: 0.0123,
            bvr_mean: 0.0,
            voltage_violations,
            branch_violations: 2,
        },
    }
}

fn shipped_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("prompts")
}

/// A copy of the shipped prompts in a temporary directory.
fn copy_of_shipped() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    for name in SYSTEM_FILES
        .iter()
        .chain(&REINFORCEMENT_FILES)
        .chain([&PENALTY_DOC_FILE])
    {
        std::fs::copy(shipped_dir().join(name), dir.path().join(name)).unwrap();
    }
    dir
}

/// No placeholder of either part is left in the text.
fn assert_all_filled(text: &str) {
    for name in system_placeholders()
        .into_iter()
        .chain(reinforcement_placeholders())
    {
        assert!(
            !text.contains(&format!("{{{name}}}")),
            "{{{name}}} left in:\n{text}"
        );
    }
}

#[test]
fn the_system_prompt_states_the_scenario_limits_and_the_request() {
    let request = "The far end of the feeder must never drop below 0.96 pu.";
    let s = PromptSet::builtin().system(&facts(), request);
    assert_all_filled(&s);
    for part in [
        "[0.95, 1.05] pu",
        "S_max = 5 MVA",
        "IEEE 33-bus (case33bw)",
        "33\nbuses and 32 branches",
        "- diesel generator at bus 33",
        "0.25 h (15 min)",
        "96 steps\n(24 h)",
        request,
        "`v_min` = 0.95",
        "JSON",
    ] {
        assert!(s.contains(part), "system prompt lacks {part:?}:\n{s}");
    }
    // SP-1..SP-6 in order.
    let order = [
        "## Role",
        "## Environment",
        "## Task",
        "## Output format",
        "## Requirements",
        "## Rules",
    ];
    let pos: Vec<usize> = order.iter().map(|h| s.find(h).unwrap()).collect();
    assert!(pos.windows(2).all(|w| w[0] < w[1]), "{pos:?}");
}

#[test]
fn the_system_prompt_embeds_the_penalty_schema_document() {
    let doc = std::fs::read_to_string(shipped_dir().join(PENALTY_DOC_FILE)).unwrap();
    assert!(!doc.trim().is_empty());
    let s = PromptSet::builtin().system(&facts(), "");
    // From its first section on: the title and its note to maintainers stay out.
    let body = &doc[doc.find("\n## ").unwrap() + 1..];
    assert!(
        s.contains(body.trim()),
        "penalty-design.md is not embedded verbatim"
    );
    assert!(
        !s.contains(doc.lines().next().unwrap()),
        "the title is left out"
    );
    assert!(s.contains("(none given"), "an empty request is said so");
}

#[test]
fn the_reinforcement_prompt_carries_the_round_results() {
    let p = PromptSet::builtin();
    let bad = p.reinforcement(&feedback(2, Label::Bad, 30));
    assert_all_filled(&bad);
    for part in [
        "Round 2",
        "`10 * max(v_min - v, 0)`",
        "`3 * max(s - s_max, 0)`",
        "The functions are bad",
        "32\ntime(s)",
        "threshold of 10",
        "-41.257",
        "57.125 k",
        "0.0123",
        "voltage violation times: 30",
        "branch power violation times: 2",
        "step by step",
    ] {
        assert!(
            bad.contains(part),
            "reinforcement prompt lacks {part:?}:\n{bad}"
        );
    }
    let good = p.reinforcement(&feedback(3, Label::Good, 1));
    assert!(good.contains("The functions are good") && !good.contains("are bad"));
}

#[test]
fn a_loaded_copy_renders_like_the_builtin() {
    let dir = copy_of_shipped();
    let p = PromptSet::load(dir.path()).unwrap();
    let b = PromptSet::builtin();
    assert_eq!(p.system(&facts(), "x"), b.system(&facts(), "x"));
    let fb = feedback(1, Label::Good, 0);
    assert_eq!(p.reinforcement(&fb), b.reinforcement(&fb));
    assert_eq!(p.source(), dir.path().display().to_string());
}

#[test]
fn an_unknown_placeholder_is_rejected_at_load_time() {
    let dir = copy_of_shipped();
    let path = dir.path().join("sp3-task.md");
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, format!("{text}\nAlso mind {{v_min}} here.\n")).unwrap();
    let e = PromptSet::load(dir.path()).unwrap_err();
    let line = text.lines().count() + 2;
    match &e {
        LlmError::UnknownPlaceholder {
            file,
            line: l,
            name,
            ..
        } => {
            assert!(file.ends_with("sp3-task.md"), "{file}");
            assert_eq!((*l, name.as_str()), (line, "v_min"));
        }
        other => panic!("wrong error: {other}"),
    }
    assert!(
        e.to_string().contains("{v_min_pu}"),
        "the message lists what is allowed: {e}"
    );
}

#[test]
fn a_reinforcement_template_cannot_use_system_placeholders() {
    let dir = copy_of_shipped();
    std::fs::write(
        dir.path().join("rp4-test-results.md"),
        "cost {cost_k}, limit {s_max_mva}\n",
    )
    .unwrap();
    let e = PromptSet::load(dir.path()).unwrap_err().to_string();
    assert!(
        e.contains("rp4-test-results.md:1:") && e.contains("{s_max_mva}"),
        "{e}"
    );
}

#[test]
fn a_missing_template_file_is_named() {
    let dir = copy_of_shipped();
    std::fs::remove_file(dir.path().join("rp5-suggestions.md")).unwrap();
    let e = PromptSet::load(dir.path()).unwrap_err();
    assert!(matches!(e, LlmError::TemplateRead { .. }), "{e:?}");
    assert!(e.to_string().contains("rp5-suggestions.md"), "{e}");
}
