//! Fuzz target for the penalty language: any bytes, read as a formula (for both penalty
//! kinds) and as a model's answer, must give an error or a value, never a panic, an
//! overflowed stack or an out-of-range index; and a formula that compiles must evaluate
//! the same through `eval`, `sum` and the tree walker.
//!
//! Run from this directory: `cargo fuzz run penalty_formula` (nightly, or
//! `RUSTC_BOOTSTRAP=1` on stable).

#![no_main]

use libfuzzer_sys::fuzz_target;
use rl2::penalty::{extract_design, parse, verify, Limits, PenaltyKind, Program};

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let limits = Limits::default();
    for kind in [PenaltyKind::Voltage, PenaltyKind::Branch] {
        let Ok(tree) = parse(&text, kind, &limits) else { continue };
        let program = Program::compile(&text, kind, &limits).expect("a parsed formula compiles");
        let xs = [0.8, 0.95, 1.0, 1.05, 1.2, 0.0, 5.0, 10.0, -1.0];
        let mut looped = 0.0;
        for x in xs {
            let (a, b) = (program.eval(x), tree.eval(x));
            assert!(a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()), "{text:?} at {x}");
            looped += a;
        }
        let s = program.sum(&xs);
        assert!(s.to_bits() == looped.to_bits() || (s.is_nan() && looped.is_nan()));
        // The printed form parses back to the same tree.
        let printed = tree.to_formula();
        if let Ok(again) = parse(&printed, kind, &limits) {
            assert_eq!(format!("{tree}"), format!("{again}"));
        }
    }
    if let Ok(design) = extract_design(&text) {
        let _ = verify(&design, &limits).feedback_text();
    }
});
