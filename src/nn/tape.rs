//! The reverse-mode tape: nodes in a `Vec`, addressed by index.
//!
//! A [`Tape`] is persistent and owns every buffer; a [`Graph`] is one recording session
//! on it, borrowing the tape mutably and the [`ParamStore`] immutably. Recording pushes
//! one node per op (its value computed at once); [`Graph::backward`] walks the nodes in
//! reverse and accumulates `∂loss/∂node` into each node's gradient buffer. When the graph
//! is dropped the gradients stay on the tape, so an optimizer can read them while it
//! mutates the store: the borrow checker thus guarantees the parameters did not change
//! between the forward and the backward pass.
//!
//! Recycling: clearing the tape keeps node `k`'s value and gradient buffers for the next
//! recording's node `k`. SAC records the same graph shape every update, so after the
//! first update no buffer is allocated again.
//!
//! Parameters are leaves that read their value straight from the store (no copy).
//! A parameter recorded with `trainable == false` is *frozen*: gradients still flow
//! through it to the other inputs (the actor loss needs ∂Q/∂a through a frozen critic)
//! but its own gradient is not computed.

use super::backward;
use super::matrix::Matrix;
use super::params::{ParamId, ParamStore};

/// A node of a [`Graph`]: an index into the tape.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Var(pub(crate) u32);

impl Var {
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

/// The recorded operation of a node (inputs are earlier nodes).
#[derive(Clone, Copy, Debug)]
pub(crate) enum Op {
    /// A constant (or, with `needs_grad`, a differentiable input).
    Input,
    /// A parameter leaf; its value lives in the store.
    Param(ParamId),
    MatMul(Var, Var),
    /// `x W + 1 b`, fused (bias broadcast over rows).
    Linear(Var, Var, Var),
    /// `relu(x W + 1 b)`, fused.
    LinearRelu(Var, Var, Var),
    AddBias(Var, Var),
    Add(Var, Var),
    Sub(Var, Var),
    Mul(Var, Var),
    Min(Var, Var),
    Scale(Var, f32),
    AddScalar(Var),
    /// `x · s` with `s` a 1×1 node.
    MulScalarVar(Var, Var),
    Relu(Var),
    Tanh(Var),
    Exp(Var),
    Log(Var),
    Softplus(Var),
    Clamp(Var, f32, f32),
    Square(Var),
    ConcatCols(Var, Var),
    /// Columns `start..start + width` of the input (width = the node's cols).
    SliceCols(Var, usize),
    Sum(Var),
    Mean(Var),
    /// Sum of each row: m×n → m×1.
    RowSum(Var),
}

/// Persistent storage of the nodes of a graph, reused across recordings.
#[derive(Debug, Default)]
pub struct Tape {
    pub(crate) ops: Vec<Op>,
    /// `values[k]` for `k < ops.len()`; beyond: recycled buffers. Empty for Param nodes.
    pub(crate) values: Vec<Matrix>,
    pub(crate) grads: Vec<Matrix>,
    pub(crate) needs_grad: Vec<bool>,
    /// Whether `grads[k]` holds a contribution yet (first writer assigns, later add).
    pub(crate) grad_set: Vec<bool>,
    /// Node of each parameter in the current recording, `u32::MAX` when absent.
    param_node: Vec<u32>,
    /// Temporary of the backward pass (the masked gradient of a fused ReLU layer).
    scratch: Matrix,
}

impl Tape {
    pub fn new() -> Self {
        Tape::default()
    }

    /// Start a recording: clears the nodes (keeping their buffers).
    pub fn record<'a>(&'a mut self, store: &'a ParamStore) -> Graph<'a> {
        self.ops.clear();
        self.param_node.clear();
        self.param_node.resize(store.len(), u32::MAX);
        Graph { tape: self, store }
    }

    /// Number of nodes of the last recording.
    pub fn len(&self) -> usize {
        self.ops.len()
    }

    pub fn is_empty(&self) -> bool {
        self.ops.is_empty()
    }

