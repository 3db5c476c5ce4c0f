//! What several benches build the same way: a shipped scenario's environment.
// Each bench binary compiles this module and uses a part of it.
#![allow(dead_code)]

use std::path::Path;
use std::sync::Arc;

use rl2::env::{AdnEnv, Scenario};
use rl2::penalty::{CompiledDesign, PenaltyDesign, PenaltySpec};

/// The environment of the shipped scenario `dir` (e.g. `cases/ieee33`) under a quadratic
/// voltage and a linear branch penalty.
pub fn env_for(dir: &str) -> AdnEnv {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let s = Arc::new(Scenario::load(&root.join(dir)).expect("shipped scenario loads"));
    let pen = bench_penalty(&s);
    AdnEnv::new(s, pen).expect("environment builds")
}

/// The quadratic voltage and linear branch penalty of [`env_for`], on `s`'s limits.
pub fn bench_penalty(s: &Scenario) -> Arc<CompiledDesign> {
    let spec = |f: &str| PenaltySpec {
        formula: f.into(),
        rationale: String::new(),
    };
    let design = PenaltyDesign {
        voltage_penalty: spec("1000 * max(0, v_min - v, v - v_max) ** 2"),
        branch_penalty: spec("10 * max(0, s - s_max) / s_max"),
    };
    Arc::new(CompiledDesign::compile(&design, &s.limits()).expect("formulas compile"))
}
