//! The in-process solve: a [`Problem`] with its binaries relaxed to [0, 1], handed to
//! Clarabel (interior point, pure Rust) as
//!
//! ```text
//! min qᵀx   s.t.  A x + s = b,  s ∈ {0}ᵐ¹ × ℝ₊ᵐ² × SOC × … × SOC
//! ```
//!
//! Equalities and fixed variables go to the zero cone, inequalities and finite bounds to
//! the non-negative orthant, and every quadratic row to one second-order cone:
//! `Σ c_k x_k² ≤ S²` (capacity, inverter circle) as `‖(√c_k x_k)‖ ≤ S`, and
//! `Σ c_k x_k² ≤ h x_i x_j` (the DistFlow cone `P² + Q² ≤ l·v`) as the rotated cone
//! `‖(2√c_k x_k, h x_i − x_j)‖ ≤ h x_i + x_j`; a sum of squares beside linear terms,
//! `Σ c_k x_k² ≤ u` with `u = b − a·x` (a soft capacity), as `‖(2√c_k x_k, u − 1)‖ ≤ u + 1`.
//! A quadratic row of any other shape is
//! refused by name ([`BaselineError::NotConic`]) rather than solved wrongly.
//!
//! Relaxing the binaries is what makes this a convex program; whether the relaxed
//! optimum is the MISOCP's is checked on the solution afterwards ([`super::exactness`]).

use std::time::Instant;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use serde::Serialize;

use super::model::{Problem, QuadRow, Sense, VarId};
use super::BaselineError;

/// The solver's identification in result files.
pub const CLARABEL: &str = "Clarabel 0.11 (in-process, binaries relaxed)";

/// What one in-process solve gave.
#[derive(Clone, Debug, Serialize)]
pub struct ConicRun {
    /// Clarabel's status, as it names it (`Solved`, `AlmostSolved`, `PrimalInfeasible`, …).
    pub status: String,
    /// Solved to Clarabel's full accuracy.
    pub solved: bool,
    /// Σ c_k x_k at the solution, k.
    pub objective_k: f64,
    pub iterations: u32,
    /// Time in Clarabel's setup and solve.
    pub solve_time_s: f64,
    /// Time to convert the problem and solve, s.
    pub wall_time_s: f64,
    /// The primal solution, aligned with `problem.vars()`.
    #[serde(skip)]
    pub x: Vec<f64>,
}

/// Sparse rows of `A x + s = b` in one cone block, before assembly.
#[derive(Default)]
struct Block {
    /// (row within the block, variable, coefficient).
    entries: Vec<(usize, usize, f64)>,
    b: Vec<f64>,
}

impl Block {
    fn push_row(&mut self, terms: impl IntoIterator<Item = (VarId, f64)>, b: f64) {
        let r = self.b.len();
        self.entries
            .extend(terms.into_iter().map(|(k, a)| (r, k.0, a)));
        self.b.push(b);
    }
}

/// How hard Clarabel works on each Newton step (everything else at its defaults).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConicEffort {
    /// Rounds of iterative refinement of every KKT solve, at most (Clarabel's default:
    /// 10, to a 1e-13 residual; 0: none). The refinement's solves and KKT products are
    /// about 40 % of an MPC solve's profile; one round gives the same MPC days as ten
    /// (four days of each IEEE feeder to 1e-7 k, 168 ieee33 days to 1e-5 k on the mean)
    /// at 0.7–0.85 × the solve time, where none at all made ieee69's days 0.01–0.03 k
    /// dearer (results/study, `demo17`).
    pub kkt_refinement_rounds: u32,
}

/// Clarabel's own number of refinement rounds.
pub const CLARABEL_REFINEMENT_ROUNDS: u32 = 10;

impl Default for ConicEffort {
    fn default() -> Self {
        ConicEffort {
            kkt_refinement_rounds: CLARABEL_REFINEMENT_ROUNDS,
        }
    }
}

/// Solves the continuous relaxation of `problem` (binaries in [0, 1]) at Clarabel's
/// default settings.
pub fn solve_relaxed(problem: &Problem) -> Result<ConicRun, BaselineError> {
    solve_relaxed_with(problem, ConicEffort::default())
}

