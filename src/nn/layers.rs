//! Linear layers and MLPs, with a taped forward pass and a tape-free inference path
//! (their parameters live in a [`ParamStore`], `params.rs`).
//!
//! Initialization (PyTorch's `nn.Linear` default, which the paper's PyTorch agents used):
//! weights and biases `~ U(−1/√fan_in, 1/√fan_in)`.

use std::cell::RefCell;

use rand::Rng;

use super::matrix::{gemm, row_affine, Matrix};
use super::ops::bias_act;
use super::params::{ParamId, ParamStore};
use super::tape::{Graph, Var};

/// The non-linearity between hidden layers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Activation {
    Relu,
    Tanh,
}

impl Activation {
    fn apply(self, x: f32) -> f32 {
        match self {
            Activation::Relu => x.max(0.0),
            Activation::Tanh => x.tanh(),
        }
    }
}

/// `y = x W + b`, `W: fan_in × fan_out`, `b: 1 × fan_out`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Linear {
    pub weight: ParamId,
    pub bias: ParamId,
    pub fan_in: usize,
    pub fan_out: usize,
}

impl Linear {
    /// A new layer initialized `U(−1/√fan_in, 1/√fan_in)` (weights and bias).
    pub fn new(
        store: &mut ParamStore,
        name: &str,
        fan_in: usize,
        fan_out: usize,
        rng: &mut impl Rng,
    ) -> Self {
        let bound = 1.0 / (fan_in.max(1) as f32).sqrt();
        let mut init = |r, c| Matrix::from_fn(r, c, |_, _| rng.random_range(-bound..=bound));
        let w = init(fan_in, fan_out);
        let b = init(1, fan_out);
        Linear {
            weight: store.add(format!("{name}.weight"), w),
            bias: store.add(format!("{name}.bias"), b),
            fan_in,
            fan_out,
        }
    }
}

/// A multi-layer perceptron: `sizes = [in, h1, …, out]`, the activation after every
/// layer but the last (the output is linear).
#[derive(Clone, Debug, PartialEq)]
pub struct Mlp {
    layers: Vec<Linear>,
    activation: Activation,
}

/// Ping-pong buffers of the batch inference path (reused between calls).
#[derive(Debug, Default)]
pub struct MlpWork {
    a: Matrix,
    b: Matrix,
}

thread_local! {
    /// Scratch of the one-row inference path: two hidden rows per thread, so `&self`
    /// inference allocates nothing after the first call and stays `Sync`.
    static ROW_SCRATCH: RefCell<(Vec<f32>, Vec<f32>)> = const { RefCell::new((Vec::new(), Vec::new())) };
}

impl Mlp {
    /// Build and initialize an MLP named `name` (parameters `name.0.weight`, …).
    ///
    /// # Panics
    /// If `sizes` has fewer than two entries.
    pub fn new(
        store: &mut ParamStore,
        name: &str,
        sizes: &[usize],
        activation: Activation,
        rng: &mut impl Rng,
    ) -> Self {
        assert!(
            sizes.len() >= 2,
            "Mlp::new: sizes needs an input and an output"
        );
        let layers = sizes
            .windows(2)
            .enumerate()
            .map(|(k, w)| Linear::new(store, &format!("{name}.{k}"), w[0], w[1], rng))
            .collect();
        Mlp { layers, activation }
    }

    pub fn layers(&self) -> &[Linear] {
        &self.layers
    }

    pub fn input_dim(&self) -> usize {
        self.layers[0].fan_in
    }

    pub fn output_dim(&self) -> usize {
        self.layers[self.layers.len() - 1].fan_out
    }

    /// Every parameter id, layer by layer (weight, bias).
    pub fn params(&self) -> Vec<ParamId> {
        self.layers
            .iter()
            .flat_map(|l| [l.weight, l.bias])
            .collect()
    }

    /// Taped forward pass of a batch `x: B × in`; `trainable == false` freezes the weights
    /// for this recording (gradients still flow to `x`).
    pub fn forward(&self, g: &mut Graph, x: Var, trainable: bool) -> Var {
        let mut h = x;
        for (k, l) in self.layers.iter().enumerate() {
            let w = g.param(l.weight, trainable);
            let b = g.param(l.bias, trainable);
            let hidden = k + 1 < self.layers.len();
            h = match (hidden, self.activation) {
                (true, Activation::Relu) => g.linear_relu(h, w, b),
                (true, Activation::Tanh) => {
                    let z = g.linear(h, w, b);
                    g.tanh(z)
                }
                (false, _) => g.linear(h, w, b),
            };
        }
        h
    }

