//! Running SCIP on an exported LP or MPS file, in a child process:
//!
//! - through the `pyscipopt` package (`python3 -m pip install pyscipopt`, bundles SCIP 10):
//!   `python3 -c <scip_run.py>` reads the file, optimizes under the time limit, writes the
//!   best solution with `writeBestSol` and its outcome as JSON;
//! - or through a `scip` shell on the PATH. The shell exits 0 even when reading fails or
//!   the problem is infeasible, so its outcome is read from the solution's status line.
//!
//! The solver's status is kept as it said it: a time limit or an infeasible model is a
//! [`SolverRun`] with that status (and with or without a solution), never an optimum.
//! A watchdog kills the child if it overruns its own time limit by far.

use std::fmt;
use std::fs::{self, File};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde::Serialize;

use super::BaselineError;

const RUNNER: &str = include_str!("scip_run.py");

/// The outcome a solver reports, in pyscipopt's words.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SolveStatus {
    Optimal,
    Infeasible,
    Unbounded,
    InfeasibleOrUnbounded,
    TimeLimit,
    /// Any other status (`gaplimit`, `nodelimit`, `userinterrupt`, ...), as written.
    Other(String),
}

impl SolveStatus {
    /// From pyscipopt's `getStatus()` or the shell's `solution status:` line.
    pub fn parse(text: &str) -> SolveStatus {
        match text.trim() {
            "optimal" | "optimal solution found" => SolveStatus::Optimal,
            "infeasible" | "problem is solved [infeasible]" => SolveStatus::Infeasible,
            "unbounded" | "problem is solved [unbounded]" => SolveStatus::Unbounded,
            "inforunbd" | "infeasible or unbounded" => SolveStatus::InfeasibleOrUnbounded,
            "timelimit" | "time limit reached" => SolveStatus::TimeLimit,
            other => SolveStatus::Other(other.to_string()),
        }
    }
    pub fn as_str(&self) -> &str {
        match self {
            SolveStatus::Optimal => "optimal",
            SolveStatus::Infeasible => "infeasible",
            SolveStatus::Unbounded => "unbounded",
            SolveStatus::InfeasibleOrUnbounded => "inforunbd",
            SolveStatus::TimeLimit => "timelimit",
            SolveStatus::Other(s) => s,
        }
    }
}

