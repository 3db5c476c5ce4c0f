//! `rl2 baseline`: export the DistFlow MISOCP of a day (LP, MPS, sidecar JSON), and with
//! `--solve` solve it (in-process with Clarabel by default, or with SCIP from the files),
//! and re-evaluate the schedule with rl2's AC power flow. A solver that stops without a proven optimum (infeasible, time limit) is
//! reported with its status and ends with a non-zero exit.

use std::path::PathBuf;
use std::sync::Arc;

use super::CliError;
use crate::baseline::{run_day, Outcome, ProblemFormat, RunOptions, SolverChoice, SolverOptions};
use crate::env::Scenario;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario directory (holding scenario.json), e.g. cases/ieee33.
    #[arg(long)]
    pub case: PathBuf,
    /// Day, YYYY-MM-DD (default: the scenario's test day).
    #[arg(long)]
    pub day: Option<String>,
    /// Directory for the model files, the solution and the result.
    #[arg(long)]
    pub out: PathBuf,
    /// Solve with SCIP (pyscipopt, or a `scip` shell on the PATH), import and re-evaluate.
    #[arg(long)]
    pub solve: bool,
    /// Solver time limit, seconds.
    #[arg(long, default_value_t = 600.0)]
    pub time_limit: f64,
    /// Which exported file the solver reads.
    #[arg(long, value_enum, default_value = "lp")]
    pub format: ProblemFormat,
    /// `clarabel` (in-process, under a second a day: the continuous relaxation, checked
    /// to be the MISOCP's optimum and reported as not exact where it is not), or the
    /// exact MISOCP through the solver files: `auto` (pyscipopt, else a `scip` shell),
    /// `pyscipopt`, or a path to a SCIP shell (minutes a day).
    #[arg(long, default_value = "clarabel")]
    pub solver: String,
    /// A SCIP parameter, NAME=VALUE (repeatable), set after rl2's defaults (which turn
    /// OBBT and the feasibility pump off: `propagating/obbt/freq=-1`,
    /// `heuristics/feaspump/freq=-1`).
    #[arg(long = "scip-param", value_name = "NAME=VALUE")]
    pub scip_params: Vec<String>,
    /// Also write the model in CBF (for MOSEK; SCIP cannot read CBF).
    #[arg(long)]
    pub cbf: bool,
    /// Print the outcome as one JSON object.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: &Args) -> Result<(), CliError> {
    if !(args.time_limit > 0.0 && args.time_limit.is_finite()) {
        return Err(CliError::Usage(format!(
            "--time-limit {} must be a positive number of seconds",
            args.time_limit
        )));
    }
    let scenario = Arc::new(Scenario::load(&args.case)?);
    let day = match &args.day {
        Some(d) => scenario.day(d)?,
        None => scenario.test_day(),
    };
    let choice = match args.solver.as_str() {
        "clarabel" => SolverChoice::Clarabel,
        "auto" => SolverChoice::Auto,
        "pyscipopt" => SolverChoice::PySciOpt,
        path => SolverChoice::Shell(PathBuf::from(path)),
    };
    let opts = RunOptions {
        solve: args.solve,
        format: args.format,
        solver: SolverOptions {
            time_limit_s: args.time_limit,
            choice,
            ..SolverOptions::default()
        },
        cbf: args.cbf,
    };
    let out = run_day(scenario, day, &args.out, &opts)?;
    if args.json {
        println!("{}", out.summary_json());
    } else {
        print_report(&out);
    }
    match &out.solver {
        Some(run) if !out.is_optimal() => Err(CliError::Verdict(format!(
            "{} stopped with status `{}`{}: no proven optimum",
            run.solver,
            run.status,
            if run.solution_path.is_some() {
                " (a feasible schedule was found and evaluated)"
            } else {
                " and no solution"
            }
        ))),
        _ => Ok(()),
    }
}

fn print_report(o: &Outcome) {
    println!("MISOCP baseline {} {}", o.case, o.day);
    println!(
        "  model: {} variables ({} binary), {} linear rows, {} cones",
        o.n_variables, o.n_binaries, o.n_linear_rows, o.n_quadratic_rows
    );
    println!(
        "  files: {}, {}, {}",
        o.files.lp.display(),
        o.files.mps.display(),
        o.files.sidecar.display()
    );
    if let Some(cbf) = &o.cbf {
        println!("         {}", cbf.display());
    }
    let Some(run) = &o.solver else {
        println!("  not solved (add --solve)");
        return;
    };
    println!(
        "  solver: {} — status {} in {:.1} s ({:.1} s wall)",
        run.solver, run.status, run.solve_time_s, run.wall_time_s
    );
    match run.objective {
        Some(obj) if run.is_optimal() => println!("  objective (optimum): {obj:.4} k"),
        Some(obj) => {
            println!("  objective of the best solution found (NOT a proven optimum): {obj:.4} k")
        }
        None => println!("  no solution"),
    }
    if let Some(x) = &o.exactness {
        match &x.finding {
            None => println!(
                "  relaxation exact: charge/discharge overlap ≤ {:.1e} MW, buy/sell ≤ {:.1e} MW, fictitious cone loss ≤ {:.1e} MW",
                x.max_bess_overlap_mw, x.max_exchange_overlap_mw, x.max_fictitious_loss_mw
            ),
            Some(f) => println!(
                "  relaxation NOT exact: {f}\n  the figure is a lower bound; the exact MISOCP: --solver auto (SCIP)"
            ),
        }
    }
    if let (Some(s), Some(e)) = (&o.schedule, &o.evaluation) {
        let m = &e.metrics;
        println!(
            "  AC re-evaluation: cost {:.4} k, VVR {:.4}, BVR {:.4}",
            e.ac_cost_k, m.vvr_mean, m.bvr_mean
        );
        println!(
            "    violations: voltage {}, branch {}; V in [{:.4}, {:.4}] pu",
            m.voltage_violations, m.branch_violations, m.min_vm_pu, m.max_vm_pu
        );
        let g = &s.cone_gap;
        println!(
            "    largest cone gap l·v − P² − Q²: {:.3e} MVA² (relative {:.2e}) on branch {}-{} at step {}",
            g.max_gap, g.relative, g.branch.0, g.branch.1, g.step
        );
        println!(
            "    |V_AC − V_DistFlow| ≤ {:.2e} pu, |P0_AC − P0| ≤ {:.2e} MW, clipping by the env ≤ {:.2e}",
            e.max_vm_diff_pu, e.max_p0_diff_mw, e.max_clip
        );
    }
    println!("  result: {}", o.result_path.display());
}
