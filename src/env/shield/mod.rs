//! A safety layer on the AC power flow: every proposed action is checked with the
//! step's power flow before it is applied, and corrected when a bus would leave
//! [v_min, v_max] or a branch would exceed s_max (after Dalal et al. 2018, "Safe
//! exploration in continuous action spaces", with their learned linear constraint model
//! replaced by the AC power flow and its Jacobian).
//!
//! What the shield knows of the step is what the policy's observation holds: the bus
//! loads of the step (noise included), the available PV power, the DG powers of the
//! previous step (the ramp window) and the batteries' SOC, plus the day's tariff for the
//! cost it reports. It keeps its own [`PowerFlow`], warm-started from its last solve.
//!
//! The correction, in the action space [−1, 1]^n (so that a move of every device is
//! measured on its own range):
//!
//! 1. The proposal is first clipped as the environment would clip it (ramp window, SOC
//!    band, inverter circle): x₀. If the power flow of x₀ is inside every limit, the
//!    action passes unchanged.
//! 2. Otherwise, in stages (reactive power of the PV inverters and DGs first, then the
//!    DGs' active power, then the batteries), each stage adding its devices to the free
//!    variables: linearise the voltages and branch loadings at the current point with
//!    the sensitivities of the Newton Jacobian (`grid::InjectionSensitivity`), find the
//!    point nearest to x₀ whose linearised voltages lie in [v_min + m, v_max − m] and
//!    loadings below s_max·(1 − m_s), inside the device windows ([`projection`]);
//!    re-check it with the full power flow; repeat from there (a Gauss–Newton
//!    projection) for a bounded number of iterations.
//! 3. The first corrected point inside every limit is applied. If none is found, the
//!    least-violating point seen is applied and the decision says it is not safe.
//!
//! Per step the [`ShieldDecision`] says whether the shield intervened, why (the worst
//! violation of the proposal), at which stage it succeeded, how far it moved the action
//! (Euclidean distance in the action space) and what that did to the step's cost.

mod policy;
pub mod projection;

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::grid::{BusIdx, Injection, InjectionSensitivity, PfOptions, PowerFlow, Start};

use super::adn::AdnEnv;
use super::cost::step_cost;
use super::error::EnvError;
use super::mapping::{inverse_affine, DeviceState, Setpoints};
use super::scenario::Scenario;
use projection::{nearest_point, HalfSpace};

pub use policy::{ShieldSummary, ShieldedPolicy};

/// The shield's settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ShieldConfig {
    /// How far inside [v_min, v_max] the projection aims (pu); the check itself uses
    /// the band. Absorbs the linearisation error so that one iteration usually suffices.
    pub margin_vm_pu: f64,
    /// The same for branch loadings, as a fraction of s_max.
    pub margin_s_frac: f64,
    /// Linearise–project–check iterations per stage.
    pub iterations_per_stage: usize,
}

impl Default for ShieldConfig {
    fn default() -> Self {
        ShieldConfig {
            margin_vm_pu: 1e-4,
            margin_s_frac: 1e-3,
            iterations_per_stage: 6,
        }
    }
}

/// The device groups, in the order the shield frees them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ShieldStage {
    /// Reactive power of the PV inverters and the DGs.
    Reactive,
    /// … and the DGs' active power.
    DgActive,
    /// … and the batteries' power.
    Battery,
}

impl ShieldStage {
    pub const ALL: [ShieldStage; 3] = [
        ShieldStage::Reactive,
        ShieldStage::DgActive,
        ShieldStage::Battery,
    ];
}

/// The worst violation of the proposed action.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ShieldReason {
    Undervoltage {
        bus: u32,
        vm_pu: f64,
    },
    Overvoltage {
        bus: u32,
        vm_pu: f64,
    },
    BranchOverload {
        from_bus: u32,
        to_bus: u32,
        s_mva: f64,
    },
    /// The proposal's power flow did not converge.
    PowerFlowFailed,
}