impl fmt::Display for SolveStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl Serialize for SolveStatus {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

/// Which solver to start.
#[derive(Clone, Debug, PartialEq)]
pub enum SolverChoice {
    /// Clarabel in-process on the continuous relaxation, checked for exactness
    /// ([`super::run::solve_in_process`]); no child process, no files read back.
    Clarabel,
    /// pyscipopt if it imports, else a `scip` shell on the PATH.
    Auto,
    PySciOpt,
    /// A SCIP shell executable (a name on the PATH or a path).
    Shell(PathBuf),
}

#[derive(Clone, Debug)]
pub struct SolverOptions {
    pub time_limit_s: f64,
    pub choice: SolverChoice,
    /// Interpreter for pyscipopt: `$RL2_PYTHON`, else `python3`.
    pub python: String,
    /// SCIP parameters set before solving (name as in SCIP's settings, value as written
    /// in a `.set` file). The default turns off OBBT, see [`DEFAULT_PARAMS`].
    pub params: Vec<(String, String)>,
    /// Lines of an Ipopt options file for SCIP's NLP heuristics, written next to the
    /// problem as `<problem>.ipopt.opt`; see [`DEFAULT_IPOPT_OPTIONS`].
    pub ipopt_options: Vec<String>,
}

/// SCIP 10.0.2's wheel aborted with heap corruption inside METIS (MUMPS's ordering,
/// called by Ipopt from the `mpec` heuristic) on the 33-bus day read from MPS; AMD
/// ordering avoids METIS, and the day then solves to the same optimum.
pub const DEFAULT_IPOPT_OPTIONS: &[&str] = &["mumps_pivot_order 0"];

/// rl2's SCIP settings, measured on the 33-bus day (SCIP 10.0.2): optimization-based
/// bound tightening solves two LPs per variable of a nonlinear row at the root, which on
/// the day model (thousands of cone variables) took over 95 % of a 600 s run that ended
/// without an optimum; without it the day solves to optimality. The feasibility pump
/// then spent about a quarter of the remaining CPU time and found only a solution 13 %
/// above the optimum (the optimum comes from the NLP and relaxation heuristics).
pub const DEFAULT_PARAMS: &[(&str, &str)] = &[
    ("propagating/obbt/freq", "-1"),
    ("heuristics/feaspump/freq", "-1"),
];

impl Default for SolverOptions {
    fn default() -> Self {
        SolverOptions {
            time_limit_s: 600.0,
            choice: SolverChoice::Clarabel,
            python: std::env::var("RL2_PYTHON").unwrap_or_else(|_| "python3".into()),
            params: DEFAULT_PARAMS
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect(),
            ipopt_options: DEFAULT_IPOPT_OPTIONS
                .iter()
                .map(|l| l.to_string())
                .collect(),
        }
    }
}

/// What one solver run gave.
#[derive(Clone, Debug, Serialize)]
pub struct SolverRun {
    /// e.g. `SCIP 10.0.2 via pyscipopt 6.3.0`.
    pub solver: String,
    pub status: SolveStatus,
    /// The objective of the best solution found (an optimum only if `status` is optimal).
    pub objective: Option<f64>,
    pub dual_bound: Option<f64>,
    pub gap: Option<f64>,
    /// Time in the solver's optimize call (pyscipopt) or the whole shell run.
    pub solve_time_s: f64,
    /// Wall time of the child process, reading the file included.
    pub wall_time_s: f64,
    /// The best solution in SCIP's `.sol` format, when there is one.
    pub solution_path: Option<PathBuf>,
    pub log_path: PathBuf,
}

impl SolverRun {
    pub fn is_optimal(&self) -> bool {
        self.status == SolveStatus::Optimal
    }
}

/// Whether `python -c "import pyscipopt"` works: `Ok(version)` or `Err(why not)`.
/// Tests use it to skip, with a printed note, where the solver is not installed.
pub fn pyscipopt_available(python: &str) -> Result<String, String> {
    let out = Command::new(python)
        .args(["-c", "import pyscipopt; print(pyscipopt.__version__)"])
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("`{python}`: {e}"))?;
    if out.status.success() {
        Ok(String::from_utf8_lossy(&out.stdout).trim().to_string())
    } else {
        let err = String::from_utf8_lossy(&out.stderr);
        Err(err.lines().last().unwrap_or("import failed").to_string())
    }
}

/// Solves `problem` (`.lp` or `.mps`) with SCIP, whichever way is installed.
pub fn solve_with_scip(problem: &Path, time_limit_s: f64) -> Result<SolverRun, BaselineError> {
    solve(
        problem,
        &SolverOptions {
            time_limit_s,
            choice: SolverChoice::Auto,
            ..SolverOptions::default()
        },
    )
}

