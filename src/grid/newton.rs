//! The power-flow solver object: built once per network, solved many times.
//!
//! Polar Newton–Raphson (MATPOWER `newtonpf`): with F(x) the mismatch of
//! `jacobian.rs` and J = ∂F/∂x, each iteration solves J Δx = −F and updates
//! θ ← θ + Δθ, |V| ← |V| + Δ|V|, until max |F| ≤ tolerance (1e-8 pu by default).
//! The linear solve is the no-fill tree elimination (`radial.rs`) on radial feeders and
//! faer's sparse LU (`lu.rs`) otherwise; both reuse a pattern analysed in `new`.
//! `solve` allocates nothing: every buffer is sized in `new`.

use super::flows::{self, BranchFlow};
use super::jacobian::{self, Unknowns};
use super::lu::GeneralLu;
use super::network::{BusKind, Network};
use super::radial::RadialPattern;
use super::ybus::{branch_admittances, BranchY, Ybus};
use super::GridError;

/// Newton–Raphson settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PfOptions {
    /// Largest |ΔP|, |ΔQ| (pu on baseMVA) accepted as converged.
    pub tolerance_pu: f64,
    /// Newton iterations before giving up.
    pub max_iterations: usize,
}

impl Default for PfOptions {
    fn default() -> Self {
        PfOptions {
            tolerance_pu: 1e-8,
            max_iterations: 20,
        }
    }
}

/// Where Newton–Raphson starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Start {
    /// |V| = 1 pu at PQ buses, the set-point at PV and slack buses, all angles at the
    /// slack's angle.
    Flat,
    /// The last converged solution (a flat start if there is none).
    Warm,
}

/// How a converged solve went.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Convergence {
    pub iterations: usize,
    pub max_mismatch_pu: f64,
}

/// Which linear solver a `PowerFlow` uses for J Δx = −F.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LinearSolver {
    /// Leaves-to-root block elimination; only for radial networks.
    Radial,
    /// faer's general sparse LU with partial pivoting.
    SparseLu,
}

#[derive(Clone, Debug)]
pub(super) enum Linear {
    Radial(RadialPattern),
    Lu(Box<GeneralLu>),
}

/// Built once per network; re-solved many times without allocating.
#[derive(Clone, Debug)]
pub struct PowerFlow {
    options: PfOptions,
    pub(super) base_mva: f64,
    slack: usize,
    ybus: Ybus,
    pub(super) branch_y: Vec<BranchY>,
    pub(super) free: Unknowns,
    /// |V| of the flat start: 1 at PQ buses, the generator set-point elsewhere.
    vm_flat: Vec<f64>,
    va_flat_rad: f64,
    /// The case's own generators (MW, MVAr) per bus.
    case_pg_mw: Vec<f64>,
    case_qg_mvar: Vec<f64>,
    demand_p_mw: Vec<f64>,
    demand_q_mvar: Vec<f64>,
    gen_p_mw: Vec<f64>,
    gen_q_mvar: Vec<f64>,
    p_spec: Vec<f64>,
    q_spec: Vec<f64>,
    pub(super) vm: Vec<f64>,
    va: Vec<f64>,
    /// cos θ, sin θ and the rectangular voltages e = |V| cos θ, f = |V| sin θ.
    pub(super) cos_va: Vec<f64>,
    pub(super) sin_va: Vec<f64>,
    pub(super) e: Vec<f64>,
    pub(super) f: Vec<f64>,
    p_calc: Vec<f64>,
    q_calc: Vec<f64>,
    rhs: Vec<f64>,
    pub(super) blocks: Vec<[f64; 4]>,
    pub(super) linear: Linear,
    flows: Vec<BranchFlow>,
    losses: (f64, f64),
    slack_power: (f64, f64),
    pub(super) solved: bool,
}

impl PowerFlow {
    /// Builds Ybus, the Jacobian pattern and the linear solver (the radial elimination
    /// when the in-service network is a tree, faer's sparse LU otherwise).
    pub fn new(net: &Network, options: PfOptions) -> Result<Self, GridError> {
        Self::build(net, options, None)
    }

    /// As `new`, with the linear solver chosen by the caller (e.g. to check one
    /// against the other). `Radial` on a meshed network is an error.
    pub fn with_linear_solver(
        net: &Network,
        options: PfOptions,
        solver: LinearSolver,
    ) -> Result<Self, GridError> {
        Self::build(net, options, Some(solver))
    }

