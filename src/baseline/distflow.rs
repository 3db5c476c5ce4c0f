//! The day-ahead DistFlow MISOCP (branch flow model of Baran & Wu, cone relaxation of
//! Farivar & Low) over the T steps of a day. Branches are oriented away from the slack;
//! for the branch i→j (parent i) at step t, in MW, MVAr and pu, with B = base_mva:
//!
//! ```text
//! v_j = v_i − 2(r P_ij + x Q_ij)/B + (r² + x²) l_ij/B²          voltage drop
//! P_ij − r l_ij/B + p_gen,j − p_load,j − g_j v_j = Σ_k P_jk         active balance, eq. (1)
//! Q_ij − x l_ij/B + q_gen,j − q_load,j + b_j v_j = Σ_k Q_jk         reactive balance, eq. (2)
//! P_ij² + Q_ij² ≤ l_ij v_i                                          cone (relaxed l v = P² + Q²)
//! P_ij² + Q_ij² ≤ S²,  Pr_ij² + Qr_ij² ≤ S²                          eq. (17) at both ends
//! Pr_ij = P_ij − r l_ij/B,  Qr_ij = Q_ij − x l_ij/B                  receiving-end flow
//! V_min² ≤ v_j ≤ V_max²,  v_slack = V_slack²                        eq. (16)
//! ```
//!
//! `v` is the squared voltage (pu²) and `l` the squared current scaled by B² (so the
//! cone reads `P² + Q² ≤ l·v` in MW and MVAr). Devices (eqs. 9–15): DG P and Q in their
//! ranges with ramps `|p_t − p_{t−1}| ≤ R` (p_{−1} = `p_initial_mw`); PV `P = P_av` and
//! the inverter circle `P² + Q² ≤ S_pv²`; BESS `p = p_dis − p_ch` with a binary `u`
//! (`p_dis ≤ P_max u`, `p_ch ≤ −P_min (1 − u)`) and
//! `soc_t = soc_{t−1} − p_dis Δt/(η E) + η p_ch Δt/E` in `[SOC_min, SOC_max]`. The grid
//! exchange is `P_0 = p_buy − p_sell` with a binary (`p_buy ≤ M z`, `p_sell ≤ M(1 − z)`).
//! Objective, eqs. (5)–(8), in k: `Σ_t Δt (Σ ρ_DG p_dg + Σ(ρ_dis p_dis + ρ_ch p_ch)
//! + ρ_buy p_buy − ρ_sell p_sell)`. No end-of-day SOC target: the env has none either.

use super::input::DayData;
use super::model::{Problem, Sense, VarId, VarInfo, VarType};
use super::BaselineError;

const INF: f64 = f64::INFINITY;

/// The variables of one step, by role (indices in scenario / case order).
#[derive(Clone, Debug, Default)]
pub struct StepVars {
    /// Per bus index.
    pub v: Vec<VarId>,
    /// Per oriented branch (see [`MisocpModel::tree`]).
    pub l: Vec<VarId>,
    pub p: Vec<VarId>,
    pub q: Vec<VarId>,
    pub pr: Vec<VarId>,
    pub qr: Vec<VarId>,
    pub dg_p: Vec<VarId>,
    pub dg_q: Vec<VarId>,
    pub pv_p: Vec<VarId>,
    pub pv_q: Vec<VarId>,
    pub bess_dis: Vec<VarId>,
    pub bess_ch: Vec<VarId>,
    pub bess_u: Vec<VarId>,
    pub bess_soc: Vec<VarId>,
    pub p_buy: Option<VarId>,
    pub p_sell: Option<VarId>,
    pub q_grid: Option<VarId>,
}

/// A branch oriented away from the slack: `parent → child`, per unit.
#[derive(Clone, Debug, PartialEq)]
pub struct TreeBranch {
    pub parent: usize,
    pub child: usize,
    pub r_pu: f64,
    pub x_pu: f64,
    /// Index into `DayData::branches`.
    pub data_index: usize,
}

/// The DistFlow MISOCP of one day: the solver-neutral problem plus what it takes to
/// read a solution back (which variable is which device at which step).
#[derive(Clone, Debug)]
pub struct MisocpModel {
    pub problem: Problem,
    pub data: DayData,
    pub tree: Vec<TreeBranch>,
    pub steps: Vec<StepVars>,
}