/// Solves `problem`; the solution goes to `<problem>.sol`, the log to `<problem>.log`.
pub fn solve(problem: &Path, opts: &SolverOptions) -> Result<SolverRun, BaselineError> {
    if !problem.is_file() {
        return Err(BaselineError::io(
            problem,
            std::io::Error::new(std::io::ErrorKind::NotFound, "no such file"),
        ));
    }
    let mut owned;
    let mut opts = opts;
    if !opts.ipopt_options.is_empty() {
        let path = with_suffix(problem, ".ipopt.opt");
        let text = opts.ipopt_options.join("\n") + "\n";
        fs::write(&path, text).map_err(|e| BaselineError::io(&path, e))?;
        owned = opts.clone();
        owned
            .params
            .insert(0, ("nlpi/ipopt/optfile".into(), path.display().to_string()));
        opts = &owned;
    }
    match &opts.choice {
        SolverChoice::Clarabel => Err(BaselineError::SolverFailed {
            solver: super::conic::CLARABEL.into(),
            message: "Clarabel solves the model in-process, not from a file".into(),
        }),
        SolverChoice::PySciOpt => run_pyscipopt(problem, opts)?
            .map_err(|tried| BaselineError::SolverNotInstalled { tried }),
        SolverChoice::Shell(exe) => run_shell(problem, exe, opts)?
            .map_err(|tried| BaselineError::SolverNotInstalled { tried }),
        SolverChoice::Auto => match run_pyscipopt(problem, opts)? {
            Ok(run) => Ok(run),
            Err(tried_py) => run_shell(problem, Path::new("scip"), opts)?.map_err(|tried_sh| {
                BaselineError::SolverNotInstalled {
                    tried: format!("{tried_py}; {tried_sh}"),
                }
            }),
        },
    }
}

fn with_suffix(p: &Path, suffix: &str) -> PathBuf {
    let mut s = p.as_os_str().to_owned();
    s.push(suffix);
    PathBuf::from(s)
}