    fn build(
        net: &Network,
        options: PfOptions,
        solver: Option<LinearSolver>,
    ) -> Result<Self, GridError> {
        super::network::validate(net)?;
        let n = net.buses.len();
        let branch_y = branch_admittances(net);
        let ybus = Ybus::build(net, &branch_y);
        let slack = net.slack.0;
        let linear = match solver {
            Some(LinearSolver::SparseLu) => None,
            _ => RadialPattern::analyse(&ybus, slack).map(Linear::Radial),
        };
        let linear = match (linear, solver) {
            (Some(l), _) => l,
            (None, Some(LinearSolver::Radial)) => {
                return Err(GridError::InvalidNetwork(format!(
                    "{}: the radial solver needs a radial network, this one has loops",
                    net.name
                )))
            }
            (None, _) => Linear::Lu(Box::new(GeneralLu::analyse(&ybus).ok_or_else(|| {
                GridError::InvalidNetwork("sparse LU analysis of the Jacobian failed".into())
            })?)),
        };

        let mut vm_flat = vec![1.0; n];
        let mut case_pg_mw = vec![0.0; n];
        let mut case_qg_mvar = vec![0.0; n];
        let mut has_gen_v = vec![false; n];
        for g in net.gens.iter().filter(|g| g.in_service) {
            let i = g.bus.0;
            case_pg_mw[i] += g.pg_mw;
            case_qg_mvar[i] += g.qg_mvar;
            if net.buses[i].kind != BusKind::Pq && !has_gen_v[i] {
                vm_flat[i] = g.vg_pu;
                has_gen_v[i] = true;
            }
        }
        // A slack without a generator holds the bus's own Vm.
        if !has_gen_v[slack] {
            vm_flat[slack] = net.buses[slack].vm_pu;
        }
        let free = Unknowns::new(
            net.buses.iter().map(|b| b.kind != BusKind::Slack).collect(),
            net.buses.iter().map(|b| b.kind == BusKind::Pq).collect(),
            &ybus,
        );
        let nnz = ybus.col.len();
        let mut pf = PowerFlow {
            options,
            base_mva: net.base_mva,
            slack,
            free,
            vm_flat,
            va_flat_rad: net.buses[slack].va_deg.to_radians(),
            case_pg_mw,
            case_qg_mvar,
            demand_p_mw: net.buses.iter().map(|b| b.pd_mw).collect(),
            demand_q_mvar: net.buses.iter().map(|b| b.qd_mvar).collect(),
            gen_p_mw: vec![0.0; n],
            gen_q_mvar: vec![0.0; n],
            p_spec: vec![0.0; n],
            q_spec: vec![0.0; n],
            vm: vec![0.0; n],
            va: vec![0.0; n],
            cos_va: vec![0.0; n],
            sin_va: vec![0.0; n],
            e: vec![0.0; n],
            f: vec![0.0; n],
            p_calc: vec![0.0; n],
            q_calc: vec![0.0; n],
            rhs: vec![0.0; 2 * n],
            blocks: vec![[0.0; 4]; nnz],
            linear,
            flows: vec![BranchFlow::default(); net.branches.len()],
            losses: (0.0, 0.0),
            slack_power: (0.0, 0.0),
            solved: false,
            ybus,
            branch_y,
        };
        pf.reset_flat();
        Ok(pf)
    }

    /// The linear solver in use.
    pub fn linear_solver(&self) -> LinearSolver {
        match self.linear {
            Linear::Radial(_) => LinearSolver::Radial,
            Linear::Lu(_) => LinearSolver::SparseLu,
        }
    }

    /// Bus demand (MW, MVAr) per BusIdx; starts as the case's Pd/Qd.
    pub fn demand_mut(&mut self) -> (&mut [f64], &mut [f64]) {
        (&mut self.demand_p_mw, &mut self.demand_q_mvar)
    }

    /// Extra generation (MW, MVAr) per BusIdx (DG, PV, BESS); starts at zero.
    pub fn generation_mut(&mut self) -> (&mut [f64], &mut [f64]) {
        (&mut self.gen_p_mw, &mut self.gen_q_mvar)
    }

    fn reset_flat(&mut self) {
        self.vm.copy_from_slice(&self.vm_flat);
        self.va.fill(self.va_flat_rad);
        self.solved = false;
    }

