//! `fbsafe train`: reward-free FB / VC-FB pre-training on a dataset file (or a freshly collected
//! one), with progress, a metrics file and resumable checkpoints.
//!
//! `--out` names the checkpoint. When it exists, training resumes it with the settings it was
//! made with: a `--preset`, `--objective`/`--vc` or `--seed` that says otherwise is refused
//! (not silently ignored), and `--steps` is the number of updates the checkpoint should reach,
//! so the same command run again finishes an interrupted job instead of training twice as long.

use std::path::PathBuf;

use anyhow::{bail, Context};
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
    /// Updates the checkpoint should reach (a resumed checkpoint runs only the rest).
    #[arg(long, default_value_t = 4000)]
    pub(crate) steps: u64,
    /// Size preset of a new model: tiny, cpu (the default: hidden 256, d 32, batch 512) or paper
    /// (hidden 1024, d 50, batch 1024).
    #[arg(long)]
    pub(crate) preset: Option<String>,
    /// The training objective of a new model: fb (the default), or vc-fb (value-conservative FB:
    /// Lagrangian alpha, target penalty 50).
    #[arg(long, value_parser = ["fb", "vc-fb"])]
    pub(crate) objective: Option<String>,
    /// Train VC-FB (the same as --objective vc-fb).
    #[arg(long)]
    pub(crate) vc: bool,
    /// Seed of collection and of a new model's training (default 0).
    #[arg(long)]
    pub(crate) seed: Option<u64>,
    /// Checkpoint to write (and to resume from when it exists).
    #[arg(long, default_value = "runs/fb.safetensors")]
    pub(crate) out: PathBuf,
    /// Another run's checkpoint to continue from when --out does not exist yet (a learning
    /// curve's previous point): its model and optimizer state are trained on to --steps and
    /// written to --out; the file itself is not changed.
    #[arg(long)]
    pub(crate) resume_from: Option<PathBuf>,
    /// JSON-lines metrics file.
    #[arg(long)]
    pub(crate) metrics: Option<PathBuf>,
    /// Threads (default: every core): matrix products and training passes split in two halves,
    /// bitwise equal to one thread; evaluation runs (method x threshold) in parallel, records
    /// equal to a serial run's.
    #[arg(long, default_value_t = crate::checks::cores())]
    pub(crate) threads: usize,
}

impl TrainArgs {
    /// The configuration these flags ask for (defaults where a flag is absent).
    fn config(&self) -> anyhow::Result<FbConfig> {
        let base = FbConfig::preset(self.preset.as_deref().unwrap_or("cpu"))?;
        let objective = match (self.vc, self.objective.as_deref()) {
            (true, Some("fb")) => bail!("--vc and --objective fb contradict each other"),
            (true, _) => ObjectiveSpec::from_id("vc-fb")?,
            (false, id) => ObjectiveSpec::from_id(id.unwrap_or("fb"))?,
        };
        Ok(FbConfig { seed: self.seed.unwrap_or(0), ..base.with_objective(objective) })
    }

    /// Refuses flags that contradict the checkpoint being resumed.
    fn check_resume(&self, saved: &FbConfig) -> anyhow::Result<()> {
        let asked = self.config()?;
        let mut differ = Vec::new();
        if self.preset.is_some()
            && (asked.hidden, asked.z_dim, asked.batch) != (saved.hidden, saved.z_dim, saved.batch)
        {
            differ.push(format!(
                "--preset {} (hidden {}, d {}, batch {}; the checkpoint has {}, {}, {})",
                self.preset.as_deref().unwrap_or_default(),
                asked.hidden,
                asked.z_dim,
                asked.batch,
                saved.hidden,
                saved.z_dim,
                saved.batch
            ));
        }
        if (self.vc || self.objective.is_some()) && asked.objective.id() != saved.objective.id() {
            differ.push(format!(
                "objective {} (the checkpoint's is {})",
                asked.objective.id(),
                saved.objective.id()
            ));
        }
        if self.seed.is_some_and(|s| s != saved.seed) {
            differ.push(format!("--seed {} (the checkpoint's is {})", asked.seed, saved.seed));
        }
        if !differ.is_empty() {
            bail!(
                "--out {} holds a checkpoint that would be resumed with its own settings, not with {}; \
                 give another --out to train a new model, or drop those flags to resume it",
                self.out.display(),
                differ.join(", ")
            );
        }
        Ok(())
    }
}

pub fn run(args: &TrainArgs) -> anyhow::Result<()> {
    nn::set_threads(crate::checks::threads(args.threads)?);
    crate::checks::count("--steps", args.steps, 1..=1_000_000_000)?;
    crate::checks::output_file("--out", &args.out)?;
    // One writer per checkpoint: a second `train` on the same --out is refused at once.
    let _lock = jobkit::lock::OutputLock::acquire(&args.out)?;
    if let Some(path) = &args.data {
        crate::checks::input_file("--data", path)?;
    }
    if let Some(path) = &args.metrics {
        crate::checks::output_file("--metrics", path)?;
    }
    let mut env = envs::make(&args.env)?;
    let spec = env.spec().clone();
    let fresh_config = args.config()?;
    if let Some(from) = &args.resume_from {
        crate::checks::input_file("--resume-from", from)?;
    }
    let source = if args.out.exists() { Some(&args.out) } else { args.resume_from.as_ref() };
    let resumed = if let Some(source) = source {
        let t = FbTrainer::load(source, Some((spec.obs_dim(), spec.action_dim(), &spec.name)))
            .with_context(|| format!("resuming from {}", source.display()))?;
        args.check_resume(&t.model.config)?;
        if source != &args.out && t.steps() >= args.steps {
            bail!(
                "--resume-from {} is at update {}, not below --steps {}: there is nothing to continue",
                source.display(),
                t.steps(),
                args.steps
            );
        }
        if t.steps() >= args.steps {
            println!(
                "{} is at update {} of --steps {}: nothing to do",
                args.out.display(),
                t.steps(),
                args.steps
            );
            return Ok(());
        }
        println!("resuming {} at update {} of {}", source.display(), t.steps(), args.steps);
        Some(t)
    } else {
        if args.data.is_none() {
            datasets::check_size(args.transitions, spec.obs_dim(), spec.action_dim())
                .context("--transitions")?;
        }
        None
    };
    let data = match &args.data {
        Some(path) => crate::checks::load_dataset(path, &spec)?,
        None => collect(
            env.as_mut(),
            &CollectConfig {
                transitions: args.transitions,
                seed: args.seed.unwrap_or(0),
                ..Default::default()
            },
        )?,
    };
    let mut trainer = match resumed {
        Some(t) => t,
        None => FbTrainer::for_dataset(fresh_config, &data)?,
    };
    let todo = args.steps - trainer.steps();
    let options = TrainOptions {
        steps: todo,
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
        "{todo} updates on {} transitions of {} in {secs:.1} s ({:.1} ms/update); last: fb {:.3} ortho {:.3} orth_linf {:.3} q {:.2}{}",
        data.len(),
        spec.name,
        secs * 1e3 / todo.max(1) as f64,
        m.fb_offdiag + m.fb_diag,
        m.ortho,
        m.orth_linf,
        m.q_mean,
        if m.alpha > 0.0 { format!(" alpha {:.3} vc {:.2}", m.alpha, m.vc_penalty) } else { String::new() }
    );
    println!("checkpoint: {} (update {})", args.out.display(), trainer.steps());
    Ok(())
}
