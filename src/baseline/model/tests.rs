use super::*;

#[test]
fn name_rules_reject_every_lp_pitfall() {
    for bad in [
        "", "1x", "x-y", "x[1]", "a:b", "x+y", "x*y", "x^2", "a<b", "a>b", "a=b", "inf", "INF",
        "st", "bin", "end", "End", "free", "e1", "E_x", "x y", "_x", "p.q",
    ] {
        assert!(check_name(bad).is_err(), "{bad:?} accepted");
    }
    for good in [
        "p_dg_18_t037",
        "v_1_t000",
        "cone_1_2_t095",
        "stx",
        "xend",
        "binary2",
    ] {
        assert_eq!(check_name(good), Ok(()), "{good:?} rejected");
    }
    assert!(check_name(&"x".repeat(256)).is_err());
}

fn tiny() -> (Problem, VarId, VarId) {
    let mut p = Problem::new("t");
    let a = p
        .add_var(
            "a".into(),
            0.0,
            2.0,
            VarType::Continuous,
            1.0,
            VarInfo::default(),
        )
        .unwrap();
    let b = p
        .add_var(
            "b".into(),
            0.0,
            1.0,
            VarType::Binary,
            -1.0,
            VarInfo::default(),
        )
        .unwrap();
    p.add_row("r1".into(), vec![(a, 1.0), (b, 1.0)], Sense::Ge, 1.0);
    p.add_quad_row("q1".into(), vec![], vec![(a, a, 1.0)], 1.0);
    (p, a, b)
}

#[test]
fn violations_are_measured_per_kind() {
    let (p, _, _) = tiny();
    assert_eq!(p.max_violation(&[1.0, 0.0]).0, 0.0);
    let (v, name) = p.max_violation(&[0.5, 0.0]);
    assert!((v - 0.5).abs() < 1e-12 && name == "r1");
    let (v, name) = p.max_violation(&[1.5, 1.0]);
    assert!((v - 1.25).abs() < 1e-12 && name == "q1");
    let (v, name) = p.max_violation(&[1.0, 0.5]);
    assert!((v - 0.5).abs() < 1e-12 && name == "b", "{v} {name}");
    assert_eq!(p.objective_value(&[2.0, 1.0]), 1.0);
}

#[test]
fn validate_catches_duplicates_and_bad_numbers() {
    let (mut p, a, _) = tiny();
    assert!(p.validate().is_ok());
    assert!(p
        .add_var(
            "a".into(),
            0.0,
            1.0,
            VarType::Continuous,
            0.0,
            VarInfo::default()
        )
        .is_err());
    p.add_row("r1".into(), vec![(a, 1.0)], Sense::Le, 1.0);
    assert!(p.validate().unwrap_err().to_string().contains("used twice"));
    let (mut p, a, _) = tiny();
    p.add_row("r2".into(), vec![(a, f64::NAN)], Sense::Le, 1.0);
    assert!(p.validate().is_err());
    let (mut p, _, _) = tiny();
    p.add_var(
        "c".into(),
        1.0,
        0.0,
        VarType::Continuous,
        0.0,
        VarInfo::default(),
    )
    .unwrap();
    assert!(p.validate().is_err());
}
