//! Whether a relaxed optimum is the MISOCP's. The in-process solve drops the two binaries
//! of the model (a battery's charge/discharge, the exchange's buy/sell) and keeps the
//! DistFlow cone `P² + Q² ≤ l·v` relaxed; its optimum is the MISOCP's exactly when no
//! battery charges and discharges in the same step, the feeder does not buy and sell in
//! the same step, and the cones are tight. Under positive prices and losses an optimum
//! has all three (simultaneous charge and discharge burns energy at a cost; Li et al.,
//! IEEE TPWRS 2016), but a negative price or a forced surplus makes burning pay, and then
//! the relaxed figure is below any real schedule's: reported as not exact, never as an
//! optimum.

use serde::Serialize;

use super::distflow::MisocpModel;

/// Above this much simultaneous charge and discharge (or buy and sell), MW, the relaxed
/// solution is not a schedule of the MISOCP. An interior-point solution meets its
/// complementarity to about 1e-8 MW.
pub const OVERLAP_TOLERANCE_MW: f64 = 1e-4;

/// Above this fictitious loss on one branch in one step, MW, a slack cone burns power:
/// the loss the model books, `r·l/B`, exceeds the loss of the flow it carries,
/// `r·(P² + Q²)/(v·B)`. A relative gap alone would flag a branch that carries almost
/// nothing (l·v ~ 1e-4 MVA², gap ~ 1e-7 from the interior point's tolerance).
pub const FICTITIOUS_LOSS_TOLERANCE_MW: f64 = 1e-5;

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Exactness {
    /// All three checks within their tolerances.
    pub exact: bool,
    /// max over batteries and steps of min(p_dis, p_ch), MW, where it is.
    pub max_bess_overlap_mw: f64,
    pub bess_overlap_device: Option<String>,
    pub bess_overlap_step: usize,
    /// max over steps of min(p_buy, p_sell), MW.
    pub max_exchange_overlap_mw: f64,
    pub exchange_overlap_step: usize,
    /// max over branches and steps of `r·(l − (P² + Q²)/v_i)/B`, MW: the loss the
    /// relaxed cone books beyond the flow's own, and where it is.
    pub max_fictitious_loss_mw: f64,
    pub cone_gap_branch: (u32, u32),
    pub cone_gap_step: usize,
    /// What is not exact, in words, with the day and the device; `None` when exact.
    pub finding: Option<String>,
}

/// Checks the relaxed solution `x` of `model` (values aligned with its variables).
pub fn check(model: &MisocpModel, x: &[f64]) -> Exactness {
    let mut out = Exactness {
        exact: true,
        max_bess_overlap_mw: 0.0,
        bess_overlap_device: None,
        bess_overlap_step: 0,
        max_exchange_overlap_mw: 0.0,
        exchange_overlap_step: 0,
        max_fictitious_loss_mw: 0.0,
        cone_gap_branch: (0, 0),
        cone_gap_step: 0,
        finding: None,
    };
    let id = |i: usize| model.data.buses[i].id;
    for (t, s) in model.steps.iter().enumerate() {
        for (k, (dis, ch)) in s.bess_dis.iter().zip(&s.bess_ch).enumerate() {
            let overlap = x[dis.0].min(x[ch.0]);
            if overlap > out.max_bess_overlap_mw {
                out.max_bess_overlap_mw = overlap;
                out.bess_overlap_step = t;
                out.bess_overlap_device = Some(format!(
                    "bess{} at bus {}",
                    k + 1,
                    id(model.data.batteries[k].bus)
                ));
            }
        }
        let overlap = x[s.p_buy.0].min(x[s.p_sell.0]);
        if overlap > out.max_exchange_overlap_mw {
            out.max_exchange_overlap_mw = overlap;
            out.exchange_overlap_step = t;
        }
        // A far-balance step has no branches (`s.l` is empty).
        for (k, b) in model.tree.branches.iter().enumerate().take(s.l.len()) {
            let v = x[s.v[b.parent].0].max(1e-9);
            let flow_l = (x[s.p[k].0].powi(2) + x[s.q[k].0].powi(2)) / v;
            let loss = b.r_pu / model.data.base_mva * (x[s.l[k].0] - flow_l);
            if loss > out.max_fictitious_loss_mw {
                out.max_fictitious_loss_mw = loss;
                out.cone_gap_branch = (id(b.parent), id(b.child));
                out.cone_gap_step = t;
            }
        }
    }
    let day = &model.data.day;
    let mut findings = Vec::new();
    if out.max_bess_overlap_mw > OVERLAP_TOLERANCE_MW {
        findings.push(format!(
            "{} charges and discharges {:.4} MW at once at step {} of {day}",
            out.bess_overlap_device.as_deref().unwrap_or("a battery"),
            out.max_bess_overlap_mw,
            out.bess_overlap_step
        ));
    }
    if out.max_exchange_overlap_mw > OVERLAP_TOLERANCE_MW {
        findings.push(format!(
            "the substation buys and sells {:.4} MW at once at step {} of {day}",
            out.max_exchange_overlap_mw, out.exchange_overlap_step
        ));
    }
    if out.max_fictitious_loss_mw > FICTITIOUS_LOSS_TOLERANCE_MW {
        findings.push(format!(
            "the cone of branch {}-{} is not tight at step {} of {day} ({:.2e} MW of fictitious loss)",
            out.cone_gap_branch.0,
            out.cone_gap_branch.1,
            out.cone_gap_step,
            out.max_fictitious_loss_mw
        ));
    }
    if !findings.is_empty() {
        out.exact = false;
        out.finding = Some(findings.join("; "));
    }
    out
}