/// What the shield did with one proposed action.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ShieldDecision {
    /// The applied action differs from the proposal (beyond the equipment clipping).
    pub intervened: bool,
    /// The applied action's power flow is inside every limit.
    pub safe: bool,
    pub reason: Option<ShieldReason>,
    /// The stage that found the applied action (None without intervention).
    pub stage: Option<ShieldStage>,
    /// ‖applied − proposal‖₂ in the action space, after the equipment clipping.
    pub action_distance: f64,
    /// Step cost of the applied action minus that of the proposal, k.
    pub cost_change_k: f64,
    /// Power flows solved for this decision.
    pub power_flows: usize,
}

/// What the shield reads of the environment before a step (see the module doc).
#[derive(Clone, Copy, Debug)]
pub struct StepState<'a> {
    pub pd_mw: &'a [f64],
    pub qd_mvar: &'a [f64],
    pub dg_p_prev_mw: &'a [f64],
    pub soc_frac: &'a [f64],
    pub pv_available_mw: &'a [f64],
    pub buy_per_kwh: f64,
    pub sell_per_kwh: f64,
}

impl<'a> StepState<'a> {
    /// The state before the environment's next step.
    pub fn of(env: &'a AdnEnv) -> StepState<'a> {
        let (pd_mw, qd_mvar) = env.loads_mw();
        let t = env.step_index();
        let price = |p: &[f64]| p.get(t).or(p.last()).copied().unwrap_or(0.0);
        StepState {
            pd_mw,
            qd_mvar,
            dg_p_prev_mw: &env.last_setpoints().dg_p_mw,
            soc_frac: env.soc_frac(),
            pv_available_mw: env.pv_available_mw(),
            buy_per_kwh: price(&env.profile().buy_price_per_kwh),
            sell_per_kwh: price(&env.profile().sell_price_per_kwh),
        }
    }
}

/// One action component the shield may move.
#[derive(Clone, Copy, Debug)]
struct Control {
    slot: usize,
    bus: BusIdx,
    injection: Injection,
    stage: ShieldStage,
    /// MW (MVAr) per unit of action.
    per_action: f64,
}

/// The outcome of one power flow of a candidate action.
#[derive(Clone, Copy, Debug)]
struct Check {
    converged: bool,
    /// Σ voltage excess outside the band (pu) + Σ branch excess over s_max (fraction);
    /// 0 exactly when every limit holds, ∞ when the power flow failed.
    excess: f64,
    worst: Option<ShieldReason>,
    cost_k: f64,
}

/// The safety layer of one scenario (see the module doc). Allocates in `new` only,
/// apart from the small vectors of a correction.
pub struct Shield {
    scenario: Arc<Scenario>,
    pf: PowerFlow,
    config: ShieldConfig,
    controls: Vec<Control>,
    in_service: Vec<usize>,
    sensitivity: Vec<InjectionSensitivity>,
    setpoints: Setpoints,
}

impl Shield {
    pub fn new(scenario: Arc<Scenario>, config: ShieldConfig) -> Result<Shield, EnvError> {
        let net = &scenario.network;
        let pf = PowerFlow::new(net, PfOptions::default()).map_err(EnvError::PowerFlow)?;
        let dev = &scenario.devices;
        let mut controls = Vec::new();
        let mut add = |slot, bus, injection, stage, per_action| {
            controls.push(Control {
                slot,
                bus,
                injection,
                stage,
                per_action,
            })
        };
        for (k, d) in dev.dgs.iter().enumerate() {
            let half_q = 0.5 * (d.q_max_mvar - d.q_min_mvar);
            add(
                dev.dg_q_slot(k),
                d.bus,
                Injection::ReactiveMvar,
                ShieldStage::Reactive,
                half_q,
            );
        }
        for (k, p) in dev.pvs.iter().enumerate() {
            add(
                dev.pv_q_slot(k),
                p.bus,
                Injection::ReactiveMvar,
                ShieldStage::Reactive,
                p.s_max_mva,
            );
        }
        for (k, d) in dev.dgs.iter().enumerate() {
            let half_p = 0.5 * (d.p_max_mw - d.p_min_mw);
            add(
                dev.dg_p_slot(k),
                d.bus,
                Injection::ActiveMw,
                ShieldStage::DgActive,
                half_p,
            );
        }
        for (k, b) in dev.batteries.iter().enumerate() {
            let half_p = 0.5 * (b.p_max_mw - b.p_min_mw);
            add(
                dev.bess_slot(k),
                b.bus,
                Injection::ActiveMw,
                ShieldStage::Battery,
                half_p,
            );
        }
        let in_service = (0..net.n_branches())
            .filter(|&k| net.branches[k].in_service)
            .collect();
        Ok(Shield {
            sensitivity: vec![InjectionSensitivity::default(); controls.len()],
            setpoints: dev.zero_setpoints(),
            controls,
            in_service,
            pf,
            config,
            scenario,
        })
    }

