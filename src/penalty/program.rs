//! A formula compiled to a flat stack program, and its evaluator.
//!
//! Compilation walks the tree once: constant subtrees are folded (with the same scalar
//! functions the tree walker uses, so folding never changes a result), a constant operand
//! becomes an immediate of its operator, fused with the variable when that is the other
//! operand (`v - 0.95` is one instruction), `x ** 2` and
//! `x ** 3` become multiplications, and n-ary `min`/`max` become chains of binary ones so
//! that the stack stays shallow. The maximum stack depth is known after compilation.
//!
//! Evaluation allocates nothing: the stack is a fixed array on the machine stack, sized by
//! a const parameter chosen from the program's depth. [`Program::sum`] runs the program on
//! blocks of [`LANES`] inputs at once (every instruction loops over the lanes), which spreads
//! the cost of decoding an instruction over the block and lets the arithmetic vectorise.
//! A conditional `if(c, a, b)` selects per lane; a branch that no lane of the block takes is
//! skipped (a placeholder stands in for it and is never selected), and a branch that some
//! lanes take is evaluated for all of them and its value discarded where it is not taken,
//! NaN included. For a single input this is ordinary short-circuit evaluation.

use super::ast::{BinOp, Expr, Func, UnOp};
use super::error::{FormulaError, FormulaErrorKind, Span};
use super::eval::{apply_binary, apply_unary};
use super::{parser, Limits, PenaltyKind};

mod run;
use run::{eval_one, flatten, sum_blocks, Flat};

/// The largest stack a program may need (beyond the formula limits in practice).
pub const MAX_STACK: usize = 256;
/// Inputs evaluated together by [`Program::sum`].
pub const LANES: usize = 32;

#[derive(Clone, Copy, Debug)]
enum Op {
    Var,
    Const(f64),
    Un(UnOp),
    /// `a op b` with `a` below `b` on the stack.
    Bin(BinOp),
    /// `top op c`.
    BinC(BinOp, f64),
    /// `c op top`.
    CBin(BinOp, f64),
    /// Push `x op c`, and push `c op x` (the variable fused with its operator).
    VarBinC(BinOp, f64),
    VarCBin(BinOp, f64),
    /// `top * top` (`x ** 2`), `top * top * top` (`x ** 3`), as [`super::eval::pow`] does.
    Square,
    Cube,
    /// `c a b` → `select(c, a, b)`.
    Select,
    /// Before the code of `a` in `if(c, a, b)`, with `c` on top: when no lane takes `a`
    /// (every `c` is 0), push a placeholder and skip the next `n` instructions.
    SkipThen(usize),
    /// Before the code of `b`, with `c` under `a`: when no lane takes `b` (no `c` is 0),
    /// push a placeholder and skip. A placeholder is never selected.
    SkipElse(usize),
}

impl PartialEq for Op {
    /// Constants compare by bits, so that programs with the same code are equal even when
    /// a folded constant is NaN.
    fn eq(&self, other: &Self) -> bool {
        use Op::*;
        match (self, other) {
            (Const(a), Const(b)) => a.to_bits() == b.to_bits(),
            (BinC(o, a), BinC(p, b))
            | (CBin(o, a), CBin(p, b))
            | (VarBinC(o, a), VarBinC(p, b))
            | (VarCBin(o, a), VarCBin(p, b)) => o == p && a.to_bits() == b.to_bits(),
            (Un(a), Un(b)) => a == b,
            (Bin(a), Bin(b)) => a == b,
            (SkipThen(a), SkipThen(b)) | (SkipElse(a), SkipElse(b)) => a == b,
            (Var, Var) | (Square, Square) | (Cube, Cube) | (Select, Select) => true,
            _ => false,
        }
    }
}

/// A compiled penalty formula: `Clone + Send + Sync`; evaluation allocates nothing.
#[derive(Clone, Debug)]
pub struct Program {
    ops: Vec<Op>,
    /// `ops` as the evaluator runs them.
    code: Vec<Flat>,
    max_stack: usize,
    kind: PenaltyKind,
}

