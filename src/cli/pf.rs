//! `rl2 pf`: solve the AC power flow of a MATPOWER case and print the result, or time
//! repeated warm-start solves of it.

use std::path::PathBuf;
use std::time::Instant;

use serde_json::json;

use super::CliError;
use crate::grid::{GridError, LinearSolver, Network, PfOptions, PowerFlow, Start};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// MATPOWER case file (format version 2), e.g. cases/ieee33/case33bw.m.
    #[arg(long, value_name = "FILE")]
    pub case: PathBuf,
    /// Multiply every bus load (P and Q) by this factor.
    #[arg(long, value_name = "F", default_value_t = 1.0)]
    pub load_factor: f64,
    /// Print one JSON object instead of the text summary.
    #[arg(long)]
    pub json: bool,
    /// Time N warm-start solves with one solver object; prints median and minimum µs.
    #[arg(long, value_name = "N")]
    pub repeat: Option<usize>,
}

pub fn run(args: &Args) -> Result<(), CliError> {
    if !(args.load_factor.is_finite() && args.load_factor >= 0.0) {
        return Err(CliError::Usage(format!(
            "--load-factor {} must be a number ≥ 0",
            args.load_factor
        )));
    }
    let read = Network::from_case_file(&args.case)?;
    for w in &read.warnings {
        eprintln!("warning: {w}");
    }
    let net = read.network;
    let mut pf = PowerFlow::new(&net, PfOptions::default())?;
    set_load(&mut pf, &net, args.load_factor);
    match args.repeat {
        Some(0) => Err(CliError::Usage("--repeat needs N ≥ 1".into())),
        Some(n) => repeat(&mut pf, &net, args, n),
        None => solve_once(&mut pf, &net, args),
    }
}

fn set_load(pf: &mut PowerFlow, net: &Network, factor: f64) {
    let (p, q) = pf.demand_mut();
    for (i, b) in net.buses.iter().enumerate() {
        p[i] = b.pd_mw * factor;
        q[i] = b.qd_mvar * factor;
    }
}

/// A non-converged solve: with `--json` the outcome is still printed as JSON; either
/// way the command fails with the error on stderr.
fn not_converged(e: GridError, json: bool) -> CliError {
    if let GridError::NotConverged {
        iterations,
        max_mismatch_pu,
    } = &e
    {
        if json {
            let v = json!({"converged": false, "iterations": iterations, "max_mismatch_pu": max_mismatch_pu});
            println!("{v}");
        }
        return CliError::Verdict(e.to_string());
    }
    e.into()
}

fn solve_once(pf: &mut PowerFlow, net: &Network, args: &Args) -> Result<(), CliError> {
    let conv = pf
        .solve(Start::Flat)
        .map_err(|e| not_converged(e, args.json))?;
    let vm = pf.vm_pu();
    let (imin, imax) = (0..vm.len()).fold((0, 0), |(lo, hi), i| {
        (
            if vm[i] < vm[lo] { i } else { lo },
            if vm[i] > vm[hi] { i } else { hi },
        )
    });
    let (lp, lq) = pf.losses();
    let (p0, q0) = pf.slack_power();
    let bus_id = |i: usize| net.buses[i].id.0;
    if args.json {
        let buses: Vec<_> = (0..vm.len())
            .map(|i| json!({"bus": bus_id(i), "vm_pu": vm[i], "va_deg": pf.va_rad()[i].to_degrees()}))
            .collect();
        let branches: Vec<_> = net
            .branches
            .iter()
            .zip(pf.branch_flows())
            .map(|(b, f)| {
                json!({"from": bus_id(b.from.0), "to": bus_id(b.to.0), "in_service": b.in_service,
                       "p_from_mw": f.p_from_mw, "q_from_mvar": f.q_from_mvar,
                       "p_to_mw": f.p_to_mw, "q_to_mvar": f.q_to_mvar, "s_max_mva": f.s_max_mva()})
            })
            .collect();
        let v = json!({
            "case": net.name, "load_factor": args.load_factor,
            "converged": true, "iterations": conv.iterations, "max_mismatch_pu": conv.max_mismatch_pu,
            "min_vm_pu": vm[imin], "min_vm_bus": bus_id(imin), "max_vm_pu": vm[imax], "max_vm_bus": bus_id(imax),
            "losses_kw": lp * 1e3, "losses_kvar": lq * 1e3, "p0_mw": p0, "q0_mvar": q0,
            "buses": buses, "branches": branches,
        });
        println!("{v}");
        return Ok(());
    }
    let in_service = net.branches.iter().filter(|b| b.in_service).count();
    let solver = match pf.linear_solver() {
        LinearSolver::Radial => "radial elimination",
        LinearSolver::SparseLu => "sparse LU (meshed)",
    };
    println!(
        "{} ({}): {} buses, {} branches ({in_service} in service), {solver}",
        net.name,
        args.case.display(),
        net.n_buses(),
        net.n_branches()
    );
    println!(
        "converged in {} iterations (largest mismatch {:.1e} pu), load factor {}",
        conv.iterations, conv.max_mismatch_pu, args.load_factor
    );
    println!(
        "min V {:.5} pu at bus {}, max V {:.5} pu at bus {}",
        vm[imin],
        bus_id(imin),
        vm[imax],
        bus_id(imax)
    );
    println!("losses {:.2} kW, {:.2} kVAr", lp * 1e3, lq * 1e3);
    println!(
        "P0 {p0:.4} MW, Q0 {q0:.4} MVAr (drawn at slack bus {})",
        bus_id(net.slack.0)
    );
    Ok(())
}

/// Times `n` warm-start solves. The load alternates between the factor and 99 % of it,
/// so that every solve does the Newton iterations of a 15-minute step (with unchanged
/// loads a warm solve would only evaluate the mismatch once).
fn repeat(pf: &mut PowerFlow, net: &Network, args: &Args, n: usize) -> Result<(), CliError> {
    pf.solve(Start::Flat)
        .map_err(|e| not_converged(e, args.json))?;
    let mut times_us = Vec::with_capacity(n);
    let mut iterations = Vec::with_capacity(n);
    for k in 0..n {
        let f = if k % 2 == 0 {
            args.load_factor * 0.99
        } else {
            args.load_factor
        };
        set_load(pf, net, f);
        let t0 = Instant::now();
        let c = pf
            .solve(Start::Warm)
            .map_err(|e| not_converged(e, args.json))?;
        times_us.push(t0.elapsed().as_secs_f64() * 1e6);
        iterations.push(c.iterations);
    }
    times_us.sort_by(f64::total_cmp);
    iterations.sort_unstable();
    let median_us = if n % 2 == 1 {
        times_us[n / 2]
    } else {
        0.5 * (times_us[n / 2 - 1] + times_us[n / 2])
    };
    let min_us = times_us[0];
    let iters = iterations[n / 2];
    if args.json {
        println!(
            "{}",
            json!({"solves": n, "median_us": median_us, "min_us": min_us, "iterations": iters})
        );
    } else {
        println!(
            "{}: {n} warm-start solves (load alternating {} / {}): median {median_us:.2} µs, min {min_us:.2} µs, {iters} iterations per solve",
            net.name,
            args.load_factor * 0.99,
            args.load_factor
        );
    }
    Ok(())
}
