//! The report job: every training's `seed_run.json` and the MISOCP's `summary.json`,
//! read back from disk whichever executor made them, into Table III (Markdown, CSV),
//! the figures and `results.json` (written last: the job's done marker). Reading the
//! results from their files, also after a local run, is what makes a local and a
//! Slurm campaign print the same bytes.

use std::path::PathBuf;
use std::sync::Arc;

use crate::env::policy::{run_day, IdlePolicy, Policy, RulePolicy};
use crate::env::{DayMetrics, Scenario};
use crate::refine::persist::{read_json, write_atomic, write_json};
use crate::refine::{RefineError, RoundRecord};
use crate::report::{self, TableRow};

use super::campaign::Campaign;
use super::comparators::{MpcRun, OptimaSummary};
use super::jobs::{DesignRuns, SeedRun};
use super::plan::{CampaignSettings, Task, SAC_LAG_ROW};
use super::versus;
use super::{feeder_label, read_rounds, ReproduceOutcome};

/// Writes the tables, figures and results.json of a campaign whose jobs are done.
pub fn report(campaign: &Campaign) -> Result<ReproduceOutcome, RefineError> {
    let plan = &campaign.plan;
    let cfg = &plan.settings;
    let scenario = &campaign.scenario;
    let missing: Vec<PathBuf> = plan
        .jobs
        .iter()
        .filter(|j| j.task != Task::Report && !j.is_done())
        .map(|j| j.result.clone())
        .collect();
    missing_results(&missing, cfg)?;
    let rounds = read_rounds(&cfg.run_dir)?;
    let mut designs: Vec<DesignRuns> = Vec::new();
    let mut missing: Vec<PathBuf> = Vec::new();
    for job in &plan.jobs {
        let Task::Train { row, round, .. } = &job.task else {
            continue;
        };
        if !designs.iter().any(|d| &d.name == row) {
            let record = rounds.get(round - 1).ok_or_else(|| {
                RefineError::Campaign(format!(
                    "job `{}` trains round {round}, but {} holds {} finished rounds",
                    job.id,
                    cfg.run_dir.display(),
                    rounds.len()
                ))
            })?;
            designs.push(DesignRuns {
                name: row.clone(),
                round: record.round,
                design: record.design.clone(),
                lagrangian: (row == SAC_LAG_ROW).then(|| cfg.sac_lag.clone()).flatten(),
                seeds: Vec::new(),
            });
        }
        match read_json::<SeedRun>(&job.result) {
            Ok(run) => {
                let d = designs.iter_mut().find(|d| &d.name == row);
                d.expect("pushed above").seeds.push(run);
            }
            Err(_) => missing.push(job.result.clone()),
        }
    }
    let misocp_job = plan.jobs.iter().find(|j| j.task == Task::Misocp);
    let misocp: Option<serde_json::Value> = match misocp_job {
        Some(job) => match read_json(&job.result) {
            Ok(v) => Some(v),
            Err(_) => {
                missing.push(job.result.clone());
                None
            }
        },
        None => None,
    };
    let optima: Option<OptimaSummary> = match plan.jobs.iter().find(|j| j.task == Task::Optima) {
        Some(job) => read_json(&job.result)
            .map_err(|_| missing.push(job.result.clone()))
            .ok(),
        None => None,
    };
    let mut mpc: Vec<MpcRun> = Vec::new();
    for job in plan
        .jobs
        .iter()
        .filter(|j| matches!(j.task, Task::Mpc { .. }))
    {
        match read_json(&job.result) {
            Ok(run) => mpc.push(run),
            Err(_) => missing.push(job.result.clone()),
        }
    }
    missing_results(&missing, cfg)?;

    let day = scenario.test_day();
    let idle = run_day_metrics(scenario, &mut IdlePolicy, day)?;
    let rule = run_day_metrics(scenario, &mut RulePolicy::default(), day)?;
    let limits = scenario.limits();
    let sys = feeder_label(scenario);
    let mut rows: Vec<TableRow> = designs.iter().map(|d| d.table_row(&sys)).collect();
    rows.extend(designs.iter().filter_map(|d| d.shield_row(&sys)));
    if let Some(m) = &misocp {
        rows.push(misocp_table_row(&sys, m));
    }
    for run in &mpc {
        let mut row = fixed_row(&sys, &versus::mpc_label(run), &run.test.metrics);
        row.note = "rolling horizon to the end of the day, re-solved every step".into();
        rows.push(row);
    }
    rows.push(fixed_row(&sys, "idle policy", &idle));
    rows.push(fixed_row(&sys, "rule policy", &rule));
    let title = format!(
        "Table III — test results on {} ({}), typical day {}, training preset `{}`",
        sys, scenario.name, day, cfg.preset.name
    );
    let mut table = report::markdown(&title, &rows, &plan.command);
    let misocp_ac = misocp
        .as_ref()
        .and_then(|m| misocp_cost_k(m).map(|c| (c, m["vvr_mean"].as_f64().unwrap_or(f64::NAN))));
    let reference = versus::Optima {
        test_k: misocp_ac.map(|c| c.0),
        validation: optima.as_ref(),
    };
    let rule_days = validation_metrics(scenario, &mut RulePolicy::default())?;
    let mut against = versus::design_rows(&designs, &reference);
    against.extend(mpc.iter().map(|run| versus::mpc_row(run, &reference)));
    against.push(versus::day_row(
        "rule policy",
        &rule,
        &rule_days,
        &reference,
        "no learning".into(),
    ));
    against.extend(versus::optimum_row(misocp_ac, &reference));
    table.push_str(&versus::markdown(
        &against,
        scenario.validation_days().len(),
        reference.income_days(),
    ));
    write_atomic(&cfg.out_dir.join("table3.md"), table.as_bytes())?;
    write_atomic(
        &cfg.out_dir.join("table3_optimum.csv"),
        versus::csv(&against).as_bytes(),
    )?;
    write_atomic(
        &cfg.out_dir.join("table3.csv"),
        report::csv(&rows).as_bytes(),
    )?;
    let mut references = vec![(format!("rule policy {:.2} k", rule.cost_k), rule.cost_k)];
    if let Some(c) = misocp.as_ref().and_then(misocp_cost_k) {
        references.insert(0, (format!("MISOCP {c:.2} k"), c));
    }
    let mut per_day: Vec<(String, Vec<f64>)> = Vec::new();
    if let Some(o) = &optima {
        per_day.push((
            "optimum".into(),
            o.days.iter().map(|d| d.ac_cost_k).collect(),
        ));
    }
    for run in &mpc {
        let costs = run.validation.iter().map(|d| d.metrics.cost_k).collect();
        per_day.push((versus::mpc_label(run), costs));
    }
    per_day.push((
        "rule policy".into(),
        rule_days.iter().map(|d| d.cost_k).collect(),
    ));
    write_figures(cfg, &sys, &designs, &rounds, &limits, &references, &per_day)?;

    let mpc_test = |policy: &str| {
        mpc.iter()
            .find(|run| run.policy == policy)
            .map(|run| run.test.metrics.clone())
    };
    let (mpc_persistence, mpc_profile) = (mpc_test("mpc:persistence"), mpc_test("mpc:profile"));
    let outcome = ReproduceOutcome {
        rl2_version: crate::VERSION.to_string(),
        scenario: scenario.name.clone(),
        command: plan.command.clone(),
        preset: cfg.preset.clone(),
        // Relative to the campaign: results.json reads the same in a clone.
        run_dir: super::plan::relative_to(&cfg.out_dir, &cfg.run_dir)
            .display()
            .to_string(),
        seeds: (1..=cfg.seeds).collect(),
        episodes: cfg.episodes,
        designs,
        misocp,
        idle,
        rule,
        mpc_persistence,
        mpc_profile,
        optima,
        mpc,
        against_optimum: against,
        table3: rows,
    };
    let results = plan
        .jobs
        .iter()
        .find(|j| j.task == Task::Report)
        .map_or_else(
            || cfg.out_dir.join(super::plan::RESULTS_FILE),
            |j| j.result.clone(),
        );
    write_json(&results, &outcome)?;
    Ok(outcome)
}

