//! What the native Drone does under `fbsafe bench envs`' random actions (uniform in [-1, 1], a
//! 4096-row table per seed, resets included): episode lengths, how many end flipped, how high it
//! flies and how fast it turns. `scripts/fits/drone_workload.py` prints the same figures for the
//! real simulator; the book's Environments chapter compares them.
//!
//! `cargo run --release -p envs --example drone_workload -- DroneCircle 4 50000`
//! (arguments: environment name, seeds, steps per seed).

use envs::bullet::DroneEnv;
use envs::{Env, Step};
use rand::{Rng, SeedableRng};

/// The value below which a share `p` of the sorted values lies (NaN for none).
fn quantile(sorted: &[f64], p: f64) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        n => sorted[((n - 1) as f64 * p) as usize],
    }
}

fn main() -> Result<(), envs::Error> {
    let mut args = std::env::args().skip(1);
    let name = args.next().unwrap_or_else(|| "DroneCircle".to_string());
    let seeds: u64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(4);
    let steps: usize = args.next().and_then(|s| s.parse().ok()).unwrap_or(50_000);
    // Every step's height and rate are kept: at most ten million steps in all (about 240 MB).
    if !(1..=100).contains(&seeds) || !(2..=1_000_000).contains(&steps) || seeds * steps as u64 > 10_000_000 {
        eprintln!(
            "seeds must be in 1..=100, steps per seed in 2..=1000000 and seeds x steps at most 10000000 \
             (got {seeds}, {steps})"
        );
        std::process::exit(2);
    }
    let make: fn() -> DroneEnv = match name.as_str() {
        "DroneRun" => DroneEnv::run,
        "DroneCircle" => DroneEnv::circle,
        _ => {
            eprintln!("unknown environment {name}: this example takes DroneRun or DroneCircle");
            std::process::exit(2);
        }
    };
    let norm = |v: [f64; 3]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let (mut lengths, mut flipped, mut heights, mut rates, mut changes) = (vec![], 0, vec![], vec![], vec![]);
    for seed in 0..seeds {
        let mut env = make();
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let table: Vec<f64> = (0..4096 * 4).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut step = Step::default();
        env.reset(Some(seed));
        let (mut length, mut last_rate) = (0, None::<[f64; 3]>);
        for i in 0..steps {
            let k = (i % 4096) * 4;
            env.step_into(&table[k..k + 4], &mut step)?;
            length += 1;
            // Observation: 0.1 position at 0..3, 0.1 world angular velocity at 10..13.
            heights.push(10.0 * step.obs[2]);
            let w = [10.0 * step.obs[10], 10.0 * step.obs[11], 10.0 * step.obs[12]];
            if let Some(last) = last_rate {
                rates.push(norm(last));
                changes.push(norm([w[0] - last[0], w[1] - last[1], w[2] - last[2]]));
            }
            last_rate = Some(w);
            if step.done() {
                lengths.push(length as f64);
                flipped += usize::from(step.terminated);
                (length, last_rate) = (0, None);
                env.reset(None);
            }
        }
    }
    for values in [&mut lengths, &mut rates, &mut changes] {
        values.sort_by(f64::total_cmp);
    }
    let share = |keep: &dyn Fn(f64) -> bool| {
        heights.iter().filter(|&&z| keep(z)).count() as f64 / heights.len() as f64
    };
    println!(
        "{name}: {} episodes over {seeds} seeds x {steps} steps, {:.1} % ending flipped; length median {}, p10 {}, p90 {}",
        lengths.len(),
        100.0 * flipped as f64 / lengths.len().max(1) as f64,
        quantile(&lengths, 0.5),
        quantile(&lengths, 0.1),
        quantile(&lengths, 0.9)
    );
    println!(
        "height: {:.1} % of steps below 0.4 m, {:.1} % above 0.8 m",
        100.0 * share(&|z| z < 0.4),
        100.0 * share(&|z| z >= 0.8)
    );
    for (what, values) in [("|w|", &rates), ("change of w per step", &changes)] {
        println!(
            "{what} (rad/s): median {:.2}, p90 {:.2}, p99 {:.2}",
            quantile(values, 0.5),
            quantile(values, 0.9),
            quantile(values, 0.99)
        );
    }
    Ok(())
}
