use std::fs;

use super::*;
use crate::baseline::input::{BessData, BranchData, BusData, DgData, PvData};
use crate::baseline::scip::{pyscipopt_available, solve, SolveStatus, SolverChoice, SolverOptions};
use crate::baseline::solution::read_solution;

fn bus(id: u32) -> BusData {
    BusData {
        id,
        gs_mw: 0.0,
        bs_mvar: 0.0,
    }
}

/// `[step][bus]` loads: each bus's base times the step's factor.
fn bus_loads(base: &[f64], factors: &[f64]) -> Vec<Vec<f64>> {
    factors
        .iter()
        .map(|f| base.iter().map(|b| b * f).collect())
        .collect()
}

const TINY_P_MW: [f64; 3] = [0.0, 1.0, 0.8];
const TINY_Q_MVAR: [f64; 3] = [0.0, 0.5, 0.3];
const TINY_FACTORS: [f64; 4] = [0.8, 1.0, 1.0, 0.7];

fn line(from: usize, to: usize, r_pu: f64, x_pu: f64) -> BranchData {
    BranchData {
        from,
        to,
        r_pu,
        x_pu,
        b_pu: 0.0,
        case_index: 0,
    }
}

/// Slack 1 – 2 – 3, PV at 2, DG and BESS at 3, four steps with a price peak in the middle.
pub(crate) fn tiny_day() -> DayData {
    let steps = 4;
    let buy = vec![0.3, 1.0, 1.0, 0.3];
    DayData {
        case_name: "tiny".into(),
        day: "2016-02-04".into(),
        base_mva: 10.0,
        buses: vec![bus(1), bus(2), bus(3)],
        slack: 0,
        slack_vm_pu: 1.0,
        branches: vec![line(0, 1, 0.01, 0.02), line(2, 1, 0.02, 0.01)],
        dgs: vec![DgData {
            bus: 2,
            p_min_mw: 0.0,
            p_max_mw: 0.8,
            q_min_mvar: -0.4,
            q_max_mvar: 0.6,
            ramp_mw_per_step: 0.2,
            p_initial_mw: 0.0,
            cost_per_kwh: 0.55,
        }],
        pvs: vec![PvData {
            bus: 1,
            s_max_mva: 1.0,
            p_available_mw: vec![0.0, 0.6, 0.9, 0.1],
        }],
        batteries: vec![BessData {
            bus: 2,
            p_min_mw: -0.5,
            p_max_mw: 0.5,
            energy_mwh: 2.0,
            soc_min_frac: 0.1,
            soc_max_frac: 0.9,
            soc_initial_frac: 0.5,
            efficiency: 0.95,
            cost_charge_per_kwh: 0.02,
            cost_discharge_per_kwh: 0.02,
        }],
        steps,
        dt_h: 0.25,
        v_min_pu: 0.95,
        v_max_pu: 1.05,
        s_max_mva: 5.0,
        load_p_mw: bus_loads(&TINY_P_MW, &TINY_FACTORS),
        load_q_mvar: bus_loads(&TINY_Q_MVAR, &TINY_FACTORS),
        sell_price_per_kwh: buy.iter().map(|b| b / 2.0).collect(),
        buy_price_per_kwh: buy,
        step_span: Vec::new(),
    }
}

