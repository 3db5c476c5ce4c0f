//! The self-verification loop, the offline designer and the replay designer.

use rl2::llm::{
    attempt_lines, design_verified, DesignRequest, Designer, DialogueLine, Label, LlmError,
    Message, OfflineDesigner, ReplayDesigner, Role, RoundFeedback, TestFigures, OFFLINE_LABEL,
};
use rl2::penalty::{extract_design, verify, Limits, PenaltyDesign, PenaltyKind, Program};

use crate::server::{Reply, TestServer};

pub fn limits() -> Limits {
    Limits::new(0.95, 1.05, 5.0)
}

pub const GOOD: &str = r#"{"voltage_penalty": {"formula": "100 * (max(v_min - v, 0) + max(v - v_max, 0))", "rationale": "L1"},
 "branch_penalty": {"formula": "10 * max(s - s_max, 0)", "rationale": "L1"}}"#;
/// Decreasing in the violation below the band: must fail verification.
pub const DECREASING: &str = r#"{"voltage_penalty": {"formula": "max(v - v_max, 0) - max(v_min - v, 0)", "rationale": "oops"},
 "branch_penalty": {"formula": "10 * max(s - s_max, 0)", "rationale": "L1"}}"#;

/// A designer that answers from a script and records what it was asked.
struct Scripted {
    answers: Vec<String>,
    feedback_seen: Vec<Option<String>>,
}

impl Designer for Scripted {
    fn label(&self) -> String {
        "scripted".into()
    }
    fn answer(&mut self, req: &DesignRequest) -> Result<String, LlmError> {
        self.feedback_seen
            .push(req.verification_feedback.map(str::to_string));
        Ok(self.answers.remove(0))
    }
}

fn scripted(answers: &[&str]) -> Scripted {
    Scripted {
        answers: answers.iter().map(|s| s.to_string()).collect(),
        feedback_seen: vec![],
    }
}

#[test]
fn a_failed_design_goes_back_with_its_report_then_the_corrected_one_passes() {
    // Through the real HTTP backend: the second request must carry the report.
    let server = TestServer::start(vec![Reply::answer(DECREASING), Reply::answer(GOOD)]);
    let mut d = rl2::llm::ChatDesigner::new(crate::config(&server));
    let mut dialogue = vec![
        Message::system("Design penalties as JSON."),
        Message::user("Go."),
    ];
    let design = design_verified(&mut d, &mut dialogue, &[], &limits(), 3).unwrap();
    assert_eq!(design, extract_design(GOOD).unwrap());
    let roles: Vec<Role> = dialogue.iter().map(|m| m.role).collect();
    assert_eq!(
        roles,
        [
            Role::System,
            Role::User,
            Role::Assistant,
            Role::User,
            Role::Assistant
        ]
    );
    let report = verify(&extract_design(DECREASING).unwrap(), &limits()).feedback_text();
    assert!(
        dialogue[3].content.contains(report.trim()),
        "{}",
        dialogue[3].content
    );
    let second = server.seen()[1].json();
    assert_eq!(second["messages"].as_array().unwrap().len(), 4);
    assert_eq!(
        second["messages"][3]["content"],
        dialogue[3].content.as_str()
    );
}

#[test]
fn no_passing_answer_within_the_attempts_is_an_error_with_everything_kept() {
    let mut d = scripted(&["no json at all", DECREASING, DECREASING, GOOD]);
    let mut dialogue = vec![Message::system("s")];
    let e = design_verified(&mut d, &mut dialogue, &[], &limits(), 3).unwrap_err();
    assert!(
        matches!(e, LlmError::NoVerifiedDesign { attempts: 3, .. }),
        "{e:?}"
    );
    assert_eq!(dialogue.len(), 1 + 3 * 2, "three answers and three reports");
    assert!(dialogue[2]
        .content
        .contains("could not be read as a penalty design"));
    assert_eq!(d.feedback_seen[0], None);
    assert!(d.feedback_seen[1]
        .as_deref()
        .unwrap()
        .contains("could not be read"));
    let lines = attempt_lines(1, &dialogue[1..]);
    let attempts: Vec<usize> = lines.iter().map(|l| l.attempt).collect();
    assert_eq!(attempts, [1, 1, 2, 2, 3, 3]);
}

fn fb(
    round: usize,
    label: Label,
    v: u32,
    b: u32,
    cost_k: f64,
    design: PenaltyDesign,
) -> RoundFeedback {
    RoundFeedback {
        round,
        design,
        label,
        threshold: 10,
        converged_reward: -50.0,
        test: TestFigures {
            cost_k,
            vvr_mean: 0.01,
            bvr_mean: 0.0,
            voltage_violations: v,
            branch_violations: b,
        },
    }
}

