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
            if let (true, JobRun::Ran(line) | JobRun::TookTraining(line)) = (progress, &outcome) {
                eprintln!("reproduce: {line}");
            }
            outcome != JobRun::AlreadyDone
        } else {
            run_pool(campaign, &jobs, threads, progress)?
        };
    }
    // The report is cheap and is made again whenever a job ran in this process or any
    // job's result is newer than it (its inputs changed); a campaign found finished
    // changes no file.
    let report = plan
        .jobs
        .iter()
        .find(|j| j.task == Task::Report)
        .filter(|j| ran_any || !plan.job_is_done(j));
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

/// `jobs` in groups of trainings of the same agent (the same
/// [`Campaign::training_key`]: with a designer that holds its design, Init., Mid. and
/// Fin. may be one design), each group where its first job stands; other jobs alone.
fn twin_groups<'a>(
    campaign: &Campaign,
    jobs: &[&'a PlannedJob],
) -> Result<Vec<Vec<&'a PlannedJob>>, RefineError> {
    let mut groups: Vec<(Option<serde_json::Value>, Vec<&'a PlannedJob>)> = Vec::new();
    for &job in jobs {
        let key = campaign.training_key(job)?;
        let twin = key
            .as_ref()
            .and_then(|k| groups.iter_mut().find(|(g, _)| g.as_ref() == Some(k)));
        match twin {
            Some((_, members)) => members.push(job),
            None => groups.push((key, vec![job])),
        }
    }
    Ok(groups.into_iter().map(|(_, members)| members).collect())
}

/// Runs `jobs` on `threads` workers; whether any of them ran (was not done already).
/// The jobs of a group of twins run one after the other on one worker, so that all but
/// the first take its training instead of training the same agent again beside it.
fn run_pool(
    campaign: &Campaign,
    jobs: &[&PlannedJob],
    threads: usize,
    progress: bool,
) -> Result<bool, RefineError> {
    let groups = twin_groups(campaign, jobs)?;
    // Jobs finished before this process are instant and count in no estimate: the
    // time left is what the trainings made here took, times the groups still to train
    // (a group whose training an RL2 round already made is counted too: an upper bound).
    let to_run = jobs.iter().filter(|j| !j.is_done()).count();
    let to_train = groups
        .iter()
        .filter(|g| g.iter().any(|j| !j.is_done()))
        .count();
    if progress && to_run < jobs.len() {
        eprintln!(
            "reproduce: {} of {} jobs of this stage already done; {to_run} to run",
            jobs.len() - to_run,
            jobs.len()
        );
    }
    let queue: Mutex<VecDeque<Vec<&PlannedJob>>> = Mutex::new(groups.into_iter().collect());
    // (jobs run, trainings made) in this process.
    let ran: Mutex<(usize, usize)> = Mutex::new((0, 0));
    let first_error: Mutex<Option<RefineError>> = Mutex::new(None);
    let started = Instant::now();
    let threads = threads.clamp(1, jobs.len().max(1));
    let episodes = campaign.plan.settings.episodes;

    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| loop {
                let group = queue.lock().ok().and_then(|mut q| q.pop_front());
                let Some(group) = group else { break };
                for (i, job) in group.into_iter().enumerate() {
                    if first_error.lock().map(|e| e.is_some()).unwrap_or(true) {
                        return;
                    }
                    // The group's later jobs take the first one's training.
                    if progress && !job.is_done() && i == 0 {
                        if let Task::Train { row, seed, .. } = &job.task {
                            eprintln!(
                                "reproduce: training {row} with seed {seed} ({episodes} episodes)"
                            );
                        }
                    }
                    let (line, trained) = match campaign.run_job(job, false) {
                        Ok(JobRun::AlreadyDone) => continue,
                        Ok(JobRun::Ran(line)) => (line, true),
                        Ok(JobRun::TookTraining(line)) => (line, false),
                        Err(e) => {
                            if let Ok(mut slot) = first_error.lock() {
                                slot.get_or_insert(e);
                            }
                            return;
                        }
                    };
                    let Ok(mut n) = ran.lock() else { return };
                    n.0 += 1;
                    n.1 += usize::from(trained);
                    if progress {
                        let left = time_left_s(started.elapsed().as_secs_f64(), n.1, to_train);
                        eprintln!(
                            "reproduce: [{}/{to_run}] {line}; about {:.0} min left",
                            n.0,
                            left / 60.0
                        );
                    }
                }
            });
        }
    });
    if let Some(e) = first_error.into_inner().ok().flatten() {
        return Err(e);
    }
    Ok(ran.into_inner().map_or(true, |n| n.0 > 0))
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
