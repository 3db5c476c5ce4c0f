//! Integration tests of the MISOCP baseline on the 33-bus scenario. The one long test
//! solves the test day with the real solver (SCIP through pyscipopt) from both the LP
//! and the MPS file; it is skipped, with a note, only where pyscipopt cannot be
//! imported (CI installs it). Everything else runs in well under a second.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;

use rl2::baseline::{
    build, check_name, evaluate, pyscipopt_available, read_solution, schedule, solve,
    BaselineError, SolveStatus, SolverChoice, SolverOptions,
};
use rl2::env::Scenario;

fn case_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/ieee33")
}

fn scenario() -> Arc<Scenario> {
    Arc::new(Scenario::load(&case_dir()).expect("the shipped 33-bus scenario loads"))
}

fn rl2(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rl2"))
        .args(args)
        .output()
        .expect("rl2 runs")
}

#[test]
fn exported_files_follow_the_solver_file_rules() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let run = rl2(&[
        "baseline",
        "--case",
        case_dir().to_str().unwrap(),
        "--day",
        "2016-02-04",
        "--out",
        out,
        "--json",
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(summary["status"], "not solved");
    assert_eq!(
        summary["n_binaries"],
        3 * 96,
        "2 batteries and the exchange, 96 steps"
    );
    // The result names its files beside it, by name.
    let file = |k: &str| dir.path().join(summary["files"][k].as_str().unwrap());
    let lp = fs::read_to_string(file("lp")).unwrap();
    let mps = fs::read_to_string(file("mps")).unwrap();
    let side: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(file("sidecar")).unwrap()).unwrap();
    let names = fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap());
    assert!(names.into_iter().all(|n| !n.ends_with(".tmp")));

    // Every pitfall of solver-files.md.
    assert!(!lp.contains("^ ") && !lp.contains("- [") && !lp.contains("] / 2"));
    assert!(lp.contains(
        " cone_1_2_t037: [ p_br_1_2_t037 ^2 + q_br_1_2_t037 ^2 - l_1_2_t037 * v_1_t037 ] <= 0\n"
    ));
    assert!(
        lp.contains(" p_br_1_2_t000 >= -5") || lp.contains(" -5 <= p_br_1_2_t000 <= 5\n"),
        "P needs an explicit lower bound"
    );
    assert!(lp.contains(" q_grid_t000 free\n"));
    let binaries = lp
        .split("\nBinaries\n")
        .nth(1)
        .unwrap()
        .split("\nEnd")
        .next()
        .unwrap();
    assert_eq!(binaries.split_whitespace().count(), 3 * 96);
    // Rows: one comparison each (no ranged rows), and every number on the left-hand side
    // is a coefficient followed by a name (no constants on the left).
    let rows = lp
        .split("\nSubject To\n")
        .nth(1)
        .unwrap()
        .split("\nBounds\n")
        .next()
        .unwrap();
    let mut joined: Vec<String> = Vec::new();
    for line in rows.lines() {
        match joined.last_mut() {
            Some(row) if line.starts_with("  ") => row.push_str(line),
            _ => joined.push(line.to_string()),
        }
    }
    assert_eq!(
        joined.len() as u64,
        summary["n_linear_rows"].as_u64().unwrap() + summary["n_quadratic_rows"].as_u64().unwrap()
    );
    for row in &joined {
        let ops =
            row.matches("<=").count() + row.matches(">=").count() + row.matches(" = ").count();
        assert_eq!(ops, 1, "{row}");
        let lhs = row
            .split_once(':')
            .unwrap()
            .1
            .split(['<', '>', '='])
            .next()
            .unwrap();
        let tokens: Vec<&str> = lhs.split_whitespace().collect();
        for (k, tok) in tokens.iter().enumerate() {
            if tok.parse::<f64>().is_ok() {
                let next = tokens.get(k + 1).copied().unwrap_or("");
                assert!(
                    check_name(next).is_ok(),
                    "constant {tok} on the left of `{row}`"
                );
            }
        }
    }
    assert!(mps.lines().all(|l| l.len() <= 1024));
    assert!(mps.contains("QCMATRIX cone_1_2_t037\n"));
    assert!(
        mps.contains("    l_1_2_t037 v_1_t037 -0.5\n")
            && mps.contains("    v_1_t037 l_1_2_t037 -0.5\n")
    );

    // The sidecar names every variable, and every name is valid.
    let vars = side["variables"].as_object().unwrap();
    assert_eq!(vars.len() as u64, summary["n_variables"].as_u64().unwrap());
    for name in vars.keys() {
        assert_eq!(check_name(name), Ok(()), "{name}");
    }
    let dg = &vars["p_dg_18_t037"];
    assert_eq!(
        (
            dg["quantity"].as_str(),
            dg["bus"].as_u64(),
            dg["step"].as_u64()
        ),
        (Some("dg_p"), Some(18), Some(37))
    );
    assert_eq!(dg["device"], "dg0");
    assert_eq!(vars["soc_24_t095"]["device"], "bess1");
    assert_eq!(vars["q_pv_25_t010"]["device"], "pv1");
}

