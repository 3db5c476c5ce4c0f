//! Algorithm 1, round by round, with persistence and resume.

use std::path::PathBuf;
use std::sync::Arc;

use crate::env::Scenario;
use crate::llm::{self, Designer, DialogueLine, Label, Message, PromptSet, Role, RoundFeedback};
use crate::penalty::VerifyOptions;
use crate::sac::Preset;

use super::persist::{read_json, write_atomic, write_json, RunDir};
use super::record::{RoundRecord, RunRecord, TestRecord};
use super::round_training::{train_round, RoundToTrain};
use super::summary::{best_round, summary_markdown};
use super::transcript::DialogueFile;
use super::RefineError;

/// Everything a run needs; `run.json` records it.
#[derive(Clone, Debug)]
pub struct RunConfig {
    pub case_dir: PathBuf,
    pub out_dir: PathBuf,
    pub rounds: usize,
    pub episodes: usize,
    pub seed: u64,
    /// The operator's safety requirements in words.
    pub request: String,
    /// A round is "good" when voltage + branch violation times on the typical day are at
    /// most this (RP-2).
    pub violation_threshold: u32,
    /// Answers per round until one passes self-verification.
    pub max_design_attempts: usize,
    pub prompts_dir: Option<PathBuf>,
    /// SAC hyperparameters, reward shaping and observation of every round's training.
    pub preset: Preset,
    /// Checkpoint the agent every this many episodes (0: only at the end).
    pub checkpoint_every: usize,
    pub command: Vec<String>,
    pub progress: bool,
    /// Continue the run in `out_dir` at its first unfinished round.
    pub resume: bool,
    /// Stop (with `RefineError::Stopped`) once this round is written; tests use it to
    /// interrupt a run the way a kill would, between rounds.
    pub stop_after_round: Option<usize>,
    /// `(round, episodes)`: stop that round's training after so many episodes, with its
    /// checkpoint written (`RefineError::Stopped`); tests use it to interrupt a run the
    /// way a kill would, in the middle of a round.
    pub stop_training_after: Option<(usize, usize)>,
    /// Also test each round's policy on the scenario's validation days.
    pub validate: bool,
    /// What a preset with demonstrations (`demo_fraction` above 0) learns from; made by
    /// the command that owns the optimiser (`paper::demonstrations`).
    pub demonstrations: Option<Arc<[crate::sac::adn::Demonstration]>>,
}

/// What a run produced.
#[derive(Clone, Debug)]
pub struct RunOutcome {
    pub dir: PathBuf,
    pub rounds: Vec<RoundRecord>,
    pub best_round: Option<usize>,
}

pub(super) fn say(cfg: &RunConfig, msg: &str) {
    if cfg.progress {
        eprintln!("{msg}");
    }
}

/// Both penalties have the same formulas (the rationales may differ: they are words).
fn same_formulas(a: &crate::penalty::PenaltyDesign, b: &crate::penalty::PenaltyDesign) -> bool {
    a.voltage_penalty.formula == b.voltage_penalty.formula
        && a.branch_penalty.formula == b.branch_penalty.formula
}

/// The design of round `k` as `design.json` recorded it, if it did.
fn recorded_design(dir: &RunDir, k: usize) -> Option<crate::penalty::PenaltyDesign> {
    let v: serde_json::Value = read_json(&dir.design(k)).ok()?;
    serde_json::from_value(v.get("design")?.clone()).ok()
}

/// The default operator request when none is given: the paper's safety requirements.
pub const DEFAULT_REQUEST: &str = "Keep every bus voltage within the allowed band and every branch below its capacity at all times, at the lowest operating cost.";

