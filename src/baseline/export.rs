//! Writing a [`MisocpModel`] to disk: LP, MPS and the sidecar JSON that maps every
//! variable name to its quantity, unit, device, bus or branch, and step. Every file is
//! written to `<path>.tmp` and renamed, so a reader never sees half a model.

use std::fs::{self, File};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use serde_json::{json, Map, Value};

use super::distflow::MisocpModel;
use super::BaselineError;

/// The name scheme, as documented in the sidecar (`<bus>`/`<i>_<j>`: case bus numbers,
/// `<t>`: the 0-based step with three digits).
const NAME_PATTERNS: &[(&str, &str)] = &[
    ("v_<bus>_t<t>", "squared voltage magnitude, pu^2"),
    (
        "l_<i>_<j>_t<t>",
        "squared current of branch i->j times base_mva^2 (P^2 + Q^2 <= l v_i)",
    ),
    (
        "p_br_<i>_<j>_t<t> / q_br_...",
        "active / reactive flow at the sending end i, MW / MVAr",
    ),
    (
        "pr_br_<i>_<j>_t<t> / qr_br_...",
        "active / reactive flow arriving at j, MW / MVAr",
    ),
    (
        "p_dg_<bus>_t<t> / q_dg_...",
        "diesel generator set-points, MW / MVAr",
    ),
    (
        "p_pv_<bus>_t<t> / q_pv_...",
        "PV active power (fixed to the available power) / reactive set-point",
    ),
    (
        "p_dis_<bus>_t<t> / p_ch_...",
        "battery discharge / charge power, MW (set-point = p_dis - p_ch)",
    ),
    (
        "u_dis_<bus>_t<t>",
        "battery binary: 1 = may discharge, 0 = may charge",
    ),
    (
        "soc_<bus>_t<t>",
        "battery state of charge after step t, fraction",
    ),
    (
        "p_buy_t<t> / p_sell_t<t>",
        "power bought from / sold to the upper grid, MW (P0 = buy - sell)",
    ),
    ("u_buy_t<t>", "exchange binary: 1 = may buy, 0 = may sell"),
    ("q_grid_t<t>", "reactive power from the upper grid, MVAr"),
];

/// The files [`MisocpModel::export`] wrote.
#[derive(Clone, Debug)]
pub struct ExportedFiles {
    pub lp: PathBuf,
    pub mps: PathBuf,
    pub sidecar: PathBuf,
}

/// Writes `path` atomically: `path.tmp`, flushed, then renamed over `path`.
pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> io::Result<()>,
) -> Result<(), BaselineError> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    let result = (|| {
        let mut w = BufWriter::new(File::create(&tmp)?);
        write(&mut w)?;
        w.into_inner().map_err(|e| e.into_error())?.sync_all()
    })();
    if let Err(e) = result {
        let _ = fs::remove_file(&tmp);
        return Err(BaselineError::io(path, e));
    }
    fs::rename(&tmp, path).map_err(|e| BaselineError::io(path, e))
}

impl MisocpModel {
    /// The model in CPLEX LP format.
    pub fn write_lp(&self, w: &mut dyn Write) -> io::Result<()> {
        self.problem.write_lp(w)
    }

    /// The model in free MPS with QCMATRIX.
    pub fn write_mps(&self, w: &mut dyn Write) -> io::Result<()> {
        self.problem.write_mps(w)
    }

    /// The sidecar: what each variable name stands for, the devices, the sizes.
    pub fn sidecar_json(&self) -> Value {
        let d = &self.data;
        let bus = |i: usize| d.buses[i].id;
        let mut devices = Map::new();
        for (k, g) in d.dgs.iter().enumerate() {
            devices.insert(
                format!("dg{k}"),
                json!({"kind": "dg", "bus": bus(g.bus), "spec": g}),
            );
        }
        for (k, p) in d.pvs.iter().enumerate() {
            devices.insert(
                format!("pv{k}"),
                json!({"kind": "pv", "bus": bus(p.bus), "s_max_mva": p.s_max_mva}),
            );
        }
        for (k, b) in d.batteries.iter().enumerate() {
            devices.insert(
                format!("bess{k}"),
                json!({"kind": "bess", "bus": bus(b.bus), "spec": b}),
            );
        }
        let variables: Map<String, Value> = self
            .problem
            .vars()
            .iter()
            .map(|v| {
                let mut info = serde_json::to_value(&v.info).unwrap_or(Value::Null);
                if let (Value::Object(m), super::VarType::Binary) = (&mut info, v.kind) {
                    m.insert("binary".into(), Value::Bool(true));
                }
                (v.name.clone(), info)
            })
            .collect();
        let patterns: Map<String, Value> = NAME_PATTERNS
            .iter()
            .map(|(k, v)| (k.to_string(), json!(v)))
            .collect();
        json!({
            "format": "rl2 MISOCP sidecar 1",
            "rl2_version": crate::VERSION,
            "problem": self.problem.name,
            "case": d.case_name,
            "day": d.day,
            "steps": d.steps,
            "dt_h": d.dt_h,
            "base_mva": d.base_mva,
            "objective": "operating cost in k (paper eqs. 5-8): sum over steps of dt_h * (rho_dg p_dg + rho_dis p_dis + rho_ch p_ch + rho_buy p_buy - rho_sell p_sell), prices per kWh",
            "n_variables": self.problem.vars().len(),
            "n_binaries": self.problem.n_binaries(),
            "n_linear_rows": self.problem.rows().len(),
            "n_quadratic_rows": self.problem.quad_rows().len(),
            "name_patterns": patterns,
            "devices": devices,
            "variables": variables,
        })
    }

    /// Writes `<stem>.lp`, `<stem>.mps` and `<stem>.json` (the sidecar) into `dir`,
    /// creating it if needed.
    pub fn export(&self, dir: &Path, stem: &str) -> Result<ExportedFiles, BaselineError> {
        fs::create_dir_all(dir).map_err(|e| BaselineError::io(dir, e))?;
        let files = ExportedFiles {
            lp: dir.join(format!("{stem}.lp")),
            mps: dir.join(format!("{stem}.mps")),
            sidecar: dir.join(format!("{stem}.json")),
        };
        write_atomic(&files.lp, |w| self.write_lp(w))?;
        write_atomic(&files.mps, |w| self.write_mps(w))?;
        let sidecar = self.sidecar_json();
        write_atomic(&files.sidecar, |w| {
            serde_json::to_writer_pretty(&mut *w, &sidecar).map_err(io::Error::other)?;
            writeln!(w)
        })?;
        Ok(files)
    }
}
