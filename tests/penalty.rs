//! Integration tests of `rl2::penalty`: the paper's penalty shapes against hand-computed
//! values, the self-verification catching broken designs, and `rl2 penalty check`. (The
//! property tests on random formulas are in `src/penalty/proptests.rs`.)

use rl2::penalty::{
    verify, verify_with, Check, CheckStatus, CompiledDesign, Limits, PenaltyDesign, PenaltyKind,
    PenaltySpec, Program, VerificationReport, VerifyOptions,
};

const V: PenaltyKind = PenaltyKind::Voltage;
const B: PenaltyKind = PenaltyKind::Branch;

fn lim() -> Limits {
    Limits::default() // 0.95, 1.05 pu, 5 MVA
}

fn prog(formula: &str, kind: PenaltyKind) -> Program {
    Program::compile(formula, kind, &lim()).unwrap_or_else(|e| panic!("{e}"))
}

fn close(a: f64, b: f64) {
    assert!((a - b).abs() <= 1e-12 * b.abs().max(1.0), "{a} != {b}");
}

fn design(v: &str, s: &str) -> PenaltyDesign {
    let spec = |f: &str| PenaltySpec {
        formula: f.into(),
        rationale: String::new(),
    };
    PenaltyDesign {
        voltage_penalty: spec(v),
        branch_penalty: spec(s),
    }
}

// ---- the paper's shapes (Section I) and a piecewise polynomial -------------------------

const COUNT: &str = "(v < v_min) + (v > v_max)";
const L1: &str = "50 * (max(0, v_min - v) + max(0, v - v_max))";
const L2: &str = "1000 * max(0, v_min - v, v - v_max) ** 2";
const BOWL: &str =
    "if(v_min <= v <= v_max, 0.1 * abs(v - 1), 0.005 + 20 * max(v_min - v, v - v_max))";
const LOG_BARRIER: &str =
    "-ln(1 - ((v - 1) / 0.05)**2) if abs(v - 1) < 0.05 else 10 + 100 * abs(v - 1)";
const PIECEWISE_V: &str = "if(v < v_min, 100*(v_min - v) + 5000*(v_min - v)**2, \
                           if(v > v_max, 100*(v - v_max) + 5000*(v - v_max)^2, 0))";
const PIECEWISE_S: &str = "if(s > s_max, 20*(s/s_max - 1) + 200*(s/s_max - 1)**2, 0)";

#[test]
fn paper_shapes_match_hand_computed_values() {
    let count = prog(COUNT, V);
    assert_eq!(
        [
            count.eval(0.9),
            count.eval(1.0),
            count.eval(1.1),
            count.eval(0.95)
        ],
        [1.0, 0.0, 1.0, 0.0]
    );
    assert_eq!(prog("s > s_max", B).eval(6.0), 1.0);
    close(prog(L1, V).eval(0.93), 1.0); // 50 · 0.02
    close(prog(L1, V).eval(1.07), 1.0);
    assert_eq!(prog(L1, V).eval(1.0), 0.0);
    close(prog(L2, V).eval(1.08), 0.9); // 1000 · 0.03²
    close(prog(L2, V).eval(0.90), 2.5); // 1000 · 0.05²
    close(prog(BOWL, V).eval(1.02), 0.002); // 0.1 · 0.02
    close(prog(BOWL, V).eval(0.90), 1.005); // 0.005 + 20 · 0.05
    let barrier = prog(LOG_BARRIER, V);
    close(barrier.eval(1.03), -(0.64f64.ln())); // −ln(1 − 0.6²) = 0.446287…
    close(barrier.eval(1.03), 0.446_287_102_628_419_5);
    assert_eq!(barrier.eval(1.0), 0.0);
    close(barrier.eval(1.10), 20.0);
    let pv = prog(PIECEWISE_V, V);
    close(pv.eval(0.90), 17.5); // 100 · 0.05 + 5000 · 0.05²
    close(pv.eval(1.06), 1.5); // 100 · 0.01 + 5000 · 0.01²
    assert_eq!(pv.eval(1.0), 0.0);
    close(prog(PIECEWISE_S, B).eval(6.0), 12.0); // 20 · 0.2 + 200 · 0.2²
    assert_eq!(prog(PIECEWISE_S, B).eval(4.0), 0.0);
}

