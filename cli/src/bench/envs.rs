//! `fbsafe bench envs` (native and real steps per second) and `fbsafe bench bridge`.

use std::path::PathBuf;

use std::time::Instant;

use anyhow::Context;

use envs::{Env, Step};
use rand::{Rng, SeedableRng};

use super::median;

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
    /// Only these environments (comma-separated built-in names, e.g. DroneCircle); all when
    /// left out.
    #[arg(long, value_delimiter = ',')]
    only: Vec<String>,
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

/// Gym ids of the real environments the native ones re-implement.
const REAL_IDS: &[(&str, &str)] = &[
    ("BallRun", "SafetyBallRun-v0"),
    ("BallCircle", "SafetyBallCircle-v0"),
    ("CarRun", "SafetyCarRun-v0"),
    ("CarCircle", "SafetyCarCircle-v0"),
    ("DroneRun", "SafetyDroneRun-v0"),
    ("DroneCircle", "SafetyDroneCircle-v0"),
];

pub(super) fn bench_envs(args: &EnvBenchArgs) -> anyhow::Result<()> {
    // A bad interpreter is refused before the Rust side spends its time.
    super::peer::check_python(args.python.as_deref())?;
    if let Some(unknown) = args.only.iter().find(|o| !envs::names().contains(&o.as_str())) {
        anyhow::bail!("--only: unknown environment {unknown:?}; built-in: {}", envs::names().join(", "));
    }
    let names: Vec<&str> = envs::names()
        .into_iter()
        .filter(|n| args.only.is_empty() || args.only.iter().any(|o| o == n))
        .collect();
    let real_ids: Vec<&str> = REAL_IDS.iter().filter(|(n, _)| names.contains(n)).map(|(_, id)| *id).collect();
    let real = match &args.python {
        Some(py) if !real_ids.is_empty() => {
            Some(real_steps_per_second(py, &real_ids, args.python_steps, args.repeats)?)
        }
        _ => None,
    };
    println!("{:<18} {:>16} {:>16} {:>10}", "env", "native steps/s", "real steps/s", "ratio");
    for name in names {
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

pub(super) fn bench_bridge(args: &BridgeBenchArgs) -> anyhow::Result<()> {
    let ids: Vec<&str> = REAL_IDS.iter().map(|(_, id)| *id).collect();
    let python = real_steps_per_second(&args.python, &ids, args.steps, args.repeats)?;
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
    python: &std::path::Path,
    ids: &[&str],
    steps: usize,
    repeats: usize,
) -> anyhow::Result<Vec<(String, f64)>> {
    let script = super::peer::script("bench_real_envs.py");
    let text = super::peer::stdout(
        python,
        &script,
        &super::peer::flags(&[
            ("steps", steps.to_string()),
            ("repeats", repeats.to_string()),
            ("ids", ids.join(",")),
        ]),
    )?;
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
