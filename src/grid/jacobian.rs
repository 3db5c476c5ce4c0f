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

/// Which unknowns are free, per bus, and where the Jacobian must be masked for the
/// fixed ones (found once per network).
#[derive(Clone, Debug)]
pub(crate) struct Unknowns {
    /// θ_i free and the P_i equation kept: every bus but the slack.
    pub theta: Vec<bool>,
    /// |V_i| free and the Q_i equation kept: PQ buses.
    pub vm: Vec<bool>,
    /// Blocks touching a fixed unknown: (position, entry mask, identity entries).
    fixups: Vec<(usize, [f64; 4], [f64; 4])>,
}

impl Unknowns {
    pub fn new(theta: Vec<bool>, vm: Vec<bool>, y: &Ybus) -> Unknowns {
        let mut fixups = Vec::new();
        let m = |b: bool| if b { 1.0 } else { 0.0 };
        for i in 0..y.n {
            for k in y.row_ptr[i]..y.row_ptr[i + 1] {
                let j = y.col[k];
                let (ti, vi, tj, vj) = (theta[i], vm[i], theta[j], vm[j]);
                if ti && vi && tj && vj {
                    continue;
                }
                let mask = [m(ti && tj), m(ti && vj), m(vi && tj), m(vi && vj)];
                let ident = if i == j {
                    [m(!ti), 0.0, 0.0, m(!vi)]
                } else {
                    [0.0; 4]
                };
                fixups.push((k, mask, ident));
            }
        }
        Unknowns { theta, vm, fixups }
    }
}

/// Rectangular voltages e = |V| cos θ, f = |V| sin θ (and cos θ, sin θ).
#[cfg(test)]
pub(crate) fn rectangular(
    vm: &[f64],
    va: &[f64],
    cs: &mut [f64],
    sn: &mut [f64],
    e: &mut [f64],
    f: &mut [f64],
) {
    for i in 0..vm.len() {
        let (s, c) = va[i].sin_cos();
        (cs[i], sn[i]) = (c, s);
        e[i] = vm[i] * c;
        f[i] = vm[i] * s;
    }
}

