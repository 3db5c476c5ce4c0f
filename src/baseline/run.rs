//! One call for the whole baseline of a day: build the model, export it (LP, MPS,
//! sidecar, optionally CBF), solve it with SCIP, import the solution, re-evaluate it with
//! the AC power flow, and write `<stem>.result.json` beside the model. `rl2 baseline`
//! and the paper's `reproduce` both call [`run_day`].

use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde_json::{json, Value};

use crate::env::{Day, Scenario};

use super::conic::{solve_relaxed_with, ConicEffort, ConicRun, CLARABEL};
use super::evaluate::{evaluate, Evaluation};
use super::exactness::{self, Exactness};
use super::export::{write_atomic, ExportedFiles};
use super::schedule::{schedule, schedule_of_relaxed, Schedule};
use super::scip::{solve, SolveStatus, SolverChoice, SolverOptions, SolverRun};
use super::solution::read_solution;
use super::{build, BaselineError, MisocpModel};

/// Which exported file the solver reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ProblemFormat {
    Lp,
    Mps,
}

#[derive(Clone, Debug)]
pub struct RunOptions {
    pub solve: bool,
    pub format: ProblemFormat,
    pub solver: SolverOptions,
    /// Also write `<stem>.cbf` (for MOSEK; SCIP cannot read it).
    pub cbf: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            solve: true,
            format: ProblemFormat::Lp,
            solver: SolverOptions::default(),
            cbf: false,
        }
    }
}

/// What [`run_day`] did; `solver` is `None` without `solve`, `schedule`/`evaluation` are
/// `None` when the solver found no solution.
#[derive(Clone, Debug)]
pub struct Outcome {
    pub case: String,
    pub day: String,
    pub files: ExportedFiles,
    pub cbf: Option<PathBuf>,
    pub result_path: PathBuf,
    pub n_variables: usize,
    pub n_binaries: usize,
    pub n_linear_rows: usize,
    pub n_quadratic_rows: usize,
    pub solver: Option<SolverRun>,
    /// The exactness check of an in-process (relaxed) solve; `None` for SCIP.
    pub exactness: Option<Exactness>,
    pub schedule: Option<Schedule>,
    pub evaluation: Option<Evaluation>,
}

/// The in-process solve of a model: the relaxed optimum, its schedule and whether it is
/// the MISOCP's.
#[derive(Clone, Debug)]
pub struct InProcess {
    pub run: ConicRun,
    /// `None` when Clarabel found no solution (infeasible, numerical trouble).
    pub schedule: Option<Schedule>,
    pub exactness: Option<Exactness>,
}

