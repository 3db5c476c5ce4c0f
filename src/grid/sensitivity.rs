//! Sensitivities of the converged power flow to a bus injection: how |V|, θ and the
//! branch loadings move per MW (or MVAr) injected at one bus.
//!
//! At a converged point F(x) = calc(x) − spec = 0. Raising the specified injection of
//! bus k by δ (pu) makes F = −δ·e_k, so to first order J Δx = δ·e_k and
//! ∂x/∂spec_k = J⁻¹ e_k: one solve with the Newton Jacobian of the solution, in the
//! same block layout (rows 2k for P, 2k+1 for Q) and by the same no-fill elimination or
//! sparse LU as the Newton iteration. Fixed unknowns (slack θ and |V|, PV-bus |V|) have
//! identity rows, so their sensitivity is exactly 0.
//!
//! Branch loadings follow by the chain rule on S_f = V_f·conj(I_f), I_f = Y_ff V_f +
//! Y_ft V_t (and likewise at the to end), with dV = e^{jθ}(d|V| + j|V| dθ):
//! dS_f = dV_f·conj(I_f) + V_f·conj(Y_ff dV_f + Y_ft dV_t), and
//! d|S| = (P dP + Q dQ)/|S|. The loading the scenarios limit is max(|S_f|, |S_t|), whose
//! derivative is that of the larger end.

use super::newton::{Linear, PowerFlow};
use super::ybus::C64;
use super::{BusIdx, GridError};

/// Which injection of a bus is perturbed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Injection {
    /// Active power, per MW.
    ActiveMw,
    /// Reactive power, per MVAr.
    ReactiveMvar,
}

/// The first-order response of the power flow to one bus injection, per MW or MVAr.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct InjectionSensitivity {
    /// ∂|V_i| per bus, pu per MW (MVAr).
    pub dvm_pu: Vec<f64>,
    /// ∂θ_i per bus, rad per MW (MVAr).
    pub dva_rad: Vec<f64>,
    /// ∂ max(|S_from|, |S_to|) per branch (aligned with `network.branches`, 0 for those
    /// out of service), MVA per MW (MVAr).
    pub ds_mva: Vec<f64>,
}

impl PowerFlow {
    /// The sensitivity of the last converged solution to the injection `kind` at `bus`.
    /// `out` is resized on first use and then only overwritten. Fails with
    /// [`GridError::NotSolved`] when the last solve did not converge, and with
    /// `NotConverged` if the Jacobian of the solution is singular.
    pub fn injection_sensitivity(
        &mut self,
        bus: BusIdx,
        kind: Injection,
        out: &mut InjectionSensitivity,
    ) -> Result<(), GridError> {
        let n = self.vm.len();
        if bus.0 >= n {
            return Err(GridError::NotSolved);
        }
        let mut rhs = vec![0.0; 2 * n];
        rhs[2 * bus.0 + usize::from(kind == Injection::ReactiveMvar)] = 1.0;
        self.sensitivity_along(rhs, out)
    }

    /// The sensitivity to a pattern of injections changing together: bus i's P by
    /// `dp_mw[i]` and Q by `dq_mvar[i]` per unit of the pattern (e.g. the negated loads
    /// for "every load rises by 100 %"). Same errors as `injection_sensitivity`.
    pub fn direction_sensitivity(
        &mut self,
        dp_mw: &[f64],
        dq_mvar: &[f64],
        out: &mut InjectionSensitivity,
    ) -> Result<(), GridError> {
        let n = self.vm.len();
        let mut rhs = vec![0.0; 2 * n];
        for i in 0..n {
            rhs[2 * i] = dp_mw.get(i).copied().unwrap_or(0.0);
            rhs[2 * i + 1] = dq_mvar.get(i).copied().unwrap_or(0.0);
        }
        self.sensitivity_along(rhs, out)
    }

