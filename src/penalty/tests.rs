//! Unit tests of the parser: trees as S-expressions, precedence, errors with carets.

use super::*;

fn sexp(formula: &str) -> String {
    parse(formula, PenaltyKind::Voltage, &Limits::default())
        .map(|e| e.to_string())
        .unwrap_or_else(|e| e.to_string())
}

#[test]
fn python_precedence() {
    assert_eq!(sexp("-2**2"), "(- (** 2 2))");
    assert_eq!(sexp("2**3**2"), "(** 2 (** 3 2))");
}
