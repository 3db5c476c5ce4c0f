//! Readers for the solution files solvers write (see `shared/spec/solver-files.md`):
//!
//! | format | first line | variables |
//! | --- | --- | --- |
//! | SCIP library (`writeBestSol`) | `objective value: v` | `name value (obj:c)`; zeros left out |
//! | SCIP shell (`write solution`) | `solution status: ...`, then as above | as above |
//! | Gurobi `.sol` | `# ...` comment lines (`# Objective value = v`) | `name value`, every variable |
//!
//! Lines come in any order, so values are looked up by name. `+infinity`, `-infinity`
//! and `unknown` are kept as tokens and refused where a number is needed. A file with
//! `no solution available` is [`BaselineError::NoSolution`], never an empty optimum.
//! Because SCIP leaves zeros out, a variable absent from a SCIP file is zero; absent from
//! a Gurobi file it is an error naming the variable. A truncated SCIP file cannot always
//! be told from one with zeros left out, so [`Solution::values_for`] also recomputes the
//! objective and compares it with the stated one.

use std::collections::HashMap;
use std::fmt;

use super::model::Problem;
use super::BaselineError;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SolutionFormat {
    ScipLibrary,
    ScipShell,
    Gurobi,
}

impl SolutionFormat {
    /// SCIP writes only the non-zero values.
    pub fn omits_zeros(self) -> bool {
        matches!(
            self,
            SolutionFormat::ScipLibrary | SolutionFormat::ScipShell
        )
    }
}

impl fmt::Display for SolutionFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            SolutionFormat::ScipLibrary => "SCIP .sol",
            SolutionFormat::ScipShell => "SCIP shell .sol",
            SolutionFormat::Gurobi => "Gurobi .sol",
        })
    }
}

/// A value as written: a number, or a token such as `+infinity` or `unknown`.
#[derive(Clone, Debug, PartialEq)]
pub enum SolValue {
    Number(f64),
    Token(String),
}

#[derive(Clone, Debug)]
pub struct Solution {
    pub source_name: String,
    pub format: SolutionFormat,
    /// The status line of SCIP's shell (`optimal solution found`, `time limit reached`).
    pub status: Option<String>,
    /// The objective the file states.
    pub objective: Option<f64>,
    values: HashMap<String, (SolValue, usize)>,
}

/// Reads a SCIP (library or shell) or Gurobi solution file; `source_name` names it in
/// errors (`name:line: ...`).
pub fn read_solution(text: &str, source_name: &str) -> Result<Solution, BaselineError> {
    let syntax = |line: usize, message: String| BaselineError::SolutionSyntax {
        source_name: source_name.to_string(),
        line,
        message,
    };
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(n, l)| (n + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty());
    let Some((first_no, first)) = lines.next() else {
        return Err(syntax(
            1,
            "the file is empty (no `objective value:` line)".into(),
        ));
    };
    let no_solution = |status: &str| BaselineError::NoSolution {
        source_name: source_name.to_string(),
        status: status.to_string(),
    };
    if first == "no solution available" {
        return Err(no_solution(first));
    }
    let mut sol = Solution {
        source_name: source_name.to_string(),
        format: SolutionFormat::ScipLibrary,
        status: None,
        objective: None,
        values: HashMap::new(),
    };
    let mut pending = Some((first_no, first));
    if let Some(status) = first.strip_prefix("solution status:") {
        sol.format = SolutionFormat::ScipShell;
        sol.status = Some(status.trim().to_string());
        pending = lines.next();
        match pending {
            None => return Err(no_solution(status.trim())),
            Some((_, "no solution available")) => return Err(no_solution(status.trim())),
            _ => {}
        }
    } else if first.starts_with('#') {
        sol.format = SolutionFormat::Gurobi;
    } else if !first.starts_with("objective value:") {
        return Err(syntax(
            first_no,
            format!("`{first}` does not start a SCIP or Gurobi solution (expected `objective value:`, `solution status:` or a `#` comment)"),
        ));
    }
    if sol.format.omits_zeros() && !text.is_empty() && !text.ends_with('\n') {
        let last = text.lines().count();
        return Err(syntax(
            last,
            "the last line is not terminated: the file is truncated (SCIP ends every line)".into(),
        ));
    }
    for (no, line) in pending.into_iter().chain(lines) {
        if let Some(rest) = line.strip_prefix('#') {
            if sol.format != SolutionFormat::Gurobi {
                return Err(syntax(no, "a `#` comment inside a SCIP solution".into()));
            }
            if let Some(v) = rest.trim().strip_prefix("Objective value =") {
                let v = v.trim();
                sol.objective = Some(
                    v.parse()
                        .map_err(|_| syntax(no, format!("objective `{v}` is not a number")))?,
                );
            }
            continue;
        }
        if let Some(v) = line.strip_prefix("objective value:") {
            if sol.format == SolutionFormat::Gurobi || sol.objective.is_some() {
                return Err(syntax(no, "an unexpected `objective value:` line".into()));
            }
            let v = v.trim();
            sol.objective = Some(
                parse_number(v)
                    .ok_or_else(|| syntax(no, format!("objective `{v}` is not a number")))?,
            );
            continue;
        }
        if sol.format.omits_zeros() && sol.objective.is_none() {
            return Err(syntax(
                no,
                "a variable before the `objective value:` line".into(),
            ));
        }
        let mut tokens = line.split_whitespace();
        let name = tokens.next().unwrap_or_default();
        let Some(token) = tokens.next() else {
            return Err(syntax(
                no,
                format!("variable `{name}` has no value (truncated line?)"),
            ));
        };
        let rest: Vec<&str> = tokens.collect();
        let rest_ok = match sol.format {
            SolutionFormat::Gurobi => rest.is_empty(),
            _ => {
                rest.is_empty()
                    || (rest.len() == 1 && rest[0].starts_with("(obj:") && rest[0].ends_with(')'))
            }
        };
        if !rest_ok {
            return Err(syntax(
                no,
                format!(
                    "unexpected `{}` after the value of `{name}`",
                    rest.join(" ")
                ),
            ));
        }
        let value = match parse_number(token) {
            Some(x) => SolValue::Number(x),
            None if matches!(token, "+infinity" | "-infinity" | "infinity" | "unknown") => {
                SolValue::Token(token.to_string())
            }
            None => {
                return Err(syntax(
                    no,
                    format!("value `{token}` of `{name}` is not a number"),
                ))
            }
        };
        if let Some((_, first)) = sol.values.insert(name.to_string(), (value, no)) {
            return Err(syntax(
                no,
                format!("variable `{name}` appears twice (first on line {first})"),
            ));
        }
    }
    if sol.format.omits_zeros() && sol.objective.is_none() {
        return Err(syntax(first_no, "no `objective value:` line".into()));
    }
    Ok(sol)
}

