//! Integration tests of the grid module: reference figures, cross-checks, malformed files.

use std::path::{Path, PathBuf};

use rl2::grid::{
    BusId, BusKind, Gen, GridError, LinearSolver, Network, PfOptions, PowerFlow, Start,
};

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
fn power_flow_is_clone_and_send() {
    fn check<T: Clone + Send + 'static>() {}
    check::<PowerFlow>();
    check::<Network>();
    // A clone solves on its own (the sparse-LU path rebuilds its work buffer).
    let pf = PowerFlow::new(&fixture_network("case33bw_tie_21_8"), PfOptions::default()).unwrap();
    let mut other = pf.clone();
    std::thread::spawn(move || other.solve(Start::Flat).map(|c| c.iterations))
        .join()
        .unwrap()
        .unwrap();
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

#[path = "grid/malformed.rs"]
mod malformed;

/// The case with a modification the pandapower fixture names (same change, in code).
fn fixture_network(name: &str) -> Network {
    let mut net = match name {
        "case22" | "case85" | "case141" => load(&format!("{name}.m")),
        "case69" => load("ieee69/case69.m"),
        _ => load("ieee33/case33bw.m"),
    };
    let branch = |net: &Network, f: u32, t: u32| {
        let (f, t) = (
            net.bus_idx(BusId(f)).unwrap(),
            net.bus_idx(BusId(t)).unwrap(),
        );
        net.branches
            .iter()
            .position(|b| b.from == f && b.to == t)
            .unwrap()
    };
    match name {
        "case33bw_tie_21_8" => {
            let k = branch(&net, 21, 8);
            assert!(!net.branches[k].in_service);
            net.branches[k].in_service = true;
        }
        "case33bw_tap_pv" => {
            let k = branch(&net, 1, 2);
            net.branches[k].tap_ratio = 0.97;
            net.branches[k].shift_deg = 2.0;
            let b18 = net.bus_idx(BusId(18)).unwrap();
            net.buses[b18.0].kind = BusKind::Pv;
            net.gens.push(Gen {
                bus: b18,
                pg_mw: 0.3,
                qg_mvar: 0.0,
                vg_pu: 0.95,
                in_service: true,
            });
        }
        _ => {}
    }
    net
}

#[test]
fn pandapower_cross_check() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/pandapower.json"),
    )
    .unwrap();
    let doc: serde_json::Value = serde_json::from_str(&text).unwrap();
    let cases = doc["cases"].as_object().unwrap();
    assert_eq!(cases.len(), 7);
    for (name, want) in cases {
        let net = fixture_network(name);
        let mut pf = PowerFlow::new(&net, PfOptions::default()).unwrap();
        let meshed = name == "case33bw_tie_21_8";
        let expect_solver = if meshed {
            LinearSolver::SparseLu
        } else {
            LinearSolver::Radial
        };
        assert_eq!(pf.linear_solver(), expect_solver, "{name}");
        pf.solve(Start::Flat)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        let num = |k: &str| want[k].as_f64().unwrap();
        let ids: Vec<u64> = want["bus"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect();
        let vm = want["vm_pu"].as_array().unwrap();
        let va = want["va_deg"].as_array().unwrap();
        assert_eq!(ids.len(), net.n_buses(), "{name}");
        for (i, id) in ids.iter().enumerate() {
            assert_eq!(net.buses[i].id, BusId(*id as u32));
            let (dv, da) = (
                (pf.vm_pu()[i] - vm[i].as_f64().unwrap()).abs(),
                (pf.va_rad()[i].to_degrees() - va[i].as_f64().unwrap()).abs(),
            );
            assert!(
                dv < 1e-7 && da < 1e-5,
                "{name} bus {id}: dv {dv:e} da {da:e}"
            );
        }
        let (lp, lq) = pf.losses();
        let (p0, q0) = pf.slack_power();
        for (got, key) in [
            (lp, "losses_mw"),
            (lq, "losses_mvar"),
            (p0, "p0_mw"),
            (q0, "q0_mvar"),
        ] {
            assert!(
                (got - num(key)).abs() < 1e-6,
                "{name} {key}: {got} vs {}",
                num(key)
            );
        }
    }
}

#[test]
fn meshed_case_matches_radial_when_the_tie_carries_nothing() {
    // A closed tie of enormous impedance carries ~nothing: the sparse LU on the meshed
    // network must land on the radial elimination's solution.
    let radial = load("ieee33/case33bw.m");
    let mut meshed = radial.clone();
    let k = meshed.branches.iter().position(|b| !b.in_service).unwrap();
    meshed.branches[k].in_service = true;
    meshed.branches[k].r_pu = 1e7;
    meshed.branches[k].x_pu = 1e7;
    let a = solve_with(&radial, LinearSolver::Radial);
    let mut b = PowerFlow::new(&meshed, PfOptions::default()).unwrap();
    assert_eq!(b.linear_solver(), LinearSolver::SparseLu);
    b.solve(Start::Flat).unwrap();
    for i in 0..radial.n_buses() {
        assert!((a.vm_pu()[i] - b.vm_pu()[i]).abs() < 1e-8, "bus {i}");
    }
    assert!(
        PowerFlow::with_linear_solver(&meshed, PfOptions::default(), LinearSolver::Radial).is_err()
    );
}

