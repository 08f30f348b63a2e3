//! `fbsafe rollout`: random-policy episodes.

use std::path::PathBuf;

use anyhow::Context;
use envs::{Policy, RandomPolicy, Step, TaskFile, Transition};

/// Arguments of `fbsafe rollout`.
#[derive(clap::Args)]
pub struct RolloutArgs {
    /// Environment name (see `fbsafe envs`).
    #[arg(long, default_value = "BallRun")]
    env: String,
    /// Number of episodes.
    #[arg(long, default_value_t = 5)]
    episodes: usize,
    /// Seed of the environment resets and of the policy.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Optional TOML task file (reward and/or cost) to score the same episodes with.
    #[arg(long)]
    task: Option<PathBuf>,
}

pub fn run(args: &RolloutArgs) -> anyhow::Result<()> {
    let mut env = envs::make(&args.env)?;
    let task = match &args.task {
        Some(path) => Some(TaskFile::load(path)?),
        None => None,
    };
    let reward = task
        .as_ref()
        .and_then(|t| t.reward.as_ref())
        .map(|r| r.bind(env.spec()))
        .transpose()
        .context("binding the task file's reward")?;
    let cost = task
        .as_ref()
        .and_then(|t| t.cost.as_ref())
        .map(|c| c.bind(env.spec()))
        .transpose()
        .context("binding the task file's cost")?;

    let mut policy = RandomPolicy::new(env.spec().action_space.clone(), args.seed);
    let mut action = vec![0.0; env.spec().action_dim()];
    let mut step = Step::default();
    let custom = reward.is_some() || cost.is_some();
    println!(
        "{} random-policy episodes of {} (seed {}){}",
        args.episodes,
        args.env,
        args.seed,
        if custom { "; task-file columns score the same steps" } else { "" }
    );
    println!(
        "{:>7} {:>6} {:>10} {:>6}{}",
        "episode",
        "steps",
        "return",
        "cost",
        if custom { "   task-return task-cost" } else { "" }
    );
    let (mut sum_ret, mut sum_cost) = (0.0, 0.0);
    for ep in 0..args.episodes {
        let mut obs = env.reset(Some(args.seed.wrapping_add(ep as u64)));
        policy.reset();
        let (mut ret, mut c, mut len, mut task_ret, mut task_cost) = (0.0, 0.0, 0, 0.0, 0.0);
        loop {
            policy.act(&obs, &mut action);
            env.step_into(&action, &mut step)?;
            let t = Transition { obs: &obs, action: &action, next_obs: &step.obs };
            task_ret += reward.as_ref().map_or(0.0, |r| r.eval(&t));
            task_cost += cost.as_ref().map_or(0.0, |k| k.cost(&t));
            ret += step.reward;
            c += step.cost;
            len += 1;
            obs.clone_from(&step.obs);
            if step.done() {
                break;
            }
        }
        sum_ret += ret;
        sum_cost += c;
        let extra = if custom { format!("   {task_ret:>11.2} {task_cost:>9}") } else { String::new() };
        println!("{ep:>7} {len:>6} {ret:>10.2} {c:>6}{extra}");
    }
    let n = args.episodes.max(1) as f64;
    println!("mean return {:.2}, mean cost {:.2}", sum_ret / n, sum_cost / n);
    Ok(())
}