/// Orients the in-service branches away from the slack; a mesh or an island is refused.
fn orient(d: &DayData) -> Result<Vec<TreeBranch>, BaselineError> {
    let n = d.buses.len();
    let id = |i: usize| d.buses[i].id;
    if d.branches.len() + 1 != n {
        return Err(BaselineError::Unsupported(format!(
            "{} in-service branches for {n} buses: the branch flow model needs a radial feeder (n − 1 branches)",
            d.branches.len()
        )));
    }
    let mut adj: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (k, b) in d.branches.iter().enumerate() {
        if b.from >= n || b.to >= n || b.from == b.to {
            return Err(BaselineError::Unsupported(format!(
                "branch {k} joins bus indices {} and {}",
                b.from, b.to
            )));
        }
        adj[b.from].push(k);
        adj[b.to].push(k);
    }
    let mut seen = vec![false; n];
    seen[d.slack] = true;
    let mut queue = std::collections::VecDeque::from([d.slack]);
    let mut tree = Vec::with_capacity(n.saturating_sub(1));
    while let Some(i) = queue.pop_front() {
        for &k in &adj[i] {
            let b = &d.branches[k];
            let j = if b.from == i { b.to } else { b.from };
            if seen[j] {
                continue;
            }
            seen[j] = true;
            tree.push(TreeBranch {
                parent: i,
                child: j,
                r_pu: b.r_pu,
                x_pu: b.x_pu,
                data_index: k,
            });
            queue.push_back(j);
        }
    }
    if let Some(j) = seen.iter().position(|s| !s) {
        return Err(BaselineError::Unsupported(format!(
            "bus {} is not connected to the slack bus {}",
            id(j),
            id(d.slack)
        )));
    }
    Ok(tree)
}

/// Device tags for names: `18` for the only DG at bus 18, `18_n1` when two share a bus.
fn tags(buses: impl Iterator<Item = usize> + Clone, d: &DayData) -> Vec<String> {
    let all: Vec<usize> = buses.collect();
    all.iter()
        .enumerate()
        .map(|(k, &b)| {
            let shared = all.iter().filter(|&&o| o == b).count() > 1;
            if shared {
                format!("{}_n{k}", d.buses[b].id)
            } else {
                d.buses[b].id.to_string()
            }
        })
        .collect()
}

