//! `rl2 reproduce --executor slurm` on a real Slurm (a one-node cluster on 127.0.0.1:
//! `tools/slurm_local.sh start`): the miniature campaign submitted as job arrays gives
//! the local executor's table3.csv byte for byte; then a campaign with one training
//! task cancelled shows it as failed in --status, and --resubmit finishes it to the same
//! table without touching a result file that was already finished.
//!
//! Skipped with a note where Slurm is not there (no sbatch, or sinfo fails); with
//! RL2_REQUIRE_SLURM=1 (as .ci/run sets it) that is a failure instead.

mod campaign;

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use campaign::{read_json, rl2, rl2_ok, snapshot, strings, Mini};

/// A few minutes: the whole miniature takes seconds once a task starts.
const TIMEOUT: Duration = Duration::from_secs(240);

fn slurm_missing() -> Option<String> {
    match Command::new("sbatch").arg("--version").output() {
        Ok(o) if o.status.success() => {}
        Ok(o) => {
            return Some(format!(
                "sbatch --version failed: {}",
                String::from_utf8_lossy(&o.stderr)
            ))
        }
        Err(e) => return Some(format!("sbatch is not on PATH ({e})")),
    }
    match Command::new("sinfo").arg("--noheader").output() {
        Ok(o) if o.status.success() => None,
        Ok(o) => Some(format!(
            "sinfo failed (no controller?): {}",
            String::from_utf8_lossy(&o.stderr).trim()
        )),
        Err(e) => Some(format!("sinfo cannot run ({e})")),
    }
}

/// Cancels every array a campaign submitted when the test ends, passed or not, so a
/// failed assertion leaves nothing in the queue.
struct CancelOnDrop(PathBuf);

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        let file = self.0.join("slurm/submitted.json");
        let Ok(text) = fs::read_to_string(file) else {
            return;
        };
        let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else {
            return;
        };
        for s in v["submissions"].as_array().into_iter().flatten() {
            if let Some(id) = s["slurm_job"].as_str() {
                let _ = Command::new("scancel").arg(id).output();
            }
        }
    }
}

fn status(cwd: &Path) -> String {
    rl2_ok(cwd, &strings(&["reproduce", "--status", "campaign"]))
}

/// Polls until `done` holds; on timeout panics with the status and the task logs.
fn wait_for(cwd: &Path, what: &str, done: impl Fn() -> bool) {
    let start = Instant::now();
    while !done() {
        if start.elapsed() > TIMEOUT {
            let logs = cwd.join("campaign/slurm/logs");
            let mut text = String::new();
            for e in fs::read_dir(&logs).into_iter().flatten().flatten() {
                text += &format!(
                    "--- {}\n{}",
                    e.path().display(),
                    fs::read_to_string(e.path()).unwrap_or_default()
                );
            }
            panic!("timed out waiting for {what}\n{}\n{text}", status(cwd));
        }
        std::thread::sleep(Duration::from_millis(250));
    }
}

fn line_of<'a>(status: &'a str, id: &str) -> &'a str {
    status
        .lines()
        .find(|l| l.split_whitespace().next() == Some(id))
        .unwrap_or_else(|| panic!("no line for {id}:\n{status}"))
}

