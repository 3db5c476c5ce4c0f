//! Tokens of the formula language. The lexer is a loop over the bytes of a text already
//! checked to be at most [`super::MAX_FORMULA_BYTES`] long; it never recurses.

use super::error::{FormulaErrorKind, Span};

/// One token and where it stands in the formula.
#[derive(Clone, Debug, PartialEq)]
pub struct Token {
    pub tok: Tok,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub enum Tok {
    Num(f64),
    /// A name: the variable, a constant, a function or a keyword (`if else and or not`).
    Ident(String),
    Plus,
    Minus,
    Star,
    Slash,
    /// `**` or `^` (both mean power, as models write either).
    Pow,
    LParen,
    RParen,
    Comma,
    Lt,
    Le,
    Gt,
    Ge,
    EqEq,
    Ne,
    /// `!` (same as `not`).
    Bang,
    /// `&&` (same as `and`).
    AndAnd,
    /// `||` (same as `or`).
    OrOr,
}

impl Tok {
    /// The token as a user would write it (for error messages).
    pub fn text(&self) -> String {
        match self {
            Tok::Num(x) => format!("{x}"),
            Tok::Ident(s) => s.clone(),
            Tok::Plus => "+".into(),
            Tok::Minus => "-".into(),
            Tok::Star => "*".into(),
            Tok::Slash => "/".into(),
            Tok::Pow => "**".into(),
            Tok::LParen => "(".into(),
            Tok::RParen => ")".into(),
            Tok::Comma => ",".into(),
            Tok::Lt => "<".into(),
            Tok::Le => "<=".into(),
            Tok::Gt => ">".into(),
            Tok::Ge => ">=".into(),
            Tok::EqEq => "==".into(),
            Tok::Ne => "!=".into(),
            Tok::Bang => "!".into(),
            Tok::AndAnd => "&&".into(),
            Tok::OrOr => "||".into(),
        }
    }
}

/// Splits `text` into tokens, or returns the first lexical fault and its span.
pub fn lex(text: &str) -> Result<Vec<Token>, (FormulaErrorKind, Span)> {
    let bytes = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        let b = bytes[i];
        let start = i;
        if b.is_ascii_whitespace() {
            i += 1;
            continue;
        }
        let two = |c0: u8, c1: u8| b == c0 && bytes.get(i + 1) == Some(&c1);
        let (tok, len) = if b.is_ascii_digit() || (b == b'.' && next_is_digit(bytes, i + 1)) {
            let end = scan_number(bytes, i);
            let t = &text[i..end];
            match t.parse::<f64>() {
                Ok(x)
                    if x.is_finite()
                        && !next_is_ident(bytes, end)
                        && bytes.get(end) != Some(&b'.') =>
                {
                    (Tok::Num(x), end - i)
                }
                _ => {
                    // Take the whole malformed run (`1.2.3`, `2x`) into the error span.
                    let mut e = end;
                    while e < bytes.len()
                        && (bytes[e].is_ascii_alphanumeric()
                            || bytes[e] == b'.'
                            || bytes[e] == b'_')
                    {
                        e += 1;
                    }
                    return Err((
                        FormulaErrorKind::BadNumber(text[i..e].to_string()),
                        Span::new(i, e),
                    ));
                }
            }
        } else if b.is_ascii_alphabetic() || b == b'_' {
            let mut e = i;
            // Dotted names (`math.exp`) are lexed whole so that the parser can say that
            // there are no modules, instead of complaining about a stray `.`.
            while e < bytes.len()
                && (bytes[e].is_ascii_alphanumeric()
                    || bytes[e] == b'_'
                    || (bytes[e] == b'.' && next_is_ident_start(bytes, e + 1)))
            {
                e += 1;
            }
            (Tok::Ident(text[i..e].to_string()), e - i)
        } else if two(b'*', b'*') {
            (Tok::Pow, 2)
        } else if two(b'<', b'=') {
            (Tok::Le, 2)
        } else if two(b'>', b'=') {
            (Tok::Ge, 2)
        } else if two(b'=', b'=') {
            (Tok::EqEq, 2)
        } else if two(b'!', b'=') {
            (Tok::Ne, 2)
        } else if two(b'&', b'&') {
            (Tok::AndAnd, 2)
        } else if two(b'|', b'|') {
            (Tok::OrOr, 2)
        } else {
            let t = match b {
                b'+' => Tok::Plus,
                b'-' => Tok::Minus,
                b'*' => Tok::Star,
                b'/' => Tok::Slash,
                b'^' => Tok::Pow,
                b'(' => Tok::LParen,
                b')' => Tok::RParen,
                b',' => Tok::Comma,
                b'<' => Tok::Lt,
                b'>' => Tok::Gt,
                b'!' => Tok::Bang,
                _ => {
                    let c = text[i..].chars().next().unwrap_or('\u{fffd}');
                    return Err((
                        FormulaErrorKind::UnexpectedChar(c),
                        Span::new(i, i + c.len_utf8()),
                    ));
                }
            };
            (t, 1)
        };
        i += len;
        out.push(Token {
            tok,
            span: Span::new(start, i),
        });
    }
    Ok(out)
}

