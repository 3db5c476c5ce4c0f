//! A solver-neutral mixed-integer second-order-cone program:
//!
//! ```text
//! min  Σ_k c_k x_k
//! s.t. Σ_k a_rk x_k  (≤ | ≥ | =)  b_r                 linear rows
//!      Σ_k a_qk x_k + Σ_(i,j) h_qij x_i x_j  ≤  b_q     quadratic rows (cones)
//!      lb_k ≤ x_k ≤ ub_k,  x_k ∈ {0, 1} for binaries
//! ```
//!
//! The quadratic rows the DistFlow model adds are convex cones (`P² + Q² − l·v ≤ 0`
//! with `l, v ≥ 0`, and `P² + Q² ≤ S²`); the writers do not need to know that. Names are
//! checked against the strictest rules of the formats written (CPLEX LP as SCIP reads
//! it, free MPS), so a model that passes [`Problem::validate`] is read back unchanged.

use std::collections::HashMap;

use serde::Serialize;

use super::BaselineError;

/// Index of a variable in its [`Problem`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct VarId(pub usize);

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum VarType {
    Continuous,
    Binary,
}

/// What a variable stands for, for the sidecar JSON and for readers of the files.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct VarInfo {
    /// e.g. `dg_p`, `branch_l`; stable identifiers documented in `distflow.rs`.
    pub quantity: &'static str,
    pub unit: &'static str,
    /// `dg0`, `pv1`, `bess0`, ... (scenario order) when the variable belongs to a device.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub device: Option<String>,
    /// The case's bus number.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bus: Option<u32>,
    /// (parent bus, child bus) numbers of a branch.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub branch: Option<(u32, u32)>,
    /// 0-based step of the day.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub step: Option<usize>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Variable {
    pub name: String,
    pub lb: f64,
    pub ub: f64,
    pub kind: VarType,
    /// Objective coefficient.
    pub obj: f64,
    pub info: VarInfo,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sense {
    Le,
    Ge,
    Eq,
}

