//! `fbsafe bench datasets`: loading beside h5py, relabelling, sampling.

use std::path::PathBuf;

use anyhow::Context;

use super::time_median;

/// Arguments of `fbsafe bench datasets`.
#[derive(clap::Args)]
pub struct DatasetBenchArgs {
    /// Python interpreter with h5py; without it only the Rust figures are printed.
    #[arg(long)]
    python: Option<PathBuf>,
    /// Transitions in the benchmark dataset (collected from BallRun).
    #[arg(long, default_value_t = 1_000_000)]
    transitions: usize,
    /// Timed repetitions (the median is reported).
    #[arg(long, default_value_t = 5)]
    repeats: usize,
}

pub(super) fn bench_datasets(args: &DatasetBenchArgs) -> anyhow::Result<()> {
    use datasets::{collect, Batch, CollectConfig, Relabeller, Sampler};
    use envs::{Constraint, TaskFn};
    let mut env = envs::make("BallRun")?;
    datasets::check_size(args.transitions, env.spec().obs_dim(), env.spec().action_dim())
        .context("--transitions")?;
    crate::checks::count("--repeats", args.repeats as u64, 1..=1000)?;
    // A bad interpreter is refused before the Rust side spends its time.
    super::peer::check_python(args.python.as_deref())?;
    let data = collect(env.as_mut(), &CollectConfig { transitions: args.transitions, ..Default::default() })?;
    // Removed on every way out: success, an error, a signal.
    let dir = jobkit::cleanup::TempDir::new("fbsafe-bench-datasets")?;
    let path = dir.path().join("ballrun.hdf5");
    datasets::save(&data, &path)?;
    println!(
        "dataset: {} BallRun transitions, {} MB on disk",
        data.len(),
        std::fs::metadata(&path)?.len() / 1_000_000
    );
    let load = time_median(args.repeats, || {
        std::hint::black_box(datasets::load(&path)?);
        Ok(())
    })?;
    print!("load DSRL HDF5: fbsafe {:.1} ms", load * 1e3);
    match &args.python {
        Some(py) => {
            let script = super::peer::script("bench_h5py_load.py");
            let mut peer_args = vec![path.display().to_string()];
            peer_args.extend(super::peer::flags(&[("repeats", args.repeats.to_string())]));
            let h5py: f64 =
                super::peer::stdout(py, &script, &peer_args)?.trim().parse().context("h5py timing")?;
            println!(", h5py {:.1} ms, ratio h5py/fbsafe {:.2}x", h5py * 1e3, h5py / load);
        }
        None => println!(" (pass --python PY with h5py for the comparison)"),
    }
    let reward = TaskFn::Sum {
        terms: vec![
            TaskFn::Progress { target: vec![1e4, 0.0] }.scaled(10.0),
            TaskFn::ActionNorm.scaled(-0.5),
        ],
    };
    let cost = Constraint::All {
        of: vec![TaskFn::Position { axis: 1 }.abs().at_most(2.0), TaskFn::Speed.at_most(2.5)],
    };
    let relabeller = Relabeller::new(env.spec(), &reward, &cost)?;
    let relabel = time_median(args.repeats, || {
        std::hint::black_box(relabeller.relabel(&data)?);
        Ok(())
    })?;
    println!(
        "relabel (composite reward, 2 constraint signals at s and s'): {:.1} ms (target < 50 ms at 1M)",
        relabel * 1e3
    );
    let mut sampler = Sampler::new(&data, 0)?;
    let mut batch = Batch::default();
    let rounds = 2000;
    let sample = time_median(args.repeats, || {
        for _ in 0..rounds {
            sampler.sample_into(1024, &mut batch);
        }
        Ok(())
    })? / rounds as f64;
    println!("sample a batch of 1024: {:.1} us (target < 50 us at 1M)", sample * 1e6);
    Ok(())
}
