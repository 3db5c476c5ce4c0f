//! Table III of the paper (test results under different penalty functions), as
//! Markdown and CSV, with the command that produced it.

use std::fmt::Write as _;

use super::stats::mean_std;

/// One row: a design (or a baseline) and its test-day figures over seeds (also
/// `results.json`'s `table3`, per seed).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TableRow {
    /// Feeder, e.g. "33-bus".
    pub system: String,
    /// "Init.", "Mid.", "Fin.", "MISOCP", "idle", "rule".
    pub design: String,
    /// Per-seed figures; a deterministic row (MISOCP, fixed policies) has one entry.
    pub cost_k: Vec<f64>,
    pub vvr: Vec<f64>,
    pub bvr: Vec<f64>,
    pub voltage_violations: Vec<f64>,
    pub branch_violations: Vec<f64>,
    /// Free text shown in the last column (e.g. "AC re-check of the optimum").
    pub note: String,
}

const HEADER: [&str; 13] = [
    "system",
    "design",
    "seeds",
    "cost_mean_k",
    "cost_std_k",
    "vvr_mean",
    "vvr_std",
    "bvr_mean",
    "bvr_std",
    "voltage_violations_mean",
    "branch_violations_mean",
    "note",
    "",
];

fn cell(xs: &[f64], stat: Stat) -> String {
    match (mean_std(xs), stat) {
        (None, _) => "-".into(),
        (Some(_), Stat::Std) if xs.len() < 2 => "-".into(),
        (Some((m, _)), Stat::Mean) => sci(m),
        (Some((_, s)), Stat::Std) => sci(s),
    }
}

#[derive(Clone, Copy)]
enum Stat {
    Mean,
    Std,
}

/// Numbers as the paper prints them: plain for moderate magnitudes, `1.39e-03` below 0.01.
fn sci(x: f64) -> String {
    if x == 0.0 {
        "0.0".into()
    } else if x.abs() < 0.01 || x.abs() >= 1e5 {
        format!("{x:.2e}")
    } else {
        format!("{x:.2}")
    }
}

/// Table III as Markdown, preceded by the command that produced it.
pub fn markdown(title: &str, rows: &[TableRow], command: &str) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "# {title}\n");
    let _ = writeln!(out, "Produced by:\n\n```sh\n{command}\n```\n");
    out.push_str(
        "| Sys. | Fun. | Seeds | Cost mean (k) | Cost std | VVR mean | VVR std | BVR mean | BVR std | V. viol. | B. viol. | Note |\n",
    );
    out.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for r in rows {
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.system,
            r.design,
            r.cost_k.len(),
            cell(&r.cost_k, Stat::Mean),
            cell(&r.cost_k, Stat::Std),
            cell(&r.vvr, Stat::Mean),
            cell(&r.vvr, Stat::Std),
            cell(&r.bvr, Stat::Mean),
            cell(&r.bvr, Stat::Std),
            cell(&r.voltage_violations, Stat::Mean),
            cell(&r.branch_violations, Stat::Mean),
            r.note.replace('|', "/"),
        );
    }
    out.push_str(
        "\nStd. is the population standard deviation over seeds; `-` where a row has one value.\n\
         V. viol. and B. viol. are bus-steps and branch-steps outside the limits on the day.\n",
    );
    out
}

/// Table III as CSV (full precision): the header on the first line, so that any CSV
/// reader (pandas, R, a spreadsheet) takes it as is. The command that made it is in
/// table3.md and results.json.
pub fn csv(rows: &[TableRow]) -> String {
    let mut out = String::new();
    out.push_str(&HEADER[..12].join(","));
    out.push('\n');
    let full = |xs: &[f64], stat: Stat| match (mean_std(xs), stat) {
        (None, _) => String::new(),
        (Some((m, _)), Stat::Mean) => format!("{m}"),
        (Some((_, s)), Stat::Std) => format!("{s}"),
    };
    for r in rows {
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{}",
            quote(&r.system),
            quote(&r.design),
            r.cost_k.len(),
            full(&r.cost_k, Stat::Mean),
            full(&r.cost_k, Stat::Std),
            full(&r.vvr, Stat::Mean),
            full(&r.vvr, Stat::Std),
            full(&r.bvr, Stat::Mean),
            full(&r.bvr, Stat::Std),
            full(&r.voltage_violations, Stat::Mean),
            full(&r.branch_violations, Stat::Mean),
            quote(&r.note),
        );
    }
    out
}

fn quote(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows() -> Vec<TableRow> {
        vec![
            TableRow {
                system: "33-bus".into(),
                design: "Fin.".into(),
                cost_k: vec![15.0, 15.2],
                vvr: vec![0.001, 0.002],
                bvr: vec![0.0, 0.0],
                voltage_violations: vec![3.0, 6.0],
                branch_violations: vec![0.0, 0.0],
                note: String::new(),
            },
            TableRow {
                system: "33-bus".into(),
                design: "MISOCP".into(),
                cost_k: vec![11.83],
                vvr: vec![0.0],
                note: "AC re-check, gap 1e-6".into(),
                ..Default::default()
            },
        ]
    }

    #[test]
    fn markdown_has_means_stds_and_the_command() {
        let md = markdown("Table III", &rows(), "rl2 reproduce --case cases/ieee33");
        assert!(md.contains("rl2 reproduce --case cases/ieee33"));
        // mean 15.1, std 0.1; VVR mean 1.5e-3 in the paper's notation.
        assert!(
            md.contains("| 33-bus | Fin. | 2 | 15.10 | 0.10 | 1.50e-3 |"),
            "{md}"
        );
        assert!(
            md.contains("| 33-bus | MISOCP | 1 | 11.83 | - | 0.0 | - | - |"),
            "{md}"
        );
    }

    #[test]
    fn csv_rows_parse_back() {
        let text = csv(&rows());
        let lines: Vec<&str> = text.lines().collect();
        assert!(
            lines[0].starts_with("system,design,seeds,cost_mean_k,"),
            "{text}"
        );
        assert_eq!(lines[0].split(',').count(), 12);
        let fin: Vec<&str> = lines[1].split(',').collect();
        assert_eq!(fin[1], "Fin.");
        assert!((fin[3].parse::<f64>().unwrap() - 15.1).abs() < 1e-12);
        assert!(
            lines[2].ends_with("AC re-check, gap 1e-6")
                || lines[2].contains("\"AC re-check, gap 1e-6\"")
        );
    }
}
