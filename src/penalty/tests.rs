//! Unit tests of the language: trees as S-expressions, Python precedence, errors with
//! columns and carets, the bounds, and the compiler's folding.

use super::*;

fn limits() -> Limits {
    let mut l = Limits::default();
    l.extra.push(("k".into(), 7.0));
    l
}

fn sexp(formula: &str) -> String {
    match parse(formula, PenaltyKind::Voltage, &limits()) {
        Ok(e) => e.to_string(),
        Err(e) => panic!("{formula}: {e}"),
    }
}

fn err(formula: &str) -> FormulaError {
    match parse(formula, PenaltyKind::Voltage, &limits()) {
        Ok(e) => panic!("{formula} parsed as {e}"),
        Err(e) => e,
    }
}

fn eval(formula: &str, x: f64) -> f64 {
    Program::compile(formula, PenaltyKind::Voltage, &limits())
        .unwrap()
        .eval(x)
}

#[test]
fn python_precedence_and_associativity() {
    assert_eq!(sexp("-2**2"), "(- (** 2 2))");
    assert_eq!(sexp("2**3**2"), "(** 2 (** 3 2))");
    assert_eq!(sexp("2^-1"), "(** 2 (- 1))");
    assert_eq!(sexp("-v^2*3"), "(* (- (** v 2)) 3)");
    assert_eq!(sexp("1 - 2 - 3"), "(- (- 1 2) 3)");
    assert_eq!(sexp("8 / 4 / 2"), "(/ (/ 8 4) 2)");
    assert_eq!(
        sexp("1 + 2 * 3 < 4 and not v or k"),
        "(or (and (< (+ 1 (* 2 3)) 4) (not v)) k)"
    );
    assert_eq!(sexp("v_min <= v < v_max"), "(and (<= v_min v) (< v v_max))");
    assert_eq!(
        sexp("1 if v < 1 else 2 if v > 2 else 3"),
        "(if (< v 1) 1 (if (> v 2) 2 3))"
    );
    assert_eq!(sexp("1 + 2 if v else 3"), "(if v (+ 1 2) 3)");
    assert_eq!(sexp("!v && v || v"), "(or (and (not v) v) v)");
    assert_eq!(
        sexp("if(v, max(1, 2, 3), clamp(v, 0, 1))"),
        "(if v (max 1 2 3) (clamp v 0 1))"
    );
    assert_eq!(sexp("+((v))"), "v");
    assert_eq!(eval("-2**2", 0.0), -4.0);
    assert_eq!(eval("2**3**2", 0.0), 512.0);
    assert_eq!(eval("2**-1", 0.0), 0.5);
    assert_eq!(eval("2 ** -1 * 4", 0.0), 2.0);
}

#[test]
fn logic_and_comparisons_give_zero_or_one() {
    assert_eq!(
        eval(
            "(v < 1) + (v <= 1) + (v > 1) + (v >= 1) + (v == 1) + (v != 1)",
            1.0
        ),
        3.0
    );
    assert_eq!(eval("3 and 2", 0.0), 1.0);
    assert_eq!(eval("0 or 0.5", 0.0), 1.0);
    assert_eq!(eval("not 2", 0.0), 0.0);
    assert_eq!(eval("v if v > 1 else -v", -3.0), 3.0);
    assert_eq!(eval("log(8, 2)", 0.0), 3.0);
    assert_eq!(
        eval(
            "log(exp(2)) + ln(1) + log10(100) + sqrt(16) + abs(-1) + pow(2, 3)",
            0.0
        ),
        17.0
    );
    assert_eq!(eval("k * s_max + v_max - v_min", 0.0), 35.0 + 1.05 - 0.95);
}

#[test]
fn nan_is_sticky_except_in_the_untaken_branch() {
    assert!(eval("max(0, ln(v))", -1.0).is_nan());
    assert!(eval("ln(v) > 0", -1.0).is_nan());
    assert!(eval("if(ln(v), 1, 2)", -1.0).is_nan());
    assert_eq!(eval("if(v > 0, ln(v), 0)", -1.0), 0.0);
    assert_eq!(eval("ln(v) if v > 0 else 5", -1.0), 5.0);
    assert_eq!(eval("v < 0 or ln(v) > 0", -1.0), 1.0);
    assert_eq!(eval("v > 0 and ln(v) > 0", -1.0), 0.0);
}

