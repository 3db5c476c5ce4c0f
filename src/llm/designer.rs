//! The [`Designer`] trait and the self-verification loop (paper Section III.D.3).
//!
//! [`design_round`] runs, for attempt a = 1..=max_attempts:
//! record(request_a) → answer_a = designer(dialogue) → dialogue += answer_a →
//! design = extract(answer_a) → record(answer_a, design) → report = verify(design, limits)
//! → passed: record(verified), return design; failed: dialogue += user(report),
//! record(report), try again.
//!
//! Each record goes to a [`Transcript`] at once (the run writes it to `dialogue.jsonl`),
//! before the next step: an answer is on disk before it is verified, and a round that
//! fails, or a designer that errs, leaves every request and answer behind it.

use super::penalty::{extract_design, verify_with, Limits, PenaltyDesign, VerifyOptions};

use super::dialogue::{DialogueLine, LineKind};
use super::error::LlmError;
use super::format::FormatChange;
use super::{Message, RoundFeedback};

/// Attempts per round when the caller does not choose.
pub const DEFAULT_MAX_ATTEMPTS: usize = 3;

/// What a designer is asked: the dialogue so far (ending with the message to answer),
/// the results of the finished rounds, the limits, and — on a retry — the verification
/// report of the previous attempt (also the last user message of `dialogue`).
#[derive(Clone, Copy, Debug)]
pub struct DesignRequest<'a> {
    pub dialogue: &'a [Message],
    pub history: &'a [RoundFeedback],
    pub limits: &'a Limits,
    pub verification_feedback: Option<&'a str>,
}

/// What a backend knows about its last answer beyond the text.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AnswerMeta {
    /// The `response_format` step the answer was asked with.
    pub response_format: Option<String>,
    /// The model the server says answered.
    pub served_model: Option<String>,
}

/// Something that answers "design the penalties, given this dialogue" with text holding
/// a penalty design in the JSON schema of prompts/penalty-design.md.
pub trait Designer {
    /// Names the backend (and model and endpoint) for logs and result files.
    fn label(&self) -> String;
    /// The answer text to the request; parsing and verification are the caller's.
    fn answer(&mut self, req: &DesignRequest) -> Result<String, LlmError>;
    /// About the last answer (a chat backend: its response format and served model).
    fn last_answer_meta(&self) -> AnswerMeta {
        AnswerMeta::default()
    }
    /// The steps down the `response_format` ladder since the last call.
    fn take_format_changes(&mut self) -> Vec<FormatChange> {
        Vec::new()
    }
}

/// Where the loop records what happens, as it happens.
pub trait Transcript {
    fn record(&mut self, line: DialogueLine) -> Result<(), LlmError>;
    /// A step down the response-format ladder (after its `format_change` line).
    fn format_changed(&mut self, _change: &FormatChange) -> Result<(), LlmError> {
        Ok(())
    }
}

/// Keeps the lines in memory (tests, and callers with no file).
impl Transcript for Vec<DialogueLine> {
    fn record(&mut self, line: DialogueLine) -> Result<(), LlmError> {
        self.push(line);
        Ok(())
    }
}

/// One round's question to [`design_round`].
#[derive(Clone, Copy, Debug)]
pub struct RoundAsk<'a> {
    /// The RL2 round (numbers the transcript's lines).
    pub round: usize,
    pub history: &'a [RoundFeedback],
    pub limits: &'a Limits,
    /// Answers until one passes (0 counts as 1).
    pub max_attempts: usize,
    pub options: &'a VerifyOptions,
}

/// The user message that sends a failed verification back to the designer.
fn retry_message(attempt: usize, max_attempts: usize, feedback: &str) -> String {
    // The verification report already says what to correct and asks for a new answer.
    format!(
        "Your answer (attempt {attempt} of {max_attempts}) did not pass the checks.\n\n{}",
        feedback.trim()
    )
}

