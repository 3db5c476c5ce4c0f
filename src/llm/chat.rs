//! Settings of the OpenAI-compatible chat backend: [`ChatConfig`] (resolved, used by
//! [`ChatDesigner`]), [`ChatSettings`] (what flags give) and [`ApiKey`] (a key that never
//! shows itself). The HTTP exchange itself is in `http.rs`.
//!
//! Resolution order for each setting: the flag, else the environment variable, else the
//! default. The key comes from the environment only (`RL2_LLM_API_KEY`, else
//! `OPENAI_API_KEY`, else `DASHSCOPE_API_KEY`): a key on the command line would end up in
//! shell histories and in `run.json`.

use std::fmt;
use std::time::Duration;

use super::error::LlmError;
use super::format::OutputFormat;

/// Environment variable of the base URL, e.g. `https://dashscope.aliyuncs.com/compatible-mode/v1`.
pub const ENV_BASE_URL: &str = "RL2_LLM_BASE_URL";
/// Environment variable of the model name, e.g. `qwen-max`.
pub const ENV_MODEL: &str = "RL2_LLM_MODEL";
pub const ENV_TEMPERATURE: &str = "RL2_LLM_TEMPERATURE";
pub const ENV_TOP_P: &str = "RL2_LLM_TOP_P";
pub const ENV_MAX_TOKENS: &str = "RL2_LLM_MAX_TOKENS";
pub const ENV_TIMEOUT_S: &str = "RL2_LLM_TIMEOUT_S";
/// `json_schema` (default), `json_object_schema`, `json_object` or `text`.
pub const ENV_RESPONSE_FORMAT: &str = "RL2_LLM_RESPONSE_FORMAT";
/// Where the key is looked for, in order.
pub const ENV_API_KEYS: [&str; 3] = ["RL2_LLM_API_KEY", "OPENAI_API_KEY", "DASHSCOPE_API_KEY"];

/// An API key. Its `Debug` prints `ApiKey(<redacted>)`; it has no `Display` and no
/// `Serialize`, so it cannot reach a log line or a result file by accident.
#[derive(Clone, PartialEq, Eq)]
pub struct ApiKey(String);

impl ApiKey {
    /// Surrounding whitespace (a newline pasted with the key) is dropped.
    pub fn new(key: impl Into<String>) -> Self {
        ApiKey(key.into().trim().to_string())
    }

    /// The key itself, for the `Authorization` header and for redaction only.
    pub(crate) fn secret(&self) -> &str {
        &self.0
    }
}

impl fmt::Debug for ApiKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("ApiKey(<redacted>)")
    }
}

/// Chat settings given on the command line; `None` falls back to the environment. No
/// key among them: a campaign plan records them as they are.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChatSettings {
    pub base_url: Option<String>,
    pub model: Option<String>,
    pub temperature: Option<f64>,
    pub top_p: Option<f64>,
    pub max_tokens: Option<u32>,
    pub timeout_s: Option<f64>,
    /// The first `response_format` step to ask with (default `json_schema`).
    pub response_format: Option<OutputFormat>,
}

/// Everything the chat backend needs.
#[derive(Clone, Debug)]
pub struct ChatConfig {
    /// Up to and including the version segment, e.g. `http://localhost:11434/v1`; the
    /// request goes to `{base_url}/chat/completions`.
    pub base_url: String,
    pub model: String,
    pub api_key: Option<ApiKey>,
    /// Table I: 0.8.
    pub temperature: f64,
    /// Table I: 0.8.
    pub top_p: f64,
    pub max_tokens: Option<u32>,
    /// For the whole exchange of one attempt (connect, send, wait, read).
    pub timeout: Duration,
    /// Further attempts after a 429, 5xx, timeout or connection failure.
    pub max_retries: u32,
    /// Backoff before retry n is `retry_base_delay · 2^(n−1)`, at most `retry_max_delay`.
    pub retry_base_delay: Duration,
    /// Also the cap on a server's `Retry-After`.
    pub retry_max_delay: Duration,
    /// The first `response_format` step asked for; a server that rejects it moves the run
    /// down the ladder of [`OutputFormat`].
    pub output_format: OutputFormat,
    /// Sent as `seed` where the server takes it (dropped if rejected).
    pub seed: Option<u64>,
}

