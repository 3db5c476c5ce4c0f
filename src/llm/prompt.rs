//! Prompt templates: the six system-prompt components (SP-1..SP-6) and the five
//! reinforcement-prompt components (RP-1..RP-5) of the paper's Section III.D.
//!
//! A template is plain text with placeholders `{name}`: a `{`, a name of lower-case
//! letters, digits and `_`, and a `}`. Any other brace is literal text (so JSON examples
//! need no escaping); `{{` writes a literal `{` where a placeholder-like word must appear
//! as text. Templates are parsed when they are loaded: a placeholder that the template's
//! part (system or reinforcement) does not define is an error naming file, line and
//! column, never a blank in a prompt.
//!
//! The system prompt is SP-1..SP-6 in order; SP-4 embeds `prompts/penalty-design.md`
//! (the schema document owned by the penalty module) verbatim through `{penalty_design}`,
//! from its first `## ` section on (the title block above it is for maintainers).
//! The reinforcement prompt is RP-1, RP-2 (the "good" or the "bad" text, by the round's
//! label), RP-3, RP-4, RP-5.

use std::path::{Path, PathBuf};

use super::error::LlmError;
use super::template::Template;
use super::{Label, RoundFeedback, ScenarioFacts};

/// The system-prompt files, in prompt order.
pub const SYSTEM_FILES: [&str; 6] = [
    "sp1-role.md",
    "sp2-environment.md",
    "sp3-task.md",
    "sp4-output-format.md",
    "sp5-requirements.md",
    "sp6-rules.md",
];
/// The reinforcement-prompt files; RP-2 has one text per label.
pub const REINFORCEMENT_FILES: [&str; 6] = [
    "rp1-current-functions.md",
    "rp2-evaluation-good.md",
    "rp2-evaluation-bad.md",
    "rp3-training-results.md",
    "rp4-test-results.md",
    "rp5-suggestions.md",
];
/// The penalty JSON schema document, embedded in SP-4 (written by the penalty module).
pub const PENALTY_DOC_FILE: &str = "penalty-design.md";

/// What the system prompt says when the operator gave no request.
const NO_REQUEST: &str = "(none given: the limits above are the requirements)";

/// Placeholders of the system-prompt templates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum SysVar {
    Feeder,
    NBuses,
    NBranches,
    Devices,
    VMinPu,
    VMaxPu,
    SMaxMva,
    DtH,
    DtMin,
    Steps,
    HorizonH,
    BetaR,
    OperatorRequest,
    PenaltyDesign,
}

const SYS_VARS: [(&str, SysVar); 14] = [
    ("feeder", SysVar::Feeder),
    ("n_buses", SysVar::NBuses),
    ("n_branches", SysVar::NBranches),
    ("devices", SysVar::Devices),
    ("v_min_pu", SysVar::VMinPu),
    ("v_max_pu", SysVar::VMaxPu),
    ("s_max_mva", SysVar::SMaxMva),
    ("dt_h", SysVar::DtH),
    ("dt_min", SysVar::DtMin),
    ("steps", SysVar::Steps),
    ("horizon_h", SysVar::HorizonH),
    ("beta_r", SysVar::BetaR),
    ("operator_request", SysVar::OperatorRequest),
    ("penalty_design", SysVar::PenaltyDesign),
];

/// Placeholders of the reinforcement-prompt templates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum RpVar {
    Round,
    VoltageFormula,
    VoltageRationale,
    BranchFormula,
    BranchRationale,
    Label,
    Threshold,
    ViolationsTotal,
    VoltageViolations,
    BranchViolations,
    ConvergedReward,
    CostK,
    VvrMean,
    BvrMean,
}

const RP_VARS: [(&str, RpVar); 14] = [
    ("round", RpVar::Round),
    ("voltage_formula", RpVar::VoltageFormula),
    ("voltage_rationale", RpVar::VoltageRationale),
    ("branch_formula", RpVar::BranchFormula),
    ("branch_rationale", RpVar::BranchRationale),
    ("label", RpVar::Label),
    ("threshold", RpVar::Threshold),
    ("violations_total", RpVar::ViolationsTotal),
    ("voltage_violations", RpVar::VoltageViolations),
    ("branch_violations", RpVar::BranchViolations),
    ("converged_reward", RpVar::ConvergedReward),
    ("cost_k", RpVar::CostK),
    ("vvr_mean", RpVar::VvrMean),
    ("bvr_mean", RpVar::BvrMean),
];

/// The placeholder names a system-prompt template may use.
pub fn system_placeholders() -> Vec<&'static str> {
    SYS_VARS.iter().map(|(n, _)| *n).collect()
}

/// The placeholder names a reinforcement-prompt template may use.
pub fn reinforcement_placeholders() -> Vec<&'static str> {
    RP_VARS.iter().map(|(n, _)| *n).collect()
}