/// [`design_round`] for round 1 with default verification options and no transcript.
pub fn design_verified(
    designer: &mut dyn Designer,
    dialogue: &mut Vec<Message>,
    history: &[RoundFeedback],
    limits: &Limits,
    max_attempts: usize,
) -> Result<PenaltyDesign, LlmError> {
    let options = VerifyOptions::default();
    let ask = RoundAsk {
        round: 1,
        history,
        limits,
        max_attempts,
        options: &options,
    };
    design_round(designer, dialogue, &ask, &mut Vec::new())
}

/// Asks `designer` until an answer extracts and verifies, at most `ask.max_attempts`
/// times. Each answer is appended to `dialogue` as an assistant message; each failed
/// verification as a user message (also after the last attempt, so the record of a
/// failed round is complete). Everything goes to `transcript` as it happens. The error
/// of a round with no passing answer carries the last report; an error of the designer
/// itself (HTTP, replay exhausted) is recorded and ends the loop.
pub fn design_round(
    designer: &mut dyn Designer,
    dialogue: &mut Vec<Message>,
    ask: &RoundAsk,
    transcript: &mut dyn Transcript,
) -> Result<PenaltyDesign, LlmError> {
    let max_attempts = ask.max_attempts.max(1);
    let k = ask.round;
    let mut feedback: Option<String> = None;
    for attempt in 1..=max_attempts {
        let mut request = DialogueLine::note(
            k,
            attempt,
            LineKind::Request,
            format!(
                "request {attempt} of round {k}: {} message(s) to {}",
                dialogue.len(),
                designer.label()
            ),
        );
        request.designer = Some(designer.label());
        request.messages = Some(dialogue.clone());
        transcript.record(request)?;
        let answered = designer.answer(&DesignRequest {
            dialogue,
            history: ask.history,
            limits: ask.limits,
            verification_feedback: feedback.as_deref(),
        });
        record_format_changes(designer, transcript, k, attempt)?;
        let answer = match answered {
            Ok(a) => a,
            Err(e) => {
                let mut line = DialogueLine::note(k, attempt, LineKind::Error, e.to_string());
                line.designer = Some(designer.label());
                transcript.record(line)?;
                return Err(e);
            }
        };
        dialogue.push(Message::assistant(answer.clone()));
        let parsed = extract_design(&answer);
        let meta = designer.last_answer_meta();
        let mut line = DialogueLine::message(k, attempt, Message::assistant(answer));
        line.designer = Some(designer.label());
        line.response_format = meta.response_format;
        line.served_model = meta.served_model;
        match &parsed {
            Ok(d) => line.design = Some(d.clone()),
            Err(e) => line.parse_error = Some(e.to_string()),
        }
        transcript.record(line)?;
        let failure = match parsed {
            Err(e) => format!(
                "The answer could not be read as a penalty design: {e}. Answer again with \
                 one JSON object with the fields voltage_penalty and branch_penalty, each \
                 holding a formula and a rationale."
            ),
            Ok(design) => {
                let report = verify_with(&design, ask.limits, ask.options);
                if report.passed {
                    let mut ok = DialogueLine::note(
                        k,
                        attempt,
                        LineKind::Verified,
                        format!("attempt {attempt} of round {k} passed verification"),
                    );
                    ok.passed = Some(true);
                    transcript.record(ok)?;
                    return Ok(design);
                }
                report.feedback_text()
            }
        };
        let retry = retry_message(attempt, max_attempts, &failure);
        dialogue.push(Message::user(retry.clone()));
        let mut line = DialogueLine::message(k, attempt, Message::user(retry));
        line.passed = Some(false);
        transcript.record(line)?;
        feedback = Some(failure);
    }
    Err(LlmError::NoVerifiedDesign {
        attempts: max_attempts,
        last_feedback: feedback.unwrap_or_default(),
    })
}

fn record_format_changes(
    designer: &mut dyn Designer,
    transcript: &mut dyn Transcript,
    round: usize,
    attempt: usize,
) -> Result<(), LlmError> {
    for change in designer.take_format_changes() {
        let line = DialogueLine::note(round, attempt, LineKind::FormatChange, change.to_string());
        transcript.record(line)?;
        transcript.format_changed(&change)?;
    }
    Ok(())
}
