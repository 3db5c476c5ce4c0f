//! A Pratt parser for penalty formulas, with Python's precedence and associativity.
//!
//! Binding powers, loosest first (an operator's left power decides whether it may extend
//! the expression on its left; its right power is the minimum for its right operand):
//!
//! | operators | left | right | associativity |
//! | --- | --- | --- | --- |
//! | `a if c else b` | 1 | c: 2, b: 1 | right (`c` may not itself be a conditional) |
//! | `or` `\|\|` | 3 | 4 | left |
//! | `and` `&&` | 5 | 6 | left |
//! | `not` `!` (prefix) | — | 7 | |
//! | `< <= > >= == !=` | 9 | 10 | chained as in Python: `a < b < c` is `a < b and b < c` |
//! | `+ -` | 11 | 12 | left |
//! | `* /` | 13 | 14 | left |
//! | unary `-` `+` | — | 15 | |
//! | `**` `^` | 18 | 17 | right; binds tighter than a unary minus on its left |
//!
//! So `-2**2` is `-(2**2)` = -4, `2**3**2` is `2**9` = 512 and `2**-1` is 0.5.
//!
//! Hostile input is bounded before it can hurt: the text length is checked before lexing,
//! the recursion depth on entry to every recursive call, the node count at every node.

use super::ast::{BinOp, Expr, UnOp};
use super::error::{FormulaError, FormulaErrorKind as K, Span};
use super::lexer::{lex, Tok, Token};
use super::{Limits, PenaltyKind, MAX_DEPTH, MAX_FORMULA_BYTES, MAX_NODES};

mod names;

/// Parses `formula` as a penalty of `kind`, resolving constant names from `limits`.
pub fn parse(formula: &str, kind: PenaltyKind, limits: &Limits) -> Result<Expr, FormulaError> {
    let err = |kind_: K, span: Span| FormulaError {
        penalty: kind,
        kind: kind_,
        formula: formula.to_string(),
        span,
    };
    if formula.len() > MAX_FORMULA_BYTES {
        return Err(err(
            K::TooLong {
                bytes: formula.len(),
            },
            Span::new(0, 0),
        ));
    }
    let tokens = lex(formula).map_err(|(k, s)| err(k, s))?;
    if tokens.is_empty() {
        return Err(err(K::Empty, Span::new(0, formula.len())));
    }
    let mut p = Parser {
        tokens,
        pos: 0,
        depth: 0,
        nodes: 0,
        kind,
        limits,
        end: formula.len(),
        open_parens: 0,
    };
    let result = p.expr_bp(0).and_then(|e| match p.peek() {
        None => Ok(e),
        Some(t) if t.tok == Tok::RParen => Err((K::UnopenedParen, t.span)),
        Some(t) => Err((
            K::TrailingToken {
                found: t.tok.text(),
            },
            t.span,
        )),
    });
    result.map_err(|(k, s)| err(k, s))
}

type PResult<T> = Result<T, (K, Span)>;

struct Parser<'a> {
    tokens: Vec<Token>,
    pos: usize,
    depth: usize,
    nodes: usize,
    kind: PenaltyKind,
    limits: &'a Limits,
    end: usize,
    /// Parentheses (and argument lists) open at the current position.
    open_parens: usize,
}

/// An infix operator as the parser sees it.
enum Infix {
    Bin(BinOp, u8, u8),
    Cmp(BinOp),
    Cond,
}

fn infix_of(tok: &Tok) -> Option<Infix> {
    Some(match tok {
        Tok::Pow => Infix::Bin(BinOp::Pow, 18, 17),
        Tok::Star => Infix::Bin(BinOp::Mul, 13, 14),
        Tok::Slash => Infix::Bin(BinOp::Div, 13, 14),
        Tok::Plus => Infix::Bin(BinOp::Add, 11, 12),
        Tok::Minus => Infix::Bin(BinOp::Sub, 11, 12),
        Tok::AndAnd => Infix::Bin(BinOp::And, 5, 6),
        Tok::OrOr => Infix::Bin(BinOp::Or, 3, 4),
        Tok::Ident(s) if s == "and" => Infix::Bin(BinOp::And, 5, 6),
        Tok::Ident(s) if s == "or" => Infix::Bin(BinOp::Or, 3, 4),
        Tok::Ident(s) if s == "if" => Infix::Cond,
        _ => Infix::Cmp(cmp_of(tok)?),
    })
}

fn cmp_of(tok: &Tok) -> Option<BinOp> {
    Some(match tok {
        Tok::Lt => BinOp::Lt,
        Tok::Le => BinOp::Le,
        Tok::Gt => BinOp::Gt,
        Tok::Ge => BinOp::Ge,
        Tok::EqEq => BinOp::Eq,
        Tok::Ne => BinOp::Ne,
        _ => return None,
    })
}

const CMP_BP: (u8, u8) = (9, 10);
const COND_BP: u8 = 1;
const NOT_BP: u8 = 7;
const NEG_BP: u8 = 15;

