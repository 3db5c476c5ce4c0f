//! A deterministic, rule-based designer for a machine with no model endpoint. It plays
//! the four stages the paper observes in its model's behaviour (Section IV.B):
//!
//! 1. **Initialization**: a simple L1 penalty, `w · (depth / r)`, on each side of the
//!    voltage band and above the branch capacity;
//! 2. **Exploration**: after a "bad" round while no shape has given "good", the next
//!    shape of {piecewise polynomial `x + x²`, count-plus-linear `1[x > 0] + x`,
//!    exponential `eˣ − 1`, quadratic `x²`}, with the violated penalty's weight raised;
//! 3. **Pattern determination**: the first "good" round fixes the shape for the rest of
//!    the run;
//! 4. **Parameter adjustment**: after "bad", tighten the violated penalty (weight × 1.5…3
//!    by how far the violations exceed the threshold, and a margin inside the limit);
//!    after "good", relax a penalty with no violations by 15 % toward lower cost; once
//!    relaxing stops lowering the cost, go back to the parameters of the cheapest good
//!    round so far and hold them (holding the last, dearer ones would end the run on a
//!    design it has already seen do worse: ieee33, rl2 preset, rounds 1–3 cost 19.23,
//!    18.98 and 20.01 k, and rounds 4–5 used to repeat round 3).
//!
//! Here x = depth / r is the violation depth scaled by a reference depth (r = 0.02 pu for
//! voltages, 0.1·S_max for branch power) so that every shape equals w at x = 1 ± a factor
//! of two. The designer keeps no state: its answer is a function of the round history's
//! labels, violation counts and costs, so a resumed run designs what the first run did.

use std::fmt::Write as _;

use super::designer::{DesignRequest, Designer};
use super::error::LlmError;
use super::penalty::{PenaltyDesign, PenaltySpec};
use super::{Label, RoundFeedback};

/// How the offline designer names itself in every answer, log line and result file.
pub const OFFLINE_LABEL: &str = "offline designer (no language model)";

/// Reference violation depth of a voltage, pu.
const V_REF_PU: f64 = 0.02;
/// Reference violation depth of a branch flow, as a fraction of S_max.
const S_REF_FRAC: f64 = 0.1;
/// Initial weights (a step's cost is of the order of 0.3–1 k, so w = 2 makes a 0.02 pu
/// violation at a third of the buses cost as much as a cheap step).
const W0_VOLTAGE: f64 = 2.0;
const W0_BRANCH: f64 = 2.0;
/// Margin added per tightening and its cap: pu for voltage, fraction of S_max for branches.
/// The caps keep the in-band value below a tenth of the value at a moderate violation
/// (verification check 4: 0.05 pu beyond the band, 1.2·S_max) for the linear shape.
const V_MARGIN_STEP_PU: f64 = 0.002;
const V_MARGIN_MAX_PU: f64 = 0.004;
const S_MARGIN_STEP_FRAC: f64 = 0.01;
const S_MARGIN_MAX_FRAC: f64 = 0.02;
const RELAX_FACTOR: f64 = 0.85;
const W_MAX: f64 = 1.0e4;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Shape {
    Linear,
    PiecewisePoly,
    Quadratic,
    Exponential,
    CountLinear,
}

/// The shapes tried in the exploration stage, in order (then again from the start).
/// Stronger shapes first: each grows at least as fast as the linear one for a small
/// violation, except the quadratic, tried last.
const EXPLORATION: [Shape; 4] = [
    Shape::PiecewisePoly,
    Shape::CountLinear,
    Shape::Exponential,
    Shape::Quadratic,
];

impl Shape {
    fn describe(self) -> &'static str {
        match self {
            Shape::Linear => "linear (L1) in the violation depth",
            Shape::PiecewisePoly => {
                "piecewise polynomial (linear plus quadratic) in the violation depth"
            }
            Shape::Quadratic => "quadratic (L2) in the violation depth",
            Shape::Exponential => "exponential in the violation depth",
            Shape::CountLinear => "a violation count plus a linear term",
        }
    }

    /// g(x) for x = `depth` / `r`, where `depth` is a formula ≥ 0 and `outside` the
    /// condition "the input is past the limit" (the limit itself, not the margin: a
    /// count inside the band would break verification check 4).
    fn formula(self, depth: &str, r: &str, outside: &str) -> String {
        let x = format!("{depth} / {r}");
        match self {
            Shape::Linear => x,
            Shape::PiecewisePoly => format!("{x} + ({x})^2"),
            Shape::Quadratic => format!("({x})^2"),
            Shape::Exponential => format!("exp({x}) - 1"),
            Shape::CountLinear => format!("if({outside}, 1, 0) + {x}"),
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Stage {
    Initialization,
    Exploration,
    PatternDetermination,
    ParameterAdjustment,
}

impl Stage {
    fn name(self) -> &'static str {
        match self {
            Stage::Initialization => "function initialization",
            Stage::Exploration => "exploration",
            Stage::PatternDetermination => "pattern determination",
            Stage::ParameterAdjustment => "parameter adjustment",
        }
    }
}

/// The designer's plan for the next round.
#[derive(Clone, Debug, PartialEq)]
struct Plan {
    stage: Stage,
    shape: Shape,
    explored: usize,
    w_voltage: f64,
    w_branch: f64,
    margin_v_pu: f64,
    margin_s_frac: f64,
    pattern_fixed: bool,
    /// Cost of the last good round, to see whether relaxing still pays.
    last_good_cost_k: Option<f64>,
    /// The cheapest good round so far: its cost and the parameters that made it.
    best_good: Option<(f64, Parameters)>,
    reason: String,
}

/// The numbers a design is made of, once its shape is fixed.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Parameters {
    w_voltage: f64,
    w_branch: f64,
    margin_v_pu: f64,
    margin_s_frac: f64,
}

