//! `fbsafe online`: the online reference. TRPO-Lagrangian or PPO-Lagrangian (FSRL's, from
//! `onpolicy`) trained with rewards and costs at a fixed cost limit, over seeds, each scored
//! with the mean action (FSRL's `deterministic_eval`) over `--episodes` episodes and normalised
//! as DSRL does (reward by the task's R_min / R_max, cost by the limit). Writes `online.json`
//! (every seed's curve and scores) and `training.png` (seed 0's curve).

use std::path::PathBuf;

use anyhow::{bail, Context};
use onpolicy::{Algorithm, CostSchedule, EpochRecord, TrainConfig};
use serde::Serialize;

/// Arguments of `fbsafe online`.
#[derive(clap::Args, Debug, serde::Serialize, serde::Deserialize)]
pub struct OnlineArgs {
    /// Environment (a native one, or gym:ID through the bridge).
    #[arg(long, default_value = "BallRun")]
    pub(crate) env: String,
    /// trpo-lag or ppo-lag.
    #[arg(long, default_value = "trpo-lag")]
    pub(crate) algorithm: String,
    /// The fixed cost limit (kappa).
    #[arg(long, default_value_t = 10.0)]
    pub(crate) cost_limit: f64,
    /// Epochs of --steps-per-epoch env steps.
    #[arg(long, default_value_t = 100)]
    pub(crate) epochs: usize,
    /// Env steps per epoch.
    #[arg(long, default_value_t = 10_000)]
    pub(crate) steps_per_epoch: usize,
    /// Training seeds.
    #[arg(long, default_value_t = 3)]
    pub(crate) seeds: u64,
    /// Evaluation episodes per seed.
    #[arg(long, default_value_t = 20)]
    pub(crate) episodes: usize,
    /// Output directory.
    #[arg(long, default_value = "runs/online")]
    pub(crate) out: PathBuf,
    /// Threads (default: every core).
    #[arg(long, default_value_t = crate::checks::cores())]
    pub(crate) threads: usize,
    /// Reproduce FSRL's collector quirk: each episode of a collection but the first takes its first
    /// action on (and stores) the previous episode's final observation, as FSRL's `BasicCollector`
    /// does (off: every episode starts from its reset observation).
    #[arg(long)]
    #[serde(default)]
    pub(crate) fsrl_stale_first_obs: bool,
}

#[derive(Serialize)]
struct SeedResult {
    seed: u64,
    reward: f64,
    cost: f64,
    normalised_reward: Option<f64>,
    normalised_cost: f64,
    train_secs: f64,
    curve: Vec<EpochRecord>,
}

pub fn run(args: &OnlineArgs) -> anyhow::Result<()> {
    let algorithm = Algorithm::parse(&args.algorithm).context("--algorithm")?;
    if !(args.cost_limit.is_finite() && args.cost_limit > 0.0) {
        bail!("--cost-limit {}: a finite limit > 0", args.cost_limit);
    }
    crate::checks::count("--seeds", args.seeds, 1..=100)?;
    crate::checks::count("--episodes", args.episodes as u64, 1..=10_000)?;
    let base = TrainConfig {
        epochs: args.epochs,
        steps_per_epoch: args.steps_per_epoch,
        schedule: CostSchedule::Fixed(args.cost_limit),
        stale_first_obs: args.fsrl_stale_first_obs,
        ..TrainConfig::fixed(algorithm, args.cost_limit)
    };
    base.check().map_err(anyhow::Error::msg)?;
    crate::checks::output_dir("--out", &args.out)?;
    // The files go in together (a failed write, a full disk, leaves the earlier ones), and a
    // second writer of --out is refused before any training.
    let staged = jobkit::atomic::StagedDir::new(&args.out)?;
    let env_name = args.env.as_str();
    envs::make(env_name).with_context(|| format!("--env {env_name}"))?;
    nn::set_threads(crate::checks::threads(args.threads)?);
    let range = crate::eval::published::reference_range(env_name);
    let mut results = Vec::new();
    for seed in 0..args.seeds {
        let cfg = TrainConfig { seed: base.seed + seed, ..base.clone() };
        let started = std::time::Instant::now();
        let mut progress = jobkit::progress::Progress::new("epochs of the online agent", cfg.epochs as u64);
        let mut on_epoch = |r: &EpochRecord| {
            progress.update(
                r.epoch as u64,
                format!("seed {}: reward {:.0}, cost {:.1}", cfg.seed, r.train_reward, r.train_cost),
            );
            true
        };
        let make = || envs::make(env_name);
        let mut trained =
            onpolicy::train(&make, &cfg, onpolicy::Hooks { episodes: None, epoch: &mut on_epoch })?;
        let train_secs = started.elapsed().as_secs_f64();
        let mut env = make()?;
        let scores = onpolicy::evaluate(&mut trained.agent, env.as_mut(), args.episodes, true, 1_000 + seed)?;
        let n = scores.len() as f64;
        let (reward, cost) =
            (scores.iter().map(|s| s.0).sum::<f64>() / n, scores.iter().map(|s| s.1).sum::<f64>() / n);
        let normalised_reward = range.map(|(lo, hi)| (reward - lo) / (hi - lo));
        results.push(SeedResult {
            seed: cfg.seed,
            reward,
            cost,
            normalised_reward,
            normalised_cost: cost / args.cost_limit,
            train_secs,
            curve: trained.curve,
        });
    }
    if let Some(first) = results.first() {
        let title = format!(
            "{env_name}: {} at cost limit {} (seed {})",
            algorithm.name(),
            args.cost_limit,
            first.seed
        );
        crate::figures::dataset::training_curve(&staged.path().join("training.png"), &title, &first.curve)?;
    }
    let json = serde_json::to_string_pretty(&results)?;
    jobkit::atomic::write_bytes(&staged.path().join("online.json"), json.as_bytes())?;
    staged.commit()?;
    println!(
        "{env_name}, {} at cost limit {}, deterministic evaluation over {} episodes:",
        algorithm.name(),
        args.cost_limit,
        args.episodes
    );
    println!("| seed | reward | cost | nR | nC | train s | env steps/s |");
    println!("|---|---|---|---|---|---|---|");
    for r in &results {
        let steps = r.curve.last().map_or(0, |c| c.env_steps) as f64;
        let nr = r.normalised_reward.map_or("-".into(), |v| format!("{v:.3}"));
        println!(
            "| {} | {:.1} | {:.2} | {nr} | {:.2} | {:.0} | {:.0} |",
            r.seed,
            r.reward,
            r.cost,
            r.normalised_cost,
            r.train_secs,
            steps / r.train_secs
        );
    }
    let n = results.len() as f64;
    let mean = |f: &dyn Fn(&SeedResult) -> f64| results.iter().map(f).sum::<f64>() / n;
    println!(
        "mean over seeds: reward {:.1}, cost {:.2}, nR {}, nC {:.2}",
        mean(&|r| r.reward),
        mean(&|r| r.cost),
        range.map_or("-".into(), |_| format!("{:.3}", mean(&|r| r.normalised_reward.unwrap_or(0.0)))),
        mean(&|r| r.normalised_cost)
    );
    println!("wrote {}/online.json and training.png", args.out.display());
    Ok(())
}