#[test]
fn bad_arguments_and_a_missing_solver_say_what_to_do() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let case = case_dir();
    let case = case.to_str().unwrap();
    let run = rl2(&[
        "baseline",
        "--case",
        case,
        "--day",
        "2015-02-04",
        "--out",
        out,
    ]);
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains("2015-02-04"));
    let run = Command::new(env!("CARGO_BIN_EXE_rl2"))
        .args([
            "baseline",
            "--case",
            case,
            "--out",
            out,
            "--solve",
            "--solver",
            "pyscipopt",
        ])
        .env("RL2_PYTHON", "/nonexistent/python3")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(
        !run.status.success() && err.contains("pip install pyscipopt"),
        "{err}"
    );
}

/// Drops the lines for which `drop` says so.
fn without(text: &str, drop: impl Fn(&str) -> bool) -> String {
    text.lines()
        .filter(|l| !drop(l))
        .map(|l| format!("{l}\n"))
        .collect()
}

#[test]
fn ieee33_test_day_solves_to_optimality_from_lp_and_mps() {
    if let Err(why) = pyscipopt_available("python3") {
        eprintln!("note: pyscipopt cannot be imported ({why}); skipping the MISOCP solve (pip install pyscipopt)");
        return;
    }
    let sc = scenario();
    let day = sc.test_day();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();

    // 1. The command line, from the LP file, in a child process; meanwhile 2. the
    //    library, from its own export's MPS file (the two solves use both cores).
    let case = case_dir();
    let cli = Command::new(env!("CARGO_BIN_EXE_rl2"))
        .args([
            "baseline",
            "--case",
            case.to_str().unwrap(),
            "--day",
            "2016-02-04",
            "--out",
            out,
        ])
        .args([
            "--solve",
            "--solver",
            "auto",
            "--format",
            "lp",
            "--time-limit",
            "1200",
            "--json",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let model = build(&sc, day).unwrap();
    let own = tempfile::tempdir().unwrap();
    let files = model.export(own.path(), "day").unwrap();
    let opts = SolverOptions {
        time_limit_s: 1200.0,
        choice: SolverChoice::PySciOpt,
        ..SolverOptions::default()
    };
    let mps_run = solve(&files.mps, &opts).unwrap();
    eprintln!(
        "MPS: {} {:?} in {:.1} s",
        mps_run.status, mps_run.objective, mps_run.solve_time_s
    );
    let run = cli.wait_with_output().unwrap();
    let summary: serde_json::Value = serde_json::from_slice(&run.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&run.stderr)));
    eprintln!("LP: {summary}");
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert_eq!(summary["status"], "optimal");
    assert_eq!(mps_run.status, SolveStatus::Optimal);
    let obj_lp = summary["objective_k"].as_f64().unwrap();
    let obj_mps = mps_run.objective.unwrap();
    assert!(
        (obj_lp - obj_mps).abs() <= 1e-6 * obj_lp.abs().max(1.0),
        "LP {obj_lp} vs MPS {obj_mps}"
    );
    // The CLI's model is the library's: same files byte for byte.
    let file = |k: &str| dir.path().join(summary["files"][k].as_str().unwrap());
    let cli_lp = fs::read(file("lp")).unwrap();
    assert!(
        cli_lp == fs::read(&files.lp).unwrap(),
        "the CLI exported another model"
    );

    // 3. The imported schedule meets every device constraint, checked against the
    //    scenario's own specs (not the model's rows).
    let sol_path = file("solution");
    let text = fs::read_to_string(&sol_path).unwrap();
    let sol = read_solution(&text, "lp.sol").unwrap();
    let sched = schedule(&model, &sol).unwrap();
    let (tol, dt) = (1e-6, sc.dt_h);
    let profile = sc.day_profile(day);
    let mut p_prev: Vec<f64> = sc.dgs().iter().map(|g| g.p_initial_mw).collect();
    let mut soc: Vec<f64> = sc.batteries().iter().map(|b| b.soc_initial_frac).collect();
    for (t, sp) in sched.setpoints.iter().enumerate() {
        for (k, g) in sc.dgs().iter().enumerate() {
            let (p, q) = (sp.dg_p_mw[k], sp.dg_q_mvar[k]);
            assert!(
                p >= g.p_min_mw - tol
                    && p <= g.p_max_mw + tol
                    && q >= g.q_min_mvar - tol
                    && q <= g.q_max_mvar + tol,
                "DG {k} t{t}: {p} {q}"
            );
            assert!(
                (p - p_prev[k]).abs() <= g.ramp_mw_per_step + tol,
                "DG {k} ramp at t{t}: {} -> {p}",
                p_prev[k]
            );
            p_prev[k] = p;
        }
        for (k, pv) in sc.pvs().iter().enumerate() {
            let avail = pv.s_max_mva * profile.pv_available_frac[k][t];
            assert!(
                (sp.pv_p_mw[k] - avail).abs() < 1e-9,
                "PV {k} t{t} curtailed"
            );
            assert!(
                sp.pv_p_mw[k].hypot(sp.pv_q_mvar[k]) <= pv.s_max_mva + tol,
                "PV {k} t{t} outside its circle"
            );
        }
        for (k, b) in sc.batteries().iter().enumerate() {
            let p = sp.bess_p_mw[k];
            assert!(
                p >= b.p_min_mw - tol && p <= b.p_max_mw + tol,
                "BESS {k} t{t}: {p}"
            );
            let bus = b.bus_id.0;
            let dis = sol.value(&format!("p_dis_{bus}_t{t:03}")).unwrap();
            let ch = sol.value(&format!("p_ch_{bus}_t{t:03}")).unwrap();
            assert!(
                dis.min(ch) <= 1e-7,
                "BESS {k} charges and discharges at t{t}: {ch} {dis}"
            );
            soc[k] -= if p >= 0.0 {
                p * dt / (b.efficiency * b.energy_mwh)
            } else {
                b.efficiency * p * dt / b.energy_mwh
            };
            assert!(
                soc[k] >= b.soc_min_frac - tol && soc[k] <= b.soc_max_frac + tol,
                "BESS {k} SOC {} at t{t}",
                soc[k]
            );
            assert!(
                (soc[k] - sched.soc_frac[t][k]).abs() < 1e-6,
                "SOC of eq. (15) {} vs the model's {}",
                soc[k],
                sched.soc_frac[t][k]
            );
        }
        let buy = sol.value(&format!("p_buy_t{t:03}")).unwrap();
        let sell = sol.value(&format!("p_sell_t{t:03}")).unwrap();
        assert!(buy.min(sell) <= 1e-7, "buys and sells at t{t}");
    }

    // 4. The AC re-evaluation: no violations, the cost within 1 % of the optimum.
    let ev = evaluate(Arc::clone(&sc), day, &sched).unwrap();
    let rel = (ev.ac_cost_k - obj_lp).abs() / obj_lp.abs();
    eprintln!(
        "objective {obj_lp:.6} k, AC cost {:.6} k ({:.3e} rel), cone gap {:.3e} MVA^2 (rel {:.2e}) on {}-{} t{}, |dV| {:.2e} pu, clip {:.2e}, LP solve {} s",
        ev.ac_cost_k, rel, sched.cone_gap.max_gap, sched.cone_gap.relative, sched.cone_gap.branch.0, sched.cone_gap.branch.1,
        sched.cone_gap.step, ev.max_vm_diff_pu, ev.max_clip, summary["solve_time_s"]
    );
    assert_eq!(
        (
            ev.metrics.voltage_violations,
            ev.metrics.branch_violations,
            ev.metrics.pf_failures
        ),
        (0, 0, 0)
    );
    assert!(rel < 0.01, "AC cost {} vs objective {obj_lp}", ev.ac_cost_k);
    assert!(
        sched.cone_gap.max_gap.is_finite()
            && summary["max_cone_gap"].as_f64() == Some(sched.cone_gap.max_gap)
    );
    assert!(
        ev.max_clip < 1e-5,
        "the env had to clip the schedule by {}",
        ev.max_clip
    );

    // 5. Partial and malformed versions of the real solution file.
    let err = |text: &str| match read_solution(text, "bad.sol").and_then(|s| schedule(&model, &s)) {
        Err(e) => e,
        Ok(_) => panic!("a damaged file was accepted"),
    };
    let costly = text
        .lines()
        .find(|l| l.starts_with("p_buy_t0") && !l.contains("(obj:0)"))
        .unwrap();
    let e = err(&without(&text, |l| l == costly));
    assert!(matches!(e, BaselineError::ObjectiveMismatch { .. }), "{e}");
    // A zero-cost variable cannot be missed by the objective; the rows catch it. Take
    // the branch flow of largest magnitude, so its loss is far above the row tolerance.
    let value = |l: &str| {
        l.split_whitespace()
            .nth(1)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    let flow = text
        .lines()
        .filter(|l| l.starts_with("p_br_") || l.starts_with("q_br_"))
        .max_by(|a, b| value(a).abs().total_cmp(&value(b).abs()))
        .unwrap();
    let flow_name = flow.split_whitespace().next().unwrap();
    let e = err(&without(&text, |l| l == flow)).to_string();
    assert!(e.contains("violate") && e.contains("reads as 0"), "{e}");
    let cut = &text[..text.len() - 7];
    let e = err(cut).to_string();
    assert!(
        e.contains(&format!("bad.sol:{}:", text.lines().count())) && e.contains("truncated"),
        "{e}"
    );
    let garbage = text.replacen(flow, &format!("{flow_name} 0.1x2"), 1);
    let e = err(&garbage).to_string();
    assert!(
        e.contains("`0.1x2`") && e.contains(&format!("`{flow_name}`")),
        "{e}"
    );
    // Gurobi's format lists every variable: a missing one is named.
    let mut gurobi = format!(
        "# Solution file\n# Objective value = {}\n",
        sol.objective.unwrap()
    );
    for v in model.problem.vars() {
        gurobi.push_str(&format!("{} {}\n", v.name, sol.value(&v.name).unwrap()));
    }
    let full = schedule(&model, &read_solution(&gurobi, "g.sol").unwrap()).unwrap();
    assert_eq!(full.setpoints, sched.setpoints);
    let e = err(&without(&gurobi, |l| l.starts_with("p_dg_18_t037 "))).to_string();
    assert!(e.contains("`p_dg_18_t037` is missing"), "{e}");
}
