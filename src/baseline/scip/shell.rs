//! The SCIP shell as a solver: `scip -c "set ..." -c "read FILE" -c optimize
//! -c "write solution FILE" -c quit`. The shell exits 0 even when reading fails or the
//! problem is infeasible, so the outcome is read from the solution file's status line.

use std::fs;
use std::path::Path;
use std::process::Command;
use std::time::Instant;

use super::super::solution::read_solution;
use super::super::BaselineError;
use super::{log_errors, spawn, wait, with_suffix, SolveStatus, SolverOptions, SolverRun};

/// `Ok(Err(tried))` when the executable does not exist.
pub(super) fn run_shell(
    problem: &Path,
    exe: &Path,
    opts: &SolverOptions,
) -> Result<Result<SolverRun, String>, BaselineError> {
    let (sol, sol_tmp, log) = (
        with_suffix(problem, ".sol"),
        with_suffix(problem, ".sol.tmp"),
        with_suffix(problem, ".log"),
    );
    let _ = fs::remove_file(&sol_tmp);
    let mut cmd = Command::new(exe);
    let quoted = |p: &Path| format!("\"{}\"", p.display());
    cmd.arg("-c")
        .arg(format!("set limits time {}", opts.time_limit_s));
    for (name, value) in &opts.params {
        // The shell's `set` takes the parameter path with spaces (`set limits time 60`);
        // a string value (a file name) is quoted.
        let value = match super::param_value(value) {
            serde_json::Value::String(s) => format!("\"{s}\""),
            _ => value.clone(),
        };
        cmd.arg("-c")
            .arg(format!("set {} {value}", name.replace('/', " ")));
    }
    cmd.arg("-c").arg(format!("read {}", quoted(problem)));
    cmd.arg("-c").arg("optimize");
    cmd.arg("-c")
        .arg(format!("write solution {}", quoted(&sol_tmp)));
    cmd.arg("-c").arg("quit");
    let start = Instant::now();
    let Some(child) = spawn(cmd, &log)? else {
        return Ok(Err(format!("`{}` on the PATH (not found)", exe.display())));
    };
    let solver = format!("SCIP shell ({})", exe.display());
    let _ = wait(child, opts, &solver)?;
    let wall_time_s = start.elapsed().as_secs_f64();
    // The shell exits 0 whatever happened: no solution file means it never got that far.
    let text = fs::read_to_string(&sol_tmp).map_err(|_| BaselineError::SolverFailed {
        solver: solver.clone(),
        message: format!("no solution file was written: {}", log_errors(&log)),
    })?;
    let status_line = text.lines().next().unwrap_or_default();
    let Some(status) = status_line.strip_prefix("solution status:") else {
        return Err(BaselineError::SolverFailed {
            solver,
            message: format!(
                "the solution file starts with `{status_line}`, not `solution status:`"
            ),
        });
    };
    let status = SolveStatus::parse(status);
    let (objective, solution_path) = match read_solution(&text, &sol.display().to_string()) {
        Ok(s) => {
            fs::rename(&sol_tmp, &sol).map_err(|e| BaselineError::io(&sol, e))?;
            (s.objective, Some(sol))
        }
        Err(BaselineError::NoSolution { .. }) => {
            let _ = fs::remove_file(&sol_tmp);
            (None, None)
        }
        Err(e) => return Err(e),
    };
    Ok(Ok(SolverRun {
        solver,
        status,
        objective,
        dual_bound: None,
        gap: None,
        solve_time_s: wall_time_s,
        wall_time_s,
        solution_path,
        log_path: log,
    }))
}