#[test]
fn errors_carry_the_column_and_a_caret() {
    let e = err("1000 * max(vmin - v, 0)");
    assert_eq!(e.column(), 12);
    assert!(
        matches!(&e.kind, FormulaErrorKind::UnknownName { name, hint: Some(_), .. } if name == "vmin")
    );
    assert!(e.to_string().contains("did you mean `v_min`?"), "{e}");
    assert!(
        e.caret_lines().ends_with("\n               ^^^^"),
        "{:?}",
        e.caret_lines()
    );

    let e = err("min(v)");
    assert!(matches!(
        e.kind,
        FormulaErrorKind::ArgCount {
            func: "min",
            found: 1,
            ..
        }
    ));
    assert_eq!(e.column(), 1);
    assert!(matches!(
        err("clamp(v, 1)").kind,
        FormulaErrorKind::ArgCount {
            func: "clamp",
            found: 2,
            ..
        }
    ));
    assert!(matches!(
        err("if(v, 1)").kind,
        FormulaErrorKind::ArgCount {
            func: "if",
            found: 2,
            ..
        }
    ));

    let e = err("2 * (v + 1");
    assert_eq!(
        (e.kind.clone(), e.column()),
        (FormulaErrorKind::UnclosedParen, 5)
    );
    let e = err("2 * v + 1)");
    assert_eq!(
        (e.kind.clone(), e.column()),
        (FormulaErrorKind::UnopenedParen, 10)
    );
    let e = err("max(v, 1");
    assert_eq!(
        (e.kind.clone(), e.column()),
        (FormulaErrorKind::UnclosedParen, 4)
    );

    let e = err("v v");
    assert_eq!(e.column(), 3);
    assert!(matches!(e.kind, FormulaErrorKind::TrailingToken { .. }));
    assert_eq!(err("  ").kind, FormulaErrorKind::Empty);
    assert!(matches!(
        err("v +").kind,
        FormulaErrorKind::UnexpectedEnd { .. }
    ));

    let e = err("s - s_max");
    assert!(matches!(
        e.kind,
        FormulaErrorKind::WrongVariable { expected: "v", .. }
    ));
    assert!(e.to_string().contains("use `v`"), "{e}");
    assert!(matches!(
        err("max").kind,
        FormulaErrorKind::FunctionWithoutCall { name: "max" }
    ));
    assert!(matches!(
        err("v_min(1)").kind,
        FormulaErrorKind::NotAFunction { .. }
    ));
    assert!(matches!(
        err("sin(v)").kind,
        FormulaErrorKind::UnknownName { .. }
    ));
    assert!(err("math.exp(v)").to_string().contains("write `exp`"));
    assert!(matches!(
        err("1 + not v").kind,
        FormulaErrorKind::UnexpectedToken { .. }
    ));
    assert!(matches!(
        err("v if v").kind,
        FormulaErrorKind::UnexpectedEnd { .. }
    ));
    // Columns count characters, not bytes.
    assert_eq!(err("\"é\" + €").column(), 1);
    assert_eq!(err("ééé + €").column(), 1);
}

#[test]
fn bounds_are_clear_errors_not_stack_overflows() {
    let long = format!("v{}", " + v".repeat(1100));
    assert!(matches!(err(&long).kind, FormulaErrorKind::TooLong { .. }));
    let deep = format!("{}v{}", "(".repeat(65), ")".repeat(65));
    assert_eq!(err(&deep).kind, FormulaErrorKind::TooDeep);
    let ok = format!("{}v{}", "(".repeat(60), ")".repeat(60));
    assert_eq!(sexp(&ok), "v");
    assert_eq!(err(&"-".repeat(4000)).kind, FormulaErrorKind::TooDeep);
    assert_eq!(err(&"(".repeat(4096)).kind, FormulaErrorKind::TooDeep);
    let wide = format!("v{}", "+1".repeat(600));
    assert_eq!(err(&wide).kind, FormulaErrorKind::TooManyNodes);
    let fits = format!("v{}", "+1".repeat(500));
    assert_eq!(eval(&fits, 0.5), 500.5);
    // Comparison chains copy their middle operands: still bounded.
    let chain = format!("v{}", " < (v+v+v+v+v+v+v+v+v+v)".repeat(60));
    assert_eq!(err(&chain).kind, FormulaErrorKind::TooManyNodes);
}

#[test]
fn constants_fold_and_immediates_shrink_the_program() {
    let p = Program::compile(
        "100 * (2 * 3 + 4) * max(0, v - v_max) ** 2",
        PenaltyKind::Voltage,
        &limits(),
    )
    .unwrap();
    // 1000 folded; then (v - v_max) fused into one op, max with 0, square, times 1000.
    assert_eq!(p.len(), 4);
    assert_eq!(p.eval(1.1), 1000.0 * (1.1f64 - 1.05).powi(2));
    let q = Program::compile("if(1 > 2, ln(-1), 2 * 3)", PenaltyKind::Voltage, &limits()).unwrap();
    assert_eq!(q.len(), 1);
    assert_eq!(q.eval(0.0), 6.0);
    let r = Program::compile("ln(-1)", PenaltyKind::Voltage, &limits()).unwrap();
    assert!(r.eval(1.0).is_nan());
    assert_eq!(
        r,
        r.clone(),
        "programs with NaN constants still equal themselves"
    );
}

#[test]
fn sum_equals_a_loop_of_eval() {
    let p = Program::compile(
        "if(v < v_min, 3*(v_min-v)**2, abs(v - 1))",
        PenaltyKind::Voltage,
        &limits(),
    )
    .unwrap();
    for n in [0, 1, 15, 16, 17, 31, 32, 33, 69, 100] {
        let xs: Vec<f64> = (0..n).map(|i| 0.8 + 0.4 * i as f64 / 100.0).collect();
        let looped = xs.iter().fold(0.0, |acc, &x| acc + p.eval(x));
        assert_eq!(p.sum(&xs).to_bits(), looped.to_bits(), "n = {n}");
    }
}

#[test]
fn limits_are_checked() {
    assert!(Limits::default().check().is_ok());
    assert!(Limits::new(1.05, 0.95, 5.0).check().is_err());
    assert!(Limits::new(0.95, 1.05, 0.0).check().is_err());
    assert!(Limits::new(0.95, f64::NAN, 5.0).check().is_err());
    assert_eq!(limits().constant_names(), ["v_min", "v_max", "s_max", "k"]);
}

#[test]
fn compiled_designs_are_shareable_between_threads() {
    fn shareable<T: Clone + Send + Sync + 'static>() {}
    shareable::<Program>();
    shareable::<CompiledDesign>();
    shareable::<PenaltyError>();
}
