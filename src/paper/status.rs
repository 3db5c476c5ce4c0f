//! Where each job of a campaign stands (`rl2 reproduce --status DIR`): done when its
//! result file exists; running or pending while `squeue` lists the Slurm task it was
//! submitted as; failed when it was submitted or started and is neither; else not
//! started. Slurm's accounting (`sacct`) is not used: many small clusters run without
//! it, and the result files are the truth about what finished anyway.

use std::path::PathBuf;
use std::process::Command;

use crate::refine::RefineError;

use super::plan::{Plan, PlannedJob, Task};
use super::slurm::{Submitted, SUBMITTED_FILE};

/// One line of `squeue`: a task of one of our arrays.
#[derive(Clone, Debug, PartialEq)]
pub struct QueueEntry {
    /// The array's job id (`%F`).
    pub array_job: String,
    /// The task's index in the array (`%K`).
    pub index: usize,
    /// `PENDING`, `RUNNING`, ...
    pub state: String,
    /// Why it is pending (`Dependency`, `DependencyNeverSatisfied`, `Resources`, ...).
    pub reason: String,
}

impl QueueEntry {
    /// `<jobid>_<index>`, as Slurm names an array task.
    pub fn task_id(&self) -> String {
        format!("{}_{}", self.array_job, self.index)
    }
}

/// The Slurm reason of a task that waits for a job that failed or was cancelled.
pub const NEVER_SATISFIED: &str = "DependencyNeverSatisfied";

/// Parses `squeue --noheader --array --format=%F|%K|%T|%r`; lines that are not array
/// tasks (`%K` is `N/A`) are not ours and are skipped.
pub fn parse_queue(text: &str) -> Vec<QueueEntry> {
    text.lines()
        .filter_map(|line| {
            let mut f = line.trim().split('|');
            let array_job = f.next()?.trim().to_string();
            let index = f.next()?.trim().parse().ok()?;
            Some(QueueEntry {
                array_job,
                index,
                state: f.next()?.trim().to_string(),
                reason: f.next().unwrap_or("").trim().to_string(),
            })
        })
        .collect()
}

/// The user's queued array tasks, one per line, from `squeue`.
pub fn read_queue() -> Result<Vec<QueueEntry>, RefineError> {
    let out = Command::new("squeue")
        .args(["--noheader", "--array", "--me", "--format=%F|%K|%T|%r"])
        .output()
        .map_err(|e| {
            RefineError::Campaign(format!(
                "cannot run squeue ({e}); the running and pending jobs of a Slurm campaign \
                 come from it: run this on a node with Slurm's client commands"
            ))
        })?;
    if !out.status.success() {
        return Err(RefineError::Campaign(format!(
            "squeue failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        )));
    }
    Ok(parse_queue(&String::from_utf8_lossy(&out.stdout)))
}

/// Where one job stands.
#[derive(Clone, Debug, PartialEq)]
pub enum JobState {
    Done,
    /// In the queue and running, as this Slurm task.
    Running {
        task: String,
    },
    /// In the queue and waiting, with Slurm's reason.
    Pending {
        task: String,
        reason: String,
    },
    /// Submitted or started, not done, no longer queued; its log when there is one.
    Failed {
        log: Option<PathBuf>,
    },
    /// Started outside Slurm (a local run, going on or killed), not done.
    Started,
    NotStarted,
}

impl JobState {
    pub fn label(&self) -> &'static str {
        match self {
            JobState::Done => "done",
            JobState::Running { .. } => "running",
            JobState::Pending { .. } => "pending",
            JobState::Failed { .. } => "failed",
            JobState::Started => "started",
            JobState::NotStarted => "not started",
        }
    }
}

/// The queue entry of `job`, if its latest submission is still queued.
pub fn queued<'q>(
    plan: &Plan,
    submitted: &Submitted,
    queue: &'q [QueueEntry],
    job: &PlannedJob,
) -> Option<&'q QueueEntry> {
    let index = plan.stage_jobs(&job.stage).position(|j| j.id == job.id)?;
    // Later submissions replace earlier ones: only the newest counts.
    let sub = submitted
        .submissions
        .iter()
        .rev()
        .find(|s| s.stage == job.stage && s.tasks.contains_key(&index))?;
    queue
        .iter()
        .find(|e| e.array_job == sub.slurm_job && e.index == index)
}

