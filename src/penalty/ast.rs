//! The syntax tree of a formula, its two printed forms (an S-expression for tests, a
//! fully parenthesised formula that parses back to the same tree), and the reference
//! tree-walking evaluator that the compiled [`super::Program`] must agree with bit for bit.
//!
//! The scalar semantics live here, in [`apply_unary`] and [`apply_binary`], and are shared
//! by the tree walker, the constant folder and the compiled program, so that the three
//! cannot drift apart. NaN is sticky: every operator and function returns NaN when an
//! operand it uses is NaN (including comparisons, `min`/`max` and the logical operators), so
//! a formula that is undefined somewhere shows up as NaN in verification instead of being
//! silently turned into 0 or 1. The exceptions are the untaken branch of a conditional and
//! the side of `and`/`or` that Python would not evaluate.

use std::fmt;

/// Prefix operators and one-argument functions.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UnOp {
    Neg,
    Not,
    Abs,
    Exp,
    Ln,
    Log10,
    Sqrt,
}

/// Infix operators and two-argument functions (`min`, `max`, `pow` fold into these).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BinOp {
    Add,
    Sub,
    Mul,
    Div,
    Pow,
    Lt,
    Le,
    Gt,
    Ge,
    Eq,
    Ne,
    And,
    Or,
    Min,
    Max,
}

/// Functions that take a list of arguments in the source.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Func {
    Abs,
    Min,
    Max,
    Exp,
    Ln,
    /// `log(x)` is the natural logarithm (as in Python's `math.log`); `log(x, b)` is base `b`.
    Log,
    Log10,
    Sqrt,
    Pow,
    Clamp,
}

impl Func {
    pub const ALL: [Func; 10] = [
        Func::Abs,
        Func::Min,
        Func::Max,
        Func::Exp,
        Func::Ln,
        Func::Log,
        Func::Log10,
        Func::Sqrt,
        Func::Pow,
        Func::Clamp,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Func::Abs => "abs",
            Func::Min => "min",
            Func::Max => "max",
            Func::Exp => "exp",
            Func::Ln => "ln",
            Func::Log => "log",
            Func::Log10 => "log10",
            Func::Sqrt => "sqrt",
            Func::Pow => "pow",
            Func::Clamp => "clamp",
        }
    }

    pub fn from_name(name: &str) -> Option<Func> {
        Func::ALL.into_iter().find(|f| f.name() == name)
    }

    /// Allowed argument counts, as (minimum, maximum, wording for an error).
    pub fn arity(self) -> (usize, usize, &'static str) {
        match self {
            Func::Abs | Func::Exp | Func::Ln | Func::Log10 | Func::Sqrt => (1, 1, "1 argument"),
            Func::Log => (1, 2, "1 or 2 arguments (x, or x and a base)"),
            Func::Pow => (2, 2, "2 arguments (base, exponent)"),
            Func::Clamp => (3, 3, "3 arguments (x, lo, hi)"),
            Func::Min | Func::Max => (2, usize::MAX, "2 or more arguments"),
        }
    }
}

/// A formula's syntax tree. Names are resolved while parsing: the variable is [`Expr::Var`]
/// and a named constant keeps its name (for printing) and its value.
#[derive(Clone, Debug, PartialEq)]
pub enum Expr {
    Num(f64),
    Var(&'static str),
    Const(String, f64),
    Unary(UnOp, Box<Expr>),
    Binary(BinOp, Box<Expr>, Box<Expr>),
    Call(Func, Vec<Expr>),
    /// `if(c, a, b)` and `a if c else b`: `a` where `c` is true (non-zero), else `b`.
    Cond(Box<Expr>, Box<Expr>, Box<Expr>),
}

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

    /// The formula fully parenthesised, in the language itself (parses back to `self`).
    pub fn to_formula(&self) -> String {
        let mut s = String::new();
        self.write_formula(&mut s);
        s
    }

