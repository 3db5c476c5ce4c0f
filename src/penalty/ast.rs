//! The syntax tree of a formula and its two printed forms: an S-expression for tests, and a
//! fully parenthesised formula that parses back to the same tree. The evaluation of a tree
//! is in [`super::eval`].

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

impl Expr {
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
