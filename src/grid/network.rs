//! The network model: buses, branches and generators of a MATPOWER case, with the
//! case's units (MW, MVAr, per-unit impedances on `base_mva`) and both bus numberings:
//! [`BusId`] is the number written in the case (used in every report), [`BusIdx`] the
//! 0-based position in `buses` (used for every array).

use std::collections::{HashMap, VecDeque};
use std::fmt;
use std::path::Path;

use serde::Serialize;

use super::case::{self, Matrix, RawCase};
use super::GridError;

/// A bus number as written in the case file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub struct BusId(pub u32);

impl fmt::Display for BusId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// A 0-based index into `Network::buses` and every per-bus array.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct BusIdx(pub usize);

/// MATPOWER bus types 1, 2, 3.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BusKind {
    Pq,
    Pv,
    Slack,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Bus {
    pub id: BusId,
    pub kind: BusKind,
    pub pd_mw: f64,
    pub qd_mvar: f64,
    /// Shunt conductance and susceptance, MW and MVAr consumed/injected at 1 pu.
    pub gs_mw: f64,
    pub bs_mvar: f64,
    pub vm_pu: f64,
    pub va_deg: f64,
    pub base_kv: f64,
    pub vmin_pu: f64,
    pub vmax_pu: f64,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Branch {
    pub from: BusIdx,
    pub to: BusIdx,
    pub r_pu: f64,
    pub x_pu: f64,
    /// Total line charging susceptance (pu).
    pub b_pu: f64,
    pub rate_a_mva: f64,
    /// Off-nominal turns ratio at the from end; 1.0 when the file says 0 (a line).
    pub tap_ratio: f64,
    pub shift_deg: f64,
    pub in_service: bool,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Gen {
    pub bus: BusIdx,
    pub pg_mw: f64,
    pub qg_mvar: f64,
    /// Voltage set-point of a PV or slack bus.
    pub vg_pu: f64,
    pub in_service: bool,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Network {
    pub name: String,
    pub base_mva: f64,
    pub buses: Vec<Bus>,
    pub branches: Vec<Branch>,
    pub gens: Vec<Gen>,
    pub slack: BusIdx,
}

/// A network and what the reader noticed but did not refuse (e.g. MATLAB statements
/// that were not executed).
#[derive(Clone, Debug)]
pub struct CaseRead {
    pub network: Network,
    pub warnings: Vec<String>,
}

// Column counts the reader needs (MATPOWER caseformat, version 2).
const BUS_COLS: usize = 13;
const GEN_COLS: usize = 8;
const BRANCH_COLS: usize = 11;

impl Network {
    /// Reads a MATPOWER case file (format version 2).
    pub fn from_case_file(path: &Path) -> Result<CaseRead, GridError> {
        let text = std::fs::read_to_string(path).map_err(|source| GridError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let mut read = Self::from_case_str(&text, &path.display().to_string())?;
        if let Some(stem) = path.file_stem() {
            read.network.name = stem.to_string_lossy().into_owned();
        }
        Ok(read)
    }

    /// Reads a MATPOWER case from text; `source_name` names it in errors and warnings.
    pub fn from_case_str(text: &str, source_name: &str) -> Result<CaseRead, GridError> {
        let raw = case::lex(text, source_name)?;
        build(&raw, text)
    }

    pub fn bus_idx(&self, id: BusId) -> Option<BusIdx> {
        self.buses.iter().position(|b| b.id == id).map(BusIdx)
    }

    pub fn n_buses(&self) -> usize {
        self.buses.len()
    }

    /// All branches, out of service included.
    pub fn n_branches(&self) -> usize {
        self.branches.len()
    }
}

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

fn build(raw: &RawCase, text: &str) -> Result<CaseRead, GridError> {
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

/// Which buses the slack reaches through in-service branches.
pub(crate) fn reachable_from(n: usize, branches: &[Branch], root: usize) -> Vec<bool> {
    let mut adj = vec![Vec::new(); n];
    for br in branches.iter().filter(|b| b.in_service) {
        adj[br.from.0].push(br.to.0);
        adj[br.to.0].push(br.from.0);
    }
    let mut seen = vec![false; n];
    let mut queue = VecDeque::from([root]);
    seen[root] = true;
    while let Some(k) = queue.pop_front() {
        for &j in &adj[k] {
            if !seen[j] {
                seen[j] = true;
                queue.push_back(j);
            }
        }
    }
    seen
}