/// (cos δ, sin δ) of a Newton angle step. Steps are small once Newton is near the
/// solution, where the Taylor series (truncation below 1e-13 for |δ| ≤ 0.05 rad) is
/// several times cheaper than `sin_cos`; larger (or non-finite) steps call `sin_cos`.
#[inline]
pub(crate) fn step_sin_cos(d: f64) -> (f64, f64) {
    if d.abs() <= 0.05 {
        let d2 = d * d;
        let s = d * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0 * (1.0 - d2 / 42.0)));
        let c = 1.0 - d2 / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0));
        (s, c)
    } else {
        d.sin_cos()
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
        let row = y.row_ptr[i]..y.row_ptr[i + 1];
        for ((&j, &g), &b) in y.col[row.clone()]
            .iter()
            .zip(&y.g[row.clone()])
            .zip(&y.b[row])
        {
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

/// Fills the Jacobian blocks (aligned with Ybus's CSR entries) at the point (|V|, θ),
/// given as |V|, cos θ, sin θ and e, f, using the injections `p_calc`, `q_calc` of the
/// same point; then masks the rows and columns of the fixed unknowns.
#[allow(clippy::too_many_arguments)]
pub(crate) fn fill(
    y: &Ybus,
    vm: &[f64],
    cos_va: &[f64],
    sin_va: &[f64],
    e: &[f64],
    f: &[f64],
    p_calc: &[f64],
    q_calc: &[f64],
    free: &Unknowns,
    blocks: &mut [[f64; 4]],
) {
    for i in 0..y.n {
        let row = y.row_ptr[i]..y.row_ptr[i + 1];
        let (ei, fi) = (e[i], f[i]);
        let entries = y.col[row.clone()]
            .iter()
            .zip(&y.g[row.clone()])
            .zip(&y.b[row.clone()]);
        for (block, ((&j, &g), &b)) in blocks[row].iter_mut().zip(entries) {
            // V_i cos θ_ij and V_i sin θ_ij, then V_i c_ij and V_i s_ij.
            let vi_cos = ei * cos_va[j] + fi * sin_va[j];
            let vi_sin = fi * cos_va[j] - ei * sin_va[j];
            let vic = g * vi_cos + b * vi_sin;
            let vis = g * vi_sin - b * vi_cos;
            let vj = vm[j];
            *block = [vis * vj, vic, -vic * vj, vis];
        }
        // The diagonal block replaces the j = i term written above.
        let d = y.diag[i];
        let (g, b, v) = (y.g[d], y.b[d], vm[i]);
        let (p, q) = (p_calc[i], q_calc[i]);
        blocks[d] = [-q - b * v * v, p / v + g * v, p - g * v * v, q / v - b * v];
    }
    for &(k, mask, ident) in &free.fixups {
        let blk = &mut blocks[k];
        for a in 0..4 {
            blk[a] = blk[a] * mask[a] + ident[a];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::network::{BusKind, Network};
    use crate::grid::ybus::{branch_admittances, Ybus};

    /// A meshed 4-bus case with everything the model handles: a tap and phase shift,
    /// line charging, a bus shunt, a PV bus.
    const CASE: &str = "mpc.baseMVA = 10;
mpc.bus = [1 3 0 0 0 0 1 1 0 12 1 1.1 0.9; 2 1 0.4 0.2 0.1 0.3 1 1 0 12 1 1.1 0.9;
 3 2 0.2 0.1 0 0 1 1 0 12 1 1.1 0.9; 4 1 0.3 0.25 0 -0.2 1 1 0 12 1 1.1 0.9];
mpc.gen = [1 0 0 10 -10 1 100 1 10 0; 3 0.1 0 10 -10 0.99 100 1 10 0];
mpc.branch = [1 2 0.01 0.03 0.02 0 0 0 0.97 3 1 -360 360; 2 3 0.02 0.02 0 0 0 0 0 0 1 -360 360;
 3 4 0.015 0.01 0.01 0 0 0 0 0 1 -360 360; 4 1 0.03 0.02 0 0 0 0 1.02 0 1 -360 360];
";

    fn eval(y: &Ybus, vm: &[f64], va: &[f64], free: &Unknowns, spec: &[f64]) -> Vec<f64> {
        let n = vm.len();
        let (mut e, mut f, mut c, mut s) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        rectangular(vm, va, &mut c, &mut s, &mut e, &mut f);
        let (mut p, mut q, mut out) = (vec![0.0; n], vec![0.0; n], vec![0.0; 2 * n]);
        mismatch(
            y,
            &e,
            &f,
            &spec[..n],
            &spec[n..],
            free,
            &mut p,
            &mut q,
            &mut out,
        );
        out
    }

    #[test]
    fn small_step_rotation_is_exact_to_rounding() {
        for d in [0.0, 1e-9, -3e-4, 0.01, -0.05, 0.049, 0.3, -2.0] {
            let (s, c) = step_sin_cos(d);
            assert!(
                (s - d.sin()).abs() < 1e-15 && (c - d.cos()).abs() < 1e-15,
                "{d}"
            );
        }
    }

    #[test]
    #[allow(clippy::needless_range_loop)] // row/column indices are the point here
    fn jacobian_matches_finite_differences() {
        let net = Network::from_case_str(CASE, "fd.m").unwrap().network;
        let y = Ybus::build(&net, &branch_admittances(&net));
        let free = Unknowns::new(
            net.buses.iter().map(|b| b.kind != BusKind::Slack).collect(),
            net.buses.iter().map(|b| b.kind == BusKind::Pq).collect(),
            &y,
        );
        let n = net.n_buses();
        let spec = vec![0.05; 2 * n];
        let vm = vec![1.0, 0.96, 0.99, 0.93];
        let va = vec![0.0, -0.05, -0.02, -0.08];
        let (mut e, mut f, mut c, mut s) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        rectangular(&vm, &va, &mut c, &mut s, &mut e, &mut f);
        let (mut p, mut q, mut out) = (vec![0.0; n], vec![0.0; n], vec![0.0; 2 * n]);
        mismatch(
            &y,
            &e,
            &f,
            &spec[..n],
            &spec[n..],
            &free,
            &mut p,
            &mut q,
            &mut out,
        );
        let mut blocks = vec![[0.0; 4]; y.col.len()];
        fill(&y, &vm, &c, &s, &e, &f, &p, &q, &free, &mut blocks);
        // Dense J from the blocks, then compare with central differences column by column.
        let mut jac = vec![vec![0.0; 2 * n]; 2 * n];
        for i in 0..n {
            for k in y.row_ptr[i]..y.row_ptr[i + 1] {
                let j = y.col[k];
                for (r, c, v) in [(0, 0, 0), (0, 1, 1), (1, 0, 2), (1, 1, 3)] {
                    jac[2 * i + r][2 * j + c] = blocks[k][v];
                }
            }
        }
        let h = 1e-6;
        for j in 0..n {
            for (c, is_free) in [(0, free.theta[j]), (1, free.vm[j])] {
                let col = 2 * j + c;
                if !is_free {
                    // Fixed unknown: identity row, zero column elsewhere.
                    for r in 0..2 * n {
                        assert_eq!(jac[r][col], if r == col { 1.0 } else { 0.0 });
                        assert_eq!(jac[col][r], if r == col { 1.0 } else { 0.0 });
                    }
                    continue;
                }
                let (mut vp, mut vn, mut ap, mut an) =
                    (vm.clone(), vm.clone(), va.clone(), va.clone());
                if c == 0 {
                    ap[j] += h;
                    an[j] -= h;
                } else {
                    vp[j] += h;
                    vn[j] -= h;
                }
                let fp = eval(&y, &vp, &ap, &free, &spec);
                let fn_ = eval(&y, &vn, &an, &free, &spec);
                for r in 0..2 * n {
                    let fd = (fp[r] - fn_[r]) / (2.0 * h);
                    let is_fixed_row = if r % 2 == 0 {
                        !free.theta[r / 2]
                    } else {
                        !free.vm[r / 2]
                    };
                    if is_fixed_row {
                        continue;
                    }
                    assert!(
                        (fd - jac[r][col]).abs() < 1e-6 * (1.0 + fd.abs()),
                        "J[{r}][{col}] = {} vs fd {fd}",
                        jac[r][col]
                    );
                }
            }
        }
        // Not trivially zero.
        assert!(jac.iter().flatten().filter(|v| v.abs() > 1.0).count() > 10);
    }
}
