//! The rows of the DistFlow model for one step (see [`super::distflow`] for the math):
//! the exchange binary (eq. 8); the power balance at every bus (eqs. 1–2), the voltage
//! drop, cone and capacity of every branch (eq. 17), or on a far step one active-power
//! balance ([`super::FarBalance`]); the DG ramps (eq. 11), the PV inverter circle
//! (eq. 12), and the BESS binary and SOC dynamics (eq. 15).

use super::distflow::{Builder, StepVars};
use super::model::{Sense, VarInfo, VarType};
use super::BaselineError;

impl Builder<'_> {
    /// The exchange binary, eq. (8).
    pub(super) fn exchange_rows(&mut self, t: usize, sv: &StepVars) {
        let s = format!("t{t:03}");
        let (m, pb) = (self.big_m, &mut self.pb);
        pb.add_row(
            format!("buy_on_{s}"),
            vec![(sv.p_buy, 1.0), (sv.u_buy, -m)],
            Sense::Le,
            0.0,
        );
        pb.add_row(
            format!("sell_on_{s}"),
            vec![(sv.p_sell, 1.0), (sv.u_buy, m)],
            Sense::Le,
            m,
        );
    }

    /// The feeder at step `t`: the balance at every bus, the band, every branch.
    pub(super) fn network_rows(&mut self, t: usize, sv: &StepVars) {
        let (d, tree, pb) = (self.d, self.tree, &mut self.pb);
        let s = format!("t{t:03}");
        let id = |i: usize| d.buses[i].id;
        let base = d.base_mva;
        // Power balance at every bus, eqs. (1)–(2).
        for j in 0..d.buses.len() {
            let mut p_terms = vec![(sv.v[j], -d.buses[j].gs_mw)];
            let mut q_terms = vec![(sv.v[j], self.bs_mvar[j])];
            if j == d.slack {
                p_terms.extend([(sv.p_buy, 1.0), (sv.p_sell, -1.0)]);
                q_terms.push((sv.q_grid, 1.0));
            }
            if let Some(k) = tree.parent_of[j] {
                let br = &tree.branches[k];
                p_terms.extend([(sv.p[k], 1.0), (sv.l[k], -br.r_pu / base)]);
                q_terms.extend([(sv.q[k], 1.0), (sv.l[k], -br.x_pu / base)]);
            }
            for &k in &tree.children[j] {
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
            pb.add_row(
                format!("bal_p_{}_{s}", id(j)),
                p_terms,
                Sense::Eq,
                d.load_p_mw[t][j],
            );
            pb.add_row(
                format!("bal_q_{}_{s}", id(j)),
                q_terms,
                Sense::Eq,
                d.load_q_mvar[t][j],
            );
        }
        // The soft voltage band, eq. (16) with a penalised slack.
        for (j, slack) in sv.v_slack.iter().enumerate() {
            if let Some(sl) = *slack {
                let (v, nm) = (sv.v[j], id(j));
                pb.add_row(
                    format!("vband_lo_{nm}_{s}"),
                    vec![(v, 1.0), (sl, 1.0)],
                    Sense::Ge,
                    d.v_min_pu * d.v_min_pu,
                );
                pb.add_row(
                    format!("vband_hi_{nm}_{s}"),
                    vec![(v, 1.0), (sl, -1.0)],
                    Sense::Le,
                    d.v_max_pu * d.v_max_pu,
                );
            }
        }
        // Branches: voltage drop, cone, capacity (eq. 17).
        let s2 = d.s_max_mva * d.s_max_mva;
        for (k, br) in tree.branches.iter().enumerate() {
            let nm = format!("{}_{}", id(br.parent), id(br.child));
            let z2 = (br.r_pu * br.r_pu + br.x_pu * br.x_pu) / (base * base);
            let (p, q, l, vi, vj) = (sv.p[k], sv.q[k], sv.l[k], sv.v[br.parent], sv.v[br.child]);
            let drop = vec![
                (vj, 1.0),
                (vi, -1.0),
                (p, 2.0 * br.r_pu / base),
                (q, 2.0 * br.x_pu / base),
                (l, -z2),
            ];
            pb.add_row(format!("vdrop_{nm}_{s}"), drop, Sense::Eq, 0.0);
            pb.add_quad_row(
                format!("cone_{nm}_{s}"),
                vec![],
                vec![(p, p, 1.0), (q, q, 1.0), (l, vi, -1.0)],
                0.0,
            );
            let slack = sv.s_slack.get(k).map(|&tau| (tau, -1.0));
            pb.add_quad_row(
                format!("cap_{nm}_{s}"),
                slack.into_iter().collect(),
                vec![(p, p, 1.0), (q, q, 1.0)],
                s2,
            );
        }
    }

    /// A far step's one balance: every injection meets the buses' summed demand (the
    /// shunts at 1 pu) and the losses, at least their quadratic in the devices' powers
    /// ([`super::far_losses`]; the cost of buying makes it tight).
    pub(super) fn balance_rows(&mut self, t: usize, sv: &StepVars) -> Result<(), BaselineError> {
        let d = self.d;
        let s = format!("t{t:03}");
        let Some(far) = self.far_losses.as_ref() else {
            return Err(BaselineError::InvalidModel(format!(
                "step {t} is a far balance, but the model has no far losses"
            )));
        };
        let losses = far.at_step(d, self.tree, &self.bs_mvar, t);
        let info = |quantity, unit| VarInfo {
            quantity,
            unit,
            step: Some(t),
            ..VarInfo::default()
        };
        let loss = self.pb.add_var(
            format!("loss_far_{s}"),
            0.0,
            f64::INFINITY,
            VarType::Continuous,
            0.0,
            info("far_loss", "MW"),
        )?;
        let mut squares = Vec::with_capacity(losses.squares.len());
        for (g, &(group, weight, centre)) in losses.squares.iter().enumerate() {
            let set = &far.groups[group].0;
            // y_g = Σ_{i ∈ S} x_i − ĉ_S: the group's injections about its centre.
            let y = self.pb.add_var(
                format!("inj_far_g{g}_{s}"),
                f64::NEG_INFINITY,
                f64::INFINITY,
                VarType::Continuous,
                0.0,
                info("far_group_injection", "MW"),
            )?;
            let mut terms = vec![(y, 1.0)];
            terms.extend(set.dgs.iter().map(|&k| (sv.dg_p[k], -1.0)));
            terms.extend(set.batteries.iter().map(|&k| (sv.bess_dis[k], -1.0)));
            terms.extend(set.batteries.iter().map(|&k| (sv.bess_ch[k], 1.0)));
            self.pb
                .add_row(format!("def_inj_far_g{g}_{s}"), terms, Sense::Eq, -centre);
            squares.push((y, y, weight));
        }
        self.pb.add_quad_row(
            format!("cone_loss_far_{s}"),
            vec![(loss, -1.0)],
            squares,
            -losses.constant_mw,
        );
        let demand_mw: f64 = d.load_p_mw[t].iter().sum();
        let shunts_mw: f64 = d.buses.iter().map(|b| b.gs_mw).sum();
        let mut terms = vec![(sv.p_buy, 1.0), (sv.p_sell, -1.0), (loss, -1.0)];
        terms.extend(sv.dg_p.iter().chain(&sv.pv_p).map(|&k| (k, 1.0)));
        terms.extend(sv.bess_dis.iter().map(|&k| (k, 1.0)));
        terms.extend(sv.bess_ch.iter().map(|&k| (k, -1.0)));
        self.pb.add_row(
            format!("bal_p_far_{s}"),
            terms,
            Sense::Eq,
            demand_mw + shunts_mw,
        );
        Ok(())
    }

    /// The devices at step `t`: DG ramps, PV circles, BESS binaries and SOC.
    pub(super) fn device_rows(&mut self, t: usize, sv: &StepVars, prev: Option<&StepVars>) {
        let (d, pb) = (self.d, &mut self.pb);
        let s = format!("t{t:03}");
        // DG ramps, eq. (11); the first step ramps from p_initial_mw.
        let ramp_steps = match prev {
            Some(_) => 0.5 * (d.span(t - 1) + d.span(t)) as f64,
            None => 1.0,
        };
        for (k, g) in d.dgs.iter().enumerate() {
            let tag = &self.dg_tag[k];
            let (terms, p_prev) = match prev {
                Some(pv) => (vec![(sv.dg_p[k], 1.0), (pv.dg_p[k], -1.0)], 0.0),
                None => (vec![(sv.dg_p[k], 1.0)], g.p_initial_mw),
            };
            pb.add_row(
                format!("ramp_up_dg_{tag}_{s}"),
                terms.clone(),
                Sense::Le,
                p_prev + g.ramp_mw_per_step * ramp_steps,
            );
            pb.add_row(
                format!("ramp_dn_dg_{tag}_{s}"),
                terms,
                Sense::Ge,
                p_prev - g.ramp_mw_per_step * ramp_steps,
            );
        }
        // PV inverter circle, eq. (12).
        for (k, pv) in d.pvs.iter().enumerate() {
            let (p, q) = (sv.pv_p[k], sv.pv_q[k]);
            let name = format!("circle_pv_{}_{s}", self.pv_tag[k]);
            pb.add_quad_row(
                name,
                vec![],
                vec![(p, p, 1.0), (q, q, 1.0)],
                pv.s_max_mva.powi(2),
            );
        }
        // BESS: no simultaneous charge and discharge; SOC dynamics, eq. (15).
        for (k, bt) in d.batteries.iter().enumerate() {
            let tag = &self.bess_tag[k];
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
            let (e, hours) = (bt.energy_mwh, d.step_hours(t));
            let mut terms = vec![
                (soc, 1.0),
                (dis, hours / (bt.efficiency * e)),
                (ch, -bt.efficiency * hours / e),
            ];
            let soc_before = match prev {
                Some(pv) => {
                    terms.push((pv.bess_soc[k], -1.0));
                    0.0
                }
                None => bt.soc_initial_frac,
            };
            pb.add_row(format!("soc_dyn_{tag}_{s}"), terms, Sense::Eq, soc_before);
        }
    }
}
