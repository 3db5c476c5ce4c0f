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

use super::layers::{ParamId, ParamStore};
use super::matrix::Matrix;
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
        self.t += 1;
        let AdamConfig { beta1, beta2, eps } = self.config;
        let t = self.t as i32;
        // Bias corrections folded into the step size and ε, in f64 then rounded once.
        let c1 = 1.0 - beta1.powi(t);
        let c2 = 1.0 - beta2.powi(t);
        let step = (lr / c1) as f32;
        let inv_sqrt_c2 = (1.0 / c2.sqrt()) as f32;
        let (b1, b2, eps) = (beta1 as f32, beta2 as f32, eps as f32);
        for (k, &p) in self.params.iter().enumerate() {
            let Some(g) = grad(p) else { continue };
            let value = store.value_mut(p);
            assert_eq!(
                g.shape(),
                value.shape(),
                "Adam: gradient shape of parameter {}",
                p.index()
            );
            let (m, v) = (self.m[k].as_mut_slice(), self.v[k].as_mut_slice());
            for (((x, &gi), mi), vi) in value
                .as_mut_slice()
                .iter_mut()
                .zip(g.as_slice())
                .zip(m)
                .zip(v)
            {
                *mi = b1 * *mi + (1.0 - b1) * gi;
                *vi = b2 * *vi + (1.0 - b2) * gi * gi;
                *x -= step * *mi / (vi.sqrt() * inv_sqrt_c2 + eps);
            }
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
