//! The files several commands read and write: design files (verified on the scenario's
//! limits), training presets (`--preset NAME|FILE`) and JSON records (written
//! atomically).

use std::path::Path;

use serde::Serialize;

use super::{fail, flat, CliError};
use crate::atomic::write_file as write_atomic;
use crate::env::Scenario;
use crate::penalty::{compile_verified, CompiledDesign, PenaltyDesign, RejectedDesign};
use crate::sac::Preset;

/// The design in a design file (see [`crate::penalty::read_design_file`]).
pub(crate) fn read_design_file(path: &Path) -> Result<PenaltyDesign, CliError> {
    crate::penalty::read_design_file(path).map_err(|e| fail(e.to_string()))
}

/// Verifies `design` on the scenario's limits and compiles it; a failing design is a
/// negative verdict, its report printed on stderr.
pub(crate) fn verified_penalty(
    design: &PenaltyDesign,
    source: &str,
    scenario: &Scenario,
) -> Result<CompiledDesign, CliError> {
    match compile_verified(design, &scenario.limits()) {
        Ok(c) => Ok(c),
        Err(RejectedDesign::Failed(report)) => {
            eprintln!("{report}");
            Err(CliError::Verdict(format!(
                "{source}: the penalty design failed verification on the limits of {} \
                 (report above; `rl2 penalty check --case DIR FILE` shows it again)",
                scenario.name
            )))
        }
        Err(RejectedDesign::Compile(e)) => Err(e.into()),
    }
}

/// Writes `value` as pretty JSON to `path` atomically.
pub(crate) fn write_json(path: &Path, value: &impl Serialize) -> Result<(), CliError> {
    let mut text = serde_json::to_string_pretty(value)?;
    text.push('\n');
    write_atomic(path, text.as_bytes())
        .map_err(|e| fail(format!("cannot write {}: {e}", path.display())))
}

/// `--preset NAME|FILE` (default `rl2`).
pub(crate) fn read_preset(arg: Option<&str>) -> Result<Preset, CliError> {
    let Some(arg) = arg else {
        return Ok(Preset::rl2());
    };
    if let Some(p) = Preset::named(arg) {
        return Ok(p);
    }
    let path = Path::new(arg);
    if !path.is_file() {
        return Err(CliError::Usage(format!(
            "--preset {arg}: neither a preset name ({}) nor a file",
            Preset::NAMES.join(", ")
        )));
    }
    let text = std::fs::read_to_string(path)
        .map_err(|e| fail(format!("cannot read {}: {e}", path.display())))?;
    Preset::from_overlay_json(&text, &path.display().to_string()).map_err(flat)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::penalty::default_design;

    #[test]
    fn design_files_with_and_without_design_key() {
        let dir = tempfile::tempdir().unwrap();
        let d = default_design();
        let plain = dir.path().join("plain.json");
        std::fs::write(&plain, serde_json::to_string(&d).unwrap()).unwrap();
        let wrapped = dir.path().join("design.json");
        std::fs::write(
            &wrapped,
            serde_json::json!({"round": 1, "design": d}).to_string(),
        )
        .unwrap();
        let fenced = dir.path().join("answer.md");
        std::fs::write(
            &fenced,
            format!(
                "Here:\n```json\n{}\n```",
                serde_json::to_string(&d).unwrap()
            ),
        )
        .unwrap();
        for p in [&plain, &wrapped, &fenced] {
            assert_eq!(read_design_file(p).unwrap(), d, "{}", p.display());
        }
        let bad = dir.path().join("bad.json");
        std::fs::write(&bad, r#"{"design": {"voltage_penalty": {"formula": "v"}}}"#).unwrap();
        let msg = read_design_file(&bad).unwrap_err().to_string();
        assert!(
            msg.contains("bad.json") && msg.contains("branch_penalty"),
            "{msg}"
        );
    }
}
