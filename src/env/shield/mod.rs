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
//!    band, inverter circle): x₀. If the power flow of x₀ is inside every limit (and
//!    the ramp reserve below is met), the action passes unchanged.
//! 2. Otherwise, in stages (reactive power of the PV inverters and DGs first, then the
//!    DGs' active power, then the batteries), each stage adding its devices to the free
//!    variables: linearise the voltages and branch loadings at the current point with
//!    the sensitivities of the Newton Jacobian (`grid::InjectionSensitivity`), find the
//!    point nearest to x₀ whose linearised voltages lie in [v_min + m, v_max − m] and
//!    loadings below s_max·(1 − m_s), inside the device windows ([`projection`]);
//!    re-check it with the full power flow; repeat from there (a Gauss–Newton
//!    projection) for a bounded number of iterations.
//! 3. The first corrected point inside every limit is applied (and refined while the
//!    linearisation at a safe point brings it nearer to x₀). If none is found, the
//!    least-violating point seen is applied and the decision says it is not safe.
//!
//! **Ramp reserve.** A shield that looks at one step cannot stop a violation that
//! comes faster than the DGs can ramp (0.2 MW per step on the shipped feeders): with the
//! DGs off, a load jump of a third in 15 minutes leaves no action inside the band. So a
//! proposal also has to leave the next step recoverable: with every load higher by
//! `reserve_load_rise_frac`, the DGs raised by their ramp, and every reactive set-point
//! and battery at the top of its window, the linearised voltages must stay above
//! v_min ([`reserve`]); and the same two steps ahead (loads higher by (1 + ρ)² − 1, the
//! DGs two ramps up: `reserve_steps`), because two steep rises in a row outrun a
//! one-step reserve (ieee69, 2016-01-22 07:30–08:00, +26 % then +29 %: the one
//! violation left on the validation days with one step). A proposal that is safe now but short of that reserve is
//! corrected too, by the DGs' active power (reactive power and batteries count as
//! already at their best in the recovery). The reserve is a target, not a limit: where
//! even the DGs' whole ramp window cannot meet it, the nearest point with the smallest
//! shortfall is applied and `reserve_met` is false. 0 turns it off.
//!
//! Per step the [`ShieldDecision`] says whether the shield intervened, why (the worst
//! violation of the proposal), at which stage it succeeded, how far it moved the action
//! (Euclidean distance in the action space) and what that did to the step's cost.

mod check;
mod decision;
mod linearised;
mod policy;
pub mod projection;
mod reserve;

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::grid::{BusIdx, Injection, InjectionSensitivity, PfOptions, PowerFlow};

use super::adn::AdnEnv;
use super::error::EnvError;
use super::mapping::Setpoints;
use super::scenario::Scenario;
use check::Check;

pub use decision::{ShieldDecision, ShieldReason, ShieldStage};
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
    /// The load rise (fraction of every load) the next step must be able to absorb with
    /// the DGs' ramp (see the module doc); 0 turns the ramp reserve off.
    pub reserve_load_rise_frac: f64,
    /// Steps ahead the reserve looks: after h steps the loads may have risen by
    /// (1 + ρ)^h − 1 and the DGs by h ramps, for every h up to this.
    pub reserve_steps: usize,
}

const RESERVE_STEPS: usize = 2;

impl Default for ShieldConfig {
    fn default() -> Self {
        ShieldConfig {
            margin_vm_pu: 1e-4,
            margin_s_frac: 1e-3,
            iterations_per_stage: 6,
            reserve_load_rise_frac: 0.35,
            reserve_steps: RESERVE_STEPS,
        }
    }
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

/// Which set-point a control is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ControlKind {
    DgP,
    DgQ,
    PvQ,
    Battery,
}

/// One action component the shield may move.
#[derive(Clone, Copy, Debug)]
struct Control {
    kind: ControlKind,
    /// The device's index among its kind.
    device: usize,
    slot: usize,
    bus: BusIdx,
    injection: Injection,
    stage: ShieldStage,
    /// MW (MVAr) per unit of action.
    per_action: f64,
}

/// The safety layer of one scenario (see the module doc). Allocates in `new` only,
/// apart from the small vectors of a correction.
pub struct Shield {
    scenario: Arc<Scenario>,
    pf: PowerFlow,
    config: ShieldConfig,
    controls: Vec<Control>,
    in_service: Vec<usize>,
    /// Per control, at the point `sensitivity_at`.
    sensitivity: Vec<InjectionSensitivity>,
    /// ∂/∂(every load × (1 + s)) at the same point.
    load_sensitivity: InjectionSensitivity,
    sensitivity_at: Option<Vec<f64>>,
    setpoints: Setpoints,
    /// The controls' windows (action units) of the step being decided.
    lo: Vec<f64>,
    hi: Vec<f64>,
}

