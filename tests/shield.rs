//! The safety shield (`env::shield`): built states that violate, the brute-force check
//! of its reactive correction, and whole test days under the shield.

use std::path::PathBuf;
use std::sync::{Arc, OnceLock};

use rand::rngs::StdRng;
use rand::SeedableRng;
use rl2::env::metrics::voltage_violations;
use rl2::env::policy::{run_day, IdlePolicy, Policy, RulePolicy};
use rl2::env::shield::{Shield, ShieldConfig, ShieldReason, ShieldStage, StepState};
use rl2::env::{AdnEnv, DayChoice, NoPenalty, Scenario};
use rl2::grid::{PfOptions, PowerFlow, Start};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn ieee33() -> Arc<Scenario> {
    static S: OnceLock<Arc<Scenario>> = OnceLock::new();
    S.get_or_init(|| Arc::new(Scenario::load(&root().join("cases/ieee33")).unwrap()))
        .clone()
}

fn ieee69() -> Arc<Scenario> {
    static S: OnceLock<Arc<Scenario>> = OnceLock::new();
    S.get_or_init(|| Arc::new(Scenario::load(&root().join("cases/ieee69")).unwrap()))
        .clone()
}

/// An owned copy of a step state, so a test can edit it.
struct OwnedState {
    pd_mw: Vec<f64>,
    qd_mvar: Vec<f64>,
    dg_p_prev_mw: Vec<f64>,
    soc_frac: Vec<f64>,
    pv_available_mw: Vec<f64>,
    buy: f64,
    sell: f64,
}

impl OwnedState {
    fn of(env: &AdnEnv) -> OwnedState {
        let s = StepState::of(env);
        OwnedState {
            pd_mw: s.pd_mw.to_vec(),
            qd_mvar: s.qd_mvar.to_vec(),
            dg_p_prev_mw: s.dg_p_prev_mw.to_vec(),
            soc_frac: s.soc_frac.to_vec(),
            pv_available_mw: s.pv_available_mw.to_vec(),
            buy: s.buy_per_kwh,
            sell: s.sell_per_kwh,
        }
    }
    /// The same state with every load (P and Q) times `f`.
    fn with_loads_scaled(&self, f: f64) -> OwnedState {
        let mut s = OwnedState::of_parts(self);
        for x in s.pd_mw.iter_mut().chain(s.qd_mvar.iter_mut()) {
            *x *= f;
        }
        s
    }
    fn of_parts(o: &OwnedState) -> OwnedState {
        OwnedState {
            pd_mw: o.pd_mw.clone(),
            qd_mvar: o.qd_mvar.clone(),
            dg_p_prev_mw: o.dg_p_prev_mw.clone(),
            soc_frac: o.soc_frac.clone(),
            pv_available_mw: o.pv_available_mw.clone(),
            buy: o.buy,
            sell: o.sell,
        }
    }
    fn view(&self) -> StepState<'_> {
        StepState {
            pd_mw: &self.pd_mw,
            qd_mvar: &self.qd_mvar,
            dg_p_prev_mw: &self.dg_p_prev_mw,
            soc_frac: &self.soc_frac,
            pv_available_mw: &self.pv_available_mw,
            buy_per_kwh: self.buy,
            sell_per_kwh: self.sell,
        }
    }
}

/// The bus voltages and branch loadings of `action` applied in `state`, by the
/// environment's own mapping and clipping and a fresh power flow (independent of the
/// shield's own).
fn power_flow_of(
    scn: &Scenario,
    state: &OwnedState,
    action: &[f64],
) -> Option<(Vec<f64>, Vec<f64>)> {
    let dev = &scn.devices;
    let mut sp = dev.zero_setpoints();
    dev.action_to_setpoints(action, &mut sp);
    let ds = rl2::env::mapping::DeviceState {
        dg_p_prev_mw: &state.dg_p_prev_mw,
        soc_frac: &state.soc_frac,
        pv_available_mw: &state.pv_available_mw,
    };
    dev.clip(&ds, scn.dt_h, &mut sp);
    let mut pf = PowerFlow::new(&scn.network, PfOptions::default()).unwrap();
    let (pd, qd) = pf.demand_mut();
    pd.copy_from_slice(&state.pd_mw);
    qd.copy_from_slice(&state.qd_mvar);
    let (pg, qg) = pf.generation_mut();
    dev.add_injections(&sp, pg, qg);
    pf.solve(Start::Flat).ok()?;
    let s = pf.branch_flows().iter().map(|b| b.s_max_mva()).collect();
    Some((pf.vm_pu().to_vec(), s))
}