impl PartialEq for Program {
    fn eq(&self, other: &Self) -> bool {
        self.ops == other.ops && self.kind == other.kind
    }
}

impl Program {
    /// Parses and compiles `formula` as a penalty of `kind` (variable `v` in pu for
    /// voltage, `s` in MVA for branch power), with the constants of `limits`.
    pub fn compile(
        formula: &str,
        kind: PenaltyKind,
        limits: &Limits,
    ) -> Result<Program, super::PenaltyError> {
        let expr = parser::parse(formula, kind, limits)?;
        Ok(Program::from_expr(&expr, kind, formula)?)
    }

    /// Compiles a parsed tree (`formula` is its text, for the error message).
    pub fn from_expr(
        expr: &Expr,
        kind: PenaltyKind,
        formula: &str,
    ) -> Result<Program, FormulaError> {
        let mut c = Compiler {
            ops: Vec::new(),
            sp: 0,
            max_sp: 0,
        };
        if let Some(x) = c.emit(expr) {
            c.push(Op::Const(x));
        }
        if c.max_sp > MAX_STACK {
            return Err(FormulaError {
                penalty: kind,
                kind: FormulaErrorKind::TooComplex { stack: c.max_sp },
                formula: formula.to_string(),
                span: Span::new(0, formula.len()),
            });
        }
        Ok(Program {
            code: c.ops.iter().map(flatten).collect(),
            ops: c.ops,
            max_stack: c.max_sp,
            kind,
        })
    }

    pub fn kind(&self) -> PenaltyKind {
        self.kind
    }

    /// Number of instructions (after folding).
    pub fn len(&self) -> usize {
        self.ops.len()
    }

    pub fn is_empty(&self) -> bool {
        self.ops.is_empty()
    }

    /// The penalty at one input.
    pub fn eval(&self, x: f64) -> f64 {
        match self.max_stack {
            0..=8 => eval_one::<8>(&self.code, x),
            9..=32 => eval_one::<32>(&self.code, x),
            _ => eval_one::<MAX_STACK>(&self.code, x),
        }
    }

    /// `Σ eval(x)` over `xs`, added in the order of `xs` (bit-identical to a loop of
    /// [`Program::eval`] starting from 0.0).
    pub fn sum(&self, xs: &[f64]) -> f64 {
        match self.max_stack {
            0..=8 => sum_blocks::<8>(&self.code, xs),
            9..=32 => sum_blocks::<32>(&self.code, xs),
            _ => sum_blocks::<MAX_STACK>(&self.code, xs),
        }
    }
}

struct Compiler {
    ops: Vec<Op>,
    sp: usize,
    max_sp: usize,
}

impl Compiler {
    fn push(&mut self, op: Op) {
        match op {
            Op::Var | Op::Const(_) | Op::VarBinC(..) | Op::VarCBin(..) => self.sp += 1,
            Op::Bin(_) => self.sp -= 1,
            Op::Select => self.sp -= 2,
            _ => {}
        }
        self.max_sp = self.max_sp.max(self.sp);
        self.ops.push(op);
    }

    /// Puts a folded constant on the stack when the operator needs it there.
    fn materialise(&mut self, c: Option<f64>) {
        if let Some(x) = c {
            self.push(Op::Const(x));
        }
    }

