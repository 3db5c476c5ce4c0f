use std::io::Write;
use std::os::unix::fs::PermissionsExt;

use super::*;
use crate::baseline::lp::tests::small;
use crate::baseline::model::Problem;
use crate::baseline::solution::read_solution;

/// The small model's optimum: pf = 0.5 (need), l = pf² + qf² = 0.34, u = 0.
const SMALL_OPT: f64 = 0.5034;

fn have_solver() -> bool {
    match pyscipopt_available("python3") {
        Ok(_) => true,
        Err(why) => {
            eprintln!("note: pyscipopt cannot be imported ({why}); skipping the real-solver test");
            false
        }
    }
}

fn write(dir: &Path, name: &str, p: &Problem, lp: bool) -> PathBuf {
    let path = dir.join(name);
    let mut f = File::create(&path).unwrap();
    if lp {
        p.write_lp(&mut f).unwrap()
    } else {
        p.write_mps(&mut f).unwrap()
    }
    path
}

#[test]
fn pyscipopt_solves_the_small_model_from_lp_and_mps() {
    if !have_solver() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let p = small();
    for (name, lp) in [("s.lp", true), ("s.mps", false)] {
        let path = write(dir.path(), name, &p, lp);
        let run = solve(
            &path,
            &SolverOptions {
                time_limit_s: 30.0,
                choice: SolverChoice::PySciOpt,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(run.status, SolveStatus::Optimal, "{name}");
        assert!(run.solver.starts_with("SCIP 10"), "{}", run.solver);
        assert!(
            (run.objective.unwrap() - SMALL_OPT).abs() < 1e-6,
            "{name}: {:?}",
            run.objective
        );
        let ipopt = fs::read_to_string(dir.path().join(format!("{name}.ipopt.opt"))).unwrap();
        assert_eq!(ipopt, "mumps_pivot_order 0\n");
        let sol_path = run.solution_path.unwrap();
        let text = fs::read_to_string(&sol_path).unwrap();
        let sol = read_solution(&text, "s.sol").unwrap();
        let x = sol.values_for(&p).unwrap();
        let names: Vec<&str> = p.vars().iter().map(|v| v.name.as_str()).collect();
        assert_eq!(names, ["pf", "qf", "l", "v", "u"]);
        let want = [0.5, -0.3, 0.34, 1.0, 0.0];
        for (k, w) in want.iter().enumerate() {
            assert!(
                (x[k] - w).abs() < 1e-6,
                "{name}: {} = {} (want {w})",
                names[k],
                x[k]
            );
        }
        assert!(p.max_violation(&x).0 < 1e-6);
    }
}

#[test]
fn binaries_stay_binary_and_infeasibility_is_a_status() {
    if !have_solver() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    // need: pf - 0.25 u >= 0.5 with pf fixed at 0.6: u must be 0 (a continuous u could be 0.4).
    let mut p = small();
    let u = p.find("u").unwrap();
    let pf = p.find("pf").unwrap();
    p.add_row(
        "push".into(),
        vec![(u, 1.0)],
        crate::baseline::Sense::Ge,
        0.3,
    );
    p.add_row(
        "pfix".into(),
        vec![(pf, 1.0)],
        crate::baseline::Sense::Le,
        0.6,
    );
    for (name, lp) in [("i.lp", true), ("i.mps", false)] {
        let path = write(dir.path(), name, &p, lp);
        let run = solve(
            &path,
            &SolverOptions {
                time_limit_s: 30.0,
                choice: SolverChoice::PySciOpt,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(
            run.status,
            SolveStatus::Infeasible,
            "{name}: a continuous u would be feasible"
        );
        assert!(run.objective.is_none() && run.solution_path.is_none());
    }
}

#[test]
fn a_file_scip_cannot_read_names_the_reader_error() {
    if !have_solver() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.lp");
    fs::write(&path, "Minimize\n obj: x +* y\nEnd\n").unwrap();
    let e = solve_with_scip(&path, 10.0).unwrap_err().to_string();
    assert!(e.contains("Syntax error in line 2"), "{e}");
}

#[test]
fn missing_interpreter_says_how_to_install() {
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), "s.lp", &small(), true);
    let opts = SolverOptions {
        python: "/nonexistent/python3".into(),
        choice: SolverChoice::PySciOpt,
        ..Default::default()
    };
    let e = solve(&path, &opts).unwrap_err().to_string();
    assert!(
        e.contains("pip install pyscipopt") && e.contains("/nonexistent/python3"),
        "{e}"
    );
    let opts = SolverOptions {
        choice: SolverChoice::Shell("/nonexistent/scip".into()),
        ..Default::default()
    };
    let e = solve(&path, &opts).unwrap_err().to_string();
    assert!(
        e.contains("pip install pyscipopt") && e.contains("/nonexistent/scip"),
        "{e}"
    );
}

/// A stand-in `scip` shell that writes `body` wherever `write solution` says.
fn fake_shell(dir: &Path, body: &str) -> PathBuf {
    let exe = dir.join("scip");
    let mut f = File::create(&exe).unwrap();
    writeln!(f, "#!/bin/sh\nfor a in \"$@\"; do case \"$a\" in 'write solution '*) out=${{a#write solution }}; out=${{out#\\\"}}; out=${{out%\\\"}};; esac; done").unwrap();
    if !body.is_empty() {
        writeln!(f, "cat > \"$out\" <<'SOL'\n{body}SOL").unwrap();
    } else {
        writeln!(f, "echo 'ERROR: no such file'").unwrap();
    }
    writeln!(f, "exit 0").unwrap();
    drop(f);
    fs::set_permissions(&exe, fs::Permissions::from_mode(0o755)).unwrap();
    exe
}

#[test]
fn shell_status_line_decides_the_outcome() {
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), "s.lp", &small(), true);
    let shell = |body: &str| {
        let exe = fake_shell(dir.path(), body);
        solve(
            &path,
            &SolverOptions {
                choice: SolverChoice::Shell(exe),
                ..Default::default()
            },
        )
    };
    let run = shell("solution status: optimal solution found\nobjective value: 0.5034\npf 0.5 (obj:1)\nl 0.34 (obj:0.01)\n").unwrap();
    assert_eq!(run.status, SolveStatus::Optimal);
    assert_eq!(run.objective, Some(0.5034));
    assert!(run.solution_path.as_ref().unwrap().is_file());
    let run = shell("solution status: time limit reached\nobjective value: 0.6\npf 0.6 (obj:1)\n")
        .unwrap();
    assert_eq!(run.status, SolveStatus::TimeLimit);
    assert!(!run.is_optimal() && run.objective == Some(0.6));
    let run = shell("solution status: infeasible\nno solution available\n").unwrap();
    assert_eq!(run.status, SolveStatus::Infeasible);
    assert!(run.objective.is_none() && run.solution_path.is_none());
    let e = shell("").unwrap_err().to_string();
    assert!(
        e.contains("no solution file") && e.contains("ERROR: no such file"),
        "{e}"
    );
}

