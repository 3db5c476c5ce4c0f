//! The Slurm executor: one job array per stage of the plan, each task running one job
//! (`<rl2> reproduce --plan <plan.json> --job <id>`), the stages chained with
//! `--dependency=afterok`. The batch scripts are written to `DIR/slurm/<stage>.sbatch`
//! (a user may read them, or edit and submit them by hand: `--dry-run`), the task logs
//! go to `DIR/slurm/logs/`, and every submission is recorded in
//! `DIR/slurm/submitted.json`, which `--status` and `--resubmit` read.
//!
//! A (re)submission sends only the jobs that are neither done nor queued, as an array
//! over just their indices, each stage waiting for exactly the Slurm tasks that still
//! make what its jobs depend on; a job already done is never submitted, so a finished
//! result file is never touched.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use serde::{Deserialize, Serialize};

use crate::refine::persist::{read_json, write_atomic, write_json};
use crate::refine::RefineError;

use super::plan::{Plan, PlannedJob};
use super::status::{self, QueueEntry, NEVER_SATISFIED};

/// The record of submissions, in `DIR/<SUBMITTED_FILE>`.
pub const SUBMITTED_FILE: &str = "slurm/submitted.json";

/// How the arrays are submitted (`--slurm-*`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlurmOptions {
    pub partition: Option<String>,
    /// At most this many tasks of an array at once (`--array=...%M`).
    pub max_parallel: Option<usize>,
    /// Each task's time limit, in Slurm's format (`1:00:00`, `2-00:00:00`).
    pub time: Option<String>,
}

/// Every array submitted for a campaign.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Submitted {
    /// The options of the last submission (`--resubmit` reuses them).
    pub options: SlurmOptions,
    pub submissions: Vec<Submission>,
}

/// One `sbatch` of one stage.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Submission {
    pub stage: String,
    /// The array's Slurm job id.
    pub slurm_job: String,
    /// Array index → plan job id.
    pub tasks: BTreeMap<usize, String>,
    /// `afterok:...`, if it waited for anything.
    pub dependency: Option<String>,
    pub script: PathBuf,
}

impl Submitted {
    pub fn read_if_any(out_dir: &Path) -> Result<Option<Submitted>, RefineError> {
        let file = out_dir.join(SUBMITTED_FILE);
        if file.is_file() {
            read_json(&file).map(Some)
        } else {
            Ok(None)
        }
    }

    pub fn has_submitted(&self, plan: &Plan, job: &PlannedJob) -> bool {
        self.latest(plan, job).is_some()
    }

    fn latest(&self, plan: &Plan, job: &PlannedJob) -> Option<(&Submission, usize)> {
        let index = plan.stage_jobs(&job.stage).position(|j| j.id == job.id)?;
        let sub = self
            .submissions
            .iter()
            .rev()
            .find(|s| s.stage == job.stage && s.tasks.contains_key(&index))?;
        Some((sub, index))
    }

    /// The log of `job`'s latest submission, if its task got as far as writing one.
    pub fn latest_log(&self, plan: &Plan, job: &PlannedJob) -> Option<PathBuf> {
        let (sub, index) = self.latest(plan, job)?;
        let log = log_dir(&plan.settings.out_dir)
            .join(format!("rl2-{}-{}_{index}.out", sub.stage, sub.slurm_job));
        log.is_file().then_some(log)
    }
}

fn log_dir(out_dir: &Path) -> PathBuf {
    out_dir.join("slurm").join("logs")
}

/// `'...'` for bash: nothing inside is expanded.
fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// Slurm's `--array` list of `indices` (ascending): runs as ranges, `0-5` or `1,3-4`.
fn array_spec(indices: &[usize]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut i = 0;
    while i < indices.len() {
        let mut j = i;
        while j + 1 < indices.len() && indices[j + 1] == indices[j] + 1 {
            j += 1;
        }
        parts.push(if j > i {
            format!("{}-{}", indices[i], indices[j])
        } else {
            indices[i].to_string()
        });
        i = j + 1;
    }
    parts.join(",")
}

