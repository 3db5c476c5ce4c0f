//! The day-ahead DistFlow MISOCP (branch flow model of Baran & Wu, cone relaxation of
//! Farivar & Low) over the T steps of a day. Branches are oriented away from the slack;
//! for the branch i→j (parent i) at step t, in MW, MVAr and pu, with B = base_mva:
//!
//! ```text
//! v_j = v_i − 2(r P_ij + x Q_ij)/B + (r² + x²) l_ij/B²          voltage drop
//! P_ij − r l_ij/B + p_gen,j − p_load,j − g_j v_j = Σ_k P_jk         active balance, eq. (1)
//! Q_ij − x l_ij/B + q_gen,j − q_load,j + b_j v_j = Σ_k Q_jk         reactive balance, eq. (2)
//! P_ij² + Q_ij² ≤ l_ij v_i                                          cone (relaxed l v = P² + Q²)
//! P_ij² + Q_ij² ≤ S_max²                                            eq. (17), sending end
//! V_min² ≤ v_j ≤ V_max²,  v_slack = V_slack²                        eq. (16)
//! ```
//!
//! `v` is the squared voltage (pu²) and `l` the squared current scaled by B² (so the
//! cone reads `P² + Q² ≤ l·v` in MW and MVAr). Loads are `P_base · f_t`, `Q_base · f_t`.
//! Devices (eqs. 9–15): DG P and Q in their ranges with ramps `|p_t − p_{t−1}| ≤ R`
//! (p_{−1} = `p_initial_mw`); PV `P = P_av` and the inverter circle `P² + Q² ≤ S_pv²`;
//! BESS `p = p_dis − p_ch` with a binary `u` (`p_dis ≤ P_max u`, `p_ch ≤ −P_min (1 − u)`,
//! no simultaneous charge and discharge) and
//! `soc_t = soc_{t−1} − p_dis Δt/(η E) + η p_ch Δt/E` in `[SOC_min, SOC_max]`. The grid
//! exchange is `P_0 = p_buy − p_sell` with a binary (`p_buy ≤ M z`, `p_sell ≤ M(1 − z)`).
//! Objective, eqs. (5)–(8), in k: `Σ_t Δt (Σ ρ_DG p_dg + Σ(ρ_dis p_dis + ρ_ch p_ch)
//! + ρ_buy p_buy − ρ_sell p_sell)`. No end-of-day SOC target: the env has none either.
//!
//! The capacity is imposed at the sending end, as eq. (17) is written; the receiving end
//! carries less by the branch losses when power flows away from the slack, more only when
//! it flows back towards it, and the AC re-check counts any violation either way.

use super::input::DayData;
use super::model::{Problem, VarId, VarInfo, VarType};
use super::tree::{device_tags, Tree};
use super::BaselineError;

/// The variables of one step, by role (indices in scenario / case order).
#[derive(Clone, Debug, Default)]
pub struct StepVars {
    /// Per bus index; empty on a [`FarBalance`] step, as are `l`, `p`, `q` and the
    /// slacks.
    pub v: Vec<VarId>,
    /// Per oriented branch (see [`MisocpModel::tree`]).
    pub l: Vec<VarId>,
    pub p: Vec<VarId>,
    pub q: Vec<VarId>,
    pub dg_p: Vec<VarId>,
    pub dg_q: Vec<VarId>,
    pub pv_p: Vec<VarId>,
    pub pv_q: Vec<VarId>,
    pub bess_dis: Vec<VarId>,
    pub bess_ch: Vec<VarId>,
    pub bess_u: Vec<VarId>,
    pub bess_soc: Vec<VarId>,
    pub p_buy: VarId,
    pub p_sell: VarId,
    pub u_buy: VarId,
    pub q_grid: VarId,
    /// Per bus index, the voltage band's slack (pu²) under [`ModelOptions::voltage_slack`];
    /// empty with the hard band.
    pub v_slack: Vec<Option<VarId>>,
    /// Per oriented branch, the capacity's slack (MVA²) under
    /// [`ModelOptions::capacity_slack`]; empty with the hard capacity.
    pub s_slack: Vec<VarId>,
}

impl StepVars {
    /// Whether the step models the feeder (buses and branches), not only a
    /// [`FarBalance`].
    pub fn models_network(&self) -> bool {
        !self.v.is_empty()
    }
}

