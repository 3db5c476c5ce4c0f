//! The backward arm of every op: `ḡ_in += J_opᵀ ḡ_out` (derivatives tabled in `ops.rs`).
//!
//! The first contribution to a gradient buffer assigns, later ones add, so no buffer is
//! zero-filled before a backward pass.

use super::matrix::{gemm, Matrix};
use super::tape::{value_of, Op, Var};
use super::ParamStore;

fn sigmoid(x: f32) -> f32 {
    if x >= 0.0 {
        1.0 / (1.0 + (-x).exp())
    } else {
        let e = x.exp();
        e / (1.0 + e)
    }
}

/// What one backward step sees: everything below node `node`.
pub(crate) struct BackCtx<'x> {
    pub ops: &'x [Op],
    pub values: &'x [Matrix],
    pub store: &'x ParamStore,
    pub needs_grad: &'x [bool],
    pub grads: &'x mut [Matrix],
    pub grad_set: &'x mut [bool],
    pub node: usize,
    pub scratch: &'x mut Matrix,
}

/// The gradient buffer of input `v`, shaped, and whether it is fresh (then the caller
/// must assign every element instead of adding).
fn slot<'g>(
    grads: &'g mut [Matrix],
    set: &mut [bool],
    shape: (usize, usize),
    v: Var,
) -> (&'g mut Matrix, bool) {
    let k = v.index();
    let fresh = !set[k];
    if fresh {
        grads[k].resize(shape.0, shape.1);
        set[k] = true;
    }
    (&mut grads[k], fresh)
}

fn write(dst: &mut [f32], fresh: bool, src: impl Iterator<Item = f32>) {
    if fresh {
        dst.iter_mut().zip(src).for_each(|(d, s)| *d = s);
    } else {
        dst.iter_mut().zip(src).for_each(|(d, s)| *d += s);
    }
}

/// Column sums of `g` into `db` (the bias gradient).
fn col_sums(db: &mut Matrix, fresh: bool, g: &Matrix) {
    if fresh {
        db.fill(0.0);
    }
    let d = db.as_mut_slice();
    for i in 0..g.rows() {
        d.iter_mut().zip(g.row(i)).for_each(|(a, &b)| *a += b);
    }
}

/// `∂x = ḡ Wᵀ`, `∂W = xᵀ ḡ`, `∂b = 1ᵀ ḡ` of `x W + 1 b`.
#[allow(clippy::too_many_arguments)]
fn linear_back(
    grads: &mut [Matrix],
    grad_set: &mut [bool],
    needs_grad: &[bool],
    [x, w, b]: [Var; 3],
    xv: &Matrix,
    wv: &Matrix,
    b_shape: (usize, usize),
    g: &Matrix,
) {
    if needs_grad[w.index()] {
        let (gw, fresh) = slot(grads, grad_set, wv.shape(), w);
        gemm(gw, !fresh, xv, true, g, false, 1.0);
    }
    if needs_grad[b.index()] {
        let (gb, fresh) = slot(grads, grad_set, b_shape, b);
        col_sums(gb, fresh, g);
    }
    if needs_grad[x.index()] {
        let (gx, fresh) = slot(grads, grad_set, xv.shape(), x);
        gemm(gx, !fresh, g, false, wv, true, 1.0);
    }
}

