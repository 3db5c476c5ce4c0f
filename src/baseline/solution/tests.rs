use super::*;
use crate::baseline::model::{VarInfo, VarType};

const SCIP_LIB: &str = "objective value:                    0.927558465309826\n\
y2                                                  1 \t(obj:0.01)\n\
P01                                 0.917558465309826 \t(obj:1)\n";

fn model() -> Problem {
    let mut p = Problem::new("t");
    for (name, obj) in [("P01", 1.0), ("y2", 0.01), ("z", 0.0)] {
        p.add_var(
            name.into(),
            f64::NEG_INFINITY,
            f64::INFINITY,
            VarType::Continuous,
            obj,
            VarInfo::default(),
        )
        .unwrap();
    }
    p
}

fn err(text: &str) -> String {
    read_solution(text, "s.sol")
        .and_then(|s| s.values_for(&model()))
        .unwrap_err()
        .to_string()
}

#[test]
fn scip_library_file_values_by_name_and_zeros_left_out() {
    let s = read_solution(SCIP_LIB, "a.sol").unwrap();
    assert_eq!(s.format, SolutionFormat::ScipLibrary);
    assert_eq!(s.objective, Some(0.927558465309826));
    assert_eq!(s.value("y2").unwrap(), 1.0);
    assert_eq!(s.value("z").unwrap(), 0.0, "SCIP leaves zeros out");
    assert_eq!(
        s.values_for(&model()).unwrap(),
        vec![0.917558465309826, 1.0, 0.0]
    );
    // Order does not matter.
    let swapped =
        "objective value: 0.927558465309826\nP01 0.917558465309826 (obj:1)\ny2 1 (obj:0.01)\n";
    assert_eq!(
        read_solution(swapped, "b")
            .unwrap()
            .values_for(&model())
            .unwrap()[1],
        1.0
    );
}

#[test]
fn no_solution_is_an_error_with_the_status() {
    let e = read_solution("no solution available\n", "x.sol").unwrap_err();
    assert!(matches!(e, BaselineError::NoSolution { .. }), "{e}");
    let e = read_solution(
        "solution status: infeasible\nno solution available\n",
        "x.sol",
    )
    .unwrap_err();
    assert!(e.to_string().contains("status: infeasible"), "{e}");
    let e = read_solution("solution status: time limit reached\n", "x.sol").unwrap_err();
    assert!(e.to_string().contains("time limit reached"), "{e}");
}

#[test]
fn scip_shell_file_keeps_its_status() {
    let text = format!("solution status: optimal solution found\n{SCIP_LIB}");
    let s = read_solution(&text, "shell.sol").unwrap();
    assert_eq!(s.format, SolutionFormat::ScipShell);
    assert_eq!(s.status.as_deref(), Some("optimal solution found"));
    assert_eq!(s.values_for(&model()).unwrap()[0], 0.917558465309826);
}

#[test]
fn gurobi_file_lists_every_variable() {
    let text = "# Solution file\n# Objective value = 0.927558465309826\nP01 0.917558465309826\ny2 1\nz -0\n";
    let s = read_solution(text, "g.sol").unwrap();
    assert_eq!(s.format, SolutionFormat::Gurobi);
    assert_eq!(
        s.values_for(&model()).unwrap(),
        vec![0.917558465309826, 1.0, 0.0]
    );
    let partial = "# Solution file\nP01 0.917558465309826\ny2 1\n";
    let e = err(partial);
    assert!(e.contains("`z` is missing") && e.contains("Gurobi"), "{e}");
    assert!(
        e.contains("only SCIP's .sol format leaves out zeros"),
        "{e}"
    );
    let s = read_solution(partial, "g.sol").unwrap();
    assert!(s.value("z").unwrap_err().to_string().contains("`z`"));
}

#[test]
fn tokens_are_refused_where_a_number_is_needed() {
    let text = "objective value: 1\nP01 +infinity\n";
    let s = read_solution(text, "i.sol").unwrap();
    assert_eq!(s.get("P01"), Some(&SolValue::Token("+infinity".into())));
    let e = s.value("P01").unwrap_err().to_string();
    assert!(e.contains("`P01`") && e.contains("+infinity"), "{e}");
    assert!(err("objective value: 1\ny2 unknown\n").contains("`unknown`"));
}

#[test]
fn malformed_files_name_the_line() {
    let e = err("objective value: 1\nP01 1\ny2 abc\n");
    assert!(e.starts_with("s.sol:3:") && e.contains("`abc`"), "{e}");
    let e = err("objective value: 1\nP01\n");
    assert!(
        e.starts_with("s.sol:2:") && e.contains("`P01` has no value"),
        "{e}"
    );
    let e = err("objective value: 0.927558465309826\nP01 0.917558465309826 (obj:1)\ny2 1 (ob");
    assert!(e.starts_with("s.sol:3:") && e.contains("truncated"), "{e}");
    let e = err("objective value: 1\nP01 1\nP01 1\n");
    assert!(
        e.contains("s.sol:3:") && e.contains("first on line 2"),
        "{e}"
    );
    let e = err("objective value: 1\nP01 1 junk\n");
    assert!(e.contains("s.sol:2:") && e.contains("junk"), "{e}");
    let e = err("hello\n");
    assert!(e.starts_with("s.sol:1:"), "{e}");
    let e = err("");
    assert!(e.contains("empty"), "{e}");
    let e = err("P01 1\n");
    assert!(e.starts_with("s.sol:1:"), "{e}");
}

#[test]
fn a_variable_of_another_model_is_named() {
    let e = err("objective value: 1\nP01 1\nq_dg_18_t000 3\n");
    assert!(
        e.contains("s.sol:3:") && e.contains("`q_dg_18_t000` is not in the model"),
        "{e}"
    );
}

#[test]
fn a_truncated_scip_file_is_caught_by_its_objective() {
    // The line of y2 is lost at a line boundary: the values give 0.9176, the file says 0.9276.
    let e = err(
        "objective value:                    0.927558465309826\nP01 0.917558465309826 (obj:1)\n",
    );
    assert!(
        e.contains("truncated") && e.contains("0.927558465309826"),
        "{e}"
    );
}
