//! The scalar semantics of the language, and the reference tree-walking evaluator that the
//! compiled [`super::Program`] must agree with bit for bit.
//!
//! [`apply_unary`], [`apply_binary`] and [`select`] are shared by the tree walker, the
//! constant folder and the compiled program, so that the three cannot drift apart. NaN is
//! sticky: every operator and function returns NaN when an operand it uses is NaN
//! (including comparisons, `min`/`max` and the logical operators), so a formula that is
//! undefined somewhere shows up as NaN in verification instead of being silently turned
//! into 0 or 1. The exceptions are the untaken branch of a conditional and the side of
//! `and`/`or` that Python would not evaluate.

use super::ast::{BinOp, Expr, Func, UnOp};

/// NaN-sticky truth value: 1.0, 0.0 or NaN.
fn truth(x: f64) -> f64 {
    if x.is_nan() {
        f64::NAN
    } else if x != 0.0 {
        1.0
    } else {
        0.0
    }
}

fn cmp(a: f64, b: f64, r: bool) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else if r {
        1.0
    } else {
        0.0
    }
}

/// `a ** b`; small integer powers by multiplication (exact and fast, and used identically
/// by every evaluator).
pub fn pow(a: f64, b: f64) -> f64 {
    if b == 2.0 {
        a * a
    } else if b == 3.0 {
        a * a * a
    } else if b == 1.0 {
        a
    } else {
        a.powf(b)
    }
}

#[inline(always)]
pub fn apply_unary(op: UnOp, a: f64) -> f64 {
    match op {
        UnOp::Neg => -a,
        UnOp::Not => {
            if a.is_nan() {
                f64::NAN
            } else if a == 0.0 {
                1.0
            } else {
                0.0
            }
        }
        UnOp::Abs => a.abs(),
        UnOp::Exp => a.exp(),
        UnOp::Ln => a.ln(),
        UnOp::Log10 => a.log10(),
        UnOp::Sqrt => a.sqrt(),
    }
}

#[inline(always)]
pub fn apply_binary(op: BinOp, a: f64, b: f64) -> f64 {
    match op {
        BinOp::Add => a + b,
        BinOp::Sub => a - b,
        BinOp::Mul => a * b,
        BinOp::Div => a / b,
        BinOp::Pow => pow(a, b),
        BinOp::Lt => cmp(a, b, a < b),
        BinOp::Le => cmp(a, b, a <= b),
        BinOp::Gt => cmp(a, b, a > b),
        BinOp::Ge => cmp(a, b, a >= b),
        BinOp::Eq => cmp(a, b, a == b),
        BinOp::Ne => cmp(a, b, a != b),
        // Python evaluates the right side only when the left does not decide.
        BinOp::And => {
            if a == 0.0 {
                0.0
            } else if a.is_nan() {
                f64::NAN
            } else {
                truth(b)
            }
        }
        BinOp::Or => {
            if a.is_nan() {
                f64::NAN
            } else if a != 0.0 {
                1.0
            } else {
                truth(b)
            }
        }
        BinOp::Min => {
            if a.is_nan() || b.is_nan() {
                f64::NAN
            } else {
                a.min(b)
            }
        }
        BinOp::Max => {
            if a.is_nan() || b.is_nan() {
                f64::NAN
            } else {
                a.max(b)
            }
        }
    }
}

/// `if c then a else b`, with a NaN condition giving NaN.
#[inline(always)]
pub fn select(c: f64, a: f64, b: f64) -> f64 {
    if c.is_nan() {
        f64::NAN
    } else if c != 0.0 {
        a
    } else {
        b
    }
}

impl Expr {
    /// The reference evaluator: a direct walk of the tree at input `x`.
    pub fn eval(&self, x: f64) -> f64 {
        match self {
            Expr::Num(c) | Expr::Const(_, c) => *c,
            Expr::Var(_) => x,
            Expr::Unary(op, a) => apply_unary(*op, a.eval(x)),
            Expr::Binary(op, a, b) => apply_binary(*op, a.eval(x), b.eval(x)),
            Expr::Cond(c, a, b) => select(c.eval(x), a.eval(x), b.eval(x)),
            Expr::Call(f, args) => {
                let v = |i: usize| args[i].eval(x);
                match f {
                    Func::Abs => apply_unary(UnOp::Abs, v(0)),
                    Func::Exp => apply_unary(UnOp::Exp, v(0)),
                    Func::Ln => apply_unary(UnOp::Ln, v(0)),
                    Func::Log10 => apply_unary(UnOp::Log10, v(0)),
                    Func::Sqrt => apply_unary(UnOp::Sqrt, v(0)),
                    Func::Log if args.len() == 1 => apply_unary(UnOp::Ln, v(0)),
                    Func::Log => apply_binary(
                        BinOp::Div,
                        apply_unary(UnOp::Ln, v(0)),
                        apply_unary(UnOp::Ln, v(1)),
                    ),
                    Func::Pow => apply_binary(BinOp::Pow, v(0), v(1)),
                    Func::Clamp => {
                        apply_binary(BinOp::Min, apply_binary(BinOp::Max, v(0), v(1)), v(2))
                    }
                    Func::Min | Func::Max => {
                        let op = if *f == Func::Min {
                            BinOp::Min
                        } else {
                            BinOp::Max
                        };
                        args[1..]
                            .iter()
                            .fold(v(0), |acc, a| apply_binary(op, acc, a.eval(x)))
                    }
                }
            }
        }
    }
}
