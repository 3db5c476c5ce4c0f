//! Block elimination of the Jacobian in the feeder's own order, for radial networks.
//!
//! On a tree the Jacobian's 2×2 block pattern is the tree (plus the diagonal). Ordering
//! the buses leaves first (reverse breadth-first order from the slack) and eliminating
//! each bus into its parent creates no fill: for bus k with parent p,
//!   D_p ← D_p − J_pk D_k⁻¹ J_kp,   r_p ← r_p − J_pk D_k⁻¹ r_k,
//! then back-substitution root to leaves: x_k = D_k⁻¹ (r_k − J_kp x_p).
//! The pattern (order, parents and block positions) is analysed once per network
//! (`RadialPattern::analyse`); `factor_solve` is purely numeric and allocation-free.
//! Buses hanging directly off the slack are roots: their coupling to the slack is zero
//! in the masked Jacobian (the slack's unknowns are fixed).

use std::collections::VecDeque;

use super::ybus::Ybus;

#[derive(Clone, Debug)]
pub(crate) struct RadialPattern {
    slack: usize,
    /// Non-slack buses, children before parents.
    order: Vec<usize>,
    /// Per bus: (parent, position of block (k, p), position of block (p, k)), or `None`
    /// for roots (children of the slack) and the slack itself.
    link: Vec<Option<(usize, usize, usize)>>,
    diag: Vec<usize>,
    /// Work: the running diagonal blocks and their inverses.
    d: Vec<[f64; 4]>,
}

/// The Ybus pattern is a tree: n − 1 distinct connections (connectivity is checked by
/// the reader / `PowerFlow::new`).
pub(crate) fn is_radial(y: &Ybus) -> bool {
    y.n_edges() + 1 == y.n
}

fn inv2(m: [f64; 4]) -> Option<[f64; 4]> {
    let det = m[0] * m[3] - m[1] * m[2];
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let r = 1.0 / det;
    Some([m[3] * r, -m[1] * r, -m[2] * r, m[0] * r])
}

fn mul2(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [
        a[0] * b[0] + a[1] * b[2],
        a[0] * b[1] + a[1] * b[3],
        a[2] * b[0] + a[3] * b[2],
        a[2] * b[1] + a[3] * b[3],
    ]
}

impl RadialPattern {
    /// Orders a radial Ybus pattern from the slack. `None` if it is not a tree reaching
    /// every bus.
    pub fn analyse(y: &Ybus, slack: usize) -> Option<RadialPattern> {
        if !is_radial(y) {
            return None;
        }
        let n = y.n;
        let mut parent = vec![usize::MAX; n];
        let mut bfs = Vec::with_capacity(n);
        let mut queue = VecDeque::from([slack]);
        parent[slack] = slack;
        while let Some(k) = queue.pop_front() {
            bfs.push(k);
            for &j in &y.col[y.row_ptr[k]..y.row_ptr[k + 1]] {
                if parent[j] == usize::MAX {
                    parent[j] = k;
                    queue.push_back(j);
                }
            }
        }
        if bfs.len() != n {
            return None;
        }
        let mut link = vec![None; n];
        for k in 0..n {
            let p = parent[k];
            if k != slack && p != slack {
                link[k] = Some((p, y.find(k, p)?, y.find(p, k)?));
            }
        }
        let order = bfs.iter().rev().copied().filter(|&k| k != slack).collect();
        Some(RadialPattern {
            slack,
            order,
            link,
            diag: y.diag.clone(),
            d: vec![[0.0; 4]; n],
        })
    }

    /// Solves J x = r in place (`rhs` becomes x), J given by its blocks. `Err(())` on a
    /// singular (or non-finite) pivot block.
    pub fn factor_solve(&mut self, blocks: &[[f64; 4]], rhs: &mut [f64]) -> Result<(), ()> {
        // Local slices, so that the compiler can keep the pointers in registers instead
        // of reloading them from `self` after every store.
        let (order, link, diag, d) = (
            &self.order[..],
            &self.link[..],
            &self.diag[..],
            &mut self.d[..],
        );
        for &k in order {
            d[k] = blocks[diag[k]];
        }
        for &k in order {
            let dinv = inv2(d[k]).ok_or(())?;
            d[k] = dinv;
            if let Some((p, kp, pk)) = link[k] {
                let l = mul2(blocks[pk], dinv);
                let s = mul2(l, blocks[kp]);
                let dp = &mut d[p];
                for (a, b) in dp.iter_mut().zip(s) {
                    *a -= b;
                }
                let (r0, r1) = (rhs[2 * k], rhs[2 * k + 1]);
                rhs[2 * p] -= l[0] * r0 + l[1] * r1;
                rhs[2 * p + 1] -= l[2] * r0 + l[3] * r1;
            }
        }
        rhs[2 * self.slack] = 0.0;
        rhs[2 * self.slack + 1] = 0.0;
        for &k in order.iter().rev() {
            let (mut r0, mut r1) = (rhs[2 * k], rhs[2 * k + 1]);
            if let Some((p, kp, _)) = link[k] {
                let u = blocks[kp];
                let (x0, x1) = (rhs[2 * p], rhs[2 * p + 1]);
                r0 -= u[0] * x0 + u[1] * x1;
                r1 -= u[2] * x0 + u[3] * x1;
            }
            let di = d[k];
            rhs[2 * k] = di[0] * r0 + di[1] * r1;
            rhs[2 * k + 1] = di[2] * r0 + di[3] * r1;
        }
        Ok(())
    }
}