#[test]
fn tiny_model_has_every_variable_and_row_named_as_documented() {
    let m = build_from_data(tiny_day()).unwrap();
    let p = &m.problem;
    // Per step: 3 v, 2 branches × 3, DG 2, PV 2, BESS 4, grid 4.
    assert_eq!(p.vars().len(), 4 * 21);
    assert_eq!(p.n_binaries(), 4 * 2);
    // Branch 2-3 was given as 3→2: oriented away from the slack.
    assert_eq!(m.tree.branches[1].parent, 1);
    assert_eq!(m.tree.branches[1].child, 2);
    for name in [
        "v_1_t000",
        "l_2_3_t003",
        "p_br_1_2_t001",
        "q_br_2_3_t002",
        "p_dg_3_t002",
        "q_pv_2_t000",
        "p_dis_3_t001",
        "u_dis_3_t001",
        "soc_3_t003",
        "p_buy_t000",
        "u_buy_t003",
        "q_grid_t001",
    ] {
        assert!(p.find(name).is_some(), "{name} missing");
    }
    let slack_v = p.var(m.steps[0].v[0]);
    assert_eq!((slack_v.lb, slack_v.ub), (1.0, 1.0));
    let v2 = p.var(m.steps[0].v[1]);
    assert!((v2.lb - 0.9025).abs() < 1e-15 && (v2.ub - 1.1025).abs() < 1e-15);
    assert_eq!(p.var(m.steps[2].pv_p[0]).lb, 0.9);
    // Costs in k: DG 0.55 per kWh for 0.25 h; selling earns.
    assert!((p.var(m.steps[0].dg_p[0]).obj - 0.1375).abs() < 1e-15);
    assert!((p.var(m.steps[1].p_sell).obj + 0.125).abs() < 1e-15);
    let mut lp = Vec::new();
    m.write_lp(&mut lp).unwrap();
    let lp = String::from_utf8(lp).unwrap();
    assert!(lp.contains(" cone_1_2_t000: [ p_br_1_2_t000 ^2 + q_br_1_2_t000 ^2 - l_1_2_t000 * v_1_t000 ] <= 0\n"), "{lp}");
    assert!(lp.contains(" cap_2_3_t001: [ p_br_2_3_t001 ^2 + q_br_2_3_t001 ^2 ] <= 25\n"));
    assert!(lp.contains(" circle_pv_2_t002: [ p_pv_2_t002 ^2 + q_pv_2_t002 ^2 ] <= 1\n"));
    assert!(lp.contains(" ramp_up_dg_3_t000: + 1 p_dg_3_t000 <= 0.2\n"));
    assert!(lp.contains(" ramp_dn_dg_3_t001: + 1 p_dg_3_t001 - 1 p_dg_3_t000 >= -0.2\n"));
    let mut mps = Vec::new();
    m.write_mps(&mut mps).unwrap();
    let mps = String::from_utf8(mps).unwrap();
    let section: Vec<&str> = mps
        .split("QCMATRIX cone_2_3_t003\n")
        .nth(1)
        .unwrap()
        .lines()
        .take_while(|l| l.starts_with("    "))
        .collect();
    let mut section = section;
    section.sort();
    assert_eq!(
        section,
        [
            "    l_2_3_t003 v_2_t003 -0.5",
            "    p_br_2_3_t003 p_br_2_3_t003 1",
            "    q_br_2_3_t003 q_br_2_3_t003 1",
            "    v_2_t003 l_2_3_t003 -0.5"
        ]
    );
    let side = m.sidecar_json();
    assert_eq!(side["variables"]["p_dg_3_t002"]["device"], "dg0");
    assert_eq!(side["variables"]["p_dg_3_t002"]["bus"], 3);
    assert_eq!(side["variables"]["p_dg_3_t002"]["step"], 2);
    assert_eq!(
        side["variables"]["l_2_3_t001"]["branch"],
        serde_json::json!([2, 3])
    );
    assert_eq!(side["variables"]["u_buy_t000"]["binary"], true);
    assert_eq!(side["devices"]["bess0"]["bus"], 3);
}

#[test]
fn meshes_and_islands_are_refused() {
    let mut d = tiny_day();
    d.branches.push(line(0, 2, 0.01, 0.01));
    let e = build_from_data(d).unwrap_err().to_string();
    assert!(e.contains("radial"), "{e}");
    let mut d = tiny_day();
    d.branches[1] = line(0, 1, 0.01, 0.01); // a parallel line, bus 3 cut off
    let e = build_from_data(d).unwrap_err().to_string();
    assert!(e.contains("bus 3 is not connected"), "{e}");
    let mut d = tiny_day();
    d.load_p_mw.pop();
    assert!(build_from_data(d).is_err());
    let mut d = tiny_day();
    d.load_q_mvar[2].pop();
    let e = build_from_data(d).unwrap_err().to_string();
    assert!(e.contains("2 values for 3 buses"), "{e}");
}

