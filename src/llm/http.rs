//! The OpenAI-compatible chat exchange: `POST {base_url}/chat/completions` over ureq.
//!
//! One call of [`ChatDesigner::complete`]:
//! - 2xx: the answer is `choices[0].message.content` (a leading `<think>…</think>` block
//!   of a reasoning model is dropped); a body that is not that protocol, or an empty
//!   content, is a final error.
//! - 400/422/500 whose body blames `response_format` (names it, one of its types, a
//!   schema or a grammar): the run steps down the ladder of [`OutputFormat`]
//!   (`json_schema` → `json_object_schema` → `json_object` → `text`), the step is reported
//!   as a [`FormatChange`], and the request is sent again at once (this does not use up
//!   a retry). The same for `seed`, which is then dropped.
//! - 429, 5xx, a timeout or a failed connection: retried after
//!   `retry_base_delay · 2^(n−1)` (or the server's `Retry-After` seconds), both capped at
//!   `retry_max_delay`, at most `max_retries` times.
//! - 401/403/404 and any other 4xx: a final error saying what to check.

use std::fmt;
use std::time::Duration;

use serde_json::json;

use super::chat::ChatConfig;
use super::designer::{AnswerMeta, DesignRequest, Designer};
use super::error::{redact, LlmError};
use super::format::{blames_response_format, FormatChange, OutputFormat};
use super::protocol::{parse_answer, served_model};
use super::Message;

/// A designer backed by an OpenAI-compatible chat-completions server.
pub struct ChatDesigner {
    config: ChatConfig,
    agent: ureq::Agent,
    /// The `response_format` step asked with now (down the ladder after rejections).
    format: OutputFormat,
    /// Steps taken and not yet reported through `take_format_changes`.
    changes: Vec<FormatChange>,
    /// `seed` is still sent.
    seed_field: bool,
    /// About the last answer.
    meta: AnswerMeta,
}

impl fmt::Debug for ChatDesigner {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // `ChatConfig`'s Debug redacts the key (ApiKey's Debug).
        f.debug_struct("ChatDesigner")
            .field("config", &self.config)
            .field("format", &self.format)
            .field("seed_field", &self.seed_field)
            .finish_non_exhaustive()
    }
}

/// What one attempt that may be retried ended with.
enum Transient {
    Status {
        status: u16,
        body: String,
        retry_after: Option<Duration>,
    },
    Timeout,
    Transport(String),
}

impl ChatDesigner {
    pub fn new(config: ChatConfig) -> Self {
        let mut builder = ureq::Agent::config_builder()
            // Status codes are the protocol here: read 4xx/5xx bodies instead of erroring.
            .http_status_as_error(false)
            .timeout_global(Some(config.timeout))
            .user_agent(format!("rl2/{}", crate::VERSION));
        // rustls with ring (see Cargo.toml): classical key exchange (X25519, P-256),
        // the TLS 1.3 that API endpoints speak; rustls deprecates the ring provider
        // only for its lack of the post-quantum hybrid, which aws-lc-rs would bring at
        // the cost of its C build.
        #[allow(deprecated)]
        let ring = rustls::crypto::ring::default_provider();
        builder = builder.tls_config(
            ureq::tls::TlsConfig::builder()
                .provider(ureq::tls::TlsProvider::Rustls)
                .unversioned_rustls_crypto_provider(std::sync::Arc::new(ring))
                .build(),
        );
        if is_loopback(&config.base_url) {
            // A local server (Ollama, vLLM, llama.cpp) is never behind the HTTP(S)_PROXY
            // of the environment, which ureq would otherwise use.
            builder = builder.proxy(None);
        }
        let agent: ureq::Agent = builder.build().into();
        ChatDesigner {
            format: config.output_format,
            changes: Vec::new(),
            seed_field: config.seed.is_some(),
            meta: AnswerMeta::default(),
            config,
            agent,
        }
    }

    pub fn config(&self) -> &ChatConfig {
        &self.config
    }

    /// The `response_format` step requests are sent with now.
    pub fn output_format(&self) -> OutputFormat {
        self.format
    }

    fn secret(&self) -> Option<&str> {
        self.config.api_key.as_ref().map(|k| k.secret())
    }

    fn request_body(&self, messages: &[Message]) -> String {
        let mut body = json!({
            "model": self.config.model,
            "messages": messages,
            "temperature": self.config.temperature,
            "top_p": self.config.top_p,
            "stream": false,
        });
        if let Some(n) = self.config.max_tokens {
            body["max_tokens"] = json!(n);
        }
        if let Some(rf) = self.format.response_format() {
            body["response_format"] = rf;
        }
        if let (true, Some(seed)) = (self.seed_field, self.config.seed) {
            body["seed"] = json!(seed);
        }
        body.to_string()
    }

