//! Dense f32 matrices and the GEMM kernel.
//!
//! Layout: **row-major**, element `(i, j)` at `data[i * cols + j]`. In a batch, one row is
//! one sample and one column one feature, so a linear layer is
//! `Y[B×out] = X[B×in] W[in×out] + 1 b[1×out]`; one row (one observation) is a contiguous slice, which is what the
//! replay buffer and the environment loop hand over.
//!
//! GEMM goes to faer on one thread (`Par::Seq`): at SAC's sizes faer's own thread split
//! gives no reliable gain and slows the skinny shapes (256×256 · 256×8) several times, so
//! parallelism is taken one level up (two shards of the batch on two threads, see
//! `sac::update`).

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

use super::simd::multiversion;

/// A dense row-major f32 matrix that owns its buffer. Resizing within the capacity it
/// already has does not allocate, which is how the tape recycles its buffers.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Matrix {
    rows: usize,
    cols: usize,
    data: Vec<f32>,
}

impl Matrix {
    /// An all-zero `rows × cols` matrix.
    pub fn zeros(rows: usize, cols: usize) -> Self {
        Matrix {
            rows,
            cols,
            data: vec![0.0; rows * cols],
        }
    }

    /// A `rows × cols` matrix over row-major `data`.
    ///
    /// # Panics
    /// If `data.len() != rows * cols` (a programming error, not an input error).
    pub fn from_vec(rows: usize, cols: usize, data: Vec<f32>) -> Self {
        assert_eq!(
            data.len(),
            rows * cols,
            "Matrix::from_vec: {rows}×{cols} needs {} values",
            rows * cols
        );
        Matrix { rows, cols, data }
    }

    /// A matrix with every element set by `f(i, j)`.
    pub fn from_fn(rows: usize, cols: usize, mut f: impl FnMut(usize, usize) -> f32) -> Self {
        let mut data = Vec::with_capacity(rows * cols);
        for i in 0..rows {
            for j in 0..cols {
                data.push(f(i, j));
            }
        }
        Matrix { rows, cols, data }
    }

    pub fn rows(&self) -> usize {
        self.rows
    }

    pub fn cols(&self) -> usize {
        self.cols
    }

    /// `(rows, cols)`.
    pub fn shape(&self) -> (usize, usize) {
        (self.rows, self.cols)
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// The row-major elements.
    pub fn as_slice(&self) -> &[f32] {
        &self.data
    }

    pub fn as_mut_slice(&mut self) -> &mut [f32] {
        &mut self.data
    }

    /// Row `i` as a contiguous slice.
    pub fn row(&self, i: usize) -> &[f32] {
        &self.data[i * self.cols..(i + 1) * self.cols]
    }

    pub fn row_mut(&mut self, i: usize) -> &mut [f32] {
        &mut self.data[i * self.cols..(i + 1) * self.cols]
    }

    pub fn get(&self, i: usize, j: usize) -> f32 {
        self.data[i * self.cols + j]
    }

    pub fn set(&mut self, i: usize, j: usize, v: f32) {
        self.data[i * self.cols + j] = v;
    }

    /// Reshape to `rows × cols`, reusing the buffer (no allocation when the capacity
    /// suffices). The contents are unspecified afterwards: callers overwrite them.
    pub fn resize(&mut self, rows: usize, cols: usize) {
        self.rows = rows;
        self.cols = cols;
        self.data.resize(rows * cols, 0.0);
    }

    /// Reshape to the shape of `src` and copy its elements.
    pub fn copy_from(&mut self, src: &Matrix) {
        self.resize(src.rows, src.cols);
        self.data.copy_from_slice(&src.data);
    }

    /// Reshape to `rows.len() × src.cols()` and copy those rows of `src`.
    pub fn copy_rows_from(&mut self, src: &Matrix, rows: std::ops::Range<usize>) {
        self.resize(rows.len(), src.cols);
        let c = src.cols;
        self.data
            .copy_from_slice(&src.data[rows.start * c..rows.end * c]);
    }

    pub fn fill(&mut self, v: f32) {
        self.data.fill(v);
    }

    /// A faer view (row-major strides).
    pub fn view(&self) -> MatRef<'_, f32> {
        MatRef::from_row_major_slice(&self.data, self.rows, self.cols)
    }

    pub fn view_mut(&mut self) -> MatMut<'_, f32> {
        MatMut::from_row_major_slice_mut(&mut self.data, self.rows, self.cols)
    }
}

/// `dst ← [dst +] alpha · op(a) · op(b)`, where `op(x)` is `xᵀ` when the flag is set.
/// `dst` must already have the product's shape; with `accumulate == false` its old
/// contents are not read.
///
/// # Panics
/// On incompatible shapes (a programming error).
pub fn gemm(
    dst: &mut Matrix,
    accumulate: bool,
    a: &Matrix,
    trans_a: bool,
    b: &Matrix,
    trans_b: bool,
    alpha: f32,
) {
    let av = if trans_a {
        a.view().transpose()
    } else {
        a.view()
    };
    let bv = if trans_b {
        b.view().transpose()
    } else {
        b.view()
    };
    assert!(
        av.nrows() == dst.rows && bv.ncols() == dst.cols && av.ncols() == bv.nrows(),
        "gemm: {}×{} · {}×{} into {}×{}",
        av.nrows(),
        av.ncols(),
        bv.nrows(),
        bv.ncols(),
        dst.rows,
        dst.cols
    );
    let beta = if accumulate {
        Accum::Add
    } else {
        Accum::Replace
    };
    if av.ncols() == 0 {
        // faer with an empty inner dimension: the product is zero.
        if !accumulate {
            dst.fill(0.0);
        }
        return;
    }
    matmul(dst.view_mut(), beta, av, bv, alpha, Par::Seq);
    clear_upper_vector_state();
}