/// Builds the model of `data`'s day and checks it against the writers' rules.
pub fn build_from_data(data: DayData) -> Result<MisocpModel, BaselineError> {
    let d = &data;
    let tree = orient(d)?;
    let (n, t_max) = (d.buses.len(), d.steps);
    for (what, len) in [
        ("load factors", d.load_factor.len()),
        ("buy prices", d.buy_price_per_kwh.len()),
        ("sell prices", d.sell_price_per_kwh.len()),
    ] {
        if len < t_max {
            return Err(BaselineError::InvalidModel(format!(
                "{len} {what} for {t_max} steps"
            )));
        }
    }
    if let Some(pv) = d.pvs.iter().find(|pv| pv.p_available_mw.len() < t_max) {
        return Err(BaselineError::InvalidModel(format!(
            "PV at bus {}: {} steps of availability for {t_max}",
            d.buses[pv.bus].id,
            pv.p_available_mw.len()
        )));
    }
    let base = d.base_mva;
    let s2 = d.s_max_mva * d.s_max_mva;
    // Line charging as shunts of b/2 at both ends (MVAr at 1 pu).
    let mut bs_mvar: Vec<f64> = d.buses.iter().map(|b| b.bs_mvar).collect();
    for b in &d.branches {
        bs_mvar[b.from] += b.b_pu * base / 2.0;
        bs_mvar[b.to] += b.b_pu * base / 2.0;
    }
    let slack_children = tree.iter().filter(|b| b.parent == d.slack).count() as f64;
    let max_f = d.load_factor.iter().fold(0.0_f64, |m, f| m.max(f.abs()));
    // Big-M of the exchange binary: |P_0| is at most what the slack's branches carry plus
    // the slack bus's own load.
    let big_m = slack_children * d.s_max_mva
        + d.buses[d.slack].pd_mw.abs() * max_f
        + d.buses[d.slack].gs_mw.abs()
        + 1.0;
    let dg_tag = tags(d.dgs.iter().map(|x| x.bus), d);
    let pv_tag = tags(d.pvs.iter().map(|x| x.bus), d);
    let bess_tag = tags(d.batteries.iter().map(|x| x.bus), d);
    let bus_id = |i: usize| d.buses[i].id;
    let mut parent_of: Vec<Option<usize>> = vec![None; n];
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (k, b) in tree.iter().enumerate() {
        parent_of[b.child] = Some(k);
        children[b.parent].push(k);
    }
    let br_name = |b: &TreeBranch| format!("{}_{}", bus_id(b.parent), bus_id(b.child));

    let mut pb = Problem::new(
        &format!("rl2_distflow_{}_{}", d.case_name, d.day)
            .replace(|c: char| !c.is_ascii_alphanumeric(), "_"),
    );
    let mut steps = Vec::with_capacity(t_max);
    for t in 0..t_max {
        let s = format!("t{t:03}");
        let info = |quantity, unit| VarInfo {
            quantity,
            unit,
            step: Some(t),
            ..VarInfo::default()
        };
        let bus_info = |quantity, unit, i: usize| VarInfo {
            bus: Some(bus_id(i)),
            ..info(quantity, unit)
        };
        let br_info = |quantity, unit, b: &TreeBranch| VarInfo {
            branch: Some((bus_id(b.parent), bus_id(b.child))),
            ..info(quantity, unit)
        };
        let dev_info = |quantity, unit, kind: &str, k: usize, i: usize| VarInfo {
            device: Some(format!("{kind}{k}")),
            ..bus_info(quantity, unit, i)
        };
        let c = VarType::Continuous;
        let mut sv = StepVars::default();
        for i in 0..n {
            let (lb, ub) = if i == d.slack {
                (d.slack_vm_pu.powi(2), d.slack_vm_pu.powi(2))
            } else {
                (d.v_min_pu.powi(2), d.v_max_pu.powi(2))
            };
            sv.v.push(pb.add_var(
                format!("v_{}_{s}", bus_id(i)),
                lb,
                ub,
                c,
                0.0,
                bus_info("bus_v_sq", "pu^2", i),
            )?);
        }
        let l_max = s2 / d.v_min_pu.min(d.slack_vm_pu).powi(2);
        for b in &tree {
            let nm = br_name(b);
            sv.l.push(pb.add_var(
                format!("l_{nm}_{s}"),
                0.0,
                l_max,
                c,
                0.0,
                br_info("branch_l", "MVA^2/pu^2", b),
            )?);
            let sm = d.s_max_mva;
            sv.p.push(pb.add_var(
                format!("p_br_{nm}_{s}"),
                -sm,
                sm,
                c,
                0.0,
                br_info("branch_p_send", "MW", b),
            )?);
            sv.q.push(pb.add_var(
                format!("q_br_{nm}_{s}"),
                -sm,
                sm,
                c,
                0.0,
                br_info("branch_q_send", "MVAr", b),
            )?);
            sv.pr.push(pb.add_var(
                format!("pr_br_{nm}_{s}"),
                -sm,
                sm,
                c,
                0.0,
                br_info("branch_p_recv", "MW", b),
            )?);
            sv.qr.push(pb.add_var(
                format!("qr_br_{nm}_{s}"),
                -sm,
                sm,
                c,
                0.0,
                br_info("branch_q_recv", "MVAr", b),
            )?);
        }
        for (k, g) in d.dgs.iter().enumerate() {
            let (tag, cost) = (&dg_tag[k], g.cost_per_kwh * d.dt_h);
            sv.dg_p.push(pb.add_var(
                format!("p_dg_{tag}_{s}"),
                g.p_min_mw,
                g.p_max_mw,
                c,
                cost,
                dev_info("dg_p", "MW", "dg", k, g.bus),
            )?);
            sv.dg_q.push(pb.add_var(
                format!("q_dg_{tag}_{s}"),
                g.q_min_mvar,
                g.q_max_mvar,
                c,
                0.0,
                dev_info("dg_q", "MVAr", "dg", k, g.bus),
            )?);
        }
        for (k, pv) in d.pvs.iter().enumerate() {
            let (tag, sm) = (&pv_tag[k], pv.s_max_mva);
            let p_av = pv.p_available_mw[t].clamp(0.0, sm);
            sv.pv_p.push(pb.add_var(
                format!("p_pv_{tag}_{s}"),
                p_av,
                p_av,
                c,
                0.0,
                dev_info("pv_p", "MW", "pv", k, pv.bus),
            )?);
            sv.pv_q.push(pb.add_var(
                format!("q_pv_{tag}_{s}"),
                -sm,
                sm,
                c,
                0.0,
                dev_info("pv_q", "MVAr", "pv", k, pv.bus),
            )?);
        }
        for (k, bt) in d.batteries.iter().enumerate() {
            let tag = &bess_tag[k];
            let dev = |q, u| dev_info(q, u, "bess", k, bt.bus);
            sv.bess_dis.push(pb.add_var(
                format!("p_dis_{tag}_{s}"),
                0.0,
                bt.p_max_mw.max(0.0),
                c,
                bt.cost_discharge_per_kwh * d.dt_h,
                dev("bess_p_dis", "MW"),
            )?);
            sv.bess_ch.push(pb.add_var(
                format!("p_ch_{tag}_{s}"),
                0.0,
                (-bt.p_min_mw).max(0.0),
                c,
                bt.cost_charge_per_kwh * d.dt_h,
                dev("bess_p_ch", "MW"),
            )?);
            sv.bess_u.push(pb.add_var(
                format!("u_dis_{tag}_{s}"),
                0.0,
                1.0,
                VarType::Binary,
                0.0,
                dev("bess_u_dis", "1 = may discharge, 0 = may charge"),
            )?);
            sv.bess_soc.push(pb.add_var(
                format!("soc_{tag}_{s}"),
                bt.soc_min_frac,
                bt.soc_max_frac,
                c,
                0.0,
                dev("bess_soc", "fraction of energy_mwh"),
            )?);
        }
        let (buy, sell) = (
            d.buy_price_per_kwh[t] * d.dt_h,
            d.sell_price_per_kwh[t] * d.dt_h,
        );
        let p_buy = pb.add_var(
            format!("p_buy_{s}"),
            0.0,
            big_m,
            c,
            buy,
            info("grid_p_buy", "MW"),
        )?;
        let p_sell = pb.add_var(
            format!("p_sell_{s}"),
            0.0,
            big_m,
            c,
            -sell,
            info("grid_p_sell", "MW"),
        )?;
        let z = pb.add_var(
            format!("u_buy_{s}"),
            0.0,
            1.0,
            VarType::Binary,
            0.0,
            info("grid_u_buy", "1 = may buy, 0 = may sell"),
        )?;
        let q_grid = pb.add_var(
            format!("q_grid_{s}"),
            -INF,
            INF,
            c,
            0.0,
            info("grid_q", "MVAr"),
        )?;
        (sv.p_buy, sv.p_sell, sv.q_grid) = (Some(p_buy), Some(p_sell), Some(q_grid));

        // Exchange binary, eq. (8).
        pb.add_row(
            format!("buy_on_{s}"),
            vec![(p_buy, 1.0), (z, -big_m)],
            Sense::Le,
            0.0,
        );
        pb.add_row(
            format!("sell_on_{s}"),
            vec![(p_sell, 1.0), (z, big_m)],
            Sense::Le,
            big_m,
        );
        // Power balance at every bus, eqs. (1)–(2).
        let f = d.load_factor[t];
        for j in 0..n {
            let mut p_terms = vec![(sv.v[j], -d.buses[j].gs_mw)];
            let mut q_terms = vec![(sv.v[j], bs_mvar[j])];
            if j == d.slack {
                p_terms.extend([(p_buy, 1.0), (p_sell, -1.0)]);
                q_terms.push((q_grid, 1.0));
            }
            if let Some(k) = parent_of[j] {
                let b = &tree[k];
                p_terms.extend([(sv.p[k], 1.0), (sv.l[k], -b.r_pu / base)]);
                q_terms.extend([(sv.q[k], 1.0), (sv.l[k], -b.x_pu / base)]);
            }
            for &k in &children[j] {
                p_terms.push((sv.p[k], -1.0));
                q_terms.push((sv.q[k], -1.0));
            }
            for k in (0..d.dgs.len()).filter(|&k| d.dgs[k].bus == j) {
                p_terms.push((sv.dg_p[k], 1.0));
                q_terms.push((sv.dg_q[k], 1.0));
            }
            for k in (0..d.pvs.len()).filter(|&k| d.pvs[k].bus == j) {
                p_terms.push((sv.pv_p[k], 1.0));
                q_terms.push((sv.pv_q[k], 1.0));
            }
            for k in (0..d.batteries.len()).filter(|&k| d.batteries[k].bus == j) {
                p_terms.extend([(sv.bess_dis[k], 1.0), (sv.bess_ch[k], -1.0)]);
            }
            let id = bus_id(j);
            pb.add_row(
                format!("bal_p_{id}_{s}"),
                p_terms,
                Sense::Eq,
                d.buses[j].pd_mw * f,
            );
            pb.add_row(
                format!("bal_q_{id}_{s}"),
                q_terms,
                Sense::Eq,
                d.buses[j].qd_mvar * f,
            );
        }
        // Branches: voltage drop, receiving end, cone, capacity at both ends (eq. 17).
        for (k, b) in tree.iter().enumerate() {
            let nm = br_name(b);
            let z2 = (b.r_pu * b.r_pu + b.x_pu * b.x_pu) / (base * base);
            let drop = vec![
                (sv.v[b.child], 1.0),
                (sv.v[b.parent], -1.0),
                (sv.p[k], 2.0 * b.r_pu / base),
                (sv.q[k], 2.0 * b.x_pu / base),
                (sv.l[k], -z2),
            ];
            pb.add_row(format!("vdrop_{nm}_{s}"), drop, Sense::Eq, 0.0);
            pb.add_row(
                format!("recv_p_{nm}_{s}"),
                vec![(sv.pr[k], 1.0), (sv.p[k], -1.0), (sv.l[k], b.r_pu / base)],
                Sense::Eq,
                0.0,
            );
            pb.add_row(
                format!("recv_q_{nm}_{s}"),
                vec![(sv.qr[k], 1.0), (sv.q[k], -1.0), (sv.l[k], b.x_pu / base)],
                Sense::Eq,
                0.0,
            );
            let (p, q, l, vi) = (sv.p[k], sv.q[k], sv.l[k], sv.v[b.parent]);
            pb.add_quad_row(
                format!("cone_{nm}_{s}"),
                vec![],
                vec![(p, p, 1.0), (q, q, 1.0), (l, vi, -1.0)],
                0.0,
            );
            pb.add_quad_row(
                format!("cap_s_{nm}_{s}"),
                vec![],
                vec![(p, p, 1.0), (q, q, 1.0)],
                s2,
            );
            let (pr, qr) = (sv.pr[k], sv.qr[k]);
            pb.add_quad_row(
                format!("cap_r_{nm}_{s}"),
                vec![],
                vec![(pr, pr, 1.0), (qr, qr, 1.0)],
                s2,
            );
        }
        // DG ramps, eq. (11); the first step ramps from p_initial_mw.
        for (k, g) in d.dgs.iter().enumerate() {
            let tag = &dg_tag[k];
            let (mut terms, prev_rhs) = (
                vec![(sv.dg_p[k], 1.0)],
                if t == 0 { g.p_initial_mw } else { 0.0 },
            );
            if t > 0 {
                terms.push((steps_prev(&steps).dg_p[k], -1.0));
            }
            pb.add_row(
                format!("ramp_up_dg_{tag}_{s}"),
                terms.clone(),
                Sense::Le,
                prev_rhs + g.ramp_mw_per_step,
            );
            pb.add_row(
                format!("ramp_dn_dg_{tag}_{s}"),
                terms,
                Sense::Ge,
                prev_rhs - g.ramp_mw_per_step,
            );
        }
        // PV inverter circle, eq. (12).
        for (k, pv) in d.pvs.iter().enumerate() {
            let (p, q) = (sv.pv_p[k], sv.pv_q[k]);
            pb.add_quad_row(
                format!("circle_pv_{}_{s}", pv_tag[k]),
                vec![],
                vec![(p, p, 1.0), (q, q, 1.0)],
                pv.s_max_mva.powi(2),
            );
        }
        // BESS: no simultaneous charge and discharge; SOC dynamics, eq. (15).
        for (k, bt) in d.batteries.iter().enumerate() {
            let tag = &bess_tag[k];
            let (dis, ch, u, soc) = (sv.bess_dis[k], sv.bess_ch[k], sv.bess_u[k], sv.bess_soc[k]);
            let ch_max = (-bt.p_min_mw).max(0.0);
            pb.add_row(
                format!("dis_on_{tag}_{s}"),
                vec![(dis, 1.0), (u, -bt.p_max_mw.max(0.0))],
                Sense::Le,
                0.0,
            );
            pb.add_row(
                format!("ch_on_{tag}_{s}"),
                vec![(ch, 1.0), (u, ch_max)],
                Sense::Le,
                ch_max,
            );
            let e = bt.energy_mwh;
            let mut terms = vec![
                (soc, 1.0),
                (dis, d.dt_h / (bt.efficiency * e)),
                (ch, -bt.efficiency * d.dt_h / e),
            ];
            let rhs = if t == 0 { bt.soc_initial_frac } else { 0.0 };
            if t > 0 {
                terms.push((steps_prev(&steps).bess_soc[k], -1.0));
            }
            pb.add_row(format!("soc_dyn_{tag}_{s}"), terms, Sense::Eq, rhs);
        }
        steps.push(sv);
    }
    pb.validate()?;
    Ok(MisocpModel {
        problem: pb,
        data,
        tree,
        steps,
    })
}

fn steps_prev(steps: &[StepVars]) -> &StepVars {
    // Called only for t > 0, after step t − 1 was pushed.
    &steps[steps.len() - 1]
}

#[cfg(test)]
#[path = "distflow_tests.rs"]
mod tests;
