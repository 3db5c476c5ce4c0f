//! The errors of the penalty module. A formula error carries the byte span of the fault
//! and renders the formula with a caret line under it, so the same text serves a user at
//! a terminal and a language model that has to correct its answer.

use std::fmt;

use super::PenaltyKind;

/// A byte range `start..end` in a formula (always on `char` boundaries).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Span {
    pub start: usize,
    pub end: usize,
}

impl Span {
    pub fn new(start: usize, end: usize) -> Self {
        Span { start, end }
    }
}

/// What is wrong with a formula.
#[derive(Clone, Debug, PartialEq)]
pub enum FormulaErrorKind {
    /// Nothing but white space.
    Empty,
    /// More than [`super::MAX_FORMULA_BYTES`] bytes of text.
    TooLong {
        bytes: usize,
    },
    /// Parentheses, calls and operators nested deeper than [`super::MAX_DEPTH`].
    TooDeep,
    /// More than [`super::MAX_NODES`] operands and operators.
    TooManyNodes,
    /// Needs more intermediate values than the evaluator holds (not reachable within the
    /// depth and node limits; kept so that no input can make the evaluator index out of range).
    TooComplex {
        stack: usize,
    },
    /// A character that is no part of the language.
    UnexpectedChar(char),
    /// A number that does not read as a finite `f64` (`1e999`, `1.2.3`).
    BadNumber(String),
    /// A name that is neither the variable, a constant nor a function.
    UnknownName {
        name: String,
        known: Vec<String>,
        hint: Option<String>,
    },
    /// The variable of the other penalty kind (`s` in a voltage penalty).
    WrongVariable {
        found: String,
        expected: &'static str,
    },
    /// A function called with the wrong number of arguments.
    ArgCount {
        func: &'static str,
        expected: &'static str,
        found: usize,
    },
    /// A function name used without a call, or a call of something that is no function.
    NotAFunction {
        name: String,
    },
    FunctionWithoutCall {
        name: &'static str,
    },
    /// `(` without its `)` (span on the `(`), or `)` without its `(`.
    UnclosedParen,
    UnopenedParen,
    /// A token where the formula should have ended.
    TrailingToken {
        found: String,
    },
    /// A token that cannot stand here.
    UnexpectedToken {
        found: String,
        expected: &'static str,
    },
    /// The formula ended where something else was required.
    UnexpectedEnd {
        expected: &'static str,
    },
}

/// A formula that does not parse or compile, with the place of the fault.
#[derive(Clone, Debug, PartialEq)]
pub struct FormulaError {
    pub penalty: PenaltyKind,
    pub kind: FormulaErrorKind,
    pub formula: String,
    pub span: Span,
}

impl FormulaError {
    /// 1-based column (in characters) of the start of the fault.
    pub fn column(&self) -> usize {
        let start = self.span.start.min(self.formula.len());
        self.formula
            .get(..start)
            .map_or(start, |s| s.chars().count())
            + 1
    }

    /// The formula (tabs and newlines shown as spaces) and a caret line under the fault.
    pub fn caret_lines(&self) -> String {
        let line: String = self
            .formula
            .chars()
            .map(|c| if c.is_whitespace() { ' ' } else { c })
            .collect();
        let col = self.column() - 1;
        let end = self.span.end.clamp(self.span.start, self.formula.len());
        let width = self
            .formula
            .get(self.span.start.min(end)..end)
            .map_or(1, |s| s.chars().count())
            .max(1);
        format!("    {line}\n    {}{}", " ".repeat(col), "^".repeat(width))
    }

