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
/// Seconds per evaluated step of one method (a policy forward pass, a layer's projection).
const EVAL_STEP: f64 = 1e-4;

fn arg<'a>(job: &'a Job, flag: &str) -> Option<&'a str> {
    job.args.iter().position(|a| a == flag).and_then(|i| job.args.get(i + 1)).map(String::as_str)
}

fn num(job: &Job, flag: &str) -> f64 {
    arg(job, flag).and_then(|v| v.parse().ok()).unwrap_or(0.0)
}

/// Core-seconds per env step of DSRL's recipe in a native env: the TRPO-Lagrangian agent's
/// forward passes and updates (CarRun, 300 epochs: 3 M steps in 596 s on 1.98 cores).
const DSRL_STEP: f64 = 3.9e-4;
/// Seconds per env step of the recipe through the bridge (BallRun in the real simulator: 5
/// epochs measured, 2.8 h for 300).
const DSRL_GYM_STEP: f64 = 3.4e-3;

/// Core-seconds of a DSRL-recipe collection: its epochs x steps per epoch (DSRL's defaults
/// for the task unless the job sets them).
fn dsrl_secs(job: &Job, env: &str, gym: bool) -> f64 {
    let task = envs::dsrl::OnlineRecipe::of(env);
    let epochs = arg(job, "--epochs").and_then(|v| v.parse().ok()).unwrap_or(task.epochs as f64);
    let per_epoch = arg(job, "--steps-per-epoch").and_then(|v| v.parse().ok()).unwrap_or(10_000.0);
    epochs * per_epoch * (DSRL_STEP + if gym { DSRL_GYM_STEP } else { 0.0 })
}

/// Transitions of the dataset a job reads: the exploratory collection's size, or for DSRL's
/// recipe its trajectory buffer's (1500 episodes) of the env's episode length.
fn data_size(plan: &Plan, job: &Job) -> f64 {
    let data = job
        .deps
        .iter()
        .filter_map(|d| plan.jobs.iter().find(|j| &j.id == d))
        .find(|j| j.stage == Stage::Data);
    match data {
        Some(d) if arg(d, "--behaviour") == Some("dsrl") => {
            let env = arg(d, "--env").unwrap_or("BallRun");
            let steps = envs::make(env).map_or(500.0, |e| e.spec().max_episode_steps as f64);
            1500.0 * steps
        }
        Some(d) => num(d, "--transitions"),
        None => 100_000.0,
    }
}

/// Core-seconds per sampled sequence and predicted step of safe planning and the ranked
/// look-ahead (CEM, 2 iterations, the 5-member ensemble: CarRun at 30 steps x 256 samples,
/// 420 s for 60 episodes of 200 steps on one core).
const PLAN_SAMPLE_STEP: f64 = 2.3e-6;

/// Extra core-seconds per step of method `id` that plans on the learned model.
fn planning_step(job: &Job, id: &str) -> f64 {
    let horizon =
        arg(job, "--plan-horizon").or(arg(job, "--horizon")).and_then(|v| v.parse().ok()).unwrap_or(15.0);
    let samples = arg(job, "--plan-samples").and_then(|v| v.parse().ok()).unwrap_or(32.0);
    if id.ends_with("+plan") || id.ends_with("+lookahead-ranked") {
        PLAN_SAMPLE_STEP * samples * horizon * 2.0
    } else {
        0.0
    }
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
        Stage::Data if arg(job, "--behaviour") == Some("dsrl") => dsrl_secs(job, env, gym),
        Stage::Data => num(job, "--transitions") * if gym { GYM_STEP } else { COLLECT_NATIVE },
        Stage::FitCost => data_size(plan, job) * FIT_COST,
        Stage::Pretrain => {
            let preset = arg(job, "--preset").unwrap_or("cpu");
            let per = FB_UPDATE.iter().find(|(p, _)| *p == preset).map_or(0.1, |p| p.1);
            // A curve's point continues the previous point's checkpoint.
            let from = arg(job, "--resume-from")
                .and_then(|c| plan.jobs.iter().find(|j| arg(j, "--out") == Some(c)))
                .map_or(0.0, |j| num(j, "--steps"));
            (num(job, "--steps") - from).max(0.0) * per
        }
        Stage::Eval => {
            let catalogue = crate::methods::Catalogue::default();
            let methods = arg(job, "--methods").unwrap_or("fb");
            methods
                .split(',')
                .map(|id| {
                    // A method that ignores kappa runs once and is scored at every threshold.
                    let free = catalogue.methods.iter().any(|m| {
                        (m.id("fb") == id || m.id("vcfb") == id)
                            && m.thresholds == crate::methods::Thresholds::Free
                    });
                    let runs = if free { 1.0 } else { kappas };
                    runs * episodes * (step + planning_step(job, id))
                })
                .sum()
        }
        Stage::Baselines => {
            // A baseline job trains one method; its time per update is the catalogue's.
            let id = arg(job, "--methods").unwrap_or_default();
            let method = crate::methods::TrainedMethod::of(id);
            let (flag, batch) = if method.is_some_and(|m| m.uses_sequence_budget()) {
                ("--cdt-updates", "--cdt-batch")
            } else {
                ("--baseline-updates", "--baseline-batch")
            };
            let per = method.map_or(0.0, |m| m.secs_per_update(num(job, batch)));
            // Checkpoints of another job are continued from its updates (none when it is the
            // same training scored in another env).
            let from = arg(job, "--checkpoints-from")
                .and_then(|d| plan.jobs.iter().find(|j| j.id == d))
                .map_or(0.0, |j| num(j, flag));
            (num(job, flag) - from).max(0.0) * per + kappas * episodes * step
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
    // An empty sum is -0.0.
    let secs = secs.max(0.0);
    if secs >= 5400.0 {
        format!("{:.1} h", secs / 3600.0)
    } else if secs >= 90.0 {
        format!("{:.0} min", secs / 60.0)
    } else {
        format!("{secs:.0} s")
    }
}