impl Shield {
    pub fn new(scenario: Arc<Scenario>, config: ShieldConfig) -> Result<Shield, EnvError> {
        let net = &scenario.network;
        let pf = PowerFlow::new(net, PfOptions::default()).map_err(EnvError::PowerFlow)?;
        let dev = &scenario.devices;
        let mut controls = Vec::new();
        let mut add = |kind, device, slot, bus, injection, stage, per_action| {
            controls.push(Control {
                kind,
                device,
                slot,
                bus,
                injection,
                stage,
                per_action,
            })
        };
        use ControlKind::{DgP, DgQ, PvQ};
        use Injection::{ActiveMw, ReactiveMvar};
        use ShieldStage::{DgActive, Reactive};
        for (k, d) in dev.dgs.iter().enumerate() {
            let half_q = 0.5 * (d.q_max_mvar - d.q_min_mvar);
            add(
                DgQ,
                k,
                dev.dg_q_slot(k),
                d.bus,
                ReactiveMvar,
                Reactive,
                half_q,
            );
        }
        for (k, p) in dev.pvs.iter().enumerate() {
            add(
                PvQ,
                k,
                dev.pv_q_slot(k),
                p.bus,
                ReactiveMvar,
                Reactive,
                p.s_max_mva,
            );
        }
        for (k, d) in dev.dgs.iter().enumerate() {
            let half_p = 0.5 * (d.p_max_mw - d.p_min_mw);
            add(DgP, k, dev.dg_p_slot(k), d.bus, ActiveMw, DgActive, half_p);
        }
        for (k, b) in dev.batteries.iter().enumerate() {
            let half_p = 0.5 * (b.p_max_mw - b.p_min_mw);
            add(
                ControlKind::Battery,
                k,
                dev.bess_slot(k),
                b.bus,
                ActiveMw,
                ShieldStage::Battery,
                half_p,
            );
        }
        let in_service = (0..net.n_branches())
            .filter(|&k| net.branches[k].in_service)
            .collect();
        Ok(Shield {
            sensitivity: vec![InjectionSensitivity::default(); controls.len()],
            load_sensitivity: InjectionSensitivity::default(),
            sensitivity_at: None,
            setpoints: dev.zero_setpoints(),
            lo: Vec::new(),
            hi: Vec::new(),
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
    /// violates or leaves too little ramp reserve (see the module doc). `action` has
    /// the environment's action length.
    pub fn apply(&mut self, state: &StepState<'_>, action: &mut [f64]) -> ShieldDecision {
        let x0 = self.clipped_action(state, action);
        self.set_windows(state);
        let first = self.check(state, &x0);
        let mut decision = ShieldDecision {
            safe: first.excess == 0.0,
            reserve_met: first.reserve_met(),
            reason: first.worst,
            power_flows: 1,
            ..ShieldDecision::default()
        };
        if first.on_target() {
            return decision;
        }
        let mut best = Candidate {
            check: first,
            x: x0.clone(),
            stage: None,
        };
        let mut x = x0.clone();
        // The point of the power flow's current solution (None after a failed solve).
        let mut solved_at = first.converged.then(|| x0.clone());
        if !first.converged {
            // No linearisation at a point without a solution: restart from the
            // middle of every window.
            for (k, c) in self.controls.iter().enumerate() {
                x[c.slot] = 0.5 * (self.lo[k] + self.hi[k]);
            }
            let mid = self.check(state, &x);
            decision.power_flows += 1;
            if !mid.converged {
                return decision;
            }
            solved_at = Some(x.clone());
            best = Candidate {
                check: mid,
                x: x.clone(),
                stage: Some(ShieldStage::Reactive),
            };
        }
        // Short of reserve only: reactive power and batteries are already at their best
        // in the recovery the reserve assumes, so only the DGs' power can help.
        let first_stage = if first.excess == 0.0 {
            ShieldStage::DgActive
        } else {
            ShieldStage::Reactive
        };
        'stages: for stage in ShieldStage::ALL.into_iter().filter(|&s| s >= first_stage) {
            // Each stage starts from the best point so far, linearised there.
            x.clone_from(&best.x);
            if solved_at.as_deref() != Some(&x[..]) {
                self.check(state, &x);
                decision.power_flows += 1;
                solved_at = Some(x.clone());
            }
            for _ in 0..self.config.iterations_per_stage {
                let Some(z) = self.project(state, stage, &x0, &x) else {
                    break;
                };
                let next = self.check(state, &z);
                decision.power_flows += 1;
                solved_at = next.converged.then(|| z.clone());
                if !next.converged {
                    break;
                }
                let candidate = Candidate {
                    check: next,
                    x: z.clone(),
                    stage: Some(stage),
                };
                let had_target = best.check.on_target();
                let gain = best.distance(&x0) - candidate.distance(&x0);
                if candidate.better_than(&best, &x0) {
                    best = candidate;
                }
                // On target, go on linearising there, where the model is accurate, to
                // come nearer to the proposal; stop when that no longer helps.
                if had_target && (!next.on_target() || gain < 1e-6) {
                    break 'stages;
                }
                let moved = distance(&z, &x);
                x = z;
                if moved < 1e-10 {
                    break;
                }
            }
            if best.check.on_target() {
                break;
            }
        }
        decision.action_distance = best.distance(&x0);
        decision.intervened = decision.action_distance > 0.0;
        decision.safe = best.check.excess == 0.0;
        decision.reserve_met = best.check.reserve_met();
        decision.stage = best.stage.filter(|_| decision.intervened);
        decision.cost_change_k = best.check.cost_k - first.cost_k;
        action.copy_from_slice(&best.x);
        decision
    }
}

/// A corrected point and its check.
struct Candidate {
    check: Check,
    x: Vec<f64>,
    stage: Option<ShieldStage>,
}

impl Candidate {
    fn distance(&self, x0: &[f64]) -> f64 {
        distance(&self.x, x0)
    }

    /// Fewer violations first, then less reserve shortfall, then nearer the proposal.
    fn better_than(&self, other: &Candidate, x0: &[f64]) -> bool {
        let key = |c: &Candidate| (c.check.excess, c.check.reserve_shortfall_pu.max(0.0));
        let (a, b) = (key(self), key(other));
        a < b || (a == b && self.distance(x0) < other.distance(x0))
    }
}

fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}