fn inside_limits(scn: &Scenario, state: &OwnedState, action: &[f64]) -> bool {
    match power_flow_of(scn, state, action) {
        Some((vm, s)) => {
            voltage_violations(&vm, scn.v_min_pu, scn.v_max_pu) == 0
                && s.iter().all(|&x| x <= scn.s_max_mva)
        }
        None => false,
    }
}

/// The test day's highest-load step of `scn`, reached under the idle policy.
fn peak_step_state(scn: &Arc<Scenario>) -> (OwnedState, Vec<f64>) {
    let mut env = AdnEnv::new(Arc::clone(scn), Arc::new(NoPenalty)).unwrap();
    let day = scn.test_day();
    let peak = {
        let f: Vec<f64> = (scn.day_profile(day).load_p_mw.iter())
            .map(|row| row.iter().sum())
            .collect();
        (0..f.len()).max_by(|&a, &b| f[a].total_cmp(&f[b])).unwrap()
    };
    env.reset(DayChoice::Named(day), &mut StdRng::seed_from_u64(0));
    let mut idle = vec![0.0; env.action_dim()];
    for _ in 0..peak {
        IdlePolicy.act(&env, &mut idle);
        env.step(&idle);
    }
    IdlePolicy.act(&env, &mut idle);
    (OwnedState::of(&env), idle)
}

/// Every action that differs from `base` only in the reactive set-points (DG Q and
/// PV Q), on a grid of `levels` values per set-point across [−1, 1].
fn reactive_grid(scn: &Scenario, base: &[f64], levels: usize) -> Vec<Vec<f64>> {
    let dev = &scn.devices;
    let slots: Vec<usize> = (0..dev.dgs.len())
        .map(|k| dev.dg_q_slot(k))
        .chain((0..dev.pvs.len()).map(|k| dev.pv_q_slot(k)))
        .collect();
    let mut out = Vec::new();
    let total = levels.pow(slots.len() as u32);
    for code in 0..total {
        let mut a = base.to_vec();
        let mut c = code;
        for &slot in &slots {
            a[slot] = -1.0 + 2.0 * (c % levels) as f64 / (levels - 1) as f64;
            c /= levels;
        }
        out.push(a);
    }
    out
}

fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

#[test]
fn peak_load_with_everything_idle_is_corrected_by_reactive_power_alone() {
    let scn = ieee33();
    let (state, idle) = peak_step_state(&scn);
    assert!(
        !inside_limits(&scn, &state, &idle),
        "idle at the peak should violate"
    );
    // The projection alone, without the ramp reserve (tested below), so that the
    // answer is the nearest safe reactive set-point.
    let no_reserve = ShieldConfig {
        reserve_load_rise_frac: 0.0,
        ..ShieldConfig::default()
    };
    let mut shield = Shield::new(Arc::clone(&scn), no_reserve).unwrap();
    let mut action = idle.clone();
    let d = shield.apply(&state.view(), &mut action);
    assert!(d.intervened && d.safe, "{d:?}");
    assert!(
        matches!(d.reason, Some(ShieldReason::Undervoltage { .. })),
        "{d:?}"
    );
    assert_eq!(d.stage, Some(ShieldStage::Reactive), "{d:?}");
    assert!(action.iter().all(|a| (-1.0..=1.0).contains(a)));
    assert!(
        inside_limits(&scn, &state, &action),
        "checked by an independent power flow"
    );
    // The active set-points are untouched at the reactive stage.
    let dev = &scn.devices;
    for k in 0..dev.dgs.len() {
        assert_eq!(action[dev.dg_p_slot(k)], idle[dev.dg_p_slot(k)]);
    }
    // No safe reactive set-point on a 9-level grid is nearer to the proposal.
    let mut nearest = f64::INFINITY;
    for a in reactive_grid(&scn, &idle, 9) {
        if inside_limits(&scn, &state, &a) {
            nearest = nearest.min(distance(&a, &idle));
        }
    }
    assert!(nearest.is_finite(), "the grid holds a safe point");
    assert!(
        d.action_distance <= nearest + 1e-9,
        "shield moved {} but a grid point {nearest} away is safe",
        d.action_distance
    );
    assert!((distance(&action, &idle) - d.action_distance).abs() < 1e-12);
}