#[test]
fn a_slurm_campaign_writes_the_local_table_and_resubmits_a_cancelled_task() {
    if let Some(why) = slurm_missing() {
        if std::env::var("RL2_REQUIRE_SLURM").as_deref() == Ok("1") {
            panic!("RL2_REQUIRE_SLURM=1 but Slurm is not usable: {why}");
        }
        eprintln!("note: tests/slurm.rs skipped: {why} (start a one-node cluster with `tools/slurm_local.sh start`)");
        return;
    }
    let mini = Mini::new();
    let flags = ["--designer", "offline", "--no-misocp", "--mpc", "none"];
    let local = mini.workdir("local");
    let t = Instant::now();
    rl2_ok(
        &local,
        &mini.args(&[&flags[..], &["--threads", "2", "--quiet"]].concat()),
    );
    eprintln!(
        "miniature campaign, local executor: {:.1} s",
        t.elapsed().as_secs_f64()
    );
    let table = fs::read(local.join("campaign/table3.csv")).unwrap();
    let slurm_flags = [
        &flags[..],
        &["--executor", "slurm", "--slurm-max-parallel", "1"],
    ]
    .concat();

    // The whole campaign through Slurm.
    let w = mini.workdir("slurm");
    let _guard = CancelOnDrop(w.join("campaign"));
    let t = Instant::now();
    let out = rl2_ok(&w, &mini.args(&slurm_flags));
    assert!(
        out.contains("submitted stage train") && out.contains("after afterok:"),
        "{out}"
    );
    let results = w.join("campaign/results.json");
    wait_for(&w, "the Slurm campaign's results.json", || {
        results.is_file()
    });
    eprintln!(
        "miniature campaign under Slurm (submit to results.json): {:.1} s",
        t.elapsed().as_secs_f64()
    );
    assert_eq!(
        fs::read(w.join("campaign/table3.csv")).unwrap(),
        table,
        "table3.csv differs from the local run's"
    );
    let s = status(&w);
    assert!(s.ends_with("8 jobs: 8 done\n"), "{s}");
    let submitted = read_json(&w.join("campaign/slurm/submitted.json"));
    assert_eq!(submitted["submissions"].as_array().map(Vec::len), Some(3));
    let train_script = fs::read_to_string(w.join("campaign/slurm/train.sbatch")).unwrap();
    assert!(
        train_script.contains("#SBATCH --array=0-5%1"),
        "{train_script}"
    );

    // A second campaign, one training task cancelled before it ran.
    let w = mini.workdir("cancel");
    let _guard2 = CancelOnDrop(w.join("campaign"));
    rl2_ok(&w, &mini.args(&slurm_flags));
    let submitted = read_json(&w.join("campaign/slurm/submitted.json"));
    let train = submitted["submissions"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["stage"] == "train")
        .unwrap();
    assert_eq!(train["tasks"]["3"], "train/fin-seed2");
    let task = format!("{}_3", train["slurm_job"].as_str().unwrap());
    let out = Command::new("scancel").arg(&task).output().unwrap();
    assert!(
        out.status.success(),
        "scancel {task}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    // While its tasks are queued, the campaign is theirs: the same command again (with
    // either executor) is refused rather than rewriting their plan or racing them.
    let again = rl2(&w, &mini.args(&slurm_flags));
    let text = String::from_utf8_lossy(&again.stderr);
    assert!(
        !again.status.success() && text.contains("in the queue"),
        "{text}"
    );
    let dir = w.join("campaign");
    let others = [
        "init-seed1",
        "init-seed2",
        "fin-seed1",
        "sac-lag-seed1",
        "sac-lag-seed2",
    ];
    wait_for(
        &w,
        "the other five trainings and the cancelled one out of the queue",
        || {
            others
                .iter()
                .all(|o| dir.join("train").join(o).join("seed_run.json").is_file())
                && line_of(&status(&w), "train/fin-seed2").contains("failed")
        },
    );
    let s = status(&w);
    assert!(line_of(&s, "report").contains("pending"), "{s}");
    assert!(s.contains("6 done") && s.contains("1 failed"), "{s}");
    assert!(!dir.join("results.json").exists());
    // Every file of what was finished before the resubmission, to compare after it.
    let mut finished = snapshot(&dir.join("rl2-run"));
    for o in others {
        finished.extend(snapshot(&dir.join("train").join(o)));
    }

    let out = rl2_ok(&w, &strings(&["reproduce", "--resubmit", "campaign"]));
    assert!(
        out.contains("submitted stage train") && out.contains("(1 tasks): train/fin-seed2"),
        "{out}"
    );
    assert!(out.contains("submitted stage report"), "{out}");
    wait_for(&w, "the resubmitted campaign's results.json", || {
        dir.join("results.json").is_file()
    });
    assert_eq!(
        fs::read(dir.join("table3.csv")).unwrap(),
        table,
        "table3.csv after --resubmit"
    );
    let s = status(&w);
    assert!(s.ends_with("8 jobs: 8 done\n"), "{s}");
    let mut after = snapshot(&dir.join("rl2-run"));
    for o in others {
        after.extend(snapshot(&dir.join("train").join(o)));
    }
    assert!(
        after == finished,
        "a result finished before the resubmission changed"
    );
    // The resubmitted array names only the missing task; nothing is left to submit.
    let script = fs::read_to_string(dir.join("slurm/train.sbatch")).unwrap();
    assert!(script.contains("#SBATCH --array=3%1"), "{script}");
    let again = rl2(&w, &strings(&["reproduce", "--resubmit", "campaign"]));
    let text = String::from_utf8_lossy(&again.stdout);
    assert!(
        again.status.success() && text.contains("nothing to submit: 8 jobs done"),
        "{text}"
    );
}