impl ChatConfig {
    pub const DEFAULT_TEMPERATURE: f64 = 0.8;
    pub const DEFAULT_TOP_P: f64 = 0.8;
    /// qwen-max can take a minute on a long dialogue; a local model on a CPU longer.
    pub const DEFAULT_TIMEOUT_S: f64 = 300.0;
    pub const DEFAULT_MAX_RETRIES: u32 = 4;

    /// A configuration with the defaults (Table I, the design's JSON schema, no key).
    pub fn new(base_url: impl Into<String>, model: impl Into<String>) -> Self {
        ChatConfig {
            base_url: base_url.into(),
            model: model.into(),
            api_key: None,
            temperature: Self::DEFAULT_TEMPERATURE,
            top_p: Self::DEFAULT_TOP_P,
            max_tokens: None,
            timeout: Duration::from_secs_f64(Self::DEFAULT_TIMEOUT_S),
            max_retries: Self::DEFAULT_MAX_RETRIES,
            retry_base_delay: Duration::from_secs(2),
            retry_max_delay: Duration::from_secs(60),
            output_format: OutputFormat::JsonSchema,
            seed: None,
        }
    }

    /// Resolves flags over the process environment.
    pub fn from_env(flags: &ChatSettings) -> Result<Self, LlmError> {
        Self::resolve(flags, |name| std::env::var(name).ok())
    }

    /// Whether a chat endpoint is configured at all (flag or `RL2_LLM_BASE_URL`); with
    /// none, the caller runs the offline designer.
    pub fn endpoint_configured(flags: &ChatSettings) -> bool {
        flags.base_url.is_some() || non_empty(std::env::var(ENV_BASE_URL).ok()).is_some()
    }

    /// Resolves flags over the variables `env` looks up (tests pass a map; an empty
    /// value counts as unset).
    pub fn resolve(
        flags: &ChatSettings,
        env: impl Fn(&str) -> Option<String>,
    ) -> Result<Self, LlmError> {
        let get = |name: &str| non_empty(env(name));
        let base_url = flags
            .base_url
            .clone()
            .or_else(|| get(ENV_BASE_URL))
            .ok_or_else(|| LlmError::Config {
                setting: format!("--llm-base-url / {ENV_BASE_URL}"),
                detail: "no chat endpoint given; e.g. https://dashscope.aliyuncs.com/compatible-mode/v1 \
                         (qwen-max), https://api.openai.com/v1, http://localhost:11434/v1 (Ollama)"
                    .into(),
            })?;
        let base_url = base_url.trim().trim_end_matches('/').to_string();
        if !(base_url.starts_with("http://") || base_url.starts_with("https://")) {
            return Err(LlmError::Config {
                setting: format!("--llm-base-url / {ENV_BASE_URL}"),
                detail: format!("{base_url:?} is not an http:// or https:// URL"),
            });
        }
        let model = flags
            .model
            .clone()
            .or_else(|| get(ENV_MODEL))
            .ok_or_else(|| LlmError::Config {
                setting: format!("--llm-model / {ENV_MODEL}"),
                detail: "no model given; e.g. qwen-max (DashScope), gpt-4o (OpenAI), \
                         qwen2.5:14b (Ollama)"
                    .into(),
            })?;
        let mut c = ChatConfig::new(base_url, model.trim());
        c.api_key = ENV_API_KEYS.iter().find_map(|k| get(k)).map(ApiKey::new);
        if let Some(t) = flags.temperature.or(parse_env(&get, ENV_TEMPERATURE)?) {
            c.temperature = check_range("temperature", ENV_TEMPERATURE, t, 0.0, 2.0)?;
        }
        if let Some(p) = flags.top_p.or(parse_env(&get, ENV_TOP_P)?) {
            c.top_p = check_range("top_p", ENV_TOP_P, p, 0.0, 1.0)?;
        }
        c.max_tokens = flags.max_tokens.or(parse_env(&get, ENV_MAX_TOKENS)?);
        if let Some(s) = flags.timeout_s.or(parse_env(&get, ENV_TIMEOUT_S)?) {
            let s = check_range("timeout", ENV_TIMEOUT_S, s, 0.001, 86_400.0)?;
            c.timeout = Duration::from_secs_f64(s);
        }
        if let Some(f) = flags.response_format {
            c.output_format = f;
        } else if let Some(v) = get(ENV_RESPONSE_FORMAT) {
            c.output_format = v.parse()?;
        }
        Ok(c)
    }

