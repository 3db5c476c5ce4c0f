//! The paper's experiments (Section IV.C): the initial, an intermediate and the final
//! design of an RL2 run, each trained with several seeds and tested on the typical day
//! and the validation days; the MISOCP optimum checked with the AC power flow; the idle
//! and rule policies as floors; beside them SAC-Lagrangian, which learns its penalty
//! weight instead of taking a designed one (the Fin. row's preset otherwise). Writes
//! Table III (Markdown, CSV), the Fig. 4/5-style training curves, the validation-day
//! figure, the Fig. 3-style penalty figure and SAC-Lag's λ and VVR over training.
//!
//! This module sits above `refine`, `baseline` and `report`: it only orchestrates them.

mod jobs;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::Serialize;

use crate::baseline;
use crate::env::policy::{run_day, IdlePolicy, Policy, RulePolicy};
use crate::env::{DayMetrics, Scenario};
use crate::refine::persist::{read_json, write_atomic, write_json};
use crate::refine::{RefineError, RoundRecord};
use crate::report::{self, TableRow};

pub use jobs::{DesignRuns, Row, SeedRun, ShieldedRun, SHIELDED_DESIGN};

/// What `rl2 reproduce` needs.
#[derive(Clone, Debug)]
pub struct ReproduceConfig {
    pub case_dir: PathBuf,
    /// The RL2 run whose rounds give the Init., Mid. and Fin. designs.
    pub run_dir: PathBuf,
    pub out_dir: PathBuf,
    pub seeds: u64,
    pub episodes: usize,
    /// Worker threads (seeds run in parallel); each training is single-threaded.
    pub threads: usize,
    pub solve_misocp: bool,
    pub misocp_time_limit_s: f64,
    pub command: String,
    pub progress: bool,
    /// The training preset of every seed run (and of the RL2 run when reproduce starts it).
    pub preset: crate::sac::Preset,
    /// The SAC-Lag row's constraint (`None`: no such row).
    pub sac_lag: Option<crate::sac::LagrangianConfig>,
}

/// Everything `reproduce` measured, as written to `results.json`.
#[derive(Clone, Debug, Serialize)]
pub struct ReproduceOutcome {
    pub rl2_version: String,
    pub scenario: String,
    pub command: String,
    /// The training preset of every seed run.
    pub preset: crate::sac::Preset,
    pub run_dir: String,
    pub seeds: Vec<u64>,
    pub episodes: usize,
    pub designs: Vec<DesignRuns>,
    pub misocp: Option<serde_json::Value>,
    pub idle: DayMetrics,
    pub rule: DayMetrics,
}

/// The rounds used as Init., Mid. and Fin.: the first, the middle and the last round
/// (fewer rows when the run has fewer than three rounds).
pub fn pick_designs(rounds: &[RoundRecord]) -> Vec<(&'static str, &RoundRecord)> {
    match rounds.len() {
        0 => Vec::new(),
        1 => vec![("Fin.", &rounds[0])],
        2 => vec![("Init.", &rounds[0]), ("Fin.", &rounds[1])],
        n => vec![
            ("Init.", &rounds[0]),
            ("Mid.", &rounds[(n - 1) / 2]),
            ("Fin.", &rounds[n - 1]),
        ],
    }
}

/// Reads the finished rounds of a run directory in order.
pub fn read_rounds(run_dir: &Path) -> Result<Vec<RoundRecord>, RefineError> {
    let run = crate::refine::persist::RunDir::new(run_dir);
    let mut rounds = Vec::new();
    while run.round_done(rounds.len() + 1) {
        rounds.push(read_json(&run.round_record(rounds.len() + 1))?);
    }
    if rounds.is_empty() {
        return Err(RefineError::Resume(format!(
            "{} holds no finished round (round-01/round.json)",
            run_dir.display()
        )));
    }
    Ok(rounds)
}

fn feeder_label(s: &Scenario) -> String {
    format!("{}-bus", s.network.n_buses())
}