    pub fn config(&self) -> ShieldConfig {
        self.config
    }

    /// Checks `action` against the step's power flow and corrects it in place when it
    /// violates (see the module doc). `action` has the environment's action length.
    pub fn apply(&mut self, state: &StepState<'_>, action: &mut [f64]) -> ShieldDecision {
        let x0 = self.clipped_action(state, action);
        let (lo, hi) = self.windows(state);
        let first = self.check(state, &x0);
        let mut decision = ShieldDecision {
            safe: first.excess == 0.0,
            reason: first.worst,
            power_flows: 1,
            ..ShieldDecision::default()
        };
        if decision.safe {
            return decision;
        }
        let mut best = (first.excess, x0.clone(), first.cost_k, None);
        let mut x = x0.clone();
        // The point of the power flow's current solution (None after a failed solve).
        let mut solved_at = first.converged.then(|| x0.clone());
        if !first.converged {
            // No linearisation at a point without a solution: restart from the
            // middle of every window.
            for (c, (l, h)) in self.controls.iter().zip(lo.iter().zip(&hi)) {
                x[c.slot] = 0.5 * (l + h);
            }
            let mid = self.check(state, &x);
            decision.power_flows += 1;
            if !mid.converged {
                return decision;
            }
            solved_at = Some(x.clone());
            best = (
                mid.excess,
                x.clone(),
                mid.cost_k,
                Some(ShieldStage::Reactive),
            );
        }
        'stages: for stage in ShieldStage::ALL {
            // Each stage starts from the best point so far, linearised there.
            x.clone_from(&best.1);
            if solved_at.as_deref() != Some(&x[..]) {
                self.check(state, &x);
                decision.power_flows += 1;
                solved_at = Some(x.clone());
            }
            for _ in 0..self.config.iterations_per_stage {
                let Some(z) = self.project(stage, &x0, &x, &lo, &hi) else {
                    break;
                };
                let next = self.check(state, &z);
                decision.power_flows += 1;
                solved_at = next.converged.then(|| z.clone());
                if !next.converged {
                    break;
                }
                let dist = distance(&z, &x0);
                let best_dist = distance(&best.1, &x0);
                let found_safe = best.0 == 0.0;
                if next.excess < best.0 || (next.excess == 0.0 && dist < best_dist) {
                    best = (next.excess, z.clone(), next.cost_k, Some(stage));
                }
                // Once safe, go on linearising at the safe point, where the model is
                // accurate, to come nearer to the proposal; stop when that no longer
                // helps (an unsafe point, or a gain below 1e-6).
                if found_safe && (next.excess > 0.0 || best_dist - dist < 1e-6) {
                    break 'stages;
                }
                let moved = distance(&z, &x);
                x = z;
                if moved < 1e-10 {
                    break;
                }
            }
            if best.0 == 0.0 {
                break;
            }
        }
        let (excess, applied, cost_k, stage) = best;
        decision.intervened = true;
        decision.safe = excess == 0.0;
        decision.stage = stage;
        decision.action_distance = distance(&applied, &x0);
        decision.cost_change_k = cost_k - first.cost_k;
        action.copy_from_slice(&applied);
        decision
    }

    /// The action the environment would really apply: each component moved into its
    /// equipment window (eqs. 9–15) and mapped back to [−1, 1].
    fn clipped_action(&mut self, state: &StepState<'_>, action: &[f64]) -> Vec<f64> {
        let dev = &self.scenario.devices;
        let sp = &mut self.setpoints;
        dev.action_to_setpoints(action, sp);
        dev.clip(&device_state(state), self.scenario.dt_h, sp);
        let mut x = action.to_vec();
        dev.setpoints_to_action(sp, &mut x);
        x
    }

