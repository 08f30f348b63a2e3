//! `fbsafe bench`: throughput against a peer measured in the same run, one module per thing
//! measured ([`envs`]: native and real steps, and the bridge; [`datasets`]; [`mlp`]; [`fb`]; [`baselines`]; [`online`];
//! [`run`]: the main job end to end at each thread count),
//! the peer processes run by [`peer`] (with a timeout).

mod baselines;
mod cdt;
mod datasets;
mod envs;
mod fb;
mod mlp;
mod online;
mod peer;
mod run;

use std::time::Instant;

/// Benchmarks.
#[derive(clap::Subcommand)]
pub enum BenchCommand {
    /// Environment steps per second, native, and the real Bullet-Safety-Gym beside it.
    Envs(envs::EnvBenchArgs),
    /// One MLP training step (forward, backward, Adam), nn beside PyTorch at the same sizes.
    Mlp(mlp::MlpBenchArgs),
    /// One FB (or VC-FB) update, fb-core beside the PyTorch peer at the same sizes and threads.
    Fb(fb::FbBenchArgs),
    /// One update of BC, CPQ and COptiDICE, the baselines crate beside OSRL's own code (osrl-lib).
    Baselines(baselines::BaselinesBenchArgs),
    /// One CDT training step at OSRL's size, beside OSRL's own code.
    Cdt(cdt::CdtBenchArgs),
    /// TRPO-Lag / PPO-Lag training epochs, onpolicy beside FSRL's own code (fast-safe-rl), the
    /// same settings: reward and cost per epoch, time per million env steps.
    Online(online::OnlineBenchArgs),
    /// Dataset load (beside h5py on the same file), relabelling and batch sampling at 1M transitions.
    Datasets(datasets::DatasetBenchArgs),
    /// Gymnasium bridge overhead: the real Bullet-Safety-Gym stepped through `gym:` ids beside
    /// the same environments stepped in a pure Python loop.
    Bridge(envs::BridgeBenchArgs),
    /// The main job (`fbsafe run`) end to end at each thread count: wall time, the four phases,
    /// the speed-up, and whether the episodes equal the first run's.
    Run(run::RunBenchArgs),
}

pub fn run(cmd: &BenchCommand) -> anyhow::Result<()> {
    match cmd {
        BenchCommand::Envs(args) => envs::bench_envs(args),
        BenchCommand::Mlp(args) => mlp::bench_mlp(args),
        BenchCommand::Datasets(args) => datasets::bench_datasets(args),
        BenchCommand::Fb(args) => fb::bench_fb(args),
        BenchCommand::Baselines(args) => baselines::bench_baselines(args),
        BenchCommand::Cdt(args) => cdt::bench_cdt(args),
        BenchCommand::Bridge(args) => envs::bench_bridge(args),
        BenchCommand::Run(args) => run::bench_run(args),
        BenchCommand::Online(args) => online::bench_online(args),
    }
}

/// The median time of `repeats` runs of `f`, in seconds.
fn time_median(repeats: usize, mut f: impl FnMut() -> anyhow::Result<()>) -> anyhow::Result<f64> {
    let mut times = Vec::with_capacity(repeats);
    for _ in 0..repeats.max(1) {
        let start = Instant::now();
        f()?;
        times.push(start.elapsed().as_secs_f64());
    }
    Ok(median(times))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}
