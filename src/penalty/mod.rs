//! Safety penalty functions as data: the formula language a model writes its penalties in,
//! the compiled programs the environment evaluates, the self-verification of a design, and
//! the JSON schema of a design.
//!
//! # The math
//!
//! The final reward of eq. (24) is
//! `r'_t = β_r R(s_t, a_t) − Σ_i β_V C_V(V_i,t) / |N| − Σ_ij β_brch C_brch(S_ij,t) / |E|`,
//! where `β_V C_V(V)` (a function of the bus voltage magnitude `V` in pu) and
//! `β_brch C_brch(S)` (a function of the branch apparent power `S` in MVA) are the two
//! functions the language model designs (Section III.A.4–5). In the paper the model writes
//! Python; here it writes one formula for each, and rl2 parses, verifies, compiles and
//! evaluates them itself. Nothing a model writes is ever executed as a program, so a
//! broken or hostile answer can at worst be rejected with a reason the model can act on.
//!
//! # The language
//!
//! - Numbers `0.95`, `1e-3`, `2.5E+2`, `.5`; the variable `v` (voltage penalties, pu) or
//!   `s` (branch penalties, MVA) — using the other one is an error; named constants
//!   `v_min`, `v_max` (pu), `s_max` (MVA) and any `extra` a scenario defines ([`Limits`]).
//! - `+ - * /`, power as `**` or `^`, unary `-` and `+`, parentheses.
//! - Comparisons `< <= > >= == !=` give 1.0 (true) or 0.0 (false) and chain as in Python
//!   (`v_min <= v <= v_max`); `and or not` (also `&& || !`) treat non-zero as true and give
//!   1.0 or 0.0.
//! - Conditionals `if(c, a, b)` and Python's `a if c else b`.
//! - Functions `abs`, `min`/`max` (two or more arguments), `exp`, `ln` and `log` (natural;
//!   `log(x, b)` is base `b`), `log10`, `sqrt`, `pow(a, b)`, `clamp(x, lo, hi)` =
//!   `min(max(x, lo), hi)`.
//!
//! Precedence and associativity are Python's, loosest first: `a if c else b`; `or`; `and`;
//! `not`; comparisons; `+ -`; `* /`; unary `-`; `**` (right-associative, and tighter than a
//! unary minus on its left). So `-2**2` = −4, `2**3**2` = 512, `2**-1` = 0.5. The binding
//! powers are tabled in [`parser`].
//!
//! NaN is sticky (see [`eval`]): an operator or function whose operand is NaN gives NaN —
//! comparisons and `min`/`max` included — so an undefined point of a formula shows up in
//! verification. Only the untaken branch of a conditional and the side of `and`/`or` that
//! Python would skip are discarded.
//!
//! Bounds keep a hostile answer harmless, each a clear error: at most
//! [`MAX_FORMULA_BYTES`] bytes of text, [`MAX_DEPTH`] levels of nesting (parentheses,
//! calls, operators; checked on entry to every recursive call, before it can overflow the
//! stack) and [`MAX_NODES`] nodes.
//!
//! # Use
//!
//! ```
//! use rl2::penalty::{extract_design, verify, CompiledDesign, Limits};
//! let answer = r#"```json
//! {"voltage_penalty": {"formula": "100*max(0, v_min - v, v - v_max)**2", "rationale": "L2"},
//!  "branch_penalty": {"formula": "10*max(0, s/s_max - 1)", "rationale": "L1"}}
//! ```"#;
//! let design = extract_design(answer).unwrap();
//! let limits = Limits::new(0.95, 1.05, 5.0);
//! assert!(verify(&design, &limits).passed);
//! let compiled = CompiledDesign::compile(&design, &limits).unwrap();
//! assert!((compiled.voltage.eval(0.93) - 0.04).abs() < 1e-12);
//! assert_eq!(compiled.branch.sum(&[1.0, 2.0]), 0.0);
//! ```

pub mod ast;
mod design;
mod error;
pub mod eval;
mod file;
mod lexer;
pub mod parser;
mod program;
mod report;
mod verify;

use serde::{Deserialize, Serialize};

pub use design::{
    default_design, design_json_schema, extract_design, PenaltyDesign, PenaltySpec,
    DEFAULT_BRANCH_FORMULA, DEFAULT_VOLTAGE_FORMULA,
};
pub use error::{FormulaError, FormulaErrorKind, PenaltyError, Span};
pub use file::{compile_verified, read_design_file, DesignFileError, RejectedDesign};
pub use parser::parse;
pub use program::{Program, LANES, MAX_STACK};
pub use report::{
    format_value, Check, CheckOutcome, CheckStatus, PenaltyReport, VerificationReport,
};
pub use verify::{verify, verify_with, VerifyOptions};

/// Longest formula text accepted, in bytes.
pub const MAX_FORMULA_BYTES: usize = 4096;
/// Deepest nesting of parentheses, calls and operators accepted.
pub const MAX_DEPTH: usize = 64;
/// Most nodes (numbers, names, operators, calls) a formula may have.
pub const MAX_NODES: usize = 1024;

