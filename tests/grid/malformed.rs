//! Every malformed-file error of the reader, each naming the file and the line at fault;
//! and the layouts a user's hand-written case may use.

use rl2::grid::{BusId, GridError, Network, PfOptions, PowerFlow, Start};

/// A valid 3-bus case; line numbers are fixed (line 5 is bus 1, line 13 branch 1-2).
const GOOD: &str = "function mpc = t3
mpc.version = '2';
mpc.baseMVA = 10;
mpc.bus = [
\t1\t3\t0\t0\t0\t0\t1\t1\t0\t12.66\t1\t1\t1;
\t2\t1\t0.1\t0.06\t0\t0\t1\t1\t0\t12.66\t1\t1.1\t0.9;
\t3\t1\t0.09\t0.04\t0\t0\t1\t1\t0\t12.66\t1\t1.1\t0.9;
];
mpc.gen = [
\t1\t0\t0\t10\t-10\t1\t100\t1\t10\t0;
];
mpc.branch = [
\t1\t2\t0.0057\t0.0029\t0\t0\t0\t0\t0\t0\t1\t-360\t360;
\t2\t3\t0.03\t0.0156\t0\t0\t0\t0\t0\t0\t1\t-360\t360;
];
";

/// GOOD with line `line` (1-based) replaced.
fn with_line(line: usize, text: &str) -> String {
    let mut lines: Vec<&str> = GOOD.lines().collect();
    lines[line - 1] = text;
    lines.join("\n") + "\n"
}

fn err(text: &str) -> GridError {
    Network::from_case_str(text, "t.m").expect_err("the reader must refuse this file")
}

fn assert_line(e: &GridError, line: usize) {
    let msg = e.to_string();
    assert!(
        msg.starts_with(&format!("t.m:{line}:")),
        "message must name t.m:{line}: {msg}"
    );
}

#[test]
fn good_case_reads_and_solves() {
    let read = Network::from_case_str(GOOD, "t.m").unwrap();
    assert!(read.warnings.is_empty());
    let net = read.network;
    assert_eq!(
        (net.n_buses(), net.n_branches(), net.base_mva),
        (3, 2, 10.0)
    );
    assert_eq!(net.name, "t3");
    let mut pf = PowerFlow::new(&net, PfOptions::default()).unwrap();
    pf.solve(Start::Flat).unwrap();
    assert!(pf.vm_pu()[2] < pf.vm_pu()[1] && pf.vm_pu()[1] < 1.0);
}

#[test]
fn missing_matrix() {
    let text: String = GOOD.lines().take(11).map(|l| format!("{l}\n")).collect();
    let e = err(&text);
    assert!(
        matches!(e, GridError::MissingMatrix { name: "branch", .. }),
        "{e:?}"
    );
    assert_line(&e, 11);
    assert!(e.to_string().contains("mpc.branch"));
    let e = err(&with_line(3, "% no baseMVA"));
    assert!(
        matches!(
            e,
            GridError::MissingMatrix {
                name: "baseMVA",
                ..
            }
        ),
        "{e:?}"
    );
}

#[test]
fn short_row() {
    let e = err(&with_line(6, "\t2\t1\t0.1\t0.06\t0\t0\t1\t1\t0;"));
    assert!(
        matches!(
            e,
            GridError::ShortRow {
                matrix: "bus",
                found: 9,
                needed: 13,
                ..
            }
        ),
        "{e:?}"
    );
    assert_line(&e, 6);
}

#[test]
fn not_a_number() {
    let e = err(&with_line(
        14,
        "\t2\t3\t0.03\t0.0x156\t0\t0\t0\t0\t0\t0\t1\t-360\t360;",
    ));
    assert!(
        matches!(&e, GridError::NotANumber { token, .. } if token == "0.0x156"),
        "{e:?}"
    );
    assert_line(&e, 14);
    let e = err(&with_line(3, "mpc.baseMVA = ten;"));
    assert_line(&e, 3);
}

#[test]
fn non_numbers_outside_the_needed_matrices_are_skipped() {
    let text =
        format!("{GOOD}mpc.bus_name = {{\n 'a';\n 'b';\n}};\nmpc.gencost = [2 0 0 3 x 20 0];\n");
    Network::from_case_str(&text, "t.m").unwrap();
}

#[test]
fn unknown_bus_in_branch_and_gen() {
    let e = err(&with_line(
        14,
        "\t2\t7\t0.03\t0.0156\t0\t0\t0\t0\t0\t0\t1\t-360\t360;",
    ));
    assert!(
        matches!(
            e,
            GridError::UnknownBus {
                matrix: "branch",
                bus: 7,
                ..
            }
        ),
        "{e:?}"
    );
    assert_line(&e, 14);
    let e = err(&with_line(10, "\t9\t0\t0\t10\t-10\t1\t100\t1\t10\t0;"));
    assert!(
        matches!(
            e,
            GridError::UnknownBus {
                matrix: "gen",
                bus: 9,
                ..
            }
        ),
        "{e:?}"
    );
    assert_line(&e, 10);
}