    /// The message without the caret lines.
    pub fn message(&self) -> String {
        use FormulaErrorKind as K;
        match &self.kind {
            K::Empty => "the formula is empty".into(),
            K::TooLong { bytes } => format!(
                "the formula is {bytes} bytes long; at most {} are allowed",
                super::MAX_FORMULA_BYTES
            ),
            K::TooDeep => format!(
                "the formula nests parentheses, calls and operators more than {} levels deep",
                super::MAX_DEPTH
            ),
            K::TooManyNodes => format!(
                "the formula has more than {} numbers, names and operators",
                super::MAX_NODES
            ),
            K::TooComplex { stack } => format!(
                "the formula needs {stack} intermediate values; at most {} are allowed",
                super::program::MAX_STACK
            ),
            K::UnexpectedChar('=') => {
                "unexpected `=`: there are no assignments; to compare, write `==`".into()
            }
            K::UnexpectedChar(c) => format!("unexpected character `{c}`"),
            K::BadNumber(t) => format!("`{t}` is not a valid finite number"),
            K::UnknownName { name, known, hint } => {
                let mut m = format!("unknown name `{name}`");
                if let Some(h) = hint {
                    m.push_str(&format!(" ({h})"));
                }
                m.push_str(&format!("; known names: {}", known.join(", ")));
                m
            }
            K::WrongVariable { found, expected } => format!(
                "`{found}` is not the variable of a {} penalty; use `{expected}` ({})",
                self.penalty.noun(),
                self.penalty.variable_meaning()
            ),
            K::ArgCount {
                func,
                expected,
                found,
            } => {
                format!("{func}() takes {expected}, but was given {found}")
            }
            K::NotAFunction { name } => format!("`{name}` is not a function and cannot be called"),
            K::FunctionWithoutCall { name } => {
                format!("`{name}` is a function; call it with arguments, like {name}(...)")
            }
            K::UnclosedParen => "this `(` is never closed".into(),
            K::UnopenedParen => "this `)` has no matching `(`".into(),
            K::TrailingToken { found } => {
                format!("unexpected `{found}` after a complete formula (missing operator?)")
            }
            K::UnexpectedToken { found, expected } => {
                format!("expected {expected}, found `{found}`")
            }
            K::UnexpectedEnd { expected } => {
                format!("the formula ends where {expected} was expected")
            }
        }
    }
}

impl fmt::Display for FormulaError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} penalty formula, column {}: {}\n{}",
            self.penalty.noun(),
            self.column(),
            self.message(),
            self.caret_lines()
        )
    }
}

impl std::error::Error for FormulaError {}

/// Every error of the penalty module.
#[derive(Clone, Debug, PartialEq)]
pub enum PenaltyError {
    /// A formula that does not parse or compile.
    Formula(FormulaError),
    /// No JSON object could be found in a model's answer.
    NoJson { detail: String },
    /// The JSON object was found but does not parse (after removing trailing commas).
    BadJson {
        line: usize,
        column: usize,
        detail: String,
    },
    /// A required field is missing (`path` like `voltage_penalty.formula`).
    MissingField { path: String },
    /// A field has the wrong JSON type.
    WrongType {
        path: String,
        expected: &'static str,
        found: &'static str,
    },
}

impl fmt::Display for PenaltyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PenaltyError::Formula(e) => write!(f, "{e}"),
            PenaltyError::NoJson { detail } => write!(
                f,
                "no JSON object found in the answer ({detail}); answer with one object \
                 {{\"voltage_penalty\": {{\"formula\": ..., \"rationale\": ...}}, \
                 \"branch_penalty\": {{...}}}}"
            ),
            PenaltyError::BadJson {
                line,
                column,
                detail,
            } => {
                write!(
                    f,
                    "the JSON object is not valid JSON at line {line}, column {column}: {detail}"
                )
            }
            PenaltyError::MissingField { path } => {
                write!(f, "the JSON object has no field `{path}`")
            }
            PenaltyError::WrongType {
                path,
                expected,
                found,
            } => {
                write!(
                    f,
                    "the field `{path}` must be {expected}, but it is {found}"
                )
            }
        }
    }
}

impl std::error::Error for PenaltyError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        None
    }
}

impl From<FormulaError> for PenaltyError {
    fn from(e: FormulaError) -> Self {
        PenaltyError::Formula(e)
    }
}
