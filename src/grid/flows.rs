//! Branch flows at both ends and series losses, from the converged voltages.
//!
//! S_f = V_f · conj(Y_ff V_f + Y_ft V_t),  S_t = V_t · conj(Y_tf V_f + Y_tt V_t),
//! in MVA (pu × baseMVA); the losses are Σ (S_f + S_t) over in-service branches.

use super::ybus::{BranchY, C64};

/// Power entering a branch at each end (MW, MVAr).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BranchFlow {
    pub p_from_mw: f64,
    pub q_from_mvar: f64,
    pub p_to_mw: f64,
    pub q_to_mvar: f64,
}

impl BranchFlow {
    /// |S| at the from end (MVA).
    pub fn s_from_mva(&self) -> f64 {
        self.p_from_mw.hypot(self.q_from_mvar)
    }
    /// |S| at the to end (MVA).
    pub fn s_to_mva(&self) -> f64 {
        self.p_to_mw.hypot(self.q_to_mvar)
    }
    /// max(|S_from|, |S_to|), the branch loading the scenarios limit.
    pub fn s_max_mva(&self) -> f64 {
        self.s_from_mva().max(self.s_to_mva())
    }
}

/// Fills `out` (aligned with the branches) and returns the total losses (MW, MVAr).
pub(crate) fn branch_flows(
    branches: &[BranchY],
    e: &[f64],
    f: &[f64],
    base_mva: f64,
    out: &mut [BranchFlow],
) -> (f64, f64) {
    let (mut lp, mut lq) = (0.0, 0.0);
    for (br, o) in branches.iter().zip(out.iter_mut()) {
        if !br.in_service {
            *o = BranchFlow::default();
            continue;
        }
        let vf = C64::new(e[br.from], f[br.from]);
        let vt = C64::new(e[br.to], f[br.to]);
        let i_f = br.ff.mul(vf).add(br.ft.mul(vt));
        let i_t = br.tf.mul(vf).add(br.tt.mul(vt));
        let sf = vf.mul(i_f.conj()).scale(base_mva);
        let st = vt.mul(i_t.conj()).scale(base_mva);
        *o = BranchFlow {
            p_from_mw: sf.re,
            q_from_mvar: sf.im,
            p_to_mw: st.re,
            q_to_mvar: st.im,
        };
        lp += sf.re + st.re;
        lq += sf.im + st.im;
    }
    (lp, lq)
}
