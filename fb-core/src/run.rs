//! The training loop: N updates from a dataset with progress, a JSON-lines metrics file and
//! atomic periodic checkpoints.

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use datasets::{Batch, Dataset, Sampler};
use jobkit::progress::Progress;

use crate::error::{Error, Result};
use crate::train::{FbTrainer, Metrics};

/// How to run training.
#[derive(Clone, Debug, Default)]
pub struct TrainOptions {
    /// Updates to run (in addition to those already done by a resumed trainer).
    pub steps: u64,
    /// JSON-lines metrics file (appended to), one line every `log_every` updates.
    pub metrics: Option<PathBuf>,
    /// Metrics line interval (default 100 when 0).
    pub log_every: u64,
    /// Checkpoint file, rewritten atomically every `checkpoint_every` updates and at the end.
    pub checkpoint: Option<PathBuf>,
    /// Checkpoint interval (only at the end when 0).
    pub checkpoint_every: u64,
    /// Environment name stored in checkpoints.
    pub env: Option<String>,
}

/// A metrics line: the update's losses plus throughput.
#[derive(serde::Serialize)]
struct Line<'a> {
    #[serde(flatten)]
    metrics: &'a Metrics,
    steps_per_s: f64,
}

impl FbTrainer {
    /// Runs `options.steps` updates on `data`; returns the last update's metrics.
    pub fn train(&mut self, data: &Dataset, options: &TrainOptions) -> Result<Metrics> {
        let n = self.model.config.batch;
        let mut sampler =
            Sampler::new(data, self.model.config.seed ^ self.steps().wrapping_mul(0x2545_f491))?;
        let mut batch = Batch::default();
        let mut states = Vec::new();
        if let Some(p) = &options.metrics {
            drop_lines_after(p, self.steps())?;
        }
        let mut metrics_file = match &options.metrics {
            Some(p) => Some(
                std::fs::OpenOptions::new()
                    .create(true)
                    .append(true)
                    .open(p)
                    .map_err(|e| Error::Io { path: p.display().to_string(), cause: e })?,
            ),
            None => None,
        };
        let log_every = if options.log_every == 0 { 100 } else { options.log_every };
        let _span =
            tracing::info_span!("pretrain", objective = self.objective.id(), steps = options.steps).entered();
        let mut progress = Progress::new("updates", options.steps);
        let start = Instant::now();
        let mut last = Metrics::default();
        for i in 1..=options.steps {
            sampler.sample_into(n, &mut batch);
            sampler.sample_states_into(n, &mut states);
            last = self.update(&batch, &states)?;
            let rate = i as f64 / start.elapsed().as_secs_f64().max(1e-9);
            if i % log_every == 0 || i == options.steps {
                if let (Some(f), Some(p)) = (metrics_file.as_mut(), &options.metrics) {
                    let line = serde_json::to_string(&Line { metrics: &last, steps_per_s: rate })
                        .expect("metrics serialise");
                    writeln!(f, "{line}")
                        .map_err(|e| Error::Io { path: p.display().to_string(), cause: e })?;
                }
                progress.update(i, format_args!("q {:.1} orth {:.2}", last.q_mean, last.orth_linf));
            }
            if let Some(path) = &options.checkpoint {
                if options.checkpoint_every > 0 && i % options.checkpoint_every == 0 && i != options.steps {
                    self.save(path, options.env.as_deref())?;
                }
            }
        }
        if let Some(path) = &options.checkpoint {
            self.save(path, options.env.as_deref())?;
        }
        Ok(last)
    }
}

/// Drops the lines of a metrics file past update `step`: a run interrupted after writing them
/// resumes from its last checkpoint, at `step`, and writes those updates again.
fn drop_lines_after(path: &std::path::Path, step: u64) -> Result<()> {
    let io = |e: std::io::Error| Error::Io { path: path.display().to_string(), cause: e };
    let text = match std::fs::read_to_string(path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(io(e)),
    };
    let line_step = |line: &str| {
        serde_json::from_str::<serde_json::Value>(line).ok().and_then(|v| v["step"].as_u64()).unwrap_or(0)
    };
    let kept: Vec<&str> = text.lines().filter(|l| line_step(l) <= step).collect();
    if kept.len() == text.lines().count() {
        return Ok(());
    }
    let mut out = kept.join("\n");
    if !out.is_empty() {
        out.push('\n');
    }
    jobkit::atomic::write_bytes(path, out.as_bytes()).map_err(|e| io(e.cause))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_resumed_run_drops_the_metrics_past_its_checkpoint() {
        let path = std::env::temp_dir().join(format!("fbsafe-metrics-{}.jsonl", std::process::id()));
        let lines = (1..=5).map(|s| format!("{{\"step\":{}00,\"q_mean\":1.0}}", s)).collect::<Vec<_>>();
        std::fs::write(&path, lines.join("\n") + "\n").unwrap();
        drop_lines_after(&path, 300).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text, lines[..3].join("\n") + "\n");
        // Nothing past it: unchanged; no file: nothing to do.
        drop_lines_after(&path, 300).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), text);
        std::fs::remove_file(&path).unwrap();
        drop_lines_after(&path, 0).unwrap();
    }
}
