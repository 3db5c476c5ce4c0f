//! Parameters, linear layers and MLPs, with a taped forward pass and a tape-free
//! inference path.
//!
//! Initialization (PyTorch's `nn.Linear` default, which the paper's PyTorch agents used):
//! weights and biases `~ U(−1/√fan_in, 1/√fan_in)`.

use std::cell::RefCell;

use rand::Rng;

use super::matrix::{gemm, row_affine, Matrix};
use super::ops::bias_act;
use super::simd::multiversion;
use super::tape::{Graph, Var};

/// Index of a parameter tensor in a [`ParamStore`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ParamId(pub(crate) usize);

impl ParamId {
    pub fn index(self) -> usize {
        self.0
    }
}

/// All parameter tensors of a model, by [`ParamId`], each with a name (for files and
/// error messages). Networks hold ids; the store holds the numbers.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ParamStore {
    names: Vec<String>,
    values: Vec<Matrix>,
}

impl ParamStore {
    pub fn new() -> Self {
        ParamStore::default()
    }

    pub fn add(&mut self, name: impl Into<String>, value: Matrix) -> ParamId {
        self.names.push(name.into());
        self.values.push(value);
        ParamId(self.values.len() - 1)
    }

    pub fn len(&self) -> usize {
        self.values.len()
    }

    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    pub fn ids(&self) -> impl Iterator<Item = ParamId> {
        (0..self.values.len()).map(ParamId)
    }

    pub fn name(&self, id: ParamId) -> &str {
        &self.names[id.0]
    }

    pub fn value(&self, id: ParamId) -> &Matrix {
        &self.values[id.0]
    }

    pub fn value_mut(&mut self, id: ParamId) -> &mut Matrix {
        &mut self.values[id.0]
    }

    /// Total number of scalar parameters.
    pub fn n_scalars(&self) -> usize {
        self.values.iter().map(Matrix::len).sum()
    }

    /// `dst ← τ src + (1 − τ) dst` for each pair (the soft target update, eq. 31).
    /// `τ = 1` copies.
    ///
    /// # Panics
    /// If a pair has different shapes or is the same tensor.
    pub fn soft_update(&mut self, dst: &[ParamId], src: &[ParamId], tau: f32) {
        assert_eq!(
            dst.len(),
            src.len(),
            "soft_update: {} targets, {} sources",
            dst.len(),
            src.len()
        );
        for (&d, &s) in dst.iter().zip(src) {
            assert_ne!(d, s, "soft_update: a tensor onto itself");
            let (sv, dv) = if s.0 < d.0 {
                let (lo, hi) = self.values.split_at_mut(d.0);
                (&lo[s.0], &mut hi[0])
            } else {
                let (lo, hi) = self.values.split_at_mut(s.0);
                (&hi[0], &mut lo[d.0])
            };
            assert_eq!(
                sv.shape(),
                dv.shape(),
                "soft_update: {} vs {}",
                self.names[s.0],
                self.names[d.0]
            );
            soft_update_tensor(dv, sv, tau);
        }
    }

    /// Mutable views of several networks' tensors at once (so that their optimizers can
    /// run on different threads). Each group must be consecutive ids, as every network's
    /// are (`Mlp::new` adds its layers in order), and the groups in ascending order
    /// without overlap.
    ///
    /// # Panics
    /// If a group is empty, not consecutive, or overlaps or precedes the one before.
    pub fn split_mut<const N: usize>(&mut self, groups: [&[ParamId]; N]) -> [ParamSliceMut<'_>; N] {
        let mut rest: &mut [Matrix] = &mut self.values;
        let mut offset = 0;
        std::array::from_fn(|k| {
            let ids = groups[k];
            let first = ids
                .first()
                .expect("ParamStore::split_mut: an empty group")
                .0;
            assert!(
                ids.iter().enumerate().all(|(i, p)| p.0 == first + i),
                "ParamStore::split_mut: group {k} is not consecutive"
            );
            assert!(
                first >= offset,
                "ParamStore::split_mut: group {k} overlaps or is out of order"
            );
            let tail = std::mem::take(&mut rest);
            let (_, tail) = tail.split_at_mut(first - offset);
            let (values, tail) = tail.split_at_mut(ids.len());
            rest = tail;
            offset = first + ids.len();
            ParamSliceMut { first, values }
        })
    }
}

/// The tensors of one network, borrowed mutably out of a [`ParamStore`]
/// ([`ParamStore::split_mut`]): `values[k]` is parameter `first + k`.
#[derive(Debug)]
pub struct ParamSliceMut<'a> {
    first: usize,
    pub(crate) values: &'a mut [Matrix],
}

impl ParamSliceMut<'_> {
    /// A shorter-lived view of the same tensors.
    pub fn reborrow(&mut self) -> ParamSliceMut<'_> {
        ParamSliceMut {
            first: self.first,
            values: &mut *self.values,
        }
    }

    /// Whether this slice holds exactly the parameters `ids`, in order.
    pub fn covers(&self, ids: &[ParamId]) -> bool {
        ids.len() == self.values.len() && ids.iter().enumerate().all(|(k, p)| p.0 == self.first + k)
    }

    /// `self ← τ src + (1 − τ) self`, tensor by tensor (eq. 31, as
    /// [`ParamStore::soft_update`]).
    ///
    /// # Panics
    /// If the two networks differ in tensor count or shapes.
    pub fn soft_update_from(&mut self, src: &ParamSliceMut<'_>, tau: f32) {
        assert_eq!(
            self.values.len(),
            src.values.len(),
            "soft_update_from: tensor counts"
        );
        for (k, (d, s)) in self.values.iter_mut().zip(src.values.iter()).enumerate() {
            let (dk, sk) = (self.first + k, src.first + k);
            assert_eq!(
                s.shape(),
                d.shape(),
                "soft_update_from: tensor {sk} vs {dk}"
            );
            soft_update_tensor(d, s, tau);
        }
    }
}

/// `dst ← τ src + (1 − τ) dst` on two tensors of one shape.
fn soft_update_tensor(dst: &mut Matrix, src: &Matrix, tau: f32) {
    if tau == 1.0 {
        dst.as_mut_slice().copy_from_slice(src.as_slice());
    } else {
        interpolate(dst.as_mut_slice(), src.as_slice(), tau);
    }
}

multiversion! {
    fn interpolate(dst: &mut [f32], src: &[f32], tau: f32) {
        for (x, &y) in dst.iter_mut().zip(src) {
            *x = tau * y + (1.0 - tau) * *x;
        }
    }
}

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

    #[test]
    fn soft_update_interpolates() {
        let mut store = ParamStore::new();
        let a = store.add("a", Matrix::from_vec(1, 2, vec![1.0, 2.0]));
        let b = store.add("b", Matrix::from_vec(1, 2, vec![3.0, -2.0]));
        store.soft_update(&[a], &[b], 0.25);
        assert_eq!(store.value(a).as_slice(), &[1.5, 1.0]);
        store.soft_update(&[b], &[a], 1.0);
        assert_eq!(store.value(b).as_slice(), &[1.5, 1.0]);
    }
}