/// A loaded, checked set of prompt templates.
#[derive(Clone, Debug)]
pub struct PromptSet {
    source: String,
    system: Vec<Template<SysVar>>,
    rp1: Template<RpVar>,
    rp2_good: Template<RpVar>,
    rp2_bad: Template<RpVar>,
    rp3: Template<RpVar>,
    rp4: Template<RpVar>,
    rp5: Template<RpVar>,
    penalty_doc: String,
}

impl PromptSet {
    /// Loads an operator's copy of the prompts (`--prompts DIR`): every file of
    /// [`SYSTEM_FILES`], [`REINFORCEMENT_FILES`] and [`PENALTY_DOC_FILE`] must be there.
    pub fn load(dir: &Path) -> Result<Self, LlmError> {
        let read = |name: &str| -> Result<(String, String), LlmError> {
            let path: PathBuf = dir.join(name);
            std::fs::read_to_string(&path)
                .map(|text| (path.display().to_string(), text))
                .map_err(|e| LlmError::TemplateRead {
                    path,
                    detail: e.to_string(),
                })
        };
        let mut texts = Vec::new();
        for name in SYSTEM_FILES.iter().chain(REINFORCEMENT_FILES.iter()) {
            texts.push(read(name)?);
        }
        let (_, penalty_doc) = read(PENALTY_DOC_FILE)?;
        let borrowed: Vec<(&str, &str)> = texts
            .iter()
            .map(|(n, t)| (n.as_str(), t.as_str()))
            .collect();
        Self::from_texts(&dir.display().to_string(), &borrowed, penalty_doc)
    }

    /// The prompts shipped with rl2, compiled into the binary (works from any directory).
    pub fn builtin() -> Self {
        let texts: [(&str, &str); 12] = [
            ("sp1-role.md", include_str!("../../prompts/sp1-role.md")),
            (
                "sp2-environment.md",
                include_str!("../../prompts/sp2-environment.md"),
            ),
            ("sp3-task.md", include_str!("../../prompts/sp3-task.md")),
            (
                "sp4-output-format.md",
                include_str!("../../prompts/sp4-output-format.md"),
            ),
            (
                "sp5-requirements.md",
                include_str!("../../prompts/sp5-requirements.md"),
            ),
            ("sp6-rules.md", include_str!("../../prompts/sp6-rules.md")),
            (
                "rp1-current-functions.md",
                include_str!("../../prompts/rp1-current-functions.md"),
            ),
            (
                "rp2-evaluation-good.md",
                include_str!("../../prompts/rp2-evaluation-good.md"),
            ),
            (
                "rp2-evaluation-bad.md",
                include_str!("../../prompts/rp2-evaluation-bad.md"),
            ),
            (
                "rp3-training-results.md",
                include_str!("../../prompts/rp3-training-results.md"),
            ),
            (
                "rp4-test-results.md",
                include_str!("../../prompts/rp4-test-results.md"),
            ),
            (
                "rp5-suggestions.md",
                include_str!("../../prompts/rp5-suggestions.md"),
            ),
        ];
        let doc = include_str!("../../prompts/penalty-design.md").to_string();
        // The shipped templates are parsed by the unit test `builtin_prompts_parse`.
        Self::from_texts("builtin", &texts, doc).expect("shipped prompt templates parse")
    }

    /// `texts` holds the system files then the reinforcement files, in the order of
    /// [`SYSTEM_FILES`] and [`REINFORCEMENT_FILES`], as (name for errors, text).
    fn from_texts(
        source: &str,
        texts: &[(&str, &str)],
        penalty_doc: String,
    ) -> Result<Self, LlmError> {
        let (sys, rp) = texts.split_at(SYSTEM_FILES.len());
        let system = sys
            .iter()
            .map(|(n, t)| Template::parse(n, t, &SYS_VARS))
            .collect::<Result<Vec<_>, _>>()?;
        let mut rps = rp
            .iter()
            .map(|(n, t)| Template::parse(n, t, &RP_VARS))
            .collect::<Result<Vec<_>, _>>()?
            .into_iter();
        let mut next = || rps.next().expect("six reinforcement templates");
        Ok(PromptSet {
            source: source.to_string(),
            system,
            rp1: next(),
            rp2_good: next(),
            rp2_bad: next(),
            rp3: next(),
            rp4: next(),
            rp5: next(),
            penalty_doc,
        })
    }

    /// Where the templates came from: "builtin" or the directory given to [`load`](Self::load).
    pub fn source(&self) -> &str {
        &self.source
    }

