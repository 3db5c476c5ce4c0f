//! The feeder's losses on a far step ([`super::FarBalance`]) as a convex quadratic in
//! the DGs' and batteries' powers: the loss formula of economic dispatch, written for a
//! radial feeder, where a far step has no buses or branches of its own.
//!
//! Branch k (parent → child) carries the net demand of the buses below it less the
//! injections of the devices there, `P_k = c_k − Σ_{i ∈ S_k} x_i` (c_k: the loads and
//! shunts below k less their PV; x_i: a DG's P, a battery's `p_dis − p_ch`), and
//! `Q_k = d_k` (the reactive loads below k; the devices' Q is the near steps' concern),
//! and loses `w_k (P_k² + Q_k²)` MW with `w_k = r_k / (B · V_slack²)` — DistFlow's
//! `r·l/B` with `l = (P² + Q²)/v` at the slack's voltage, the losses below k left out
//! of its flow. Branches with the same device set S share one square:
//!
//! ```text
//! Σ_{k: S_k = S} w_k (c_k − s)² = W_S (s − ĉ_S)² + Σ_k w_k c_k² − W_S ĉ_S²,
//! W_S = Σ w_k,  ĉ_S = Σ w_k c_k / W_S,  s = Σ_{i ∈ S} x_i
//! ```
//!
//! so a step's losses are one cone over as many squares as there are distinct device
//! sets (a handful on a feeder with a few devices), whatever the feeder's size.

use super::input::DayData;
use super::tree::Tree;

/// The devices a branch's flow passes to (those at or below its child bus).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub(super) struct DeviceSet {
    pub dgs: Vec<usize>,
    pub batteries: Vec<usize>,
}

/// The branches grouped by the devices below them (see the module doc).
#[derive(Clone, Debug)]
pub(super) struct FarLosses {
    /// Every distinct device set and its branches (oriented indices); the empty set too.
    pub groups: Vec<(DeviceSet, Vec<usize>)>,
}

/// One step's loss quadratic: `Σ_g weight_g (s_g − centre_g)² + constant_mw`, `s_g` the
/// summed injections of group g's devices.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct StepLosses {
    /// (group index, W_S, ĉ_S) for every group with a device and a branch of resistance.
    pub squares: Vec<(usize, f64, f64)>,
    pub constant_mw: f64,
}

impl FarLosses {
    pub fn of(d: &DayData, tree: &Tree) -> FarLosses {
        let n = d.buses.len();
        let mut below: Vec<DeviceSet> = vec![DeviceSet::default(); n];
        for (k, g) in d.dgs.iter().enumerate() {
            below[g.bus].dgs.push(k);
        }
        for (k, b) in d.batteries.iter().enumerate() {
            below[b.bus].batteries.push(k);
        }
        // The branches are in breadth-first order: in reverse, a child's set is whole
        // before it is added to its parent's.
        for br in tree.branches.iter().rev() {
            let child = below[br.child].clone();
            let parent = &mut below[br.parent];
            parent.dgs.extend(child.dgs);
            parent.batteries.extend(child.batteries);
        }
        let mut groups: Vec<(DeviceSet, Vec<usize>)> = Vec::new();
        for (k, br) in tree.branches.iter().enumerate() {
            let mut set = below[br.child].clone();
            set.dgs.sort_unstable();
            set.batteries.sort_unstable();
            match groups.iter_mut().find(|(s, _)| *s == set) {
                Some((_, ks)) => ks.push(k),
                None => groups.push((set, vec![k])),
            }
        }
        FarLosses { groups }
    }

