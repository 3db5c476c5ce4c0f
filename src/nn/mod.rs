//! Dense f32 matrices, reverse-mode automatic differentiation over whole matrices, MLPs
//! and Adam: the learning core under [`crate::sac`]. Knows nothing of grids or RL.
//!
//! # The math
//!
//! A forward pass is a sequence of nodes `y_k = f_k(y_{i}, y_{j}, …)` with inputs earlier
//! in the sequence (a [`Graph`] records them on a [`Tape`]). For a scalar loss `L = y_r`,
//! the backward pass sets `ȳ_r = 1` and, for `k = r, r−1, …, 0`, adds each input's
//! vector–Jacobian product `ȳ_i += (∂f_k/∂y_i)ᵀ ȳ_k`; then `ȳ_k = ∂L/∂y_k` for every node,
//! parameters and differentiable inputs alike. The ops and their derivatives are listed
//! in `ops.rs`; each is checked against central finite differences in `tests/nn.rs`.
//!
//! Matrices are row-major, one sample per row (see [`Matrix`]); GEMMs go to faer on one
//! thread. A linear layer is `Y = X W + 1 b` with `W: in × out`.
//!
//! # Costs
//!
//! No allocation per update once warmed up: the tape keeps every node's buffers across
//! recordings ([`Tape::record`] clears, it does not drop), Adam's moments are allocated
//! once, and the inference paths ([`Mlp::infer`], [`Mlp::infer_row`]) use caller or
//! thread-local scratch and no tape at all.

mod adam;
mod backward;
mod io;
mod layers;
mod matrix;
mod ops;
mod params;
mod simd;
mod tape;

pub use adam::{Adam, AdamConfig, ExpDecay};
pub(crate) use io::fnv1a;
pub use io::{
    load_params, save_params, BinReader, BinWriter, NnError, PARAMS_MAGIC, PARAMS_VERSION,
};
pub use layers::{Activation, Linear, Mlp, MlpWork};
pub use matrix::{gemm, row_affine, Matrix};
pub use ops::softplus;
pub use params::{ParamId, ParamSliceMut, ParamStore};
pub use tape::{Graph, Tape, Var};