/// Runs (or resumes) the RL2 loop of `cfg` with `designer`.
pub fn run(cfg: &RunConfig, designer: &mut dyn Designer) -> Result<RunOutcome, RefineError> {
    let dir = RunDir::new(&cfg.out_dir);
    let scenario = Arc::new(Scenario::load(&cfg.case_dir)?);
    let limits = scenario.limits();
    let prompts = match &cfg.prompts_dir {
        Some(d) => PromptSet::load(d)?,
        None => PromptSet::builtin(),
    };
    let record = run_record(cfg, &scenario, designer);
    let record = start_or_resume(cfg, &dir, record)?;
    if designer.label() == llm::OFFLINE_LABEL {
        // It plays the paper's stages on the scenario's limits; it cannot read words.
        say(
            cfg,
            &format!(
                "{}: the request is not read; designs and verdicts use the scenario's limits \
                 (v {}–{} pu, s_max {} MVA), recorded in run.json",
                llm::OFFLINE_LABEL,
                limits.v_min_pu,
                limits.v_max_pu,
                limits.s_max_mva
            ),
        );
    }

    // Finished rounds are read back, never recomputed.
    let mut rounds: Vec<RoundRecord> = Vec::new();
    while rounds.len() < cfg.rounds && dir.round_done(rounds.len() + 1) {
        rounds.push(read_json(&dir.round_record(rounds.len() + 1))?);
    }
    let first = rounds.len() + 1;
    let (mut transcript, mut dialogue) = DialogueFile::open(&dir, first, record, cfg.progress)?;
    if dialogue.is_empty() {
        let facts = scenario_facts(&scenario);
        let system = Message::system(prompts.system(&facts, &cfg.request));
        transcript.append(&DialogueLine::message(1, 0, system.clone()))?;
        dialogue.push(system);
    }
    let options = VerifyOptions::default();
    let mut history: Vec<RoundFeedback> = rounds.iter().map(feedback_of).collect();
    if first > 1 {
        say(cfg, &format!("resuming at round {first} of {}", cfg.rounds));
    }

    for k in first..=cfg.rounds {
        say(
            cfg,
            &format!("round {k}/{}: designing ({})", cfg.rounds, designer.label()),
        );
        let before = dialogue.len();
        let ask = llm::RoundAsk {
            round: k,
            history: &history,
            limits: &limits,
            max_attempts: cfg.max_design_attempts,
            options: &options,
        };
        let design = llm::design_round(designer, &mut dialogue, &ask, &mut transcript).map_err(
            |source| RefineError::Design {
                round: k,
                dialogue: transcript.path().clone(),
                run_dir: cfg.out_dir.clone(),
                source: Box::new(source),
            },
        )?;
        let attempt = dialogue[before..]
            .iter()
            .filter(|m| m.role == Role::Assistant)
            .count();
        // Read before design.json is written again below: a round killed mid-training
        // continues only with the design it was training.
        let same_as_interrupted =
            recorded_design(&dir, k).is_some_and(|d| same_formulas(&d, &design));
        write_json(
            &dir.design(k),
            &serde_json::json!({
                "rl2_version": crate::VERSION,
                "scenario": scenario.name,
                "seed": cfg.seed,
                "round": k,
                "designer": designer.label(),
                "design": design,
            }),
        )?;
        // The same design, seed and budget as an earlier round train the same agent
        // (training is deterministic): its results are that round's, without the
        // minutes of training again. A designer that holds its best design (the offline
        // one does) would otherwise spend every remaining round on a known answer.
        let same = rounds.iter().find(|r| {
            same_formulas(&r.design, &design) && r.seed == cfg.seed && r.episodes == cfg.episodes
        });
        let rec = match same {
            Some(earlier) => {
                say(
                    cfg,
                    &format!(
                        "round {k}/{}: the design of round {} again, with the same seed and \
                         episodes: its training and tests are reused",
                        cfg.rounds, earlier.round
                    ),
                );
                let mut test: TestRecord = read_json(&dir.test(earlier.round))?;
                test.round = k;
                test.design = design.clone();
                write_json(&dir.test(k), &test)?;
                // This round's own words with the earlier round's figures; it trained for
                // no time.
                RoundRecord {
                    round: k,
                    design_attempts: attempt,
                    design: design.clone(),
                    train_seconds: 0.0,
                    same_training_as_round: Some(earlier.round),
                    ..earlier.clone()
                }
            }
            None => train_round(
                cfg,
                &scenario,
                &dir,
                RoundToTrain {
                    k,
                    design: &design,
                    designer: designer.label(),
                    attempt,
                    same_as_interrupted,
                },
            )?,
        };
        say(
            cfg,
            &format!(
                "round {k}/{}: cost {:.3} k, VVR {:.2e}, violations {} (V) + {} (branch) → {}",
                cfg.rounds,
                rec.test.cost_k,
                rec.test.vvr_mean,
                rec.test.voltage_violations,
                rec.test.branch_violations,
                rec.label
            ),
        );

        let feedback = feedback_of(&rec);
        let reinforcement = prompts.reinforcement(&feedback);
        let reinforcement = Message::user(reinforcement);
        transcript.append(&DialogueLine::message(k, attempt, reinforcement.clone()))?;
        dialogue.push(reinforcement);
        write_json(&dir.round_record(k), &rec)?;
        history.push(feedback);
        rounds.push(rec);
        write_summary(&dir, &scenario, designer.label().as_str(), &rounds, &limits)?;
        if cfg.stop_after_round == Some(k) && k < cfg.rounds {
            return Err(RefineError::Stopped {
                after_round: k,
                in_round: None,
            });
        }
    }
    // The round table is the command's result: the caller prints it (once, on stdout).
    write_summary(&dir, &scenario, designer.label().as_str(), &rounds, &limits)?;
    Ok(RunOutcome {
        dir: cfg.out_dir.clone(),
        best_round: best_round(&rounds).map(|r| r.round),
        rounds,
    })
}