/// As [`solve_relaxed`], with Clarabel's effort per step as `effort` says.
pub fn solve_relaxed_with(
    problem: &Problem,
    effort: ConicEffort,
) -> Result<ConicRun, BaselineError> {
    let start = Instant::now();
    let n = problem.vars().len();
    let mut zero = Block::default();
    let mut nonneg = Block::default();
    for (k, v) in problem.vars().iter().enumerate() {
        let id = VarId(k);
        if v.lb == v.ub {
            zero.push_row([(id, 1.0)], v.lb);
            continue;
        }
        // Fewer rows, a smaller KKT system: about a fifth less time per iteration.
        if problem.bounds_implied(id) {
            continue;
        }
        if v.lb.is_finite() {
            nonneg.push_row([(id, -1.0)], -v.lb); // x ≥ lb
        }
        if v.ub.is_finite() {
            nonneg.push_row([(id, 1.0)], v.ub); // x ≤ ub
        }
    }
    for r in problem.rows() {
        let terms = r.terms.iter().copied();
        match r.sense {
            Sense::Eq => zero.push_row(terms, r.rhs),
            Sense::Le => nonneg.push_row(terms, r.rhs),
            Sense::Ge => nonneg.push_row(terms.map(|(k, a)| (k, -a)), -r.rhs),
        }
    }
    let mut socs: Vec<Block> = Vec::with_capacity(problem.quad_rows().len());
    for q in problem.quad_rows() {
        socs.push(cone_of(problem, q)?);
    }

    let mut rows = Vec::new();
    let mut cols = Vec::new();
    let mut vals = Vec::new();
    let mut b = Vec::new();
    let mut cones = vec![
        SupportedConeT::ZeroConeT(zero.b.len()),
        SupportedConeT::NonnegativeConeT(nonneg.b.len()),
    ];
    for (blk, cone) in [(&zero, None), (&nonneg, None)]
        .into_iter()
        .chain(socs.iter().map(|s| (s, Some(s.b.len()))))
    {
        let offset = b.len();
        for &(r, k, a) in &blk.entries {
            rows.push(offset + r);
            cols.push(k);
            vals.push(a);
        }
        b.extend_from_slice(&blk.b);
        if let Some(dim) = cone {
            cones.push(SupportedConeT::SecondOrderConeT(dim));
        }
    }
    cones.retain(|c| {
        !matches!(
            c,
            SupportedConeT::ZeroConeT(0) | SupportedConeT::NonnegativeConeT(0)
        )
    });
    let a = CscMatrix::new_from_triplets(b.len(), n, rows, cols, vals);
    let p = CscMatrix::zeros((n, n));
    let q: Vec<f64> = problem.vars().iter().map(|v| v.obj).collect();
    // Clarabel's default tolerances (1e-8) and its own LDLᵀ: looser tolerances saved two
    // of 26 iterations on ieee33's day, faer's supernodal LDLᵀ (feature faer-sparse, a
    // second faer in the tree) was no faster on these banded systems.
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .iterative_refinement_max_iter(effort.kkt_refinement_rounds)
        .build()
        .map_err(|e| BaselineError::SolverFailed {
            solver: CLARABEL.into(),
            message: format!("settings: {e:?}"),
        })?;
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).map_err(|e| {
        BaselineError::SolverFailed {
            solver: CLARABEL.into(),
            message: format!("{e}"),
        }
    })?;
    solver.solve();
    let sol = &solver.solution;
    Ok(ConicRun {
        status: format!("{:?}", sol.status),
        solved: sol.status == SolverStatus::Solved,
        objective_k: problem.objective_value(&sol.x),
        iterations: sol.iterations,
        solve_time_s: sol.solve_time,
        wall_time_s: start.elapsed().as_secs_f64(),
        x: sol.x.clone(),
    })
}

/// The second-order cone of one quadratic row (see the module doc for the two shapes).
fn cone_of(problem: &Problem, q: &QuadRow) -> Result<Block, BaselineError> {
    let refuse = |why: &str| BaselineError::NotConic {
        row: q.name.clone(),
        why: why.to_string(),
    };
    let mut squares: Vec<(VarId, f64)> = Vec::new();
    let mut bilinear: Option<(VarId, VarId, f64)> = None;
    for &(i, j, c) in &q.quad {
        if i == j {
            if c <= 0.0 {
                return Err(refuse("a square with a non-positive coefficient"));
            }
            match squares.iter_mut().find(|(k, _)| *k == i) {
                Some(s) => s.1 += c,
                None => squares.push((i, c)),
            }
        } else if c < 0.0 && bilinear.is_none() {
            bilinear = Some((i, j, -c));
        } else {
            return Err(refuse(
                "more than one product of two variables, or one with a positive coefficient",
            ));
        }
    }
    let mut blk = Block::default();
    match bilinear {
        None if q.linear.is_empty() => {
            if q.rhs < 0.0 {
                return Err(refuse("a sum of squares below a negative bound"));
            }
            blk.push_row([], q.rhs.sqrt());
            for &(k, c) in &squares {
                blk.push_row([(k, -c.sqrt())], 0.0);
            }
        }
        None => {
            // Σ c x² ≤ u·1 with u = rhs − a·x: ‖(2√c x, u − 1)‖ ≤ u + 1.
            let lin = q.linear.iter().copied();
            blk.push_row(lin.clone(), q.rhs + 1.0);
            blk.push_row(lin, q.rhs - 1.0);
            for &(k, c) in &squares {
                blk.push_row([(k, -2.0 * c.sqrt())], 0.0);
            }
        }
        Some((i, j, h)) => {
            if !q.linear.is_empty() || q.rhs != 0.0 {
                return Err(refuse(
                    "a product of variables beside linear terms or a bound",
                ));
            }
            for v in [i, j] {
                if problem.var(v).lb < 0.0 {
                    return Err(refuse("a product of variables that may be negative"));
                }
            }
            blk.push_row([(i, -h), (j, -1.0)], 0.0); // h x_i + x_j
            blk.push_row([(i, -h), (j, 1.0)], 0.0); // h x_i − x_j
            for &(k, c) in &squares {
                blk.push_row([(k, -2.0 * c.sqrt())], 0.0);
            }
        }
    }
    Ok(blk)
}

