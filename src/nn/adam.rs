//! Adam (Kingma & Ba) and the exponential learning-rate decay of Table II.
//!
//! With gradient `g` at step `t` (counted from 1):
//!
//! ```text
//! m ← β1 m + (1 − β1) g          v ← β2 v + (1 − β2) g²
//! m̂ = m / (1 − β1ᵗ)              v̂ = v / (1 − β2ᵗ)
//! p ← p − lr · m̂ / (√v̂ + ε)
//! ```
//!
//! as in PyTorch's `torch.optim.Adam` (no weight decay, no AMSGrad).

use serde::{Deserialize, Serialize};

use super::layers::{ParamId, ParamSliceMut, ParamStore};
use super::matrix::Matrix;
use super::simd::multiversion;
use super::tape::Tape;

/// Adam's constants; `Default` = β1 0.9, β2 0.999, ε 1e-8.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AdamConfig {
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
}

impl Default for AdamConfig {
    fn default() -> Self {
        AdamConfig {
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        }
    }
}

/// Adam over a fixed group of parameters, with its moment estimates.
#[derive(Clone, Debug, PartialEq)]
pub struct Adam {
    pub(crate) config: AdamConfig,
    pub(crate) params: Vec<ParamId>,
    pub(crate) m: Vec<Matrix>,
    pub(crate) v: Vec<Matrix>,
    pub(crate) t: u64,
}

impl Adam {
    /// An optimizer for `params` (moments at zero, step 0).
    pub fn new(params: Vec<ParamId>, store: &ParamStore, config: AdamConfig) -> Self {
        let zeros = || {
            params.iter().map(|&p| {
                let (r, c) = store.value(p).shape();
                Matrix::zeros(r, c)
            })
        };
        Adam {
            config,
            m: zeros().collect(),
            v: zeros().collect(),
            params,
            t: 0,
        }
    }

    pub fn params(&self) -> &[ParamId] {
        &self.params
    }

    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        self.t
    }

    pub fn config(&self) -> AdamConfig {
        self.config
    }

    /// One step with the gradients of the last backward pass on `grads`. A parameter the
    /// loss did not reach keeps its value and moments (PyTorch skips `grad is None`).
    pub fn step(&mut self, store: &mut ParamStore, grads: &Tape, lr: f64) {
        self.step_with(store, lr, |p| grads.param_grad(p));
    }

    /// One step with gradients from any source (`None` = no gradient for this one).
    pub fn step_with<'g>(
        &mut self,
        store: &mut ParamStore,
        lr: f64,
        grad: impl Fn(ParamId) -> Option<&'g Matrix>,
    ) {
        let k = self.begin_step(lr);
        for (i, &p) in self.params.iter().enumerate() {
            let Some(g) = grad(p) else { continue };
            let value = store.value_mut(p);
            check_shape(p, g, value);
            let (m, v) = (self.m[i].as_mut_slice(), self.v[i].as_mut_slice());
            adam_tensor(value.as_mut_slice(), g.as_slice(), None, m, v, k);
        }
    }

    /// One step on this optimizer's tensors handed over as a slice of the store (so that
    /// two optimizers can step on two threads), each gradient the sum of two shards'
    /// gradients `g0 + g1` (added in that order; `None` where a shard's loss did not
    /// reach the parameter, both `None` = no step for it, as in [`Adam::step`]).
    ///
    /// # Panics
    /// If `params` is not exactly this optimizer's parameters, or on a shape mismatch.
    pub fn step_sharded<'g>(
        &mut self,
        params: ParamSliceMut<'_>,
        lr: f64,
        grads: impl Fn(ParamId) -> [Option<&'g Matrix>; 2],
    ) {
        assert!(
            params.covers(&self.params),
            "Adam::step_sharded: the slice is not this optimizer's parameters"
        );
        let k = self.begin_step(lr);
        for (i, (&p, value)) in self.params.iter().zip(params.values).enumerate() {
            let (g0, g1) = match grads(p) {
                [Some(a), b] => (a, b),
                [None, Some(b)] => (b, None),
                [None, None] => continue,
            };
            check_shape(p, g0, value);
            if let Some(g1) = g1 {
                check_shape(p, g1, value);
            }
            let (m, v) = (self.m[i].as_mut_slice(), self.v[i].as_mut_slice());
            let g1 = g1.map(Matrix::as_slice);
            adam_tensor(value.as_mut_slice(), g0.as_slice(), g1, m, v, k);
        }
    }

    /// Advance the step count; the step's constants, bias corrections folded into the
    /// step size and ε (computed in f64, rounded once).
    fn begin_step(&mut self, lr: f64) -> AdamStep {
        self.t += 1;
        let AdamConfig { beta1, beta2, eps } = self.config;
        let t = self.t as i32;
        let c1 = 1.0 - beta1.powi(t);
        let c2 = 1.0 - beta2.powi(t);
        AdamStep {
            beta1: beta1 as f32,
            beta2: beta2 as f32,
            eps: eps as f32,
            step: (lr / c1) as f32,
            inv_sqrt_c2: (1.0 / c2.sqrt()) as f32,
        }
    }
}

fn check_shape(p: ParamId, g: &Matrix, value: &Matrix) {
    assert_eq!(
        g.shape(),
        value.shape(),
        "Adam: gradient shape of parameter {}",
        p.index()
    );
}

/// The constants of one Adam step.
#[derive(Clone, Copy, Debug)]
struct AdamStep {
    beta1: f32,
    beta2: f32,
    eps: f32,
    step: f32,
    inv_sqrt_c2: f32,
}

multiversion! {
    /// Adam on one tensor `x` with gradient `g0 (+ g1)` and moments `m`, `v`.
    fn adam_tensor(
        x: &mut [f32],
        g0: &[f32],
        g1: Option<&[f32]>,
        m: &mut [f32],
        v: &mut [f32],
        k: AdamStep,
    ) {
        let AdamStep { beta1: b1, beta2: b2, eps, step, inv_sqrt_c2 } = k;
        let update = |x: &mut f32, gi: f32, mi: &mut f32, vi: &mut f32| {
            *mi = b1 * *mi + (1.0 - b1) * gi;
            *vi = b2 * *vi + (1.0 - b2) * gi * gi;
            *x -= step * *mi / (vi.sqrt() * inv_sqrt_c2 + eps);
        };
        let xs = x.iter_mut().zip(m.iter_mut().zip(v.iter_mut()));
        match g1 {
            None => xs.zip(g0).for_each(|((x, (mi, vi)), &gi)| update(x, gi, mi, vi)),
            Some(g1) => xs
                .zip(g0.iter().zip(g1))
                .for_each(|((x, (mi, vi)), (&a, &b))| update(x, a + b, mi, vi)),
        }
    }
}

/// Exponential decay from `start` to `end` over `horizon` steps:
/// `lr(k) = start · (end / start)^(min(k, horizon) / horizon)`; `lr(0) = start`,
/// `lr(horizon) = end`, constant after. `horizon == 0` gives `start`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExpDecay {
    pub start: f64,
    pub end: f64,
    pub horizon: usize,
}

impl ExpDecay {
    pub fn at(&self, k: usize) -> f64 {
        if self.horizon == 0 {
            return self.start;
        }
        let frac = k.min(self.horizon) as f64 / self.horizon as f64;
        if frac == 1.0 {
            return self.end; // exact endpoint, no rounding of the power
        }
        self.start * (self.end / self.start).powf(frac)
    }
}
