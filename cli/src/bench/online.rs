//! `fbsafe bench online`: TRPO-Lag / PPO-Lag training, `onpolicy` beside FSRL's own code
//! (fast-safe-rl on PyTorch, `scripts/peers/fsrl_peer.py`) with the same settings, the same
//! epochs and the same thread count, in one invocation: each epoch's mean training-episode
//! reward and cost side by side, and the wall time per million env steps as a ratio. Ours runs
//! on the native env, FSRL on the real Bullet-Safety-Gym (its env time is printed apart).

use std::path::PathBuf;

use anyhow::Context;
use onpolicy::{Algorithm, CostSchedule, EpochRecord, TrainConfig};

/// Arguments of `fbsafe bench online`.
#[derive(clap::Args)]
pub struct OnlineBenchArgs {
    /// Python with torch, tianshou 0.5.0, fast-safe-rl 0.1.0 and bullet-safety-gym; without it
    /// only ours runs.
    #[arg(long)]
    python: Option<PathBuf>,
    /// Native env (the peer runs `Safety{ENV}-v0`).
    #[arg(long, default_value = "BallRun")]
    env: String,
    /// trpo-lag or ppo-lag.
    #[arg(long, default_value = "trpo-lag")]
    algorithm: String,
    /// Epochs of 10,000 env steps.
    #[arg(long, default_value_t = 3)]
    epochs: usize,
    /// The fixed cost limit.
    #[arg(long, default_value_t = 30.0)]
    cost_limit: f64,
    /// Threads (both sides).
    #[arg(long, default_value_t = crate::checks::cores())]
    threads: usize,
}

pub(super) fn bench_online(args: &OnlineBenchArgs) -> anyhow::Result<()> {
    let algorithm = Algorithm::parse(&args.algorithm).context("--algorithm")?;
    crate::checks::count("--epochs", args.epochs as u64, 1..=1000)?;
    let threads = crate::checks::threads(args.threads)?;
    let cfg = TrainConfig {
        epochs: args.epochs,
        schedule: CostSchedule::Fixed(args.cost_limit),
        pid: (0.05, 0.005, 0.1),
        ..TrainConfig::fixed(algorithm, args.cost_limit)
    };
    cfg.check().map_err(anyhow::Error::msg)?;
    nn::set_threads(threads);
    let env = args.env.clone();
    let ours = onpolicy::train(
        &|| envs::make(&env),
        &cfg,
        onpolicy::Hooks { episodes: None, epoch: &mut |_| true },
    )?
    .curve;
    nn::set_threads(1);
    let peer: Option<Vec<serde_json::Value>> = match &args.python {
        Some(py) => {
            let flags = super::peer::flags(&[
                ("env", format!("Safety{}-v0", args.env)),
                ("algo", algorithm.name().to_string()),
                ("epochs", args.epochs.to_string()),
                ("cost-limit", args.cost_limit.to_string()),
                ("threads", threads.to_string()),
            ]);
            let text = super::peer::stdout(py, &super::peer::script("peers/fsrl_peer.py"), &flags)?;
            Some(
                text.lines()
                    .filter(|l| l.starts_with('{'))
                    .map(serde_json::from_str)
                    .collect::<Result<_, _>>()?,
            )
        }
        None => None,
    };
    println!(
        "{} on {} at cost limit {}, {threads} thread(s); mean training-episode reward / cost per epoch",
        algorithm.name(),
        args.env,
        args.cost_limit
    );
    println!("{:>6} {:>12} {:>12} {:>10} {:>10}", "epoch", "ours R", "FSRL R", "ours C", "FSRL C");
    let field = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    for (i, r) in ours.iter().enumerate() {
        let p = peer.as_ref().and_then(|p| p.get(i));
        let (pr, pc) = p.map_or((f64::NAN, f64::NAN), |p| (field(p, "reward"), field(p, "cost")));
        println!("{:>6} {:>12.1} {:>12.1} {:>10.2} {:>10.2}", r.epoch, r.train_reward, pr, r.train_cost, pc);
    }
    let per_m = |secs: f64, steps: f64| secs / steps * 1e6;
    let (secs, env_secs): (f64, f64) = ours
        .iter()
        .map(|r: &EpochRecord| (r.secs, r.env_secs))
        .fold((0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
    let steps = ours.last().map_or(1, |r| r.env_steps) as f64;
    println!(
        "ours: {:.0} s per million env steps ({:.1} % in env steps)",
        per_m(secs, steps),
        100.0 * env_secs / secs
    );
    if let Some(p) = &peer {
        let psecs: f64 = p.iter().map(|v| field(v, "secs")).sum();
        let pcollect: f64 = p.iter().map(|v| field(v, "collect_secs")).sum();
        let psteps = p.last().map_or(1.0, |v| field(v, "env_steps"));
        println!(
            "FSRL: {:.0} s per million env steps ({:.1} % collecting, real simulator); ours is {:.2}x faster overall, {:.2}x on the updates alone",
            per_m(psecs, psteps),
            100.0 * pcollect / psecs,
            per_m(psecs, psteps) / per_m(secs, steps),
            per_m(psecs - pcollect, psteps) / per_m(secs - env_secs, steps),
        );
    }
    Ok(())
}