/// The batch script of `stage`: an array over `indices` (positions in the stage).
pub fn script(plan: &Plan, stage: &str, indices: &[usize], opts: &SlurmOptions) -> String {
    let jobs: Vec<&PlannedJob> = plan.stage_jobs(stage).collect();
    let array = array_spec(indices);
    let mut s = String::from("#!/bin/bash\n");
    let _ = writeln!(s, "#SBATCH --job-name=rl2-{stage}");
    match opts.max_parallel {
        Some(m) => {
            let _ = writeln!(s, "#SBATCH --array={array}%{m}");
        }
        None => {
            let _ = writeln!(s, "#SBATCH --array={array}");
        }
    }
    let log = log_dir(&plan.settings.out_dir).join("%x-%A_%a.out");
    let _ = writeln!(s, "#SBATCH --output={}", log.display());
    if let Some(t) = &opts.time {
        let _ = writeln!(s, "#SBATCH --time={t}");
    }
    if let Some(p) = &opts.partition {
        let _ = writeln!(s, "#SBATCH --partition={p}");
    }
    s.push_str("#SBATCH --cpus-per-task=1\n");
    let _ = writeln!(
        s,
        "#\n# rl2 {}: stage `{stage}` of {}, one task per job; a task whose result file\n\
         # exists returns at once, so resubmitting a task never redoes finished work.\n\
         set -euo pipefail\n\
         # SAC's two critic shards take as many threads as the task was given.\n\
         export RAYON_NUM_THREADS=${{SLURM_CPUS_PER_TASK:-1}}\n\
         jobs=(",
        crate::VERSION,
        plan.path().display()
    );
    for (i, j) in jobs.iter().enumerate() {
        let _ = writeln!(s, "  [{i}]={}", quote(&j.id));
    }
    s.push_str(")\nid=${jobs[$SLURM_ARRAY_TASK_ID]}\n");
    // Every job's command is the same but for its id (see plan::Plan::new).
    let command = jobs.first().map_or_else(Vec::new, |j| j.command.clone());
    let head: Vec<String> = command
        .iter()
        .take(command.len().saturating_sub(1))
        .map(|a| quote(a))
        .collect();
    let _ = writeln!(s, "exec {} \"$id\"", head.join(" "));
    s
}

/// What a (re)submission did: the sbatch command lines, in order, and the arrays.
#[derive(Debug, Default)]
pub struct SubmitReport {
    pub commands: Vec<String>,
    pub cancelled: Vec<String>,
    pub submitted: Vec<Submission>,
    /// Jobs left alone because they are done or still queued.
    pub skipped_done: usize,
    pub skipped_queued: usize,
}

/// Whether `sbatch` can be run at all.
fn check_sbatch() -> Result<(), RefineError> {
    match Command::new("sbatch").arg("--version").output() {
        Ok(o) if o.status.success() => Ok(()),
        Ok(o) => Err(RefineError::Campaign(format!(
            "--executor slurm: `sbatch --version` failed: {}",
            String::from_utf8_lossy(&o.stderr).trim()
        ))),
        Err(e) => Err(RefineError::Campaign(format!(
            "--executor slurm needs Slurm's `sbatch` on PATH, and it cannot be run ({e}); run \
             on a login node of the cluster, or add --dry-run to only write the batch scripts"
        ))),
    }
}

fn sbatch(dependency: Option<&str>, script: &Path) -> Result<String, RefineError> {
    let mut cmd = Command::new("sbatch");
    cmd.arg("--parsable");
    if let Some(d) = dependency {
        cmd.arg(format!("--dependency={d}"));
    }
    let out = cmd.arg(script).output().map_err(|e| {
        RefineError::Campaign(format!("cannot run sbatch {}: {e}", script.display()))
    })?;
    let text = String::from_utf8_lossy(&out.stdout);
    // `--parsable` prints `<jobid>` or `<jobid>;<cluster>`.
    let id = text.trim().split(';').next().unwrap_or("").to_string();
    if !out.status.success() || id.is_empty() {
        return Err(RefineError::Campaign(format!(
            "sbatch {} failed ({}): {}",
            script.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        )));
    }
    Ok(id)
}