    /// Solves J Δx = rhs / baseMVA at the solution (rhs in MW, MVAr, block layout).
    fn sensitivity_along(
        &mut self,
        mut rhs: Vec<f64>,
        out: &mut InjectionSensitivity,
    ) -> Result<(), GridError> {
        if !self.solved {
            return Err(GridError::NotSolved);
        }
        let n = self.vm.len();
        self.fill_jacobian();
        // A fixed equation (the slack's P and Q, a PV bus's Q) does not move the
        // solution: its row is the identity with a zero right-hand side.
        for i in 0..n {
            rhs[2 * i] = if self.free.theta[i] {
                rhs[2 * i] / self.base_mva
            } else {
                0.0
            };
            rhs[2 * i + 1] = if self.free.vm[i] {
                rhs[2 * i + 1] / self.base_mva
            } else {
                0.0
            };
        }
        let solved = match &mut self.linear {
            Linear::Radial(r) => r.factor_solve(&self.blocks, &mut rhs),
            Linear::Lu(lu) => lu.factor_solve(&self.blocks, &mut rhs),
        };
        if solved.is_err() {
            return Err(GridError::NotConverged {
                iterations: 0,
                max_mismatch_pu: f64::INFINITY,
            });
        }
        out.dvm_pu.resize(n, 0.0);
        out.dva_rad.resize(n, 0.0);
        for i in 0..n {
            out.dva_rad[i] = rhs[2 * i];
            out.dvm_pu[i] = rhs[2 * i + 1];
        }
        self.branch_loading_derivative(&out.dvm_pu, &out.dva_rad, &mut out.ds_mva);
        Ok(())
    }

    /// d max(|S_f|, |S_t|) per branch (MVA) for a change (d|V|, dθ) of the solution.
    fn branch_loading_derivative(&self, dvm: &[f64], dva: &[f64], ds_mva: &mut Vec<f64>) {
        ds_mva.resize(self.branch_y.len(), 0.0);
        let dv = |i: usize| {
            // dV = e^{jθ}(d|V| + j|V| dθ) = (cos θ d|V| − f dθ) + j(sin θ d|V| + e dθ).
            C64::new(
                self.cos_va[i] * dvm[i] - self.f[i] * dva[i],
                self.sin_va[i] * dvm[i] + self.e[i] * dva[i],
            )
        };
        for (br, ds) in self.branch_y.iter().zip(ds_mva.iter_mut()) {
            if !br.in_service {
                *ds = 0.0;
                continue;
            }
            let vf = C64::new(self.e[br.from], self.f[br.from]);
            let vt = C64::new(self.e[br.to], self.f[br.to]);
            let (dvf, dvt) = (dv(br.from), dv(br.to));
            let end = |v: C64, i: C64, dv: C64, di: C64| {
                let s = v.mul(i.conj());
                let d = dv.mul(i.conj()).add(v.mul(di.conj()));
                let mag = s.re.hypot(s.im);
                let dmag = if mag > 0.0 {
                    (s.re * d.re + s.im * d.im) / mag
                } else {
                    d.re.hypot(d.im)
                };
                (mag, dmag)
            };
            let i_f = br.ff.mul(vf).add(br.ft.mul(vt));
            let i_t = br.tf.mul(vf).add(br.tt.mul(vt));
            let di_f = br.ff.mul(dvf).add(br.ft.mul(dvt));
            let di_t = br.tf.mul(dvf).add(br.tt.mul(dvt));
            let (sf, dsf) = end(vf, i_f, dvf, di_f);
            let (st, dst) = end(vt, i_t, dvt, di_t);
            *ds = if sf >= st { dsf } else { dst } * self.base_mva;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{LinearSolver, Network, PfOptions, Start};

    fn ieee33() -> Network {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/cases/ieee33/case33bw.m");
        Network::from_case_file(std::path::Path::new(path))
            .unwrap()
            .network
    }

    /// Central finite differences of the full power flow (solved to 1e-12 pu).
    fn finite_difference(
        net: &Network,
        solver: LinearSolver,
        bus: usize,
        kind: Injection,
        h: f64,
    ) -> (Vec<f64>, Vec<f64>) {
        let opts = PfOptions {
            tolerance_pu: 1e-12,
            max_iterations: 30,
        };
        let at = |delta: f64| {
            let mut pf = PowerFlow::with_linear_solver(net, opts, solver).unwrap();
            let (p, q) = pf.generation_mut();
            match kind {
                Injection::ActiveMw => p[bus] += delta,
                Injection::ReactiveMvar => q[bus] += delta,
            }
            pf.solve(Start::Flat).unwrap();
            let s: Vec<f64> = pf.branch_flows().iter().map(|b| b.s_max_mva()).collect();
            (pf.vm_pu().to_vec(), s)
        };
        let (vp, sp) = at(h);
        let (vm, sm) = at(-h);
        let d = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y) / (2.0 * h)).collect();
        (d(&vp, &vm), d(&sp, &sm))
    }