impl Parser<'_> {
    fn peek(&self) -> Option<&Token> {
        self.tokens.get(self.pos)
    }

    fn next(&mut self) -> Option<Token> {
        let t = self.tokens.get(self.pos).cloned();
        self.pos += 1;
        t
    }

    fn end_span(&self) -> Span {
        Span::new(self.end, self.end)
    }

    fn count(&mut self, n: usize, span: Span) -> PResult<()> {
        self.nodes += n;
        if self.nodes > MAX_NODES {
            Err((K::TooManyNodes, span))
        } else {
            Ok(())
        }
    }

    /// Parses an expression whose operators all have a left binding power ≥ `min_bp`.
    fn expr_bp(&mut self, min_bp: u8) -> PResult<Expr> {
        self.depth += 1;
        if self.depth > MAX_DEPTH {
            let span = self.peek().map_or(self.end_span(), |t| t.span);
            return Err((K::TooDeep, span));
        }
        let r = self.expr_bp_inner(min_bp);
        self.depth -= 1;
        r
    }

    fn expr_bp_inner(&mut self, min_bp: u8) -> PResult<Expr> {
        let mut lhs = self.prefix(min_bp)?;
        while let Some(t) = self.peek() {
            let span = t.span;
            let Some(op) = infix_of(&t.tok) else { break };
            match op {
                Infix::Bin(op, l, r) => {
                    if l < min_bp {
                        break;
                    }
                    self.pos += 1;
                    let rhs = self.expr_bp(r)?;
                    self.count(1, span)?;
                    lhs = Expr::Binary(op, Box::new(lhs), Box::new(rhs));
                }
                Infix::Cmp(op) => {
                    if CMP_BP.0 < min_bp {
                        break;
                    }
                    self.pos += 1;
                    let mut rhs = self.expr_bp(CMP_BP.1)?;
                    self.count(1, span)?;
                    lhs = Expr::Binary(op, Box::new(lhs), Box::new(rhs.clone()));
                    // Python's chain: `a < b <= c` means `a < b and b <= c`.
                    while let Some(op2) = self.peek().and_then(|t| cmp_of(&t.tok)) {
                        let span2 = self.tokens[self.pos].span;
                        self.pos += 1;
                        let rhs2 = self.expr_bp(CMP_BP.1)?;
                        self.count(2 + node_count(&rhs), span2)?;
                        let link = Expr::Binary(op2, Box::new(rhs), Box::new(rhs2.clone()));
                        lhs = Expr::Binary(BinOp::And, Box::new(lhs), Box::new(link));
                        rhs = rhs2;
                    }
                }
                Infix::Cond => {
                    if COND_BP < min_bp {
                        break;
                    }
                    self.pos += 1;
                    let cond = self.expr_bp(COND_BP + 1)?;
                    match self.next() {
                        Some(Token {
                            tok: Tok::Ident(s), ..
                        }) if s == "else" => {}
                        Some(t) => {
                            return Err((
                                K::UnexpectedToken {
                                    found: t.tok.text(),
                                    expected: "`else` (a if c else b)",
                                },
                                t.span,
                            ))
                        }
                        None => {
                            return Err((
                                K::UnexpectedEnd {
                                    expected: "`else` (a if c else b)",
                                },
                                self.end_span(),
                            ))
                        }
                    }
                    let other = self.expr_bp(COND_BP)?;
                    self.count(1, span)?;
                    lhs = Expr::Cond(Box::new(cond), Box::new(lhs), Box::new(other));
                }
            }
        }
        Ok(lhs)
    }

    /// A number, a name, a call, a parenthesised expression or a prefix operator.
    fn prefix(&mut self, min_bp: u8) -> PResult<Expr> {
        let Some(t) = self.next() else {
            return Err((
                K::UnexpectedEnd {
                    expected: "a number, a name or `(`",
                },
                self.end_span(),
            ));
        };
        // Parentheses and a unary plus make no node; everything else makes one.
        if !matches!(t.tok, Tok::LParen | Tok::Plus) {
            self.count(1, t.span)?;
        }
        match t.tok {
            Tok::Num(x) => Ok(Expr::Num(x)),
            Tok::Minus => Ok(Expr::Unary(UnOp::Neg, Box::new(self.expr_bp(NEG_BP)?))),
            Tok::Plus => self.expr_bp(NEG_BP),
            Tok::Bang => self.not(min_bp, t),
            Tok::LParen => {
                self.open_parens += 1;
                let inner = self.expr_bp(0)?;
                self.open_parens -= 1;
                match self.next() {
                    Some(Token {
                        tok: Tok::RParen, ..
                    }) => Ok(inner),
                    Some(u) => Err((
                        K::UnexpectedToken {
                            found: u.tok.text(),
                            expected: "`)` or an operator",
                        },
                        u.span,
                    )),
                    None => Err((K::UnclosedParen, t.span)),
                }
            }
            Tok::Ident(name) => self.name(name, t.span, min_bp),
            Tok::RParen if self.open_parens == 0 => Err((K::UnopenedParen, t.span)),
            other => Err((
                K::UnexpectedToken {
                    found: other.text(),
                    expected: "a number, a name or `(`",
                },
                t.span,
            )),
        }
    }

    fn not(&mut self, min_bp: u8, t: Token) -> PResult<Expr> {
        if min_bp > NOT_BP {
            // As in Python, `1 + not x` is not allowed: it would silently swallow
            // everything to its right.
            return Err((
                K::UnexpectedToken {
                    found: t.tok.text(),
                    expected: "an operand (put `not ...` in parentheses)",
                },
                t.span,
            ));
        }
        Ok(Expr::Unary(UnOp::Not, Box::new(self.expr_bp(NOT_BP)?)))
    }
}

fn node_count(e: &Expr) -> usize {
    1 + match e {
        Expr::Num(_) | Expr::Var(_) | Expr::Const(..) => 0,
        Expr::Unary(_, a) => node_count(a),
        Expr::Binary(_, a, b) => node_count(a) + node_count(b),
        Expr::Cond(c, a, b) => node_count(c) + node_count(a) + node_count(b),
        Expr::Call(_, args) => args.iter().map(node_count).sum(),
    }
}
