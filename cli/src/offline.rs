//! `fbsafe baselines`: train the offline safe-RL baselines (BC-All, BC-Safe, CPQ, COptiDICE, CDT) on
//! a DSRL-format dataset with its rewards and costs and evaluate them with the same protocol,
//! episodes, normalisation and report as `fbsafe eval`.

use std::path::PathBuf;

use anyhow::bail;
use safety_layer::CostModelFile;

use crate::eval::trained::CheckpointDirs;
use crate::eval::{BaselineOptions, EvalOptions, Evaluator, Outcome, ReportHeader, TestTask};
use crate::methods::Catalogue;

/// Arguments of `fbsafe baselines`.
#[derive(clap::Args, Debug, serde::Serialize, serde::Deserialize)]
pub struct BaselinesArgs {
    /// Environment the data comes from and the episodes run in (see `fbsafe envs`).
    #[arg(long, default_value = "BallRun")]
    pub(crate) env: String,
    /// A DSRL-format dataset (.hdf5 / .npz) with rewards and costs.
    #[arg(long, required_unless_present = "list_methods")]
    pub(crate) data: Option<PathBuf>,
    #[command(flatten)]
    #[serde(flatten)]
    pub(crate) opts: EvalOptions,
    #[command(flatten)]
    #[serde(flatten)]
    pub(crate) training: BaselineOptions,
    /// Training seeds: each baseline is trained this many times (seeds --seed, --seed + 1, ...);
    /// the report averages over them and gives the worst one.
    #[arg(long, default_value_t = 1)]
    pub(crate) train_seeds: u64,
    /// First training seed.
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Output directory (the report's files, and each model's checkpoint under baselines/;
    /// finished checkpoints of the same settings found there are reused).
    #[arg(long, default_value = "runs/baselines")]
    pub(crate) out: PathBuf,
    /// Another run's output directory whose finished checkpoints of the same settings are
    /// reused instead of --out's (and continued when they have fewer updates): one training
    /// scored in another env of the same task (the real simulator beside the native env), or
    /// a learning curve's next point.
    #[arg(long)]
    pub(crate) checkpoints_from: Option<PathBuf>,
    /// Threads (default: every core): matrix products and training passes split in two halves,
    /// bitwise equal to one thread; evaluation runs (method x threshold) in parallel, records
    /// equal to a serial run's.
    #[arg(long, default_value_t = crate::checks::cores())]
    pub(crate) threads: usize,
}

pub fn run(args: &BaselinesArgs) -> anyhow::Result<()> {
    if args.opts.listed() {
        return Ok(());
    }
    let Some(data_path) = &args.data else { bail!("--data is required") };
    nn::set_threads(crate::checks::threads(args.threads)?);
    let config = args.opts.config()?;
    let budget = args.training.budget()?;
    crate::checks::count("--train-seeds", args.train_seeds, 1..=100)?;
    crate::checks::input_file("--data", data_path)?;
    crate::checks::output_dir("--out", &args.out)?;
    if let Some(dir) = &args.checkpoints_from {
        if !dir.join("baselines").is_dir() {
            bail!(
                "--checkpoints-from {}: no baselines/ directory of checkpoints there (an output directory of \
                 `fbsafe baselines`)",
                dir.display()
            );
        }
    }
    let catalogue = Catalogue::default();
    catalogue.check_wanted(&args.opts.methods, &[])?;
    let methods = catalogue.select_trained(&args.opts.methods);
    if methods.is_empty() {
        bail!(
            "--methods {} names no trained baseline; `fbsafe baselines` runs {} (the zero-shot methods run with `fbsafe eval`)",
            args.opts.methods.join(","),
            catalogue.trained.iter().map(|m| m.id).collect::<Vec<_>>().join(", ")
        );
    }
    let started = std::time::Instant::now();
    let spec = envs::make(&args.env)?.spec().clone();
    let task = TestTask::new(&spec, args.opts.task.as_deref(), args.opts.tau)?;
    let data = crate::checks::load_dataset(data_path, &spec)?;
    let env_source = protocol::EnvSource::registered(&args.env);
    let mut evaluator = Evaluator::new(&env_source, &spec, &config, &task, &data, CostModelFile::default())?;
    let mut staged = jobkit::atomic::StagedDir::new(&args.out)?;
    staged.replaces(crate::eval::report::REPORT_FILES);
    let resume = staged.resume_dir()?;
    let dirs = CheckpointDirs {
        out: staged.path(),
        earlier: Some(args.checkpoints_from.as_deref().unwrap_or(&args.out)),
        resume: Some(&resume),
    };
    let mut outcome = Outcome::default();
    for t in 0..args.train_seeds {
        evaluator.train_seed = args.seed + t;
        evaluator.evaluate_trained(&methods, &budget, &dirs, &mut outcome)?;
    }
    let with_cdt = methods.iter().any(|m| m.id == "cdt");
    let cdt_sizes = if with_cdt {
        format!(
            " (CDT: {} updates of {} windows; OSRL's are 100,000 of 2048)",
            args.training.cdt_updates, args.training.cdt_batch
        )
    } else {
        String::new()
    };
    let lines = vec![format!(
        "Baselines trained on {} ({} transitions, its {}) for {} updates each (batch {}){cdt_sizes}, training seeds {}..={}.",
        data_path.display(),
        data.len(),
        if task.own_reward && task.own_cost { "rewards and costs".to_string() } else { "task's labels".to_string() },
        args.training.baseline_updates,
        args.training.baseline_batch,
        args.seed,
        args.seed + args.train_seeds - 1
    )];
    let settings = [
        ("data", crate::eval::records::data_setting(data_path, data.len())?),
        ("baselines.updates", args.training.baseline_updates.to_string()),
        ("baselines.batch", args.training.baseline_batch.to_string()),
        ("baselines.cdt_updates", args.training.cdt_updates.to_string()),
        ("baselines.cdt_batch", args.training.cdt_batch.to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    let header =
        ReportHeader { lines, task: &task, r2: &[], secs: started.elapsed().as_secs_f64(), settings };
    let report = crate::eval::write_report(staged.path(), &args.env, &spec, &config, &header, &outcome)?;
    staged.commit()?;
    print!("{report}");
    Ok(())
}
