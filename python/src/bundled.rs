//! The shipped scenarios compiled into the extension, so that an installed package runs
//! `AdnEnv("ieee33")` without the clone it was built from. They are unpacked on first use
//! into a directory the Python side chooses (a per-version cache), as the same tree as
//! the repository's `cases/`: `scenario.json` names its profile file as
//! `../profiles/...`, so the layout is kept.
//!
//! The data keep their licences: MATPOWER's cases (cases/LICENSE-MATPOWER) and the
//! SimBench profiles (cases/profiles/NOTICE), unpacked beside them.

use std::path::Path;

use pyo3::exceptions::PyOSError;
use pyo3::prelude::*;

macro_rules! bundled {
    ($($path:literal),* $(,)?) => {
        &[$(($path, include_bytes!(concat!("../../cases/", $path)))),*]
    };
}

/// (path under cases/, contents). Every `scenario.json` comes after the files it needs:
/// the Python side takes a case's `scenario.json` as the sign that it is unpacked whole
/// (each file is written atomically, in this order).
const FILES: &[(&str, &[u8])] = bundled!(
    "LICENSE-MATPOWER",
    "profiles/NOTICE",
    "profiles/README.md",
    "profiles/simbench-mv-profiles-2016.csv",
    "ieee33/case33bw.m",
    "ieee69/case69.m",
    "ieee33/scenario.json",
    "ieee69/scenario.json",
);

/// Writes the bundled cases under `dir` (created if needed) and returns it. A file
/// already there with the same contents is left alone; any other is replaced through a
/// temporary file and a rename, so a reader never sees half a file.
#[pyfunction]
pub fn unpack_bundled_cases(dir: &str) -> PyResult<String> {
    let root = Path::new(dir);
    for (rel, bytes) in FILES {
        let path = root.join(rel);
        if std::fs::read(&path).is_ok_and(|old| old == *bytes) {
            continue;
        }
        rl2::atomic::write_file(&path, bytes)
            .map_err(|e| PyOSError::new_err(format!("{}: {e}", path.display())))?;
    }
    Ok(dir.to_string())
}