#[test]
fn paper_shapes_pass_verification() {
    for v in [COUNT, L1, L2, BOWL, PIECEWISE_V] {
        let r = verify(&design(v, PIECEWISE_S), &lim());
        assert!(r.passed, "{v}\n{r}");
    }
    // The log barrier is large near the band edges: a shaped in-band penalty the operator
    // must allow explicitly.
    let d = design(LOG_BARRIER, PIECEWISE_S);
    let strict = verify(&d, &lim());
    assert!(!strict.passed);
    assert_eq!(failed(&strict), vec![(V, Check::SmallInsideBand)]);
    assert!(strict.voltage.inside_ratio.unwrap() > 0.5);
    let relaxed = VerifyOptions {
        max_inside_ratio: 1.0,
        ..VerifyOptions::default()
    };
    assert!(verify_with(&d, &lim(), &relaxed).passed);
}

// ---- verification catches broken designs -------------------------------------------------

fn failed(r: &VerificationReport) -> Vec<(PenaltyKind, Check)> {
    [&r.voltage, &r.branch]
        .iter()
        .flat_map(|p| {
            p.checks
                .iter()
                .filter(|c| c.status == CheckStatus::Failed)
                .map(|c| (p.kind, c.check))
        })
        .collect()
}

#[test]
fn verification_catches_a_decreasing_penalty() {
    let r = verify(
        &design(
            "if(v < v_min, 1 / (1 + 100*(v_min - v)), 0) + 50*max(0, v - v_max)",
            PIECEWISE_S,
        ),
        &lim(),
    );
    assert_eq!(failed(&r), vec![(V, Check::GrowsWithViolation)]);
    let fb = r.feedback_text();
    assert!(
        fb.contains("voltage_penalty") && fb.contains("check 3"),
        "{fb}"
    );
    assert!(
        fb.contains("decreases as the voltage falls below v_min"),
        "{fb}"
    );
    assert!(
        fb.contains("C_V(0.9495) = 0.952381 but C_V(0.9490) = 0.909091"),
        "names the inputs: {fb}"
    );
    let r = verify(&design(L2, "if(s > s_max, 100 / s, 0)"), &lim());
    assert_eq!(failed(&r), vec![(B, Check::GrowsWithViolation)]);
}

#[test]
fn verification_catches_a_negative_penalty() {
    let r = verify(&design(&format!("{L2} - 0.1"), PIECEWISE_S), &lim());
    assert!(failed(&r).contains(&(V, Check::FiniteNonNegative)));
    let fb = r.feedback_text();
    assert!(fb.contains("negative at") && fb.contains("v = 0."), "{fb}");
}

#[test]
fn verification_catches_nan_at_the_band_edge() {
    let r = verify(&design("ln(v - 0.95)", PIECEWISE_S), &lim());
    assert!(failed(&r).contains(&(V, Check::FiniteNonNegative)));
    let fb = r.feedback_text();
    assert!(
        fb.contains("undefined (NaN) at 301 test inputs from v = 0.8000 pu to v = 0.9495 pu"),
        "{fb}"
    );
    assert!(fb.contains("infinite at v = 0.9500 pu"), "{fb}");
}

#[test]
fn verification_catches_a_penalty_that_is_zero_everywhere() {
    let r = verify(&design("0 * v", "0"), &lim());
    assert_eq!(
        failed(&r),
        vec![
            (V, Check::GrowsWithViolation),
            (B, Check::GrowsWithViolation)
        ]
    );
    assert!(r.feedback_text().contains("never becomes larger"));
}

#[test]
fn verification_catches_s_in_a_voltage_penalty() {
    let r = verify(&design("max(0, s - s_max)", PIECEWISE_S), &lim());
    assert_eq!(failed(&r), vec![(V, Check::Compiles)]);
    assert_eq!(r.voltage.checks[1].status, CheckStatus::Skipped);
    let fb = r.feedback_text();
    assert!(
        fb.contains("`s` is not the variable of a voltage penalty; use `v`"),
        "{fb}"
    );
    assert!(fb.contains("column 8"), "{fb}");
}

#[test]
fn verification_catches_a_one_sided_voltage_penalty_and_a_large_in_band_one() {
    let r = verify(&design("100*max(0, v_min - v)", PIECEWISE_S), &lim());
    assert_eq!(failed(&r), vec![(V, Check::GrowsWithViolation)]);
    assert!(r
        .feedback_text()
        .contains("never becomes larger as the voltage rises above v_max"));
    let r = verify(&design(L2, "s / s_max"), &lim());
    assert_eq!(failed(&r), vec![(B, Check::SmallInsideBand)]);
    assert!(
        r.feedback_text().contains("0.833 times"),
        "{}",
        r.feedback_text()
    );
    assert!(!verify(&design(L2, PIECEWISE_S), &Limits::new(1.0, 0.9, 5.0)).passed);
}

