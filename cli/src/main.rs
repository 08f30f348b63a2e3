//! `fbsafe`: the command-line tool of the fbsafe workspace.
//!
//! Subcommands so far: `envs` (list the built-in environments), `rollout` (random-policy
//! episodes, optionally scored with a test-time task file), `collect` (a reward-free
//! dataset in the DSRL HDF5 format, with its coverage), `train` (FB / VC-FB
//! pre-training with resumable checkpoints), `bench envs` (native steps per
//! second, side by side with the real Bullet-Safety-Gym when a Python venv is given).

mod bench;
mod collect;
mod rollout;
mod run;
mod train;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "fbsafe", version, about = "Zero-shot safe reinforcement learning")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List every built-in environment with its spaces and episode length.
    Envs,
    /// Run a seeded random policy and print episode returns and costs.
    Rollout(rollout::RolloutArgs),
    /// Collect a reward-free dataset with a behaviour policy and print its coverage.
    Collect(collect::CollectArgs),
    /// The main job: collect, pre-train FB, fit cost models, evaluate FB / FB + layer / FB-safe, report.
    Run(run::RunArgs),
    /// Pre-train FB or VC-FB reward-free on a dataset, with resumable checkpoints.
    Train(train::TrainArgs),
    /// Throughput benchmarks that print ratios against a peer measured in the same run.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Envs => list_envs(),
        Command::Rollout(args) => rollout::run(&args),
        Command::Collect(args) => collect::run(&args),
        Command::Train(args) => train::run(&args),
        Command::Run(args) => run::run(&args),
        Command::Bench(cmd) => bench::run(&cmd),
    }
}

fn list_envs() -> anyhow::Result<()> {
    println!(
        "{:<18} {:>4} {:>4} {:>6} {:>7}  {:<16} constraints (safe when signal <= bound)",
        "name", "obs", "act", "T", "dt", "action box"
    );
    for name in envs::names() {
        let env = envs::make(name)?;
        let spec = env.spec();
        let a = &spec.action_space;
        let bounds: Vec<String> =
            spec.cost.bounds().iter().map(|(signal, h)| format!("{} <= {h}", describe(signal))).collect();
        println!(
            "{:<18} {:>4} {:>4} {:>6} {:>7.4}  [{}, {}]^{:<6} {}",
            name,
            spec.obs_dim(),
            spec.action_dim(),
            spec.max_episode_steps,
            spec.dt,
            a.low[0],
            a.high[0],
            a.dim(),
            bounds.join(", ")
        );
    }
    Ok(())
}

/// A short human-readable form of a constraint signal.
fn describe(f: &envs::TaskFn) -> String {
    use envs::TaskFn as F;
    const AXES: [&str; 3] = ["x", "y", "z"];
    let axis = |i: &usize| AXES.get(*i).map_or_else(|| format!("p{i}"), |s| s.to_string());
    match f {
        F::Position { axis: i } => axis(i),
        F::Velocity { axis: i } => format!("v_{}", axis(i)),
        F::Speed => "speed".into(),
        F::Abs { of } => format!("|{}|", describe(of)),
        F::Scale { factor, of } if *factor == -1.0 => format!("-{}", describe(of)),
        F::Scale { factor, of } => format!("{factor}*{}", describe(of)),
        other => format!("{other:?}"),
    }
}
