//! `fbsafe bench cdt`: one training step of CDT at OSRL's size (embedding 128, 3 layers,
//! 8 heads, context 10, dropout 0.1), the `baselines` crate beside OSRL's own code (osrl-lib on
//! PyTorch) at the same batch and thread count.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use baselines::cdt::{Cdt, CdtConfig, SeqBatch};

use super::median;

/// Arguments of `fbsafe bench cdt`.
#[derive(clap::Args)]
pub struct CdtBenchArgs {
    /// Python interpreter with torch and osrl-lib installed; without it only ours is printed.
    #[arg(long)]
    python: Option<PathBuf>,
    /// Timed steps (after two untimed ones).
    #[arg(long, default_value_t = 5)]
    updates: usize,
    /// Thread counts to measure.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    threads: Vec<usize>,
    /// Windows per batch (OSRL's is 2048).
    #[arg(long, default_value_t = 2048)]
    batch: usize,
}

use super::baselines::{bench_data, ACT, EPISODE, OBS};

pub(super) fn bench_cdt(args: &CdtBenchArgs) -> anyhow::Result<()> {
    // A bad interpreter is refused before the Rust side spends its time.
    super::peer::check_python(args.python.as_deref())?;
    crate::checks::count("--updates", args.updates as u64, 1..=10_000)?;
    crate::checks::count("--batch", args.batch as u64, 1..=16_384)?;
    for &t in &args.threads {
        crate::checks::threads(t)?;
    }
    let data = bench_data()?; // the baselines bench's random BallRun-shaped episodes
    let mut cdt = Cdt::new(CdtConfig::osrl("BallRun").context("BallRun's CDT settings")?, &data, 1.0)?;
    let mut sampler = baselines::BatchSampler::new(0, 1.0, 1.0);
    let mut batch = SeqBatch::default();
    cdt.sequences.sample_into(&data, args.batch, sampler.rng(), &mut batch);
    println!(
        "one CDT training step at OSRL's size (128 x 3 layers x 8 heads, context 10), batch {}; medians",
        args.batch
    );
    println!("{:>8} {:>12} {:>12} {:>8}", "threads", "ours ms", "OSRL ms", "speedup");
    for &threads in &args.threads {
        nn::set_threads(threads);
        let mut times = Vec::with_capacity(args.updates);
        for i in 0..args.updates + 2 {
            let start = Instant::now();
            cdt.update_on(&batch)?;
            if i >= 2 {
                times.push(start.elapsed().as_secs_f64() * 1e3);
            }
        }
        let ours = median(times);
        let (p, ratio) = match &args.python {
            Some(py) => {
                let peer = osrl_ms(py, args, threads)?;
                (format!("{peer:.1}"), format!("{:.2}x", peer / ours))
            }
            None => ("-".into(), "-".into()),
        };
        println!("{threads:>8} {ours:>12.1} {p:>12} {ratio:>8}");
    }
    nn::set_threads(1);
    Ok(())
}

/// OSRL's milliseconds per CDT step.
fn osrl_ms(python: &std::path::Path, args: &CdtBenchArgs, threads: usize) -> anyhow::Result<f64> {
    let flags = super::peer::flags(&[
        ("threads", threads.to_string()),
        ("batch", args.batch.to_string()),
        ("obs", OBS.to_string()),
        ("act", ACT.to_string()),
        ("updates", args.updates.to_string()),
        ("episode-len", EPISODE.to_string()),
    ]);
    let script = super::peer::script("peers/cdt_step_time.py");
    let out = super::peer::json_line(python, &script, &flags)?;
    out["cdt_ms"].as_f64().with_context(|| format!("no cdt_ms in the output of {script}"))
}