    /// The system prompt (SP-1..SP-6) for a scenario and the operator's free-text request.
    pub fn system(&self, facts: &ScenarioFacts, request: &str) -> String {
        let value = |v: SysVar| -> String {
            match v {
                SysVar::Feeder => facts.feeder.clone(),
                SysVar::NBuses => facts.n_buses.to_string(),
                SysVar::NBranches => facts.n_branches.to_string(),
                SysVar::Devices => device_list(&facts.devices),
                SysVar::VMinPu => facts.v_min_pu.to_string(),
                SysVar::VMaxPu => facts.v_max_pu.to_string(),
                SysVar::SMaxMva => facts.s_max_mva.to_string(),
                SysVar::DtH => facts.dt_h.to_string(),
                SysVar::DtMin => (facts.dt_h * 60.0).to_string(),
                SysVar::Steps => facts.steps.to_string(),
                SysVar::HorizonH => (facts.dt_h * facts.steps as f64).to_string(),
                SysVar::BetaR => facts.beta_r.to_string(),
                SysVar::OperatorRequest => match request.trim() {
                    "" => NO_REQUEST.to_string(),
                    r => r.to_string(),
                },
                SysVar::PenaltyDesign => schema_body(&self.penalty_doc).to_string(),
            }
        };
        let parts: Vec<String> = self.system.iter().map(|t| t.render(value)).collect();
        parts.join("\n\n") + "\n"
    }

    /// The reinforcement prompt (RP-1..RP-5) after a round.
    pub fn reinforcement(&self, fb: &RoundFeedback) -> String {
        let value = |v: RpVar| -> String {
            match v {
                RpVar::Round => fb.round.to_string(),
                RpVar::VoltageFormula => fb.design.voltage_penalty.formula.clone(),
                RpVar::VoltageRationale => fb.design.voltage_penalty.rationale.clone(),
                RpVar::BranchFormula => fb.design.branch_penalty.formula.clone(),
                RpVar::BranchRationale => fb.design.branch_penalty.rationale.clone(),
                RpVar::Label => fb.label.to_string(),
                RpVar::Threshold => fb.threshold.to_string(),
                RpVar::ViolationsTotal => fb.test.violations_total().to_string(),
                RpVar::VoltageViolations => fb.test.voltage_violations.to_string(),
                RpVar::BranchViolations => fb.test.branch_violations.to_string(),
                RpVar::ConvergedReward => format!("{:.3}", fb.converged_reward),
                RpVar::CostK => format!("{:.3}", fb.test.cost_k),
                RpVar::VvrMean => format!("{:.4}", fb.test.vvr_mean),
                RpVar::BvrMean => format!("{:.4}", fb.test.bvr_mean),
            }
        };
        let rp2 = match fb.label {
            Label::Good => &self.rp2_good,
            Label::Bad => &self.rp2_bad,
        };
        let parts: Vec<String> = [&self.rp1, rp2, &self.rp3, &self.rp4, &self.rp5]
            .iter()
            .map(|t| t.render(value))
            .collect();
        parts.join("\n\n") + "\n"
    }
}

/// The schema document from its first `## ` section on: its title and the note to
/// maintainers above the first section are not for the model.
fn schema_body(doc: &str) -> &str {
    let body = if doc.starts_with("## ") {
        doc
    } else {
        doc.find("\n## ").map_or(doc, |i| &doc[i + 1..])
    };
    body.trim()
}

/// One device per line, as a Markdown list.
fn device_list(devices: &str) -> String {
    devices
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .map(|l| {
            if l.starts_with("- ") {
                l.to_string()
            } else {
                format!("- {l}")
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_prompts_parse() {
        let p = PromptSet::builtin();
        assert_eq!(p.source(), "builtin");
        assert_eq!(p.system.len(), SYSTEM_FILES.len());
    }

    #[test]
    fn reinforcement_names_are_not_system_names() {
        assert!(Template::parse("s.md", "{cost_k}", &SYS_VARS).is_err());
        assert!(Template::parse("r.md", "{v_min_pu}", &RP_VARS).is_err());
    }

    #[test]
    fn the_schema_title_block_is_left_out() {
        assert_eq!(schema_body("# T\nnote\n\n## A\nx\n"), "## A\nx");
        assert_eq!(schema_body("## A\nx"), "## A\nx");
        assert_eq!(schema_body("plain text"), "plain text");
    }

    #[test]
    fn devices_become_a_list() {
        assert_eq!(
            device_list("DG at bus 18\n\n- PV at bus 22\n"),
            "- DG at bus 18\n- PV at bus 22"
        );
    }

    #[test]
    fn readme_documents_every_placeholder() {
        let readme = include_str!("../../prompts/README.md");
        for name in system_placeholders()
            .into_iter()
            .chain(reinforcement_placeholders())
        {
            assert!(
                readme.contains(&format!("`{{{name}}}`")),
                "prompts/README.md lacks {{{name}}}"
            );
        }
    }
}