    #[test]
    fn voltage_and_loading_sensitivities_match_finite_differences() {
        let net = ieee33();
        for solver in [LinearSolver::Radial, LinearSolver::SparseLu] {
            let mut pf = PowerFlow::with_linear_solver(&net, PfOptions::default(), solver).unwrap();
            pf.solve(Start::Flat).unwrap();
            let mut sens = InjectionSensitivity::default();
            // Bus 18 (end of the main lateral) and bus 25: P and Q.
            for (bus, kind) in [
                (17, Injection::ActiveMw),
                (17, Injection::ReactiveMvar),
                (24, Injection::ActiveMw),
                (24, Injection::ReactiveMvar),
            ] {
                pf.injection_sensitivity(BusIdx(bus), kind, &mut sens)
                    .unwrap();
                let (dv_fd, ds_fd) = finite_difference(&net, solver, bus, kind, 1e-4);
                for (i, (a, b)) in sens.dvm_pu.iter().zip(&dv_fd).enumerate() {
                    assert!((a - b).abs() < 1e-6, "{solver:?} bus {i}: {a} vs fd {b}");
                }
                for (k, (a, b)) in sens.ds_mva.iter().zip(&ds_fd).enumerate() {
                    assert!((a - b).abs() < 1e-5, "{solver:?} branch {k}: {a} vs fd {b}");
                }
                // Injecting at the far end raises the voltage there.
                assert!(sens.dvm_pu[bus] > 1e-3, "{}", sens.dvm_pu[bus]);
                assert_eq!(sens.dvm_pu[net.slack.0], 0.0);
            }
        }
    }

    #[test]
    fn a_direction_is_the_sum_of_its_injections() {
        let net = ieee33();
        let mut pf = PowerFlow::new(&net, PfOptions::default()).unwrap();
        pf.solve(Start::Flat).unwrap();
        let n = net.n_buses();
        let (mut dp, mut dq) = (vec![0.0; n], vec![0.0; n]);
        (dp[17], dq[17], dp[24]) = (-0.3, 0.2, 0.5);
        let mut along = InjectionSensitivity::default();
        pf.direction_sensitivity(&dp, &dq, &mut along).unwrap();
        let mut one = InjectionSensitivity::default();
        let mut sum = vec![0.0; n];
        for (bus, kind, w) in [
            (17, Injection::ActiveMw, -0.3),
            (17, Injection::ReactiveMvar, 0.2),
            (24, Injection::ActiveMw, 0.5),
        ] {
            pf.injection_sensitivity(BusIdx(bus), kind, &mut one)
                .unwrap();
            for (s, d) in sum.iter_mut().zip(&one.dvm_pu) {
                *s += w * d;
            }
        }
        for (a, b) in along.dvm_pu.iter().zip(&sum) {
            assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        }
    }

    #[test]
    fn an_unsolved_power_flow_has_no_sensitivity() {
        let net = ieee33();
        let mut pf = PowerFlow::new(&net, PfOptions::default()).unwrap();
        let mut sens = InjectionSensitivity::default();
        let err = pf
            .injection_sensitivity(BusIdx(3), Injection::ActiveMw, &mut sens)
            .unwrap_err();
        assert!(matches!(err, GridError::NotSolved), "{err}");
    }
}
