//! The network model: buses, branches and generators of a MATPOWER case, with the
//! case's units (MW, MVAr, per-unit impedances on `base_mva`) and both bus numberings:
//! [`BusId`] is the number written in the case (used in every report), [`BusIdx`] the
//! 0-based position in `buses` (used for every array).

use std::collections::VecDeque;
use std::fmt;
use std::path::Path;

use serde::Serialize;

use super::case;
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
        super::import::build(&raw, text)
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

/// Checks what a `Network` built in code could get wrong (the reader checks its own).
pub(crate) fn validate(net: &Network) -> Result<(), GridError> {
    let n = net.buses.len();
    let bad = |m: String| Err(GridError::InvalidNetwork(format!("{}: {m}", net.name)));
    if n == 0 {
        return bad("no buses".into());
    }
    if !(net.base_mva.is_finite() && net.base_mva > 0.0) {
        return bad(format!("base_mva = {} must be positive", net.base_mva));
    }
    if net.slack.0 >= n || net.buses[net.slack.0].kind != BusKind::Slack {
        return bad(format!(
            "slack index {} is not a bus of kind Slack",
            net.slack.0
        ));
    }
    if net
        .buses
        .iter()
        .filter(|b| b.kind == BusKind::Slack)
        .count()
        != 1
    {
        return bad("exactly one slack bus is needed".into());
    }
    for (k, br) in net.branches.iter().enumerate() {
        if br.from.0 >= n || br.to.0 >= n || br.from == br.to {
            return bad(format!(
                "branch {k} connects bus indices {} and {}",
                br.from.0, br.to.0
            ));
        }
        if br.in_service && (br.r_pu == 0.0 && br.x_pu == 0.0 || br.tap_ratio <= 0.0) {
            return bad(format!(
                "branch {k} has zero impedance or a non-positive tap ratio"
            ));
        }
    }
    for g in &net.gens {
        if g.bus.0 >= n {
            return bad(format!(
                "a generator sits at bus index {} (only {n} buses)",
                g.bus.0
            ));
        }
    }
    let reach = reachable_from(n, &net.branches, net.slack.0);
    if let Some(i) = reach.iter().position(|&r| !r) {
        return bad(format!(
            "bus {} is cut off from the slack bus",
            net.buses[i].id
        ));
    }
    Ok(())
}
