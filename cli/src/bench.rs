//! `fbsafe bench`: throughput against a peer measured in the same run.

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use anyhow::{bail, Context};
use envs::{Env, Step};
use rand::{Rng, SeedableRng};

/// Benchmarks.
#[derive(clap::Subcommand)]
pub enum BenchCommand {
    /// Environment steps per second, native, and the real Bullet-Safety-Gym beside it.
    Envs(EnvBenchArgs),
    /// One MLP training step (forward, backward, Adam), nn beside PyTorch at the same sizes.
    Mlp(MlpBenchArgs),
    /// One FB (or VC-FB) update, fb-core beside the PyTorch peer at the same sizes and threads.
    Fb(FbBenchArgs),
    /// Dataset load (beside h5py on the same file), relabelling and batch sampling at 1M transitions.
    Datasets(DatasetBenchArgs),
    /// Gymnasium bridge overhead: the real Bullet-Safety-Gym stepped through `gym:` ids beside
    /// the same environments stepped in a pure Python loop.
    Bridge(BridgeBenchArgs),
}

/// Arguments of `fbsafe bench bridge`.
#[derive(clap::Args)]
pub struct BridgeBenchArgs {
    /// Python interpreter of a venv with bullet-safety-gym 1.4.0 (scripts/setup-python.sh).
    #[arg(long, default_value = ".venv/bin/python")]
    python: PathBuf,
    /// Steps per repeat and environment.
    #[arg(long, default_value_t = 5_000)]
    steps: usize,
    /// Repeats; the median is reported.
    #[arg(long, default_value_t = 3)]
    repeats: usize,
}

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

/// Arguments of `fbsafe bench envs`.
#[derive(clap::Args)]
pub struct EnvBenchArgs {
    /// Native steps per repeat and environment.
    #[arg(long, default_value_t = 2_000_000)]
    steps: usize,
    /// Repeats; the median is reported.
    #[arg(long, default_value_t = 5)]
    repeats: usize,
    /// Python interpreter of a venv with bullet-safety-gym 1.4.0 (scripts/setup-python.sh makes
    /// one at .venv). Without it only native figures are printed.
    #[arg(long)]
    python: Option<PathBuf>,
    /// Steps per repeat for the real simulator.
    #[arg(long, default_value_t = 20_000)]
    python_steps: usize,
}

/// Gym ids of the real environments the native ones re-implement.
const REAL_IDS: &[(&str, &str)] = &[
    ("BallRun", "SafetyBallRun-v0"),
    ("BallCircle", "SafetyBallCircle-v0"),
    ("CarRun", "SafetyCarRun-v0"),
    ("CarCircle", "SafetyCarCircle-v0"),
];

pub fn run(cmd: &BenchCommand) -> anyhow::Result<()> {
    match cmd {
        BenchCommand::Envs(args) => bench_envs(args),
        BenchCommand::Mlp(args) => bench_mlp(args),
        BenchCommand::Datasets(args) => bench_datasets(args),
        BenchCommand::Fb(args) => bench_fb(args),
        BenchCommand::Bridge(args) => bench_bridge(args),
    }
}

fn time_median(repeats: usize, mut f: impl FnMut() -> anyhow::Result<()>) -> anyhow::Result<f64> {
    let mut times = Vec::with_capacity(repeats);
    for _ in 0..repeats.max(1) {
        let start = Instant::now();
        f()?;
        times.push(start.elapsed().as_secs_f64());
    }
    Ok(median(times))
}

