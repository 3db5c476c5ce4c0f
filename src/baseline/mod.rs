//! The DistFlow MISOCP baseline: the day-ahead optimum the paper compares its
//! agents with ("a theoretically optimal result"), written to standard solver files,
//! solved by an external solver, read back and checked against rl2's own AC power flow.
//!
//! The model ([`distflow`], rows in `rows.rs`): over the T steps of a day, for every
//! branch i→j of the radial feeder (oriented by [`tree`]) squared voltage `v`, squared
//! current `l`, flows `P`, `Q`; the voltage drop `v_j = v_i − 2(rP + xQ) + (r² + x²)l`,
//! the power balance of eqs. (1)–(2) with the losses `r·l`, `x·l`, the cone
//! `P² + Q² ≤ l·v_i` (the relaxation of `P² + Q² = l·v_i`), the voltage band (16) and
//! branch capacity (17); DG limits and ramps (9–11), PV at its available power inside the
//! inverter circle (12), BESS limits and SOC dynamics with a charge/discharge binary
//! (13–15), the exchange split into buy and sell with a binary (8); objective: the
//! operating cost (5)–(7) in k.
//!
//! The pipeline ([`run_day`]): [`build`] (from a [`Scenario`](crate::env::Scenario) and a
//! day) → [`MisocpModel::export`] (LP by [`lp`], MPS by [`mps`], CBF by [`cbf`], sidecar
//! JSON; [`model`] is the solver-neutral problem they share) → [`solve`] ([`scip`]:
//! pyscipopt or a SCIP shell in a child process) → [`read_solution`] ([`solution`]: SCIP
//! library, SCIP shell, Gurobi) → [`schedule()`] (set-points per step, cone gaps, model
//! checks) → [`evaluate()`] (the env's AC power flow, cost, VVR, BVR, violations).

pub mod cbf;
pub mod conic;
pub mod distflow;
mod error;
pub mod evaluate;
pub mod exactness;
pub mod export;
mod far_losses;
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

pub use conic::{
    solve_relaxed, solve_relaxed_with, ConicEffort, ConicRun, CLARABEL_REFINEMENT_ROUNDS,
};
pub use distflow::{build_from_data, build_with, FarBalance, MisocpModel, ModelOptions, StepVars};
pub use error::BaselineError;
pub use evaluate::{evaluate, Evaluation};
pub use exactness::Exactness;
pub use export::{write_atomic, ExportedFiles};
pub use from_env::build;
pub use input::{BessData, BranchData, BusData, DayData, DgData, PvData};
pub use model::{
    check_name, LinearRow, Problem, QuadRow, Sense, VarId, VarInfo, VarType, Variable,
};
pub use run::{
    import_and_evaluate, run_day, solve_in_process, solve_in_process_with, InProcess, Outcome,
    ProblemFormat, RunOptions,
};
pub use schedule::{schedule, schedule_of_relaxed, ConeGap, Schedule, ROW_TOLERANCE};
pub use scip::{
    pyscipopt_available, solve, solve_with_scip, SolveStatus, SolverChoice, SolverOptions,
    SolverRun,
};
pub use solution::{read_solution, SolValue, Solution, SolutionFormat};
pub use tree::{Tree, TreeBranch};
