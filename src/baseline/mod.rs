//! The DistFlow MISOCP baseline (issue 7): the day-ahead optimum the paper compares its
//! agents with, written to standard solver files, solved by an external solver, read
//! back and checked against rl2's own AC power flow.
//!
//! Files: `model` (solver-neutral problem), `lp` and `mps` (writers), `solution`
//! (readers of solver solution files), `scip` (running SCIP).

pub mod cbf;
pub mod distflow;
mod error;
pub mod evaluate;
pub mod export;
mod from_env;
pub mod input;
pub mod lp;
pub mod model;
pub mod mps;
mod rows;
pub mod run;
pub mod schedule;
pub mod scip;
pub mod solution;
pub mod tree;

pub use distflow::{build_from_data, MisocpModel, StepVars};
pub use error::BaselineError;
pub use evaluate::{evaluate, Evaluation};
pub use export::{write_atomic, ExportedFiles};
pub use from_env::build;
pub use input::{BessData, BranchData, BusData, DayData, DgData, PvData};
pub use model::{
    check_name, LinearRow, Problem, QuadRow, Sense, VarId, VarInfo, VarType, Variable,
};
pub use run::{import_and_evaluate, run_day, Outcome, ProblemFormat, RunOptions};
pub use schedule::{schedule, ConeGap, Schedule, ROW_TOLERANCE};
pub use scip::{
    pyscipopt_available, solve, solve_with_scip, SolveStatus, SolverChoice, SolverOptions,
    SolverRun,
};
pub use solution::{read_solution, SolValue, Solution, SolutionFormat};
pub use tree::{Tree, TreeBranch};
