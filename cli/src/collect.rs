//! `fbsafe collect`: a reward-free dataset in the DSRL HDF5 format (or NPZ), with its coverage.

use std::path::PathBuf;

use anyhow::Context;
use datasets::{collect, BehaviourKind, CollectConfig, Coverage};

/// Arguments of `fbsafe collect`.
#[derive(clap::Args, Debug, serde::Serialize, serde::Deserialize)]
pub struct CollectArgs {
    /// Environment name (see `fbsafe envs`).
    #[arg(long, default_value = "BallRun")]
    pub(crate) env: String,
    /// Number of transitions to collect.
    #[arg(long, default_value_t = 100_000)]
    pub(crate) transitions: usize,
    /// Seed of the behaviour and of the environment resets.
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Behaviour policy: uniform, ou, held, setpoint or mixture.
    #[arg(long, default_value = "mixture")]
    #[serde(with = "crate::config::as_str")]
    pub(crate) behaviour: BehaviourKind,
    /// Output file (.hdf5 / .h5 for DSRL HDF5, .npz for NPZ).
    #[arg(long)]
    pub(crate) out: PathBuf,
}

pub fn run(args: &CollectArgs) -> anyhow::Result<()> {
    datasets::check_output(&args.out).with_context(|| format!("--out {}", args.out.display()))?;
    let mut env = envs::make(&args.env)?;
    datasets::check_size(args.transitions, env.spec().obs_dim(), env.spec().action_dim())
        .context("--transitions")?;
    let config = CollectConfig { transitions: args.transitions, seed: args.seed, behaviour: args.behaviour };
    let started = std::time::Instant::now();
    let data = collect(env.as_mut(), &config).context("collecting")?;
    let secs = started.elapsed().as_secs_f64();
    datasets::save(&data, &args.out).with_context(|| format!("writing {}", args.out.display()))?;
    println!(
        "wrote {} transitions of {} ({} behaviour, seed {}) to {} in {secs:.2} s",
        data.len(),
        args.env,
        args.behaviour,
        args.seed,
        args.out.display()
    );
    print!("{}", Coverage::of(&data, env.spec()));
    Ok(())
}
