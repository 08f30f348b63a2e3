//! The training loop every baseline shares: seeded batches, one update each, progress as
//! tracing events, a JSON-lines metrics file, and periodic atomic checkpoints that resume.

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use jobkit::progress::Progress;

use crate::data::{Batch, BatchSampler, OfflineData};
use crate::error::{Error, Result};
use crate::noise::SeededNoise;
use crate::{Baseline, Stats};

/// How to run the updates.
#[derive(Clone, Debug)]
pub struct FitOptions {
    /// Updates to reach (a resumed checkpoint runs only the rest).
    pub steps: u64,
    /// Rows per batch (OSRL: 512).
    pub batch: usize,
    /// Seed of the batches and the noise.
    pub seed: u64,
    /// Rewards and costs are multiplied by these in the batches (OSRL's `reward_scale`,
    /// `cost_scale`).
    pub reward_scale: f32,
    /// See `reward_scale`.
    pub cost_scale: f32,
    /// JSON-lines metrics, one line every `log_every` updates.
    pub metrics: Option<PathBuf>,
    /// Metrics interval.
    pub log_every: u64,
    /// Checkpoint file, written every `checkpoint_every` updates and at the end.
    pub checkpoint: Option<PathBuf>,
    /// Checkpoint interval (0: only at the end).
    pub checkpoint_every: u64,
    /// What the checkpoint header records about the data (env, kappa, ...).
    pub header: crate::checkpoint::Header,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            steps: 1000,
            batch: 512,
            seed: 0,
            reward_scale: 1.0,
            cost_scale: 1.0,
            metrics: None,
            log_every: 100,
            checkpoint: None,
            checkpoint_every: 0,
            header: crate::checkpoint::Header::default(),
        }
    }
}

/// What a fit did.
#[derive(Clone, Debug, Default)]
pub struct FitReport {
    /// Updates done in all (resumed ones included).
    pub steps: u64,
    /// The last update's figures.
    pub last: Stats,
    /// Seconds of this fit.
    pub secs: f64,
}

/// Runs `options.steps` updates of `model` on `data` (from `start` updates done).
pub fn fit(model: &mut dyn Baseline, data: &OfflineData, options: &FitOptions) -> Result<FitReport> {
    fit_from(model, data, options, 0)
}

/// [`fit`] for a model that has done `start` updates already (a resumed checkpoint).
pub fn fit_from(
    model: &mut dyn Baseline,
    data: &OfflineData,
    options: &FitOptions,
    start: u64,
) -> Result<FitReport> {
    jobkit::limits::in_range("batch", options.batch, 1..=1 << 20).map_err(Error::Config)?;
    let _span =
        tracing::info_span!("fit_baseline", algorithm = model.algorithm(), steps = options.steps).entered();
    let mut sampler = BatchSampler::new(
        options.seed ^ start.wrapping_mul(0x9e37_79b9),
        options.reward_scale,
        options.cost_scale,
    );
    let mut noise = SeededNoise::new(options.seed.wrapping_add(0x5eed) ^ start);
    let mut metrics = match &options.metrics {
        Some(p) => Some(
            std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(p)
                .map_err(|e| Error::Data(format!("{}: {e}", p.display())))?,
        ),
        None => None,
    };
    let mut progress = Progress::new("updates", options.steps.saturating_sub(start));
    let started = Instant::now();
    let mut batch = Batch::default();
    let mut last = Stats::new();
    for step in start + 1..=options.steps {
        last = model.train_step(data, &mut sampler, options.batch, &mut batch, &mut noise)?;
        let every = options.log_every.max(1);
        if step % every == 0 || step == options.steps {
            if let (Some(f), Some(p)) = (metrics.as_mut(), &options.metrics) {
                let mut line = serde_json::Map::new();
                line.insert("step".into(), step.into());
                for (k, v) in &last {
                    line.insert((*k).into(), serde_json::Value::from(f64::from(*v)));
                }
                writeln!(f, "{}", serde_json::Value::Object(line))
                    .map_err(|e| Error::Data(format!("{}: {e}", p.display())))?;
            }
            let loss = last.first().map_or(0.0, |s| s.1);
            progress.update(step - start, format_args!("{} {loss:.3}", last.first().map_or("", |s| s.0)));
        }
        if let Some(path) = &options.checkpoint {
            if options.checkpoint_every > 0 && step % options.checkpoint_every == 0 && step != options.steps {
                crate::checkpoint::save(model, step, &options.header, path)?;
            }
        }
    }
    if let Some(path) = &options.checkpoint {
        crate::checkpoint::save(model, options.steps.max(start), &options.header, path)?;
    }
    Ok(FitReport { steps: options.steps.max(start), last, secs: started.elapsed().as_secs_f64() })
}