    /// Each control's window in action units, in the order of `self.controls`.
    fn windows(&self, state: &StepState<'_>) -> (Vec<f64>, Vec<f64>) {
        let dev = &self.scenario.devices;
        let dt_h = self.scenario.dt_h;
        let mut lo = Vec::with_capacity(self.controls.len());
        let mut hi = Vec::with_capacity(self.controls.len());
        let nd = dev.dgs.len();
        let nb = dev.batteries.len();
        for c in &self.controls {
            let (l, h) = if c.slot < nd {
                let d = &dev.dgs[c.slot];
                let (a, b) = d.p_window_mw(state.dg_p_prev_mw[c.slot]);
                (
                    inverse_affine(a, d.p_min_mw, d.p_max_mw),
                    inverse_affine(b, d.p_min_mw, d.p_max_mw),
                )
            } else if c.slot < 2 * nd {
                (-1.0, 1.0)
            } else if c.slot < 2 * nd + nb {
                let k = c.slot - 2 * nd;
                let b = &dev.batteries[k];
                let (a, h) = b.p_window_mw(state.soc_frac[k], dt_h);
                (
                    inverse_affine(a, b.p_min_mw, b.p_max_mw),
                    inverse_affine(h, b.p_min_mw, b.p_max_mw),
                )
            } else {
                let k = c.slot - 2 * nd - nb;
                let p = &dev.pvs[k];
                let q = p.q_limit_mvar(state.pv_available_mw[k]);
                (
                    inverse_affine(-q, -p.s_max_mva, p.s_max_mva),
                    inverse_affine(q, -p.s_max_mva, p.s_max_mva),
                )
            };
            lo.push(l.min(h));
            hi.push(h.max(l));
        }
        (lo, hi)
    }

    /// The power flow of action `x` (inside its windows) for the step of `state`.
    fn check(&mut self, state: &StepState<'_>, x: &[f64]) -> Check {
        let scn = Arc::clone(&self.scenario);
        let dev = &scn.devices;
        dev.action_to_setpoints(x, &mut self.setpoints);
        dev.clip(&device_state(state), scn.dt_h, &mut self.setpoints);
        let (pd, qd) = self.pf.demand_mut();
        pd.copy_from_slice(state.pd_mw);
        qd.copy_from_slice(state.qd_mvar);
        let (pg, qg) = self.pf.generation_mut();
        pg.fill(0.0);
        qg.fill(0.0);
        dev.add_injections(&self.setpoints, pg, qg);
        let generated_mw: f64 = pg.iter().sum();
        let cost = |p0_mw: f64, sp: &Setpoints| {
            let c = step_cost(
                &dev.dgs,
                &dev.batteries,
                sp,
                p0_mw,
                state.buy_per_kwh,
                state.sell_per_kwh,
                scn.dt_h,
            );
            c.total_k()
        };
        if self.pf.solve(Start::Warm).is_err() {
            // The environment's rule for a failed step: the lossless import estimate.
            let p0 = state.pd_mw.iter().sum::<f64>() - generated_mw;
            return Check {
                converged: false,
                excess: f64::INFINITY,
                worst: Some(ShieldReason::PowerFlowFailed),
                cost_k: cost(p0, &self.setpoints),
            };
        }
        let net = &scn.network;
        let (v_min, v_max, s_max) = (scn.v_min_pu, scn.v_max_pu, scn.s_max_mva);
        let mut excess = 0.0;
        let mut worst: Option<(f64, ShieldReason)> = None;
        let mut note = |amount: f64, reason: ShieldReason| {
            excess += amount;
            if worst.is_none_or(|(w, _)| amount > w) {
                worst = Some((amount, reason));
            }
        };
        for (i, &v) in self.pf.vm_pu().iter().enumerate() {
            let bus = net.buses[i].id.0;
            if v < v_min {
                note(v_min - v, ShieldReason::Undervoltage { bus, vm_pu: v });
            } else if v > v_max {
                note(v - v_max, ShieldReason::Overvoltage { bus, vm_pu: v });
            }
        }
        let flows = self.pf.branch_flows();
        for &k in &self.in_service {
            let s = flows[k].s_max_mva();
            if s > s_max {
                let br = &net.branches[k];
                let (from_bus, to_bus) = (net.buses[br.from.0].id.0, net.buses[br.to.0].id.0);
                note(
                    (s - s_max) / s_max,
                    ShieldReason::BranchOverload {
                        from_bus,
                        to_bus,
                        s_mva: s,
                    },
                );
            }
        }
        Check {
            converged: true,
            excess,
            worst: worst.map(|(_, r)| r),
            cost_k: cost(self.pf.slack_power().0, &self.setpoints),
        }
    }

