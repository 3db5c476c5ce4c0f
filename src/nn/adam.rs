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

use super::matrix::Matrix;
use super::params::{ParamId, ParamSliceMut, ParamStore};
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

/// Gradients below `GRAD_FLUSH` and moments below `MOMENT_FLUSH` (in magnitude) are taken
/// as zero, so that no product in the step is subnormal. Why: a weight whose gradient
/// stops (a dead ReLU unit, a constant input) has moments decaying by β1 and β2 each
/// step, through the subnormal range, and on x86 every subnormal result is a microcode
/// assist about a hundred times slower than a normal one; in a 500-episode ieee33
/// training this made Adam 16 % of the update instead of 4 %. What is dropped is below
/// ε's own effect: a gradient of 1e-15 moves a weight by at most `lr · 1e-15 / ε =
/// lr · 1e-7`, and `√v < 1e-15` against `ε = 1e-8` changes the denominator by 1e-7.
/// Thresholds: `g ≥ 1e-15` keeps `(1 − β2) g² ≥ 1e-33`, and a moment `≥ 1e-30` keeps
/// `β m`, `lr m` (lr ≥ 1e-6) above 1e-36, all normal (the smallest is 1.2e-38).
const GRAD_FLUSH: f32 = 1e-15;
const MOMENT_FLUSH: f32 = 1e-30;

#[inline(always)]
fn flush(x: f32, below: f32) -> f32 {
    if x.abs() < below {
        0.0
    } else {
        x
    }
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
            let gi = flush(gi, GRAD_FLUSH);
            *mi = flush(b1 * *mi + (1.0 - b1) * gi, MOMENT_FLUSH);
            *vi = flush(b2 * *vi + (1.0 - b2) * gi * gi, MOMENT_FLUSH);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moments_of_a_gradient_that_stops_never_go_subnormal() {
        let mut store = ParamStore::new();
        let p = store.add("p", Matrix::from_vec(1, 3, vec![0.5, -0.5, 1.0]));
        let mut adam = Adam::new(vec![p], &store, AdamConfig::default());
        let g = Matrix::from_vec(1, 3, vec![1e-3, -2e-12, 3.0]);
        adam.step_with(&mut store, 1e-3, |_| Some(&g));
        // Then a gradient of zero (a dead unit) and a subnormal one, for long enough
        // that β1ᵗ and β2ᵗ would carry the moments through the subnormal range.
        let fading = Matrix::from_vec(1, 3, vec![0.0, 1e-40, 0.0]);
        for _ in 0..100_000 {
            adam.step_with(&mut store, 1e-3, |_| Some(&fading));
            let moments = adam.m[0].as_slice().iter().chain(adam.v[0].as_slice());
            for &x in moments {
                assert!(x == 0.0 || x.is_normal(), "subnormal moment {x:e}");
            }
        }
        // The fade did run: the first moments decayed to zero, the weights stay finite.
        assert!(adam.m[0].as_slice().iter().all(|&m| m == 0.0));
        assert!(store.value(p).as_slice().iter().all(|x| x.is_finite()));
    }
}