    /// Steps down from the optional field a rejection body blames; false if it blames
    /// none still sent.
    fn drop_rejected_field(&mut self, url: &str, status: u16, body: &str) -> bool {
        if !matches!(status, 400 | 422 | 500) {
            return false;
        }
        let lower = body.to_ascii_lowercase();
        if let (Some(next), true) = (self.format.fallback(), blames_response_format(&lower)) {
            self.changes.push(FormatChange {
                from: self.format,
                to: next,
                status,
                server_said: redact(body, self.secret()).chars().take(200).collect(),
                url: url.to_string(),
            });
            self.format = next;
            return true;
        }
        if self.seed_field && names_field(&lower, "seed") {
            self.seed_field = false;
            return true;
        }
        false
    }

    /// Sends the messages and returns the answer text.
    pub fn complete(&mut self, messages: &[Message]) -> Result<String, LlmError> {
        let url = self.config.endpoint();
        let max_attempts = self.config.max_retries + 1;
        let mut attempt = 0;
        loop {
            attempt += 1;
            let outcome = match self.exchange(&url, messages)? {
                Ok(answer) => return Ok(answer),
                Err(None) => {
                    // A rejected optional field was dropped: send again, no retry spent.
                    attempt -= 1;
                    continue;
                }
                Err(Some(t)) => t,
            };
            if attempt >= max_attempts {
                return Err(match outcome {
                    Transient::Status { status, body, .. } => LlmError::RetriesExhausted {
                        url,
                        attempts: attempt,
                        status,
                        body: redact(&body, self.secret()),
                    },
                    Transient::Timeout => LlmError::Timeout {
                        url,
                        attempts: attempt,
                        timeout_s: self.config.timeout.as_secs_f64(),
                    },
                    Transient::Transport(detail) => LlmError::Transport {
                        url,
                        attempts: attempt,
                        detail: redact(&detail, self.secret()),
                    },
                });
            }
            let retry_after = match outcome {
                Transient::Status { retry_after, .. } => retry_after,
                _ => None,
            };
            std::thread::sleep(backoff_delay(&self.config, attempt, retry_after));
        }
    }

    /// One HTTP exchange: the answer, a final error, or (inner `Err`) something to send
    /// again — `None` after a dropped field, `Some` for a retry with backoff.
    #[allow(clippy::type_complexity)]
    fn exchange(
        &mut self,
        url: &str,
        messages: &[Message],
    ) -> Result<Result<String, Option<Transient>>, LlmError> {
        let mut req = self
            .agent
            .post(url)
            .header("Content-Type", "application/json")
            .header("Accept", "application/json");
        if let Some(key) = self.secret() {
            req = req.header("Authorization", format!("Bearer {key}"));
        }
        let mut resp = match req.send(self.request_body(messages)) {
            Ok(r) => r,
            Err(e) if is_timeout(&e) => return Ok(Err(Some(Transient::Timeout))),
            Err(e) => return Ok(Err(Some(Transient::Transport(e.to_string())))),
        };
        let status = resp.status().as_u16();
        let retry_after = resp
            .headers()
            .get("retry-after")
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.trim().parse::<f64>().ok())
            .filter(|s| s.is_finite() && *s >= 0.0)
            .map(Duration::from_secs_f64);
        let body = match resp.body_mut().read_to_string() {
            Ok(b) => b,
            Err(e) if is_timeout(&e) => return Ok(Err(Some(Transient::Timeout))),
            Err(e) => return Ok(Err(Some(Transient::Transport(e.to_string())))),
        };
        if (200..300).contains(&status) {
            self.meta = AnswerMeta {
                response_format: Some(self.format.name().to_string()),
                served_model: served_model(&body),
            };
            return parse_answer(url, &body, self.secret()).map(Ok);
        }
        if self.drop_rejected_field(url, status, &body) {
            return Ok(Err(None));
        }
        if status == 429 || (500..600).contains(&status) {
            return Ok(Err(Some(Transient::Status {
                status,
                body,
                retry_after,
            })));
        }
        let hint = match status {
            401 => {
                "the server refused the credentials: set RL2_LLM_API_KEY (or OPENAI_API_KEY / \
                    DASHSCOPE_API_KEY) to a valid key for this server"
            }
            403 => {
                "the key is not allowed to use this model or endpoint: check the key's \
                    permissions, the model name and the account"
            }
            404 => {
                "no such endpoint or model: the base URL must end where /chat/completions \
                    follows (usually .../v1) and the model must exist on the server"
            }
            _ => "the server rejected the request",
        };
        Err(LlmError::Status {
            url: url.to_string(),
            status,
            hint: hint.to_string(),
            body: redact(&body, self.secret()),
        })
    }
}

impl Designer for ChatDesigner {
    fn label(&self) -> String {
        format!(
            "openai-compatible chat: model {} at {}",
            self.config.model, self.config.base_url
        )
    }

    /// The verification report of a retry is already the dialogue's last user message.
    fn answer(&mut self, req: &DesignRequest) -> Result<String, LlmError> {
        self.complete(req.dialogue)
    }

    fn last_answer_meta(&self) -> AnswerMeta {
        self.meta.clone()
    }

    fn take_format_changes(&mut self) -> Vec<FormatChange> {
        std::mem::take(&mut self.changes)
    }
}