    /// `∂loss/∂v` after a backward pass; `None` when no gradient reached `v` (a
    /// constant, a frozen parameter, or a node the loss does not depend on).
    pub fn grad(&self, v: Var) -> Option<&Matrix> {
        let k = v.index();
        (k < self.ops.len() && self.grad_set[k]).then(|| &self.grads[k])
    }

    /// The gradient of a trainable parameter of the last recording, if the loss reached it.
    pub fn param_grad(&self, id: ParamId) -> Option<&Matrix> {
        let k = *self.param_node.get(id.0)?;
        if k == u32::MAX {
            return None;
        }
        self.grad(Var(k))
    }
}

/// One recording session: ops are methods (see `ops.rs`), then [`Graph::backward`].
pub struct Graph<'a> {
    pub(crate) tape: &'a mut Tape,
    pub(crate) store: &'a ParamStore,
}

impl<'a> Graph<'a> {
    /// Push a node of shape `rows × cols`; returns it with its (recycled) value buffer
    /// resized. The caller fills the value.
    pub(crate) fn push(&mut self, op: Op, rows: usize, cols: usize, needs_grad: bool) -> Var {
        let t = &mut *self.tape;
        let k = t.ops.len();
        t.ops.push(op);
        if k == t.values.len() {
            t.values.push(Matrix::default());
            t.grads.push(Matrix::default());
            t.needs_grad.push(false);
            t.grad_set.push(false);
        }
        if !matches!(op, Op::Param(_)) {
            t.values[k].resize(rows, cols);
        }
        t.needs_grad[k] = needs_grad;
        t.grad_set[k] = false;
        Var(k as u32)
    }

    /// The value of a node (parameters: the store's matrix).
    pub fn value(&self, v: Var) -> &Matrix {
        value_of(&self.tape.ops, &self.tape.values, self.store, v.index())
    }

    /// The 1×1 value of a scalar node (a loss).
    pub fn scalar(&self, v: Var) -> f32 {
        let m = self.value(v);
        assert_eq!(
            m.shape(),
            (1, 1),
            "Graph::scalar: node is {}×{}",
            m.rows(),
            m.cols()
        );
        m.as_slice()[0]
    }

    pub fn needs_grad(&self, v: Var) -> bool {
        self.tape.needs_grad[v.index()]
    }

    pub(crate) fn shape(&self, v: Var) -> (usize, usize) {
        self.value(v).shape()
    }

    /// A constant input (copied into a recycled buffer); no gradient is computed for it.
    pub fn input(&mut self, value: &Matrix) -> Var {
        self.leaf(value, false)
    }

    /// A differentiable input: its gradient is available after `backward`.
    pub fn input_with_grad(&mut self, value: &Matrix) -> Var {
        self.leaf(value, true)
    }

    /// A constant input filled in place by `fill` (row-major slice), avoiding a copy.
    pub fn input_fn(&mut self, rows: usize, cols: usize, fill: impl FnOnce(&mut [f32])) -> Var {
        let v = self.push(Op::Input, rows, cols, false);
        fill(self.tape.values[v.index()].as_mut_slice());
        v
    }

    fn leaf(&mut self, value: &Matrix, needs_grad: bool) -> Var {
        let v = self.push(Op::Input, value.rows(), value.cols(), needs_grad);
        self.tape.values[v.index()]
            .as_mut_slice()
            .copy_from_slice(value.as_slice());
        v
    }

    /// A parameter leaf. The same parameter recorded twice is the same node (so its
    /// gradient sums both uses); `trainable == false` freezes it for this recording.
    pub fn param(&mut self, id: ParamId, trainable: bool) -> Var {
        let existing = self.tape.param_node[id.0];
        if existing != u32::MAX {
            let v = Var(existing);
            assert_eq!(
                self.needs_grad(v),
                trainable,
                "parameter {} recorded both frozen and trainable",
                self.store.name(id)
            );
            return v;
        }
        let (r, c) = self.store.value(id).shape();
        let v = self.push(Op::Param(id), r, c, trainable);
        self.tape.param_node[id.0] = v.0;
        v
    }

    /// Reverse pass from a 1×1 `loss` (seed gradient 1).
    pub fn backward(&mut self, loss: Var) {
        assert_eq!(self.shape(loss), (1, 1), "backward: the loss must be 1×1");
        self.backward_from(loss, |g| g.fill(1.0));
    }

