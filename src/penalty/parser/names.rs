//! Names and calls: the variable, the constants, the functions and `if(...)`; and the
//! error for a name that is none of them, with the known names and a likely correction.

use super::{PResult, Parser};
use crate::penalty::ast::{Expr, Func};
use crate::penalty::error::{FormulaErrorKind as K, Span};
use crate::penalty::lexer::{Tok, Token};

impl Parser<'_> {
    pub(super) fn name(&mut self, name: String, span: Span, min_bp: u8) -> PResult<Expr> {
        let called = matches!(
            self.peek(),
            Some(Token {
                tok: Tok::LParen,
                ..
            })
        );
        match name.as_str() {
            "not" => {
                return self.not(
                    min_bp,
                    Token {
                        tok: Tok::Ident(name),
                        span,
                    },
                )
            }
            "if" if called => {
                let (args, call_span) = self.args(span)?;
                return match <[Expr; 3]>::try_from(args) {
                    Ok([c, a, b]) => Ok(Expr::Cond(Box::new(c), Box::new(a), Box::new(b))),
                    Err(args) => Err((
                        K::ArgCount {
                            func: "if",
                            expected: "3 arguments (condition, then, else)",
                            found: args.len(),
                        },
                        call_span,
                    )),
                };
            }
            "if" | "else" | "and" | "or" => {
                return Err((
                    K::UnexpectedToken {
                        found: name,
                        expected: "a number, a name or `(`",
                    },
                    span,
                ))
            }
            _ => {}
        }
        if let Some(f) = Func::from_name(&name) {
            if !called {
                return Err((K::FunctionWithoutCall { name: f.name() }, span));
            }
            let (args, call_span) = self.args(span)?;
            let (lo, hi, wording) = f.arity();
            if args.len() < lo || args.len() > hi {
                return Err((
                    K::ArgCount {
                        func: f.name(),
                        expected: wording,
                        found: args.len(),
                    },
                    call_span,
                ));
            }
            return Ok(Expr::Call(f, args));
        }
        let resolved = if name == self.kind.variable() {
            Some(Expr::Var(self.kind.variable()))
        } else {
            self.limits
                .constant(&name)
                .map(|c| Expr::Const(name.clone(), c))
        };
        match resolved {
            Some(_) if called => Err((K::NotAFunction { name }, span)),
            Some(e) => Ok(e),
            None if name == self.kind.other().variable() => Err((
                K::WrongVariable {
                    found: name,
                    expected: self.kind.variable(),
                },
                span,
            )),
            None => Err((self.unknown(name, called), span)),
        }
    }

    fn unknown(&self, name: String, called: bool) -> K {
        let funcs = Func::ALL.iter().map(|f| format!("{}()", f.name()));
        let mut known: Vec<String> = vec![self.kind.variable().to_string()];
        known.extend(self.limits.constant_names());
        let hint = if let Some((_, last)) = name.rsplit_once('.') {
            Some(format!(
                "there are no modules or methods: write `{last}` instead of `{name}`"
            ))
        } else {
            let loose = |s: &str| s.to_ascii_lowercase().replace('_', "");
            let all = known
                .iter()
                .cloned()
                .chain(Func::ALL.iter().map(|f| f.name().to_string()));
            all.into_iter()
                .find(|k| loose(k) == loose(&name))
                .map(|k| format!("did you mean `{k}`?"))
        };
        if called {
            known = funcs
                .chain(std::iter::once("if(c, a, b)".to_string()))
                .collect();
        } else {
            known.extend(funcs);
        }
        K::UnknownName { name, known, hint }
    }

    /// `( expr, expr, ... )` after a function name; returns the arguments and the span
    /// from the name to the closing parenthesis.
    fn args(&mut self, name_span: Span) -> PResult<(Vec<Expr>, Span)> {
        let open = self.next().map_or(name_span, |t| t.span);
        if let Some(Token {
            tok: Tok::RParen,
            span,
        }) = self.peek().cloned()
        {
            self.pos += 1;
            return Ok((Vec::new(), Span::new(name_span.start, span.end)));
        }
        self.open_parens += 1;
        let r = self.arg_list(name_span, open);
        self.open_parens -= 1;
        r
    }

    fn arg_list(&mut self, name_span: Span, open: Span) -> PResult<(Vec<Expr>, Span)> {
        let mut args = Vec::new();
        loop {
            args.push(self.expr_bp(0)?);
            match self.next() {
                Some(Token {
                    tok: Tok::Comma, ..
                }) => {}
                Some(Token {
                    tok: Tok::RParen,
                    span,
                }) => return Ok((args, Span::new(name_span.start, span.end))),
                Some(u) => {
                    return Err((
                        K::UnexpectedToken {
                            found: u.tok.text(),
                            expected: "`,` or `)` in the argument list",
                        },
                        u.span,
                    ))
                }
                None => return Err((K::UnclosedParen, open)),
            }
        }
    }
}
