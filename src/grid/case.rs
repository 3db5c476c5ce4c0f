//! Lexing of MATPOWER case files (format version 2) into raw matrices.
//!
//! What is read: `mpc.version`, `mpc.baseMVA` and every `mpc.NAME = [ ... ];` matrix
//! (rows end at `;` or a line break, columns split at blanks, tabs or commas, `...`
//! continues a row, `%` starts a comment anywhere, a whole matrix may sit on one line).
//! Cell arrays (`mpc.bus_name = { ... };`) are skipped. Every other statement (the
//! MATLAB code MATPOWER's feeders carry after the data to convert ohms and kW) is
//! recorded with its line number, NOT executed, and reported as a warning.
//! The meaning of the columns is `network.rs`'s business; nothing here knows it.

use std::collections::HashMap;

use super::GridError;

/// One row of a matrix: the line its first entry stood on and its values.
#[derive(Debug, Clone)]
pub(crate) struct Row {
    pub line: usize,
    pub values: Vec<f64>,
}

/// A matrix as written: the line of `mpc.NAME = [`, its rows and the first entry that
/// was not a number (an error only for the matrices the power flow needs).
#[derive(Debug, Clone)]
pub(crate) struct Matrix {
    pub line: usize,
    pub rows: Vec<Row>,
    pub bad_entry: Option<(usize, String)>,
}

/// The lexed file.
#[derive(Debug)]
pub(crate) struct RawCase {
    pub file: String,
    pub last_line: usize,
    pub version: Option<(usize, String)>,
    pub base_mva: Option<(usize, f64)>,
    pub matrices: HashMap<String, Matrix>,
    /// Lines holding statements that were not executed: (line number, text).
    pub not_executed: Vec<(usize, String)>,
}

impl RawCase {
    /// A required matrix, with its non-number entries turned into errors.
    pub fn required(&self, name: &'static str) -> Result<&Matrix, GridError> {
        let m = self
            .matrices
            .get(name)
            .ok_or_else(|| GridError::MissingMatrix {
                file: self.file.clone(),
                line: self.last_line,
                name,
            })?;
        if let Some((line, token)) = &m.bad_entry {
            return Err(GridError::NotANumber {
                file: self.file.clone(),
                line: *line,
                token: token.clone(),
            });
        }
        Ok(m)
    }
}

/// State between lines.
enum State {
    Outside,
    Matrix {
        name: String,
        m: Matrix,
        row: Vec<f64>,
        row_line: usize,
    },
    Cell,
}

fn strip_comment(line: &str) -> &str {
    match line.find('%') {
        Some(i) => &line[..i],
        None => line,
    }
}

/// Parses one matrix token; `None` if it is not a finite-or-infinite number.
fn parse_number(token: &str) -> Option<f64> {
    let v: f64 = token.parse().ok()?;
    (!v.is_nan()).then_some(v)
}

/// `mpc.NAME = rest` → (NAME, rest); `None` for anything else (including
/// `mpc.NAME(...) = ...`, an indexed assignment, which is code).
fn split_assignment(text: &str) -> Option<(&str, &str)> {
    let rest = text.strip_prefix("mpc.")?;
    let name_len = rest
        .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
        .unwrap_or(rest.len());
    let (name, after) = rest.split_at(name_len);
    let after = after.trim_start();
    let rhs = after.strip_prefix('=')?;
    if name.is_empty() || rhs.starts_with('=') {
        return None;
    }
    Some((name, rhs.trim()))
}

/// Lexes a whole case file. `file` names it in errors.
pub(crate) fn lex(text: &str, file: &str) -> Result<RawCase, GridError> {
    let mut raw = RawCase {
        file: file.to_string(),
        last_line: text.lines().count().max(1),
        version: None,
        base_mva: None,
        matrices: HashMap::new(),
        not_executed: Vec::new(),
    };
    let mut state = State::Outside;
    for (i, full_line) in text.lines().enumerate() {
        let line_no = i + 1;
        let code = strip_comment(full_line).trim();
        state = match state {
            State::Outside => {
                if code.is_empty() || code.starts_with("function") {
                    State::Outside
                } else if let Some((name, rhs)) = split_assignment(code) {
                    if let Some(body) = rhs.strip_prefix('[') {
                        let m = Matrix {
                            line: line_no,
                            rows: Vec::new(),
                            bad_entry: None,
                        };
                        let st = State::Matrix {
                            name: name.to_string(),
                            m,
                            row: Vec::new(),
                            row_line: line_no,
                        };
                        lex_matrix_text(body, line_no, st, &mut raw)?
                    } else if rhs.starts_with('{') {
                        if rhs.contains('}') {
                            State::Outside
                        } else {
                            State::Cell
                        }
                    } else {
                        lex_scalar(name, rhs, line_no, &mut raw)?;
                        State::Outside
                    }
                } else {
                    raw.not_executed.push((line_no, code.to_string()));
                    State::Outside
                }
            }
            st @ State::Matrix { .. } => lex_matrix_text(code, line_no, st, &mut raw)?,
            State::Cell => {
                if code.contains('}') {
                    State::Outside
                } else {
                    State::Cell
                }
            }
        };
    }
    match state {
        State::Matrix { name, m, .. } => Err(GridError::Syntax {
            file: file.to_string(),
            line: m.line,
            message: format!("matrix mpc.{name} opened here is never closed with `]`"),
        }),
        _ => Ok(raw),
    }
}