#[cfg(test)]
mod tests {
    use super::super::model::{VarInfo, VarType};
    use super::*;

    fn var(pb: &mut Problem, name: &str, lb: f64, ub: f64, obj: f64) -> VarId {
        pb.add_var(
            name.into(),
            lb,
            ub,
            VarType::Continuous,
            obj,
            VarInfo::default(),
        )
        .unwrap()
    }

    /// min l on p² ≤ l·v with p = 3, v = 2 (fixed): l = 4.5.
    fn rotated_cone() -> Problem {
        let mut pb = Problem::new("rot");
        let p = var(&mut pb, "p", 3.0, 3.0, 0.0);
        let l = var(&mut pb, "l", 0.0, 100.0, 1.0);
        let v = var(&mut pb, "v", 0.0, 10.0, 0.0);
        pb.add_row("v_is_2".into(), vec![(v, 1.0)], Sense::Eq, 2.0);
        pb.add_quad_row("cone".into(), vec![], vec![(p, p, 1.0), (l, v, -1.0)], 0.0);
        pb
    }

    #[test]
    fn a_disc_and_a_rotated_cone_reach_their_analytic_optima() {
        // min −x − y on x² + y² ≤ 2: x = y = 1, objective −2.
        let mut pb = Problem::new("disc");
        let x = var(&mut pb, "x", -5.0, 5.0, -1.0);
        let y = var(&mut pb, "y", -5.0, 5.0, -1.0);
        pb.add_quad_row("c".into(), vec![], vec![(x, x, 1.0), (y, y, 1.0)], 2.0);
        let run = solve_relaxed(&pb).unwrap();
        assert!(run.solved, "{}", run.status);
        assert!((run.objective_k + 2.0).abs() < 1e-6, "{}", run.objective_k);
        assert!((run.x[0] - 1.0).abs() < 1e-5 && (run.x[1] - 1.0).abs() < 1e-5);

        let run = solve_relaxed(&rotated_cone()).unwrap();
        assert!(run.solved, "{}", run.status);
        assert!((run.x[1] - 4.5).abs() < 1e-5, "{:?}", run.x);
    }

    #[test]
    fn with_one_refinement_round_the_cones_reach_the_same_optima() {
        let quick = ConicEffort {
            kkt_refinement_rounds: 1,
        };
        let run = solve_relaxed_with(&rotated_cone(), quick).unwrap();
        assert!(run.solved, "{}", run.status);
        assert!((run.x[1] - 4.5).abs() < 1e-5, "{:?}", run.x);
        let mut inf = Problem::new("inf");
        let x = var(&mut inf, "x", 0.0, 1.0, 1.0);
        inf.add_row("big".into(), vec![(x, 1.0)], Sense::Ge, 2.0);
        let run = solve_relaxed_with(&inf, quick).unwrap();
        assert!(run.status.contains("Infeasible"), "{}", run.status);
    }

    #[test]
    fn infeasible_rows_are_reported_not_solved() {
        let mut pb = Problem::new("inf");
        let x = var(&mut pb, "x", 0.0, 1.0, 1.0);
        pb.add_row("big".into(), vec![(x, 1.0)], Sense::Ge, 2.0);
        let run = solve_relaxed(&pb).unwrap();
        assert!(!run.solved);
        assert!(run.status.contains("Infeasible"), "{}", run.status);
    }

    #[test]
    fn a_concave_row_is_refused_by_name() {
        let mut pb = Problem::new("bad");
        let x = var(&mut pb, "x", 0.0, 1.0, 1.0);
        pb.add_quad_row("not_a_cone".into(), vec![], vec![(x, x, -1.0)], 1.0);
        let err = solve_relaxed(&pb).unwrap_err().to_string();
        assert!(err.contains("not_a_cone"), "{err}");
    }
}