/// The offline answer for a history, checked to verify.
fn offline(history: &[RoundFeedback]) -> (String, PenaltyDesign) {
    let mut d = OfflineDesigner::new();
    let req = DesignRequest {
        dialogue: &[],
        history,
        limits: &limits(),
        verification_feedback: None,
    };
    let text = d.answer(&req).unwrap();
    let design = extract_design(&text).unwrap();
    let report = verify(&design, &limits());
    assert!(
        report.passed,
        "offline design fails verification:\n{report}\n{text}"
    );
    (text, design)
}

fn voltage_at(d: &PenaltyDesign, v: f64) -> f64 {
    Program::compile(&d.voltage_penalty.formula, PenaltyKind::Voltage, &limits())
        .unwrap()
        .eval(v)
}

fn branch_at(d: &PenaltyDesign, s: f64) -> f64 {
    Program::compile(&d.branch_penalty.formula, PenaltyKind::Branch, &limits())
        .unwrap()
        .eval(s)
}

/// The formula with its numbers blanked: the "pattern".
fn pattern(formula: &str) -> String {
    let mut out = String::new();
    let mut in_num = false;
    for c in formula.chars() {
        let digit = c.is_ascii_digit() || (in_num && c == '.');
        if digit && !in_num {
            out.push('#');
        }
        if !digit {
            out.push(c);
        }
        in_num = digit;
    }
    out
}

#[test]
fn the_offline_designer_starts_simple_and_says_what_it_is() {
    let (text, d) = offline(&[]);
    assert!(
        text.contains(OFFLINE_LABEL) && text.contains("initialization"),
        "{text}"
    );
    assert!(d.voltage_penalty.rationale.contains(OFFLINE_LABEL));
    assert_eq!(OfflineDesigner::new().label(), OFFLINE_LABEL);
    // L1: linear in the depth, zero inside the band.
    assert_eq!(voltage_at(&d, 1.0), 0.0);
    let (a, b) = (voltage_at(&d, 0.94), voltage_at(&d, 0.93));
    assert!(a > 0.0 && (b - 2.0 * a).abs() < 1e-9, "{a} {b}");
}

#[test]
fn the_offline_designer_tightens_after_bad_and_keeps_the_pattern_after_good() {
    let (_, d0) = offline(&[]);
    let h1 = [fb(1, Label::Bad, 40, 0, 50.0, d0.clone())];
    let (t1, d1) = offline(&h1);
    assert!(t1.contains("exploration"), "{t1}");
    assert_ne!(
        pattern(&d1.voltage_penalty.formula),
        pattern(&d0.voltage_penalty.formula),
        "new shape"
    );
    assert!(
        voltage_at(&d1, 0.94) > voltage_at(&d0, 0.94),
        "tightened after bad"
    );
    // No branch violations: the branch weight stays (the shape changes for both).
    assert!(
        d0.branch_penalty.formula.starts_with("2 * (")
            && d1.branch_penalty.formula.starts_with("2 * (")
    );

    let h2 = [h1[0].clone(), fb(2, Label::Good, 3, 0, 52.0, d1.clone())];
    let (t2, d2) = offline(&h2);
    assert!(t2.contains("pattern determination"), "{t2}");
    assert_eq!(
        pattern(&d2.voltage_penalty.formula),
        pattern(&d1.voltage_penalty.formula)
    );
    assert_eq!(
        pattern(&d2.branch_penalty.formula),
        pattern(&d1.branch_penalty.formula)
    );
    assert!(
        voltage_at(&d2, 0.94) <= voltage_at(&d1, 0.94),
        "not tightened after good"
    );
    assert!(
        branch_at(&d2, 6.0) < branch_at(&d1, 6.0),
        "relaxed where nothing was violated"
    );

    let h3 = [
        h2[0].clone(),
        h2[1].clone(),
        fb(3, Label::Bad, 25, 4, 48.0, d2.clone()),
    ];
    let (t3, d3) = offline(&h3);
    assert!(t3.contains("parameter adjustment"), "{t3}");
    assert_eq!(
        pattern(&d3.voltage_penalty.formula),
        pattern(&d1.voltage_penalty.formula),
        "pattern kept"
    );
    assert!(voltage_at(&d3, 0.94) > voltage_at(&d2, 0.94));
    assert!(branch_at(&d3, 6.0) > branch_at(&d2, 6.0));
}

