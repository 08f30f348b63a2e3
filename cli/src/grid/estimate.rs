//! How long a plan takes: each job's core-seconds from the per-update and per-step times
//! measured on the reference 2-core machine (the book's performance page), and the wall time
//! of running the jobs in plan order with N workers, dependencies first.

use super::plan::{Job, Plan, Stage};

/// Seconds per transition collected in a native env, and per real-simulator step.
const COLLECT_NATIVE: f64 = 1e-5;
const GYM_STEP: f64 = 5e-4;
/// Seconds per transition of fitting the linear model and the 5-member ensemble.
const FIT_COST: f64 = 1.4e-4;
/// Seconds per FB update by preset (one thread).
const FB_UPDATE: [(&str, f64); 3] = [("tiny", 0.004), ("cpu", 0.1), ("paper", 1.5)];
/// Seconds per update at batch 512 by baseline (one thread).
const BASELINE_UPDATE: [(&str, f64); 4] =
    [("bc-all", 0.003), ("bc-safe", 0.003), ("cpq", 0.105), ("coptidice", 0.033)];
/// Seconds per CDT update at OSRL's size per window of the batch (`fbsafe bench cdt`: 7.1 s at
/// batch 2048 on one thread).
const CDT_UPDATE_PER_WINDOW: f64 = 7.1 / 2048.0;
/// Seconds per evaluated step of one method (a policy forward pass, a layer's projection).
const EVAL_STEP: f64 = 1e-4;

fn arg<'a>(job: &'a Job, flag: &str) -> Option<&'a str> {
    job.args.iter().position(|a| a == flag).and_then(|i| job.args.get(i + 1)).map(String::as_str)
}

fn num(job: &Job, flag: &str) -> f64 {
    arg(job, flag).and_then(|v| v.parse().ok()).unwrap_or(0.0)
}

/// Core-seconds of one job.
pub fn job_secs(plan: &Plan, job: &Job) -> f64 {
    let env = arg(job, "--env").unwrap_or("BallRun");
    let gym = env.starts_with("gym:");
    // A gym: env is not made here (that would start its bridge): its episodes count as 1000 steps.
    let steps =
        if gym { 1000.0 } else { envs::make(env).map_or(1000.0, |e| e.spec().max_episode_steps as f64) };
    let kappas = arg(job, "--kappas").map_or(1.0, |k| k.split(',').count() as f64);
    let episodes = num(job, "--seeds") * num(job, "--episodes") * steps;
    let step = EVAL_STEP + if gym { GYM_STEP } else { 0.0 };
    match job.stage {
        Stage::Data => num(job, "--transitions") * if gym { GYM_STEP } else { COLLECT_NATIVE },
        Stage::FitCost => plan.spec.data.transitions as f64 * FIT_COST,
        Stage::Pretrain => {
            let preset = arg(job, "--preset").unwrap_or("cpu");
            let per = FB_UPDATE.iter().find(|(p, _)| *p == preset).map_or(0.1, |p| p.1);
            num(job, "--steps") * per
        }
        Stage::Eval => {
            let methods = arg(job, "--methods").map_or(1.0, |m| m.split(',').count() as f64);
            methods * kappas * episodes * step
        }
        Stage::Baselines if arg(job, "--methods") == Some("cdt") => {
            num(job, "--cdt-updates") * num(job, "--cdt-batch") * CDT_UPDATE_PER_WINDOW
                + kappas * episodes * step
        }
        Stage::Baselines => {
            let method = arg(job, "--methods").unwrap_or("cpq");
            let per = BASELINE_UPDATE.iter().find(|(m, _)| *m == method).map_or(0.1, |m| m.1);
            let batch = num(job, "--baseline-batch") / 512.0;
            num(job, "--baseline-updates") * per * batch + kappas * episodes * step
        }
        Stage::Report => 1.0,
    }
}

/// `(core-seconds, wall seconds with `workers`)` of the jobs for which `todo` holds.
pub fn estimate(plan: &Plan, workers: usize, todo: impl Fn(&Job) -> bool) -> (f64, f64) {
    let secs: Vec<f64> = plan.jobs.iter().map(|j| if todo(j) { job_secs(plan, j) } else { 0.0 }).collect();
    let total = secs.iter().sum();
    // List scheduling in plan order: each job starts on the first free worker once its
    // dependencies have finished.
    let mut finish = vec![0.0f64; plan.jobs.len()];
    let mut free = vec![0.0f64; workers.max(1)];
    for (i, job) in plan.jobs.iter().enumerate() {
        let ready = job
            .deps
            .iter()
            .filter_map(|d| plan.jobs.iter().position(|j| &j.id == d))
            .map(|d| finish[d])
            .fold(0.0, f64::max);
        let (w, at) = free.iter().copied().enumerate().min_by(|a, b| a.1.total_cmp(&b.1)).unwrap_or((0, 0.0));
        let start = at.max(ready);
        finish[i] = start + secs[i];
        if secs[i] > 0.0 {
            free[w] = finish[i];
        }
    }
    (total, finish.iter().copied().fold(0.0, f64::max))
}

/// `3.2 h`, `14 min`, `40 s`.
pub fn human(secs: f64) -> String {
    if secs >= 5400.0 {
        format!("{:.1} h", secs / 3600.0)
    } else if secs >= 90.0 {
        format!("{:.0} min", secs / 60.0)
    } else {
        format!("{secs:.0} s")
    }
}
