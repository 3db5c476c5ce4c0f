//! The ops of a [`Graph`]: each method records a node and computes its value; the
//! backward arms are in `backward.rs`.
//!
//! Shapes are checked when recording: a mismatch is a programming error and panics with
//! the two shapes. The derivatives, with `ḡ` the incoming gradient and `y` the output:
//!
//! | op | y | ∂ to inputs |
//! | --- | --- | --- |
//! | matmul | `A B` | `ḡ Bᵀ`, `Aᵀ ḡ` |
//! | linear | `X W + 1 b` | `ḡ Wᵀ`, `Xᵀ ḡ`, `1ᵀ ḡ` |
//! | linear_relu | `relu(X W + 1 b)` | as linear, with `ḡ ⊙ [y > 0]` for `ḡ` |
//! | relu | `max(x, 0)` | `ḡ [y > 0]` |
//! | tanh | `tanh x` | `ḡ (1 − y²)` |
//! | exp, log | | `ḡ y`, `ḡ / x` |
//! | softplus | `max(x,0) + log1p(e^{−|x|})` (stable) | `ḡ σ(x)` |
//! | clamp | | `ḡ [lo ≤ x ≤ hi]` |
//! | min | `min(a, b)` | `ḡ [a ≤ b]`, `ḡ [b < a]` (ties go to `a`) |
//! | mean | `Σx / n` | `ḡ / n` |

use super::matrix::{gemm, Matrix};
use super::tape::{value_of, Graph, Op, Var};