#[test]
fn power_balance_holds_on_every_shipped_feeder() {
    for rel in [
        "case22.m",
        "case85.m",
        "case118zh.m",
        "case136ma.m",
        "case141.m",
        "ieee69/case69.m",
    ] {
        let net = load(rel);
        let mut pf = PowerFlow::new(&net, PfOptions::default()).unwrap();
        let c = pf
            .solve(Start::Flat)
            .unwrap_or_else(|e| panic!("{rel}: {e}"));
        assert!(c.iterations <= 6, "{rel}: {c:?}");
        let (p0, q0) = pf.slack_power();
        let (lp, lq) = pf.losses();
        let pd: f64 = net.buses.iter().map(|b| b.pd_mw).sum();
        let qd: f64 = net.buses.iter().map(|b| b.qd_mvar).sum();
        assert!((p0 - pd - lp).abs() < 1e-6, "{rel}");
        assert!((q0 - qd - lq).abs() < 1e-6, "{rel}");
        // Branch flows: the slack's outgoing flows sum to P0.
        let out: f64 = net
            .branches
            .iter()
            .zip(pf.branch_flows())
            .map(|(b, f)| {
                if b.from == net.slack {
                    f.p_from_mw
                } else if b.to == net.slack {
                    f.p_to_mw
                } else {
                    0.0
                }
            })
            .sum();
        assert!((out - p0).abs() < 1e-6, "{rel}");
    }
}

#[test]
fn extra_generation_offsets_demand() {
    let net = load("ieee33/case33bw.m");
    let mut pf = PowerFlow::new(&net, PfOptions::default()).unwrap();
    let b18 = net.bus_idx(BusId(18)).unwrap().0;
    {
        let (p, q) = pf.demand_mut();
        p[b18] += 0.5;
        q[b18] += 0.2;
        let (gp, gq) = pf.generation_mut();
        gp[b18] = 0.5;
        gq[b18] = 0.2;
    }
    pf.solve(Start::Flat).unwrap();
    let (lp, _) = pf.losses();
    assert!(
        (lp * 1e3 - 202.677).abs() < 1e-3,
        "generation cancels the added demand: {lp}"
    );
}

#[test]
fn huge_load_gives_the_typed_error_and_no_nan() {
    let net = load("ieee33/case33bw.m");
    let mut pf = PowerFlow::new(&net, PfOptions::default()).unwrap();
    let (p, q) = pf.demand_mut();
    p.iter_mut().for_each(|x| *x *= 50.0);
    q.iter_mut().for_each(|x| *x *= 50.0);
    match pf.solve(Start::Flat) {
        Err(GridError::NotConverged {
            iterations,
            max_mismatch_pu,
        }) => {
            assert!(
                iterations <= 20 && max_mismatch_pu > 1e-8,
                "{iterations} {max_mismatch_pu}"
            );
            let msg = GridError::NotConverged {
                iterations,
                max_mismatch_pu,
            }
            .to_string();
            assert!(msg.contains("did not converge"), "{msg}");
        }
        other => panic!("expected NotConverged, got {other:?}"),
    }
    assert!(pf.vm_pu().iter().chain(pf.va_rad()).all(|v| v.is_finite()));
    assert!(!pf.is_solved());
    // Back to normal load: a Warm start is a flat start now, and converges.
    let (p, q) = pf.demand_mut();
    p.iter_mut().for_each(|x| *x /= 50.0);
    q.iter_mut().for_each(|x| *x /= 50.0);
    pf.solve(Start::Warm).unwrap();
    assert!((pf.losses().0 * 1e3 - 202.677).abs() < 1e-2);
}

/// Counts heap allocations made by the current thread while `COUNTING` is set.
mod alloc_count {
    use std::alloc::{GlobalAlloc, Layout, System};
    use std::cell::Cell;

    thread_local! {
        static COUNTING: Cell<bool> = const { Cell::new(false) };
        static COUNT: Cell<usize> = const { Cell::new(0) };
    }

    pub struct Counting;

    unsafe impl GlobalAlloc for Counting {
        unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
            if COUNTING.with(|c| c.get()) {
                COUNT.with(|c| c.set(c.get() + 1));
            }
            unsafe { System.alloc(layout) }
        }
        unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
            unsafe { System.dealloc(ptr, layout) }
        }
        unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
            if COUNTING.with(|c| c.get()) {
                COUNT.with(|c| c.set(c.get() + 1));
            }
            unsafe { System.realloc(ptr, layout, new_size) }
        }
    }

    /// Allocations made by `f` on this thread.
    pub fn count<R>(f: impl FnOnce() -> R) -> (R, usize) {
        COUNT.with(|c| c.set(0));
        COUNTING.with(|c| c.set(true));
        let r = f();
        COUNTING.with(|c| c.set(false));
        (r, COUNT.with(|c| c.get()))
    }
}

#[global_allocator]
static ALLOCATOR: alloc_count::Counting = alloc_count::Counting;

#[test]
fn solve_does_not_allocate() {
    // The counter itself sees allocations.
    let (_v, n) = alloc_count::count(|| std::hint::black_box(Vec::<u8>::with_capacity(8)));
    assert_eq!(n, 1);
    for (net, solver) in [
        (load("ieee33/case33bw.m"), LinearSolver::Radial),
        (fixture_network("case33bw_tie_21_8"), LinearSolver::SparseLu),
    ] {
        let mut pf = PowerFlow::with_linear_solver(&net, PfOptions::default(), solver).unwrap();
        pf.solve(Start::Flat).unwrap(); // the first numeric LU sizes faer's factors
        let (res, n) = alloc_count::count(|| {
            let mut last = None;
            for step in 0..20 {
                let f = 1.0 + 0.01 * (step as f64).sin();
                let (p, q) = pf.demand_mut();
                for (i, b) in net.buses.iter().enumerate() {
                    p[i] = b.pd_mw * f;
                    q[i] = b.qd_mvar * f;
                }
                last = Some(pf.solve(if step % 5 == 0 {
                    Start::Flat
                } else {
                    Start::Warm
                }));
            }
            last.unwrap()
        });
        res.unwrap();
        assert_eq!(n, 0, "{solver:?}: {n} allocations in 20 solves");
    }
}
