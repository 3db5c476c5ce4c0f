//! The SimBench MV grid `cases/simbench-mv-rural` against SimBench's reference power flow.
//!
//! `case.m` is SimBench's grid 1-MV-rural--0-sw (simbench 1.6.3, data set
//! 1-complete_data-mixed-all-0-sw; ODbL 1.0, see the case's NOTICE) as
//! `tools/simbench_import.py` converts it: the MV level only, the slack at the MV busbar
//! of the HV/MV transformers, the loads and generators at their static values (Load
//! pLoad/qLoad minus RES pRES/qRES), which is the state of SimBench's NodePFResult.
//! `reference-pf.csv` is that NodePFResult on the case's buses. The simbench package does
//! not ship NodePFResult.csv (only simbench.de's per-grid downloads do), so the committed
//! file was computed the way SimBench computes it, with pandapower 3.5.6 on simbench
//! 1.6.3's own conversion of the grid (tests/fixtures/simbench/make_node_pf_result.py),
//! a method that reproduces the real NodePFResult of 1-LV-rural1--0-no_sw to 4.1e-6 pu
//! (python/tests/test_simbench_import.py checks the importer on that grid).

use std::collections::HashMap;
use std::path::Path;
use std::process::Command;

use rl2::grid::Network;

const CASE_DIR: &str = "cases/simbench-mv-rural";

fn rl2_pf_json(case: &str) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_rl2"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["pf", "--case", case, "--json"])
        .output()
        .expect("rl2 runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stdout)))
}

/// bus -> (SimBench node, vm pu, va deg relative to the slack), from reference-pf.csv.
fn reference() -> HashMap<u64, (String, f64, f64)> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(CASE_DIR)
        .join("reference-pf.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("bus,node,vm_pu,va_deg"));
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), 4, "{l}");
            (
                f[0].parse().unwrap(),
                (
                    f[1].to_string(),
                    f[2].parse().unwrap(),
                    f[3].parse().unwrap(),
                ),
            )
        })
        .collect()
}

#[test]
fn power_flow_reproduces_simbench_node_pf_result() {
    let v = rl2_pf_json(&format!("{CASE_DIR}/case.m"));
    assert_eq!(v["converged"], true);
    let reference = reference();
    let buses = v["buses"].as_array().unwrap();
    assert_eq!(buses.len(), 94);
    assert_eq!(reference.len(), buses.len());
    let mut worst_vm = (0.0_f64, 0_u64);
    let mut worst_va = 0.0_f64;
    for b in buses {
        let bus = b["bus"].as_u64().unwrap();
        let (node, vm, va) = &reference[&bus];
        let dvm = (b["vm_pu"].as_f64().unwrap() - vm).abs();
        let dva = (b["va_deg"].as_f64().unwrap() - va).abs();
        assert!(
            dvm < 1e-4,
            "bus {bus} ({node}): vm {} against NodePFResult {vm}",
            b["vm_pu"]
        );
        assert!(
            dva < 1e-3,
            "bus {bus} ({node}): va {} against {va}",
            b["va_deg"]
        );
        if dvm > worst_vm.0 {
            worst_vm = (dvm, bus);
        }
        worst_va = worst_va.max(dva);
    }
    // The state is SimBench's: reverse flow of 8.12 MW into the HV grid (RES 25.6 MW
    // against 17.3 MW of load), the highest voltage at the end of feeder 1.
    assert!(
        (v["p0_mw"].as_f64().unwrap() + 8.1248).abs() < 1e-3,
        "{}",
        v["p0_mw"]
    );
    assert_eq!(v["max_vm_bus"], 13);
    eprintln!(
        "largest difference: {:.1e} pu at bus {}, {worst_va:.1e} deg",
        worst_vm.0, worst_vm.1
    );
}

#[test]
fn scenario_refers_to_case_buses_and_profile_columns() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join(CASE_DIR);
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("scenario.json")).unwrap()).unwrap();
    // Two files (the loads' columns and the others'), none above 8 MiB.
    let files = s["profiles"]["file"]
        .as_array()
        .expect("a list of profile files");
    assert_eq!(files.len(), 2);
    let texts: Vec<String> = files
        .iter()
        .map(|f| {
            let path = dir.join(f.as_str().unwrap());
            assert!(
                std::fs::metadata(&path).unwrap().len() < 8 << 20,
                "{path:?}"
            );
            std::fs::read_to_string(path).unwrap()
        })
        .collect();
    let mut header: Vec<&str> = Vec::new();
    for text in &texts {
        let mut lines = text.lines();
        let h: Vec<&str> = lines.next().unwrap().split(',').collect();
        assert_eq!(h[0], "time");
        assert_eq!(lines.filter(|l| !l.is_empty()).count(), 366 * 96);
        header.extend(&h[1..]);
    }
    assert_eq!(s["profiles"]["clock"], "eu_summer_time");
    assert_eq!(s["profiles"]["scaling"], "none");
    let column = |c: &serde_json::Value| {
        let c = c.as_str().unwrap();
        assert!(header.contains(&c), "column {c} not in the profile files");
    };
    let bus = |b: &serde_json::Value| {
        let b = b.as_u64().unwrap();
        assert!((1..=94).contains(&b), "bus {b}");
    };
    let loads = s["loads"].as_array().unwrap();
    assert_eq!(loads.len(), 96);
    for l in loads {
        bus(&l["bus"]);
        column(&l["p_column"]);
        column(&l["q_column"]);
    }
    let injections = s["injections"].as_array().unwrap();
    assert_eq!(injections.len(), 100);
    for i in injections {
        bus(&i["bus"]);
        column(&i["column"]);
    }
    for p in s["pvs"].as_array().unwrap() {
        bus(&p["bus"]);
        column(&p["profile_column"]);
    }
    for key in ["dgs", "batteries"] {
        let devices = s[key].as_array().unwrap();
        assert_eq!(devices.len(), 2, "{key}");
        for d in devices {
            bus(&d["bus"]);
            assert_ne!(d["bus"], 1, "{key} at the slack");
        }
    }
    // The case's Pd is the static state: the scenario's loads minus its injections and
    // PVs, every profile factor at 1.
    let sum = |key: &str, field: &str| -> f64 {
        s[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e[field].as_f64().unwrap())
            .sum()
    };
    let p_loads = sum("loads", "p_mw");
    assert!((p_loads - 17.256).abs() < 1e-9, "{p_loads}");
    let read = Network::from_case_file(&dir.join("case.m")).expect("the case reads");
    assert!(read.warnings.is_empty(), "{:?}", read.warnings);
    let pd: f64 = read.network.buses.iter().map(|b| b.pd_mw).sum();
    let expected = p_loads - sum("injections", "p_mw") - sum("pvs", "s_max_mva");
    assert!(
        (pd - expected).abs() < 1e-9,
        "case Pd {pd}, scenario {expected}"
    );
}
