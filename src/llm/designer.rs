//! The [`Designer`] trait and the self-verification loop (paper Section III.D.3).
//!
//! `design_verified` runs, for attempt a = 1..=max_attempts:
//! answer_a = designer(dialogue) → dialogue += answer_a → design = extract(answer_a) →
//! report = verify(design, limits) → passed: return design; failed:
//! dialogue += user(report.feedback_text) and try again.

use super::penalty::{extract_design, verify_with, Limits, PenaltyDesign, VerifyOptions};

use super::error::LlmError;
use super::{Message, RoundFeedback};

/// Attempts per round when the caller does not choose (issue 6).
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

/// Something that answers "design the penalties, given this dialogue" with text holding
/// a penalty design in the JSON schema of prompts/penalty-design.md.
pub trait Designer {
    /// Names the backend (and model) for logs and result files.
    fn label(&self) -> String;
    /// The answer text to the request; parsing and verification are the caller's.
    fn answer(&mut self, req: &DesignRequest) -> Result<String, LlmError>;
}

/// The user message that sends a failed verification back to the designer.
fn retry_message(attempt: usize, max_attempts: usize, feedback: &str) -> String {
    // The verification report already says what to correct and asks for a new answer.
    format!(
        "Your answer (attempt {attempt} of {max_attempts}) did not pass the checks.\n\n{}",
        feedback.trim()
    )
}

/// Asks `designer` until an answer extracts and verifies, at most `max_attempts` times
/// (0 counts as 1). Each answer is appended to `dialogue` as an assistant message; each
/// failed verification as a user message (also after the last attempt, so the record of
/// a failed round is complete). The error of a round with no passing answer carries the
/// last report. Errors of the designer itself (HTTP, replay exhausted) end the loop.
pub fn design_verified(
    designer: &mut dyn Designer,
    dialogue: &mut Vec<Message>,
    history: &[RoundFeedback],
    limits: &Limits,
    max_attempts: usize,
) -> Result<PenaltyDesign, LlmError> {
    let options = VerifyOptions::default();
    design_verified_with(designer, dialogue, history, limits, max_attempts, &options)
}

/// [`design_verified`] with explicit verification options (e.g. an operator who allows
/// a shaped penalty inside the band raises `max_inside_ratio`).
pub fn design_verified_with(
    designer: &mut dyn Designer,
    dialogue: &mut Vec<Message>,
    history: &[RoundFeedback],
    limits: &Limits,
    max_attempts: usize,
    options: &VerifyOptions,
) -> Result<PenaltyDesign, LlmError> {
    let max_attempts = max_attempts.max(1);
    let mut feedback: Option<String> = None;
    for attempt in 1..=max_attempts {
        let answer = designer.answer(&DesignRequest {
            dialogue,
            history,
            limits,
            verification_feedback: feedback.as_deref(),
        })?;
        dialogue.push(Message::assistant(answer.clone()));
        let failure = match extract_design(&answer) {
            Err(e) => format!(
                "The answer could not be read as a penalty design: {e}. Answer again with \
                 one JSON object with the fields voltage_penalty and branch_penalty, each \
                 holding a formula and a rationale."
            ),
            Ok(design) => {
                let report = verify_with(&design, limits, options);
                if report.passed {
                    return Ok(design);
                }
                report.feedback_text()
            }
        };
        dialogue.push(Message::user(retry_message(
            attempt,
            max_attempts,
            &failure,
        )));
        feedback = Some(failure);
    }
    Err(LlmError::NoVerifiedDesign {
        attempts: max_attempts,
        last_feedback: feedback.unwrap_or_default(),
    })
}