/// Starts `cmd` with its output going to `log`; `Ok(None)` if the program does not exist.
fn spawn(mut cmd: Command, log: &Path) -> Result<Option<Child>, BaselineError> {
    let out = File::create(log).map_err(|e| BaselineError::io(log, e))?;
    let err = out.try_clone().map_err(|e| BaselineError::io(log, e))?;
    match cmd.stdin(Stdio::null()).stdout(out).stderr(err).spawn() {
        Ok(c) => Ok(Some(c)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(BaselineError::SolverFailed {
            solver: format!("{cmd:?}"),
            message: e.to_string(),
        }),
    }
}

/// Waits for the child, killing it when it overruns its time limit by far (reading and
/// presolving a large file are not covered by SCIP's own limit in every version).
fn wait(
    mut child: Child,
    opts: &SolverOptions,
    solver: &str,
) -> Result<std::process::ExitStatus, BaselineError> {
    let deadline = Duration::from_secs_f64(opts.time_limit_s.max(0.0) * 1.5 + 120.0);
    let start = Instant::now();
    loop {
        match child.try_wait() {
            Ok(Some(status)) => return Ok(status),
            Ok(None) if start.elapsed() > deadline => {
                let _ = child.kill();
                let _ = child.wait();
                return Err(BaselineError::SolverFailed {
                    solver: solver.into(),
                    message: format!(
                        "still running {:.0} s after start; killed",
                        deadline.as_secs_f64()
                    ),
                });
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(20)),
            Err(e) => {
                return Err(BaselineError::SolverFailed {
                    solver: solver.into(),
                    message: e.to_string(),
                })
            }
        }
    }
}

/// The `ERROR` lines of a log (or its last lines), for a message a user can act on.
fn log_errors(log: &Path) -> String {
    let text = fs::read_to_string(log).unwrap_or_default();
    let errors: Vec<&str> = text
        .lines()
        .filter(|l| l.contains("ERROR") || l.contains("rror:"))
        .take(5)
        .collect();
    let lines: Vec<&str> = if errors.is_empty() {
        text.lines()
            .rev()
            .take(5)
            .collect::<Vec<_>>()
            .into_iter()
            .rev()
            .collect()
    } else {
        errors
    };
    format!("{} (log: {})", lines.join(" | ").trim(), log.display())
}

/// A parameter value as pyscipopt's `setParam` wants it: a number or boolean when it
/// reads as one, else the string.
fn param_value(v: &str) -> serde_json::Value {
    match v {
        "true" | "TRUE" => serde_json::Value::Bool(true),
        "false" | "FALSE" => serde_json::Value::Bool(false),
        _ => v
            .parse::<i64>()
            .map(serde_json::Value::from)
            .or_else(|_| v.parse::<f64>().map(serde_json::Value::from))
            .unwrap_or_else(|_| serde_json::Value::from(v)),
    }
}

#[derive(serde::Deserialize)]
struct RunnerResult {
    error: Option<String>,
    message: Option<String>,
    solver: Option<String>,
    status: Option<String>,
    n_solutions: Option<u64>,
    solve_time_s: Option<f64>,
    objective: Option<f64>,
    dual_bound: Option<f64>,
    gap: Option<f64>,
}

/// `Ok(Err(tried))` when pyscipopt is not available (so Auto can try the shell).
fn run_pyscipopt(
    problem: &Path,
    opts: &SolverOptions,
) -> Result<Result<SolverRun, String>, BaselineError> {
    let (sol, sol_tmp) = (
        with_suffix(problem, ".sol"),
        with_suffix(problem, ".sol.tmp"),
    );
    let (result, log) = (
        with_suffix(problem, ".result.json"),
        with_suffix(problem, ".log"),
    );
    let _ = fs::remove_file(&result);
    let mut cmd = Command::new(&opts.python);
    cmd.arg("-c")
        .arg(RUNNER)
        .arg(problem)
        .arg(&sol_tmp)
        .arg(&result)
        .arg(opts.time_limit_s.to_string());
    let params: serde_json::Map<String, serde_json::Value> = opts
        .params
        .iter()
        .map(|(k, v)| (k.clone(), param_value(v)))
        .collect();
    cmd.arg(serde_json::Value::Object(params).to_string());
    let start = Instant::now();
    let Some(child) = spawn(cmd, &log)? else {
        return Ok(Err(format!("`{}` (not found)", opts.python)));
    };
    let solver = format!("SCIP via pyscipopt ({})", opts.python);
    let status = wait(child, opts, &solver)?;
    let wall_time_s = start.elapsed().as_secs_f64();
    // A solver that crashes (SCIP's bundled libraries can abort on heap corruption)
    // leaves no result: say how it ended and what its log says last.
    let text = fs::read_to_string(&result).map_err(|_| BaselineError::SolverFailed {
        solver: solver.clone(),
        message: format!(
            "the runner ended ({status}) without a result: {}",
            log_errors(&log)
        ),
    })?;
    let _ = fs::remove_file(&result);
    let r: RunnerResult = serde_json::from_str(&text).map_err(|e| BaselineError::SolverFailed {
        solver: solver.clone(),
        message: format!("unreadable runner result: {e}"),
    })?;
    let solver = r.solver.unwrap_or(solver);
    match r.error.as_deref() {
        Some("import") => {
            let m = r.message.unwrap_or_default();
            return Ok(Err(format!(
                "`{} -c 'import pyscipopt'` ({m})",
                opts.python
            )));
        }
        Some("read") => {
            let (m, p, log) = (
                r.message.unwrap_or_default(),
                problem.display(),
                log_errors(&log),
            );
            let message = format!("{m} reading {p}: {log}");
            return Err(BaselineError::SolverFailed { solver, message });
        }
        Some(_) => {
            let message = r.message.unwrap_or_default();
            return Err(BaselineError::SolverFailed { solver, message });
        }
        None => {}
    }
    let has_solution = r.n_solutions.unwrap_or(0) > 0 && sol_tmp.is_file();
    let solution_path = if has_solution {
        fs::rename(&sol_tmp, &sol).map_err(|e| BaselineError::io(&sol, e))?;
        Some(sol)
    } else {
        let _ = fs::remove_file(&sol);
        None
    };
    Ok(Ok(SolverRun {
        solver,
        status: SolveStatus::parse(r.status.as_deref().unwrap_or("unknown")),
        objective: r.objective.filter(|_| has_solution),
        dual_bound: r.dual_bound,
        gap: r.gap,
        solve_time_s: r.solve_time_s.unwrap_or(wall_time_s),
        wall_time_s,
        solution_path,
        log_path: log,
    }))
}

mod shell;
use shell::run_shell;

#[cfg(test)]
mod tests;