    /// The loss quadratic of model step `t` of `d`.
    pub fn at_step(&self, d: &DayData, tree: &Tree, bs_mvar: &[f64], t: usize) -> StepLosses {
        let n = d.buses.len();
        let mut c: Vec<f64> = (0..n)
            .map(|j| d.load_p_mw[t][j] + d.buses[j].gs_mw)
            .collect();
        let mut q: Vec<f64> = (0..n).map(|j| d.load_q_mvar[t][j] - bs_mvar[j]).collect();
        for pv in &d.pvs {
            c[pv.bus] -= pv.p_available_mw[t].clamp(0.0, pv.s_max_mva);
        }
        for br in tree.branches.iter().rev() {
            c[br.parent] += c[br.child];
            q[br.parent] += q[br.child];
        }
        let v0 = d.slack_vm_pu * d.slack_vm_pu;
        let w = |k: usize| tree.branches[k].r_pu / (d.base_mva * v0);
        let mut out = StepLosses {
            squares: Vec::new(),
            constant_mw: 0.0,
        };
        for (g, (set, branches)) in self.groups.iter().enumerate() {
            let flow = |k: usize| c[tree.branches[k].child];
            let reactive = |k: usize| q[tree.branches[k].child];
            let weight: f64 = branches.iter().map(|&k| w(k)).sum();
            out.constant_mw += branches
                .iter()
                .map(|&k| w(k) * (flow(k).powi(2) + reactive(k).powi(2)))
                .sum::<f64>();
            let has_devices = !set.dgs.is_empty() || !set.batteries.is_empty();
            if has_devices && weight > 0.0 {
                let centre = branches.iter().map(|&k| w(k) * flow(k)).sum::<f64>() / weight;
                out.constant_mw -= weight * centre * centre;
                out.squares.push((g, weight, centre));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::baseline::input::{BessData, BranchData, BusData, DgData, PvData};

    fn bus(id: u32) -> BusData {
        BusData {
            id,
            gs_mw: 0.0,
            bs_mvar: 0.0,
        }
    }

    fn line(from: usize, to: usize, r_pu: f64) -> BranchData {
        BranchData {
            from,
            to,
            r_pu,
            x_pu: 0.0,
            b_pu: 0.0,
            case_index: 0,
        }
    }

    /// Slack 0 — 1 — 2, with a branch 1 — 3: a DG at bus 2, a battery at bus 3, PV at 1.
    fn feeder() -> DayData {
        DayData {
            case_name: "y".into(),
            day: "d".into(),
            base_mva: 10.0,
            buses: (1..=4).map(bus).collect(),
            slack: 0,
            slack_vm_pu: 1.0,
            branches: vec![line(0, 1, 0.01), line(1, 2, 0.02), line(1, 3, 0.03)],
            dgs: vec![DgData {
                bus: 2,
                p_min_mw: 0.0,
                p_max_mw: 1.0,
                q_min_mvar: 0.0,
                q_max_mvar: 0.0,
                ramp_mw_per_step: 1.0,
                p_initial_mw: 0.0,
                cost_per_kwh: 0.1,
            }],
            pvs: vec![PvData {
                bus: 1,
                s_max_mva: 1.0,
                p_available_mw: vec![0.2],
            }],
            batteries: vec![BessData {
                bus: 3,
                p_min_mw: -1.0,
                p_max_mw: 1.0,
                energy_mwh: 1.0,
                soc_min_frac: 0.0,
                soc_max_frac: 1.0,
                soc_initial_frac: 0.5,
                efficiency: 1.0,
                cost_charge_per_kwh: 0.0,
                cost_discharge_per_kwh: 0.0,
            }],
            steps: 1,
            dt_h: 1.0,
            v_min_pu: 0.9,
            v_max_pu: 1.1,
            s_max_mva: 10.0,
            load_p_mw: vec![vec![0.0, 0.5, 0.8, 0.6]],
            load_q_mvar: vec![vec![0.0, 0.1, 0.2, 0.3]],
            buy_price_per_kwh: vec![0.5],
            sell_price_per_kwh: vec![0.3],
            step_span: vec![],
        }
    }

    /// The grouped quadratic equals the branch-by-branch sum `Σ w_k (P_k² + Q_k²)` for
    /// any injections (worked by hand for this feeder).
    #[test]
    fn grouped_losses_equal_the_sum_over_branches() {
        let d = feeder();
        let tree = Tree::orient(&d).unwrap();
        let far = FarLosses::of(&d, &tree);
        // Three branches, three device sets: {dg0, bess0} above bus 1, {dg0}, {bess0}.
        assert_eq!(far.groups.len(), 3);
        let step = far.at_step(&d, &tree, &[0.0; 4], 0);
        for (x_dg, x_bess) in [(0.0, 0.0), (0.7, -0.4), (1.0, 1.0), (0.3, 0.9)] {
            let grouped: f64 = step
                .squares
                .iter()
                .map(|&(g, weight, centre)| {
                    let set = &far.groups[g].0;
                    let s = set.dgs.len() as f64 * x_dg + set.batteries.len() as f64 * x_bess;
                    weight * (s - centre).powi(2)
                })
                .sum::<f64>()
                + step.constant_mw;
            // By hand: P_01 = 0.5 − 0.2 + 0.8 + 0.6 − x_dg − x_bess, Q_01 = 0.6;
            // P_12 = 0.8 − x_dg, Q_12 = 0.2; P_13 = 0.6 − x_bess, Q_13 = 0.3; w = r/10.
            let by_branch = 0.001 * ((1.7 - x_dg - x_bess).powi(2) + 0.36)
                + 0.002 * ((0.8 - x_dg).powi(2) + 0.04)
                + 0.003 * ((0.6 - x_bess).powi(2) + 0.09);
            assert!(
                (grouped - by_branch).abs() < 1e-12,
                "({x_dg}, {x_bess}): {grouped} against {by_branch}"
            );
        }
    }
}
