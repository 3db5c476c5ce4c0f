//! The evaluator of a compiled program: a stack machine whose every slot holds a block of
//! `L` lanes, so that one decoded instruction does `L` inputs' work. `L` = 1 for
//! [`super::Program::eval`], [`LANES`] for [`super::Program::sum`]. Nothing is allocated.
//!
//! The compiler's instructions ([`Op`]) carry their operator as a field; here each
//! (instruction form, operator) pair is its own opcode ([`Flat`]), so that decoding an
//! instruction is one jump, not two, and each lane loop is specialised to its operator.

use super::{Op, LANES};
use crate::penalty::ast::{BinOp, UnOp};
use crate::penalty::eval::{apply_binary, apply_unary, select};

pub(super) fn eval_one<const N: usize>(code: &[Flat], x: f64) -> f64 {
    let mut stack = [[0.0; 1]; N];
    run(code, &[x], &mut stack);
    stack[0][0]
}

pub(super) fn sum_blocks<const N: usize>(code: &[Flat], xs: &[f64]) -> f64 {
    let mut total = 0.0;
    // One stack for all blocks: zeroing it per block would cost as much as a short program.
    let mut stack = [[0.0; LANES]; N];
    let mut chunks = xs.chunks_exact(LANES);
    for chunk in chunks.by_ref() {
        let mut block = [0.0; LANES];
        block.copy_from_slice(chunk);
        run(code, &block, &mut stack);
        for r in stack[0] {
            total += r;
        }
    }
    let rest = chunks.remainder();
    if let Some(&first) = rest.first() {
        // Pad with a real input so that the unused lanes compute something ordinary.
        let mut block = [first; LANES];
        block[..rest.len()].copy_from_slice(rest);
        run(code, &block, &mut stack);
        for r in &stack[0][..rest.len()] {
            total += r;
        }
    }
    total
}

/// Generates [`Flat`], [`flatten`] and [`run`] from the lists of operators: for each binary
/// operator the names of its five forms (stack–stack, stack–immediate, immediate–stack,
/// variable–immediate, immediate–variable), for each unary operator its name.
macro_rules! flat_machine {
    ($($o:ident => $bin:ident $binc:ident $cbin:ident $vbinc:ident $vcbin:ident),* ;
     $($u:ident),*) => {
        /// An [`Op`] with its operator folded into the opcode.
        #[derive(Clone, Copy, Debug)]
        pub(super) enum Flat {
            Var,
            Const(f64),
            Square,
            Cube,
            Select,
            SkipThen(usize),
            SkipElse(usize),
            $($bin, $binc(f64), $cbin(f64), $vbinc(f64), $vcbin(f64),)*
            $($u,)*
        }

        pub(super) fn flatten(op: &Op) -> Flat {
            match *op {
                Op::Var => Flat::Var,
                Op::Const(c) => Flat::Const(c),
                Op::Square => Flat::Square,
                Op::Cube => Flat::Cube,
                Op::Select => Flat::Select,
                Op::SkipThen(n) => Flat::SkipThen(n),
                Op::SkipElse(n) => Flat::SkipElse(n),
                $(
                    Op::Bin(BinOp::$o) => Flat::$bin,
                    Op::BinC(BinOp::$o, c) => Flat::$binc(c),
                    Op::CBin(BinOp::$o, c) => Flat::$cbin(c),
                    Op::VarBinC(BinOp::$o, c) => Flat::$vbinc(c),
                    Op::VarCBin(BinOp::$o, c) => Flat::$vcbin(c),
                )*
                $(Op::Un(UnOp::$u) => Flat::$u,)*
            }
        }

        /// Runs `code` on `L` inputs at once with a stack of `N` slots (N ≥ the program's
        /// depth, which the compiler computed, so no index below is out of range). The
        /// result is left in `stack[0]`. Every instruction works in place on the stack.
        fn run<const L: usize, const N: usize>(code: &[Flat], x: &[f64; L], stack: &mut [[f64; L]; N]) {
            let mut sp = 0usize;
            let mut pc = 0usize;
            while let Some(op) = code.get(pc) {
                pc += 1;
                match *op {
                    Flat::Var => {
                        stack[sp] = *x;
                        sp += 1;
                    }
                    Flat::Const(c) => {
                        stack[sp] = [c; L];
                        sp += 1;
                    }
                    Flat::Square => stack[sp - 1].iter_mut().for_each(|a| *a = *a * *a),
                    Flat::Cube => stack[sp - 1].iter_mut().for_each(|a| *a = *a * *a * *a),
                    Flat::Select => {
                        let (lo, hi) = stack.split_at_mut(sp - 2);
                        let c = &mut lo[sp - 3];
                        for i in 0..L {
                            c[i] = select(c[i], hi[0][i], hi[1][i]);
                        }
                        sp -= 2;
                    }
                    // A skipped branch leaves a placeholder (whatever the slot held).
                    Flat::SkipThen(n) => {
                        if stack[sp - 1].iter().all(|&c| c == 0.0) {
                            sp += 1;
                            pc += n;
                        }
                    }
                    Flat::SkipElse(n) => {
                        if stack[sp - 2].iter().all(|&c| c != 0.0) {
                            sp += 1;
                            pc += n;
                        }
                    }
                    $(
                        Flat::$bin => {
                            let (lo, hi) = stack.split_at_mut(sp - 1);
                            let (a, b) = (&mut lo[sp - 2], &hi[0]);
                            for i in 0..L {
                                a[i] = apply_binary(BinOp::$o, a[i], b[i]);
                            }
                            sp -= 1;
                        }
                        Flat::$binc(c) => {
                            stack[sp - 1].iter_mut().for_each(|a| *a = apply_binary(BinOp::$o, *a, c))
                        }
                        Flat::$cbin(c) => {
                            stack[sp - 1].iter_mut().for_each(|a| *a = apply_binary(BinOp::$o, c, *a))
                        }
                        Flat::$vbinc(c) => {
                            let t = &mut stack[sp];
                            for i in 0..L {
                                t[i] = apply_binary(BinOp::$o, x[i], c);
                            }
                            sp += 1;
                        }
                        Flat::$vcbin(c) => {
                            let t = &mut stack[sp];
                            for i in 0..L {
                                t[i] = apply_binary(BinOp::$o, c, x[i]);
                            }
                            sp += 1;
                        }
                    )*
                    $(Flat::$u => stack[sp - 1].iter_mut().for_each(|a| *a = apply_unary(UnOp::$u, *a)),)*
                }
            }
        }
    };
}

flat_machine! {
    Add => Add AddC CAdd VAddC VCAdd,
    Sub => Sub SubC CSub VSubC VCSub,
    Mul => Mul MulC CMul VMulC VCMul,
    Div => Div DivC CDiv VDivC VCDiv,
    Pow => Pow PowC CPow VPowC VCPow,
    Lt => Lt LtC CLt VLtC VCLt,
    Le => Le LeC CLe VLeC VCLe,
    Gt => Gt GtC CGt VGtC VCGt,
    Ge => Ge GeC CGe VGeC VCGe,
    Eq => Eq EqC CEq VEqC VCEq,
    Ne => Ne NeC CNe VNeC VCNe,
    And => And AndC CAnd VAndC VCAnd,
    Or => Or OrC COr VOrC VCOr,
    Min => Min MinC CMin VMinC VCMin,
    Max => Max MaxC CMax VMaxC VCMax;
    Neg, Not, Abs, Exp, Ln, Log10, Sqrt
}
