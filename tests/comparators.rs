//! The report of a finished campaign with its comparator rows, as a user gets it from a
//! fresh clone: each committed campaign (results/paper/ieee33 and ieee69, whose MPC and
//! validation-optimum jobs ran there) is copied elsewhere and its report job run again.
//! Table III gains the MPC rows, and every row is read against the optimum of the test
//! day and of each validation day; nothing written names the directory it was made in.

mod campaign;

use std::fs;
use std::path::PathBuf;
use std::process::Command;

use campaign::copy_dir;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn the_33_bus_campaign_reports_mpc_and_every_days_optimum_from_a_copy() {
    reports_from_a_copy("ieee33");
}

#[test]
fn the_69_bus_campaign_reports_mpc_and_every_days_optimum_from_a_copy() {
    reports_from_a_copy("ieee69");
}

fn reports_from_a_copy(feeder: &str) {
    let committed = root().join("results/paper").join(feeder);
    if !committed.join("optima/summary.json").is_file() {
        panic!(
            "results/paper/{feeder} lacks its optima job: run `rl2 reproduce --case cases/{feeder}`"
        );
    }
    let tmp = tempfile::tempdir().unwrap();
    // The copy sits as deep as the original, so that its relative case path resolves to
    // a scenario: the clone's own cases/, copied beside it.
    let clone = tmp.path().join("clone");
    copy_dir(&root().join("cases"), &clone.join("cases"));
    // The whole of results/paper: a campaign's designs may come from another's RL2 run
    // (`--from results/paper/no-demos/<feeder>/rl2-run`).
    copy_dir(&root().join("results/paper"), &clone.join("results/paper"));
    let campaign = clone.join("results/paper").join(feeder);
    fs::remove_file(campaign.join("results.json")).unwrap();
    fs::remove_file(campaign.join("table3.md")).unwrap();

    let plan = format!("results/paper/{feeder}/plan.json");
    let out = Command::new(env!("CARGO_BIN_EXE_rl2"))
        .current_dir(&clone)
        .args([
            "reproduce",
            "--plan",
            plan.as_str(),
            "--job",
            "report",
            "--quiet",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let table = fs::read_to_string(campaign.join("table3.md")).unwrap();
    for row in ["| MPC (persistence) |", "| MPC (profile) |", "| optimum |"] {
        assert!(table.contains(row), "no {row}:\n{table}");
    }
    // The rows against the optimum: MPC's test-day ratio, read back from the CSV and
    // recomputed from the job files, and every validation ratio at least 1.
    let csv = fs::read_to_string(campaign.join("table3_optimum.csv")).unwrap();
    let row = |name: &str| -> Vec<f64> {
        let line = csv
            .lines()
            .find(|l| l.starts_with(&format!("{name},")))
            .unwrap_or_else(|| panic!("no {name} in {csv}"));
        line.split(',')
            .skip(1)
            .map(|x| x.parse().unwrap_or(f64::NAN))
            .collect()
    };
    let read = |p: &str| -> serde_json::Value {
        serde_json::from_str(&fs::read_to_string(campaign.join(p)).unwrap()).unwrap()
    };
    let mpc = read("mpc/persistence/summary.json");
    let optimum = read("misocp/summary.json");
    let ratio =
        mpc["test"]["metrics"]["cost_k"].as_f64().unwrap() / optimum["ac_cost_k"].as_f64().unwrap();
    let p = row("MPC (persistence)");
    assert!((p[1] - ratio).abs() < 1e-12, "{} vs {ratio}", p[1]);
    // results.json carries the same rows by the same names.
    let results = read("results.json");
    let against = results["against_optimum"]
        .as_array()
        .expect("against_optimum");
    let mpc_row = against
        .iter()
        .find(|r| r["name"] == "MPC (persistence)")
        .unwrap_or_else(|| panic!("no MPC (persistence) in results.json: {against:?}"));
    assert_eq!(
        mpc_row["test_cost_k"].as_f64(),
        mpc["test"]["metrics"]["cost_k"].as_f64()
    );
    assert!((mpc_row["test_ratio"].as_f64().unwrap() - ratio).abs() < 1e-12);
    // And Table III's own rows, as table3.csv has them.
    let table3 = results["table3"].as_array().expect("table3");
    let mpc_line = table3
        .iter()
        .find(|r| r["design"] == "MPC (persistence)")
        .unwrap_or_else(|| panic!("no MPC (persistence) in results.json's table3: {table3:?}"));
    assert_eq!(
        mpc_line["cost_k"][0].as_f64(),
        mpc["test"]["metrics"]["cost_k"].as_f64()
    );
    assert!(table3.iter().any(|r| r["design"] == "Fin."));
    // And beside `rule`, keyed by the forecast and shaped as `rule` is.
    for (key, forecast) in [
        ("mpc_persistence", "persistence"),
        ("mpc_profile", "profile"),
    ] {
        let summary = read(&format!("mpc/{forecast}/summary.json"));
        assert_eq!(results[key], summary["test"]["metrics"], "{key}");
        let fields = |v: &serde_json::Value| {
            let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
            k.sort();
            k
        };
        assert_eq!(fields(&results[key]), fields(&results["rule"]), "{key}");
    }
    for name in ["Fin.", "MPC (persistence)", "MPC (profile)", "rule policy"] {
        let r = row(name);
        assert!(
            r[4] >= 1.0 - 1e-9,
            "{name}: validation ratio {} below the optimum",
            r[4]
        );
    }
    let optima = read("optima/summary.json");
    assert_eq!(optima["days"].as_array().unwrap().len(), 30);
    // Written here, nothing names where: no absolute path of the copy.
    let here = fs::canonicalize(&clone).unwrap().display().to_string();
    for f in ["results.json", "table3.md", "table3_optimum.csv"] {
        let text = fs::read_to_string(campaign.join(f)).unwrap();
        assert!(!text.contains(&here), "{f} names {here}");
        assert!(!text.contains(&clone.display().to_string()), "{f}");
    }
}
