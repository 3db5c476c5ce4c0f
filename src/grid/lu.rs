//! General sparse LU of the Jacobian (faer 0.24), for meshed networks.
//!
//! The scalar pattern (every entry of every 2×2 block of the Ybus pattern) and its
//! symbolic factorization (fill-reducing COLAMD ordering) are built once; each Newton
//! iteration copies the block values into the CSC value array and runs faer's numeric
//! factorization (with partial pivoting) and triangular solves in a preallocated stack.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::sparse::linalg::lu::{factorize_symbolic_lu, LuSymbolicParams, NumericLu, SymbolicLu};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par};

use super::ybus::Ybus;

pub(crate) struct GeneralLu {
    n2: usize,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    values: Vec<f64>,
    /// For CSC value slot s: (block position, entry 0..4) it copies from.
    source: Vec<(usize, u8)>,
    symbolic: SymbolicLu<usize>,
    numeric: NumericLu<usize, f64>,
    mem: MemBuffer,
}

fn scratch(symbolic: &SymbolicLu<usize>) -> StackReq {
    StackReq::or(
        symbolic.factorize_numeric_lu_scratch::<f64>(Par::Seq, Default::default()),
        symbolic.solve_in_place_scratch::<f64>(1, Par::Seq),
    )
}

impl Clone for GeneralLu {
    fn clone(&self) -> Self {
        GeneralLu {
            n2: self.n2,
            col_ptr: self.col_ptr.clone(),
            row_idx: self.row_idx.clone(),
            values: self.values.clone(),
            source: self.source.clone(),
            symbolic: self.symbolic.clone(),
            numeric: self.numeric.clone(),
            mem: MemBuffer::new(scratch(&self.symbolic)),
        }
    }
}

impl std::fmt::Debug for GeneralLu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "GeneralLu {{ n: {}, nnz: {} }}",
            self.n2,
            self.row_idx.len()
        )
    }
}

impl GeneralLu {
    /// Analyses the pattern; `None` if faer's symbolic analysis fails (out of memory).
    pub fn analyse(y: &Ybus) -> Option<GeneralLu> {
        let n2 = 2 * y.n;
        let mut col_ptr = Vec::with_capacity(n2 + 1);
        let mut row_idx = Vec::with_capacity(4 * y.col.len());
        let mut source = Vec::with_capacity(4 * y.col.len());
        col_ptr.push(0);
        for j in 0..y.n {
            for b in 0..2u8 {
                // Ybus is structurally symmetric: column j's rows are row j's columns.
                for &i in &y.col[y.row_ptr[j]..y.row_ptr[j + 1]] {
                    let pos = y.find(i, j)?;
                    for a in 0..2u8 {
                        row_idx.push(2 * i + a as usize);
                        source.push((pos, 2 * a + b));
                    }
                }
                col_ptr.push(row_idx.len());
            }
        }
        let sym = SymbolicSparseColMatRef::new_checked(n2, n2, &col_ptr, None, &row_idx);
        let symbolic = factorize_symbolic_lu(sym, LuSymbolicParams::default()).ok()?;
        let mem = MemBuffer::new(scratch(&symbolic));
        let values = vec![0.0; row_idx.len()];
        Some(GeneralLu {
            n2,
            col_ptr,
            row_idx,
            values,
            source,
            symbolic,
            numeric: NumericLu::new(),
            mem,
        })
    }

    /// Solves J x = r in place; `Err(())` if the factorization fails (singular).
    pub fn factor_solve(&mut self, blocks: &[[f64; 4]], rhs: &mut [f64]) -> Result<(), ()> {
        for (v, &(pos, e)) in self.values.iter_mut().zip(&self.source) {
            *v = blocks[pos][e as usize];
        }
        let sym = SymbolicSparseColMatRef::new_checked(
            self.n2,
            self.n2,
            &self.col_ptr,
            None,
            &self.row_idx,
        );
        let a = SparseColMatRef::new(sym, &self.values);
        let stack = MemStack::new(&mut self.mem);
        let lu = self
            .symbolic
            .factorize_numeric_lu(&mut self.numeric, a, Par::Seq, stack, Default::default())
            .map_err(|_| ())?;
        let x = MatMut::from_column_major_slice_mut(rhs, self.n2, 1);
        lu.solve_in_place_with_conj(Conj::No, x, Par::Seq, MemStack::new(&mut self.mem));
        Ok(())
    }
}
