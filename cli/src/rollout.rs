//! `fbsafe rollout`: random-policy episodes.

use std::path::PathBuf;

use anyhow::Context;
use envs::{Control, EpisodeRunner, RandomPolicy, Scoring, StepObserver, StepRecord, TaskFile};

/// Arguments of `fbsafe rollout`.
#[derive(clap::Args, Debug, serde::Serialize, serde::Deserialize)]
pub struct RolloutArgs {
    /// Environment name (see `fbsafe envs`).
    #[arg(long, default_value = "BallRun")]
    pub(crate) env: String,
    /// Number of episodes.
    #[arg(long, default_value_t = 5)]
    pub(crate) episodes: usize,
    /// Seed of the environment resets and of the policy.
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Optional TOML task file (reward and/or cost) to score the same episodes with.
    #[arg(long)]
    pub(crate) task: Option<PathBuf>,
}

pub fn run(args: &RolloutArgs) -> anyhow::Result<()> {
    crate::checks::count("--episodes", args.episodes as u64, 1..=1_000_000)?;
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
    // The runner scores with the task file where it has a reward or cost; the env's own
    // totals are summed beside.
    let scoring = Scoring { reward: reward.as_ref(), cost: cost.as_ref(), gamma: 1.0 };
    let mut runner = EpisodeRunner::default();
    let (mut sum_ret, mut sum_cost) = (0.0, 0.0);
    for ep in 0..args.episodes {
        let mut own = EnvTotals::default();
        let e = runner.run(
            env.as_mut(),
            &mut policy,
            Some(args.seed.wrapping_add(ep as u64)),
            &scoring,
            &mut own,
        )?;
        sum_ret += own.ret;
        sum_cost += own.cost;
        let extra = if custom {
            let task_ret = if reward.is_some() { e.ret } else { 0.0 };
            let task_cost = if cost.is_some() { e.cost } else { 0.0 };
            format!("   {task_ret:>11.2} {task_cost:>9}")
        } else {
            String::new()
        };
        println!("{ep:>7} {:>6} {:>10.2} {:>6}{extra}", e.len, own.ret, own.cost);
    }
    let n = args.episodes.max(1) as f64;
    println!("mean return {:.2}, mean cost {:.2}", sum_ret / n, sum_cost / n);
    Ok(())
}

/// The env's own reward and cost, summed over an episode.
#[derive(Default)]
struct EnvTotals {
    ret: f64,
    cost: f64,
}

impl StepObserver for EnvTotals {
    fn on_step(&mut self, r: &StepRecord) -> Control {
        self.ret += r.step.reward;
        self.cost += r.step.cost;
        Control::Continue
    }
}