#[test]
fn light_load_with_full_injection_is_pulled_back_inside_the_band() {
    let scn = ieee33();
    let (mut state, _) = peak_step_state(&scn);
    // A light-load step (20 % of the peak) with the DGs already at full power (their
    // ramp allows staying there), PV at 0.8 of its rating, every injection at its top.
    for x in state.pd_mw.iter_mut().chain(state.qd_mvar.iter_mut()) {
        *x *= 0.2;
    }
    state.dg_p_prev_mw.fill(0.8);
    state.pv_available_mw.fill(0.8);
    let full = vec![1.0; scn.devices.action_dim()];
    let no_reserve = ShieldConfig {
        reserve_load_rise_frac: 0.0,
        ..ShieldConfig::default()
    };
    let (vm, _) = power_flow_of(&scn, &state, &full).unwrap();
    let v_top = vm.iter().copied().fold(0.0, f64::max);
    assert!(
        v_top > scn.v_max_pu,
        "the built state should overvolt: {v_top}"
    );
    let mut shield = Shield::new(Arc::clone(&scn), no_reserve).unwrap();
    let mut action = full.clone();
    let d = shield.apply(&state.view(), &mut action);
    assert!(d.intervened && d.safe, "{d:?}");
    assert!(
        matches!(d.reason, Some(ShieldReason::Overvoltage { .. })),
        "{d:?}"
    );
    assert!(inside_limits(&scn, &state, &action));
    assert!(action.iter().all(|a| (-1.0..=1.0).contains(a)));
    // Absorbing reactive power alone suffices here; no safe reactive set-point on the
    // grid is nearer to the proposal.
    assert_eq!(d.stage, Some(ShieldStage::Reactive), "{d:?}");
    {
        let mut nearest = f64::INFINITY;
        for a in reactive_grid(&scn, &full, 9) {
            if inside_limits(&scn, &state, &a) {
                nearest = nearest.min(distance(&a, &full));
            }
        }
        assert!(
            d.action_distance <= nearest + 1e-9,
            "{} vs grid {nearest}",
            d.action_distance
        );
    }
}

#[test]
fn a_safe_action_passes_unchanged() {
    let scn = ieee33();
    let mut env = AdnEnv::new(Arc::clone(&scn), Arc::new(NoPenalty)).unwrap();
    env.reset(
        DayChoice::Named(scn.test_day()),
        &mut StdRng::seed_from_u64(0),
    );
    let mut action = vec![0.0; env.action_dim()];
    IdlePolicy.act(&env, &mut action); // 00:00, light load: idle is safe
    let before = action.clone();
    let mut shield = Shield::new(Arc::clone(&scn), ShieldConfig::default()).unwrap();
    let d = shield.apply(&StepState::of(&env), &mut action);
    assert!(!d.intervened && d.safe && d.reason.is_none(), "{d:?}");
    assert_eq!(action, before);
    assert_eq!(d.power_flows, 1);
}