    /// The URL requests go to.
    pub fn endpoint(&self) -> String {
        format!("{}/chat/completions", self.base_url.trim_end_matches('/'))
    }
}

fn non_empty(v: Option<String>) -> Option<String> {
    v.filter(|s| !s.trim().is_empty())
}

fn parse_env<T: std::str::FromStr>(
    get: &impl Fn(&str) -> Option<String>,
    name: &str,
) -> Result<Option<T>, LlmError> {
    match get(name) {
        None => Ok(None),
        Some(v) => v.trim().parse().map(Some).map_err(|_| LlmError::Config {
            setting: name.to_string(),
            detail: format!("{v:?} is not a valid number"),
        }),
    }
}

fn check_range(what: &str, env: &str, v: f64, lo: f64, hi: f64) -> Result<f64, LlmError> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(LlmError::Config {
            setting: format!("{what} (flag or {env})"),
            detail: format!("{v} is outside [{lo}, {hi}]"),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn env(pairs: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let map: HashMap<String, String> = pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |k| map.get(k).cloned()
    }

    #[test]
    fn env_fills_what_flags_leave_open_and_keys_follow_the_order() {
        let flags = ChatSettings {
            model: Some("flag-model".into()),
            ..Default::default()
        };
        let c = ChatConfig::resolve(
            &flags,
            env(&[
                (ENV_BASE_URL, "http://localhost:11434/v1/"),
                (ENV_MODEL, "env-model"),
                ("OPENAI_API_KEY", "sk-openai"),
                ("DASHSCOPE_API_KEY", "sk-dash"),
                (ENV_TOP_P, "0.5"),
            ]),
        )
        .unwrap();
        assert_eq!(c.endpoint(), "http://localhost:11434/v1/chat/completions");
        assert_eq!(c.model, "flag-model");
        assert_eq!(c.api_key.as_ref().unwrap().secret(), "sk-openai");
        assert_eq!((c.temperature, c.top_p), (0.8, 0.5));
        assert!(!format!("{c:?}").contains("sk-openai"));
    }

    #[test]
    fn missing_and_malformed_settings_are_named() {
        let e = ChatConfig::resolve(&ChatSettings::default(), env(&[])).unwrap_err();
        assert!(e.to_string().contains(ENV_BASE_URL), "{e}");
        let e = ChatConfig::resolve(
            &ChatSettings::default(),
            env(&[
                (ENV_BASE_URL, "http://x/v1"),
                (ENV_MODEL, "m"),
                (ENV_TIMEOUT_S, "soon"),
            ]),
        )
        .unwrap_err();
        assert!(e.to_string().contains(ENV_TIMEOUT_S), "{e}");
        let e = ChatConfig::resolve(
            &ChatSettings::default(),
            env(&[(ENV_BASE_URL, "localhost:8080"), (ENV_MODEL, "m")]),
        )
        .unwrap_err();
        assert!(e.to_string().contains("not an http"), "{e}");
    }
}
