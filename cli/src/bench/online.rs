//! `fbsafe bench online`: TRPO-Lag / PPO-Lag training, `onpolicy` beside FSRL's own code
//! (fast-safe-rl on PyTorch, `scripts/peers/fsrl_peer.py`) with the same settings, the same
//! epochs and the same thread count, in one invocation: each epoch's mean training-episode
//! reward and cost side by side, and the wall time per million env steps as a ratio. Ours runs
//! on the native env, FSRL on the real Bullet-Safety-Gym (its env time is printed apart); with
//! `--env gym:ID` ours trains in the real simulator too, through the bridge, so both sides step
//! the same physics.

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
    /// Native env (the peer runs `Safety{ENV}-v0`), or `gym:ID` for ours in the real simulator
    /// through the bridge (the peer runs `ID`).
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
    /// Training seeds, each run by both sides (FSRL with `--seed`); the summary gives the final
    /// epoch's mean and range over seeds.
    #[arg(long, default_value_t = 1)]
    seeds: u64,
    /// Threads (both sides).
    #[arg(long, default_value_t = crate::checks::cores())]
    threads: usize,
    /// Ours reproduces FSRL's collector quirk: each episode of a collection but the first takes
    /// its first action on (and stores) the previous episode's final observation, as FSRL's
    /// `BasicCollector` does (off: every episode starts from its reset observation).
    #[arg(long)]
    fsrl_stale_first_obs: bool,
}

/// How long FSRL may take for one seed: 30 minutes, or 2 minutes per epoch where that is more
/// (an epoch took 13.6-20 s on the 2-core machine).
fn peer_time_limit(epochs: usize) -> std::time::Duration {
    std::time::Duration::from_secs((120 * epochs as u64).max(1800))
}

/// One seed's final epoch.
struct Final {
    reward: f64,
    cost: f64,
}

/// Mean, smallest and largest of `values`.
fn spread(values: &[f64]) -> (f64, f64, f64) {
    let mean = values.iter().sum::<f64>() / values.len() as f64;
    let low = values.iter().copied().fold(f64::INFINITY, f64::min);
    let high = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (mean, low, high)
}

/// `mean [low, high]` of one column of the finals.
fn describe(finals: &[Final], pick: fn(&Final) -> f64) -> String {
    let (mean, low, high) = spread(&finals.iter().map(pick).collect::<Vec<_>>());
    format!("{mean:.2} [{low:.2}, {high:.2}]")
}

/// Whether our seeds' mean of a column lies inside FSRL's seeds' range.
fn within(ours: &[Final], peer: &[Final], pick: fn(&Final) -> f64) -> &'static str {
    let (mean, _, _) = spread(&ours.iter().map(pick).collect::<Vec<_>>());
    let (_, low, high) = spread(&peer.iter().map(pick).collect::<Vec<_>>());
    if (low..=high).contains(&mean) {
        "within"
    } else {
        "outside"
    }
}

/// One epoch of FSRL's run, as `fsrl_peer.py` prints it.
type PeerEpoch = serde_json::Value;

/// The number `key` of a peer epoch (NaN when missing).
fn field(v: &PeerEpoch, key: &str) -> f64 {
    v[key].as_f64().unwrap_or(f64::NAN)
}

/// The gym id FSRL runs for our `--env`: `ID` of `gym:ID`, else `Safety{ENV}-v0`.
fn peer_env_id(env: &str) -> String {
    match env.strip_prefix("gym:") {
        Some(id) => id.to_string(),
        None => format!("Safety{env}-v0"),
    }
}

/// FSRL's run of one seed with the same settings, one JSON line per epoch.
fn peer_run(
    py: &std::path::Path,
    args: &OnlineBenchArgs,
    algorithm: Algorithm,
    threads: usize,
    seed: u64,
) -> anyhow::Result<Vec<PeerEpoch>> {
    let flags = super::peer::flags(&[
        ("env", peer_env_id(&args.env)),
        ("algo", algorithm.name().to_string()),
        ("epochs", args.epochs.to_string()),
        ("cost-limit", args.cost_limit.to_string()),
        ("threads", threads.to_string()),
        ("seed", seed.to_string()),
    ]);
    let script = super::peer::script("peers/fsrl_peer.py");
    let text = super::peer::stdout_within(py, &script, &flags, peer_time_limit(args.epochs))?;
    Ok(text.lines().filter(|l| l.starts_with('{')).map(serde_json::from_str).collect::<Result<_, _>>()?)
}