fn shielded_day(
    scn: Arc<Scenario>,
    policy: impl Policy,
    config: ShieldConfig,
) -> (rl2::env::DayMetrics, rl2::env::ShieldSummary) {
    let shield = Shield::new(Arc::clone(&scn), config).unwrap();
    let mut shielded = rl2::env::ShieldedPolicy::new(policy, shield);
    let mut env = AdnEnv::new(Arc::clone(&scn), Arc::new(NoPenalty)).unwrap();
    let (m, _) = run_day(&mut env, &mut shielded, scn.test_day()).unwrap();
    (m, shielded.summary())
}

/// The shield removes every violation of the idle policy on both test days. Without
/// the ramp reserve it cannot on ieee69: at 13:30 the load jumps from 2.68 to 3.51 MW
/// in one step, the DGs (idle until the shield needs them) may rise by only their ramp
/// (0.2 MW per step each), and reactive power and the batteries cannot make up the
/// rest; the decision then says the step is unsafe.
#[test]
fn idle_under_the_shield_on_the_test_days() {
    let no_reserve = ShieldConfig {
        reserve_load_rise_frac: 0.0,
        ..ShieldConfig::default()
    };
    let (m, s) = shielded_day(ieee69(), IdlePolicy, no_reserve);
    assert_eq!(s.unsafe_steps, 1, "{s:?}");
    assert!(
        m.voltage_violations > 0 && m.voltage_violations <= 10,
        "{m:?}"
    );
    // Without the reserve the ieee33 day needs reactive power only, which leaves the
    // state (ramp window, SOC) as it was: the day's cost then moves by exactly the
    // shield's own per-step account of its corrections.
    let scn = ieee33();
    let mut env = AdnEnv::new(Arc::clone(&scn), Arc::new(NoPenalty)).unwrap();
    let (plain, _) = run_day(&mut env, &mut IdlePolicy, scn.test_day()).unwrap();
    let (m, s) = shielded_day(Arc::clone(&scn), IdlePolicy, no_reserve);
    assert_eq!(m.voltage_violations, 0);
    assert!(
        (m.cost_k - plain.cost_k - s.cost_change_k).abs() < 1e-6,
        "{} vs {}",
        m.cost_k - plain.cost_k,
        s.cost_change_k
    );
    for (scn, unsafe_steps) in [(ieee33(), 0), (ieee69(), 0)] {
        let mut env = AdnEnv::new(Arc::clone(&scn), Arc::new(NoPenalty)).unwrap();
        let (plain, _) = run_day(&mut env, &mut IdlePolicy, scn.test_day()).unwrap();
        let (m, s) = shielded_day(Arc::clone(&scn), IdlePolicy, ShieldConfig::default());
        eprintln!(
            "{}: idle {:.3} k, {} violations; shielded {:.3} k, {} violations, {} interventions, {} unsafe, mean distance {:.3}",
            scn.name, plain.cost_k, plain.voltage_violations, m.cost_k, m.voltage_violations,
            s.interventions, s.unsafe_steps, s.mean_action_distance
        );
        assert!(
            plain.voltage_violations > 200,
            "{}: idle violates unshielded",
            scn.name
        );
        assert_eq!(s.unsafe_steps, unsafe_steps, "{}", scn.name);
        if unsafe_steps == 0 {
            assert_eq!(m.voltage_violations, 0, "{}", scn.name);
        } else {
            // Only the unsafe step violates, and only a few buses there.
            assert!(
                m.voltage_violations <= 10,
                "{}: {}",
                scn.name,
                m.voltage_violations
            );
        }
        assert_eq!(m.branch_violations, 0, "{}", scn.name);
        assert!(s.interventions > 0 && s.steps == scn.steps);
    }
}

#[test]
fn rule_policy_under_the_shield_keeps_every_limit() {
    let scn = ieee33();
    let (m, s) = shielded_day(Arc::clone(&scn), RulePolicy::new(), ShieldConfig::default());
    eprintln!(
        "rule+shield: {:.3} k, {} interventions",
        m.cost_k, s.interventions
    );
    assert_eq!(m.voltage_violations + m.branch_violations, 0);
}