fn run_record(cfg: &RunConfig, scenario: &Scenario, designer: &dyn Designer) -> RunRecord {
    RunRecord {
        rl2_version: crate::VERSION.to_string(),
        command: cfg.command.clone(),
        case_dir: cfg.case_dir.display().to_string(),
        scenario: scenario.name.clone(),
        seed: cfg.seed,
        rounds: cfg.rounds,
        episodes: cfg.episodes,
        violation_threshold: cfg.violation_threshold,
        max_design_attempts: cfg.max_design_attempts,
        designer: designer.label(),
        request: cfg.request.clone(),
        prompts: cfg
            .prompts_dir
            .as_ref()
            .map_or("built-in".to_string(), |d| d.display().to_string()),
        preset: serde_json::to_value(&cfg.preset).unwrap_or(serde_json::Value::Null),
        limits: Some(scenario.limits()),
        structured_output: Vec::new(),
    }
}

/// A new run writes run.json; a resumed one checks that it continues the same experiment
/// (the designer may differ: an operator may change the model or the endpoint, and the
/// dialogue names who answered each line). Returns the record in force.
fn start_or_resume(
    cfg: &RunConfig,
    dir: &RunDir,
    record: RunRecord,
) -> Result<RunRecord, RefineError> {
    let exists = dir.run_json().is_file();
    match (exists, cfg.resume) {
        (false, false) => write_json(&dir.run_json(), &record).map(|()| record),
        (false, true) => Err(RefineError::Resume(format!(
            "{} is not an rl2 run directory (it has no run.json)",
            dir.root.display()
        ))),
        (true, false) => Err(RefineError::Resume(format!(
            "{} already holds a run; pass --resume to continue it or choose another --out",
            dir.root.display()
        ))),
        (true, true) => {
            let old: RunRecord = read_json(&dir.run_json())?;
            let same = old.scenario == record.scenario
                && old.seed == record.seed
                && old.episodes == record.episodes
                && old.violation_threshold == record.violation_threshold;
            if !same {
                return Err(RefineError::Resume(format!(
                    "{} was run with scenario {}, seed {}, {} episodes, threshold {}; this \
                     command asks for {}, {}, {}, {}",
                    dir.run_json().display(),
                    old.scenario,
                    old.seed,
                    old.episodes,
                    old.violation_threshold,
                    record.scenario,
                    record.seed,
                    record.episodes,
                    record.violation_threshold
                )));
            }
            if old.designer != record.designer {
                say(
                    cfg,
                    &format!(
                        "resuming with another designer: {} (the run began with {})",
                        record.designer, old.designer
                    ),
                );
            }
            Ok(old)
        }
    }
}

fn feedback_of(r: &RoundRecord) -> RoundFeedback {
    RoundFeedback {
        round: r.round,
        design: r.design.clone(),
        label: if r.is_good() { Label::Good } else { Label::Bad },
        threshold: r.violation_threshold,
        converged_reward: r.converged_reward,
        test: llm::TestFigures {
            cost_k: r.test.cost_k,
            vvr_mean: r.test.vvr_mean,
            bvr_mean: r.test.bvr_mean,
            voltage_violations: r.test.voltage_violations,
            branch_violations: r.test.branch_violations,
        },
    }
}

/// The facts of the scenario that the system prompt states (SP-2, SP-3).
pub fn scenario_facts(s: &Scenario) -> llm::ScenarioFacts {
    let mut devices = String::new();
    for d in s.dgs() {
        devices.push_str(&format!(
            "- diesel generator at bus {}: P {}–{} MW, Q {}–{} MVAr, ramp ±{} MW per step, {} per kWh\n",
            d.bus_id, d.p_min_mw, d.p_max_mw, d.q_min_mvar, d.q_max_mvar, d.ramp_mw_per_step, d.cost_per_kwh
        ));
    }
    for p in s.pvs() {
        devices.push_str(&format!(
            "- PV inverter at bus {}: {} MVA, active power as available, reactive power controllable within the inverter circle\n",
            p.bus_id, p.s_max_mva
        ));
    }
    for b in s.batteries() {
        devices.push_str(&format!(
            "- battery at bus {}: P {}–{} MW (positive = discharge), {} MWh, SOC {}–{}, efficiency {}\n",
            b.bus_id, b.p_min_mw, b.p_max_mw, b.energy_mwh, b.soc_min_frac, b.soc_max_frac, b.efficiency
        ));
    }
    let limits = s.limits();
    llm::ScenarioFacts {
        feeder: s.name.clone(),
        n_buses: s.network.n_buses(),
        n_branches: s.network.branches.iter().filter(|b| b.in_service).count(),
        devices: devices.trim_end().to_string(),
        v_min_pu: limits.v_min_pu,
        v_max_pu: limits.v_max_pu,
        s_max_mva: limits.s_max_mva,
        dt_h: s.dt_h,
        steps: s.steps,
        beta_r: s.beta_r,
    }
}

fn write_summary(
    dir: &RunDir,
    scenario: &Scenario,
    designer: &str,
    rounds: &[RoundRecord],
    limits: &crate::penalty::Limits,
) -> Result<(), RefineError> {
    let md = summary_markdown(&format!("RL2 run on {}", scenario.name), designer, rounds);
    write_atomic(&dir.summary_md(), md.as_bytes())?;
    let svg = super::figures::penalty_figure(rounds, limits)?;
    write_atomic(&dir.penalties_svg(), svg.as_bytes())
}