/// Runs the whole experiment and writes its tables and figures into `cfg.out_dir`.
pub fn reproduce(cfg: &ReproduceConfig) -> Result<ReproduceOutcome, RefineError> {
    let scenario = Arc::new(Scenario::load(&cfg.case_dir)?);
    let limits = scenario.limits();
    let rounds = read_rounds(&cfg.run_dir)?;
    let mut picked: Vec<Row<'_>> = pick_designs(&rounds)
        .into_iter()
        .map(|(name, round)| Row {
            name,
            round,
            preset: cfg.preset.clone(),
        })
        .collect();
    if let (Some(lag), Some(fin)) = (&cfg.sac_lag, rounds.last()) {
        let mut preset = cfg.preset.clone();
        preset.sac.lagrangian = Some(lag.clone());
        picked.push(Row {
            name: "SAC-Lag",
            round: fin,
            preset,
        });
    }
    let seeds: Vec<u64> = (1..=cfg.seeds).collect();
    let designs = jobs::run_all(&scenario, &limits, &picked, &seeds, cfg)?;

    let day = scenario.test_day();
    let idle = run_day_metrics(&scenario, &mut IdlePolicy, day)?;
    let rule = run_day_metrics(&scenario, &mut RulePolicy::default(), day)?;
    let misocp = if cfg.solve_misocp {
        Some(misocp_row(&scenario, day, cfg))
    } else {
        None
    };

    let sys = feeder_label(&scenario);
    let mut rows: Vec<TableRow> = designs.iter().map(|d| d.table_row(&sys)).collect();
    rows.extend(designs.iter().filter_map(|d| d.shield_row(&sys)));
    if let Some(m) = &misocp {
        rows.push(misocp_table_row(&sys, m));
    }
    rows.push(fixed_row(&sys, "idle policy", &idle));
    rows.push(fixed_row(&sys, "rule policy", &rule));
    let title = format!(
        "Table III — test results on {} ({}), typical day {}, training preset `{}`",
        sys, scenario.name, day, cfg.preset.name
    );
    write_atomic(
        &cfg.out_dir.join("table3.md"),
        report::markdown(&title, &rows, &cfg.command).as_bytes(),
    )?;
    write_atomic(
        &cfg.out_dir.join("table3.csv"),
        report::csv(&rows, &cfg.command).as_bytes(),
    )?;
    let mut references = vec![(format!("rule policy {:.2} k", rule.cost_k), rule.cost_k)];
    if let Some(c) = misocp.as_ref().and_then(misocp_cost_k) {
        references.insert(0, (format!("MISOCP {c:.2} k"), c));
    }
    write_figures(cfg, &sys, &designs, &rounds, &limits, &references)?;

    let outcome = ReproduceOutcome {
        rl2_version: crate::VERSION.to_string(),
        scenario: scenario.name.clone(),
        command: cfg.command.clone(),
        preset: cfg.preset.clone(),
        run_dir: cfg.run_dir.display().to_string(),
        seeds,
        episodes: cfg.episodes,
        designs,
        misocp,
        idle,
        rule,
    };
    write_json(&cfg.out_dir.join("results.json"), &outcome)?;
    Ok(outcome)
}

fn run_day_metrics(
    scenario: &Arc<Scenario>,
    policy: &mut dyn Policy,
    day: crate::env::Day,
) -> Result<DayMetrics, RefineError> {
    let zero = Arc::new(crate::env::FnPenalty(|_v: f64| 0.0, |_s: f64| 0.0));
    let mut env = crate::env::AdnEnv::new(scenario.clone(), zero)?;
    let (m, _) = run_day(&mut env, policy, day)?;
    Ok(m)
}

fn fixed_row(sys: &str, name: &str, m: &DayMetrics) -> TableRow {
    TableRow {
        system: sys.into(),
        design: name.into(),
        cost_k: vec![m.cost_k],
        vvr: vec![m.vvr_mean],
        bvr: vec![m.bvr_mean],
        voltage_violations: vec![f64::from(m.voltage_violations)],
        branch_violations: vec![f64::from(m.branch_violations)],
        note: "no learning".into(),
    }
}

fn misocp_row(
    scenario: &Arc<Scenario>,
    day: crate::env::Day,
    cfg: &ReproduceConfig,
) -> serde_json::Value {
    let dir = cfg.out_dir.join("misocp");
    let mut opts = baseline::RunOptions::default();
    opts.solver.time_limit_s = cfg.misocp_time_limit_s;
    match baseline::run_day(scenario.clone(), day, &dir, &opts) {
        Ok(outcome) if outcome.is_optimal() => outcome.summary_json(),
        Ok(outcome) => {
            let mut v = outcome.summary_json();
            let status = v["status"].as_str().unwrap_or("unknown").to_string();
            v["error"] = serde_json::json!(format!(
                "the solver ended with status {status}, not an optimum"
            ));
            v
        }
        Err(e) => serde_json::json!({ "status": "not solved", "error": e.to_string() }),
    }
}

/// The AC cost of an optimal MISOCP result, if it is one.
fn misocp_cost_k(m: &serde_json::Value) -> Option<f64> {
    let optimal = m.get("optimal").and_then(serde_json::Value::as_bool) == Some(true);
    m.get("ac_cost_k")
        .and_then(serde_json::Value::as_f64)
        .filter(|_| optimal)
}