    /// Emits code for `e` and returns `None`, or emits nothing and returns `Some(value)`
    /// when `e` is constant.
    fn emit(&mut self, e: &Expr) -> Option<f64> {
        match e {
            Expr::Num(c) | Expr::Const(_, c) => Some(*c),
            Expr::Var(_) => {
                self.push(Op::Var);
                None
            }
            Expr::Unary(op, a) => self.unary(*op, a),
            Expr::Binary(op, a, b) => {
                let ca = self.emit(a);
                self.binary(*op, ca, b)
            }
            Expr::Cond(c, a, b) => self.cond(c, a, b),
            Expr::Call(f, args) => match f {
                Func::Abs => self.unary(UnOp::Abs, &args[0]),
                Func::Exp => self.unary(UnOp::Exp, &args[0]),
                Func::Ln => self.unary(UnOp::Ln, &args[0]),
                Func::Log10 => self.unary(UnOp::Log10, &args[0]),
                Func::Sqrt => self.unary(UnOp::Sqrt, &args[0]),
                Func::Log if args.len() == 1 => self.unary(UnOp::Ln, &args[0]),
                Func::Log => {
                    let ln_x = self.unary(UnOp::Ln, &args[0]);
                    let ln_b = self.unary(UnOp::Ln, &args[1]);
                    self.combine(BinOp::Div, ln_x, ln_b)
                }
                Func::Pow => {
                    let ca = self.emit(&args[0]);
                    self.binary(BinOp::Pow, ca, &args[1])
                }
                Func::Clamp => {
                    let cx = self.emit(&args[0]);
                    let lo = self.binary(BinOp::Max, cx, &args[1]);
                    self.binary(BinOp::Min, lo, &args[2])
                }
                Func::Min | Func::Max => {
                    let op = if *f == Func::Min {
                        BinOp::Min
                    } else {
                        BinOp::Max
                    };
                    let mut acc = self.emit(&args[0]);
                    for a in &args[1..] {
                        acc = self.binary(op, acc, a);
                    }
                    acc
                }
            },
        }
    }

    fn unary(&mut self, op: UnOp, a: &Expr) -> Option<f64> {
        match self.emit(a) {
            Some(x) => Some(apply_unary(op, x)),
            None => {
                self.push(Op::Un(op));
                None
            }
        }
    }

    /// `lhs op b`, where `lhs` was already emitted (or folded into `ca`).
    fn binary(&mut self, op: BinOp, ca: Option<f64>, b: &Expr) -> Option<f64> {
        let cb = self.emit(b);
        self.combine(op, ca, cb)
    }

    /// Combines two emitted-or-folded operands (`a` emitted before `b`).
    fn combine(&mut self, op: BinOp, ca: Option<f64>, cb: Option<f64>) -> Option<f64> {
        match (ca, cb) {
            (Some(x), Some(y)) => return Some(apply_binary(op, x, y)),
            (None, Some(y)) if op == BinOp::Pow && y == 2.0 => self.push(Op::Square),
            (None, Some(y)) if op == BinOp::Pow && y == 3.0 => self.push(Op::Cube),
            (None, Some(y)) if self.ops.last() == Some(&Op::Var) => {
                self.ops.pop();
                self.sp -= 1;
                self.push(Op::VarBinC(op, y));
            }
            (Some(x), None) if self.ops.last() == Some(&Op::Var) => {
                self.ops.pop();
                self.sp -= 1;
                self.push(Op::VarCBin(op, x));
            }
            (None, Some(y)) => self.push(Op::BinC(op, y)),
            (Some(x), None) => self.push(Op::CBin(op, x)),
            (None, None) => self.push(Op::Bin(op)),
        }
        None
    }

    fn cond(&mut self, c: &Expr, a: &Expr, b: &Expr) -> Option<f64> {
        match self.emit(c) {
            // A constant condition keeps only the branch that is taken.
            Some(x) if x.is_nan() => Some(f64::NAN),
            Some(x) if x != 0.0 => self.emit(a),
            Some(_) => self.emit(b),
            None => {
                self.branch(a, Op::SkipThen);
                self.branch(b, Op::SkipElse);
                self.push(Op::Select);
                None
            }
        }
    }

    /// Emits one branch of a conditional, preceded by a skip over it when it is longer than
    /// the skip test is worth. The branch pushes one value whether it runs or is skipped.
    fn branch(&mut self, e: &Expr, skip: fn(usize) -> Op) {
        let at = self.ops.len();
        self.ops.push(skip(0));
        let c = self.emit(e);
        self.materialise(c);
        let n = self.ops.len() - at - 1;
        if n <= 2 {
            self.ops.remove(at);
        } else {
            self.ops[at] = skip(n);
        }
    }
}
