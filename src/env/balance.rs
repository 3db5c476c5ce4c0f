//! How a learner's action becomes the set-point action of eq. (22).
//!
//! [`ActionMap::Setpoints`] (the paper) is the identity: every component is a device's
//! set-point on its affine range ([`mapping`](super::mapping)).
//!
//! [`ActionMap::Balance`] makes one DG the feeder's swing unit, as a dispatcher would:
//! the DG with the largest `P_max` (the last of them on a tie). The other components
//! keep their affine meaning; the swing DG's active-power component is read relative to
//! the point where the feeder buys nothing. Its balance point `B` is the step's residual
//! demand
//!
//! `R = Σ_i P_L,i − Σ_k P_av,k + P_loss − Σ_b P_BESS,b − Σ_{j ≠ swing} P_DG,j`
//!
//! (the step's bus loads and PV, the losses of the last power flow, the batteries' and
//! the other DGs' set-points after their equipment clip), clamped into the swing DG's
//! ramp window `[lo, hi]`; its component `a ∈ [−1, 1]` then interpolates `lo` (a = −1),
//! `B` (a = 0) and `hi` (a = +1), piecewise linearly. Every set-point of the window stays
//! reachable, and holding the substation import at zero — what a DG should do whenever
//! the grid's price is above its cost and export earns less — is the action 0 at every
//! step, whatever the other DGs and the batteries do, rather than a function of the bus
//! loads that the actor would have to fit to a few kW (the setpoint map's import wanders
//! by ±0.1 MW around zero; the MPC holds it at zero). How the other DGs share the load
//! changes only the losses, a second-order term. This is a residual policy (Johannink
//! et al., "Residual reinforcement learning for robot control", ICRA 2019; Silver et
//! al., "Residual policy learning", 2018) on a fixed feed-forward base, built only from
//! what the observation holds (the step's loads and PV, the SOC, the DGs' last
//! set-points) and the last power flow's losses (a substation measurement, like the
//! voltages the observation carries); no forecast and no solver.

use serde::{Deserialize, Serialize};

use super::adn::AdnEnv;
use super::devices::clamp;
use super::mapping::{affine, inverse_affine};

/// What the components of a learner's action mean (see the module doc).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionMap {
    /// Eq. (22): every component a set-point on its device's range.
    #[default]
    Setpoints,
    /// Eq. (22) with exact ends: every component stretched by 1/(1 − [`END_MARGIN`]),
    /// so that |a| ≥ 0.95 is the bound itself. An optimum (or MPC) that holds a DG at
    /// `P_max` for hours asks `tanh μ = 1` of the set-point map, where the squash's
    /// gradient vanishes; here the bound is at `tanh μ = 0.95`. (In the study a clone's
    /// DG stayed at 0.74–0.79 MW where MPC held 0.8 MW with this map too: the fit, not
    /// the squash, was short; results/study, `demo13`.)
    SetpointsExact,
    /// The swing DG's P relative to the feeder's balance point.
    Balance,
    /// `Balance` with exact ends and exact zeros: every component stretched by
    /// 1/(1 − [`END_MARGIN`]) (so |a| ≥ 0.95 is the bound itself, which tanh reaches
    /// without saturating), and a dead zone of [`DEAD_ZONE`] around 0 on the swing DG
    /// (the balance point) and on the batteries (idle), where the set-point is exact.
    BalanceDeadband,
}

/// The share of each end of [−1, 1] that maps onto the bound (`BalanceDeadband`).
pub const END_MARGIN: f64 = 0.05;

/// Half-width of the dead zone around 0 of the swing DG's and the batteries' components
/// (`BalanceDeadband`), after the stretch.
pub const DEAD_ZONE: f64 = 0.1;

/// `a` stretched and, with `dead`, with its dead zone: continuous and monotone,
/// [−1, 1] onto [−1, 1].
fn shape(a: f64, dead: bool) -> f64 {
    let a = if a.is_finite() { a } else { 0.0 };
    let x = clamp(a / (1.0 - END_MARGIN), -1.0, 1.0);
    if dead {
        x.signum() * (x.abs() - DEAD_ZONE).max(0.0) / (1.0 - DEAD_ZONE)
    } else {
        x
    }
}