/// When relaxing stops paying, the designer goes back to the cheapest good round's
/// design and holds it (the ieee33 run of 2026-12-15: 19.23, 18.98, 20.01 k).
#[test]
fn the_offline_designer_returns_to_its_cheapest_good_design_and_holds_it() {
    let (_, d0) = offline(&[]);
    let h1 = [fb(1, Label::Good, 0, 0, 19.23, d0.clone())];
    let (_, d1) = offline(&h1);
    let h2 = [h1[0].clone(), fb(2, Label::Good, 0, 0, 18.98, d1.clone())];
    let (_, d2) = offline(&h2);
    assert!(
        voltage_at(&d2, 0.94) < voltage_at(&d1, 0.94),
        "relaxed again after a cheaper good round"
    );
    let h3 = [
        h2[0].clone(),
        h2[1].clone(),
        fb(3, Label::Good, 0, 0, 20.01, d2.clone()),
    ];
    let (t3, d3) = offline(&h3);
    assert_eq!(
        d3.voltage_penalty.formula, d1.voltage_penalty.formula,
        "{t3}"
    );
    assert_eq!(d3.branch_penalty.formula, d1.branch_penalty.formula);
    assert!(
        d3.voltage_penalty.rationale.contains("cheapest good round"),
        "{}",
        d3.voltage_penalty.rationale
    );
    // The same design again gives the same cost: it is held.
    let h4 = [
        h3[0].clone(),
        h3[1].clone(),
        h3[2].clone(),
        fb(4, Label::Good, 0, 0, 18.98, d3.clone()),
    ];
    let (_, d4) = offline(&h4);
    assert_eq!(d4.voltage_penalty.formula, d1.voltage_penalty.formula);
    // A bad round after that tightens from the held design, as before.
    let h5 = [
        h4[0].clone(),
        h4[1].clone(),
        h4[2].clone(),
        h4[3].clone(),
        fb(5, Label::Bad, 30, 0, 18.5, d4.clone()),
    ];
    let (_, d5) = offline(&h5);
    assert!(voltage_at(&d5, 0.94) > voltage_at(&d4, 0.94));
}

#[test]
fn every_offline_design_verifies_and_is_deterministic() {
    // All label sequences of four rounds, with both kinds of violation.
    for bits in 0..16u32 {
        let mut history = Vec::new();
        for k in 0..4 {
            let (text, design) = offline(&history);
            assert_eq!(text, offline(&history).0, "same history, same answer");
            let bad = bits >> k & 1 == 1;
            let (label, v, b) = if bad {
                (Label::Bad, 200, 30)
            } else {
                (Label::Good, 2, 0)
            };
            history.push(fb(k + 1, label, v, b, 50.0 - k as f64, design));
        }
        offline(&history);
    }
}

#[test]
fn replay_serves_the_recorded_answers_per_round_then_stops() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("dialogue.jsonl");
    let line = |round, attempt, role, content: &str| {
        let m = Message {
            role,
            content: content.into(),
        };
        DialogueLine::message(round, attempt, m).to_json()
    };
    let text = [
        line(1, 0, Role::System, "system prompt"),
        line(1, 1, Role::Assistant, "r1 a1"),
        line(1, 1, Role::User, "report"),
        line(1, 2, Role::Assistant, "r1 a2"),
        line(1, 0, Role::User, "reinforcement"),
        line(2, 1, Role::Assistant, "r2 a1"),
    ]
    .join("\n");
    std::fs::write(&path, text).unwrap();
    let mut r = ReplayDesigner::open(&path).unwrap();
    assert_eq!(r.answers(), 3);
    assert!(r.label().contains("dialogue.jsonl"));
    let (_, d) = offline(&[]);
    let history = [fb(1, Label::Bad, 20, 0, 50.0, d)];
    let ask = |r: &mut ReplayDesigner, h: &[RoundFeedback]| {
        r.answer(&DesignRequest {
            dialogue: &[],
            history: h,
            limits: &limits(),
            verification_feedback: None,
        })
    };
    // A resumed run asks for round 2 first: it gets round 2's answer.
    assert_eq!(ask(&mut r, &history).unwrap(), "r2 a1");
    assert_eq!(ask(&mut r, &[]).unwrap(), "r1 a1");
    assert_eq!(ask(&mut r, &[]).unwrap(), "r1 a2");
    let e = ask(&mut r, &[]).unwrap_err();
    assert!(
        matches!(e, LlmError::ReplayExhausted { served: 3, .. }),
        "{e:?}"
    );
    assert!(
        e.to_string().contains("recorded round 1 holds 2 answer(s)"),
        "{e}"
    );
    let e = ask(&mut r, &[history[0].clone(), history[0].clone()]).unwrap_err();
    assert!(e.to_string().contains("holds 2 round(s)"), "{e}");
}

#[test]
fn replay_of_bare_messages_is_in_order() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("d.jsonl");
    let msgs = [
        Message::system("s"),
        Message::assistant("one"),
        Message::assistant("two"),
    ];
    let text: Vec<String> = msgs
        .iter()
        .map(|m| serde_json::to_string(m).unwrap())
        .collect();
    std::fs::write(&path, text.join("\n")).unwrap();
    let mut r = ReplayDesigner::open(&path).unwrap();
    let mut dialogue = vec![Message::system("s")];
    // "one" does not extract: the loop asks again and gets "two" (also not a design).
    let e = design_verified(&mut r, &mut dialogue, &[], &limits(), 5).unwrap_err();
    assert!(
        matches!(e, LlmError::ReplayExhausted { served: 2, .. }),
        "{e:?}"
    );
    assert_eq!(dialogue[1].content, "one");
    assert_eq!(dialogue[3].content, "two");
}
