//! What the self-verification loop records, in order, as it happens: every request,
//! every answer (before its verification, with its design or parse error and who
//! answered), every report, and a designer's own failure.

use rl2::llm::{
    design_round, live_indices, ChatDesigner, DialogueLine, LineKind, LlmError, Message,
    OutputFormat, Role, RoundAsk,
};
use rl2::penalty::VerifyOptions;

use crate::designers::{limits, DECREASING, GOOD};
use crate::server::{Reply, TestServer};

fn kinds(lines: &[DialogueLine]) -> Vec<(LineKind, Role, usize)> {
    lines.iter().map(|l| (l.kind, l.role, l.attempt)).collect()
}

/// Round `round` against the scripted server: the outcome, the recorded lines and the
/// dialogue (which starts with a system prompt).
fn round_against(
    script: Vec<Reply>,
    round: usize,
) -> (
    Result<rl2::penalty::PenaltyDesign, LlmError>,
    Vec<DialogueLine>,
    Vec<Message>,
) {
    let server = TestServer::start(script);
    let mut d = ChatDesigner::new(crate::config(&server));
    let mut dialogue = vec![Message::system("Design penalties as JSON.")];
    let options = VerifyOptions::default();
    let ask = RoundAsk {
        round,
        history: &[],
        limits: &limits(),
        max_attempts: 3,
        options: &options,
    };
    let mut lines: Vec<DialogueLine> = Vec::new();
    let outcome = design_round(&mut d, &mut dialogue, &ask, &mut lines);
    (outcome, lines, dialogue)
}

#[test]
fn every_request_answer_and_report_is_recorded_in_order() {
    let script = vec![
        Reply::status(
            500,
            r#"{"error":{"message":"('body', 'response_format', 'type'): Input should be 'text' or 'json_object'"}}"#,
        ),
        Reply::answer("no design here"),
        Reply::answer(DECREASING),
        Reply::answer(GOOD),
    ];
    let (outcome, lines, dialogue) = round_against(script, 4);
    let design = outcome.unwrap();
    assert_eq!(design, rl2::penalty::extract_design(GOOD).unwrap());
    use LineKind::{FormatChange, Request, Verified};
    const M: LineKind = LineKind::Message;
    assert_eq!(
        kinds(&lines),
        [
            (Request, Role::User, 1),
            (FormatChange, Role::User, 1),
            (M, Role::Assistant, 1),
            (M, Role::User, 1),
            (Request, Role::User, 2),
            (M, Role::Assistant, 2),
            (M, Role::User, 2),
            (Request, Role::User, 3),
            (M, Role::Assistant, 3),
            (Verified, Role::User, 3),
        ]
    );
    assert!(lines.iter().all(|l| l.round == 4));
    // The request holds every message sent; the answers name who answered and how.
    assert_eq!(lines[0].messages.as_deref(), Some(&dialogue[..1]));
    assert_eq!(lines[7].messages.as_ref().map(Vec::len), Some(5));
    let a1 = &lines[2];
    assert_eq!(a1.content, "no design here");
    assert!(a1.design.is_none() && a1.parse_error.is_some());
    assert!(a1.designer.as_deref().unwrap().contains("test-model"));
    assert_eq!(
        a1.response_format.as_deref(),
        Some(OutputFormat::JsonObjectSchema.name())
    );
    assert_eq!(a1.served_model.as_deref(), Some("test-model"));
    assert!(
        lines[5].design.is_some(),
        "parsed, then failed verification"
    );
    assert_eq!(lines[6].passed, Some(false));
    assert!(lines[6].content.contains("did not pass"));
    assert_eq!(lines[9].passed, Some(true));
    // The live messages of the record are exactly the dialogue after the system prompt.
    let live: Vec<Message> = live_indices(&lines)
        .into_iter()
        .map(|i| lines[i].message_of())
        .collect();
    assert_eq!(live, dialogue[1..]);
}

#[test]
fn a_designer_that_fails_leaves_its_request_and_the_error() {
    let (outcome, lines, _) = round_against(vec![Reply::status(401, "{\"error\":\"bad key\"}")], 1);
    let e = outcome.unwrap_err();
    assert!(matches!(e, LlmError::Status { status: 401, .. }), "{e:?}");
    assert_eq!(
        kinds(&lines),
        [
            (LineKind::Request, Role::User, 1),
            (LineKind::Error, Role::User, 1)
        ]
    );
    assert!(
        lines[1].content.contains("HTTP 401"),
        "{}",
        lines[1].content
    );
}