/// A learner's component that [`shape`] maps onto `x` (the middle of the dead zone for
/// 0, the start of the end margin for ±1).
fn unshape(x: f64, dead: bool) -> f64 {
    let x = clamp(x, -1.0, 1.0);
    let y = if dead && x != 0.0 {
        x.signum() * (x.abs() * (1.0 - DEAD_ZONE) + DEAD_ZONE)
    } else {
        x
    };
    y * (1.0 - END_MARGIN)
}

impl ActionMap {
    pub fn is_setpoints(&self) -> bool {
        *self == ActionMap::Setpoints
    }
}

/// The swing DG's ramp window and balance point this step.
#[derive(Clone, Copy, Debug)]
struct SwingWindow {
    dg: usize,
    lo_mw: f64,
    balance_mw: f64,
    hi_mw: f64,
}

impl AdnEnv {
    /// The swing DG of the balance map: the largest `P_max`, the last of them on a tie.
    pub fn swing_dg(&self) -> Option<usize> {
        let dgs = &self.scenario().devices.dgs;
        // `max_by` returns the last of equal maxima.
        (0..dgs.len()).max_by(|&i, &j| {
            dgs[i]
                .p_max_mw
                .partial_cmp(&dgs[j].p_max_mw)
                .unwrap_or(std::cmp::Ordering::Equal)
        })
    }

    /// The swing DG's window and the residual demand `R` of the module doc, for the
    /// other components of the set-point action `action`.
    fn swing_window(&self, action: &[f64]) -> Option<SwingWindow> {
        let dg = self.swing_dg()?;
        let scn = self.scenario();
        let dev = &scn.devices;
        let (pd, _) = self.loads_mw();
        let mut r = pd.iter().sum::<f64>() - self.pv_available_mw().iter().sum::<f64>();
        r += self.last_loss_mw();
        let a = |slot: usize| action.get(slot).copied().unwrap_or(0.0);
        for (k, b) in dev.batteries.iter().enumerate() {
            let p = affine(a(dev.bess_slot(k)), b.p_min_mw, b.p_max_mw);
            r -= b.clip_p_mw(self.soc_frac()[k], p, scn.dt_h);
        }
        let prev = &self.last_setpoints().dg_p_mw;
        for (k, d) in dev.dgs.iter().enumerate() {
            if k != dg {
                let p = affine(a(dev.dg_p_slot(k)), d.p_min_mw, d.p_max_mw);
                r -= d.clip_p_mw(prev[k], p);
            }
        }
        let (lo_mw, hi_mw) = dev.dgs[dg].p_window_mw(prev[dg]);
        Some(SwingWindow {
            dg,
            lo_mw,
            balance_mw: clamp(r, lo_mw, hi_mw),
            hi_mw,
        })
    }

    /// The set-point action (eq. 22) of the learner's action `raw` under `map`, at the
    /// step the environment is about to take. `out` has the action's length.
    pub fn setpoint_action(&self, map: ActionMap, raw: &[f64], out: &mut [f64]) {
        out.copy_from_slice(raw);
        if map.is_setpoints() {
            return;
        }
        if map == ActionMap::SetpointsExact {
            out.iter_mut().for_each(|x| *x = shape(*x, false));
            return;
        }
        if map == ActionMap::BalanceDeadband {
            for (slot, x) in out.iter_mut().enumerate() {
                *x = shape(*x, self.has_dead_zone(slot));
            }
        }
        let Some(w) = self.swing_window(out) else {
            return;
        };
        let dev = &self.scenario().devices;
        let d = &dev.dgs[w.dg];
        let slot = dev.dg_p_slot(w.dg);
        let a = if out[slot].is_finite() {
            clamp(out[slot], -1.0, 1.0)
        } else {
            0.0
        };
        let p_mw = if a >= 0.0 {
            w.balance_mw + a * (w.hi_mw - w.balance_mw)
        } else {
            w.balance_mw + a * (w.balance_mw - w.lo_mw)
        };
        out[slot] = inverse_affine(p_mw, d.p_min_mw, d.p_max_mw);
    }