fn parse_number(token: &str) -> Option<f64> {
    token.parse::<f64>().ok().filter(|x| x.is_finite())
}

impl Solution {
    /// Number of variables the file lists.
    pub fn len(&self) -> usize {
        self.values.len()
    }
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// The value as written, if the file lists the variable.
    pub fn get(&self, name: &str) -> Option<&SolValue> {
        self.values.get(name).map(|(v, _)| v)
    }

    /// The finite value of `name`: zero when a SCIP file leaves it out; an error when a
    /// Gurobi file does, or when the value is a token such as `unknown`.
    pub fn value(&self, name: &str) -> Result<f64, BaselineError> {
        match self.values.get(name) {
            Some((SolValue::Number(x), _)) => Ok(*x),
            Some((SolValue::Token(t), _)) => Err(BaselineError::NotFinite {
                source_name: self.source_name.clone(),
                name: name.to_string(),
                token: t.clone(),
            }),
            None if self.format.omits_zeros() => Ok(0.0),
            None => Err(self.missing(name, 1)),
        }
    }

    fn missing(&self, name: &str, n_missing: usize) -> BaselineError {
        BaselineError::MissingVariable {
            source_name: self.source_name.clone(),
            name: name.to_string(),
            format: match self.format {
                SolutionFormat::Gurobi => "Gurobi",
                _ => "SCIP",
            },
            n_missing,
        }
    }

    /// Values aligned with `problem.vars()`. Checks that every listed variable belongs to
    /// the model, that none is missing (formats that list zeros), that every value is
    /// finite, and that the stated objective matches the one the values give.
    pub fn values_for(&self, problem: &Problem) -> Result<Vec<f64>, BaselineError> {
        if let Some((name, line)) = self
            .values
            .iter()
            .filter(|(n, _)| problem.find(n).is_none())
            .map(|(n, (_, line))| (n, *line))
            .min_by_key(|&(_, line)| line)
        {
            return Err(BaselineError::UnknownVariable {
                source_name: self.source_name.clone(),
                line,
                name: name.clone(),
            });
        }
        if !self.format.omits_zeros() {
            let absent: Vec<&str> = problem
                .vars()
                .iter()
                .map(|v| v.name.as_str())
                .filter(|n| !self.values.contains_key(*n))
                .collect();
            if let Some(first) = absent.first() {
                return Err(self.missing(first, absent.len()));
            }
        }
        let x = problem
            .vars()
            .iter()
            .map(|v| self.value(&v.name))
            .collect::<Result<Vec<_>, _>>()?;
        if let Some(stated) = self.objective {
            let recomputed = problem.objective_value(&x);
            if (recomputed - stated).abs() > 1e-6 * (1.0 + stated.abs()) {
                return Err(BaselineError::ObjectiveMismatch {
                    source_name: self.source_name.clone(),
                    stated,
                    recomputed,
                });
            }
        }
        Ok(x)
    }
}

#[cfg(test)]
mod tests;
