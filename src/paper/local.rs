//! The local executor: the plan's stages in order on this machine, the jobs of the
//! train stage on a pool of worker threads (each training is one job), with progress
//! and an estimate of the time left.

use std::collections::VecDeque;
use std::sync::Mutex;
use std::time::Instant;

use crate::refine::RefineError;

use super::campaign::{Campaign, JobRun};
use super::plan::{PlannedJob, Task};
use super::ReproduceOutcome;

/// Runs every job of the campaign that is not done, then its report.
pub fn run(
    campaign: &Campaign,
    threads: usize,
    progress: bool,
) -> Result<ReproduceOutcome, RefineError> {
    let plan = &campaign.plan;
    let mut ran_any = false;
    for stage in plan.stages() {
        let jobs: Vec<&PlannedJob> = plan
            .stage_jobs(stage)
            .filter(|j| j.task != Task::Report)
            .collect();
        if jobs.is_empty() {
            continue;
        }
        ran_any |= if jobs.len() == 1 {
            let outcome = campaign.run_job(jobs[0], progress)?;
            if let (true, JobRun::Ran(line)) = (progress, &outcome) {
                eprintln!("reproduce: {line}");
            }
            outcome != JobRun::AlreadyDone
        } else {
            run_pool(campaign, &jobs, threads, progress)?
        };
    }
    // The report is cheap and is made again whenever a job ran in this process (its
    // inputs changed); a campaign found finished changes no file.
    let report = plan
        .jobs
        .iter()
        .find(|j| j.task == Task::Report)
        .filter(|j| ran_any || !j.is_done());
    match report {
        Some(_) => super::collect::report(campaign),
        None => super::read_outcome(plan),
    }
}

/// Seconds left when `done` of the `total` jobs to run ended `elapsed_s` after the
/// start. The workers run in parallel, so `elapsed_s / done` is already the wall time
/// per job at the pool's pace: no further division by the number of threads.
fn time_left_s(elapsed_s: f64, done: usize, total: usize) -> f64 {
    elapsed_s / done.max(1) as f64 * total.saturating_sub(done) as f64
}

/// Runs `jobs` on `threads` workers; whether any of them ran (was not done already).
fn run_pool(
    campaign: &Campaign,
    jobs: &[&PlannedJob],
    threads: usize,
    progress: bool,
) -> Result<bool, RefineError> {
    // Jobs finished before this process are instant and count in no estimate: the
    // time left is what the jobs trained here took, times those still to train.
    let to_run = jobs.iter().filter(|j| !j.is_done()).count();
    if progress && to_run < jobs.len() {
        eprintln!(
            "reproduce: {} of {} jobs of this stage already done; {to_run} to run",
            jobs.len() - to_run,
            jobs.len()
        );
    }
    let queue: Mutex<VecDeque<&PlannedJob>> = Mutex::new(jobs.iter().copied().collect());
    let ran: Mutex<usize> = Mutex::new(0);
    let first_error: Mutex<Option<RefineError>> = Mutex::new(None);
    let started = Instant::now();
    let threads = threads.clamp(1, jobs.len().max(1));
    let episodes = campaign.plan.settings.episodes;

    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| loop {
                let job = queue.lock().ok().and_then(|mut q| q.pop_front());
                let Some(job) = job else { break };
                if first_error.lock().map(|e| e.is_some()).unwrap_or(true) {
                    break;
                }
                if progress && !job.is_done() {
                    if let Task::Train { row, seed, .. } = &job.task {
                        eprintln!(
                            "reproduce: training {row} with seed {seed} ({episodes} episodes)"
                        );
                    }
                }
                match campaign.run_job(job, false) {
                    Ok(JobRun::AlreadyDone) => {}
                    Ok(JobRun::Ran(line)) => {
                        let Ok(mut n) = ran.lock() else { break };
                        *n += 1;
                        if progress {
                            let left = time_left_s(started.elapsed().as_secs_f64(), *n, to_run);
                            eprintln!(
                                "reproduce: [{}/{to_run}] {line}; about {:.0} min left",
                                *n,
                                left / 60.0
                            );
                        }
                    }
                    Err(e) => {
                        if let Ok(mut slot) = first_error.lock() {
                            slot.get_or_insert(e);
                        }
                    }
                }
            });
        }
    });
    if let Some(e) = first_error.into_inner().ok().flatten() {
        return Err(e);
    }
    Ok(ran.into_inner().map_or(true, |n| n > 0))
}

#[cfg(test)]
mod tests {
    use super::time_left_s;

    #[test]
    fn time_left_counts_the_parallel_pace_once() {
        // Two workers, 8-minute jobs: 4 of 15 done after 16 minutes, 11 left at two at a
        // time is 44 minutes (the old estimate divided by the threads again: 22).
        assert_eq!(time_left_s(16.0 * 60.0, 4, 15) / 60.0, 44.0);
        assert_eq!(time_left_s(100.0, 5, 5), 0.0);
        assert_eq!(time_left_s(0.0, 0, 3), 0.0);
    }

    #[test]
    fn jobs_found_done_do_not_shorten_the_estimate() {
        // 30 jobs, 12 done before a resume: 18 to train here. After the first one
        // (6 minutes), 17 are left at 6 minutes each, not "about 0 min".
        assert_eq!(time_left_s(6.0 * 60.0, 1, 18) / 60.0, 102.0);
    }
}
