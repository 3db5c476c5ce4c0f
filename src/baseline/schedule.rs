//! From a solver's solution back to the day's schedule of set-points, with the checks
//! that keep a wrong file from passing as an optimum: every value belongs to the model,
//! the stated objective matches the values, and the values satisfy the model's rows
//! (a variable missing from a truncated SCIP file reads as zero and breaks a balance).
//!
//! The cone gap of branch i→j at step t is `l·v_i − P² − Q²` (MVA²): zero where the
//! relaxation is exact, positive where the solution "burns" power in fictitious losses.

use serde::Serialize;

use crate::env::Setpoints;

use super::distflow::MisocpModel;
use super::solution::Solution;
use super::BaselineError;

/// Tolerance on the model's rows for an imported solution (solvers meet theirs, ~1e-6,
/// on a scaled model; the file carries 15 significant digits).
pub const ROW_TOLERANCE: f64 = 1e-4;

/// The largest cone gap of a solution.
#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct ConeGap {
    /// max over branches and steps of `l·v_i − P² − Q²`, MVA².
    pub max_gap: f64,
    /// That gap over `l·v_i` (0 when the branch carries nothing).
    pub relative: f64,
    /// (parent, child) bus numbers and the step of the largest gap.
    pub branch: (u32, u32),
    pub step: usize,
}

/// The schedule a solution describes.
#[derive(Clone, Debug, Serialize)]
pub struct Schedule {
    /// Per step, devices in scenario order (`bess_p_mw = p_dis − p_ch`, + = discharge).
    pub setpoints: Vec<Setpoints>,
    /// SOC after each step, per battery.
    pub soc_frac: Vec<Vec<f64>>,
    /// Substation import `p_buy − p_sell` per step, MW.
    pub p0_mw: Vec<f64>,
    /// Voltage magnitudes `√v` per step and bus index, pu.
    pub vm_pu: Vec<Vec<f64>>,
    /// The objective the values give, k.
    pub objective_k: f64,
    pub cone_gap: ConeGap,
    /// The largest violation of any row or bound, and its name.
    pub max_row_violation: f64,
    pub worst_row: String,
}

/// Rebuilds the schedule of `model` from `sol`.
pub fn schedule(model: &MisocpModel, sol: &Solution) -> Result<Schedule, BaselineError> {
    let x = sol.values_for(&model.problem)?;
    let (worst, row) = model.problem.max_violation(&x);
    if worst > ROW_TOLERANCE {
        return Err(BaselineError::ViolatesModel {
            source_name: sol.source_name.clone(),
            row,
            amount: worst,
            zeros_omitted: sol.format.omits_zeros(),
        });
    }
    Ok(schedule_of_values(model, &x, worst, row))
}

/// The schedule of the relaxed solution `x` of `model` (binaries in [0, 1]: a binary
/// is free where its device is idle, so integrality is not checked here; whether the
/// relaxation is exact is [`super::exactness::check`]'s to say).
pub fn schedule_of_relaxed(
    model: &MisocpModel,
    x: &[f64],
    source_name: &str,
) -> Result<Schedule, BaselineError> {
    let (worst, row) = model.problem.max_violation_relaxed(x);
    if worst > ROW_TOLERANCE {
        return Err(BaselineError::ViolatesModel {
            source_name: source_name.to_string(),
            row,
            amount: worst,
            zeros_omitted: false,
        });
    }
    Ok(schedule_of_values(model, x, worst, row))
}

fn schedule_of_values(model: &MisocpModel, x: &[f64], worst: f64, row: String) -> Schedule {
    let val = |ids: &[super::VarId]| ids.iter().map(|k| x[k.0]).collect::<Vec<f64>>();
    let bus_id = |i: usize| model.data.buses[i].id;
    let mut out = Schedule {
        setpoints: Vec::with_capacity(model.steps.len()),
        soc_frac: Vec::with_capacity(model.steps.len()),
        p0_mw: Vec::with_capacity(model.steps.len()),
        vm_pu: Vec::with_capacity(model.steps.len()),
        objective_k: model.problem.objective_value(x),
        cone_gap: ConeGap::default(),
        max_row_violation: worst,
        worst_row: row,
    };
    let mut first = true;
    for (t, s) in model.steps.iter().enumerate() {
        let dis = val(&s.bess_dis);
        let ch = val(&s.bess_ch);
        out.setpoints.push(Setpoints {
            dg_p_mw: val(&s.dg_p),
            dg_q_mvar: val(&s.dg_q),
            bess_p_mw: dis.iter().zip(&ch).map(|(d, c)| d - c).collect(),
            pv_p_mw: val(&s.pv_p),
            pv_q_mvar: val(&s.pv_q),
        });
        out.soc_frac.push(val(&s.bess_soc));
        out.p0_mw.push(x[s.p_buy.0] - x[s.p_sell.0]);
        out.vm_pu
            .push(s.v.iter().map(|k| x[k.0].max(0.0).sqrt()).collect());
        // A far-balance step has no branches (`s.l` is empty).
        for (k, b) in model.tree.branches.iter().enumerate().take(s.l.len()) {
            let lv = x[s.l[k].0] * x[s.v[b.parent].0];
            let gap = lv - x[s.p[k].0].powi(2) - x[s.q[k].0].powi(2);
            if first || gap > out.cone_gap.max_gap {
                first = false;
                out.cone_gap = ConeGap {
                    max_gap: gap,
                    relative: if lv > 1e-12 { gap / lv } else { 0.0 },
                    branch: (bus_id(b.parent), bus_id(b.child)),
                    step: t,
                };
            }
        }
    }
    out
}
