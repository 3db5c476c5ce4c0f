//! The one error type of the `llm` module.
//!
//! Every message says what went wrong and what to do about it, naming the file, line,
//! placeholder, URL or HTTP status at fault. No message ever contains an API key: text
//! that comes back from a server is passed through [`redact`] before it is stored here.

use std::fmt;
use std::path::PathBuf;

/// Errors of prompt loading, the designers and the self-verification loop.
#[derive(Debug)]
pub enum LlmError {
    /// A template file of a prompt set is missing or unreadable.
    TemplateRead { path: PathBuf, detail: String },
    /// A template uses a placeholder that is not defined for it.
    UnknownPlaceholder {
        file: String,
        line: usize,
        column: usize,
        name: String,
        allowed: Vec<&'static str>,
    },
    /// A setting (flag or environment variable) is missing or malformed.
    Config { setting: String, detail: String },
    /// The server could not be reached (connection refused, DNS, TLS, ...).
    Transport {
        url: String,
        attempts: u32,
        detail: String,
    },
    /// The server did not answer within the configured timeout, on every attempt.
    Timeout {
        url: String,
        attempts: u32,
        timeout_s: f64,
    },
    /// The server refused the request for good (401, 403, 404, other 4xx).
    Status {
        url: String,
        status: u16,
        hint: String,
        body: String,
    },
    /// 429 or 5xx on every attempt.
    RetriesExhausted {
        url: String,
        attempts: u32,
        status: u16,
        body: String,
    },
    /// The body is not the chat-completions protocol (not JSON, no `choices`, ...).
    Protocol {
        url: String,
        detail: String,
        body: String,
    },
    /// The answer has no text content.
    EmptyAnswer { url: String, finish_reason: String },
    /// No answer passed verification within the allowed attempts.
    NoVerifiedDesign {
        attempts: usize,
        last_feedback: String,
    },
    /// A recorded dialogue file cannot be read.
    DialogueRead {
        path: PathBuf,
        line: usize,
        detail: String,
    },
    /// The transcript of the dialogue could not be written.
    DialogueWrite { path: PathBuf, detail: String },
    /// A replayed dialogue has no more recorded answers for the round asked.
    ReplayExhausted {
        path: PathBuf,
        detail: String,
        served: usize,
    },
}

impl fmt::Display for LlmError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LlmError::TemplateRead { path, detail } => write!(
                f,
                "prompt template {}: {detail} (a prompt directory must hold every template \
                 file; copy the shipped prompts/ directory and edit it)",
                path.display()
            ),
            LlmError::UnknownPlaceholder {
                file,
                line,
                column,
                name,
                allowed,
            } => write!(
                f,
                "{file}:{line}:{column}: unknown placeholder {{{name}}}; this template may use {}",
                allowed
                    .iter()
                    .map(|a| format!("{{{a}}}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            LlmError::Config { setting, detail } => write!(f, "{setting}: {detail}"),
            LlmError::Transport {
                url,
                attempts,
                detail,
            } => write!(
                f,
                "could not reach {url} ({attempts} attempt(s)): {detail}; is the server \
                 running and the base URL right?"
            ),
            LlmError::Timeout {
                url,
                attempts,
                timeout_s,
            } => write!(
                f,
                "no answer from {url} within {timeout_s} s ({attempts} attempt(s)); raise the \
                 timeout (--llm-timeout / RL2_LLM_TIMEOUT_S) or check the server"
            ),
            LlmError::Status {
                url,
                status,
                hint,
                body,
            } => write!(
                f,
                "{url} answered HTTP {status}: {hint}; server said: {body}"
            ),
            LlmError::RetriesExhausted {
                url,
                attempts,
                status,
                body,
            } => write!(
                f,
                "{url} answered HTTP {status} on all {attempts} attempt(s) (rate limit or \
                 server error); try again later; last body: {body}"
            ),
            LlmError::Protocol { url, detail, body } => write!(
                f,
                "{url} did not answer in the chat-completions protocol: {detail}; body: {body}"
            ),
            LlmError::EmptyAnswer { url, finish_reason } => write!(
                f,
                "{url} returned an answer with no text content (finish_reason: \
                 {finish_reason}); raise max tokens or try another model"
            ),
            LlmError::NoVerifiedDesign {
                attempts,
                last_feedback,
            } => write!(
                f,
                "no penalty design passed verification in {attempts} attempt(s); last \
                 verification report: {last_feedback}"
            ),
            LlmError::DialogueRead { path, line, detail } => {
                write!(f, "dialogue file {}:{line}: {detail}", path.display())
            }
            LlmError::DialogueWrite { path, detail } => write!(
                f,
                "cannot append to the dialogue file {}: {detail}; the run stops rather than \
                 lose a model's answer (check the disk and the directory's permissions)",
                path.display()
            ),
            LlmError::ReplayExhausted {
                path,
                detail,
                served,
            } => write!(
                f,
                "replay of {} ran out of recorded answers after {served} answer(s): {detail}; \
                 the run asks for more designs than the recording holds (more rounds, or an \
                 answer that now fails verification)",
                path.display()
            ),
        }
    }
}

impl std::error::Error for LlmError {}

/// At most this many characters of a server's body are kept in an error.
pub(crate) const BODY_EXCERPT_CHARS: usize = 600;

/// The text with every occurrence of `secret` replaced, cut to an excerpt. Servers echo
/// parts of a request (OpenAI quotes a masked key on 401); whatever they echo, the key
/// itself never reaches a message.
pub(crate) fn redact(text: &str, secret: Option<&str>) -> String {
    let cleaned = match secret {
        Some(s) if !s.is_empty() => text.replace(s, "[redacted]"),
        _ => text.to_string(),
    };
    let trimmed = cleaned.trim();
    if trimmed.chars().count() <= BODY_EXCERPT_CHARS {
        trimmed.to_string()
    } else {
        let cut: String = trimmed.chars().take(BODY_EXCERPT_CHARS).collect();
        format!("{cut}… ({} characters in all)", trimmed.chars().count())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn redact_removes_every_copy_of_the_secret_and_cuts_long_text() {
        let r = redact("key sk-123 and again sk-123.", Some("sk-123"));
        assert_eq!(r, "key [redacted] and again [redacted].");
        let long = "x".repeat(BODY_EXCERPT_CHARS + 10);
        let r = redact(&long, None);
        assert!(r.ends_with(&format!("({} characters in all)", BODY_EXCERPT_CHARS + 10)));
    }

    #[test]
    fn unknown_placeholder_names_file_line_and_the_allowed_names() {
        let e = LlmError::UnknownPlaceholder {
            file: "sp3-task.md".into(),
            line: 4,
            column: 9,
            name: "vmin".into(),
            allowed: vec!["v_min_pu", "v_max_pu"],
        };
        let s = e.to_string();
        assert!(
            s.starts_with("sp3-task.md:4:9: unknown placeholder {vmin}"),
            "{s}"
        );
        assert!(s.contains("{v_min_pu}, {v_max_pu}"), "{s}");
    }
}