/// Accumulate the gradients of node `ctx.node`'s inputs from its gradient `g`.
pub(crate) fn backward_op(ctx: BackCtx<'_>, g: &Matrix) {
    let BackCtx {
        ops,
        values,
        store,
        needs_grad,
        grads,
        grad_set,
        node,
        scratch,
    } = ctx;
    let val = |v: Var| value_of(ops, values, store, v.index());
    let wants = |v: Var| needs_grad[v.index()];
    let gs = g.as_slice();
    // Element-wise ops with one input: ∂x = ḡ ⊙ f'(x, y). A macro, not a closure, so
    // that each derivative is inlined into its own loop.
    macro_rules! unary {
        ($x:expr, |$xi:pat_param, $yi:pat_param| $d:expr) => {{
            let x: Var = $x;
            if wants(x) {
                let (xs, ys) = (val(x).as_slice(), values[node].as_slice());
                let (gx, fresh) = slot(grads, grad_set, val(x).shape(), x);
                let src = gs.iter().zip(xs).zip(ys).map(|((&gi, &$xi), &$yi)| gi * $d);
                write(gx.as_mut_slice(), fresh, src);
            }
        }};
    }
    match ops[node] {
        Op::Input | Op::Param(_) => {}
        Op::Relu(x) => unary!(x, |_, y| if y > 0.0 { 1.0 } else { 0.0 }),
        Op::Tanh(x) => unary!(x, |_, y| 1.0 - y * y),
        Op::Exp(x) => unary!(x, |_, y| y),
        Op::Log(x) => unary!(x, |x, _| 1.0 / x),
        Op::Softplus(x) => unary!(x, |x, _| sigmoid(x)),
        Op::Clamp(x, lo, hi) => unary!(x, |x, _| if (lo..=hi).contains(&x) { 1.0 } else { 0.0 }),
        Op::Square(x) => unary!(x, |x, _| 2.0 * x),
        Op::Scale(x, c) => unary!(x, |_, _| c),
        Op::AddScalar(x) => unary!(x, |_, _| 1.0),
        Op::MatMul(a, b) => {
            if wants(a) {
                let (ga, fresh) = slot(grads, grad_set, val(a).shape(), a);
                gemm(ga, !fresh, g, false, val(b), true, 1.0);
            }
            if wants(b) {
                let (gb, fresh) = slot(grads, grad_set, val(b).shape(), b);
                gemm(gb, !fresh, val(a), true, g, false, 1.0);
            }
        }
        Op::Linear(x, w, b) | Op::LinearRelu(x, w, b) => {
            // A fused ReLU first: ḡ_z = ḡ ⊙ [y > 0], into the tape's scratch.
            let g_lin = if matches!(ops[node], Op::LinearRelu(..)) {
                scratch.resize(g.rows(), g.cols());
                let ys = values[node].as_slice();
                for ((z, &gi), &yi) in scratch.as_mut_slice().iter_mut().zip(gs).zip(ys) {
                    *z = if yi > 0.0 { gi } else { 0.0 };
                }
                &*scratch
            } else {
                g
            };
            let (xv, wv) = (val(x), val(w));
            linear_back(
                grads,
                grad_set,
                needs_grad,
                [x, w, b],
                xv,
                wv,
                val(b).shape(),
                g_lin,
            );
        }
        Op::AddBias(x, b) => {
            if wants(x) {
                let (gx, fresh) = slot(grads, grad_set, val(x).shape(), x);
                write(gx.as_mut_slice(), fresh, gs.iter().copied());
            }
            if wants(b) {
                let (gb, fresh) = slot(grads, grad_set, val(b).shape(), b);
                col_sums(gb, fresh, g);
            }
        }
        Op::Add(a, b) | Op::Sub(a, b) => {
            let sign = if matches!(ops[node], Op::Sub(..)) {
                -1.0
            } else {
                1.0
            };
            if wants(a) {
                let (ga, fresh) = slot(grads, grad_set, g.shape(), a);
                write(ga.as_mut_slice(), fresh, gs.iter().copied());
            }
            if wants(b) {
                let (gb, fresh) = slot(grads, grad_set, g.shape(), b);
                write(gb.as_mut_slice(), fresh, gs.iter().map(|&x| sign * x));
            }
        }
        Op::Mul(a, b) => {
            if wants(a) {
                let bs = val(b).as_slice();
                let (ga, fresh) = slot(grads, grad_set, g.shape(), a);
                write(
                    ga.as_mut_slice(),
                    fresh,
                    gs.iter().zip(bs).map(|(&x, &y)| x * y),
                );
            }
            if wants(b) {
                let as_ = val(a).as_slice();
                let (gb, fresh) = slot(grads, grad_set, g.shape(), b);
                write(
                    gb.as_mut_slice(),
                    fresh,
                    gs.iter().zip(as_).map(|(&x, &y)| x * y),
                );
            }
        }
        Op::Min(a, b) => {
            let (xa, xb) = (val(a).as_slice(), val(b).as_slice());
            if wants(a) {
                let (ga, fresh) = slot(grads, grad_set, g.shape(), a);
                let src = gs
                    .iter()
                    .zip(xa.iter().zip(xb))
                    .map(|(&x, (p, q))| if p <= q { x } else { 0.0 });
                write(ga.as_mut_slice(), fresh, src);
            }
            if wants(b) {
                let (gb, fresh) = slot(grads, grad_set, g.shape(), b);
                let src = gs
                    .iter()
                    .zip(xa.iter().zip(xb))
                    .map(|(&x, (p, q))| if q < p { x } else { 0.0 });
                write(gb.as_mut_slice(), fresh, src);
            }
        }
        Op::MulScalarVar(x, s) => {
            let k = val(s).as_slice()[0];
            if wants(x) {
                let (gx, fresh) = slot(grads, grad_set, g.shape(), x);
                write(gx.as_mut_slice(), fresh, gs.iter().map(|&p| p * k));
            }
            if wants(s) {
                let d: f64 = gs
                    .iter()
                    .zip(val(x).as_slice())
                    .map(|(&p, &q)| p as f64 * q as f64)
                    .sum();
                let (gsd, fresh) = slot(grads, grad_set, (1, 1), s);
                write(gsd.as_mut_slice(), fresh, std::iter::once(d as f32));
            }
        }
        Op::ConcatCols(a, b) => {
            let ca = val(a).cols();
            for (v, lo) in [(a, 0), (b, ca)] {
                if wants(v) {
                    let shape = val(v).shape();
                    let (gv, fresh) = slot(grads, grad_set, shape, v);
                    for i in 0..g.rows() {
                        write(
                            gv.row_mut(i),
                            fresh,
                            g.row(i)[lo..lo + shape.1].iter().copied(),
                        );
                    }
                }
            }
        }
        Op::SliceCols(x, start) => {
            if wants(x) {
                let (gx, fresh) = slot(grads, grad_set, val(x).shape(), x);
                if fresh {
                    gx.fill(0.0);
                }
                let w = g.cols();
                for i in 0..g.rows() {
                    write(
                        &mut gx.row_mut(i)[start..start + w],
                        false,
                        g.row(i).iter().copied(),
                    );
                }
            }
        }
        Op::Sum(x) | Op::Mean(x) => {
            if wants(x) {
                let n = val(x).len();
                let k = if matches!(ops[node], Op::Mean(_)) {
                    gs[0] / n as f32
                } else {
                    gs[0]
                };
                let (gx, fresh) = slot(grads, grad_set, val(x).shape(), x);
                write(gx.as_mut_slice(), fresh, std::iter::repeat_n(k, n));
            }
        }
        Op::RowSum(x) => {
            if wants(x) {
                let (gx, fresh) = slot(grads, grad_set, val(x).shape(), x);
                for (i, &gi) in gs.iter().enumerate() {
                    let row = gx.row_mut(i);
                    let n = row.len();
                    write(row, fresh, std::iter::repeat_n(gi, n));
                }
            }
        }
    }
}