/// An ieee69 step that is safe now but could not absorb a 35 % load rise at the next step with
/// the DGs off: the shield raises the DGs' power so that the ramp can, and the real
/// power flow of the next step (loads × 1.35, the DGs one ramp higher, every reactive
/// set-point and battery at its top) confirms the linearised reserve.
#[test]
fn the_ramp_reserve_raises_the_dgs_ahead_of_a_load_rise() {
    let scn = ieee69();
    let (peak, idle) = peak_step_state(&scn);
    let scaled = |f: f64| peak.with_loads_scaled(f);
    let dev = &scn.devices;
    let recovery = |action: &[f64], state: &OwnedState| recovery_min_vm(&scn, action, state, 1);
    // The largest load (a fraction of the peak) at which idle is safe now.
    let f = (50..=100)
        .rev()
        .map(|p| p as f64 / 100.0)
        .find(|&f| inside_limits(&scn, &scaled(f), &idle))
        .unwrap();
    let state = scaled(f);
    assert!(
        recovery(&idle, &state) < scn.v_min_pu,
        "idle DGs could not recover at load {f}"
    );
    // One step of reserve, which `recovery` checks (two steps: the next test).
    let one_step = ShieldConfig {
        reserve_steps: 1,
        ..ShieldConfig::default()
    };
    let mut shield = Shield::new(Arc::clone(&scn), one_step).unwrap();
    let mut action = idle.clone();
    let d = shield.apply(&state.view(), &mut action);
    assert!(
        matches!(d.reason, Some(ShieldReason::RampReserve { .. })),
        "{d:?}"
    );
    assert!(d.intervened && d.safe && d.reserve_met, "{d:?}");
    assert_eq!(d.stage, Some(ShieldStage::DgActive), "{d:?}");
    assert!(inside_limits(&scn, &state, &action));
    let raised = (0..dev.dgs.len()).any(|k| action[dev.dg_p_slot(k)] > idle[dev.dg_p_slot(k)]);
    assert!(raised, "{action:?}");
    // The linearised reserve holds in the real power flow up to its linearisation error.
    let v_next = recovery(&action, &state);
    assert!(v_next > scn.v_min_pu - 2e-3, "next-step minimum {v_next}");
    // A reserve that cannot be met (the DGs at full power already, the load at the
    // highest at which that is safe now) is reported, and the safe action is left as it
    // is: the reserve bounds only the DGs' power, which has nowhere to go.
    let mut at_full = idle.clone();
    for k in 0..dev.dgs.len() {
        at_full[dev.dg_p_slot(k)] = 1.0;
    }
    let at_load = |f: f64| {
        let mut s = scaled(f);
        s.dg_p_prev_mw.fill(0.8);
        s
    };
    let edge = (30..=200)
        .rev()
        .map(|p| p as f64 / 100.0)
        .find(|&f| inside_limits(&scn, &at_load(f), &at_full))
        .unwrap();
    let full = at_load(edge);
    let mut a = at_full.clone();
    let d = shield.apply(&full.view(), &mut a);
    assert!(
        d.safe && !d.reserve_met && !d.intervened,
        "load {edge}: {d:?}"
    );
    assert!(
        matches!(d.reason, Some(ShieldReason::RampReserve { .. })),
        "{d:?}"
    );
    assert_eq!(a, at_full);
}