    /// Solves the power flow. Warm = from the last converged solution (flat if none).
    /// On failure the state is reset so the next Warm start is a flat start; results
    /// then read as the flat start (finite, never NaN) with zero flows.
    pub fn solve(&mut self, start: Start) -> Result<Convergence, GridError> {
        let flat = start == Start::Flat || !self.solved;
        if flat {
            self.reset_flat();
        }
        let inv_base = 1.0 / self.base_mva;
        for i in 0..self.vm.len() {
            self.p_spec[i] =
                (self.case_pg_mw[i] + self.gen_p_mw[i] - self.demand_p_mw[i]) * inv_base;
            self.q_spec[i] =
                (self.case_qg_mvar[i] + self.gen_q_mvar[i] - self.demand_q_mvar[i]) * inv_base;
        }
        if flat {
            // Every angle is the slack's: one sin_cos instead of one per bus (the same
            // bits, a sixth of a flat solve's time on the 925-bus feeder).
            let (s, c) = self.va_flat_rad.sin_cos();
            self.cos_va.fill(c);
            self.sin_va.fill(s);
            for i in 0..self.vm.len() {
                (self.e[i], self.f[i]) = (self.vm[i] * c, self.vm[i] * s);
            }
        } else {
            for i in 0..self.vm.len() {
                let (s, c) = self.va[i].sin_cos();
                (self.cos_va[i], self.sin_va[i]) = (c, s);
                (self.e[i], self.f[i]) = (self.vm[i] * c, self.vm[i] * s);
            }
        }
        let mut iterations = 0;
        loop {
            let worst = jacobian::mismatch(
                &self.ybus,
                &self.e,
                &self.f,
                &self.p_spec,
                &self.q_spec,
                &self.free,
                &mut self.p_calc,
                &mut self.q_calc,
                &mut self.rhs,
            );
            if worst <= self.options.tolerance_pu {
                self.finish();
                return Ok(Convergence {
                    iterations,
                    max_mismatch_pu: worst,
                });
            }
            if !worst.is_finite() || iterations >= self.options.max_iterations {
                return Err(self.fail(iterations, worst));
            }
            self.fill_jacobian();
            for r in self.rhs.iter_mut() {
                *r = -*r;
            }
            let solved = match &mut self.linear {
                Linear::Radial(r) => r.factor_solve(&self.blocks, &mut self.rhs),
                Linear::Lu(lu) => lu.factor_solve(&self.blocks, &mut self.rhs),
            };
            iterations += 1;
            if solved.is_err() {
                return Err(self.fail(iterations, worst));
            }
            apply_step(
                &self.rhs,
                &mut self.va,
                &mut self.vm,
                &mut self.cos_va,
                &mut self.sin_va,
                &mut self.e,
                &mut self.f,
            );
        }
    }

    /// The Jacobian blocks at the current point (|V|, θ and the injections of the last
    /// mismatch).
    pub(super) fn fill_jacobian(&mut self) {
        jacobian::fill(
            &self.ybus,
            &self.vm,
            &self.cos_va,
            &self.sin_va,
            &self.e,
            &self.f,
            &self.p_calc,
            &self.q_calc,
            &self.free,
            &mut self.blocks,
        );
    }

    fn fail(&mut self, iterations: usize, worst: f64) -> GridError {
        self.reset_flat();
        self.flows.fill(BranchFlow::default());
        self.losses = (0.0, 0.0);
        self.slack_power = (0.0, 0.0);
        let max_mismatch_pu = if worst.is_finite() {
            worst
        } else {
            f64::INFINITY
        };
        GridError::NotConverged {
            iterations,
            max_mismatch_pu,
        }
    }

    /// Branch flows, losses and the slack injection at the converged point.
    fn finish(&mut self) {
        self.solved = true;
        self.losses = flows::branch_flows(
            &self.branch_y,
            &self.e,
            &self.f,
            self.base_mva,
            &mut self.flows,
        );
        let s = self.slack;
        self.slack_power = (
            self.p_calc[s] * self.base_mva + self.demand_p_mw[s] - self.gen_p_mw[s],
            self.q_calc[s] * self.base_mva + self.demand_q_mvar[s] - self.gen_q_mvar[s],
        );
    }

    pub fn vm_pu(&self) -> &[f64] {
        &self.vm
    }

    pub fn va_rad(&self) -> &[f64] {
        &self.va
    }

    /// Aligned with `network.branches`; zeros for branches out of service.
    pub fn branch_flows(&self) -> &[BranchFlow] {
        &self.flows
    }

    /// (p0_mw, q0_mvar) drawn from the upper grid at the slack bus.
    pub fn slack_power(&self) -> (f64, f64) {
        self.slack_power
    }

    /// Total series losses of the in-service branches (MW, MVAr).
    pub fn losses(&self) -> (f64, f64) {
        self.losses
    }

    /// Whether the last solve converged (the results describe a solution).
    pub fn is_solved(&self) -> bool {
        self.solved
    }
}

/// θ ← θ + Δθ, |V| ← |V| + Δ|V| from the solved `rhs` (Δθ, Δ|V| interleaved per bus);
/// cos θ and sin θ rotated by the step, e and f from them. Over slices rather than
/// `self`'s vectors so that the compiler keeps the pointers in registers (the loop
/// reloaded them from `self` after every store).
fn apply_step(
    rhs: &[f64],
    va: &mut [f64],
    vm: &mut [f64],
    cos_va: &mut [f64],
    sin_va: &mut [f64],
    e: &mut [f64],
    f: &mut [f64],
) {
    let buses = va
        .iter_mut()
        .zip(vm.iter_mut())
        .zip(cos_va.iter_mut().zip(sin_va.iter_mut()))
        .zip(e.iter_mut().zip(f.iter_mut()));
    for (step, (((va, vm), (cos, sin)), (e, f))) in rhs.chunks_exact(2).zip(buses) {
        let d = step[0];
        *va += d;
        *vm += step[1];
        if d != 0.0 {
            let (sd, cd) = jacobian::step_sin_cos(d);
            let (c, s) = (*cos, *sin);
            *cos = c * cd - s * sd;
            *sin = s * cd + c * sd;
        }
        *e = *vm * *cos;
        *f = *vm * *sin;
    }
}
