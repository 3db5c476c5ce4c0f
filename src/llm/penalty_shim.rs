//! TEMPORARY stand-in for the penalty module until branch `penalty` lands (removed on merge).
#![allow(dead_code)]
use serde::{Deserialize, Serialize};
#[derive(Clone, Debug, PartialEq)]
pub struct Limits {
    pub v_min_pu: f64,
    pub v_max_pu: f64,
    pub s_max_mva: f64,
    pub extra: Vec<(String, f64)>,
}
impl Limits {
    pub fn new(v_min_pu: f64, v_max_pu: f64, s_max_mva: f64) -> Self {
        Limits {
            v_min_pu,
            v_max_pu,
            s_max_mva,
            extra: vec![],
        }
    }
}
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct PenaltySpec {
    pub formula: String,
    pub rationale: String,
}
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct PenaltyDesign {
    pub voltage_penalty: PenaltySpec,
    pub branch_penalty: PenaltySpec,
}
#[derive(Debug)]
pub struct PenaltyError(pub String);
impl std::fmt::Display for PenaltyError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
pub fn extract_design(answer: &str) -> Result<PenaltyDesign, PenaltyError> {
    let a = answer
        .find('{')
        .ok_or_else(|| PenaltyError("no json".into()))?;
    let b = answer
        .rfind('}')
        .ok_or_else(|| PenaltyError("no json".into()))?;
    serde_json::from_str(&answer[a..=b]).map_err(|e| PenaltyError(e.to_string()))
}
pub struct VerificationReport {
    pub passed: bool,
    text: String,
}
impl VerificationReport {
    pub fn feedback_text(&self) -> String {
        self.text.clone()
    }
}
pub fn verify(d: &PenaltyDesign, _l: &Limits) -> VerificationReport {
    let bad = d.voltage_penalty.formula.contains("bad");
    VerificationReport {
        passed: !bad,
        text: "formula marked bad".into(),
    }
}
