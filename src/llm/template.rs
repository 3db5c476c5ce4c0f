//! The template syntax of prompts/: text with placeholders `{name}` (lower-case
//! letters, digits, `_`). Any other brace is literal; `{{` writes a literal `{`. Parsing
//! resolves every name against the placeholders its caller defines, so an unknown one is
//! an error at load time (file, line, column), never a blank in a prompt.

use super::error::LlmError;

#[derive(Clone, Debug)]
pub(crate) enum Segment<V> {
    Text(String),
    Var(V),
}

/// A parsed template: literal text and typed placeholders.
#[derive(Clone, Debug)]
pub(crate) struct Template<V> {
    segments: Vec<Segment<V>>,
}

impl<V: Copy> Template<V> {
    pub(crate) fn parse(
        file: &str,
        text: &str,
        vars: &[(&'static str, V)],
    ) -> Result<Self, LlmError> {
        let chars: Vec<char> = text.chars().collect();
        let mut segments = Vec::new();
        let mut literal = String::new();
        let (mut line, mut column) = (1usize, 1usize);
        let mut i = 0;
        while i < chars.len() {
            let c = chars[i];
            if c == '{' && chars.get(i + 1) == Some(&'{') {
                literal.push('{');
                i += 2;
                column += 2;
                continue;
            }
            if c == '{' {
                let name_len = chars[i + 1..]
                    .iter()
                    .take_while(|ch| ch.is_ascii_lowercase() || ch.is_ascii_digit() || **ch == '_')
                    .count();
                let close = i + 1 + name_len;
                if name_len > 0 && chars.get(close) == Some(&'}') {
                    let name: String = chars[i + 1..close].iter().collect();
                    let var = vars.iter().find(|(n, _)| *n == name).map(|(_, v)| *v);
                    let Some(var) = var else {
                        return Err(LlmError::UnknownPlaceholder {
                            file: file.to_string(),
                            line,
                            column,
                            name,
                            allowed: vars.iter().map(|(n, _)| *n).collect(),
                        });
                    };
                    if !literal.is_empty() {
                        segments.push(Segment::Text(std::mem::take(&mut literal)));
                    }
                    segments.push(Segment::Var(var));
                    column += close + 1 - i;
                    i = close + 1;
                    continue;
                }
            }
            literal.push(c);
            if c == '\n' {
                line += 1;
                column = 1;
            } else {
                column += 1;
            }
            i += 1;
        }
        if !literal.is_empty() {
            segments.push(Segment::Text(literal));
        }
        Ok(Template { segments })
    }

    pub(crate) fn render(&self, value: impl Fn(V) -> String) -> String {
        let mut out = String::new();
        for s in &self.segments {
            match s {
                Segment::Text(t) => out.push_str(t),
                Segment::Var(v) => out.push_str(&value(*v)),
            }
        }
        // Sections are joined with one blank line whatever the file's trailing newlines.
        out.trim_end().to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const VARS: [(&str, u8); 2] = [("feeder", 0), ("steps", 1)];

    #[test]
    fn json_braces_are_literal_and_double_brace_escapes() {
        let t = Template::parse(
            "t.md",
            "{\"a\": {\"b\": 1}} {{feeder} { x } {feeder}",
            &VARS,
        )
        .unwrap();
        let s = t.render(|_| "F".into());
        assert_eq!(s, "{\"a\": {\"b\": 1}} {feeder} { x } F");
    }

    #[test]
    fn unknown_placeholder_reports_line_and_column() {
        let e =
            Template::parse("t.md", "line one\n  ok {feeder} then {vmin}\n", &VARS).unwrap_err();
        match e {
            LlmError::UnknownPlaceholder {
                line,
                column,
                name,
                allowed,
                ..
            } => {
                assert_eq!((line, column, name.as_str()), (2, 20, "vmin"));
                assert_eq!(allowed, ["feeder", "steps"]);
            }
            other => panic!("wrong error {other}"),
        }
    }

    #[test]
    fn placeholders_render_in_place() {
        let t = Template::parse("t.md", "{feeder} has {steps} steps\n\n", &VARS).unwrap();
        assert_eq!(
            t.render(|v| if v == 0 { "F".into() } else { "96".into() }),
            "F has 96 steps"
        );
    }
}