impl Plan {
    fn initial() -> Self {
        Plan {
            stage: Stage::Initialization,
            shape: Shape::Linear,
            explored: 0,
            w_voltage: W0_VOLTAGE,
            w_branch: W0_BRANCH,
            margin_v_pu: 0.0,
            margin_s_frac: 0.0,
            pattern_fixed: false,
            last_good_cost_k: None,
            best_good: None,
            reason: "first round: a simple linear penalty on each constraint".into(),
        }
    }

    /// The next plan after one round's feedback.
    fn after(mut self, fb: &RoundFeedback) -> Self {
        let t = &fb.test;
        // `self` still holds the parameters that made round `fb.round`.
        if fb.label == Label::Good && self.best_good.is_none_or(|(c, _)| t.cost_k < c) {
            self.best_good = Some((t.cost_k, self.parameters()));
        }
        match (self.pattern_fixed, fb.label) {
            (false, Label::Bad) => {
                self.stage = Stage::Exploration;
                self.shape = EXPLORATION[self.explored % EXPLORATION.len()];
                self.explored += 1;
                self.tighten(fb);
                self.reason = format!(
                    "round {} was bad ({} violation times > threshold {}): trying another \
                     shape with stronger weights",
                    fb.round,
                    t.violations_total(),
                    fb.threshold
                );
            }
            (false, Label::Good) => {
                self.stage = Stage::PatternDetermination;
                self.pattern_fixed = true;
                self.relax(fb);
                self.reason = format!(
                    "round {} was good: the shape is kept from now on; relaxing the weights \
                     slightly toward lower cost",
                    fb.round
                );
            }
            (true, Label::Bad) => {
                self.stage = Stage::ParameterAdjustment;
                self.tighten(fb);
                self.reason = format!(
                    "round {} was bad ({} voltage, {} branch violation times): tightening \
                     the violated penalty, same shape",
                    fb.round, t.voltage_violations, t.branch_violations
                );
            }
            (true, Label::Good) => {
                self.stage = Stage::ParameterAdjustment;
                let paid = self.last_good_cost_k.is_none_or(|c| t.cost_k < c);
                if paid {
                    self.relax(fb);
                    self.reason = format!(
                        "round {} was good: relaxing the penalties with no violations, same shape",
                        fb.round
                    );
                } else if let Some((best_cost, best)) = self.best_good {
                    self.set_parameters(best);
                    self.last_good_cost_k = Some(best_cost);
                    self.reason = format!(
                        "round {} was good but relaxing did not lower the cost ({:.3} k): \
                         back to the parameters of the cheapest good round ({best_cost:.3} k), \
                         held from now on",
                        fb.round, t.cost_k
                    );
                }
            }
        }
        self
    }

    fn parameters(&self) -> Parameters {
        Parameters {
            w_voltage: self.w_voltage,
            w_branch: self.w_branch,
            margin_v_pu: self.margin_v_pu,
            margin_s_frac: self.margin_s_frac,
        }
    }

    fn set_parameters(&mut self, p: Parameters) {
        self.w_voltage = p.w_voltage;
        self.w_branch = p.w_branch;
        self.margin_v_pu = p.margin_v_pu;
        self.margin_s_frac = p.margin_s_frac;
    }

    fn tighten(&mut self, fb: &RoundFeedback) {
        let t = &fb.test;
        let excess = t.violations_total().saturating_sub(fb.threshold) as f64;
        let factor = 1.5 + 0.5 * (excess / f64::from(fb.threshold.max(1))).min(3.0);
        if t.voltage_violations > 0 {
            self.w_voltage = (self.w_voltage * factor).min(W_MAX);
            self.margin_v_pu = (self.margin_v_pu + V_MARGIN_STEP_PU).min(V_MARGIN_MAX_PU);
        }
        if t.branch_violations > 0 {
            self.w_branch = (self.w_branch * factor).min(W_MAX);
            self.margin_s_frac = (self.margin_s_frac + S_MARGIN_STEP_FRAC).min(S_MARGIN_MAX_FRAC);
        }
    }

