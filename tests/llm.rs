//! Integration tests of the `llm` module: the chat backend against a real HTTP server on
//! 127.0.0.1 (tests/llm/server.rs), the self-verification loop, prompt rendering and
//! loading, the offline and replay designers.

#[path = "llm/designers.rs"]
mod designers;
#[path = "llm/prompts.rs"]
mod prompts;
#[path = "llm/server.rs"]
mod server;
#[path = "llm/transcript.rs"]
mod transcript;

use std::time::Duration;

use rl2::llm::{ApiKey, ChatConfig, ChatDesigner, Designer, LlmError, Message, OutputFormat};
use rl2::penalty::design_json_schema;
use server::{Reply, TestServer};

const KEY: &str = "sk-test-9f8e7d6c5b4a";

/// A config for the test server: fast retries, short timeout.
fn config(server: &TestServer) -> ChatConfig {
    let mut c = ChatConfig::new(&server.base_url, "test-model");
    c.timeout = Duration::from_secs(5);
    c.max_retries = 2;
    c.retry_base_delay = Duration::from_millis(5);
    c.retry_max_delay = Duration::from_millis(20);
    c
}

fn hello() -> Vec<Message> {
    vec![
        Message::system("You design penalties. Answer in JSON."),
        Message::user("Design them."),
    ]
}

#[test]
fn chat_round_trip_sends_the_protocol_and_reads_the_answer() {
    let server = TestServer::start(vec![Reply::answer("{\"ok\": true}")]);
    let mut d = ChatDesigner::new(config(&server));
    let answer = d.complete(&hello()).unwrap();
    assert_eq!(answer, "{\"ok\": true}");
    let seen = server.seen();
    assert_eq!(seen.len(), 1);
    assert_eq!(seen[0].request_line, "POST /v1/chat/completions HTTP/1.1");
    assert_eq!(
        seen[0].header("authorization"),
        None,
        "no key configured, none sent"
    );
    let body = seen[0].json();
    assert_eq!(body["model"], "test-model");
    assert_eq!(body["temperature"], 0.8);
    assert_eq!(body["top_p"], 0.8);
    assert_eq!(body["response_format"]["type"], "json_schema");
    assert_eq!(body["response_format"]["json_schema"]["strict"], true);
    assert_eq!(body["messages"][0]["role"], "system");
    assert_eq!(body["messages"][1]["content"], "Design them.");
}

#[test]
fn a_429_is_retried_and_then_succeeds() {
    let server = TestServer::start(vec![
        Reply::Http(
            429,
            vec![("Retry-After", "0".into())],
            "{\"error\":\"slow down\"}".into(),
        ),
        Reply::answer("second time lucky"),
    ]);
    let mut d = ChatDesigner::new(config(&server));
    assert_eq!(d.complete(&hello()).unwrap(), "second time lucky");
    assert_eq!(server.seen().len(), 2);
}

#[test]
fn server_errors_until_the_retries_are_spent() {
    let server = TestServer::start(vec![
        Reply::status(503, "overloaded"),
        Reply::status(502, "bad gateway"),
        Reply::status(500, "internal trouble"),
        Reply::answer("never reached"),
    ]);
    let mut d = ChatDesigner::new(config(&server));
    let e = d.complete(&hello()).unwrap_err();
    assert!(
        matches!(
            e,
            LlmError::RetriesExhausted {
                attempts: 3,
                status: 500,
                ..
            }
        ),
        "{e:?}"
    );
    let text = e.to_string();
    assert!(
        text.contains("HTTP 500") && text.contains("internal trouble"),
        "{text}"
    );
    assert_eq!(server.seen().len(), 3, "1 attempt + max_retries 2");
}

#[test]
fn a_hung_server_times_out() {
    let server = TestServer::start(vec![
        Reply::Hang(Duration::from_secs(3)),
        Reply::Hang(Duration::from_secs(3)),
    ]);
    let mut c = config(&server);
    c.timeout = Duration::from_millis(400);
    c.max_retries = 1;
    let e = ChatDesigner::new(c).complete(&hello()).unwrap_err();
    assert!(matches!(e, LlmError::Timeout { attempts: 2, .. }), "{e:?}");
    assert!(e.to_string().contains("within 0.4 s"), "{e}");
}

#[test]
fn a_body_that_is_not_json_is_a_protocol_error() {
    let server = TestServer::start(vec![Reply::status(200, "<html>gateway page</html>")]);
    let e = ChatDesigner::new(config(&server))
        .complete(&hello())
        .unwrap_err();
    assert!(matches!(e, LlmError::Protocol { .. }), "{e:?}");
    let text = e.to_string();
    assert!(
        text.contains("not JSON") && text.contains("<html>gateway page</html>"),
        "{text}"
    );
}

#[test]
fn an_answer_with_no_content_is_an_error() {
    let body =
        r#"{"choices":[{"message":{"role":"assistant","content":""},"finish_reason":"length"}]}"#;
    let server = TestServer::start(vec![Reply::status(200, body)]);
    let e = ChatDesigner::new(config(&server))
        .complete(&hello())
        .unwrap_err();
    assert!(matches!(e, LlmError::EmptyAnswer { .. }), "{e:?}");
}