#[test]
fn a_passing_report_says_so() {
    let r = verify(&design(L2, PIECEWISE_S), &lim());
    assert!(r
        .feedback_text()
        .starts_with("The self-verification passed"));
    assert!(r.to_string().ends_with("verdict: PASSED"));
    let c = CompiledDesign::compile(&design(L2, PIECEWISE_S), &lim()).unwrap();
    close(c.voltage.sum(&[0.9, 1.0, 1.08]), 2.5 + 0.9);
}

// ---- the command line ----------------------------------------------------------------------

fn rl2(args: &[&str]) -> (i32, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_rl2"))
        .args(args)
        .output()
        .unwrap();
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    (out.status.code().unwrap_or(-1), text)
}

#[test]
fn cli_checks_a_model_answer_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("answer.md");
    let json = format!(
        "Sure! Here is the design:\n```json\n{{\"voltage_penalty\": {{\"formula\": \"{L2}\", \"rationale\": \"L2\"}},\n \
         \"branch_penalty\": {{\"formula\": \"{PIECEWISE_S}\", \"rationale\": \"poly\"}},}}\n```\n"
    );
    std::fs::write(&path, json).unwrap();
    let (code, out) = rl2(&["penalty", "check", path.to_str().unwrap()]);
    assert_eq!(code, 0, "{out}");
    assert!(
        out.contains("verdict: PASSED") && out.contains("penalty at representative inputs"),
        "{out}"
    );
    assert!(
        out.contains("0.9000") && out.contains("2.5"),
        "the table shows C_V(0.90) = 2.5: {out}"
    );
    assert!(
        out.contains("voltage rationale: L2") && out.contains("branch rationale: poly"),
        "the model's rationales are shown: {out}"
    );

    let (code, out) = rl2(&[
        "penalty",
        "check",
        "--voltage",
        "ln(v - 0.95)",
        "--branch",
        PIECEWISE_S,
    ]);
    assert_eq!(code, 1, "{out}");
    assert!(
        out.contains("[FAIL] 2. finite and non-negative") && out.contains("verdict: FAILED"),
        "{out}"
    );
}

#[test]
fn cli_takes_limits_from_flags_or_a_case() {
    // With v_max = 1.10, v = 1.08 is inside the band: the table shows 0 there.
    let (code, out) = rl2(&[
        "penalty",
        "check",
        "--voltage",
        L2,
        "--branch",
        PIECEWISE_S,
        "--v-max",
        "1.10",
    ]);
    assert_eq!(code, 0, "{out}");
    assert!(out.contains("v_max = 1.1 pu"), "{out}");
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("scenario.json"),
        r#"{"name": "x", "v_min_pu": 0.9, "v_max_pu": 1.1, "s_max_mva": 2.5, "other": [1, 2]}"#,
    )
    .unwrap();
    let case = dir.path().to_str().unwrap();
    let (code, out) = rl2(&[
        "penalty",
        "check",
        "--voltage",
        L2,
        "--branch",
        PIECEWISE_S,
        "--case",
        case,
    ]);
    assert_eq!(code, 0, "{out}");
    assert!(
        out.contains("v_min = 0.9 pu, v_max = 1.1 pu, s_max = 2.5 MVA"),
        "{out}"
    );
    std::fs::write(dir.path().join("scenario.json"), r#"{"v_min_pu": 0.9}"#).unwrap();
    let (code, out) = rl2(&[
        "penalty",
        "check",
        "--voltage",
        L2,
        "--branch",
        PIECEWISE_S,
        "--case",
        case,
    ]);
    assert_eq!(code, 2, "{out}");
    assert!(out.contains("v_max_pu"), "{out}");
    let (code, out) = rl2(&[
        "penalty",
        "check",
        "--voltage",
        L2,
        "--branch",
        PIECEWISE_S,
        "--v-min",
        "1.2",
    ]);
    assert_eq!(code, 2, "{out}");
    let (code, _) = rl2(&["penalty", "check", "--voltage", L2]);
    assert_eq!(code, 2, "--voltage needs --branch");
}
