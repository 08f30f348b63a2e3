//! `fbsafe grid run`: a plan's jobs on this machine, `workers` at a time, each once its
//! dependencies are done. Finished jobs (their marker present) are skipped, so an interrupted
//! grid resumes where it stopped; a failed job is reported with its log and its dependents are
//! not started, while every other job carries on.

use std::path::Path;
use std::time::Duration;

use super::job::{self, Ended, Running};
use super::plan::Plan;

/// What happened to each job.
#[derive(Clone, Debug, PartialEq)]
enum State {
    /// Finished earlier, or now.
    Done,
    /// Waiting for a worker or a dependency.
    Waiting,
    /// Running now.
    Running,
    /// Failed, with why.
    Failed(String),
    /// Not started: a dependency failed.
    Blocked(String),
}

/// The outcome of a grid run.
#[derive(Debug, Default)]
pub struct Summary {
    /// Jobs done before this run.
    pub already: usize,
    /// Jobs run to success now.
    pub ran: usize,
    /// `(job id, why)` of each failure.
    pub failed: Vec<(String, String)>,
    /// Jobs not started because a dependency failed.
    pub blocked: usize,
}

/// Runs every job of `plan` not yet `done`, with the binary `exe`, in `root`; each finished
/// one is published to the grid's results directory, when it has one.
pub fn run(plan: &Plan, root: &Path, exe: &Path, workers: usize, done: &[bool]) -> anyhow::Result<Summary> {
    let limit = Duration::from_secs(60 * plan.spec.resources.time_minutes);
    let index = |id: &str| plan.jobs.iter().position(|j| j.id == id);
    let mut states: Vec<State> = done.iter().map(|&d| if d { State::Done } else { State::Waiting }).collect();
    let mut summary =
        Summary { already: states.iter().filter(|s| **s == State::Done).count(), ..Default::default() };
    let todo = plan.jobs.len() - summary.already;
    if todo == 0 {
        return Ok(summary);
    }
    tracing::info!(
        "{todo} of {} jobs to run, {workers} at a time ({} done before)",
        plan.jobs.len(),
        summary.already
    );
    let mut progress = jobkit::progress::Progress::new("jobs", todo as u64);
    let mut running: Vec<Running> = Vec::new();
    loop {
        // Block the dependents of failures; start what is ready.
        for i in 0..plan.jobs.len() {
            if states[i] != State::Waiting {
                continue;
            }
            let deps: Vec<&State> =
                plan.jobs[i].deps.iter().filter_map(|d| index(d)).map(|d| &states[d]).collect();
            if let Some(bad) = plan.jobs[i]
                .deps
                .iter()
                .find(|d| index(d).is_none_or(|k| matches!(states[k], State::Failed(_) | State::Blocked(_))))
            {
                states[i] = State::Blocked(bad.clone());
                summary.blocked += 1;
            } else if running.len() < workers && deps.iter().all(|s| **s == State::Done) {
                let job = &plan.jobs[i];
                tracing::info!("starting {}", job.id);
                match job::spawn(exe, root, job, i, limit) {
                    Ok(r) => {
                        running.push(r);
                        states[i] = State::Running;
                    }
                    Err(e) => {
                        summary.failed.push((job.id.clone(), format!("{e:#}")));
                        states[i] = State::Failed(format!("{e:#}"));
                    }
                }
            }
        }
        let mut k = 0;
        while k < running.len() {
            let i = running[k].index;
            match running[k].poll(root, &plan.jobs[i]) {
                None => k += 1,
                Some(ended) => {
                    running.swap_remove(k);
                    match ended {
                        Ended::Done(secs) => match publish(plan, root, &plan.jobs[i]) {
                            Ok(()) => {
                                tracing::info!("done {} in {secs:.0} s", plan.jobs[i].id);
                                states[i] = State::Done;
                                summary.ran += 1;
                            }
                            Err(e) => {
                                let why = format!("{e:#}");
                                tracing::error!(
                                    "{} is done, but publishing it failed: {why}",
                                    plan.jobs[i].id
                                );
                                summary.failed.push((plan.jobs[i].id.clone(), why.clone()));
                                states[i] = State::Failed(why);
                            }
                        },
                        Ended::Failed(why) => {
                            tracing::error!("{} failed: {why}", plan.jobs[i].id);
                            summary.failed.push((plan.jobs[i].id.clone(), why.clone()));
                            states[i] = State::Failed(why);
                        }
                    }
                    let finished = summary.ran + summary.failed.len() + summary.blocked;
                    progress.update(
                        finished as u64,
                        format!("{} running, {} failed", running.len(), summary.failed.len()),
                    );
                }
            }
        }
        if running.is_empty() && !states.contains(&State::Waiting) {
            break;
        }
        if running.is_empty() && !can_start(plan, &states) && !can_block(plan, &states) {
            // Nothing runs and nothing can start: only a plan with a cycle or an unknown
            // dependency gets here.
            anyhow::bail!("the plan's remaining jobs wait on jobs that never run (a broken plan.json?)");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(summary)
}

/// Copies a finished job's small outputs to the grid's results directory, when it has one.
fn publish(plan: &Plan, root: &Path, job: &super::plan::Job) -> anyhow::Result<()> {
    match &plan.spec.results {
        Some(results) => super::results::publish(root, results, job),
        None => Ok(()),
    }
}

/// Whether some waiting job has a dependency that failed or was blocked: the next pass blocks
/// it (and so on down), and the run ends with its summary.
fn can_block(plan: &Plan, states: &[State]) -> bool {
    plan.jobs.iter().enumerate().any(|(i, j)| {
        states[i] == State::Waiting
            && j.deps.iter().any(|d| {
                plan.jobs
                    .iter()
                    .position(|x| &x.id == d)
                    .is_some_and(|k| matches!(states[k], State::Failed(_) | State::Blocked(_)))
            })
    })
}

/// Whether some waiting job has every dependency done.
fn can_start(plan: &Plan, states: &[State]) -> bool {
    plan.jobs.iter().enumerate().any(|(i, j)| {
        states[i] == State::Waiting
            && j.deps
                .iter()
                .all(|d| plan.jobs.iter().position(|x| &x.id == d).is_some_and(|k| states[k] == State::Done))
    })
}