/// `vzeroupper` after faer's kernels. Why: they return with the upper halves of the
/// vector registers dirty, and the next scalar SSE code of this baseline-compiled crate
/// or of libm (`expf` in the policy head) then stalls on the register state: in a
/// training profile 85 % of `expf`'s time sat on its first instruction.
#[inline]
fn clear_upper_vector_state() {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: the CPU has AVX (checked just above). `vzeroupper` zeroes only the
        // upper register halves, which the compiler treats as clobbered by it.
        unsafe { std::arch::x86_64::_mm256_zeroupper() }
    }
}

/// `y[1×n] ← b + x[1×k] · W[k×n]` for one row, as `k` contiguous axpys over the rows of
/// a row-major `W`: the inference path for one observation, with no GEMM call overhead.
/// Compiled for the widest vector ISA the CPU has (see `simd.rs`); every version does the
/// same multiplies and adds in the same order, so results are bit-identical.
///
/// # Panics
/// On lengths that do not match `W`.
pub fn row_affine(y: &mut [f32], x: &[f32], w: &Matrix, b: &[f32]) {
    assert!(
        x.len() == w.rows() && y.len() == w.cols() && b.len() == w.cols(),
        "row_affine: shapes"
    );
    y.copy_from_slice(b);
    axpy_rows_dispatched(y, x, w);
}

multiversion! {
    fn axpy_rows_dispatched(y: &mut [f32], x: &[f32], w: &Matrix) {
        axpy_rows(y, x, w)
    }
}

#[inline(always)]
fn axpy_rows(y: &mut [f32], x: &[f32], w: &Matrix) {
    for (i, &xi) in x.iter().enumerate() {
        if xi == 0.0 {
            continue; // ReLU zeros: about half the hidden inputs, skipped for free.
        }
        for (yj, &wij) in y.iter_mut().zip(w.row(i)) {
            *yj += xi * wij; // no FMA: all versions round identically
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(a: &Matrix, b: &Matrix) -> Matrix {
        Matrix::from_fn(a.rows(), b.cols(), |i, j| {
            (0..a.cols()).map(|k| a.get(i, k) * b.get(k, j)).sum()
        })
    }

    fn transpose(a: &Matrix) -> Matrix {
        Matrix::from_fn(a.cols(), a.rows(), |i, j| a.get(j, i))
    }

    #[test]
    fn gemm_matches_naive_product_in_all_transpositions() {
        let a = Matrix::from_fn(5, 3, |i, j| (i as f32) * 0.5 - (j as f32) + 0.25);
        let b = Matrix::from_fn(3, 4, |i, j| (i * 4 + j) as f32 * 0.1 - 0.3);
        let want = naive(&a, &b);
        let (at, bt) = (transpose(&a), transpose(&b));
        for (ta, tb) in [(false, false), (true, false), (false, true), (true, true)] {
            let la = if ta { &at } else { &a };
            let lb = if tb { &bt } else { &b };
            let mut dst = Matrix::zeros(5, 4);
            dst.fill(f32::NAN); // Replace must not read the old contents.
            gemm(&mut dst, false, la, ta, lb, tb, 1.0);
            for (x, y) in dst.as_slice().iter().zip(want.as_slice()) {
                assert!((x - y).abs() < 1e-5, "{ta} {tb}: {x} vs {y}");
            }
            gemm(&mut dst, true, la, ta, lb, tb, -2.0);
            for (x, y) in dst.as_slice().iter().zip(want.as_slice()) {
                assert!((x + y).abs() < 1e-5, "accumulate {ta} {tb}: {x} vs {}", -y);
            }
        }
    }

    #[test]
    fn row_affine_matches_gemm() {
        let w = Matrix::from_fn(4, 3, |i, j| (i as f32 - j as f32) * 0.3);
        let x = [0.5, 0.0, -1.0, 2.0];
        let b = [0.1, 0.2, 0.3];
        let mut y = [0.0; 3];
        row_affine(&mut y, &x, &w, &b);
        let xm = Matrix::from_vec(1, 4, x.to_vec());
        let want = naive(&xm, &w);
        for j in 0..3 {
            assert!((y[j] - (want.get(0, j) + b[j])).abs() < 1e-6);
        }
    }

    #[test]
    fn dispatched_row_kernel_is_bit_identical_to_the_baseline() {
        let w = Matrix::from_fn(37, 53, |i, j| ((i * 53 + j) as f32 * 0.731).sin());
        let x: Vec<f32> = (0..37)
            .map(|i| if i % 3 == 0 { 0.0 } else { (i as f32).cos() })
            .collect();
        let b: Vec<f32> = (0..53).map(|j| j as f32 * 0.01).collect();
        let mut fast = vec![0.0; 53];
        row_affine(&mut fast, &x, &w, &b);
        let mut base = b.clone();
        axpy_rows(&mut base, &x, &w);
        assert_eq!(fast, base);
    }

    #[test]
    fn resize_within_capacity_keeps_the_buffer() {
        let mut m = Matrix::zeros(8, 8);
        let p = m.as_slice().as_ptr();
        m.resize(4, 2);
        m.resize(8, 8);
        assert_eq!(p, m.as_slice().as_ptr());
        assert_eq!(m.shape(), (8, 8));
    }
}