/// How the model treats the voltage band.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ModelOptions {
    /// `None`: the hard band of eq. (16). `Some(c)`: a soft band, `V_min² − s ≤ v ≤
    /// V_max² + s` with `s ≥ 0` costing `c` k per pu² — what a controller that must act
    /// from a measured state does when the hard band cannot be met (a load jump against
    /// the DGs' ramps); the AC power flow still counts every violation.
    pub voltage_slack: Option<f64>,
    /// `None`: the hard capacity of eq. (17). `Some(c)`: `P² + Q² ≤ S_max² + τ` with
    /// `τ ≥ 0` costing `c` k per MVA² (an overloaded feeder must not stop the controller).
    pub capacity_slack: Option<f64>,
    /// `None`: every step models the feeder. `Some(b)`: the steps from `b.from_step` on
    /// are one active-power balance each ([`FarBalance`]).
    pub far_balance: Option<FarBalance>,
}

/// The far steps of a controller's model as one active-power balance each, without
/// the feeder's buses and branches: the substation exchange, the DGs, the PV and the
/// batteries (with their limits, ramps and SOC dynamics) meet the buses' summed demand
/// and the feeder's losses, a convex quadratic in the devices' powers
/// ([`super::far_losses`]), so that where a device sits still changes what its
/// energy is worth. No voltages or capacities there: what the far steps carry into
/// the near ones is energy (the batteries' SOC, the DGs' ramps), and the steps
/// modelled one by one still meet the band and the ratings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FarBalance {
    /// The first model step without the feeder (at least 1: the current step always
    /// models it).
    pub from_step: usize,
}

/// The DistFlow MISOCP of one day: the solver-neutral problem plus what it takes to
/// read a solution back (which variable is which device at which step).
#[derive(Clone, Debug)]
pub struct MisocpModel {
    pub problem: Problem,
    pub data: DayData,
    pub tree: Tree,
    pub steps: Vec<StepVars>,
}

pub(super) struct Builder<'a> {
    pub(super) pb: Problem,
    pub(super) d: &'a DayData,
    pub(super) tree: &'a Tree,
    pub(super) dg_tag: Vec<String>,
    pub(super) pv_tag: Vec<String>,
    pub(super) bess_tag: Vec<String>,
    /// Bus susceptance with line charging lumped as b/2 at both ends, MVAr at 1 pu.
    pub(super) bs_mvar: Vec<f64>,
    /// Bound on |P_0| for the exchange binary.
    pub(super) big_m: f64,
    pub(super) options: ModelOptions,
    /// The branches grouped by the devices below them, with a far balance.
    pub(super) far_losses: Option<super::far_losses::FarLosses>,
}

/// Builds the model of `data`'s day and checks it against the writers' rules.
pub fn build_from_data(data: DayData) -> Result<MisocpModel, BaselineError> {
    build_with(data, ModelOptions::default())
}

/// As [`build_from_data`], with a soft voltage band if `options` says so.
pub fn build_with(data: DayData, options: ModelOptions) -> Result<MisocpModel, BaselineError> {
    let d = &data;
    let tree = Tree::orient(d)?;
    let t_max = d.steps;
    let n_bus = d.buses.len();
    if let Some(row) = d
        .load_p_mw
        .iter()
        .chain(&d.load_q_mvar)
        .find(|r| r.len() != n_bus)
    {
        return Err(BaselineError::InvalidModel(format!(
            "a step's bus loads have {} values for {n_bus} buses",
            row.len()
        )));
    }
    let series = [
        ("steps of bus loads (P)", d.load_p_mw.len()),
        ("steps of bus loads (Q)", d.load_q_mvar.len()),
        ("buy prices", d.buy_price_per_kwh.len()),
        ("sell prices", d.sell_price_per_kwh.len()),
    ];
    for (what, len) in series.into_iter().chain(
        d.pvs
            .iter()
            .map(|pv| ("PV availabilities", pv.p_available_mw.len())),
    ) {
        if len < t_max {
            return Err(BaselineError::InvalidModel(format!(
                "{len} {what} for {t_max} steps"
            )));
        }
    }
    let mut bs_mvar: Vec<f64> = d.buses.iter().map(|b| b.bs_mvar).collect();
    for b in &d.branches {
        bs_mvar[b.from] += b.b_pu * d.base_mva / 2.0;
        bs_mvar[b.to] += b.b_pu * d.base_mva / 2.0;
    }
    // |P_0| is at most what the slack's branches carry plus the slack bus's own load.
    let slack = &d.buses[d.slack];
    let slack_load_mw = d.load_p_mw[..t_max]
        .iter()
        .fold(0.0_f64, |m, row| m.max(row[d.slack].abs()));
    let rating = match options.capacity_slack {
        Some(_) => 10.0 * d.s_max_mva,
        None => d.s_max_mva,
    };
    let big_m =
        tree.children[d.slack].len() as f64 * rating + slack_load_mw + slack.gs_mw.abs() + 1.0;
    let name = format!("rl2_distflow_{}_{}", d.case_name, d.day)
        .replace(|c: char| !c.is_ascii_alphanumeric(), "_");
    let buses = |v: Vec<usize>| device_tags(&v, d);
    let mut b = Builder {
        pb: Problem::new(&name),
        d,
        tree: &tree,
        dg_tag: buses(d.dgs.iter().map(|x| x.bus).collect()),
        pv_tag: buses(d.pvs.iter().map(|x| x.bus).collect()),
        bess_tag: buses(d.batteries.iter().map(|x| x.bus).collect()),
        far_losses: options
            .far_balance
            .map(|_| super::far_losses::FarLosses::of(d, &tree)),
        bs_mvar,
        big_m,
        options,
    };
    if options.far_balance.is_some_and(|f| f.from_step == 0) {
        return Err(BaselineError::InvalidModel(
            "a far balance from step 0: the current step models the feeder".into(),
        ));
    }
    let mut steps: Vec<StepVars> = Vec::with_capacity(t_max);
    for t in 0..t_max {
        let far = options.far_balance.filter(|f| t >= f.from_step);
        let sv = b.vars(t, far.is_none())?;
        b.exchange_rows(t, &sv);
        match far {
            None => b.network_rows(t, &sv),
            Some(_) => b.balance_rows(t, &sv)?,
        }
        b.device_rows(t, &sv, steps.last());
        steps.push(sv);
    }
    let problem = b.pb;
    problem.validate()?;
    Ok(MisocpModel {
        problem,
        data,
        tree,
        steps,
    })
}