#[test]
fn second_slack_and_no_slack() {
    let e = err(&with_line(
        7,
        "\t3\t3\t0.09\t0.04\t0\t0\t1\t1\t0\t12.66\t1\t1.1\t0.9;",
    ));
    assert!(
        matches!(
            e,
            GridError::SecondSlack {
                bus: 3,
                first: 1,
                ..
            }
        ),
        "{e:?}"
    );
    assert_line(&e, 7);
    let e = err(&with_line(
        5,
        "\t1\t1\t0\t0\t0\t0\t1\t1\t0\t12.66\t1\t1\t1;",
    ));
    assert!(matches!(e, GridError::NoSlack { .. }), "{e:?}");
    assert_line(&e, 4);
}

#[test]
fn bus_cut_off_from_slack() {
    // Branch 2-3 out of service: bus 3 (line 7) has no path to the slack.
    let e = err(&with_line(
        14,
        "\t2\t3\t0.03\t0.0156\t0\t0\t0\t0\t0\t0\t0\t-360\t360;",
    ));
    assert!(matches!(e, GridError::Islanded { bus: 3, .. }), "{e:?}");
    assert_line(&e, 7);
}

#[test]
fn other_refusals_name_their_line() {
    let cases = [
        (
            6,
            "\t1\t1\t0.1\t0.06\t0\t0\t1\t1\t0\t12.66\t1\t1.1\t0.9;",
            6,
        ), // duplicate bus 1
        (
            6,
            "\t2\t4\t0.1\t0.06\t0\t0\t1\t1\t0\t12.66\t1\t1.1\t0.9;",
            6,
        ), // bus type 4
        (13, "\t1\t2\t0\t0\t0\t0\t0\t0\t0\t0\t1\t-360\t360;", 13), // zero impedance
        (2, "mpc.version = '1';", 2),                              // format version 1
    ];
    for (line, text, named) in cases {
        assert_line(&err(&with_line(line, text)), named);
    }
    // mpc.branch opened on line 12 and never closed.
    let t: String = GOOD.lines().take(14).map(|l| format!("{l}\n")).collect();
    let e = err(&t);
    assert!(matches!(e, GridError::Syntax { .. }), "{e:?}");
    assert_line(&e, 12);
    // A short branch row on the last data line.
    let e = err(&with_line(14, "\t2\t3\t0.03\t0.0156;"));
    assert_line(&e, 14);
}

#[test]
fn matlab_statements_are_read_with_a_warning_naming_the_lines() {
    let text = format!(
        "{GOOD}\n%% convert\nVbase = mpc.bus(1, BASE_KV) * 1e3;      %% in Volts\n\
         Sbase = mpc.baseMVA * 1e6;\nmpc.branch(:, [BR_R BR_X]) = mpc.branch(:, [BR_R BR_X]) / (Vbase^2 / Sbase);\n\
         mpc.bus(:, [PD, QD]) = mpc.bus(:, [PD, QD]) / 1e3;\n"
    );
    let read = Network::from_case_str(&text, "t.m").unwrap();
    assert_eq!(read.warnings.len(), 1, "{:?}", read.warnings);
    let w = &read.warnings[0];
    assert!(
        w.contains("lines 18-21") && w.contains("NOT executed"),
        "{w}"
    );
    // The matrices are used as written (no conversion applied).
    assert_eq!(read.network.buses[1].pd_mw, 0.1);
}

#[test]
fn user_layouts_one_line_rows_tabs_blank_lines() {
    let text = "% hand-written\n\nmpc.baseMVA = 10;\n\
        mpc.bus = [1 3 0 0 0 0 1 1 0 12.66 1 1 1; 2 1 0.1 0.06 0 0 1 1 0 12.66 1 1.1 0.9\n\n\
        \t3,1,0.09,0.04,0,0,1,1,0,12.66,1,1.1,0.9   % a comment\n];\n\
        mpc.gen = [1\t0\t0\t10\t-10\t1\t100\t1\t10\t0];\n\n\
        mpc.branch = [1 2 0.0057 0.0029 0 0 0 0 0 0 1 -360 360; 2 3 0.03 0.0156 0 0 0 0 0 0 1 -360 360];\n";
    let a = Network::from_case_str(text, "user.m").unwrap();
    let b = Network::from_case_str(GOOD, "t.m").unwrap();
    assert!(a.warnings.is_empty(), "{:?}", a.warnings);
    assert_eq!(a.network.buses, b.network.buses);
    assert_eq!(a.network.branches, b.network.branches);
    assert_eq!(a.network.gens, b.network.gens);
    assert_eq!(a.network.bus_idx(BusId(3)).map(|i| i.0), Some(2));
}