/// A file that exists once `job` has begun.
fn started(job: &PlannedJob) -> bool {
    match job.task {
        Task::Train { .. } => job.out_dir.join(super::jobs::JOB_FILE).is_file(),
        Task::Rl2Run => job.out_dir.join("run.json").is_file(),
        Task::Misocp | Task::Optima | Task::Mpc { .. } => job.out_dir.is_dir(),
        Task::Report => false,
    }
}

/// Every job's state, in plan order.
pub fn job_states(
    plan: &Plan,
    submitted: Option<&Submitted>,
    queue: &[QueueEntry],
) -> Vec<(String, JobState)> {
    plan.jobs
        .iter()
        .map(|job| {
            let state = if plan.job_is_done(job) {
                JobState::Done
            } else if let Some(e) = submitted.and_then(|s| queued(plan, s, queue, job)) {
                match e.state.as_str() {
                    "PENDING" => JobState::Pending {
                        task: e.task_id(),
                        reason: e.reason.clone(),
                    },
                    _ => JobState::Running { task: e.task_id() },
                }
            } else if let Some(s) = submitted.filter(|s| s.has_submitted(plan, job)) {
                JobState::Failed {
                    log: s.latest_log(plan, job),
                }
            } else if started(job) {
                JobState::Started
            } else {
                JobState::NotStarted
            };
            (job.id.clone(), state)
        })
        .collect()
}

/// The text `--status` prints: a line per job and a count line.
pub fn status_report(plan: &Plan) -> Result<String, RefineError> {
    let submitted = Submitted::read_if_any(&plan.settings.out_dir)?;
    let mut note = String::new();
    let queue = match &submitted {
        Some(_) => read_queue().unwrap_or_else(|e| {
            note = format!("note: {e}; queued jobs show as failed\n");
            Vec::new()
        }),
        None => Vec::new(),
    };
    let states = job_states(plan, submitted.as_ref(), &queue);
    let width = states.iter().map(|(id, _)| id.len()).max().unwrap_or(0);
    let mut out = format!(
        "campaign {} ({} jobs; Slurm submissions: {})\n",
        plan.settings.out_dir.display(),
        plan.jobs.len(),
        match &submitted {
            Some(s) => format!(
                "{} in {}",
                s.submissions.len(),
                plan.settings.out_dir.join(SUBMITTED_FILE).display()
            ),
            None => "none".into(),
        }
    );
    out.push_str(&note);
    let labels = [
        "done",
        "running",
        "pending",
        "failed",
        "started",
        "not started",
    ];
    let mut counts = [0usize; 6];
    for (id, state) in &states {
        let detail = match state {
            JobState::Running { task } => format!(" (slurm {task})"),
            JobState::Pending { task, reason } if reason == NEVER_SATISFIED => {
                format!(" (slurm {task}: {reason}, a job it waits for failed; --resubmit)")
            }
            JobState::Pending { task, reason } if reason.is_empty() || reason == "None" => {
                format!(" (slurm {task})")
            }
            JobState::Pending { task, reason } => format!(" (slurm {task}: {reason})"),
            JobState::Failed { log: Some(log) } => format!(" (log {})", log.display()),
            _ => String::new(),
        };
        if let Some(i) = labels.iter().position(|l| *l == state.label()) {
            counts[i] += 1;
        }
        out.push_str(&format!("{id:width$}  {}{detail}\n", state.label()));
    }
    let summary: Vec<String> = labels
        .iter()
        .zip(counts)
        .filter(|(l, n)| *n > 0 || **l == "done")
        .map(|(l, n)| format!("{n} {l}"))
        .collect();
    out.push_str(&format!("{} jobs: {}\n", states.len(), summary.join(", ")));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn queue_lines_of_array_tasks() {
        let text = "12|0|RUNNING|None\n12|3|PENDING|JobArrayTaskLimit\n13|0|PENDING|DependencyNeverSatisfied\n9|N/A|PENDING|Priority\n";
        let q = parse_queue(text);
        assert_eq!(q.len(), 3);
        assert_eq!(q[1].task_id(), "12_3");
        assert_eq!(q[1].reason, "JobArrayTaskLimit");
        assert_eq!(q[2].reason, NEVER_SATISFIED);
    }
}
