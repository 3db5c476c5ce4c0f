//! Integration tests of the grid module: reference figures, cross-checks, malformed files.

use std::path::{Path, PathBuf};

use rl2::grid::{BusId, LinearSolver, Network, PfOptions, PowerFlow, Start};

fn case_path(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("cases")
        .join(rel)
}

fn load(rel: &str) -> Network {
    let read = Network::from_case_file(&case_path(rel)).expect("shipped case reads");
    assert!(read.warnings.is_empty(), "{rel}: {:?}", read.warnings);
    read.network
}

/// (min vm, its bus number, losses kW, losses kVAr) at the case's own loads.
fn base_figures(net: &Network) -> (f64, BusId, f64, f64) {
    let mut pf = PowerFlow::new(net, PfOptions::default()).unwrap();
    pf.solve(Start::Flat).unwrap();
    let (i, vmin) = pf
        .vm_pu()
        .iter()
        .copied()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap();
    let (lp, lq) = pf.losses();
    (vmin, net.buses[i].id, lp * 1e3, lq * 1e3)
}

#[test]
fn case33bw_reference_figures() {
    let net = load("ieee33/case33bw.m");
    let (vmin, bus, lp_kw, lq_kvar) = base_figures(&net);
    eprintln!("case33bw {vmin} {bus} {lp_kw} {lq_kvar}");
    assert_eq!(bus, BusId(18));
    assert!((vmin - 0.91309).abs() <= 1e-5, "{vmin}");
    assert!((lp_kw - 202.68).abs() <= 0.05, "{lp_kw}");
    assert!((lq_kvar - 135.14).abs() <= 0.05, "{lq_kvar}");
}

#[test]
fn case69_reference_figures() {
    let net = load("ieee69/case69.m");
    let (vmin, bus, lp_kw, lq_kvar) = base_figures(&net);
    eprintln!("case69 {vmin} {bus} {lp_kw} {lq_kvar}");
    assert_eq!(bus, BusId(65));
    assert!((vmin - 0.90919).abs() <= 1e-5, "{vmin}");
    assert!((lp_kw - 224.99).abs() <= 0.05, "{lp_kw}");
    assert!((lq_kvar - 102.16).abs() <= 0.05, "{lq_kvar}");
}

fn solve_with(net: &Network, solver: LinearSolver) -> PowerFlow {
    let mut pf = PowerFlow::with_linear_solver(net, PfOptions::default(), solver).unwrap();
    pf.solve(Start::Flat).unwrap();
    pf
}

#[test]
fn radial_elimination_and_sparse_lu_agree_on_radial_feeders() {
    for rel in ["ieee33/case33bw.m", "ieee69/case69.m", "case141.m"] {
        let net = load(rel);
        let a = solve_with(&net, LinearSolver::Radial);
        let b = solve_with(&net, LinearSolver::SparseLu);
        assert_eq!(a.linear_solver(), LinearSolver::Radial);
        assert_eq!(b.linear_solver(), LinearSolver::SparseLu);
        for i in 0..net.n_buses() {
            assert!((a.vm_pu()[i] - b.vm_pu()[i]).abs() < 1e-10, "{rel} bus {i}");
            assert!(
                (a.va_rad()[i] - b.va_rad()[i]).abs() < 1e-10,
                "{rel} bus {i}"
            );
        }
        assert!((a.losses().0 - b.losses().0).abs() < 1e-8, "{rel}");
    }
}

#[test]
fn warm_start_reuses_the_solution_and_tracks_new_loads() {
    let net = load("ieee33/case33bw.m");
    let mut pf = PowerFlow::new(&net, PfOptions::default()).unwrap();
    let flat = pf.solve(Start::Flat).unwrap();
    let warm = pf.solve(Start::Warm).unwrap();
    assert!(flat.iterations >= 3);
    assert_eq!(warm.iterations, 0, "already converged");
    // Scale the loads by 0.97 (one 15-min step): warm start converges in fewer iterations than flat, to the
    // same point.
    {
        let (p, q) = pf.demand_mut();
        p.iter_mut().for_each(|x| *x *= 0.97);
        q.iter_mut().for_each(|x| *x *= 0.97);
    }
    let warm = pf.solve(Start::Warm).unwrap();
    let vm_warm = pf.vm_pu().to_vec();
    let flat = pf.solve(Start::Flat).unwrap();
    assert!(warm.iterations < flat.iterations, "{warm:?} {flat:?}");
    for (a, b) in vm_warm.iter().zip(pf.vm_pu()) {
        assert!((a - b).abs() < 1e-7);
    }
}