#[test]
fn two_bus_optimum_matches_the_exact_branch_flow() {
    if let Err(why) = pyscipopt_available("python3") {
        eprintln!("note: pyscipopt cannot be imported ({why}); skipping");
        return;
    }
    let mut d = tiny_day();
    d.buses.truncate(2);
    d.branches.truncate(1);
    (d.dgs, d.pvs, d.batteries) = (vec![], vec![], vec![]);
    d.steps = 1;
    for loads in [&mut d.load_p_mw, &mut d.load_q_mvar] {
        loads.truncate(1);
        loads[0].truncate(2);
    }
    let m = build_from_data(d).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let files = m.export(dir.path(), "two").unwrap();
    let run = solve(
        &files.lp,
        &SolverOptions {
            time_limit_s: 30.0,
            choice: SolverChoice::PySciOpt,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(run.status, SolveStatus::Optimal);
    let sol = read_solution(
        &fs::read_to_string(run.solution_path.unwrap()).unwrap(),
        "two.sol",
    )
    .unwrap();
    let x = sol.values_for(&m.problem).unwrap();
    // Exact flow of one line feeding 0.8 + j0.4 MVA (f = 0.8) from 1 pu: l = P² + Q²,
    // P = 0.8 + r l / B, Q = 0.4 + x l / B.
    let (mut p, mut q) = (0.8, 0.4);
    for _ in 0..50 {
        let l: f64 = p * p + q * q;
        (p, q) = (0.8 + 0.01 * l / 10.0, 0.4 + 0.02 * l / 10.0);
    }
    let s = &m.steps[0];
    assert!((x[s.p[0].0] - p).abs() < 1e-6, "P01 {} vs {p}", x[s.p[0].0]);
    assert!((x[s.p_buy.0] - p).abs() < 1e-6);
    let v2 = 1.0 - 2.0 * (0.01 * p + 0.02 * q) / 10.0 + 0.0005 * (p * p + q * q) / 100.0;
    assert!(
        (x[s.v[1].0] - v2).abs() < 1e-6,
        "v2 {} vs {v2}",
        x[s.v[1].0]
    );
    assert!((run.objective.unwrap() - 0.3 * 0.25 * p).abs() < 1e-6);
}

#[test]
fn tiny_day_solves_alike_from_lp_and_mps_with_devices_respected() {
    if let Err(why) = pyscipopt_available("python3") {
        eprintln!("note: pyscipopt cannot be imported ({why}); skipping");
        return;
    }
    let m = build_from_data(tiny_day()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let files = m.export(dir.path(), "tiny").unwrap();
    let mut objectives = Vec::new();
    for path in [&files.lp, &files.mps] {
        let run = solve(
            path,
            &SolverOptions {
                time_limit_s: 60.0,
                choice: SolverChoice::PySciOpt,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(run.status, SolveStatus::Optimal, "{}", path.display());
        let sol = read_solution(
            &fs::read_to_string(run.solution_path.unwrap()).unwrap(),
            "tiny.sol",
        )
        .unwrap();
        let x = sol.values_for(&m.problem).unwrap();
        let (worst, row) = m.problem.max_violation(&x);
        assert!(worst < 1e-6, "{row} violated by {worst}");
        for s in &m.steps {
            let (dis, ch) = (x[s.bess_dis[0].0], x[s.bess_ch[0].0]);
            assert!(
                dis.min(ch) < 1e-9,
                "charge {ch} and discharge {dis} at once"
            );
            let (buy, sell) = (x[s.p_buy.0], x[s.p_sell.0]);
            assert!(buy.min(sell) < 1e-9);
            for k in 0..m.tree.branches.len() {
                let gap = x[s.l[k].0] * x[s.v[m.tree.branches[k].parent].0]
                    - x[s.p[k].0].powi(2)
                    - x[s.q[k].0].powi(2);
                assert!(gap.abs() < 1e-5, "cone gap {gap}");
            }
        }
        // The battery sells its energy in the expensive middle steps.
        let dis: f64 = m.steps[1..3].iter().map(|s| x[s.bess_dis[0].0]).sum();
        assert!(dis > 0.9, "discharged only {dis} MW in the price peak");
        objectives.push(run.objective.unwrap());
    }
    assert!(
        (objectives[0] - objectives[1]).abs() < 1e-6 * (1.0 + objectives[0].abs()),
        "{objectives:?}"
    );
    // The sidecar and both files are in place, no temporaries left.
    let names: Vec<String> = fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert!(!names.iter().any(|n| n.ends_with(".tmp")), "{names:?}");
    let side: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(&files.sidecar).unwrap()).unwrap();
    assert_eq!(side["n_variables"], 84);
}

#[test]
fn in_process_optimum_equals_the_scip_misocp_on_the_tiny_day() {
    let m = build_from_data(tiny_day()).unwrap();
    let solved = crate::baseline::solve_in_process(&m).unwrap();
    let exact = solved.exactness.as_ref().unwrap();
    assert!(exact.exact, "{:?}", exact.finding);
    let relaxed = solved.schedule.as_ref().unwrap().objective_k;
    if let Err(why) = pyscipopt_available("python3") {
        eprintln!("note: pyscipopt cannot be imported ({why}); SCIP side skipped");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let files = m.export(dir.path(), "tiny").unwrap();
    let run = solve(
        &files.lp,
        &SolverOptions {
            time_limit_s: 60.0,
            choice: SolverChoice::PySciOpt,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(run.status, SolveStatus::Optimal);
    let scip = run.objective.unwrap();
    assert!(
        (relaxed - scip).abs() <= 1e-6 * (1.0 + scip.abs()),
        "Clarabel {relaxed} vs SCIP {scip}"
    );
}

#[test]
fn a_relaxation_that_burns_energy_is_reported_not_returned_as_optimal() {
    // Negative prices pay for consuming: the relaxed model burns energy on purpose, in
    // slack cones (fictitious losses), in charging and discharging at once, or in
    // buying while it sells.
    let mut d = tiny_day();
    d.buy_price_per_kwh = vec![-1.0; d.steps];
    d.sell_price_per_kwh = vec![-2.0; d.steps];
    let m = build_from_data(d).unwrap();
    let solved = crate::baseline::solve_in_process(&m).unwrap();
    let exact = solved.exactness.expect("a solution to check");
    assert!(!exact.exact);
    let finding = exact.finding.unwrap();
    assert!(
        (finding.contains("at once") || finding.contains("not tight"))
            && finding.contains("2016-02-04"),
        "{finding}"
    );
}

#[test]
fn a_soft_band_lets_an_impossible_step_through_with_its_slack() {
    // Loads far beyond what the band allows from 1 pu at the slack.
    let mut d = tiny_day();
    for x in d.load_p_mw.iter_mut().chain(&mut d.load_q_mvar).flatten() {
        *x *= 12.0;
    }
    d.s_max_mva = 50.0;
    let hard = build_from_data(d.clone()).unwrap();
    let run = crate::baseline::solve_in_process(&hard).unwrap();
    assert!(
        run.schedule.is_none(),
        "the hard band was met: {}",
        run.run.status
    );
    let soft = build_with(
        d,
        ModelOptions {
            voltage_slack: Some(1000.0),
            capacity_slack: None,
            far_balance: None,
        },
    )
    .unwrap();
    let run = crate::baseline::solve_in_process(&soft).unwrap();
    assert!(run.schedule.is_some(), "{}", run.run.status);
    let slack: f64 = soft.steps[1]
        .v_slack
        .iter()
        .flatten()
        .map(|k| run.run.x[k.0])
        .fold(0.0, f64::max);
    assert!(slack > 1e-3, "slack {slack}");
}

/// A far balance from step 2 of the tiny day: the first two steps model the feeder,
/// the last two are one balance each, whose losses at the solution are DistFlow's
/// `Σ r (P² + Q²)/B` with the flows the loads and devices below each branch give (by
/// hand: slack 1 – 2 – 3, PV at bus 2, the DG and the battery at bus 3).
#[test]
fn a_far_balance_step_balances_the_devices_against_the_loads_and_the_losses() {
    let far = ModelOptions {
        far_balance: Some(FarBalance { from_step: 2 }),
        ..ModelOptions::default()
    };
    let m = build_with(tiny_day(), far).unwrap();
    let network: Vec<bool> = m.steps.iter().map(StepVars::models_network).collect();
    assert_eq!(network, [true, true, false, false]);
    let run = crate::baseline::solve_in_process(&m).unwrap();
    assert!(run.run.solved, "{}", run.run.status);
    let x = &run.run.x;
    let by_name = |name: &str| {
        let k = m.problem.vars().iter().position(|v| v.name == name);
        x[k.unwrap_or_else(|| panic!("no variable {name}"))]
    };
    let d = tiny_day();
    let mut battery_energy_mwh = 0.0;
    for t in 2..4 {
        let s = &m.steps[t];
        let (dg, bess) = (x[s.dg_p[0].0], x[s.bess_dis[0].0] - x[s.bess_ch[0].0]);
        let pv = d.pvs[0].p_available_mw[t];
        let (p1, p2) = (d.load_p_mw[t][1], d.load_p_mw[t][2]);
        let (q1, q2) = (d.load_q_mvar[t][1], d.load_q_mvar[t][2]);
        let p_01 = p1 + p2 - pv - dg - bess;
        let p_12 = p2 - dg - bess;
        let by_hand = 0.01 / 10.0 * (p_01.powi(2) + (q1 + q2).powi(2))
            + 0.02 / 10.0 * (p_12.powi(2) + q2.powi(2));
        let loss = by_name(&format!("loss_far_t{t:03}"));
        assert!(
            (loss - by_hand).abs() < 1e-6 && loss > 1e-4,
            "step {t}: losses {loss} MW in the model, {by_hand} MW by hand"
        );
        let supply = x[s.p_buy.0] - x[s.p_sell.0] + dg + pv + bess;
        assert!(
            (supply - (p1 + p2 + loss)).abs() < 1e-6,
            "step {t}: {supply}"
        );
        battery_energy_mwh += bess * d.dt_h;
    }
    // The battery still sells into the dear third step from the far balance.
    assert!(battery_energy_mwh > 0.05, "{battery_energy_mwh} MWh");
    let schedule = run.schedule.unwrap();
    assert_eq!(schedule.setpoints.len(), 4);
    assert!(schedule.vm_pu[3].is_empty(), "a far step has no voltages");
    // Step 0 always models the feeder.
    let at_zero = ModelOptions {
        far_balance: Some(FarBalance { from_step: 0 }),
        ..ModelOptions::default()
    };
    let err = build_with(tiny_day(), at_zero).unwrap_err().to_string();
    assert!(err.contains("from step 0"), "{err}");
}
