//! `fbsafe bench fb`: one FB (or VC-FB) update, fb-core beside PyTorch.

use std::path::PathBuf;

use std::time::Instant;

use rand::{Rng, SeedableRng};

use super::median;

/// Arguments of `fbsafe bench fb`.
#[derive(clap::Args)]
pub struct FbBenchArgs {
    /// Python interpreter with torch installed; without it only fb-core's figures are printed.
    #[arg(long)]
    python: Option<PathBuf>,
    /// Timed updates per configuration.
    #[arg(long, default_value_t = 30)]
    steps: usize,
    /// Thread counts to measure.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    threads: Vec<usize>,
    /// Sizes: `cpu` (hidden 256, d 32, batch 512) and/or `paper` (hidden 1024, d 50, batch 1024).
    #[arg(long, value_delimiter = ',', default_value = "cpu")]
    sizes: Vec<String>,
    /// Also time VC-FB (fixed alpha 0.01, as the peer).
    #[arg(long)]
    vc: bool,
}

pub(super) fn bench_fb(args: &FbBenchArgs) -> anyhow::Result<()> {
    // A bad interpreter is refused before the Rust side spends its time.
    super::peer::check_python(args.python.as_deref())?;
    use fb_core::{Alpha, FbConfig, ObjectiveSpec, VcConfig};
    println!("one update on BallRun-shaped data (obs 7, act 2); medians over {} timed updates", args.steps);
    println!(
        "{:>6} {:>6} {:>7} {:>6} {:>8} {:>14} {:>14} {:>8}",
        "method", "hidden", "z", "batch", "threads", "fb-core ms", "PyTorch ms", "speedup"
    );
    let mut data = datasets::Dataset::new(7, 2);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    for i in 0..20_000 {
        let s: Vec<f64> = (0..7).map(|_| rng.random_range(-1.0..1.0)).collect();
        let s2: Vec<f64> = (0..7).map(|_| rng.random_range(-1.0..1.0)).collect();
        let a: Vec<f64> = (0..2).map(|_| rng.random_range(-1.0..1.0)).collect();
        data.push(&s, &a, &s2, 0.0, 0.0, false, i % 100 == 99);
    }
    let methods: &[bool] = if args.vc { &[false, true] } else { &[false] };
    for size in &args.sizes {
        let base = FbConfig::preset(size)?;
        for &vc in methods {
            let config = if vc {
                FbConfig {
                    objective: ObjectiveSpec::VcFb(VcConfig {
                        alpha: Alpha::Fixed { value: 0.01 },
                        ..VcConfig::default()
                    }),
                    ..base.clone()
                }
            } else {
                base.clone()
            };
            for &threads in &args.threads {
                nn::set_threads(threads);
                let mut t = fb_core::FbTrainer::for_dataset(config.clone(), &data)?;
                let mut sampler = datasets::Sampler::new(&data, 0)?;
                let (mut batch, mut states) = (datasets::Batch::default(), Vec::new());
                let mut times = Vec::new();
                for i in 0..args.steps + 3 {
                    sampler.sample_into(config.batch, &mut batch);
                    sampler.sample_states_into(config.batch, &mut states);
                    let start = Instant::now();
                    t.update(&batch, &states)?;
                    if i >= 3 {
                        times.push(start.elapsed().as_secs_f64() * 1e3);
                    }
                }
                let ours = median(times);
                let peer = match &args.python {
                    Some(py) => Some(torch_fb_ms(py, &config, threads, args.steps, vc)?),
                    None => None,
                };
                let name = if vc { "VC-FB" } else { "FB" };
                let (p, ratio) = match peer {
                    Some(p) => (format!("{p:.1}"), format!("{:.2}x", p / ours)),
                    None => ("-".into(), "-".into()),
                };
                println!(
                    "{name:>6} {:>6} {:>7} {:>6} {threads:>8} {ours:>14.1} {p:>14} {ratio:>8}",
                    config.hidden, config.z_dim, config.batch
                );
            }
        }
    }
    nn::set_threads(1);
    Ok(())
}

fn torch_fb_ms(
    python: &std::path::Path,
    c: &fb_core::FbConfig,
    threads: usize,
    steps: usize,
    vc: bool,
) -> anyhow::Result<f64> {
    let mut args = super::peer::flags(&[
        ("obs", "7".into()),
        ("act", "2".into()),
        ("z", c.z_dim.to_string()),
        ("hidden", c.hidden.to_string()),
        ("batch", c.batch.to_string()),
        ("threads", threads.to_string()),
        ("steps", steps.to_string()),
    ]);
    if vc {
        args.push("--vc".into());
    }
    super::peer::json_field(python, &super::peer::script("peers/fb_update_torch.py"), &args, "ms_per_update")
}
