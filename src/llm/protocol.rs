//! Reading a chat-completions answer: `choices[0].message.content`, as a string or as a
//! list of text parts; an `error` object, a missing `choices` or a non-text content is
//! a protocol error quoting the (redacted) body; an empty content is an empty answer.

use serde_json::Value;

use super::error::{redact, LlmError};

/// `choices[0].message.content` of a chat-completions body.
pub(crate) fn parse_answer(
    url: &str,
    body: &str,
    secret: Option<&str>,
) -> Result<String, LlmError> {
    let protocol = |detail: &str| LlmError::Protocol {
        url: url.to_string(),
        detail: detail.to_string(),
        body: redact(body, secret),
    };
    let v: Value = serde_json::from_str(body).map_err(|e| protocol(&format!("not JSON ({e})")))?;
    if let Some(err) = v.get("error").filter(|e| !e.is_null()) {
        let msg = err.get("message").and_then(Value::as_str).unwrap_or("");
        return Err(protocol(&format!("the server reported an error: {msg}")));
    }
    let choice = v
        .get("choices")
        .and_then(Value::as_array)
        .and_then(|c| c.first())
        .ok_or_else(|| protocol("no `choices` array with an entry"))?;
    let finish_reason = choice
        .get("finish_reason")
        .and_then(Value::as_str)
        .unwrap_or("none given")
        .to_string();
    let message = choice
        .get("message")
        .ok_or_else(|| protocol("`choices[0]` has no `message`"))?;
    let content = match message.get("content") {
        Some(Value::String(s)) => s.clone(),
        // Some servers send content as a list of parts: [{"type":"text","text":"..."}].
        Some(Value::Array(parts)) => parts
            .iter()
            .filter_map(|p| p.get("text").and_then(Value::as_str))
            .collect::<Vec<_>>()
            .join(""),
        Some(Value::Null) | None => String::new(),
        Some(_) => return Err(protocol("`choices[0].message.content` is not text")),
    };
    let content = strip_think(&content);
    if content.trim().is_empty() {
        return Err(LlmError::EmptyAnswer {
            url: url.to_string(),
            finish_reason,
        });
    }
    Ok(content.to_string())
}

/// The `model` a chat-completions body says answered, if it names one.
pub(crate) fn served_model(body: &str) -> Option<String> {
    let v: Value = serde_json::from_str(body).ok()?;
    v.get("model")?.as_str().map(str::to_string)
}

/// Drops a leading `<think>…</think>` block (reasoning models served by Ollama or vLLM).
fn strip_think(content: &str) -> &str {
    let t = content.trim_start();
    match (t.strip_prefix("<think>"), t.find("</think>")) {
        (Some(_), Some(end)) => t[end + "</think>".len()..].trim_start(),
        _ => content,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn answers_are_read_from_the_protocol() {
        let ok = r#"{"choices":[{"message":{"role":"assistant","content":"<think>hm</think> {\"a\":1}"},"finish_reason":"stop"}]}"#;
        assert_eq!(parse_answer("u", ok, None).unwrap(), "{\"a\":1}");
        let parts = r#"{"choices":[{"message":{"content":[{"type":"text","text":"ab"},{"type":"text","text":"c"}]}}]}"#;
        assert_eq!(parse_answer("u", parts, None).unwrap(), "abc");
        let empty = r#"{"choices":[{"message":{"content":null},"finish_reason":"length"}]}"#;
        let e = parse_answer("u", empty, None).unwrap_err().to_string();
        assert!(e.contains("finish_reason: length"), "{e}");
        let e = parse_answer("u", r#"{"object":"list"}"#, None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("no `choices`"), "{e}");
    }
}