fn bench_datasets(args: &DatasetBenchArgs) -> anyhow::Result<()> {
    use datasets::{collect, Batch, CollectConfig, Relabeller, Sampler};
    use envs::{Constraint, TaskFn};
    let mut env = envs::make("BallRun")?;
    let data = collect(env.as_mut(), &CollectConfig { transitions: args.transitions, ..Default::default() })?;
    let dir = std::env::temp_dir().join(format!("fbsafe-bench-datasets-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let path = dir.join("ballrun.hdf5");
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
            let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../scripts/bench_h5py_load.py");
            let out = Command::new(py)
                .arg(script)
                .arg(&path)
                .args(["--repeats", &args.repeats.to_string()])
                .output()
                .with_context(|| format!("starting {}", py.display()))?;
            if !out.status.success() {
                bail!("{script} failed: {}", String::from_utf8_lossy(&out.stderr));
            }
            let h5py: f64 = String::from_utf8_lossy(&out.stdout).trim().parse().context("h5py timing")?;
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
    std::fs::remove_dir_all(&dir).ok();
    Ok(())
}

fn bench_envs(args: &EnvBenchArgs) -> anyhow::Result<()> {
    let real = match &args.python {
        Some(py) => Some(real_steps_per_second(py, args.python_steps, args.repeats)?),
        None => None,
    };
    println!("{:<18} {:>16} {:>16} {:>10}", "env", "native steps/s", "real steps/s", "ratio");
    for name in envs::names() {
        let mut env = envs::make(name)?;
        let sps = median(
            (0..args.repeats.max(1))
                .map(|r| native_steps_per_second(env.as_mut(), args.steps, r as u64))
                .collect::<anyhow::Result<Vec<_>>>()?,
        );
        let real_id = REAL_IDS.iter().find(|(n, _)| *n == name).map(|(_, id)| *id);
        let peer =
            real.as_ref().zip(real_id).and_then(|(r, id)| r.iter().find(|(k, _)| k == id).map(|(_, v)| *v));
        match peer {
            Some(p) => println!("{name:<18} {sps:>16.0} {p:>16.0} {:>9.0}x", sps / p),
            None => println!("{name:<18} {sps:>16.0} {:>16} {:>10}", "-", "-"),
        }
    }
    println!("single thread; median of {} repeats; random actions, resets included", args.repeats);
    Ok(())
}

fn bench_bridge(args: &BridgeBenchArgs) -> anyhow::Result<()> {
    let python = real_steps_per_second(&args.python, args.steps, args.repeats)?;
    let config = envs::GymConfig { python: args.python.clone(), ..envs::GymConfig::default() };
    println!(
        "{:<20} {:>16} {:>16} {:>10} {:>14}",
        "gym id", "python steps/s", "bridge steps/s", "overhead", "us per step"
    );
    for (_, id) in REAL_IDS {
        let mut env = envs::GymEnv::make(id, &config)?;
        let bridged = median(
            (0..args.repeats.max(1))
                .map(|r| native_steps_per_second(&mut env, args.steps, r as u64))
                .collect::<anyhow::Result<Vec<_>>>()?,
        );
        let py = python.iter().find(|(k, _)| k == id).map(|(_, v)| *v).context("missing Python figure")?;
        let overhead = py / bridged - 1.0;
        println!(
            "{id:<20} {py:>16.0} {bridged:>16.0} {:>9.1}% {:>14.1}",
            100.0 * overhead,
            1e6 * (1.0 / bridged - 1.0 / py)
        );
    }
    println!(
        "overhead = extra time per step through the bridge / the Python loop's time per step (target < 20 %); \
         random actions from a table, resets included; median of {} repeats",
        args.repeats
    );
    Ok(())
}

fn native_steps_per_second(env: &mut dyn Env, steps: usize, seed: u64) -> anyhow::Result<f64> {
    let dim = env.spec().action_dim();
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let table: Vec<f64> = (0..4096 * dim).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut step = Step::default();
    env.reset(Some(seed));
    let start = Instant::now();
    for i in 0..steps {
        let k = (i % 4096) * dim;
        env.step_into(&table[k..k + dim], &mut step)?;
        if step.done() {
            env.reset(None);
        }
    }
    Ok(steps as f64 / start.elapsed().as_secs_f64())
}

fn real_steps_per_second(
    python: &PathBuf,
    steps: usize,
    repeats: usize,
) -> anyhow::Result<Vec<(String, f64)>> {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../scripts/bench_real_envs.py");
    let out = Command::new(python)
        .args([script, "--steps", &steps.to_string(), "--repeats", &repeats.to_string()])
        .output()
        .with_context(|| format!("starting {}", python.display()))?;
    if !out.status.success() {
        bail!("{script} failed: {}", String::from_utf8_lossy(&out.stderr));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    // One "id steps_per_second" pair per line.
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let mut parts = l.split_whitespace();
            let id = parts.next().unwrap_or_default().to_string();
            let v: f64 = parts
                .next()
                .and_then(|v| v.parse().ok())
                .with_context(|| format!("unexpected line from {script}: {l:?}"))?;
            Ok((id, v))
        })
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

const MLP_INPUT: usize = 41;
const MLP_OUTPUT: usize = 32;

fn bench_mlp(args: &MlpBenchArgs) -> anyhow::Result<()> {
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
    python: &PathBuf,
    hidden: usize,
    batch: usize,
    threads: usize,
    steps: usize,
) -> anyhow::Result<f64> {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../scripts/peers/mlp_step_torch.py");
    let out = Command::new(python)
        .args([script, "--hidden", &hidden.to_string(), "--batch", &batch.to_string()])
        .args(["--threads", &threads.to_string(), "--steps", &steps.to_string()])
        .output()
        .with_context(|| format!("starting {}", python.display()))?;
    if !out.status.success() {
        bail!("{script} failed: {}", String::from_utf8_lossy(&out.stderr));
    }
    let line = String::from_utf8_lossy(&out.stdout);
    let v: serde_json::Value = serde_json::from_str(line.trim())
        .with_context(|| format!("unexpected output of {script}: {line:?}"))?;
    v["us_per_step"].as_f64().with_context(|| format!("no us_per_step in {line:?}"))
}

fn bench_fb(args: &FbBenchArgs) -> anyhow::Result<()> {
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
    python: &PathBuf,
    c: &fb_core::FbConfig,
    threads: usize,
    steps: usize,
    vc: bool,
) -> anyhow::Result<f64> {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../scripts/peers/fb_update_torch.py");
    let mut cmd = Command::new(python);
    cmd.args([
        script,
        "--obs",
        "7",
        "--act",
        "2",
        "--z",
        &c.z_dim.to_string(),
        "--hidden",
        &c.hidden.to_string(),
    ])
    .args([
        "--batch",
        &c.batch.to_string(),
        "--threads",
        &threads.to_string(),
        "--steps",
        &steps.to_string(),
    ]);
    if vc {
        cmd.arg("--vc");
    }
    let out = cmd.output().with_context(|| format!("starting {}", python.display()))?;
    if !out.status.success() {
        bail!("{script} failed: {}", String::from_utf8_lossy(&out.stderr));
    }
    let line = String::from_utf8_lossy(&out.stdout);
    let v: serde_json::Value = serde_json::from_str(line.trim())
        .with_context(|| format!("unexpected output of {script}: {line:?}"))?;
    v["ms_per_update"].as_f64().with_context(|| format!("no ms_per_update in {line:?}"))
}