    /// Tape-free forward pass of a batch; returns the output (a buffer of `work`).
    pub fn infer<'w>(&self, store: &ParamStore, x: &Matrix, work: &'w mut MlpWork) -> &'w Matrix {
        assert_eq!(
            x.cols(),
            self.input_dim(),
            "Mlp::infer: input has {} columns",
            x.cols()
        );
        let rows = x.rows();
        let (mut cur, mut next) = (&mut work.a, &mut work.b);
        for (k, l) in self.layers.iter().enumerate() {
            let input = if k == 0 { x } else { &*cur };
            next.resize(rows, l.fan_out);
            gemm(next, false, input, false, store.value(l.weight), false, 1.0);
            let hidden = k + 1 < self.layers.len();
            let bias = store.value(l.bias).as_slice();
            bias_act(next, bias, hidden && self.activation == Activation::Relu);
            if hidden && self.activation == Activation::Tanh {
                next.as_mut_slice().iter_mut().for_each(|v| *v = v.tanh());
            }
            std::mem::swap(&mut cur, &mut next);
        }
        cur
    }

    /// Tape-free forward pass of one row `x` into `out` (no allocation after the first
    /// call on a thread).
    pub fn infer_row(&self, store: &ParamStore, x: &[f32], out: &mut [f32]) {
        assert_eq!(x.len(), self.input_dim(), "Mlp::infer_row: input length");
        assert_eq!(
            out.len(),
            self.output_dim(),
            "Mlp::infer_row: output length"
        );
        ROW_SCRATCH.with_borrow_mut(|(a, b)| {
            let n = self.layers.len();
            for (k, l) in self.layers.iter().enumerate() {
                let (w, bias) = (store.value(l.weight), store.value(l.bias).as_slice());
                if k + 1 == n {
                    let input = if k == 0 { x } else { &a[..] };
                    row_affine(out, input, w, bias);
                } else {
                    b.resize(l.fan_out, 0.0);
                    let input = if k == 0 { x } else { &a[..] };
                    row_affine(b, input, w, bias);
                    let act = self.activation;
                    b.iter_mut().for_each(|v| *v = act.apply(*v));
                    std::mem::swap(a, b);
                }
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::Tape;
    use rand::rngs::StdRng;
    use rand::SeedableRng;

    #[test]
    fn three_forward_paths_agree() {
        let mut rng = StdRng::seed_from_u64(3);
        let mut store = ParamStore::new();
        let mlp = Mlp::new(&mut store, "q", &[5, 16, 16, 2], Activation::Relu, &mut rng);
        let x = Matrix::from_fn(4, 5, |i, j| ((i * 5 + j) as f32 * 0.37).sin());
        let mut tape = Tape::new();
        let mut g = tape.record(&store);
        let xv = g.input(&x);
        let y = mlp.forward(&mut g, xv, true);
        let taped = g.value(y).clone();
        let mut work = MlpWork::default();
        let batch = mlp.infer(&store, &x, &mut work).clone();
        for i in 0..4 {
            let mut row = [0.0; 2];
            mlp.infer_row(&store, x.row(i), &mut row);
            for (j, &r) in row.iter().enumerate() {
                assert!((r - taped.get(i, j)).abs() < 1e-5);
                assert!((batch.get(i, j) - taped.get(i, j)).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn init_is_bounded_by_one_over_sqrt_fan_in() {
        let mut rng = StdRng::seed_from_u64(1);
        let mut store = ParamStore::new();
        let l = Linear::new(&mut store, "l", 64, 32, &mut rng);
        let w = store.value(l.weight);
        assert!(w.as_slice().iter().all(|v| v.abs() <= 0.125));
        let max = w.as_slice().iter().fold(0.0f32, |m, v| m.max(v.abs()));
        assert!(max > 0.12, "uniform over the whole range, max |w| = {max}");
    }
}