    fn write_formula(&self, s: &mut String) {
        match self {
            Expr::Num(c) => s.push_str(&format!("{c:?}")),
            Expr::Var(name) => s.push_str(name),
            Expr::Const(name, _) => s.push_str(name),
            Expr::Unary(op, a) => {
                s.push_str(match op {
                    UnOp::Neg => "(-",
                    UnOp::Not => "(not ",
                    UnOp::Abs => "abs(",
                    UnOp::Exp => "exp(",
                    UnOp::Ln => "ln(",
                    UnOp::Log10 => "log10(",
                    UnOp::Sqrt => "sqrt(",
                });
                a.write_formula(s);
                s.push(')');
            }
            Expr::Binary(op, a, b) => {
                if matches!(op, BinOp::Min | BinOp::Max) {
                    s.push_str(if *op == BinOp::Min { "min(" } else { "max(" });
                    a.write_formula(s);
                    s.push_str(", ");
                    b.write_formula(s);
                    s.push(')');
                    return;
                }
                s.push('(');
                a.write_formula(s);
                s.push_str(match op {
                    BinOp::Add => " + ",
                    BinOp::Sub => " - ",
                    BinOp::Mul => " * ",
                    BinOp::Div => " / ",
                    BinOp::Pow => " ** ",
                    BinOp::Lt => " < ",
                    BinOp::Le => " <= ",
                    BinOp::Gt => " > ",
                    BinOp::Ge => " >= ",
                    BinOp::Eq => " == ",
                    BinOp::Ne => " != ",
                    BinOp::And => " and ",
                    BinOp::Or => " or ",
                    BinOp::Min | BinOp::Max => unreachable!("handled above"),
                });
                b.write_formula(s);
                s.push(')');
            }
            Expr::Call(f, args) => {
                s.push_str(f.name());
                s.push('(');
                for (i, a) in args.iter().enumerate() {
                    if i > 0 {
                        s.push_str(", ");
                    }
                    a.write_formula(s);
                }
                s.push(')');
            }
            Expr::Cond(c, a, b) => {
                s.push_str("if(");
                c.write_formula(s);
                s.push_str(", ");
                a.write_formula(s);
                s.push_str(", ");
                b.write_formula(s);
                s.push(')');
            }
        }
    }

    /// Whether the variable occurs in the tree.
    pub fn uses_var(&self) -> bool {
        match self {
            Expr::Num(_) | Expr::Const(..) => false,
            Expr::Var(_) => true,
            Expr::Unary(_, a) => a.uses_var(),
            Expr::Binary(_, a, b) => a.uses_var() || b.uses_var(),
            Expr::Cond(c, a, b) => c.uses_var() || a.uses_var() || b.uses_var(),
            Expr::Call(_, args) => args.iter().any(Expr::uses_var),
        }
    }
}

fn bin_symbol(op: BinOp) -> &'static str {
    match op {
        BinOp::Add => "+",
        BinOp::Sub => "-",
        BinOp::Mul => "*",
        BinOp::Div => "/",
        BinOp::Pow => "**",
        BinOp::Lt => "<",
        BinOp::Le => "<=",
        BinOp::Gt => ">",
        BinOp::Ge => ">=",
        BinOp::Eq => "==",
        BinOp::Ne => "!=",
        BinOp::And => "and",
        BinOp::Or => "or",
        BinOp::Min => "min",
        BinOp::Max => "max",
    }
}

/// The S-expression form: `(+ 1 (* 2 v))`, `(- v)` for negation, `(if c a b)`.
impl fmt::Display for Expr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Expr::Num(c) => write!(f, "{c}"),
            Expr::Var(name) => f.write_str(name),
            Expr::Const(name, _) => f.write_str(name),
            Expr::Unary(op, a) => {
                let name = match op {
                    UnOp::Neg => "-",
                    UnOp::Not => "not",
                    UnOp::Abs => "abs",
                    UnOp::Exp => "exp",
                    UnOp::Ln => "ln",
                    UnOp::Log10 => "log10",
                    UnOp::Sqrt => "sqrt",
                };
                write!(f, "({name} {a})")
            }
            Expr::Binary(op, a, b) => write!(f, "({} {a} {b})", bin_symbol(*op)),
            Expr::Call(func, args) => {
                write!(f, "({}", func.name())?;
                for a in args {
                    write!(f, " {a}")?;
                }
                f.write_str(")")
            }
            Expr::Cond(c, a, b) => write!(f, "(if {c} {a} {b})"),
        }
    }
}