fn scancel(task: &str) -> Result<(), RefineError> {
    let out = Command::new("scancel")
        .arg(task)
        .output()
        .map_err(|e| RefineError::Campaign(format!("cannot run scancel {task}: {e}")))?;
    if !out.status.success() {
        return Err(RefineError::Campaign(format!(
            "scancel {task} failed: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        )));
    }
    Ok(())
}

/// The queued Slurm tasks of the campaign in `out_dir` (none when it was never
/// submitted, or where there is no Slurm to ask).
pub fn queued_tasks(out_dir: &Path) -> Result<Vec<String>, RefineError> {
    let Some(record) = Submitted::read_if_any(out_dir)? else {
        return Ok(Vec::new());
    };
    let queue = status::read_queue().unwrap_or_default();
    Ok(queue
        .iter()
        .filter(|q| {
            record
                .submissions
                .iter()
                .any(|s| s.slurm_job == q.array_job)
        })
        .map(QueueEntry::task_id)
        .collect())
}

/// An error when the campaign in `out_dir` has tasks in the Slurm queue: its plan and
/// job directories are theirs until they end (or are cancelled).
pub fn refuse_if_queued(out_dir: &Path) -> Result<(), RefineError> {
    let tasks = queued_tasks(out_dir)?;
    if tasks.is_empty() {
        return Ok(());
    }
    Err(RefineError::Campaign(format!(
        "{} has Slurm tasks of this campaign in the queue ({}); see `rl2 reproduce --status \
         {}`, use --resubmit to send only what is missing, or scancel them first",
        out_dir.display(),
        tasks.join(", "),
        out_dir.display()
    )))
}

/// Submits every job of `plan` that is not done (and, with earlier submissions, not
/// queued). A plain submission refuses a campaign that still has tasks in the queue;
/// `resubmit` cancels the tasks Slurm will never start (they wait on a job that failed)
/// and sends their jobs again with the missing ones. `dry_run`
/// writes the scripts and lists the commands (sbatch, scancel) only.
pub fn submit(
    plan: &Plan,
    opts: &SlurmOptions,
    resubmit: bool,
    dry_run: bool,
) -> Result<SubmitReport, RefineError> {
    if !dry_run {
        check_sbatch()?;
    }
    let out_dir = &plan.settings.out_dir;
    let mut record = Submitted::read_if_any(out_dir)?.unwrap_or_default();
    let mut report = SubmitReport::default();
    let mut queue: Vec<QueueEntry> = if record.submissions.is_empty() {
        Vec::new()
    } else {
        status::read_queue()?
    };
    queue.retain(|q| {
        record
            .submissions
            .iter()
            .any(|s| s.slurm_job == q.array_job)
    });
    if !resubmit && !queue.is_empty() {
        refuse_if_queued(out_dir)?;
    }
    record.options = opts.clone();
    std::fs::create_dir_all(log_dir(out_dir)).map_err(|source| RefineError::Io {
        path: log_dir(out_dir),
        source,
    })?;
    let cancel = |task: String, report: &mut SubmitReport| -> Result<(), RefineError> {
        if dry_run {
            report.commands.push(format!("scancel {task}"));
        } else {
            scancel(&task)?;
        }
        report.cancelled.push(task);
        Ok(())
    };

    // The Slurm name of whatever still makes each job: a queued task or a new array.
    // A task Slurm will never start (it waits on one that failed) is cancelled and its
    // job sent again.
    let mut live: BTreeMap<String, String> = BTreeMap::new();
    for job in &plan.jobs {
        match status::queued(plan, &record, &queue, job) {
            Some(e) if e.reason == NEVER_SATISFIED => cancel(e.task_id(), &mut report)?,
            Some(e) => {
                live.insert(job.id.clone(), e.task_id());
            }
            None => {}
        }
    }
    // Jobs sent in this submission: a queued task that waits on one of them waits on
    // its failed predecessor, so it is never satisfied either and is sent again too.
    let mut sending: Vec<&str> = Vec::new();
    for stage in plan.stages() {
        let mut indices = Vec::new();
        let mut waits: Vec<String> = Vec::new();
        for (i, job) in plan.stage_jobs(stage).enumerate() {
            let doomed = job.depends_on.iter().any(|d| sending.contains(&d.as_str()));
            if plan.job_is_done(job) {
                report.skipped_done += 1;
            } else if live.contains_key(&job.id) && !doomed {
                report.skipped_queued += 1;
            } else {
                if let Some(task) = live.remove(&job.id) {
                    cancel(task, &mut report)?;
                }
                sending.push(&job.id);
                indices.push(i);
                for dep in &job.depends_on {
                    if let Some(slurm) = live.get(dep).filter(|s| !waits.contains(s)) {
                        waits.push(slurm.clone());
                    }
                }
            }
        }
        if indices.is_empty() {
            continue;
        }
        let path = out_dir.join("slurm").join(format!("{stage}.sbatch"));
        write_atomic(&path, script(plan, stage, &indices, opts).as_bytes())?;
        let dependency = (!waits.is_empty()).then(|| format!("afterok:{}", waits.join(":")));
        let var = stage.replace('-', "_");
        report.commands.push(format!(
            "{var}=$(sbatch --parsable{} {})",
            dependency
                .as_ref()
                .map_or_else(String::new, |d| format!(" --dependency={d}")),
            path.display()
        ));
        let slurm_job = if dry_run {
            // The later stages' commands name this one by its shell variable.
            format!("${var}")
        } else {
            sbatch(dependency.as_deref(), &path)?
        };
        let jobs: Vec<&PlannedJob> = plan.stage_jobs(stage).collect();
        let tasks: BTreeMap<usize, String> =
            indices.iter().map(|&i| (i, jobs[i].id.clone())).collect();
        for id in tasks.values() {
            live.insert(id.clone(), slurm_job.clone());
        }
        let sub = Submission {
            stage: stage.to_string(),
            slurm_job,
            tasks,
            dependency,
            script: path,
        };
        if !dry_run {
            // Recorded at once: a failure of a later sbatch leaves this one known.
            record.submissions.push(sub.clone());
            write_json(&out_dir.join(SUBMITTED_FILE), &record)?;
        }
        report.submitted.push(sub);
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_lists_are_ranges() {
        assert_eq!(array_spec(&[0, 1, 2, 3, 4, 5]), "0-5");
        assert_eq!(array_spec(&[1, 3, 4, 7]), "1,3-4,7");
        assert_eq!(array_spec(&[0]), "0");
    }

    #[test]
    fn quoted_for_bash() {
        assert_eq!(quote("it's"), r"'it'\''s'");
    }
}
