//! `fbsafe fit-cost`: fit the safety layers' cost models of a test-time constraint on a dataset
//! (relabelled with it) and write them to one file that `fbsafe eval` reads. `fbsafe run` fits
//! them the same way.

use std::path::PathBuf;

use anyhow::Context;
use protocol::cost_models::{fit, member_config, Kinds};

use crate::eval::TestTask;

/// Arguments of `fbsafe fit-cost`.
#[derive(clap::Args, Debug, serde::Serialize, serde::Deserialize)]
pub struct FitCostArgs {
    /// Environment the data comes from (see `fbsafe envs`).
    #[arg(long, default_value = "BallRun")]
    pub(crate) env: String,
    /// Dataset file (.hdf5 or .npz), e.g. from `fbsafe collect`.
    #[arg(long)]
    pub(crate) data: PathBuf,
    /// A TOML task file whose constraint the models learn (default: the env's own).
    #[arg(long)]
    pub(crate) task: Option<PathBuf>,
    /// Look-ahead tau (seconds) of the velocity-aware form of position constraints (`p + tau v`);
    /// 0 fits the constraint as written. Must match the `--tau` of `fbsafe eval`.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub(crate) tau: f64,
    /// Which models: linear (deterministic layer), ensemble (probabilistic layer), both of
    /// them, dynamics (the look-ahead filter's dynamics ensemble) or all three.
    #[arg(long, default_value = "all", value_parser = ["linear", "ensemble", "both", "dynamics", "all"])]
    pub(crate) kind: String,
    /// Ensemble members.
    #[arg(long, default_value_t = 5)]
    pub(crate) members: usize,
    /// Hidden width of each model.
    #[arg(long, default_value_t = 64)]
    pub(crate) hidden: usize,
    /// Seed of the split, initialisation and bootstrap.
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// File to write.
    #[arg(long, default_value = "runs/costs.safetensors")]
    pub(crate) out: PathBuf,
    /// Threads (default: every core): the ensemble's members, and the linear model beside them,
    /// fitted in parallel (the same files as on one thread).
    #[arg(long, default_value_t = crate::checks::cores())]
    pub(crate) threads: usize,
}

pub fn run(args: &FitCostArgs) -> anyhow::Result<()> {
    use jobkit::limits::{finite_in, in_range};
    nn::set_threads(crate::checks::threads(args.threads)?);
    crate::checks::input_file("--data", &args.data)?;
    crate::checks::output_file("--out", &args.out)?;
    in_range("--hidden", args.hidden, 1..=safety_layer::MAX_HIDDEN).map_err(anyhow::Error::msg)?;
    in_range("--members", args.members, 2..=safety_layer::MAX_MEMBERS).map_err(anyhow::Error::msg)?;
    finite_in("--tau", args.tau, 0.0..=60.0).map_err(anyhow::Error::msg)?;
    let spec = envs::make(&args.env)?.spec().clone();
    let data = crate::checks::load_dataset(&args.data, &spec)?;
    let task = TestTask::new(&spec, args.task.as_deref(), args.tau)?;
    if let Some(why) = task.no_layer_reason(&spec) {
        anyhow::bail!("no cost model to fit: {why}");
    }
    let kinds = Kinds::named(&args.kind);
    let started = std::time::Instant::now();
    let fitted =
        fit(&spec, &data, &task, kinds, member_config(&spec, &task, args.hidden, args.seed), args.members)?;
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    fitted.file.save(&args.out)?;
    println!(
        "fitted {} model(s) of {} on {} transitions in {:.1} s",
        args.kind,
        task.describe_constraint(),
        data.len(),
        started.elapsed().as_secs_f64(),
    );
    if !fitted.r2.is_empty() {
        println!("cost models' validation R^2 per constraint {:.3?}", fitted.r2);
    }
    if !fitted.horizon_error.is_empty() {
        println!(
            "dynamics' open-loop error on held-out episodes, relative to each component's spread: {}",
            safety_layer::lookahead::horizon_error::describe(&fitted.horizon_error)
        );
    }
    println!("cost models: {}", args.out.display());
    Ok(())
}