fn misocp_table_row(sys: &str, m: &serde_json::Value) -> TableRow {
    let num = |k: &str| m.get(k).and_then(serde_json::Value::as_f64);
    match misocp_cost_k(m) {
        Some(ac) => TableRow {
            system: sys.into(),
            design: "MISOCP".into(),
            cost_k: vec![ac],
            vvr: num("vvr_mean").into_iter().collect(),
            bvr: num("bvr_mean").into_iter().collect(),
            voltage_violations: num("voltage_violations").into_iter().collect(),
            branch_violations: num("branch_violations").into_iter().collect(),
            note: format!(
                "AC re-check of the optimum; solver objective {:.3} k, largest cone gap {:.1e}",
                num("objective_k").unwrap_or(f64::NAN),
                num("max_cone_gap").unwrap_or(f64::NAN)
            ),
        },
        None => TableRow {
            system: sys.into(),
            design: "MISOCP".into(),
            note: format!(
                "not solved: {}",
                m.get("error").and_then(|e| e.as_str()).unwrap_or("unknown")
            ),
            ..Default::default()
        },
    }
}

fn write_figures(
    cfg: &ReproduceConfig,
    sys: &str,
    designs: &[DesignRuns],
    rounds: &[RoundRecord],
    limits: &crate::penalty::Limits,
    references: &[(String, f64)],
) -> Result<(), RefineError> {
    let smooth = (cfg.episodes / 25).max(1);
    let series = |f: fn(&SeedRun) -> &Vec<f64>| -> Vec<(String, Vec<Vec<f64>>)> {
        designs
            .iter()
            .map(|d| {
                (
                    d.name.clone(),
                    d.seeds.iter().map(|s| f(s).clone()).collect(),
                )
            })
            .collect()
    };
    let cost = report::training_chart(
        &format!("Training on {sys}: operating cost per episode"),
        "episode",
        "operating cost per day (k)",
        &series(|s| &s.episode_cost_k),
        smooth,
    );
    let vvr = report::training_chart(
        &format!("Training on {sys}: voltage violation rate per episode"),
        "episode",
        "VVR (step mean)",
        &series(|s| &s.episode_vvr),
        smooth,
    );
    let evaluation: Vec<report::SeedEvaluations> = designs
        .iter()
        .map(|d| {
            let seeds = d.seeds.iter().map(|s| s.evaluation_test_cost_k.clone());
            (d.name.clone(), seeds.collect())
        })
        .collect();
    let test_cost = report::evaluation_chart(
        &format!(
            "Training on {sys}: test-day cost of the deterministic policy ({})",
            cfg.preset.name
        ),
        "test-day operating cost (k)",
        &evaluation,
        references,
    );
    write_atomic(
        &cfg.out_dir.join("training.svg"),
        report::render(&[test_cost, cost, vvr]).as_bytes(),
    )?;

    let vcost = report::training_chart(
        &format!("Validation days on {sys}: operating cost"),
        "validation day (1 = 2016-01-10, then every 12th day)",
        "operating cost per day (k)",
        &series(|s| &s.validation_cost_k),
        1,
    );
    let vvvr = report::training_chart(
        &format!("Validation days on {sys}: voltage violation rate"),
        "validation day (1 = 2016-01-10, then every 12th day)",
        "VVR (step mean)",
        &series(|s| &s.validation_vvr),
        1,
    );
    let vfig = report::render(&[vcost, vvvr]);
    write_atomic(&cfg.out_dir.join("validation.svg"), vfig.as_bytes())?;
    let pen = crate::refine::penalty_figure(rounds, limits)?;
    write_atomic(&cfg.out_dir.join("penalties.svg"), pen.as_bytes())?;
    lagrangian_figure(cfg, sys, designs, smooth)
}

/// `lagrangian.svg`: SAC-Lag's λ per episode, and its episode VVR beside the designs'.
fn lagrangian_figure(
    cfg: &ReproduceConfig,
    sys: &str,
    designs: &[DesignRuns],
    smooth: usize,
) -> Result<(), RefineError> {
    let Some(lag) = designs.iter().find(|d| d.lagrangian.is_some()) else {
        return Ok(());
    };
    let budget = lag.lagrangian.as_ref().map_or(f64::NAN, |l| l.cost_limit);
    let lambda = report::training_chart(
        &format!("SAC-Lag on {sys}: Lagrange multiplier λ per episode (budget {budget} per step)"),
        "episode",
        "λ (per unit of VVR + BVR)",
        &[(
            lag.name.clone(),
            lag.seeds.iter().map(|s| s.episode_lambda.clone()).collect(),
        )],
        smooth,
    );
    let vvr_series: Vec<(String, Vec<Vec<f64>>)> = designs
        .iter()
        .filter(|d| d.name == "Fin." || d.lagrangian.is_some())
        .map(|d| {
            let seeds = d.seeds.iter().map(|s| s.episode_vvr.clone());
            (d.name.clone(), seeds.collect())
        })
        .collect();
    let vvr = report::training_chart(
        &format!("SAC-Lag on {sys}: voltage violation rate per episode"),
        "episode",
        "VVR (step mean)",
        &vvr_series,
        smooth,
    );
    let fig = report::render(&[lambda, vvr]);
    write_atomic(&cfg.out_dir.join("lagrangian.svg"), fig.as_bytes())
}
