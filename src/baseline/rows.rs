//! The rows of the DistFlow model for one step (see [`super::distflow`] for the math):
//! the exchange binary (eq. 8), the power balance at every bus (eqs. 1–2), the voltage
//! drop, cone and capacity of every branch (eq. 17), the DG ramps (eq. 11), the PV
//! inverter circle (eq. 12), and the BESS binary and SOC dynamics (eq. 15).

use super::distflow::{Builder, StepVars};
use super::model::Sense;

impl Builder<'_> {
    pub(super) fn rows(&mut self, t: usize, sv: &StepVars, prev: Option<&StepVars>) {
        let (d, tree, pb) = (self.d, self.tree, &mut self.pb);
        let s = format!("t{t:03}");
        let id = |i: usize| d.buses[i].id;
        let base = d.base_mva;
        // Exchange binary, eq. (8).
        let m = self.big_m;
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
