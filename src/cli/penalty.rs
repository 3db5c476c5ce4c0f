//! `rl2 penalty check`: parse, compile and verify a penalty design, print the report and
//! a table of values at representative inputs; a design that fails is a negative verdict.

use std::path::{Path, PathBuf};

use super::CliError;
use crate::penalty::{
    extract_design, format_value, verify, Limits, PenaltyDesign, PenaltyKind, PenaltySpec, Program,
};

#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Verify a penalty design: from a JSON file (a model's answer; a ```json fence and
    /// prose around it are tolerated; `-` reads standard input) or from --voltage and
    /// --branch formulas.
    Check(CheckArgs),
}

#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    /// The design file: {"voltage_penalty": {"formula": ..}, "branch_penalty": {..}}.
    #[arg(required_unless_present_all = ["voltage", "branch"], conflicts_with_all = ["voltage", "branch"])]
    pub file: Option<PathBuf>,
    /// The voltage penalty formula, in `v` (pu).
    #[arg(long, requires = "branch")]
    pub voltage: Option<String>,
    /// The branch-power penalty formula, in `s` (MVA).
    #[arg(long, requires = "voltage")]
    pub branch: Option<String>,
    /// Lower voltage limit `v_min` in pu [default: 0.95].
    #[arg(long, conflicts_with = "case")]
    pub v_min: Option<f64>,
    /// Upper voltage limit `v_max` in pu [default: 1.05].
    #[arg(long, conflicts_with = "case")]
    pub v_max: Option<f64>,
    /// Branch capacity `s_max` in MVA [default: 5.0].
    #[arg(long, conflicts_with = "case")]
    pub s_max: Option<f64>,
    /// Take the limits from a scenario directory (its scenario.json keys `v_min_pu`,
    /// `v_max_pu`, `s_max_mva`).
    #[arg(long, value_name = "DIR")]
    pub case: Option<PathBuf>,
}

pub fn run(c: &Command) -> Result<(), CliError> {
    match c {
        Command::Check(a) => check(a),
    }
}

fn check(a: &CheckArgs) -> Result<(), CliError> {
    let limits = match &a.case {
        Some(dir) => limits_from_case(dir)?,
        None => {
            let d = Limits::default();
            Limits::new(
                a.v_min.unwrap_or(d.v_min_pu),
                a.v_max.unwrap_or(d.v_max_pu),
                a.s_max.unwrap_or(d.s_max_mva),
            )
        }
    };
    limits
        .check()
        .map_err(|m| CliError::Usage(format!("bad limits: {m}")))?;
    let design = match (&a.file, &a.voltage, &a.branch) {
        (Some(path), _, _) => extract_design(&read_input(path)?)?,
        (None, Some(v), Some(b)) => PenaltyDesign {
            voltage_penalty: PenaltySpec {
                formula: v.clone(),
                rationale: String::new(),
            },
            branch_penalty: PenaltySpec {
                formula: b.clone(),
                rationale: String::new(),
            },
        },
        _ => {
            return Err(CliError::Usage(
                "give a design FILE, or both --voltage and --branch".into(),
            ))
        }
    };
    println!(
        "limits: v_min = {} pu, v_max = {} pu, s_max = {} MVA",
        limits.v_min_pu, limits.v_max_pu, limits.s_max_mva
    );
    for (noun, spec) in [
        ("voltage", &design.voltage_penalty),
        ("branch", &design.branch_penalty),
    ] {
        let why = spec.rationale.trim();
        if !why.is_empty() {
            println!("{noun} rationale: {why}");
        }
    }
    let report = verify(&design, &limits);
    println!("{report}");
    for r in [&report.voltage, &report.branch] {
        if let Some(p) = &r.program {
            println!();
            print!("{}", value_table(p, r.kind, &limits));
        }
    }
    if report.passed {
        Ok(())
    } else {
        Err(CliError::Verdict(
            "the penalty design failed verification".into(),
        ))
    }
}

fn read_input(path: &Path) -> Result<String, CliError> {
    let text = if path == Path::new("-") {
        std::io::read_to_string(std::io::stdin())
    } else {
        std::fs::read_to_string(path)
    };
    text.map_err(|e| CliError::Usage(format!("cannot read {}: {e}", path.display())))
}

/// Reads only the three limit keys from the top level of `dir/scenario.json` (the env
/// module owns the rest of that file).
pub fn limits_from_case(dir: &Path) -> Result<Limits, CliError> {
    let path = dir.join("scenario.json");
    let text = std::fs::read_to_string(&path)
        .map_err(|e| CliError::Usage(format!("cannot read {}: {e}", path.display())))?;
    let json: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| CliError::Usage(format!("{}: not valid JSON: {e}", path.display())))?;
    let key = |k: &str| {
        json.get(k)
            .and_then(serde_json::Value::as_f64)
            .ok_or_else(|| {
                CliError::Usage(format!(
                    "{}: needs a number at the top-level key `{k}`",
                    path.display()
                ))
            })
    };
    Ok(Limits::new(
        key("v_min_pu")?,
        key("v_max_pu")?,
        key("s_max_mva")?,
    ))
}

/// Values at representative inputs: the grid ends, the band edges, points just inside and
/// outside, the moderate violations.
pub fn value_table(p: &Program, kind: PenaltyKind, limits: &Limits) -> String {
    let xs: Vec<f64> = match kind {
        PenaltyKind::Voltage => {
            let (lo, hi) = (limits.v_min_pu, limits.v_max_pu);
            let mid = 0.5 * (lo + hi);
            vec![
                0.80,
                lo - 0.1,
                lo - 0.05,
                lo - 0.01,
                lo,
                mid,
                hi,
                hi + 0.01,
                hi + 0.05,
                hi + 0.1,
                1.20,
            ]
        }
        PenaltyKind::Branch => [0.0, 0.5, 0.9, 1.0, 1.05, 1.2, 1.5, 2.0]
            .iter()
            .map(|f| f * limits.s_max_mva)
            .collect(),
    };
    let mut xs = xs;
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    let var = kind.variable();
    let mut out = format!("{} penalty at representative inputs:\n", kind.noun());
    out.push_str(&format!(
        "  {:>12}  {:>14}\n",
        format!("{var} ({})", kind.unit()),
        "penalty"
    ));
    for x in xs {
        out.push_str(&format!("  {x:>12.4}  {:>14}\n", format_value(p.eval(x))));
    }
    out
}