    /// Reverse pass from `root` with seed gradient `seed` (a vector–Jacobian product).
    /// Gradients of all nodes up to `root` are reset first.
    pub fn backward_with(&mut self, root: Var, seed: &Matrix) {
        assert_eq!(self.shape(root), seed.shape(), "backward_with: seed shape");
        self.backward_from(root, |g| g.as_mut_slice().copy_from_slice(seed.as_slice()));
    }

    /// The reverse pass, the seed written into the root's (recycled) gradient buffer.
    fn backward_from(&mut self, root: Var, seed: impl FnOnce(&mut Matrix)) {
        let (rows, cols) = self.shape(root);
        let t = &mut *self.tape;
        let r = root.index();
        t.grad_set[..=r].fill(false);
        if !t.needs_grad[r] {
            return;
        }
        t.grads[r].resize(rows, cols);
        seed(&mut t.grads[r]);
        t.grad_set[r] = true;
        for k in (0..=r).rev() {
            if !t.needs_grad[k] || !t.grad_set[k] {
                continue;
            }
            let (lower, upper) = t.grads.split_at_mut(k);
            let ctx = backward::BackCtx {
                ops: &t.ops,
                values: &t.values,
                store: self.store,
                needs_grad: &t.needs_grad,
                grads: lower,
                grad_set: &mut t.grad_set[..k],
                node: k,
                scratch: &mut t.scratch,
            };
            backward::backward_op(ctx, &upper[0]);
        }
    }
}

/// The value of node `k`: its buffer, or the store's matrix for a parameter.
pub(crate) fn value_of<'x>(
    ops: &[Op],
    values: &'x [Matrix],
    store: &'x ParamStore,
    k: usize,
) -> &'x Matrix {
    match ops[k] {
        Op::Param(id) => store.value(id),
        _ => &values[k],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record_once(tape: &mut Tape, store: &ParamStore, x: &Matrix) -> f32 {
        let mut g = tape.record(store);
        let xv = g.input_with_grad(x);
        let w = g.param(ParamId(0), true);
        let h = g.matmul(xv, w);
        let h = g.tanh(h);
        let l = g.mean(h);
        g.backward(l);
        g.scalar(l)
    }

    #[test]
    fn second_recording_reuses_every_buffer() {
        let mut store = ParamStore::new();
        store.add("w", Matrix::from_fn(3, 4, |i, j| (i + j) as f32 * 0.1));
        let x = Matrix::from_fn(5, 3, |i, j| i as f32 - j as f32);
        let mut tape = Tape::new();
        let first = record_once(&mut tape, &store, &x);
        let ptrs = |t: &Tape| -> Vec<(*const f32, *const f32)> {
            t.values
                .iter()
                .zip(&t.grads)
                .map(|(v, g)| (v.as_slice().as_ptr(), g.as_slice().as_ptr()))
                .collect()
        };
        let before = ptrs(&tape);
        let second = record_once(&mut tape, &store, &x);
        assert_eq!(first.to_bits(), second.to_bits());
        assert_eq!(before, ptrs(&tape), "a buffer was reallocated");
        assert!(tape.param_grad(ParamId(0)).is_some());
    }

    #[test]
    fn frozen_parameter_passes_gradient_but_gets_none() {
        let mut store = ParamStore::new();
        let w = store.add(
            "w",
            Matrix::from_fn(2, 2, |i, j| if i == j { 2.0 } else { 0.5 }),
        );
        let mut tape = Tape::new();
        let mut g = tape.record(&store);
        let x = g.input_with_grad(&Matrix::from_vec(1, 2, vec![1.0, -1.0]));
        let wv = g.param(w, false);
        let y = g.matmul(x, wv);
        let l = g.sum(y);
        g.backward(l);
        let gx = g.tape.grad(x).cloned();
        // ∂Σ(xW)/∂x = W 1 = row sums of W.
        assert_eq!(gx.unwrap().as_slice(), &[2.5, 2.5]);
        assert!(tape.param_grad(w).is_none());
    }
}
