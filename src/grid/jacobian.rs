//! Power mismatch and the polar Newton–Raphson Jacobian, in 2×2 blocks per Ybus entry.
//!
//! With V_i = |V_i| e^{jθ_i} = e_i + j f_i and I = Y V, the injections are
//!   P_i + j Q_i = V_i · conj(I_i),   I_i = Σ_j (G_ij + j B_ij)(e_j + j f_j),
//! and the mismatch is F = (P(V,θ) − P_spec, Q(V,θ) − Q_spec). The unknowns are θ_i at
//! every non-slack bus and |V_i| at every PQ bus. Block (i, j) holds
//!   [∂P_i/∂θ_j  ∂P_i/∂V_j ; ∂Q_i/∂θ_j  ∂Q_i/∂V_j]
//! which, with c_ij = G_ij cos θ_ij + B_ij sin θ_ij and s_ij = G_ij sin θ_ij − B_ij cos θ_ij,
//! is (MATPOWER `dSbus_dV`, polar form)
//!   off-diagonal: [ V_i V_j s_ij,  V_i c_ij ; −V_i V_j c_ij,  V_i s_ij ],
//!   diagonal:     [ −Q_i − B_ii V_i²,  P_i/V_i + G_ii V_i ; P_i − G_ii V_i²,  Q_i/V_i − B_ii V_i ].
//! A fixed unknown (θ at the slack, |V| at slack and PV buses) keeps its place in the
//! block layout: its equation row becomes the identity row and its column is zeroed, so
//! its correction is exactly 0 and the block pattern stays that of Ybus. For a radial
//! feeder that pattern is the tree itself, which `radial.rs` factors without fill.

use super::ybus::Ybus;

/// Which unknowns are free, per bus.
#[derive(Clone, Debug)]
pub(crate) struct Unknowns {
    /// θ_i free and the P_i equation kept: every bus but the slack.
    pub theta: Vec<bool>,
    /// |V_i| free and the Q_i equation kept: PQ buses.
    pub vm: Vec<bool>,
}

/// Rectangular voltages e = |V| cos θ, f = |V| sin θ, written into `e`, `f`.
pub(crate) fn rectangular(vm: &[f64], va: &[f64], e: &mut [f64], f: &mut [f64]) {
    for i in 0..vm.len() {
        let (s, c) = va[i].sin_cos();
        e[i] = vm[i] * c;
        f[i] = vm[i] * s;
    }
}

/// Computes P, Q (pu) and the mismatch F = [ΔP_0, ΔQ_0, ΔP_1, ...] (zero for fixed
/// unknowns); returns max |F| over the free equations (NaN if any value is not finite).
#[allow(clippy::too_many_arguments)]
pub(crate) fn mismatch(
    y: &Ybus,
    e: &[f64],
    f: &[f64],
    p_spec: &[f64],
    q_spec: &[f64],
    free: &Unknowns,
    p_calc: &mut [f64],
    q_calc: &mut [f64],
    out: &mut [f64],
) -> f64 {
    let mut worst = 0.0f64;
    let mut finite = true;
    for i in 0..y.n {
        let (mut ire, mut iim) = (0.0, 0.0);
        for k in y.row_ptr[i]..y.row_ptr[i + 1] {
            let j = y.col[k];
            let (g, b) = (y.g[k], y.b[k]);
            ire += g * e[j] - b * f[j];
            iim += g * f[j] + b * e[j];
        }
        let p = e[i] * ire + f[i] * iim;
        let q = f[i] * ire - e[i] * iim;
        p_calc[i] = p;
        q_calc[i] = q;
        let dp = if free.theta[i] { p - p_spec[i] } else { 0.0 };
        let dq = if free.vm[i] { q - q_spec[i] } else { 0.0 };
        out[2 * i] = dp;
        out[2 * i + 1] = dq;
        finite &= dp.is_finite() && dq.is_finite();
        worst = worst.max(dp.abs()).max(dq.abs());
    }
    if finite {
        worst
    } else {
        f64::NAN
    }
}

/// Fills the Jacobian blocks (aligned with Ybus's CSR entries) at the point (e, f),
/// using the injections `p_calc`, `q_calc` of the same point.
#[allow(clippy::too_many_arguments)]
pub(crate) fn fill(
    y: &Ybus,
    vm: &[f64],
    e: &[f64],
    f: &[f64],
    p_calc: &[f64],
    q_calc: &[f64],
    free: &Unknowns,
    blocks: &mut [[f64; 4]],
) {
    for i in 0..y.n {
        let (ti, vi) = (free.theta[i], free.vm[i]);
        let row = y.row_ptr[i]..y.row_ptr[i + 1];
        for (k, block) in row.clone().zip(&mut blocks[row]) {
            let j = y.col[k];
            let (g, b) = (y.g[k], y.b[k]);
            if j == i {
                let v = vm[i];
                let (p, q) = (p_calc[i], q_calc[i]);
                *block = [
                    if ti { -q - b * v * v } else { 1.0 },
                    if ti && vi { p / v + g * v } else { 0.0 },
                    if ti && vi { p - g * v * v } else { 0.0 },
                    if vi { q / v - b * v } else { 1.0 },
                ];
            } else {
                let (tj, vj) = (free.theta[j], free.vm[j]);
                // V_i V_j cos θ_ij and V_i V_j sin θ_ij from rectangular parts.
                let vv_cos = e[i] * e[j] + f[i] * f[j];
                let vv_sin = f[i] * e[j] - e[i] * f[j];
                let vvc = g * vv_cos + b * vv_sin; // V_i V_j c_ij
                let vvs = g * vv_sin - b * vv_cos; // V_i V_j s_ij
                let inv_vj = 1.0 / vm[j];
                *block = [
                    if ti && tj { vvs } else { 0.0 },
                    if ti && vj { vvc * inv_vj } else { 0.0 },
                    if vi && tj { -vvc } else { 0.0 },
                    if vi && vj { vvs * inv_vj } else { 0.0 },
                ];
            }
        }
    }
}
