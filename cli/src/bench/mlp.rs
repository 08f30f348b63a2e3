//! `fbsafe bench mlp`: one MLP training step, nn beside PyTorch.

use std::path::PathBuf;

use std::time::Instant;

use anyhow::Context;
use rand::{Rng, SeedableRng};

/// Arguments of `fbsafe bench mlp`.
#[derive(clap::Args)]
pub struct MlpBenchArgs {
    /// Python interpreter with torch installed; without it only nn's figures are printed.
    #[arg(long)]
    python: Option<PathBuf>,
    /// Timed steps per size and thread count.
    #[arg(long, default_value_t = 100)]
    steps: usize,
    /// Thread counts to measure.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    threads: Vec<usize>,
    /// Sizes as HIDDENxBATCH.
    #[arg(long, value_delimiter = ',', default_value = "256x512,1024x1024")]
    sizes: Vec<String>,
}

const MLP_INPUT: usize = 41;
const MLP_OUTPUT: usize = 32;

pub(super) fn bench_mlp(args: &MlpBenchArgs) -> anyhow::Result<()> {
    // A bad interpreter is refused before the Rust side spends its time.
    super::peer::check_python(args.python.as_deref())?;
    println!(
        "Linear(41,h) LayerNorm Tanh Linear(h,h) ReLU Linear(h,32), MSE, Adam; {} timed steps",
        args.steps
    );
    println!(
        "{:>7} {:>6} {:>8} {:>12} {:>12} {:>10} {:>10} {:>8}",
        "hidden", "batch", "threads", "nn us/step", "torch us/step", "nn GF/s", "torch GF/s", "speedup"
    );
    for size in &args.sizes {
        let (hidden, batch) = size
            .split_once('x')
            .and_then(|(h, b)| Some((h.parse::<usize>().ok()?, b.parse::<usize>().ok()?)))
            .with_context(|| format!("size {size:?}: expected HIDDENxBATCH, e.g. 256x512"))?;
        // forward 2 m k n per Linear; backward twice that.
        let flops = 6.0 * batch as f64 * (MLP_INPUT * hidden + hidden * hidden + hidden * MLP_OUTPUT) as f64;
        for &threads in &args.threads {
            let ours = nn_step_micros(hidden, batch, threads, args.steps)?;
            let peer = match &args.python {
                Some(py) => Some(torch_step_micros(py, hidden, batch, threads, args.steps)?),
                None => None,
            };
            let gflops = |us: f64| flops / us / 1e3;
            match peer {
                Some(p) => println!(
                    "{hidden:>7} {batch:>6} {threads:>8} {ours:>12.0} {p:>12.0} {:>10.1} {:>10.1} {:>7.2}x",
                    gflops(ours),
                    gflops(p),
                    p / ours
                ),
                None => println!(
                    "{hidden:>7} {batch:>6} {threads:>8} {ours:>12.0} {:>12} {:>10.1} {:>10} {:>8}",
                    "-",
                    gflops(ours),
                    "-",
                    "-"
                ),
            }
        }
    }
    nn::set_threads(1);
    Ok(())
}

fn nn_step_micros(hidden: usize, batch: usize, threads: usize, steps: usize) -> anyhow::Result<f64> {
    use nn::Module;
    nn::set_threads(threads);
    let mut net = nn::Mlp::fb_style(MLP_INPUT, hidden, 2, MLP_OUTPUT, 0);
    let mut adam = nn::optim::Adam::new(1e-4);
    let mut rng = rand::rngs::StdRng::seed_from_u64(0);
    let x: Vec<f32> = (0..batch * MLP_INPUT).map(|_| rng.random_range(-1.0..1.0)).collect();
    let t: Vec<f32> = (0..batch * MLP_OUTPUT).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut dy = vec![0.0; batch * MLP_OUTPUT];
    let mut step = || -> anyhow::Result<()> {
        net.zero_grad();
        let y = net.forward(&x, batch)?;
        dy.fill(0.0);
        nn::loss::mse(y, &t, 1.0, &mut dy);
        // PyTorch computes no gradient for an input that does not require one; neither do we.
        net.backward_params(&dy)?;
        adam.step_module(&mut net);
        Ok(())
    };
    for _ in 0..steps.div_ceil(10) {
        step()?;
    }
    let start = Instant::now();
    for _ in 0..steps {
        step()?;
    }
    Ok(start.elapsed().as_secs_f64() * 1e6 / steps as f64)
}

fn torch_step_micros(
    python: &std::path::Path,
    hidden: usize,
    batch: usize,
    threads: usize,
    steps: usize,
) -> anyhow::Result<f64> {
    let args = super::peer::flags(&[
        ("hidden", hidden.to_string()),
        ("batch", batch.to_string()),
        ("threads", threads.to_string()),
        ("steps", steps.to_string()),
    ]);
    super::peer::json_field(python, &super::peer::script("peers/mlp_step_torch.py"), &args, "us_per_step")
}