/// Whether the URL's host is this machine.
fn is_loopback(url: &str) -> bool {
    let rest = url.split_once("://").map_or(url, |(_, r)| r);
    let authority = rest.split('/').next().unwrap_or("");
    let host_port = authority.rsplit('@').next().unwrap_or("");
    let host = if let Some(v6) = host_port.strip_prefix('[') {
        v6.split(']').next().unwrap_or("")
    } else {
        host_port.split(':').next().unwrap_or("")
    };
    host.eq_ignore_ascii_case("localhost")
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

fn is_timeout(e: &ureq::Error) -> bool {
    match e {
        ureq::Error::Timeout(_) => true,
        ureq::Error::Io(io) => matches!(
            io.kind(),
            std::io::ErrorKind::TimedOut | std::io::ErrorKind::WouldBlock
        ),
        _ => false,
    }
}

/// Whether `field` occurs in `text` as a whole word (`_` counts as a word character).
fn names_field(text: &str, field: &str) -> bool {
    let word = |c: Option<char>| c.is_some_and(|c| c.is_ascii_alphanumeric() || c == '_');
    text.match_indices(field).any(|(i, _)| {
        !word(text[..i].chars().next_back()) && !word(text[i + field.len()..].chars().next())
    })
}

/// The wait before retry number `attempt` (1-based).
pub(crate) fn backoff_delay(
    c: &ChatConfig,
    attempt: u32,
    retry_after: Option<Duration>,
) -> Duration {
    let exp = c
        .retry_base_delay
        .saturating_mul(2u32.saturating_pow(attempt.saturating_sub(1)));
    retry_after.unwrap_or(exp).min(c.retry_max_delay)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_doubles_honours_retry_after_and_is_capped() {
        let mut c = ChatConfig::new("http://x/v1", "m");
        c.retry_base_delay = Duration::from_secs(1);
        c.retry_max_delay = Duration::from_secs(10);
        let d = |a, ra| backoff_delay(&c, a, ra).as_secs_f64();
        assert_eq!(
            [d(1, None), d(2, None), d(3, None), d(5, None)],
            [1.0, 2.0, 4.0, 10.0]
        );
        assert_eq!(d(1, Some(Duration::from_secs(7))), 7.0);
        assert_eq!(d(1, Some(Duration::from_secs(70))), 10.0);
    }

    /// HTTPS goes through rustls with the ring provider configured here (ureq's own
    /// provider feature is off): a handshake with a server that answers in plain HTTP
    /// must fail as a TLS error, not panic for want of a provider.
    #[test]
    fn https_has_a_crypto_provider() {
        use std::io::{Read, Write};
        let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let port = listener.local_addr().unwrap().port();
        let server = std::thread::spawn(move || {
            if let Ok((mut conn, _)) = listener.accept() {
                let mut hello = [0u8; 512];
                let n = conn.read(&mut hello).unwrap_or(0);
                let _ = conn.write_all(b"HTTP/1.1 400 Bad Request\r\ncontent-length: 0\r\n\r\n");
                (n > 0).then_some(hello[0])
            } else {
                None
            }
        });
        let mut c = ChatConfig::new(format!("https://127.0.0.1:{port}/v1"), "m");
        c.timeout = Duration::from_secs(10);
        let designer = ChatDesigner::new(c);
        let result = designer
            .agent
            .get(format!("https://127.0.0.1:{port}/v1/models"))
            .call();
        let first = server.join().unwrap();
        // 0x16: a TLS handshake record, the ClientHello rustls sent.
        assert_eq!(first, Some(0x16), "no ClientHello reached the server");
        assert!(result.is_err(), "a plain-HTTP answer passed as TLS");
    }

    #[test]
    fn loopback_hosts_are_recognised() {
        for u in [
            "http://localhost:11434/v1",
            "http://127.0.0.1:8080/v1",
            "http://[::1]:8000/v1",
        ] {
            assert!(is_loopback(u), "{u}");
        }
        for u in [
            "https://api.openai.com/v1",
            "http://10.0.0.5:8000/v1",
            "http://localhost.example/v1",
        ] {
            assert!(!is_loopback(u), "{u}");
        }
    }

    #[test]
    fn field_names_match_whole_words_only() {
        assert!(names_field("unknown field 'seed'", "seed"));
        assert!(!names_field("random_seeded value", "seed"));
        assert!(names_field(
            "\"response_format\" is not supported",
            "response_format"
        ));
    }

    #[test]
    fn request_body_has_table_i_settings_and_the_design_schema() {
        let mut c = ChatConfig::new("http://x/v1", "qwen-max");
        c.seed = Some(7);
        let d = ChatDesigner::new(c);
        let v: serde_json::Value =
            serde_json::from_str(&d.request_body(&[Message::user("hi")])).unwrap();
        assert_eq!(v["model"], "qwen-max");
        assert_eq!(v["temperature"], 0.8);
        assert_eq!(v["top_p"], 0.8);
        assert_eq!(v["response_format"]["type"], "json_schema");
        assert_eq!(
            v["response_format"]["json_schema"]["schema"],
            crate::penalty::design_json_schema()
        );
        assert_eq!(v["seed"], 7);
        assert_eq!(v["messages"][0]["role"], "user");
        assert!(v.get("max_tokens").is_none());
    }
}
