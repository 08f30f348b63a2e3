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
    /// Behaviour policy: uniform, ou, held, setpoint, mixture (reward-free, exploratory), or
    /// dsrl (DSRL's recipe: an online TRPO-Lagrangian agent under a ramped cost limit, its
    /// episodes filtered on the cost-reward plane; --transitions is then ignored).
    #[arg(long, default_value = "mixture")]
    #[serde(with = "crate::config::as_str")]
    pub(crate) behaviour: CollectBehaviour,
    /// Output file (.hdf5 / .h5 for DSRL HDF5, .npz for NPZ).
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Threads (dsrl: the behaviour agent's networks); default every core.
    #[arg(long, default_value_t = crate::checks::cores())]
    pub(crate) threads: usize,
    #[command(flatten)]
    #[serde(flatten)]
    pub(crate) dsrl: crate::collect_dsrl::DsrlArgs,
}

/// What `--behaviour` names.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CollectBehaviour {
    /// One of the reward-free exploratory behaviours.
    Exploratory(BehaviourKind),
    /// DSRL's recipe.
    Dsrl,
}

impl std::str::FromStr for CollectBehaviour {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s.eq_ignore_ascii_case("dsrl") {
            return Ok(CollectBehaviour::Dsrl);
        }
        s.parse::<BehaviourKind>().map(CollectBehaviour::Exploratory).map_err(|e| format!("{e}, or dsrl"))
    }
}

impl std::fmt::Display for CollectBehaviour {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CollectBehaviour::Exploratory(k) => write!(f, "{k}"),
            CollectBehaviour::Dsrl => f.write_str("dsrl"),
        }
    }
}

pub fn run(args: &CollectArgs) -> anyhow::Result<()> {
    datasets::check_output(&args.out).with_context(|| format!("--out {}", args.out.display()))?;
    crate::checks::output_file("--out", &args.out)?;
    let behaviour = match args.behaviour {
        CollectBehaviour::Dsrl => return crate::collect_dsrl::run(args, &args.dsrl),
        CollectBehaviour::Exploratory(k) => k,
    };
    let mut env = envs::make(&args.env)?;
    datasets::check_size(args.transitions, env.spec().obs_dim(), env.spec().action_dim())
        .context("--transitions")?;
    let config = CollectConfig { transitions: args.transitions, seed: args.seed, behaviour };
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