/// An error naming every result the report lacks, if any.
fn missing_results(missing: &[PathBuf], cfg: &CampaignSettings) -> Result<(), RefineError> {
    if missing.is_empty() {
        return Ok(());
    }
    let files: Vec<String> = missing.iter().map(|p| p.display().to_string()).collect();
    Err(RefineError::Campaign(format!(
        "the report needs every job's result, and these are missing or unreadable: {}; \
         `rl2 reproduce --status {}` shows which jobs are left",
        files.join(", "),
        cfg.out_dir.display()
    )))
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

/// A policy on every validation day, in the scenario's order.
fn validation_metrics(
    scenario: &Arc<Scenario>,
    policy: &mut dyn Policy,
) -> Result<Vec<DayMetrics>, RefineError> {
    let mut out = Vec::new();
    for &d in scenario.validation_days() {
        out.push(run_day_metrics(scenario, policy, d)?);
    }
    Ok(out)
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
    cfg: &CampaignSettings,
    sys: &str,
    designs: &[DesignRuns],
    rounds: &[RoundRecord],
    limits: &crate::penalty::Limits,
    references: &[(String, f64)],
    per_day: &[(String, Vec<f64>)],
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

    let mut vseries = series(|s| &s.validation_cost_k);
    vseries.extend(
        per_day
            .iter()
            .map(|(name, c)| (name.clone(), vec![c.clone()])),
    );
    let vcost = report::training_chart(
        &format!("Validation days on {sys}: operating cost"),
        "validation day (1 = 2016-01-10, then every 12th day)",
        "operating cost per day (k)",
        &vseries,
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
    cfg: &CampaignSettings,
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