fn file_name(p: &Path) -> String {
    p.file_name().map_or_else(
        || p.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// Solves the continuous relaxation of `model` with Clarabel and checks it.
pub fn solve_in_process(model: &MisocpModel) -> Result<InProcess, BaselineError> {
    solve_in_process_with(model, ConicEffort::default())
}

/// As [`solve_in_process`], with Clarabel's effort per step as `effort` says.
pub fn solve_in_process_with(
    model: &MisocpModel,
    effort: ConicEffort,
) -> Result<InProcess, BaselineError> {
    let run = solve_relaxed_with(&model.problem, effort)?;
    let usable = run.solved || run.status == "AlmostSolved";
    if !usable {
        return Ok(InProcess {
            run,
            schedule: None,
            exactness: None,
        });
    }
    let sched = schedule_of_relaxed(model, &run.x, CLARABEL)?;
    let exact = exactness::check(model, &run.x);
    Ok(InProcess {
        run,
        schedule: Some(sched),
        exactness: Some(exact),
    })
}

/// Writes `x` as a Gurobi-style solution file (every variable, `name value`), which
/// [`read_solution`] reads back: the in-process optimum can be re-imported like SCIP's.
fn write_values(path: &Path, model: &MisocpModel, x: &[f64]) -> Result<(), BaselineError> {
    let mut text = format!(
        "# Solution of {} by {CLARABEL}\n# Objective value = {:.15e}\n",
        model.problem.name,
        model.problem.objective_value(x)
    );
    for (v, value) in model.problem.vars().iter().zip(x) {
        text.push_str(&format!("{} {value:.15e}\n", v.name));
    }
    write_atomic(path, |w| w.write_all(text.as_bytes()))
}

impl Outcome {
    /// Solved to proven optimality, imported and re-evaluated.
    pub fn is_optimal(&self) -> bool {
        self.solver.as_ref().is_some_and(SolverRun::is_optimal) && self.evaluation.is_some()
    }

    /// The one-object summary `rl2 baseline --json` prints.
    pub fn summary_json(&self) -> Value {
        let run = self.solver.as_ref();
        let ev = self.evaluation.as_ref();
        let sc = self.schedule.as_ref();
        let objective = run.and_then(|r| r.objective);
        let rel = match (objective, ev) {
            (Some(o), Some(e)) => Some((e.ac_cost_k - o) / o.abs().max(1e-12)),
            _ => None,
        };
        json!({
            "case": self.case,
            "day": self.day,
            "solver": run.map(|r| r.solver.clone()),
            "status": run.map_or("not solved".to_string(), |r| r.status.to_string()),
            "optimal": self.is_optimal(),
            "relaxation_exact": self.exactness.as_ref().map(|e| e.exact),
            "relaxation": self.exactness,
            "objective_k": objective,
            "dual_bound_k": run.and_then(|r| r.dual_bound),
            "gap": run.and_then(|r| r.gap),
            "solve_time_s": run.map(|r| r.solve_time_s),
            "wall_time_s": run.map(|r| r.wall_time_s),
            "ac_cost_k": ev.map(|e| e.ac_cost_k),
            "ac_cost_vs_objective_rel": rel,
            "vvr_mean": ev.map(|e| e.metrics.vvr_mean),
            "bvr_mean": ev.map(|e| e.metrics.bvr_mean),
            "voltage_violations": ev.map(|e| e.metrics.voltage_violations),
            "branch_violations": ev.map(|e| e.metrics.branch_violations),
            "pf_failures": ev.map(|e| e.metrics.pf_failures),
            "min_vm_pu": ev.map(|e| e.metrics.min_vm_pu),
            "max_vm_pu": ev.map(|e| e.metrics.max_vm_pu),
            "max_cone_gap": sc.map(|s| s.cone_gap.max_gap),
            "max_cone_gap_rel": sc.map(|s| s.cone_gap.relative),
            "max_cone_gap_branch": sc.map(|s| format!("{}-{}", s.cone_gap.branch.0, s.cone_gap.branch.1)),
            "max_cone_gap_step": sc.map(|s| s.cone_gap.step),
            "max_row_violation": sc.map(|s| s.max_row_violation),
            "max_vm_diff_pu": ev.map(|e| e.max_vm_diff_pu),
            "max_p0_diff_mw": ev.map(|e| e.max_p0_diff_mw),
            "max_clip": ev.map(|e| e.max_clip),
            "n_variables": self.n_variables,
            "n_binaries": self.n_binaries,
            "n_linear_rows": self.n_linear_rows,
            "n_quadratic_rows": self.n_quadratic_rows,
            // File names only: they sit beside the result, wherever it is moved.
            "files": {
                "lp": file_name(&self.files.lp),
                "mps": file_name(&self.files.mps),
                "sidecar": file_name(&self.files.sidecar),
                "cbf": self.cbf.as_deref().map(file_name),
                "solution": run.and_then(|r| r.solution_path.as_deref().map(file_name)),
                "log": run.map(|r| file_name(&r.log_path)),
                "result": file_name(&self.result_path),
            },
        })
    }
}

/// Builds, exports and (with `opts.solve`) solves, imports and re-evaluates `day`.
pub fn run_day(
    scenario: Arc<Scenario>,
    day: Day,
    out_dir: &Path,
    opts: &RunOptions,
) -> Result<Outcome, BaselineError> {
    let model = build(&scenario, day)?;
    let stem = format!("{}-{day}", scenario.name);
    let files = model.export(out_dir, &stem)?;
    let cbf = if opts.cbf {
        let path = out_dir.join(format!("{stem}.cbf"));
        let mut text = Vec::new();
        model.problem.write_cbf(&mut text)?;
        write_atomic(&path, |w| w.write_all(&text))?;
        Some(path)
    } else {
        None
    };
    let p = &model.problem;
    let mut out = Outcome {
        case: scenario.name.clone(),
        day: day.to_string(),
        result_path: out_dir.join(format!("{stem}.result.json")),
        files,
        cbf,
        n_variables: p.vars().len(),
        n_binaries: p.n_binaries(),
        n_linear_rows: p.rows().len(),
        n_quadratic_rows: p.quad_rows().len(),
        solver: None,
        exactness: None,
        schedule: None,
        evaluation: None,
    };
    if opts.solve && opts.solver.choice == SolverChoice::Clarabel {
        let solved = solve_in_process(&model)?;
        let sol_path = out_dir.join(format!("{stem}.sol"));
        let log_path = out_dir.join(format!("{stem}.log"));
        let exact = solved.exactness.as_ref().is_some_and(|e| e.exact);
        let status = match (&solved.schedule, exact) {
            (Some(_), true) => SolveStatus::Optimal,
            (Some(_), false) => SolveStatus::Other("relaxation not exact".into()),
            (None, _) if solved.run.status.contains("Infeasible") => SolveStatus::Infeasible,
            (None, _) => SolveStatus::Other(solved.run.status.clone()),
        };
        let mut log = format!(
            "{CLARABEL}: status {}, {} iterations, {:.3} s\n",
            solved.run.status, solved.run.iterations, solved.run.solve_time_s
        );
        if let Some(finding) = solved.exactness.as_ref().and_then(|e| e.finding.as_ref()) {
            log.push_str(&format!(
                "the relaxation is not exact: {finding}\nthe exact MISOCP: rl2 baseline --solve --solver auto (SCIP)\n"
            ));
        }
        write_atomic(&log_path, |w| w.write_all(log.as_bytes()))?;
        if let Some(sched) = solved.schedule {
            write_values(&sol_path, &model, &solved.run.x)?;
            out.evaluation = Some(evaluate(Arc::clone(&scenario), day, &sched)?);
            out.schedule = Some(sched);
        }
        out.solver = Some(SolverRun {
            solver: CLARABEL.into(),
            status,
            objective: out.schedule.as_ref().map(|s| s.objective_k),
            // The relaxation's optimum bounds the MISOCP's from below.
            dual_bound: out.schedule.as_ref().map(|_| solved.run.objective_k),
            gap: out.schedule.as_ref().map(|_| 0.0),
            solve_time_s: solved.run.solve_time_s,
            wall_time_s: solved.run.wall_time_s,
            solution_path: out.schedule.as_ref().map(|_| sol_path),
            log_path,
        });
        out.exactness = solved.exactness;
    } else if opts.solve {
        let input = match opts.format {
            ProblemFormat::Lp => &out.files.lp,
            ProblemFormat::Mps => &out.files.mps,
        };
        let run = solve(input, &opts.solver)?;
        if let Some(path) = &run.solution_path {
            let (sched, ev) = import_and_evaluate(&model, Arc::clone(&scenario), day, path)?;
            out.schedule = Some(sched);
            out.evaluation = Some(ev);
        }
        out.solver = Some(run);
    }
    let mut record = out.summary_json();
    record["schedule"] = serde_json::to_value(&out.schedule).unwrap_or(Value::Null);
    record["ac_step_cost_k"] = json!(out.evaluation.as_ref().map(|e| &e.step_cost_k));
    write_atomic(&out.result_path, |w| {
        serde_json::to_writer_pretty(&mut *w, &record).map_err(std::io::Error::other)?;
        writeln!(w)
    })?;
    Ok(out)
}

/// Reads a solution file of `model`, rebuilds the schedule and re-evaluates it.
pub fn import_and_evaluate(
    model: &MisocpModel,
    scenario: Arc<Scenario>,
    day: Day,
    solution: &Path,
) -> Result<(Schedule, Evaluation), BaselineError> {
    let text = std::fs::read_to_string(solution).map_err(|e| BaselineError::io(solution, e))?;
    let sol = read_solution(&text, &solution.display().to_string())?;
    let sched = schedule(model, &sol)?;
    let ev = evaluate(scenario, day, &sched)?;
    Ok((sched, ev))
}