    /// The inverse of [`AdnEnv::setpoint_action`]: the learner's action under `map` that
    /// applies what the set-point action `action` applies (the swing DG's P clipped into
    /// its ramp window first, as the environment clips it). What a demonstrator's
    /// set-points become in the learner's replay buffer.
    pub fn learner_action(&self, map: ActionMap, action: &[f64], out: &mut [f64]) {
        out.copy_from_slice(action);
        if map.is_setpoints() {
            return;
        }
        if map == ActionMap::SetpointsExact {
            out.iter_mut().for_each(|x| *x = unshape(*x, false));
            return;
        }
        if let Some(w) = self.swing_window(action) {
            let dev = &self.scenario().devices;
            let d = &dev.dgs[w.dg];
            let slot = dev.dg_p_slot(w.dg);
            let p_mw = clamp(
                affine(action[slot], d.p_min_mw, d.p_max_mw),
                w.lo_mw,
                w.hi_mw,
            );
            let (above, below) = (w.hi_mw - w.balance_mw, w.balance_mw - w.lo_mw);
            out[slot] = if p_mw >= w.balance_mw {
                if above > 0.0 {
                    (p_mw - w.balance_mw) / above
                } else {
                    0.0
                }
            } else if below > 0.0 {
                (p_mw - w.balance_mw) / below
            } else {
                0.0
            };
        }
        if map == ActionMap::BalanceDeadband {
            for (slot, x) in out.iter_mut().enumerate() {
                *x = unshape(*x, self.has_dead_zone(slot));
            }
        }
    }