/// Which of the two penalties a formula is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum PenaltyKind {
    /// `β_V C_V(V)`: variable `v`, the bus voltage magnitude in pu.
    Voltage,
    /// `β_brch C_brch(S)`: variable `s`, the branch apparent power in MVA.
    Branch,
}

impl PenaltyKind {
    /// The name of the formula's variable.
    pub fn variable(self) -> &'static str {
        match self {
            PenaltyKind::Voltage => "v",
            PenaltyKind::Branch => "s",
        }
    }

    pub fn other(self) -> PenaltyKind {
        match self {
            PenaltyKind::Voltage => PenaltyKind::Branch,
            PenaltyKind::Branch => PenaltyKind::Voltage,
        }
    }

    /// "voltage" or "branch power".
    pub fn noun(self) -> &'static str {
        match self {
            PenaltyKind::Voltage => "voltage",
            PenaltyKind::Branch => "branch power",
        }
    }

    /// The JSON field of the design that holds this penalty.
    pub fn field(self) -> &'static str {
        match self {
            PenaltyKind::Voltage => "voltage_penalty",
            PenaltyKind::Branch => "branch_penalty",
        }
    }

    pub fn unit(self) -> &'static str {
        match self {
            PenaltyKind::Voltage => "pu",
            PenaltyKind::Branch => "MVA",
        }
    }

    pub fn variable_meaning(self) -> &'static str {
        match self {
            PenaltyKind::Voltage => "the bus voltage magnitude in pu",
            PenaltyKind::Branch => "the branch apparent power in MVA",
        }
    }
}

/// The operational limits a penalty refers to, and the named constants of the language.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Limits {
    /// `v_min` in formulas.
    pub v_min_pu: f64,
    /// `v_max` in formulas.
    pub v_max_pu: f64,
    /// `s_max` in formulas: the branch capacity `S_max^brch`.
    pub s_max_mva: f64,
    /// More named constants (a scenario's own). The built-in constants, the variable, the
    /// function names and the keywords take precedence over an `extra` of the same name.
    pub extra: Vec<(String, f64)>,
}

impl Limits {
    pub fn new(v_min_pu: f64, v_max_pu: f64, s_max_mva: f64) -> Self {
        Limits {
            v_min_pu,
            v_max_pu,
            s_max_mva,
            extra: Vec::new(),
        }
    }

    /// The value of a named constant.
    pub fn constant(&self, name: &str) -> Option<f64> {
        match name {
            "v_min" => Some(self.v_min_pu),
            "v_max" => Some(self.v_max_pu),
            "s_max" => Some(self.s_max_mva),
            _ => self.extra.iter().find(|(n, _)| n == name).map(|(_, x)| *x),
        }
    }

    /// Every constant name, built-ins first.
    pub fn constant_names(&self) -> Vec<String> {
        let mut names: Vec<String> = ["v_min", "v_max", "s_max"].map(String::from).to_vec();
        for (n, _) in &self.extra {
            if !names.contains(n) {
                names.push(n.clone());
            }
        }
        names
    }

    /// Whether the limits describe a usable band: finite, `0 < v_min < v_max`, `s_max > 0`.
    pub fn check(&self) -> Result<(), String> {
        let finite = [self.v_min_pu, self.v_max_pu, self.s_max_mva]
            .iter()
            .all(|x| x.is_finite());
        if !finite {
            return Err("the limits must be finite numbers".into());
        }
        if !(0.0 < self.v_min_pu && self.v_min_pu < self.v_max_pu) {
            return Err(format!(
                "the voltage band must satisfy 0 < v_min < v_max (got v_min = {}, v_max = {})",
                self.v_min_pu, self.v_max_pu
            ));
        }
        if self.s_max_mva <= 0.0 {
            return Err(format!(
                "s_max must be positive (got {} MVA)",
                self.s_max_mva
            ));
        }
        Ok(())
    }
}

impl Default for Limits {
    /// The paper's band 0.95–1.05 pu and a 5 MVA branch capacity.
    fn default() -> Self {
        Limits::new(0.95, 1.05, 5.0)
    }
}

/// Both penalties of a design, compiled. `Clone + Send + Sync`.
#[derive(Clone, Debug, PartialEq)]
pub struct CompiledDesign {
    pub voltage: Program,
    pub branch: Program,
}

impl CompiledDesign {
    pub fn compile(d: &PenaltyDesign, limits: &Limits) -> Result<Self, PenaltyError> {
        Ok(CompiledDesign {
            voltage: Program::compile(&d.voltage_penalty.formula, PenaltyKind::Voltage, limits)?,
            branch: Program::compile(&d.branch_penalty.formula, PenaltyKind::Branch, limits)?,
        })
    }
}

#[cfg(test)]
mod proptests;
#[cfg(test)]
mod tests;