impl Graph<'_> {
    /// Split the value buffers so that `out` is writable while `a` is readable.
    fn io1(&mut self, a: Var, out: Var) -> (&Matrix, &mut Matrix) {
        let t = &mut *self.tape;
        let (lo, hi) = t.values.split_at_mut(out.index());
        (value_of(&t.ops, lo, self.store, a.index()), &mut hi[0])
    }

    fn io2(&mut self, a: Var, b: Var, out: Var) -> (&Matrix, &Matrix, &mut Matrix) {
        let t = &mut *self.tape;
        let (lo, hi) = t.values.split_at_mut(out.index());
        let ops = &t.ops;
        (
            value_of(ops, lo, self.store, a.index()),
            value_of(ops, lo, self.store, b.index()),
            &mut hi[0],
        )
    }

    fn unary(&mut self, op: Op, x: Var, f: impl Fn(f32) -> f32) -> Var {
        let (r, c) = self.shape(x);
        let v = self.push(op, r, c, self.needs_grad(x));
        let (xs, out) = self.io1(x, v);
        for (o, &a) in out.as_mut_slice().iter_mut().zip(xs.as_slice()) {
            *o = f(a);
        }
        v
    }

    fn binary(&mut self, op: Op, a: Var, b: Var, f: impl Fn(f32, f32) -> f32) -> Var {
        let (r, c) = self.shape(a);
        assert_eq!((r, c), self.shape(b), "{op:?}: shapes differ");
        let v = self.push(op, r, c, self.needs_grad(a) || self.needs_grad(b));
        let (xa, xb, out) = self.io2(a, b, v);
        for ((o, &p), &q) in out
            .as_mut_slice()
            .iter_mut()
            .zip(xa.as_slice())
            .zip(xb.as_slice())
        {
            *o = f(p, q);
        }
        v
    }

    /// `A[m×k] B[k×n]`.
    pub fn matmul(&mut self, a: Var, b: Var) -> Var {
        let ((m, k), (k2, n)) = (self.shape(a), self.shape(b));
        assert_eq!(k, k2, "matmul: {m}×{k} · {k2}×{n}");
        let v = self.push(
            Op::MatMul(a, b),
            m,
            n,
            self.needs_grad(a) || self.needs_grad(b),
        );
        let (xa, xb, out) = self.io2(a, b, v);
        gemm(out, false, xa, false, xb, false, 1.0);
        v
    }

    /// `X[m×k] W[k×n] + 1 b[1×n]` in one node.
    pub fn linear(&mut self, x: Var, w: Var, b: Var) -> Var {
        self.affine(x, w, b, false)
    }

    /// `relu(X W + 1 b)` in one node: one GEMM and one pass for bias and ReLU (the
    /// hidden layer of every SAC network).
    pub fn linear_relu(&mut self, x: Var, w: Var, b: Var) -> Var {
        self.affine(x, w, b, true)
    }

    fn affine(&mut self, x: Var, w: Var, b: Var, relu: bool) -> Var {
        let ((m, k), (k2, n)) = (self.shape(x), self.shape(w));
        assert_eq!(k, k2, "linear: x {m}×{k}, W {k2}×{n}");
        assert_eq!(self.shape(b), (1, n), "linear: bias must be 1×{n}");
        let ng = self.needs_grad(x) || self.needs_grad(w) || self.needs_grad(b);
        let op = if relu {
            Op::LinearRelu(x, w, b)
        } else {
            Op::Linear(x, w, b)
        };
        let v = self.push(op, m, n, ng);
        let t = &mut *self.tape;
        let (lo, hi) = t.values.split_at_mut(v.index());
        let (xs, ws, bs) = (
            value_of(&t.ops, lo, self.store, x.index()),
            value_of(&t.ops, lo, self.store, w.index()),
            value_of(&t.ops, lo, self.store, b.index()),
        );
        let out = &mut hi[0];
        gemm(out, false, xs, false, ws, false, 1.0);
        bias_act(out, bs.as_slice(), relu);
        v
    }

    /// `X[m×n] + 1 b[1×n]`.
    pub fn add_bias(&mut self, x: Var, b: Var) -> Var {
        let (m, n) = self.shape(x);
        assert_eq!(self.shape(b), (1, n), "add_bias: bias must be 1×{n}");
        let v = self.push(
            Op::AddBias(x, b),
            m,
            n,
            self.needs_grad(x) || self.needs_grad(b),
        );
        let (xs, bs, out) = self.io2(x, b, v);
        for i in 0..m {
            for ((o, &p), &q) in out.row_mut(i).iter_mut().zip(xs.row(i)).zip(bs.as_slice()) {
                *o = p + q;
            }
        }
        v
    }

    pub fn add(&mut self, a: Var, b: Var) -> Var {
        self.binary(Op::Add(a, b), a, b, |p, q| p + q)
    }

    pub fn sub(&mut self, a: Var, b: Var) -> Var {
        self.binary(Op::Sub(a, b), a, b, |p, q| p - q)
    }

    /// Element-wise product.
    pub fn mul(&mut self, a: Var, b: Var) -> Var {
        self.binary(Op::Mul(a, b), a, b, |p, q| p * q)
    }

    /// Element-wise minimum (the twin-critic min of eq. 27 and the actor loss).
    pub fn min(&mut self, a: Var, b: Var) -> Var {
        self.binary(Op::Min(a, b), a, b, |p, q| if p <= q { p } else { q })
    }

    pub fn scale(&mut self, x: Var, c: f32) -> Var {
        self.unary(Op::Scale(x, c), x, |p| c * p)
    }

    pub fn neg(&mut self, x: Var) -> Var {
        self.scale(x, -1.0)
    }

    pub fn add_scalar(&mut self, x: Var, c: f32) -> Var {
        self.unary(Op::AddScalar(x), x, |p| p + c)
    }

    /// `x · s` with `s` a 1×1 node (e.g. α = exp(log α) times log-probabilities).
    pub fn mul_scalar_var(&mut self, x: Var, s: Var) -> Var {
        assert_eq!(self.shape(s), (1, 1), "mul_scalar_var: s must be 1×1");
        let (r, c) = self.shape(x);
        let v = self.push(
            Op::MulScalarVar(x, s),
            r,
            c,
            self.needs_grad(x) || self.needs_grad(s),
        );
        let (xs, ss, out) = self.io2(x, s, v);
        let k = ss.as_slice()[0];
        for (o, &p) in out.as_mut_slice().iter_mut().zip(xs.as_slice()) {
            *o = p * k;
        }
        v
    }

    pub fn relu(&mut self, x: Var) -> Var {
        self.unary(Op::Relu(x), x, |p| p.max(0.0))
    }

    pub fn tanh(&mut self, x: Var) -> Var {
        self.unary(Op::Tanh(x), x, f32::tanh)
    }

    pub fn exp(&mut self, x: Var) -> Var {
        self.unary(Op::Exp(x), x, f32::exp)
    }

    pub fn log(&mut self, x: Var) -> Var {
        self.unary(Op::Log(x), x, f32::ln)
    }

    /// `log(1 + eˣ)`, in the form that neither overflows nor loses small values.
    pub fn softplus(&mut self, x: Var) -> Var {
        self.unary(Op::Softplus(x), x, softplus)
    }

    pub fn clamp(&mut self, x: Var, lo: f32, hi: f32) -> Var {
        self.unary(Op::Clamp(x, lo, hi), x, |p| p.clamp(lo, hi))
    }

    pub fn square(&mut self, x: Var) -> Var {
        self.unary(Op::Square(x), x, |p| p * p)
    }

    /// `[A | B]`: the columns of `b` after those of `a` (same rows).
    pub fn concat_cols(&mut self, a: Var, b: Var) -> Var {
        let ((m, ca), (m2, cb)) = (self.shape(a), self.shape(b));
        assert_eq!(m, m2, "concat_cols: {m} vs {m2} rows");
        let v = self.push(
            Op::ConcatCols(a, b),
            m,
            ca + cb,
            self.needs_grad(a) || self.needs_grad(b),
        );
        let (xa, xb, out) = self.io2(a, b, v);
        for i in 0..m {
            let row = out.row_mut(i);
            row[..ca].copy_from_slice(xa.row(i));
            row[ca..].copy_from_slice(xb.row(i));
        }
        v
    }

    /// Columns `start..start + width` of `x`.
    pub fn slice_cols(&mut self, x: Var, start: usize, width: usize) -> Var {
        let (m, n) = self.shape(x);
        assert!(
            start + width <= n,
            "slice_cols: {start}..{} of {n} columns",
            start + width
        );
        let v = self.push(Op::SliceCols(x, start), m, width, self.needs_grad(x));
        let (xs, out) = self.io1(x, v);
        for i in 0..m {
            out.row_mut(i)
                .copy_from_slice(&xs.row(i)[start..start + width]);
        }
        v
    }

    /// Sum of all elements (1×1), accumulated in f64.
    pub fn sum(&mut self, x: Var) -> Var {
        self.reduce(Op::Sum(x), x, 1.0)
    }

    /// Mean of all elements (1×1), accumulated in f64.
    pub fn mean(&mut self, x: Var) -> Var {
        let n = self.value(x).len();
        self.reduce(Op::Mean(x), x, 1.0 / n as f64)
    }

    fn reduce(&mut self, op: Op, x: Var, factor: f64) -> Var {
        let v = self.push(op, 1, 1, self.needs_grad(x));
        let (xs, out) = self.io1(x, v);
        let s: f64 = xs.as_slice().iter().map(|&p| p as f64).sum();
        out.as_mut_slice()[0] = (s * factor) as f32;
        v
    }

    /// Sum of each row: m×n → m×1 (the log-probability of a multi-dimensional action).
    pub fn row_sum(&mut self, x: Var) -> Var {
        let (m, _) = self.shape(x);
        let v = self.push(Op::RowSum(x), m, 1, self.needs_grad(x));
        let (xs, out) = self.io1(x, v);
        for i in 0..m {
            out.as_mut_slice()[i] = xs.row(i).iter().sum();
        }
        v
    }
}

/// `y ← y + 1 b`, then `max(y, 0)` when `relu`: one pass over the GEMM's output.
pub(crate) fn bias_act(y: &mut Matrix, b: &[f32], relu: bool) {
    for i in 0..y.rows() {
        let row = y.row_mut(i);
        if relu {
            row.iter_mut().zip(b).for_each(|(v, &c)| {
                let z = *v + c;
                *v = if z > 0.0 { z } else { 0.0 };
            });
        } else {
            row.iter_mut().zip(b).for_each(|(v, &c)| *v += c);
        }
    }
}

/// Stable `log(1 + eˣ)`.
pub fn softplus(x: f32) -> f32 {
    x.max(0.0) + (-x.abs()).exp().ln_1p()
}