    /// One projection of stage `stage` from the point `x` (the power flow's current
    /// solution) towards the proposal `x0`; None when the sensitivities cannot be had.
    fn project(
        &mut self,
        stage: ShieldStage,
        x0: &[f64],
        x: &[f64],
        lo: &[f64],
        hi: &[f64],
    ) -> Option<Vec<f64>> {
        let m = self.controls.len();
        for (c, s) in self.controls.iter().zip(self.sensitivity.iter_mut()) {
            if c.stage <= stage {
                self.pf.injection_sensitivity(c.bus, c.injection, s).ok()?;
            }
        }
        let free = |c: &Control| c.stage <= stage;
        // Variables: the controls; a control of a later stage is held at x.
        let z0: Vec<f64> = self
            .controls
            .iter()
            .map(|c| if free(c) { x0[c.slot] } else { x[c.slot] })
            .collect();
        let xc: Vec<f64> = self.controls.iter().map(|c| x[c.slot]).collect();
        let (mut zlo, mut zhi) = (lo.to_vec(), hi.to_vec());
        for (k, c) in self.controls.iter().enumerate() {
            if !free(c) {
                (zlo[k], zhi[k]) = (xc[k], xc[k]);
            }
        }
        let scn = &self.scenario;
        let cfg = self.config;
        let mut rows = Vec::new();
        // Linearised: y(z) = y(x) + g·(z − x) within its limit, as g·z ≤ limit − y + g·x.
        let mut limit = |g: Vec<f64>, y: f64, bound: f64| {
            let gx: f64 = g.iter().zip(&xc).map(|(a, b)| a * b).sum();
            rows.push(HalfSpace {
                h: bound - y + gx,
                g,
            });
        };
        let near_vm = 0.005;
        for (i, &v) in self.pf.vm_pu().iter().enumerate() {
            let g: Vec<f64> = (0..m)
                .map(|k| {
                    self.sensitivity[k].dvm_pu.get(i).copied().unwrap_or(0.0)
                        * self.controls[k].per_action
                })
                .collect();
            if v < scn.v_min_pu + cfg.margin_vm_pu + near_vm {
                limit(
                    g.iter().map(|a| -a).collect(),
                    -v,
                    -(scn.v_min_pu + cfg.margin_vm_pu),
                );
            }
            if v > scn.v_max_pu - cfg.margin_vm_pu - near_vm {
                limit(g, v, scn.v_max_pu - cfg.margin_vm_pu);
            }
        }
        let flows = self.pf.branch_flows();
        let s_bound = scn.s_max_mva * (1.0 - cfg.margin_s_frac);
        for &br in &self.in_service {
            let s = flows[br].s_max_mva();
            if s > 0.8 * scn.s_max_mva {
                let g = (0..m)
                    .map(|k| {
                        self.sensitivity[k].ds_mva.get(br).copied().unwrap_or(0.0)
                            * self.controls[k].per_action
                    })
                    .collect();
                limit(g, s, s_bound);
            }
        }
        let z = nearest_point(&z0, &rows, &zlo, &zhi);
        let mut out = x.to_vec();
        for (c, v) in self.controls.iter().zip(z) {
            out[c.slot] = v;
        }
        Some(out)
    }
}

fn device_state<'a>(state: &StepState<'a>) -> DeviceState<'a> {
    DeviceState {
        dg_p_prev_mw: state.dg_p_prev_mw,
        soc_frac: state.soc_frac,
        pv_available_mw: state.pv_available_mw,
    }
}

fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}
