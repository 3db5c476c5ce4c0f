//! Helpers of the campaign tests (tests/paper_plan.rs, tests/slurm.rs): a miniature
//! reproduce (2 rounds × 2 episodes, 2 seeds, a small warm-up) run through the real
//! binary, and snapshots of the files a campaign wrote.

#![allow(dead_code)]

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::SystemTime;

pub const BIN: &str = env!("CARGO_BIN_EXE_rl2");

/// A directory holding the shared preset file; each campaign runs in its own
/// subdirectory with `--out campaign`, so every campaign's command (which the tables
/// print) is the same bytes.
pub struct Mini {
    pub root: tempfile::TempDir,
}

impl Mini {
    pub fn new() -> Mini {
        let root = tempfile::tempdir().unwrap();
        fs::write(
            root.path().join("preset.json"),
            r#"{"base": "rl2-no-demos", "sac": {"warmup_steps": 96}}"#,
        )
        .unwrap();
        Mini { root }
    }

    /// A fresh working directory `name` for one campaign.
    pub fn workdir(&self, name: &str) -> PathBuf {
        let d = self.root.path().join(name);
        fs::create_dir_all(&d).unwrap();
        d
    }

    /// The miniature reproduce's flags, then `extra`.
    pub fn args(&self, extra: &[&str]) -> Vec<String> {
        let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/ieee33");
        let preset = self.root.path().join("preset.json");
        let mut a: Vec<String> = vec![
            "reproduce".into(),
            "--case".into(),
            case.display().to_string(),
            "--rounds".into(),
            "2".into(),
            "--episodes".into(),
            "2".into(),
            "--seeds".into(),
            "2".into(),
            "--preset".into(),
            preset.display().to_string(),
            "--out".into(),
            "campaign".into(),
        ];
        a.extend(extra.iter().map(|s| s.to_string()));
        a
    }
}

/// Runs rl2 in `cwd`.
pub fn rl2(cwd: &Path, args: &[String]) -> Output {
    Command::new(BIN)
        .current_dir(cwd)
        .args(args)
        .output()
        .unwrap()
}

/// Runs rl2 in `cwd` and returns its stdout; panics with its stderr on failure.
pub fn rl2_ok(cwd: &Path, args: &[String]) -> String {
    let out = rl2(cwd, args);
    assert!(
        out.status.success(),
        "rl2 {args:?} failed: {}\n{}",
        String::from_utf8_lossy(&out.stderr),
        String::from_utf8_lossy(&out.stdout)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

pub fn strings(a: &[&str]) -> Vec<String> {
    a.iter().map(|s| s.to_string()).collect()
}

/// Every file under `dir` with its bytes and modification time.
pub fn snapshot(dir: &Path) -> BTreeMap<PathBuf, (Vec<u8>, SystemTime)> {
    let mut files = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in fs::read_dir(&d).unwrap() {
            let p = entry.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let t = fs::metadata(&p).unwrap().modified().unwrap();
                files.insert(p.clone(), (fs::read(&p).unwrap(), t));
            }
        }
    }
    files
}

/// The plan's job ids in order.
pub fn job_ids(plan: &serde_json::Value) -> Vec<String> {
    plan["jobs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j["id"].as_str().unwrap().to_string())
        .collect()
}

pub fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&fs::read_to_string(path).unwrap()).unwrap()
}

/// Copies the directory tree `from` to `to`.
pub fn copy_dir(from: &Path, to: &Path) {
    fs::create_dir_all(to).unwrap();
    for entry in fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            fs::copy(entry.path(), target).unwrap();
        }
    }
}