pub(super) fn bench_online(args: &OnlineBenchArgs) -> anyhow::Result<()> {
    // A bad interpreter is refused before the Rust side spends its time.
    super::peer::check_python(args.python.as_deref())?;
    let algorithm = Algorithm::parse(&args.algorithm).context("--algorithm")?;
    crate::checks::count("--epochs", args.epochs as u64, 1..=1000)?;
    crate::checks::count("--seeds", args.seeds, 1..=20)?;
    let threads = crate::checks::threads(args.threads)?;
    let base = TrainConfig {
        epochs: args.epochs,
        schedule: CostSchedule::Fixed(args.cost_limit),
        pid: (0.05, 0.005, 0.1),
        stale_first_obs: args.fsrl_stale_first_obs,
        ..TrainConfig::fixed(algorithm, args.cost_limit)
    };
    base.check().map_err(anyhow::Error::msg)?;
    envs::make(&args.env).with_context(|| format!("--env {}", args.env))?;
    // Each seed's curves: ours, and FSRL's where a Python was given.
    let mut runs: Vec<(Vec<EpochRecord>, Vec<PeerEpoch>)> = Vec::new();
    for seed in 0..args.seeds {
        nn::set_threads(threads);
        let env = args.env.clone();
        let cfg = TrainConfig { seed: base.seed + seed, ..base.clone() };
        let ours = onpolicy::train(
            &|| envs::make(&env),
            &cfg,
            onpolicy::Hooks { episodes: None, epoch: &mut |_| true },
        )?
        .curve;
        nn::set_threads(1);
        let peer = match &args.python {
            Some(py) => peer_run(py, args, algorithm, threads, seed)?,
            None => Vec::new(),
        };
        let quirk =
            if args.fsrl_stale_first_obs { ", ours with FSRL's stale first observations" } else { "" };
        println!(
            "{} on {} at cost limit {}, {threads} thread(s), seed {seed}{quirk}; mean training-episode reward / cost per epoch",
            algorithm.name(),
            args.env,
            args.cost_limit
        );
        println!("{:>6} {:>12} {:>12} {:>10} {:>10}", "epoch", "ours R", "FSRL R", "ours C", "FSRL C");
        for (i, r) in ours.iter().enumerate() {
            let (pr, pc) =
                peer.get(i).map_or((f64::NAN, f64::NAN), |p| (field(p, "reward"), field(p, "cost")));
            println!(
                "{:>6} {:>12.1} {:>12.1} {:>10.2} {:>10.2}",
                r.epoch, r.train_reward, pr, r.train_cost, pc
            );
        }
        runs.push((ours, peer));
    }
    let ours_final: Vec<Final> = runs
        .iter()
        .filter_map(|(o, _)| o.last())
        .map(|r| Final { reward: r.train_reward, cost: r.train_cost })
        .collect();
    let peer_final: Vec<Final> = runs
        .iter()
        .filter_map(|(_, p)| p.last())
        .map(|v| Final { reward: field(v, "reward"), cost: field(v, "cost") })
        .collect();
    let ours_sum = |f: fn(&EpochRecord) -> f64| runs.iter().flat_map(|(o, _)| o).map(f).sum::<f64>();
    let peer_sum = |key: &str| runs.iter().flat_map(|(_, p)| p).map(|v| field(v, key)).sum::<f64>();
    let (secs, env_secs) = (ours_sum(|r| r.secs), ours_sum(|r| r.env_secs));
    let steps: f64 = runs.iter().filter_map(|(o, _)| o.last()).map(|r| r.env_steps as f64).sum();
    let per_m = |secs: f64, steps: f64| secs / steps.max(1.0) * 1e6;
    println!(
        "final epoch over {} seed(s), mean [smallest, largest]: ours reward {}, cost {}",
        args.seeds,
        describe(&ours_final, |f| f.reward),
        describe(&ours_final, |f| f.cost)
    );
    println!(
        "ours: {:.0} s per million env steps ({:.1} % in env steps)",
        per_m(secs, steps),
        100.0 * env_secs / secs
    );
    if !peer_final.is_empty() {
        let (psecs, pcollect) = (peer_sum("secs"), peer_sum("collect_secs"));
        let psteps: f64 = runs.iter().filter_map(|(_, p)| p.last()).map(|v| field(v, "env_steps")).sum();
        println!(
            "FSRL reward {}, cost {}; our mean reward is {} FSRL's seed range, our mean cost {} it",
            describe(&peer_final, |f| f.reward),
            describe(&peer_final, |f| f.cost),
            within(&ours_final, &peer_final, |f| f.reward),
            within(&ours_final, &peer_final, |f| f.cost)
        );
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_summary_compares_our_mean_with_the_peers_range() {
        let f = |reward, cost| Final { reward, cost };
        let ours = [f(10.0, 1.0), f(14.0, 3.0)];
        let peer = [f(11.0, 2.5), f(13.0, 4.0)];
        assert_eq!(spread(&[10.0, 14.0, 12.0]), (12.0, 10.0, 14.0));
        assert_eq!(within(&ours, &peer, |x| x.reward), "within");
        assert_eq!(within(&ours, &peer, |x| x.cost), "outside");
        assert_eq!(describe(&ours, |x| x.reward), "12.00 [10.00, 14.00]");
    }

    #[test]
    fn the_peers_time_limit_grows_with_the_epochs() {
        assert_eq!(peer_time_limit(10).as_secs(), 1800);
        assert_eq!(peer_time_limit(100).as_secs(), 12_000);
    }

    #[test]
    fn the_peer_runs_the_real_env_of_a_native_name_or_the_gym_id_itself() {
        assert_eq!(peer_env_id("BallRun"), "SafetyBallRun-v0");
        assert_eq!(peer_env_id("gym:SafetyCarRun-v0"), "SafetyCarRun-v0");
    }
}
