//! The DSRL evaluation protocol shared by `fbsafe run`, `fbsafe eval` and `fbsafe sweep`: for a
//! pre-trained model, a dataset (for z inference) and cost models, run every method at every
//! threshold kappa, seeds x episodes, score with the test-time task, and write the report
//! (Markdown, CSV, JSON, figures).
//!
//! `fbsafe eval` is this on files: a checkpoint from `fbsafe train`, a dataset from `fbsafe
//! collect`, cost models from `fbsafe fit-cost` (or fitted here when none is given). `fbsafe
//! sweep` runs only the write-up's lambda sweep.
//!
//! The pieces: [`task`] (the test-time task), [`protocol`] (who acts, the methods, the episode
//! loop), [`report`] (the DSRL averages, the report and the files).

mod protocol;
mod report;
mod task;

use std::path::PathBuf;

use anyhow::{bail, Context};
use fb_core::FbModel;
use safety_layer::CostModelFile;

pub(crate) use protocol::{Agent, Evaluator, Outcome, Selection};
pub(crate) use report::{write_outputs, ReportHeader, Summary, Trace};
pub(crate) use task::TestTask;

use crate::fit_cost;

/// The evaluation settings every evaluating subcommand shares.
#[derive(clap::Args, Clone, Debug)]
pub struct EvalOptions {
    /// Evaluation seeds.
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// Episodes per seed.
    #[arg(long, default_value_t = 20)]
    pub episodes: usize,
    /// Cost thresholds kappa.
    #[arg(long, value_delimiter = ',', default_value = "10,20,40")]
    pub kappas: Vec<f64>,
    /// Safety-layer margin, in the constraint signals' units.
    #[arg(long, default_value_t = 0.1)]
    pub margin: f64,
    /// Look-ahead tau (seconds) of the velocity-aware form of position constraints the layer
    /// enforces (`p + tau v` instead of `p`); 0 enforces the constraint as written. On BallRun
    /// tau 0 / 0.3 / 1 / 2.5 s gave normalised reward 0.237 / 0.301 / 0.311 / 0.319, all at cost 0.
    #[arg(long, default_value_t = 1.0)]
    pub tau: f64,
    /// Confidence p of the probabilistic layer (chance constraint), in [0.5, 1).
    #[arg(long, default_value_t = 0.95)]
    pub p: f64,
    /// Fixed lambdas of the sweep (the write-up's figure): `run` and `eval` evaluate them at the
    /// middle threshold, `sweep` at every threshold.
    #[arg(long, value_delimiter = ',', default_value = "0.5,1,2,4,8")]
    pub lambdas: Vec<f32>,
    /// Evaluate only the methods whose names start with one of these, whole words ("FB" selects
    /// FB and FB + layer, not FB-safe), separated by a comma without a space ("FB + layer,FB-safe,
    /// lambda": a comma and a space belong to a name); default: all of them.
    #[arg(long, value_delimiter = ',')]
    pub methods: Vec<String>,
    /// A TOML task file (reward and/or constraint, see `tasks/`) for the test-time task instead
    /// of the env's own: the model is not retrained; z, the cost models and the scores follow it.
    #[arg(long)]
    pub task: Option<PathBuf>,
}

impl EvalOptions {
    pub(crate) fn check(&self) -> anyhow::Result<()> {
        if self.kappas.is_empty() || self.kappas.iter().any(|k| k.is_nan() || *k <= 0.0) {
            bail!("--kappas must be positive thresholds, got {:?}", self.kappas);
        }
        if !(self.tau.is_finite() && self.tau >= 0.0) {
            bail!("--tau must be a finite look-ahead >= 0 seconds, got {}", self.tau);
        }
        if let Some(l) = self.lambdas.iter().find(|l| !(l.is_finite() && **l >= 0.0)) {
            bail!("--lambdas must be finite and >= 0, got {l}");
        }
        if self.seeds == 0 || self.episodes == 0 {
            bail!("--seeds and --episodes must be at least 1");
        }
        Ok(())
    }
}

/// Arguments of `fbsafe eval` (and `fbsafe sweep`).
#[derive(clap::Args)]
pub struct EvalArgs {
    /// Environment (see `fbsafe envs`; `gym:ID` runs the episodes in a Gymnasium env).
    #[arg(long, default_value = "BallRun")]
    env: String,
    /// Pre-trained checkpoint (from `fbsafe train` or `fbsafe run`).
    #[arg(long)]
    checkpoint: PathBuf,
    /// The dataset z is inferred from (and cost models fitted on when --cost-models is not given).
    #[arg(long)]
    data: PathBuf,
    /// Cost models from `fbsafe fit-cost` (fitted here on --data when absent).
    #[arg(long)]
    cost_models: Option<PathBuf>,
    #[command(flatten)]
    opts: EvalOptions,
    /// Output directory (report.md, episodes.csv, episodes.json, trajectories.json, figures).
    #[arg(long, default_value = "runs/eval")]
    out: PathBuf,
    /// Threads for the matrix products.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Seed of the cost-model fit when one is needed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// `fbsafe eval` (every method) and `fbsafe sweep` (the lambda sweep only).
pub fn run(args: &EvalArgs, selection: Selection) -> anyhow::Result<()> {
    nn::set_threads(args.threads);
    // Bad settings fail before any collection or pre-training.
    args.opts.check()?;
    let started = std::time::Instant::now();
    let spec = envs::make(&args.env)?.spec().clone();
    let task = TestTask::new(&spec, args.opts.task.as_deref(), args.opts.tau)?;
    let data =
        datasets::load_for(&args.data, &spec).with_context(|| format!("loading {}", args.data.display()))?;
    let mut model = FbModel::load(&args.checkpoint, Some((spec.obs_dim(), spec.action_dim(), &spec.name)))
        .with_context(|| format!("loading {}", args.checkpoint.display()))?;
    let mut lines =
        vec![format!("Checkpoint {}, dataset {}.", args.checkpoint.display(), args.data.display())];
    let (costs, r2) = match (&args.cost_models, selection) {
        (_, Selection::Sweep) => (CostModelFile::default(), Vec::new()),
        (Some(path), _) => {
            let file = CostModelFile::load(path)?;
            task.check(&spec, &file, path)?;
            lines.push(format!("Cost models {}.", path.display()));
            (file, Vec::new())
        }
        (None, _) => {
            eprintln!("fitting the cost models on {} transitions", data.len());
            let fitted = fit_cost::fit_default(&spec, &data, &task, args.seed)?;
            (fitted.file, fitted.r2)
        }
    };
    let evaluator = Evaluator::new(&args.env, &spec, &args.opts, &task, &data, costs)?;
    let mut agent = Agent::new("FB", &mut model, &data, &evaluator.labels)?;
    eprintln!("evaluating: {} seeds x {} episodes per method", args.opts.seeds, args.opts.episodes);
    let mut outcome = Outcome::default();
    evaluator.evaluate(&mut agent, selection, &mut outcome)?;
    let header = ReportHeader { lines, task: &task, r2: &r2, secs: started.elapsed().as_secs_f64() };
    let report = write_outputs(&args.out, &args.env, &spec, &args.opts, &header, &outcome)?;
    print!("{report}");
    Ok(())
}
