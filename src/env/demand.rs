//! The demand of every bus at every step: the loads and the non-dispatchable injections
//! of a scenario, each on its own profile column.
//!
//! `P_L,i,t = Σ_{l at i} p_l · f_{c(l),t} − Σ_{g at i} p_g · f_{c(g),t}`, Q likewise with
//! each load's Q column, `f` the profile columns after the scenario's `scaling`. An
//! injection is negative demand (wind, hydro, PV the agent does not control), so what the
//! power flow, the observation and the optimum see at a bus is its net demand.
//!
//! Two ways to give the loads:
//! - `profiles.load_column` (the IEEE scenarios): every bus of the case with a load is one
//!   term, its case `Pd`/`Qd` on that one column, so `P_L,i,t = P_base,i · f_t` exactly
//!   as the paper has it;
//! - `loads`: the scenario lists its loads with their ratings and columns; the case
//!   file's `Pd`/`Qd` are then the reference state of `rl2 pf` and are not used here.

use crate::grid::{BusIdx, Network};

use super::error::EnvError;
use super::scenario_file::{Checker, ScenarioFile};

/// One load or injection before its columns are read.
pub(crate) struct DemandTermRequest {
    bus: BusIdx,
    p_mw: f64,
    q_mvar: f64,
    /// Non-dispatchable generation, not a load (left out of the ratings).
    injection: bool,
    /// `[P, Q]`: the field it was given in (for errors) and the column.
    columns: [(String, String); 2],
}

impl DemandTermRequest {
    /// The `(field, column)` pairs this term reads.
    pub(crate) fn columns(&self) -> impl Iterator<Item = (&str, &str)> {
        self.columns.iter().map(|(f, c)| (f.as_str(), c.as_str()))
    }
}

/// The terms of a scenario file: its `loads` (or the case's loads on
/// `profiles.load_column`) and its `injections`, checked.
pub(crate) fn demand_terms(
    f: &ScenarioFile,
    net: &Network,
    chk: &Checker<'_>,
) -> Result<Vec<DemandTermRequest>, EnvError> {
    let bus_of = |number: u32, field: &str| {
        net.bus_idx(crate::grid::BusId(number)).ok_or_else(|| {
            EnvError::field(
                chk.path,
                field,
                format!("bus {number} is not a bus of `{}`", net.name),
            )
        })
    };
    let mut terms = Vec::new();
    match (&f.profiles.load_column, &f.loads) {
        (Some(_), Some(_)) => {
            return Err(EnvError::field(
                chk.path,
                "loads",
                "give either `profiles.load_column` (every load of the case on one column) \
                 or `loads`, not both",
            ))
        }
        (None, None) => {
            return Err(EnvError::field(
                chk.path,
                "profiles.load_column",
                "missing: give `profiles.load_column` (every load of the case on one column) \
                 or a `loads` list",
            ))
        }
        (Some(column), None) => {
            for (i, b) in net.buses.iter().enumerate() {
                if b.pd_mw != 0.0 || b.qd_mvar != 0.0 {
                    let col = ("profiles.load_column".to_string(), column.clone());
                    terms.push(DemandTermRequest {
                        bus: BusIdx(i),
                        p_mw: b.pd_mw,
                        q_mvar: b.qd_mvar,
                        injection: false,
                        columns: [col.clone(), col],
                    });
                }
            }
        }
        (None, Some(loads)) => {
            for (k, l) in loads.iter().enumerate() {
                let n = |s: &str| format!("loads[{k}].{s}");
                let bus = bus_of(l.bus, &n("bus"))?;
                chk.finite(&n("p_mw"), l.p_mw)?;
                chk.finite(&n("q_mvar"), l.q_mvar)?;
                let (q_field, q_column) = match &l.q_column {
                    Some(c) => (n("q_column"), c.clone()),
                    None => (n("p_column"), l.p_column.clone()),
                };
                terms.push(DemandTermRequest {
                    bus,
                    p_mw: l.p_mw,
                    q_mvar: l.q_mvar,
                    injection: false,
                    columns: [(n("p_column"), l.p_column.clone()), (q_field, q_column)],
                });
            }
        }
    }
    for (k, g) in f.injections.iter().enumerate() {
        let n = |s: &str| format!("injections[{k}].{s}");
        let bus = bus_of(g.bus, &n("bus"))?;
        chk.non_negative(&n("p_mw"), g.p_mw)?;
        chk.finite(&n("q_mvar"), g.q_mvar)?;
        let col = (n("column"), g.column.clone());
        terms.push(DemandTermRequest {
            bus,
            p_mw: -g.p_mw,
            q_mvar: -g.q_mvar,
            injection: true,
            columns: [col.clone(), col],
        });
    }
    Ok(terms)
}

