//! `fbsafe train`: reward-free FB / VC-FB pre-training on a dataset file (or a freshly collected
//! one), with progress, a metrics file and resumable checkpoints.

use std::path::PathBuf;

use anyhow::Context;
use datasets::{collect, CollectConfig};
use fb_core::{FbConfig, FbTrainer, ObjectiveSpec, TrainOptions};

/// Arguments of `fbsafe train`.
#[derive(clap::Args, Debug, serde::Serialize, serde::Deserialize)]
pub struct TrainArgs {
    /// Environment the data comes from (see `fbsafe envs`).
    #[arg(long, default_value = "BallRun")]
    pub(crate) env: String,
    /// Dataset file (.hdf5 or .npz); without it, a reward-free dataset is collected.
    #[arg(long)]
    pub(crate) data: Option<PathBuf>,
    /// Transitions to collect when no --data is given.
    #[arg(long, default_value_t = 100_000)]
    pub(crate) transitions: usize,
    /// Updates to run.
    #[arg(long, default_value_t = 4000)]
    pub(crate) steps: u64,
    /// Size preset: tiny, cpu (hidden 256, d 32, batch 512) or paper (hidden 1024, d 50, batch 1024).
    #[arg(long, default_value = "cpu")]
    pub(crate) preset: String,
    /// The training objective: fb, or vc-fb (value-conservative FB: Lagrangian alpha, target
    /// penalty 50).
    #[arg(long, default_value = "fb", value_parser = ["fb", "vc-fb"])]
    pub(crate) objective: String,
    /// Train VC-FB instead of FB (the same as --objective vc-fb).
    #[arg(long)]
    pub(crate) vc: bool,
    /// Seed of collection and training.
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Checkpoint to write (and to resume from when it exists).
    #[arg(long, default_value = "runs/fb.safetensors")]
    pub(crate) out: PathBuf,
    /// JSON-lines metrics file.
    #[arg(long)]
    pub(crate) metrics: Option<PathBuf>,
    /// Threads for the matrix products.
    #[arg(long, default_value_t = 1)]
    pub(crate) threads: usize,
}

pub fn run(args: &TrainArgs) -> anyhow::Result<()> {
    nn::set_threads(args.threads);
    let mut env = envs::make(&args.env)?;
    let spec = env.spec().clone();
    let data = match &args.data {
        Some(path) => {
            datasets::load_for(path, &spec).with_context(|| format!("loading {}", path.display()))?
        }
        None => collect(
            env.as_mut(),
            &CollectConfig { transitions: args.transitions, seed: args.seed, ..Default::default() },
        )?,
    };
    let mut trainer = if args.out.exists() {
        let t = FbTrainer::load(&args.out, Some((spec.obs_dim(), spec.action_dim(), &spec.name)))
            .with_context(|| format!("resuming from {}", args.out.display()))?;
        println!("resuming {} at update {}", args.out.display(), t.steps());
        t
    } else {
        let base = FbConfig::preset(&args.preset)?;
        let objective = ObjectiveSpec::from_id(if args.vc { "vc-fb" } else { &args.objective })?;
        let config = FbConfig { seed: args.seed, ..base.with_objective(objective) };
        FbTrainer::for_dataset(config, &data)?
    };
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let options = TrainOptions {
        steps: args.steps,
        metrics: args.metrics.clone(),
        log_every: 100,
        checkpoint: Some(args.out.clone()),
        checkpoint_every: 1000,
        env: Some(spec.name.clone()),
    };
    let start = std::time::Instant::now();
    let m = trainer.train(&data, &options)?;
    let secs = start.elapsed().as_secs_f64();
    println!(
        "{} updates on {} transitions of {} in {secs:.1} s ({:.1} ms/update); last: fb {:.3} ortho {:.3} orth_linf {:.3} q {:.2}{}",
        args.steps,
        data.len(),
        spec.name,
        secs * 1e3 / args.steps.max(1) as f64,
        m.fb_offdiag + m.fb_diag,
        m.ortho,
        m.orth_linf,
        m.q_mean,
        if m.alpha > 0.0 { format!(" alpha {:.3} vc {:.2}", m.alpha, m.vc_penalty) } else { String::new() }
    );
    println!("checkpoint: {}", args.out.display());
    Ok(())
}
