//! The bus admittance matrix Y (per unit), stored once per network as CSR with the
//! diagonal present in every row, and the per-branch 2×2 admittances used for flows.
//!
//! Branch model (MATPOWER's `makeYbus`, π model with an ideal transformer at the from
//! end): with y_s = 1/(r + jx), line charging b and tap t = τ·e^{jθ_shift},
//!   Y_tt = y_s + j b/2,   Y_ff = Y_tt / τ²,   Y_ft = −y_s / t*,   Y_tf = −y_s / t.
//! A bus shunt adds (G_s + j B_s)/baseMVA to Y_ii.

use std::collections::BTreeMap;

use super::network::Network;

/// A complex number, kept minimal: the engine needs few operations.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct C64 {
    pub re: f64,
    pub im: f64,
}

impl C64 {
    pub const fn new(re: f64, im: f64) -> Self {
        C64 { re, im }
    }
    pub fn add(self, o: C64) -> C64 {
        C64::new(self.re + o.re, self.im + o.im)
    }
    pub fn mul(self, o: C64) -> C64 {
        C64::new(
            self.re * o.re - self.im * o.im,
            self.re * o.im + self.im * o.re,
        )
    }
    pub fn conj(self) -> C64 {
        C64::new(self.re, -self.im)
    }
    pub fn scale(self, s: f64) -> C64 {
        C64::new(self.re * s, self.im * s)
    }
    pub fn inv(self) -> C64 {
        let d = self.re * self.re + self.im * self.im;
        C64::new(self.re / d, -self.im / d)
    }
    pub fn neg(self) -> C64 {
        C64::new(-self.re, -self.im)
    }
}

/// The 2×2 admittance of one branch: [I_f; I_t] = [[ff, ft]; [tf, tt]] [V_f; V_t].
#[derive(Clone, Copy, Debug)]
pub(crate) struct BranchY {
    pub from: usize,
    pub to: usize,
    pub ff: C64,
    pub ft: C64,
    pub tf: C64,
    pub tt: C64,
    pub in_service: bool,
}

/// Y in CSR form: row i holds columns `col[row_ptr[i]..row_ptr[i+1]]`, sorted, with
/// `diag[i]` the position of (i, i). G = Re Y, B = Im Y.
#[derive(Clone, Debug)]
pub(crate) struct Ybus {
    pub n: usize,
    pub row_ptr: Vec<usize>,
    pub col: Vec<usize>,
    pub g: Vec<f64>,
    pub b: Vec<f64>,
    pub diag: Vec<usize>,
}

pub(crate) fn branch_admittances(net: &Network) -> Vec<BranchY> {
    net.branches
        .iter()
        .map(|br| {
            let ys = C64::new(br.r_pu, br.x_pu).inv();
            let tap = C64::new(
                br.tap_ratio * br.shift_deg.to_radians().cos(),
                br.tap_ratio * br.shift_deg.to_radians().sin(),
            );
            let tt = ys.add(C64::new(0.0, br.b_pu / 2.0));
            BranchY {
                from: br.from.0,
                to: br.to.0,
                ff: tt.scale(1.0 / (br.tap_ratio * br.tap_ratio)),
                ft: ys.neg().mul(tap.conj().inv()),
                tf: ys.neg().mul(tap.inv()),
                tt,
                in_service: br.in_service,
            }
        })
        .collect()
}

impl Ybus {
    pub fn build(net: &Network, branches: &[BranchY]) -> Ybus {
        let n = net.buses.len();
        let mut rows: Vec<BTreeMap<usize, C64>> = vec![BTreeMap::new(); n];
        for (i, bus) in net.buses.iter().enumerate() {
            let sh = C64::new(bus.gs_mw / net.base_mva, bus.bs_mvar / net.base_mva);
            let e = rows[i].entry(i).or_default();
            *e = e.add(sh);
        }
        for br in branches.iter().filter(|b| b.in_service) {
            let (f, t) = (br.from, br.to);
            for (r, c, y) in [(f, f, br.ff), (f, t, br.ft), (t, f, br.tf), (t, t, br.tt)] {
                let e = rows[r].entry(c).or_default();
                *e = e.add(y);
            }
        }
        let mut y = Ybus {
            n,
            row_ptr: vec![0],
            col: Vec::new(),
            g: Vec::new(),
            b: Vec::new(),
            diag: vec![0; n],
        };
        for (i, row) in rows.into_iter().enumerate() {
            for (c, v) in row {
                if c == i {
                    y.diag[i] = y.col.len();
                }
                y.col.push(c);
                y.g.push(v.re);
                y.b.push(v.im);
            }
            y.row_ptr.push(y.col.len());
        }
        y
    }

    /// Position of entry (i, j) in the CSR arrays, if structurally present.
    pub fn find(&self, i: usize, j: usize) -> Option<usize> {
        let cols = &self.col[self.row_ptr[i]..self.row_ptr[i + 1]];
        cols.binary_search(&j).ok().map(|k| self.row_ptr[i] + k)
    }

    /// Number of distinct undirected bus–bus connections (off-diagonal pairs).
    pub fn n_edges(&self) -> usize {
        (self.col.len() - self.n) / 2
    }
}