fn lex_scalar(name: &str, rhs: &str, line: usize, raw: &mut RawCase) -> Result<(), GridError> {
    let value = rhs.trim_end_matches(';').trim();
    match name {
        "version" => {
            raw.version = Some((
                line,
                value.trim_matches(|c| c == '\'' || c == '"').to_string(),
            ))
        }
        "baseMVA" => {
            let v = parse_number(value).ok_or_else(|| GridError::NotANumber {
                file: raw.file.clone(),
                line,
                token: value.to_string(),
            })?;
            raw.base_mva = Some((line, v));
        }
        // Other scalar fields (e.g. user additions) are data we do not need.
        _ => {}
    }
    Ok(())
}

/// Consumes the text of one line inside a matrix; returns the state after it.
fn lex_matrix_text(
    text: &str,
    line: usize,
    state: State,
    raw: &mut RawCase,
) -> Result<State, GridError> {
    let State::Matrix {
        name,
        mut m,
        mut row,
        mut row_line,
    } = state
    else {
        unreachable!("lex_matrix_text is only called inside a matrix")
    };
    let finish_row = |m: &mut Matrix, row: &mut Vec<f64>, row_line: usize| {
        if !row.is_empty() {
            m.rows.push(Row {
                line: row_line,
                values: std::mem::take(row),
            });
        }
    };
    let mut rest = text;
    let mut continued = false;
    loop {
        rest = rest.trim_start_matches(|c: char| c.is_whitespace() || c == ',');
        if rest.is_empty() {
            break;
        }
        if rest.starts_with("...") {
            continued = true;
            break;
        }
        let c = rest.as_bytes()[0];
        if c == b';' {
            finish_row(&mut m, &mut row, row_line);
            rest = &rest[1..];
            continue;
        }
        if c == b']' {
            finish_row(&mut m, &mut row, row_line);
            let after = rest[1..].trim().trim_start_matches(';').trim();
            if !after.is_empty() {
                raw.not_executed.push((line, after.to_string()));
            }
            raw.matrices.insert(name, m);
            return Ok(State::Outside);
        }
        let end = rest
            .find(|c: char| c.is_whitespace() || c == ',' || c == ';' || c == ']')
            .unwrap_or(rest.len());
        let token = &rest[..end];
        if row.is_empty() {
            row_line = line;
        }
        match parse_number(token) {
            Some(v) => row.push(v),
            None => {
                if m.bad_entry.is_none() {
                    m.bad_entry = Some((line, token.to_string()));
                }
                row.push(f64::NAN);
            }
        }
        rest = &rest[end..];
    }
    // A line break ends a row unless the line ended in `...`.
    if !continued {
        finish_row(&mut m, &mut row, row_line);
    }
    Ok(State::Matrix {
        name,
        m,
        row,
        row_line,
    })
}

/// Compresses line numbers into "12-14, 20".
pub(crate) fn line_ranges(lines: &[usize]) -> String {
    let mut out = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        let start = lines[i];
        let mut end = start;
        while i + 1 < lines.len() && lines[i + 1] == end + 1 {
            i += 1;
            end = lines[i];
        }
        out.push(if start == end {
            start.to_string()
        } else {
            format!("{start}-{end}")
        });
        i += 1;
    }
    out.join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_line_matrices_tabs_semicolons_and_blank_lines() {
        let text = "mpc.baseMVA = 10;\n\nmpc.gen = [1\t0 0;];\nmpc.bus = [1 3 0; 2 1 5\n\n 3,1,2 ...\n 4 ];\n";
        let raw = lex(text, "t.m").unwrap();
        assert_eq!(raw.base_mva, Some((1, 10.0)));
        assert_eq!(raw.matrices["gen"].rows.len(), 1);
        let bus = &raw.matrices["bus"];
        let rows: Vec<_> = bus
            .rows
            .iter()
            .map(|r| (r.line, r.values.clone()))
            .collect();
        assert_eq!(
            rows,
            vec![
                (4, vec![1.0, 3.0, 0.0]),
                (4, vec![2.0, 1.0, 5.0]),
                (6, vec![3.0, 1.0, 2.0, 4.0])
            ]
        );
        assert!(raw.not_executed.is_empty());
    }

    #[test]
    fn code_lines_are_recorded_not_executed() {
        let text = "mpc.bus = [1 2];\nmpc.bus(:, 3) = mpc.bus(:, 3) / 1e3;\nx = 2; % comment\n";
        let raw = lex(text, "t.m").unwrap();
        let lines: Vec<usize> = raw.not_executed.iter().map(|(l, _)| *l).collect();
        assert_eq!(lines, vec![2, 3]);
    }

    #[test]
    fn unclosed_matrix_names_its_line() {
        let err = lex("mpc.baseMVA = 1;\nmpc.bus = [\n1 2 3;\n", "t.m").unwrap_err();
        assert!(err.to_string().starts_with("t.m:2:"), "{err}");
    }

    #[test]
    fn ranges() {
        assert_eq!(line_ranges(&[3, 4, 5, 9, 11, 12]), "3-5, 9, 11-12");
    }
}