    fn relax(&mut self, fb: &RoundFeedback) {
        if fb.test.voltage_violations == 0 {
            self.w_voltage *= RELAX_FACTOR;
        }
        if fb.test.branch_violations == 0 {
            self.w_branch *= RELAX_FACTOR;
        }
        self.last_good_cost_k = Some(fb.test.cost_k);
    }
}

/// The rule-based designer. Stateless: every answer is computed from the history.
#[derive(Clone, Debug, Default)]
pub struct OfflineDesigner;

impl OfflineDesigner {
    pub fn new() -> Self {
        OfflineDesigner
    }

    fn plan(history: &[RoundFeedback]) -> Plan {
        history.iter().fold(Plan::initial(), Plan::after)
    }
}

impl Designer for OfflineDesigner {
    fn label(&self) -> String {
        OFFLINE_LABEL.to_string()
    }

    fn answer(&mut self, req: &DesignRequest) -> Result<String, LlmError> {
        let plan = Self::plan(req.history);
        let (w_v, w_s) = (num(plan.w_voltage), num(plan.w_branch));
        let lo = shifted("v_min", "+", plan.margin_v_pu);
        let hi = shifted("v_max", "-", plan.margin_v_pu);
        let v_ref = num(V_REF_PU);
        let below = plan
            .shape
            .formula(&format!("max({lo} - v, 0)"), &v_ref, "v < v_min");
        let above = plan
            .shape
            .formula(&format!("max(v - {hi}, 0)"), &v_ref, "v > v_max");
        let voltage = format!("{w_v} * ({below} + {above})");
        let s_lim = if plan.margin_s_frac > 0.0 {
            format!("({} * s_max)", num(1.0 - plan.margin_s_frac))
        } else {
            "s_max".to_string()
        };
        let s_ref = format!("({} * s_max)", num(S_REF_FRAC));
        let branch_x = plan
            .shape
            .formula(&format!("max(s - {s_lim}, 0)"), &s_ref, "s > s_max");
        let branch = format!("{w_s} * ({branch_x})");
        let rationale = |what: &str, w: &str, margin: String| {
            format!(
                "{OFFLINE_LABEL}: {}, {what}, weight {w}{margin}; {}.",
                plan.shape.describe(),
                plan.reason
            )
        };
        let v_margin = if plan.margin_v_pu > 0.0 {
            format!(", starting {} pu inside the band", num(plan.margin_v_pu))
        } else {
            String::new()
        };
        let s_margin = if plan.margin_s_frac > 0.0 {
            format!(
                ", starting at {} % of S_max",
                num(100.0 * (1.0 - plan.margin_s_frac))
            )
        } else {
            String::new()
        };
        let design = PenaltyDesign {
            voltage_penalty: PenaltySpec {
                formula: voltage,
                rationale: rationale(
                    "zero inside the voltage band, growing below v_min and above v_max",
                    &w_v,
                    v_margin,
                ),
            },
            branch_penalty: PenaltySpec {
                formula: branch,
                rationale: rationale(
                    "zero below the branch capacity, growing above it",
                    &w_s,
                    s_margin,
                ),
            },
        };
        let mut text = String::new();
        let _ = writeln!(
            text,
            "{OFFLINE_LABEL}, round {}: stage {}.",
            req.history.len() + 1,
            plan.stage.name()
        );
        let _ = writeln!(text, "```json");
        // A json! value of strings always serializes.
        let _ = writeln!(
            text,
            "{}",
            serde_json::to_string_pretty(&design).unwrap_or_default()
        );
        let _ = write!(text, "```");
        Ok(text)
    }
}

/// `name`, or `(name ± margin)` when the margin is not zero.
fn shifted(name: &str, sign: &str, margin: f64) -> String {
    if margin > 0.0 {
        format!("({name} {sign} {})", num(margin))
    } else {
        name.to_string()
    }
}

/// A number with at most 4 significant digits, as the formula shows it.
fn num(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return "0".into();
    }
    let digits = 4 - 1 - x.abs().log10().floor() as i32;
    let scale = 10f64.powi(digits.max(0));
    let rounded = (x * scale).round() / scale;
    format!("{rounded}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_short() {
        assert_eq!(num(2.0), "2");
        assert_eq!(num(0.0025), "0.0025");
        assert_eq!(num(3.375), "3.375");
        assert_eq!(num(1.23456), "1.235");
        assert_eq!(num(12345.6), "12346");
    }
}