fn next_is_digit(bytes: &[u8], i: usize) -> bool {
    bytes.get(i).is_some_and(|b| b.is_ascii_digit())
}

fn next_is_ident_start(bytes: &[u8], i: usize) -> bool {
    bytes
        .get(i)
        .is_some_and(|b| b.is_ascii_alphabetic() || *b == b'_')
}

fn next_is_ident(bytes: &[u8], i: usize) -> bool {
    bytes
        .get(i)
        .is_some_and(|b| b.is_ascii_alphanumeric() || *b == b'_')
}

/// End of the longest number at `i`: digits, an optional fraction, an optional exponent.
fn scan_number(bytes: &[u8], mut i: usize) -> usize {
    while next_is_digit(bytes, i) {
        i += 1;
    }
    if bytes.get(i) == Some(&b'.') {
        i += 1;
        while next_is_digit(bytes, i) {
            i += 1;
        }
    }
    if matches!(bytes.get(i), Some(b'e' | b'E')) {
        let mut j = i + 1;
        if matches!(bytes.get(j), Some(b'+' | b'-')) {
            j += 1;
        }
        if next_is_digit(bytes, j) {
            i = j;
            while next_is_digit(bytes, i) {
                i += 1;
            }
        }
    }
    i
}

#[cfg(test)]
mod tests {
    use super::*;

    fn toks(s: &str) -> Vec<Tok> {
        lex(s).unwrap().into_iter().map(|t| t.tok).collect()
    }

    #[test]
    fn numbers_in_every_spelling() {
        assert_eq!(
            toks("0.95 1e-3 2.5E+2 .5 3."),
            vec![
                Tok::Num(0.95),
                Tok::Num(1e-3),
                Tok::Num(250.0),
                Tok::Num(0.5),
                Tok::Num(3.0)
            ]
        );
    }

    #[test]
    fn operators_of_two_characters() {
        assert_eq!(
            toks("a**b^c<=d>=e==f!=g&&h||!i"),
            vec![
                Tok::Ident("a".into()),
                Tok::Pow,
                Tok::Ident("b".into()),
                Tok::Pow,
                Tok::Ident("c".into()),
                Tok::Le,
                Tok::Ident("d".into()),
                Tok::Ge,
                Tok::Ident("e".into()),
                Tok::EqEq,
                Tok::Ident("f".into()),
                Tok::Ne,
                Tok::Ident("g".into()),
                Tok::AndAnd,
                Tok::Ident("h".into()),
                Tok::OrOr,
                Tok::Bang,
                Tok::Ident("i".into()),
            ]
        );
    }

    #[test]
    fn faults_have_spans() {
        assert_eq!(
            lex("1 + 1e999"),
            Err((FormulaErrorKind::BadNumber("1e999".into()), Span::new(4, 9)))
        );
        assert_eq!(
            lex("1.2.3"),
            Err((FormulaErrorKind::BadNumber("1.2.3".into()), Span::new(0, 5)))
        );
        assert_eq!(
            lex("v = 1"),
            Err((FormulaErrorKind::UnexpectedChar('='), Span::new(2, 3)))
        );
        assert_eq!(
            lex("2 € 3"),
            Err((FormulaErrorKind::UnexpectedChar('€'), Span::new(2, 5)))
        );
        assert_eq!(toks("math.exp(v)")[0], Tok::Ident("math.exp".into()));
    }
}
