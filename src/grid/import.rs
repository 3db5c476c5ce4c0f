//! MATPOWER matrices → [`Network`]: the meaning of the columns (caseformat version 2),
//! the checks that refuse a case with the line at fault, and the warnings.

use std::collections::HashMap;

use super::case::{self, Matrix, RawCase};
use super::network::{reachable_from, Branch, Bus, BusId, BusIdx, BusKind, CaseRead, Gen, Network};
use super::GridError;

// Column counts the reader needs (MATPOWER caseformat, version 2).
const BUS_COLS: usize = 13;
const GEN_COLS: usize = 8;
const BRANCH_COLS: usize = 11;

fn check_cols(
    raw: &RawCase,
    m: &Matrix,
    name: &'static str,
    needed: usize,
) -> Result<(), GridError> {
    for r in &m.rows {
        if r.values.len() < needed {
            return Err(GridError::ShortRow {
                file: raw.file.clone(),
                line: r.line,
                matrix: name,
                found: r.values.len(),
                needed,
            });
        }
    }
    Ok(())
}

pub(crate) fn build(raw: &RawCase, text: &str) -> Result<CaseRead, GridError> {
    let file = raw.file.clone();
    let bad = |line: usize, message: String| GridError::BadValue {
        file: file.clone(),
        line,
        message,
    };
    let mut warnings = Vec::new();
    if let Some((line, v)) = &raw.version {
        if v != "2" {
            return Err(bad(
                *line,
                format!("case format version '{v}' is not supported (only version 2)"),
            ));
        }
    }
    let (base_line, base_mva) = raw.base_mva.ok_or_else(|| GridError::MissingMatrix {
        file: file.clone(),
        line: raw.last_line,
        name: "baseMVA",
    })?;
    if !(base_mva.is_finite() && base_mva > 0.0) {
        return Err(bad(
            base_line,
            format!("baseMVA = {base_mva} must be a positive number"),
        ));
    }
    let bus_m = raw.required("bus")?;
    let gen_m = raw.required("gen")?;
    let br_m = raw.required("branch")?;
    check_cols(raw, bus_m, "bus", BUS_COLS)?;
    check_cols(raw, gen_m, "gen", GEN_COLS)?;
    check_cols(raw, br_m, "branch", BRANCH_COLS)?;

    // Buses.
    let mut buses = Vec::with_capacity(bus_m.rows.len());
    let mut index: HashMap<i64, usize> = HashMap::new();
    let mut slack: Option<usize> = None;
    for r in &bus_m.rows {
        let v = &r.values;
        let id_f = v[0];
        if !(id_f >= 1.0 && id_f <= u32::MAX as f64 && id_f.fract() == 0.0) {
            return Err(bad(
                r.line,
                format!("bus number {id_f} must be a positive integer"),
            ));
        }
        let id = id_f as u32;
        let kind = match v[1] {
            1.0 => BusKind::Pq,
            2.0 => BusKind::Pv,
            3.0 => BusKind::Slack,
            t => {
                return Err(bad(
                    r.line,
                    format!("bus {id} has type {t}; supported are 1 (PQ), 2 (PV), 3 (slack)"),
                ))
            }
        };
        if index.insert(id as i64, buses.len()).is_some() {
            return Err(GridError::DuplicateBus {
                file: file.clone(),
                line: r.line,
                bus: id,
            });
        }
        if kind == BusKind::Slack {
            if let Some(first) = slack {
                let first: &Bus = &buses[first];
                return Err(GridError::SecondSlack {
                    file: file.clone(),
                    line: r.line,
                    bus: id,
                    first: first.id.0,
                });
            }
            slack = Some(buses.len());
        }
        for (col, what) in [
            (2, "Pd"),
            (3, "Qd"),
            (4, "Gs"),
            (5, "Bs"),
            (7, "Vm"),
            (8, "Va"),
        ] {
            if !v[col].is_finite() {
                return Err(bad(
                    r.line,
                    format!("bus {id}: {what} = {} must be finite", v[col]),
                ));
            }
        }
        let vm_pu = if v[7] > 0.0 { v[7] } else { 1.0 };
        buses.push(Bus {
            id: BusId(id),
            kind,
            pd_mw: v[2],
            qd_mvar: v[3],
            gs_mw: v[4],
            bs_mvar: v[5],
            vm_pu,
            va_deg: v[8],
            base_kv: v[9],
            vmax_pu: v[11],
            vmin_pu: v[12],
        });
    }
    let slack = slack.ok_or_else(|| GridError::NoSlack {
        file: file.clone(),
        line: bus_m.line,
    })?;
    let lookup = |bus: f64, line: usize, matrix: &'static str| -> Result<usize, GridError> {
        let key = if bus.fract() == 0.0 && bus.is_finite() {
            bus as i64
        } else {
            i64::MIN
        };
        index.get(&key).copied().ok_or(GridError::UnknownBus {
            file: file.clone(),
            line,
            matrix,
            bus: if bus.is_finite() { bus as i64 } else { -1 },
        })
    };

    // Generators.
    let mut gens = Vec::with_capacity(gen_m.rows.len());
    for r in &gen_m.rows {
        let v = &r.values;
        let bus = lookup(v[0], r.line, "gen")?;
        let vg_pu = v[5];
        if !(vg_pu.is_finite() && vg_pu > 0.0) {
            return Err(bad(
                r.line,
                format!("gen at bus {}: Vg = {vg_pu} must be positive", v[0]),
            ));
        }
        if !(v[1].is_finite() && v[2].is_finite()) {
            return Err(bad(
                r.line,
                format!("gen at bus {}: Pg, Qg must be finite", v[0]),
            ));
        }
        gens.push(Gen {
            bus: BusIdx(bus),
            pg_mw: v[1],
            qg_mvar: v[2],
            vg_pu,
            in_service: v[7] > 0.0,
        });
    }
    // A PV bus without an in-service generator cannot hold its voltage (MATPOWER
    // treats it as PQ as well).
    for (i, b) in buses.iter_mut().enumerate() {
        if b.kind == BusKind::Pv && !gens.iter().any(|g| g.in_service && g.bus.0 == i) {
            b.kind = BusKind::Pq;
            warnings.push(format!(
                "{file}: bus {} has type 2 (PV) but no in-service generator; solved as a PQ bus",
                b.id
            ));
        }
    }

    // Branches.
    let mut branches = Vec::with_capacity(br_m.rows.len());
    let mut branch_lines = Vec::with_capacity(br_m.rows.len());
    for r in &br_m.rows {
        let v = &r.values;
        let from = lookup(v[0], r.line, "branch")?;
        let to = lookup(v[1], r.line, "branch")?;
        let in_service = v[10] > 0.0;
        for (col, what) in [(2, "r"), (3, "x"), (4, "b"), (8, "ratio"), (9, "angle")] {
            if !v[col].is_finite() {
                return Err(bad(
                    r.line,
                    format!(
                        "branch {}-{}: {what} = {} must be finite",
                        v[0], v[1], v[col]
                    ),
                ));
            }
        }
        if in_service && v[2] == 0.0 && v[3] == 0.0 {
            return Err(bad(
                r.line,
                format!("branch {}-{} has zero impedance (r = x = 0)", v[0], v[1]),
            ));
        }
        if from == to {
            return Err(bad(
                r.line,
                format!("branch {}-{} connects a bus to itself", v[0], v[1]),
            ));
        }
        let tap_ratio = if v[8] == 0.0 { 1.0 } else { v[8] };
        if tap_ratio < 0.0 {
            return Err(bad(
                r.line,
                format!(
                    "branch {}-{}: tap ratio {tap_ratio} is negative",
                    v[0], v[1]
                ),
            ));
        }
        branches.push(Branch {
            from: BusIdx(from),
            to: BusIdx(to),
            r_pu: v[2],
            x_pu: v[3],
            b_pu: v[4],
            rate_a_mva: v[5],
            tap_ratio,
            shift_deg: v[9],
            in_service,
        });
        branch_lines.push(r.line);
    }

    // Every bus must reach the slack through in-service branches.
    let reach = reachable_from(buses.len(), &branches, slack);
    if let Some(i) = reach.iter().position(|&r| !r) {
        return Err(GridError::Islanded {
            file: file.clone(),
            line: bus_m.rows[i].line,
            bus: buses[i].id.0,
        });
    }

    if !raw.not_executed.is_empty() {
        let lines: Vec<usize> = raw.not_executed.iter().map(|(l, _)| *l).collect();
        let first = &raw.not_executed[0].1;
        warnings.push(format!(
            "{file}: lines {} hold MATLAB statements (e.g. `{first}`) that were NOT executed; \
             the matrices are used exactly as written. MATPOWER's own feeders convert ohms \
             and kW this way: use a converted case (cases/*.m) or convert the data first",
            case::line_ranges(&lines)
        ));
    }
    let name = text
        .lines()
        .find_map(|l| {
            l.trim()
                .strip_prefix("function")
                .and_then(|r| r.split('=').nth(1))
        })
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|| raw.file.clone());
    let network = Network {
        name,
        base_mva,
        buses,
        branches,
        gens,
        slack: BusIdx(slack),
    };
    Ok(CaseRead { network, warnings })
}
