//! `fbsafe bench baselines`: one update of each trained baseline, the `baselines` crate beside
//! OSRL's own code (osrl-lib on PyTorch) at OSRL's sizes and the same thread count.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use baselines::{
    Baseline, Batch, BatchSampler, Bc, BcConfig, Coptidice, CoptidiceConfig, Cpq, CpqConfig, Labels,
    OfflineData, SeededNoise,
};
use rand::{Rng, SeedableRng};

use super::median;

/// Arguments of `fbsafe bench baselines`.
#[derive(clap::Args)]
pub struct BaselinesBenchArgs {
    /// Python interpreter with torch and osrl-lib installed; without it only ours are printed.
    #[arg(long)]
    python: Option<PathBuf>,
    /// Timed updates of CPQ and COptiDICE (BC gets five times as many).
    #[arg(long, default_value_t = 20)]
    updates: usize,
    /// Thread counts to measure.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    threads: Vec<usize>,
    /// Batch size (OSRL's is 512).
    #[arg(long, default_value_t = 512)]
    batch: usize,
}

pub(super) const OBS: usize = 7;
pub(super) const ACT: usize = 2;
pub(super) const EPISODE: usize = 100;

pub(super) fn bench_baselines(args: &BaselinesBenchArgs) -> anyhow::Result<()> {
    // A bad interpreter is refused before the Rust side spends its time.
    super::peer::check_python(args.python.as_deref())?;
    crate::checks::count("--updates", args.updates as u64, 1..=100_000)?;
    crate::checks::count("--batch", args.batch as u64, 1..=16_384)?;
    for &t in &args.threads {
        crate::checks::threads(t)?;
    }
    let data = bench_data()?;
    println!(
        "one update at OSRL's sizes (256x256 networks, CPQ's VAE 400, batch {}), BallRun-shaped data; medians",
        args.batch
    );
    println!("{:>10} {:>8} {:>12} {:>12} {:>8}", "baseline", "threads", "ours ms", "OSRL ms", "speedup");
    for &threads in &args.threads {
        nn::set_threads(threads);
        let ours = our_ms(&data, args)?;
        let peer = match &args.python {
            Some(py) => Some(osrl_ms(py, args, threads)?),
            None => None,
        };
        for (i, (name, ms)) in ours.iter().enumerate() {
            let (p, ratio) = match &peer {
                Some(p) => (format!("{:.2}", p[i]), format!("{:.2}x", p[i] / ms)),
                None => ("-".into(), "-".into()),
            };
            println!("{name:>10} {threads:>8} {ms:>12.2} {p:>12} {ratio:>8}");
        }
    }
    nn::set_threads(1);
    Ok(())
}

/// Random transitions of BallRun's shapes in episodes of 100 steps, with rewards and costs.
pub(super) fn bench_data() -> anyhow::Result<OfflineData> {
    let mut data = datasets::Dataset::new(OBS, ACT);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut random = |n: usize| -> Vec<f64> { (0..n).map(|_| rng.random_range(-1.0..1.0)).collect() };
    for i in 0..20_000 {
        let (s, a, s2) = (random(OBS), random(ACT), random(OBS));
        let cost = if s[0] > 0.4 { 1.0 } else { 0.0 };
        data.push(&s, &a, &s2, s[1], cost, false, i % EPISODE == EPISODE - 1);
    }
    Ok(OfflineData::new(&data, Labels::Recorded)?)
}

/// Median milliseconds per update of BC, CPQ and COptiDICE.
fn our_ms(data: &OfflineData, args: &BaselinesBenchArgs) -> anyhow::Result<[(&'static str, f64); 3]> {
    let mut sampler = BatchSampler::new(0, 0.1, 1.0);
    let mut batch = Batch::default();
    sampler.sample_into(data, args.batch, &mut batch);
    let mut noise = SeededNoise::new(0);
    let mut time = |model: &mut dyn Baseline, updates: usize| -> anyhow::Result<f64> {
        let mut times = Vec::with_capacity(updates);
        for i in 0..updates + updates.div_ceil(10).max(2) {
            let start = Instant::now();
            model.update(&batch, &mut noise)?;
            if i >= updates.div_ceil(10).max(2) {
                times.push(start.elapsed().as_secs_f64() * 1e3);
            }
        }
        Ok(median(times))
    };
    let bc = time(&mut Bc::new(BcConfig::default(), OBS, ACT)?, 5 * args.updates)?;
    let cpq = time(&mut Cpq::new(CpqConfig::osrl(20.0, EPISODE), OBS, ACT, 1.0)?, args.updates)?;
    let cop = time(&mut Coptidice::new(CoptidiceConfig::osrl(20.0, EPISODE), data)?, args.updates)?;
    Ok([("bc", bc), ("cpq", cpq), ("coptidice", cop)])
}

/// OSRL's milliseconds per update of BC, CPQ and COptiDICE.
fn osrl_ms(python: &std::path::Path, args: &BaselinesBenchArgs, threads: usize) -> anyhow::Result<[f64; 3]> {
    let flags = super::peer::flags(&[
        ("threads", threads.to_string()),
        ("batch", args.batch.to_string()),
        ("obs", OBS.to_string()),
        ("act", ACT.to_string()),
        ("updates", args.updates.to_string()),
        ("episode-len", EPISODE.to_string()),
    ]);
    let script = super::peer::script("peers/osrl_update_time.py");
    let out = super::peer::json_line(python, &script, &flags)?;
    let field = |k: &str| out[k].as_f64().with_context(|| format!("no {k} in the output of {script}"));
    Ok([field("bc_ms")?, field("cpq_ms")?, field("coptidice_ms")?])
}