impl Builder<'_> {
    fn var(
        &mut self,
        name: String,
        lb: f64,
        ub: f64,
        obj: f64,
        info: VarInfo,
    ) -> Result<VarId, BaselineError> {
        self.pb
            .add_var(name, lb, ub, VarType::Continuous, obj, info)
    }

    fn binary(&mut self, name: String, info: VarInfo) -> Result<VarId, BaselineError> {
        self.pb.add_var(name, 0.0, 1.0, VarType::Binary, 0.0, info)
    }

    /// The step's variables; with `network` false (a [`FarBalance`] step) no bus or
    /// branch variables.
    fn vars(&mut self, t: usize, network: bool) -> Result<StepVars, BaselineError> {
        let d = self.d;
        let s = format!("t{t:03}");
        let id = |i: usize| d.buses[i].id;
        let info = |quantity, unit| VarInfo {
            quantity,
            unit,
            step: Some(t),
            ..VarInfo::default()
        };
        let at_bus = |quantity, unit, i: usize| VarInfo {
            bus: Some(id(i)),
            ..info(quantity, unit)
        };
        let device = |quantity, unit, kind: &str, k: usize, i: usize| VarInfo {
            device: Some(format!("{kind}{k}")),
            ..at_bus(quantity, unit, i)
        };
        let mut sv = StepVars::default();
        let (buses, branches) = match network {
            true => (d.buses.len(), self.tree.branches.len()),
            false => (0, 0),
        };
        for i in 0..buses {
            let soft = i != d.slack && self.options.voltage_slack.is_some();
            let (lo, hi) = if i == d.slack {
                (d.slack_vm_pu, d.slack_vm_pu)
            } else if soft {
                // Wide enough for any feeder the power flow solves; the band is in rows.
                (0.5, 1.5)
            } else {
                (d.v_min_pu, d.v_max_pu)
            };
            sv.v_slack.push(match self.options.voltage_slack {
                Some(cost) if soft => Some(self.var(
                    format!("v_slack_{}_{s}", id(i)),
                    0.0,
                    f64::INFINITY,
                    cost,
                    at_bus("bus_v_slack", "pu^2", i),
                )?),
                _ => None,
            });
            sv.v.push(self.var(
                format!("v_{}_{s}", id(i)),
                lo * lo,
                hi * hi,
                0.0,
                at_bus("bus_v_sq", "pu^2", i),
            )?);
        }
        // l·v_i = P² + Q² ≤ S² at the optimum, and v_i ≥ V_min²: l ≤ S²/V_min². With a
        // soft capacity the flows' bounds are ten times the rating (the slack's cost
        // keeps them near it).
        let sm = match self.options.capacity_slack {
            Some(_) => 10.0 * d.s_max_mva,
            None => d.s_max_mva,
        };
        let v_lo_sq = if self.options.voltage_slack.is_some() {
            0.5
        } else {
            d.v_min_pu.min(d.slack_vm_pu).powi(2)
        };
        let l_max = sm * sm / v_lo_sq;
        for br in &self.tree.branches[..branches] {
            let nm = format!("{}_{}", id(br.parent), id(br.child));
            let on = |quantity, unit| VarInfo {
                branch: Some((id(br.parent), id(br.child))),
                ..info(quantity, unit)
            };
            sv.l.push(self.var(
                format!("l_{nm}_{s}"),
                0.0,
                l_max,
                0.0,
                on("branch_l", "MVA^2/pu^2"),
            )?);
            sv.p.push(self.var(format!("p_br_{nm}_{s}"), -sm, sm, 0.0, on("branch_p", "MW"))?);
            sv.q.push(self.var(
                format!("q_br_{nm}_{s}"),
                -sm,
                sm,
                0.0,
                on("branch_q", "MVAr"),
            )?);
            // |P|, |Q| ≤ S: the capacity cone says so already (or its soft version
            // keeps them near it).
            for k in [&sv.p, &sv.q].map(|v| v[v.len() - 1]) {
                self.pb.mark_bounds_implied(k);
            }
            if let Some(cost) = self.options.capacity_slack {
                sv.s_slack.push(self.var(
                    format!("s_slack_{nm}_{s}"),
                    0.0,
                    f64::INFINITY,
                    cost,
                    on("branch_s_slack", "MVA^2"),
                )?);
            }
        }
        for (k, g) in d.dgs.iter().enumerate() {
            let tag = &self.dg_tag[k];
            let (cost, pq) = (
                g.cost_per_kwh * d.step_hours(t),
                (format!("p_dg_{tag}_{s}"), format!("q_dg_{tag}_{s}")),
            );
            sv.dg_p.push(self.var(
                pq.0,
                g.p_min_mw,
                g.p_max_mw,
                cost,
                device("dg_p", "MW", "dg", k, g.bus),
            )?);
            sv.dg_q.push(self.var(
                pq.1,
                g.q_min_mvar,
                g.q_max_mvar,
                0.0,
                device("dg_q", "MVAr", "dg", k, g.bus),
            )?);
        }
        for (k, pv) in d.pvs.iter().enumerate() {
            let (tag, sp) = (&self.pv_tag[k], pv.s_max_mva);
            let p_av = pv.p_available_mw[t].clamp(0.0, sp);
            let pq = (format!("p_pv_{tag}_{s}"), format!("q_pv_{tag}_{s}"));
            sv.pv_p
                .push(self.var(pq.0, p_av, p_av, 0.0, device("pv_p", "MW", "pv", k, pv.bus))?);
            sv.pv_q
                .push(self.var(pq.1, -sp, sp, 0.0, device("pv_q", "MVAr", "pv", k, pv.bus))?);
        }
        for (k, bt) in d.batteries.iter().enumerate() {
            let tag = self.bess_tag[k].clone();
            let dev = |q, u| device(q, u, "bess", k, bt.bus);
            let (dis_cost, ch_cost) = (
                bt.cost_discharge_per_kwh * d.step_hours(t),
                bt.cost_charge_per_kwh * d.step_hours(t),
            );
            sv.bess_dis.push(self.var(
                format!("p_dis_{tag}_{s}"),
                0.0,
                bt.p_max_mw.max(0.0),
                dis_cost,
                dev("bess_p_dis", "MW"),
            )?);
            sv.bess_ch.push(self.var(
                format!("p_ch_{tag}_{s}"),
                0.0,
                (-bt.p_min_mw).max(0.0),
                ch_cost,
                dev("bess_p_ch", "MW"),
            )?);
            sv.bess_u.push(self.binary(
                format!("u_dis_{tag}_{s}"),
                dev("bess_u_dis", "1 = may discharge, 0 = may charge"),
            )?);
            sv.bess_soc.push(self.var(
                format!("soc_{tag}_{s}"),
                bt.soc_min_frac,
                bt.soc_max_frac,
                0.0,
                dev("bess_soc", "fraction"),
            )?);
        }
        let (buy, sell, m) = (
            d.buy_price_per_kwh[t] * d.step_hours(t),
            d.sell_price_per_kwh[t] * d.step_hours(t),
            self.big_m,
        );
        sv.p_buy = self.var(format!("p_buy_{s}"), 0.0, m, buy, info("grid_p_buy", "MW"))?;
        sv.p_sell = self.var(
            format!("p_sell_{s}"),
            0.0,
            m,
            -sell,
            info("grid_p_sell", "MW"),
        )?;
        sv.u_buy = self.binary(
            format!("u_buy_{s}"),
            info("grid_u_buy", "1 = may buy, 0 = may sell"),
        )?;
        let inf = f64::INFINITY;
        sv.q_grid = self.var(
            format!("q_grid_{s}"),
            -inf,
            inf,
            0.0,
            info("grid_q", "MVAr"),
        )?;
        Ok(sv)
    }
}

#[cfg(test)]
#[path = "distflow_tests.rs"]
mod tests;
