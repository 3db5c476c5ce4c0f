//! The `rl2 pf` command line: text and JSON output, `--repeat`, errors.

use std::path::Path;
use std::process::{Command, Output};

fn rl2(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rl2"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .output()
        .expect("rl2 runs")
}

fn json_of(out: &Output) -> serde_json::Value {
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stdout)))
}

#[test]
fn text_summary_names_the_reference_figures() {
    let out = rl2(&["pf", "--case", "cases/ieee33/case33bw.m"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("min V 0.91309 pu at bus 18"), "{text}");
    assert!(text.contains("losses 202.68 kW, 135.14 kVAr"), "{text}");
    assert!(text.contains("converged in"), "{text}");
    assert!(text.contains("P0 3.9177 MW"), "{text}");
}

#[test]
fn json_output_has_the_documented_keys() {
    let out = rl2(&["pf", "--case", "cases/ieee69/case69.m", "--json"]);
    assert!(out.status.success());
    let v = json_of(&out);
    for key in [
        "converged",
        "iterations",
        "min_vm_pu",
        "min_vm_bus",
        "max_vm_pu",
        "max_vm_bus",
        "losses_kw",
        "losses_kvar",
        "p0_mw",
        "q0_mvar",
        "buses",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert_eq!(v["converged"], true);
    assert_eq!(v["min_vm_bus"], 65);
    assert!((v["min_vm_pu"].as_f64().unwrap() - 0.90919).abs() < 1e-5);
    assert!((v["losses_kw"].as_f64().unwrap() - 224.99).abs() < 0.05);
    let buses = v["buses"].as_array().unwrap();
    assert_eq!(buses.len(), 69);
    assert_eq!(buses[0]["bus"], 1);
    assert_eq!(buses[64]["bus"], 65);
    assert!(buses[64]["va_deg"].as_f64().unwrap().abs() > 1e-3);
}

#[test]
fn load_factor_scales_the_loads() {
    let v = json_of(&rl2(&[
        "pf",
        "--case",
        "cases/ieee33/case33bw.m",
        "--json",
        "--load-factor",
        "0.5",
    ]));
    // Losses scale roughly with the square of the load.
    let lp = v["losses_kw"].as_f64().unwrap();
    assert!(lp > 202.68 / 4.0 * 0.9 && lp < 202.68 / 4.0 * 1.1, "{lp}");
}

#[test]
fn repeat_reports_timing() {
    let out = rl2(&[
        "pf",
        "--case",
        "cases/ieee33/case33bw.m",
        "--repeat",
        "50",
        "--json",
    ]);
    assert!(out.status.success());
    let v = json_of(&out);
    assert_eq!(v["solves"], 50);
    assert!(v["median_us"].as_f64().unwrap() >= v["min_us"].as_f64().unwrap());
    assert!(v["iterations"].as_u64().unwrap() >= 1);
    let out = rl2(&["pf", "--case", "cases/ieee33/case33bw.m", "--repeat", "5"]);
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("median") && text.contains("µs"), "{text}");
}

#[test]
fn errors_go_to_stderr_with_a_non_zero_exit() {
    let out = rl2(&["pf", "--case", "cases/no-such-case.m"]);
    assert!(!out.status.success());
    assert!(out.stdout.is_empty());
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains("no-such-case.m"), "{err}");

    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.m");
    std::fs::write(&bad, "mpc.baseMVA = 1;\nmpc.bus = [1 3 0 0 0 0 1 1 0 12 1 1 1];\nmpc.gen = [1 0 0 1 -1 1 1 1 1 0];\n").unwrap();
    let out = rl2(&["pf", "--case", bad.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("bad.m:3:") && err.contains("mpc.branch"),
        "{err}"
    );
    assert!(Path::new(&bad).exists());
}

#[test]
fn non_convergence_fails_and_says_so() {
    let out = rl2(&[
        "pf",
        "--case",
        "cases/ieee33/case33bw.m",
        "--load-factor",
        "50",
        "--json",
    ]);
    assert!(!out.status.success());
    assert_eq!(json_of(&out)["converged"], false);
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains("did not converge"), "{err}");
}

/// Output into a pipe whose reader has gone (`rl2 pf ... | head -c 0`) ends the process
/// quietly by SIGPIPE, as `cat` does, instead of a panic "failed printing to stdout".
#[cfg(unix)]
#[test]
fn a_closed_stdout_pipe_ends_quietly() {
    use std::os::unix::process::ExitStatusExt;
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = Command::new(env!("CARGO_BIN_EXE_rl2"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["pf", "--case", "cases/ieee33/case33bw.m", "--json"])
        .stdout(writer)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(out.status.signal(), Some(13), "{:?} {stderr}", out.status);
}