#[derive(Clone, Debug)]
struct DemandTerm {
    bus: usize,
    p_mw: f64,
    q_mvar: f64,
    p_series: usize,
    q_series: usize,
}

/// The bus demand model of a scenario: its terms and the year-long per-unit series they
/// follow.
#[derive(Clone, Debug)]
pub struct BusDemand {
    n_bus: usize,
    steps: usize,
    terms: Vec<DemandTerm>,
    /// Per-unit factors of every step of the profile year, one per distinct column.
    series: Vec<Vec<f64>>,
    /// Per bus, the sum of its loads' |P| and |Q| ratings (injections left out).
    rated_p_mw: Vec<f64>,
    rated_q_mvar: Vec<f64>,
}

impl BusDemand {
    /// The model of `terms` on `n_bus` buses; `series(field, column)` gives a column's
    /// per-unit factors (called once per distinct column).
    pub(crate) fn new<'a>(
        n_bus: usize,
        steps: usize,
        terms: &'a [DemandTermRequest],
        mut series: impl FnMut(&str, &str) -> Result<Vec<f64>, EnvError>,
    ) -> Result<BusDemand, EnvError> {
        let mut names: Vec<&str> = Vec::new();
        let mut values: Vec<Vec<f64>> = Vec::new();
        let mut index = |field: &str, column: &'a str| -> Result<usize, EnvError> {
            if let Some(k) = names.iter().position(|n| *n == column) {
                return Ok(k);
            }
            values.push(series(field, column)?);
            names.push(column);
            Ok(values.len() - 1)
        };
        let mut out = Vec::with_capacity(terms.len());
        let mut rated_p_mw = vec![0.0; n_bus];
        let mut rated_q_mvar = vec![0.0; n_bus];
        for t in terms {
            let [(pf, pc), (qf, qc)] = &t.columns;
            let p_series = index(pf, pc)?;
            let q_series = index(qf, qc)?;
            if !t.injection {
                rated_p_mw[t.bus.0] += t.p_mw.abs();
                rated_q_mvar[t.bus.0] += t.q_mvar.abs();
            }
            out.push(DemandTerm {
                bus: t.bus.0,
                p_mw: t.p_mw,
                q_mvar: t.q_mvar,
                p_series,
                q_series,
            });
        }
        Ok(BusDemand {
            n_bus,
            steps,
            terms: out,
            series: values,
            rated_p_mw,
            rated_q_mvar,
        })
    }

    /// Per bus, the sum of its loads' P ratings (MW; injections not counted).
    pub fn rated_p_mw(&self) -> &[f64] {
        &self.rated_p_mw
    }

    /// Per bus, the sum of its loads' |Q| ratings (MVAr).
    pub fn rated_q_mvar(&self) -> &[f64] {
        &self.rated_q_mvar
    }

    /// The number of loads and injections.
    pub fn n_terms(&self) -> usize {
        self.terms.len()
    }

    /// Net demand of every bus at every step of day `day_index` of the profile year,
    /// `[step][bus]`, into `p_mw` and `q_mvar` (no allocation once sized).
    pub fn fill_day(&self, day_index: usize, p_mw: &mut Vec<Vec<f64>>, q_mvar: &mut Vec<Vec<f64>>) {
        for out in [&mut *p_mw, &mut *q_mvar] {
            out.resize(self.steps, Vec::new());
            for row in out.iter_mut() {
                row.clear();
                row.resize(self.n_bus, 0.0);
            }
        }
        let first = day_index * self.steps;
        for term in &self.terms {
            let fp = &self.series[term.p_series][first..first + self.steps];
            let fq = &self.series[term.q_series][first..first + self.steps];
            for t in 0..self.steps {
                p_mw[t][term.bus] += term.p_mw * fp[t];
                q_mvar[t][term.bus] += term.q_mvar * fq[t];
            }
        }
    }
}