#[test]
fn statuses_parse_from_both_vocabularies() {
    assert_eq!(SolveStatus::parse("optimal"), SolveStatus::Optimal);
    assert_eq!(
        SolveStatus::parse(" optimal solution found "),
        SolveStatus::Optimal
    );
    assert_eq!(
        SolveStatus::parse("time limit reached"),
        SolveStatus::TimeLimit
    );
    assert_eq!(SolveStatus::parse("gaplimit").as_str(), "gaplimit");
    assert_eq!(
        serde_json::to_string(&SolveStatus::TimeLimit).unwrap(),
        "\"timelimit\""
    );
}

#[test]
fn a_bad_parameter_is_named() {
    if !have_solver() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), "s.lp", &small(), true);
    let mut opts = SolverOptions {
        choice: SolverChoice::PySciOpt,
        ..Default::default()
    };
    opts.params.push(("limits/nosuchlimit".into(), "3".into()));
    let e = solve(&path, &opts).unwrap_err().to_string();
    assert!(e.contains("limits/nosuchlimit"), "{e}");
    assert_eq!(param_value("-1"), serde_json::json!(-1));
    assert_eq!(param_value("0.5"), serde_json::json!(0.5));
    assert_eq!(param_value("true"), serde_json::json!(true));
    assert_eq!(param_value("c"), serde_json::json!("c"));
}

#[test]
fn a_crashing_solver_is_reported_with_how_it_ended() {
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), "s.lp", &small(), true);
    // Stands in for SCIP aborting on heap corruption inside a bundled library.
    let fake = dir.path().join("python3");
    fs::write(
        &fake,
        "#!/bin/sh\necho 'corrupted size vs. prev_size'\nkill -ABRT $$\n",
    )
    .unwrap();
    fs::set_permissions(&fake, fs::Permissions::from_mode(0o755)).unwrap();
    let opts = SolverOptions {
        python: fake.display().to_string(),
        choice: SolverChoice::PySciOpt,
        ..Default::default()
    };
    let e = solve(&path, &opts).unwrap_err().to_string();
    assert!(
        e.contains("without a result") && e.contains("corrupted size") && e.contains("signal"),
        "{e}"
    );
}