    /// Whether component `slot` has a dead zone under `BalanceDeadband`: the swing DG's
    /// P and the batteries'.
    fn has_dead_zone(&self, slot: usize) -> bool {
        let dev = &self.scenario().devices;
        let battery = (0..dev.batteries.len()).any(|k| dev.bess_slot(k) == slot);
        battery || self.swing_dg().map(|k| dev.dg_p_slot(k)) == Some(slot)
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;
    use std::sync::Arc;

    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    use super::*;
    use crate::env::{DayChoice, NoPenalty, Scenario};

    fn env() -> AdnEnv {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/ieee33");
        let scn = Arc::new(Scenario::load(&dir).expect("the shipped ieee33 scenario loads"));
        AdnEnv::new(scn, Arc::new(NoPenalty)).expect("env")
    }

    #[test]
    fn setpoints_map_is_the_identity() {
        let e = env();
        let raw = [0.3, -0.7, 0.1, 0.0, 1.0, -1.0, 0.5, -0.5];
        let mut out = [9.0; 8];
        e.setpoint_action(ActionMap::Setpoints, &raw, &mut out);
        assert_eq!(out, raw);
        e.learner_action(ActionMap::Setpoints, &raw, &mut out);
        assert_eq!(out, raw);
    }

    /// Action 0 on the DGs keeps the substation import near zero wherever the DGs are
    /// inside their range and off their ramp limits: what is left is the change of the
    /// losses between two power flows (a few kW where the agent's import of the setpoint
    /// map wanders by 0.1 MW); ±1 reach the ends of the ramp window.
    #[test]
    fn zero_holds_the_feeder_at_its_balance_point() {
        let mut e = env();
        let mut rng = StdRng::seed_from_u64(1);
        e.reset(DayChoice::Named(e.scenario().test_day()), &mut rng);
        let ramp = e.scenario().devices.dgs[0].ramp_mw_per_step;
        let raw = [0.0; 8];
        let mut act = [0.0; 8];
        let mut free = Vec::new();
        for _ in 0..e.scenario().steps {
            let prev = e.last_setpoints().dg_p_mw.clone();
            e.setpoint_action(ActionMap::Balance, &raw, &mut act);
            let r = e.step(&act);
            let dg = &r.setpoints.dg_p_mw;
            // DG 2 swings (both have P_max 0.8 MW: the last); DG 1 sits at mid-range.
            let (p, q) = (dg[1], prev[1]);
            let inside = p > 0.01 && p < 0.79 && (p - q).abs() < ramp - 1e-9;
            if inside {
                assert!(
                    r.p0_mw.abs() < 0.015,
                    "P0 {} MW with the DGs at {dg:?}",
                    r.p0_mw
                );
                free.push(r.p0_mw.abs());
            }
            if r.terminated || r.truncated {
                break;
            }
        }
        assert!(free.len() > 20, "only {} free steps", free.len());
        free.sort_by(f64::total_cmp);
        let median = free[free.len() / 2];
        assert!(median < 3e-3, "median |P0| {median} MW");
        // ±1 from the initial 0 MW: one ramp step up, and 0; DG 1 keeps its component.
        assert_eq!(e.swing_dg(), Some(1));
        e.reset(DayChoice::Named(e.scenario().test_day()), &mut rng);
        let d = &e.scenario().devices.dgs[1];
        for (a, p_mw) in [(1.0, ramp), (-1.0, 0.0)] {
            let raw = [0.3, a, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
            e.setpoint_action(ActionMap::Balance, &raw, &mut act);
            assert!((affine(act[1], d.p_min_mw, d.p_max_mw) - p_mw).abs() < 1e-12);
            assert_eq!(act[0], 0.3);
        }
    }

    /// The swing DG `k`'s balance point for the other components of `raw`: where its
    /// component 0 puts it.
    fn balance_mw(e: &AdnEnv, raw: &[f64], k: usize) -> f64 {
        let dev = &e.scenario().devices;
        let mut z = raw.to_vec();
        z[dev.dg_p_slot(k)] = 0.0;
        let mut a = vec![0.0; z.len()];
        e.setpoint_action(ActionMap::Balance, &z, &mut a);
        let d = &dev.dgs[k];
        affine(a[dev.dg_p_slot(k)], d.p_min_mw, d.p_max_mw)
    }

    /// `learner_action` inverts `setpoint_action` on what the environment applies, at
    /// random states of a day.
    #[test]
    fn learner_action_inverts_the_balance_map() {
        let mut e = env();
        let mut rng = StdRng::seed_from_u64(7);
        e.reset(DayChoice::Training, &mut rng);
        let dev = e.scenario().devices.clone();
        let mut checked = 0;
        for _ in 0..e.scenario().steps {
            let raw: Vec<f64> = (0..8).map(|_| rng.random_range(-1.0..=1.0)).collect();
            let (mut act, mut back, mut again) = (vec![0.0; 8], vec![0.0; 8], vec![0.0; 8]);
            e.setpoint_action(ActionMap::Balance, &raw, &mut act);
            e.learner_action(ActionMap::Balance, &act, &mut back);
            e.setpoint_action(ActionMap::Balance, &back, &mut again);
            {
                let k = 1; // the swing DG
                let s = dev.dg_p_slot(k);
                let d = &dev.dgs[k];
                let (p1, p2) = (
                    affine(act[s], d.p_min_mw, d.p_max_mw),
                    affine(again[s], d.p_min_mw, d.p_max_mw),
                );
                assert!((p1 - p2).abs() < 1e-9, "DG {k}: {p1} then {p2} MW");
                // Where the half-window the action moves in is not a point, the learner's
                // action itself comes back.
                let (lo, hi) = d.p_window_mw(e.last_setpoints().dg_p_mw[k]);
                let b = balance_mw(&e, &raw, k);
                let room = if raw[s] >= 0.0 { hi - b } else { b - lo };
                if room > 1e-6 {
                    assert!(
                        (back[s] - raw[s]).abs() < 1e-6,
                        "{} against {}",
                        back[s],
                        raw[s]
                    );
                    checked += 1;
                }
            }
            for s in (0..8).filter(|&s| s != dev.dg_p_slot(1)) {
                assert_eq!(back[s], act[s]);
            }
            let r = e.step(&act);
            if r.terminated || r.truncated {
                break;
            }
        }
        assert!(checked > 50, "{checked}");
    }

    /// `SetpointsExact`: |a| ≥ 0.95 is the bound, the middle is the affine map stretched
    /// by 1/0.95, and the learner's action of a set-point action applies it again.
    #[test]
    fn exact_ends_reach_the_bounds_and_invert() {
        let e = env();
        let m = ActionMap::SetpointsExact;
        let mut out = [0.0; 8];
        e.setpoint_action(
            m,
            &[0.95, -0.96, 1.0, -1.0, 0.475, 0.0, -0.19, 0.9],
            &mut out,
        );
        assert_eq!(&out[..4], &[1.0, -1.0, 1.0, -1.0]);
        assert!((out[4] - 0.5).abs() < 1e-12 && out[5] == 0.0);
        assert!((out[6] + 0.2).abs() < 1e-12 && (out[7] - 0.9 / 0.95).abs() < 1e-12);
        let mut rng = StdRng::seed_from_u64(5);
        for _ in 0..100 {
            let sp: Vec<f64> = (0..8).map(|_| rng.random_range(-1.0..=1.0)).collect();
            let (mut raw, mut again) = ([0.0; 8], [0.0; 8]);
            e.learner_action(m, &sp, &mut raw);
            assert!(raw.iter().all(|x| x.abs() <= 0.95 + 1e-12));
            e.setpoint_action(m, &raw, &mut again);
            for (x, y) in sp.iter().zip(&again) {
                assert!((x - y).abs() < 1e-12, "{x} against {y}");
            }
        }
    }

    /// `BalanceDeadband`: the ends of every component and the zeros of the swing DG and
    /// the batteries are exact; what the learner's action of a set-point action applies is
    /// that set-point action.
    #[test]
    fn deadband_ends_and_zeros_are_exact_and_invert() {
        let mut e = env();
        let mut rng = StdRng::seed_from_u64(3);
        e.reset(DayChoice::Training, &mut rng);
        for _ in 0..40 {
            e.step(&[0.2, 0.4, 0.0, 0.0, 0.1, 0.1, 0.0, 0.0]);
        }
        let m = ActionMap::BalanceDeadband;
        let (mut set, mut at_balance) = ([0.0; 8], [0.0; 8]);
        // DG 1 at its bound from 0.96 on; the swing DG (2) at its balance point anywhere
        // in ±0.09; the batteries idle there.
        e.setpoint_action(
            ActionMap::Balance,
            &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            &mut at_balance,
        );
        e.setpoint_action(m, &[0.96, 0.09, 0.0, 0.0, -0.09, 0.05, 0.0, 0.0], &mut set);
        assert_eq!(set[0], 1.0);
        assert!(
            (set[1] - at_balance[1]).abs() < 1e-12,
            "{} against {}",
            set[1],
            at_balance[1]
        );
        assert_eq!((set[4], set[5]), (0.0, 0.0));
        e.setpoint_action(
            m,
            &[-0.97, -0.99, 0.0, 0.0, 0.97, -1.0, 1.0, -0.96],
            &mut set,
        );
        assert_eq!(
            (set[0], set[4], set[5], set[6], set[7]),
            (-1.0, 1.0, -1.0, 1.0, -1.0)
        );
        // Round trips on random actions.
        for _ in 0..200 {
            let raw: Vec<f64> = (0..8).map(|_| rng.random_range(-1.0..=1.0)).collect();
            let (mut a, mut back, mut again) = (vec![0.0; 8], vec![0.0; 8], vec![0.0; 8]);
            e.setpoint_action(m, &raw, &mut a);
            e.learner_action(m, &a, &mut back);
            e.setpoint_action(m, &back, &mut again);
            let dev = &e.scenario().devices;
            for s in 0..8 {
                let (x, y) = if s == dev.dg_p_slot(1) {
                    let d = &dev.dgs[1];
                    let w = d.p_window_mw(e.last_setpoints().dg_p_mw[1]);
                    let p = |v: f64| clamp(affine(v, d.p_min_mw, d.p_max_mw), w.0, w.1);
                    (p(a[s]), p(again[s]))
                } else {
                    (a[s], again[s])
                };
                assert!((x - y).abs() < 1e-9, "slot {s}: {x} then {y}");
            }
        }
    }
}