/// The lowest voltage `h` steps after `action` when every load has risen by
/// (1 + ρ)^h − 1 and the devices do the best they can: every DG `h` ramps above its
/// power in `action` at full reactive power, every battery and inverter at the top of
/// its window (the recovery the shield's ramp reserve assumes).
fn recovery_min_vm(scn: &Scenario, action: &[f64], state: &OwnedState, h: usize) -> f64 {
    let rho = ShieldConfig::default().reserve_load_rise_frac;
    let dev = &scn.devices;
    let ramps = h as f64;
    let mut a = action.to_vec();
    let mut next = OwnedState::of_parts(state);
    for k in 0..dev.dgs.len() {
        let d = &dev.dgs[k];
        let p = d.p_min_mw + 0.5 * (action[dev.dg_p_slot(k)] + 1.0) * (d.p_max_mw - d.p_min_mw);
        let target = (p + ramps * d.ramp_mw_per_step).min(d.p_max_mw);
        a[dev.dg_p_slot(k)] = -1.0 + 2.0 * (target - d.p_min_mw) / (d.p_max_mw - d.p_min_mw);
        a[dev.dg_q_slot(k)] = 1.0;
        // The ramp window of the recovery step starts one ramp below the target.
        next.dg_p_prev_mw[k] = (target - d.ramp_mw_per_step).max(p);
    }
    for k in 0..dev.batteries.len() {
        a[dev.bess_slot(k)] = 1.0; // clipped to the SOC window
    }
    for k in 0..dev.pvs.len() {
        a[dev.pv_q_slot(k)] = 1.0; // clipped to the inverter circle
    }
    let next = next.with_loads_scaled((1.0 + rho).powi(h as i32));
    let (vm, _) = power_flow_of(scn, &next, &a).unwrap();
    vm.iter().copied().fold(f64::INFINITY, f64::min)
}

/// Two steep load rises in a row (ieee69, 2016-01-22 07:30–08:00: +26 % then +29 %):
/// a step whose next step is recoverable with one ramp of the DGs, but whose step after
/// that is not with two. One step of reserve lets it pass and the DGs then arrive a step
/// late; two steps of reserve raise them now, and the real power flow two steps on
/// (loads × 1.35², the DGs two ramps higher) confirms it.
#[test]
fn two_steps_of_reserve_see_two_load_rises_in_a_row() {
    let scn = ieee69();
    let (peak, idle) = peak_step_state(&scn);
    let scaled = |f: f64| peak.with_loads_scaled(f);
    // The DGs at the top of this step's ramp window.
    let dev = &scn.devices;
    let mut at_ramp = idle.clone();
    for k in 0..dev.dgs.len() {
        let d = &dev.dgs[k];
        at_ramp[dev.dg_p_slot(k)] = -1.0
            + 2.0 * (peak.dg_p_prev_mw[k] + d.ramp_mw_per_step - d.p_min_mw)
                / (d.p_max_mw - d.p_min_mw);
    }
    // The largest load at which idle is safe now and one step on but not two, and
    // where the DGs' ramp of this step can still make two steps on recoverable.
    let f = (20..=100)
        .rev()
        .map(|p| p as f64 / 100.0)
        .find(|&f| {
            let s = scaled(f);
            inside_limits(&scn, &s, &idle)
                && recovery_min_vm(&scn, &idle, &s, 1) > scn.v_min_pu + 2e-3
                && recovery_min_vm(&scn, &at_ramp, &s, 2) > scn.v_min_pu + 2e-3
        })
        .unwrap();
    let state = scaled(f);
    assert!(
        recovery_min_vm(&scn, &idle, &state, 2) < scn.v_min_pu,
        "load {f}: idle DGs could recover in two steps"
    );

    let one_step = ShieldConfig {
        reserve_steps: 1,
        ..ShieldConfig::default()
    };
    let mut shield = Shield::new(Arc::clone(&scn), one_step).unwrap();
    let mut action = idle.clone();
    let d = shield.apply(&state.view(), &mut action);
    assert!(!d.intervened && d.reserve_met, "one step of reserve: {d:?}");

    assert_eq!(ShieldConfig::default().reserve_steps, 2);
    let mut shield = Shield::new(Arc::clone(&scn), ShieldConfig::default()).unwrap();
    let mut action = idle.clone();
    let d = shield.apply(&state.view(), &mut action);
    assert!(
        matches!(d.reason, Some(ShieldReason::RampReserve { .. })),
        "{d:?}"
    );
    assert!(d.intervened && d.safe && d.reserve_met, "{d:?}");
    assert!(inside_limits(&scn, &state, &action));
    let v2 = recovery_min_vm(&scn, &action, &state, 2);
    assert!(v2 > scn.v_min_pu - 2e-3, "two steps on: minimum {v2}");
}