impl Sense {
    pub fn symbol(self) -> &'static str {
        match self {
            Sense::Le => "<=",
            Sense::Ge => ">=",
            Sense::Eq => "=",
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct LinearRow {
    pub name: String,
    pub terms: Vec<(VarId, f64)>,
    pub sense: Sense,
    pub rhs: f64,
}

/// `Σ linear + Σ coef·x_i·x_j ≤ rhs`; a square is `(i, i, coef)`.
#[derive(Clone, Debug, PartialEq)]
pub struct QuadRow {
    pub name: String,
    pub linear: Vec<(VarId, f64)>,
    pub quad: Vec<(VarId, VarId, f64)>,
    pub rhs: f64,
}

#[derive(Clone, Debug, Default)]
pub struct Problem {
    pub name: String,
    vars: Vec<Variable>,
    rows: Vec<LinearRow>,
    quad_rows: Vec<QuadRow>,
    index: HashMap<String, VarId>,
    /// Variables whose bounds the model's cones imply (a branch flow inside its
    /// capacity disc): the files write them, the in-process solve leaves them out.
    implied_bounds: Vec<bool>,
}

impl Problem {
    pub fn new(name: &str) -> Self {
        Problem {
            name: name.to_string(),
            ..Default::default()
        }
    }

    /// Adds a variable; a name used twice is an error (it would merge two variables in
    /// every file format).
    pub fn add_var(
        &mut self,
        name: String,
        lb: f64,
        ub: f64,
        kind: VarType,
        obj: f64,
        info: VarInfo,
    ) -> Result<VarId, BaselineError> {
        if self.index.contains_key(&name) {
            return Err(BaselineError::InvalidModel(format!(
                "variable `{name}` defined twice"
            )));
        }
        let id = VarId(self.vars.len());
        self.index.insert(name.clone(), id);
        self.implied_bounds.push(false);
        self.vars.push(Variable {
            name,
            lb,
            ub,
            kind,
            obj,
            info,
        });
        Ok(id)
    }

    /// Adds a linear row; zero coefficients are dropped (a shunt-free bus writes no
    /// `0 v` term).
    pub fn add_row(&mut self, name: String, mut terms: Vec<(VarId, f64)>, sense: Sense, rhs: f64) {
        terms.retain(|t| t.1 != 0.0);
        self.rows.push(LinearRow {
            name,
            terms,
            sense,
            rhs,
        });
    }

    /// Adds `Σ linear + Σ quad ≤ rhs`; zero coefficients are dropped.
    pub fn add_quad_row(
        &mut self,
        name: String,
        mut linear: Vec<(VarId, f64)>,
        mut quad: Vec<(VarId, VarId, f64)>,
        rhs: f64,
    ) {
        linear.retain(|t| t.1 != 0.0);
        quad.retain(|t| t.2 != 0.0);
        self.quad_rows.push(QuadRow {
            name,
            linear,
            quad,
            rhs,
        });
    }

    /// Marks the bounds of `id` as implied by a cone of the model (see `implied_bounds`).
    pub fn mark_bounds_implied(&mut self, id: VarId) {
        self.implied_bounds[id.0] = true;
    }

    /// Whether the bounds of `id` are implied by a cone of the model.
    pub fn bounds_implied(&self, id: VarId) -> bool {
        self.implied_bounds[id.0]
    }

    pub fn vars(&self) -> &[Variable] {
        &self.vars
    }
    pub fn var(&self, id: VarId) -> &Variable {
        &self.vars[id.0]
    }
    pub fn rows(&self) -> &[LinearRow] {
        &self.rows
    }
    pub fn quad_rows(&self) -> &[QuadRow] {
        &self.quad_rows
    }
    pub fn find(&self, name: &str) -> Option<VarId> {
        self.index.get(name).copied()
    }
    pub fn n_binaries(&self) -> usize {
        self.vars
            .iter()
            .filter(|v| v.kind == VarType::Binary)
            .count()
    }

    /// Σ c_k x_k for values aligned with `vars()`.
    pub fn objective_value(&self, x: &[f64]) -> f64 {
        self.vars.iter().zip(x).map(|(v, x)| v.obj * x).sum()
    }

    /// The largest violation of any bound, row, cone or integrality, with its name; for
    /// checking an imported solution against the model it claims to solve.
    pub fn max_violation(&self, x: &[f64]) -> (f64, String) {
        self.violation(x, true)
    }

    /// As [`max_violation`](Self::max_violation), with binaries anywhere in [0, 1] (the
    /// continuous relaxation).
    pub fn max_violation_relaxed(&self, x: &[f64]) -> (f64, String) {
        self.violation(x, false)
    }

    fn violation(&self, x: &[f64], integrality: bool) -> (f64, String) {
        let mut worst = (0.0, String::new());
        let mut note = |amount: f64, name: &str| {
            if amount > worst.0 {
                worst = (amount, name.to_string());
            }
        };
        for (v, &xv) in self.vars.iter().zip(x) {
            note(v.lb - xv, &v.name);
            note(xv - v.ub, &v.name);
            if integrality && v.kind == VarType::Binary {
                note((xv - xv.round()).abs(), &v.name);
            }
        }
        let dot = |t: &[(VarId, f64)]| t.iter().map(|&(k, a)| a * x[k.0]).sum::<f64>();
        for r in &self.rows {
            let lhs = dot(&r.terms);
            match r.sense {
                Sense::Le => note(lhs - r.rhs, &r.name),
                Sense::Ge => note(r.rhs - lhs, &r.name),
                Sense::Eq => note((lhs - r.rhs).abs(), &r.name),
            }
        }
        for q in &self.quad_rows {
            let quad: f64 = q.quad.iter().map(|&(i, j, h)| h * x[i.0] * x[j.0]).sum();
            note(dot(&q.linear) + quad - q.rhs, &q.name);
        }
        worst
    }

    /// Checks what every writer relies on: valid, unique names (variables and rows),
    /// finite coefficients, `lb ≤ ub`, binaries within [0, 1], rows over known variables.
    pub fn validate(&self) -> Result<(), BaselineError> {
        let bad = |m: String| Err(BaselineError::InvalidModel(m));
        let mut row_names = HashMap::new();
        for v in &self.vars {
            if let Err(why) = check_name(&v.name) {
                return bad(format!("variable name `{}`: {why}", v.name));
            }
            if v.lb.is_nan() || v.ub.is_nan() || v.lb > v.ub || !v.obj.is_finite() {
                return bad(format!(
                    "variable `{}`: bounds [{}, {}], cost {}",
                    v.name, v.lb, v.ub, v.obj
                ));
            }
            if v.kind == VarType::Binary && (v.lb < 0.0 || v.ub > 1.0) {
                return bad(format!(
                    "binary `{}` has bounds [{}, {}]",
                    v.name, v.lb, v.ub
                ));
            }
        }
        let n = self.vars.len();
        let names = self
            .rows
            .iter()
            .map(|r| (&r.name, &r.terms, r.rhs, &[][..]));
        let qnames = self
            .quad_rows
            .iter()
            .map(|q| (&q.name, &q.linear, q.rhs, &q.quad[..]));
        for (name, lin, rhs, quad) in names.chain(qnames) {
            if let Err(why) = check_name(name) {
                return bad(format!("row name `{name}`: {why}"));
            }
            if self.index.contains_key(name.as_str())
                || row_names.insert(name.clone(), ()).is_some()
            {
                return bad(format!(
                    "row name `{name}` used twice (rows and variables share MPS/LP name space)"
                ));
            }
            let lin_ok = lin.iter().all(|&(k, a)| k.0 < n && a.is_finite());
            let quad_ok = quad
                .iter()
                .all(|&(i, j, h)| i.0 < n && j.0 < n && h.is_finite());
            if !lin_ok || !quad_ok || !rhs.is_finite() {
                return bad(format!(
                    "row `{name}` has an unknown variable or a non-finite number"
                ));
            }
        }
        Ok(())
    }
}

/// Words an LP reader takes as keywords (compared case-insensitively). SCIP reads a
/// variable named `end` as the end of the file and silently gives an empty model.
const RESERVED: &[&str] = &[
    "inf", "infinity", "st", "bin", "bins", "binary", "binaries", "end", "free", "gen", "general",
    "generals", "int", "integer", "integers", "semi", "semis", "sos", "subject", "such", "that",
    "to", "bound", "bounds", "min", "max", "minimize", "maximize", "minimise", "maximise",
    "minimum", "maximum", "obj", "rhs", "ranges", "marker",
];

/// The name rule of the writers: ASCII letters, digits and `_`, starting with a letter
/// other than `e`/`E` (a coefficient such as `2 e1` could read as an exponent), at most
/// 255 characters, and not a keyword. This is stricter than CPLEX LP (which forbids
/// `[ ] : - + * ^ < > =`, leading digits and keywords) and free MPS (no spaces).
pub fn check_name(name: &str) -> Result<(), &'static str> {
    let first = name.chars().next().ok_or("empty")?;
    if name.len() > 255 {
        return Err("longer than 255 characters");
    }
    if !first.is_ascii_alphabetic() {
        return Err("must start with a letter");
    }
    if first == 'e' || first == 'E' {
        return Err("must not start with `e` (read as an exponent by LP readers)");
    }
    if !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
        return Err("only ASCII letters, digits and `_` are allowed");
    }
    if RESERVED.iter().any(|k| k.eq_ignore_ascii_case(name)) {
        return Err("is a keyword of the LP format");
    }
    Ok(())
}

#[cfg(test)]
mod tests;