#[test]
fn a_rejected_response_format_steps_down_once_each_and_for_the_run() {
    // llama-cpp-python's server answers json_schema with a 500 naming the field; a server
    // with no structured output at all rejects json_object too.
    let schema_rejected = r#"{"error":{"message":"1 validation error: {'loc': ('body', 'response_format', 'type'), 'msg': \"Input should be 'text' or 'json_object'\"}","type":"internal_server_error"}}"#;
    let rejection = r#"{"error":{"message":"Unrecognized request argument supplied: response_format","type":"invalid_request_error"}}"#;
    let server = TestServer::start(vec![
        Reply::status(500, schema_rejected),
        Reply::status(400, rejection),
        Reply::status(422, rejection),
        Reply::answer("plain answer"),
        Reply::answer("again plain"),
    ]);
    let mut c = config(&server);
    c.max_retries = 0; // the field steps must not need the retry budget
    let mut d = ChatDesigner::new(c);
    assert_eq!(d.complete(&hello()).unwrap(), "plain answer");
    assert_eq!(d.output_format(), OutputFormat::Text);
    let changes = Designer::take_format_changes(&mut d);
    let steps: Vec<(OutputFormat, OutputFormat, u16)> =
        changes.iter().map(|c| (c.from, c.to, c.status)).collect();
    assert_eq!(
        steps,
        [
            (
                OutputFormat::JsonSchema,
                OutputFormat::JsonObjectSchema,
                500
            ),
            (
                OutputFormat::JsonObjectSchema,
                OutputFormat::JsonObject,
                400
            ),
            (OutputFormat::JsonObject, OutputFormat::Text, 422),
        ]
    );
    assert!(
        changes[0].to_string().contains("json_object_schema"),
        "{}",
        changes[0]
    );
    assert_eq!(d.complete(&hello()).unwrap(), "again plain");
    assert!(
        Designer::take_format_changes(&mut d).is_empty(),
        "taken once"
    );
    let seen = server.seen();
    assert_eq!(seen.len(), 5);
    let rf = |i: usize| seen[i].json()["response_format"].clone();
    assert_eq!(rf(0)["type"], "json_schema");
    assert_eq!(rf(0)["json_schema"]["schema"], design_json_schema());
    assert_eq!(rf(1)["type"], "json_object");
    assert_eq!(rf(1)["schema"], design_json_schema());
    assert_eq!(rf(2), serde_json::json!({"type": "json_object"}));
    assert!(seen[3].json().get("response_format").is_none());
    assert!(
        seen[4].json().get("response_format").is_none(),
        "remembered"
    );
}

#[test]
fn the_first_format_can_be_chosen_and_a_500_blaming_nothing_is_retried_not_stepped() {
    let server = TestServer::start(vec![
        Reply::status(500, "{\"error\":\"out of memory\"}"),
        Reply::answer("ok"),
    ]);
    let mut c = config(&server);
    c.output_format = OutputFormat::JsonObject;
    let mut d = ChatDesigner::new(c);
    assert_eq!(d.complete(&hello()).unwrap(), "ok");
    assert_eq!(d.output_format(), OutputFormat::JsonObject);
    let seen = server.seen();
    assert_eq!(seen[1].json()["response_format"]["type"], "json_object");
    assert!(seen[1].json()["response_format"].get("schema").is_none());
}

#[test]
fn a_400_naming_no_optional_field_is_final() {
    let server = TestServer::start(vec![Reply::status(
        400,
        "{\"error\":{\"message\":\"messages too long\"}}",
    )]);
    let e = ChatDesigner::new(config(&server))
        .complete(&hello())
        .unwrap_err();
    assert!(matches!(e, LlmError::Status { status: 400, .. }), "{e:?}");
    assert_eq!(server.seen().len(), 1);
}

#[test]
fn not_found_says_what_to_check() {
    let server = TestServer::start(vec![Reply::status(
        404,
        "{\"error\":\"model 'qwen-maxx' not found\"}",
    )]);
    let e = ChatDesigner::new(config(&server))
        .complete(&hello())
        .unwrap_err();
    let text = e.to_string();
    assert!(
        text.contains("HTTP 404") && text.contains("base URL") && text.contains("qwen-maxx"),
        "{text}"
    );
}

#[test]
fn a_refused_connection_is_a_transport_error() {
    let port = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().port()
    };
    let mut c = ChatConfig::new(format!("http://127.0.0.1:{port}/v1"), "m");
    c.max_retries = 1;
    c.retry_base_delay = Duration::from_millis(1);
    let e = ChatDesigner::new(c).complete(&hello()).unwrap_err();
    assert!(
        matches!(e, LlmError::Transport { attempts: 2, .. }),
        "{e:?}"
    );
}

#[test]
fn the_key_goes_in_the_header_and_nowhere_else() {
    // The 401 body echoes the key, as some servers do: the error must not repeat it.
    let echo = format!("{{\"error\":{{\"message\":\"Incorrect API key provided: {KEY}\"}}}}");
    let server = TestServer::start(vec![Reply::answer("fine"), Reply::status(401, &echo)]);
    let mut c = config(&server);
    c.api_key = Some(ApiKey::new(KEY));
    let mut d = ChatDesigner::new(c);
    let mut dialogue = hello();
    dialogue.push(Message::assistant(d.complete(&dialogue).unwrap()));
    let e = d.complete(&dialogue).unwrap_err();
    let seen = server.seen();
    assert_eq!(
        seen[0].header("authorization"),
        Some(format!("Bearer {KEY}").as_str())
    );
    assert!(
        !seen[0].body.contains(KEY),
        "the key is not in the request body"
    );
    let texts = [
        e.to_string(),
        format!("{e:?}"),
        format!("{d:?}"),
        format!("{:?}", d.config()),
        serde_json::to_string(&dialogue).unwrap(),
        rl2::llm::Designer::label(&d),
    ];
    for t in &texts {
        assert!(!t.contains(KEY), "key leaked into: {t}");
    }
    assert!(e.to_string().contains("HTTP 401") && e.to_string().contains("[redacted]"));
}
