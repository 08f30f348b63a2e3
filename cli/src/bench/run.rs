//! `fbsafe bench run`: the main job end to end at each thread count, in one invocation: wall
//! time, how it splits between the four phases, the speed-up over the first thread count, and
//! whether every run's episodes equal the first's (they must: threads change no result).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use anyhow::Context;

/// Arguments of `fbsafe bench run`.
#[derive(clap::Args)]
pub struct RunBenchArgs {
    /// Thread counts to run the job at (the first is the reference).
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    threads: Vec<usize>,
    /// Environment.
    #[arg(long, default_value = "BallRun")]
    env: String,
    /// Transitions to collect.
    #[arg(long, default_value_t = 100_000)]
    transitions: usize,
    /// FB updates.
    #[arg(long, default_value_t = 2000)]
    updates: u64,
    /// Where the runs go (one directory per thread count, with its JSON log).
    #[arg(long, default_value = "runs/bench-run")]
    out: PathBuf,
    /// Longest time one run may take, in seconds.
    #[arg(long, default_value_t = 3600)]
    timeout: u64,
}

/// The phase markers of `fbsafe run`'s log, in order.
const PHASES: [&str; 4] = ["[1/4]", "[2/4]", "[3/4]", "[4/4]"];

pub(super) fn bench_run(args: &RunBenchArgs) -> anyhow::Result<()> {
    if args.threads.is_empty() {
        anyhow::bail!("--threads: give at least one thread count");
    }
    for &t in &args.threads {
        crate::checks::threads(t)?;
    }
    crate::checks::count("--updates", args.updates, 1..=1_000_000_000)?;
    crate::checks::count("--transitions", args.transitions as u64, 1..=1_000_000_000)?;
    crate::checks::count("--timeout", args.timeout, 1..=86_400)?;
    crate::checks::output_dir("--out", &args.out)?;
    envs::make(&args.env)?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let exe = std::env::current_exe().context("locating the fbsafe binary")?;
    println!(
        "fbsafe run --env {} --transitions {} --updates {} at threads {:?}, one after the other",
        args.env, args.transitions, args.updates, args.threads
    );
    println!(
        "{:>7} {:>8} {:>7} {:>11} {:>9} {:>12} {:>8}  episodes",
        "threads", "wall s", "data s", "pretrain s", "fit s", "eval+out s", "speedup"
    );
    let mut first: Option<(f64, Vec<u8>)> = None;
    for &t in &args.threads {
        let dir = args.out.join(format!("threads-{t}"));
        let log = args.out.join(format!("threads-{t}.jsonl"));
        let mut cmd = Command::new(&exe);
        cmd.args(["run", "--env", &args.env, "--log-level", "warn", "--threads", &t.to_string()])
            .args(["--transitions", &args.transitions.to_string(), "--updates", &args.updates.to_string()])
            .arg("--out")
            .arg(&dir)
            .arg("--log-json")
            .arg(&log);
        let start = Instant::now();
        let output = jobkit::process::output_with_timeout(&mut cmd, Duration::from_secs(args.timeout))
            .with_context(|| format!("fbsafe run at {t} threads"))?;
        let wall = start.elapsed().as_secs_f64();
        if !output.status.success() {
            anyhow::bail!(
                "fbsafe run at {t} threads failed ({}): {}",
                output.status,
                String::from_utf8_lossy(&output.stderr).lines().last().unwrap_or("")
            );
        }
        let marks = phase_marks(&log)?;
        let episodes = std::fs::read(dir.join("episodes.csv")).context("reading the run's episodes.csv")?;
        let (speedup, same) = match &first {
            Some((wall0, eps0)) => {
                (format!("{:.2}x", wall0 / wall), if *eps0 == episodes { "equal" } else { "DIFFER" })
            }
            None => ("1.00x".to_string(), "reference"),
        };
        println!(
            "{t:>7} {wall:>8.1} {:>7.1} {:>11.1} {:>9.1} {:>12.1} {speedup:>8}  {same}",
            marks[1] - marks[0],
            marks[2] - marks[1],
            marks[3] - marks[2],
            wall - (marks[3] - marks[0]),
        );
        first.get_or_insert((wall, episodes));
    }
    println!("(eval+out: the evaluation, the report and figures, and the process start)");
    Ok(())
}

/// The seconds of the day at which each phase of the run began, from its JSON log.
fn phase_marks(log: &Path) -> anyhow::Result<[f64; 4]> {
    let text = std::fs::read_to_string(log).with_context(|| format!("reading {}", log.display()))?;
    let mut marks = [f64::NAN; 4];
    for line in text.lines() {
        let Ok(event) = serde_json::from_str::<serde_json::Value>(line) else { continue };
        let message = event["fields"]["message"].as_str().unwrap_or("");
        if let Some(i) = PHASES.iter().position(|p| message.starts_with(p)) {
            if marks[i].is_nan() {
                marks[i] = event["timestamp"].as_str().and_then(seconds_of_day).unwrap_or(f64::NAN);
            }
        }
    }
    if marks.iter().any(|m| m.is_nan()) {
        anyhow::bail!("{}: the run's log does not mark all four phases", log.display());
    }
    // A run across midnight.
    for i in 1..4 {
        while marks[i] < marks[i - 1] {
            marks[i] += 86_400.0;
        }
    }
    Ok(marks)
}

/// `2026-12-15T21:25:24.477Z` -> 77124.477.
fn seconds_of_day(timestamp: &str) -> Option<f64> {
    let time = timestamp.split('T').nth(1)?.trim_end_matches('Z');
    let mut parts = time.split(':');
    let (h, m, s) = (parts.next()?.parse::<f64>().ok()?, parts.next()?.parse::<f64>().ok()?, parts.next()?);
    Some(h * 3600.0 + m * 60.0 + s.parse::<f64>().ok()?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timestamps_read_as_seconds_of_the_day() {
        assert_eq!(seconds_of_day("2026-12-15T21:25:24.5Z"), Some(77124.5));
        assert_eq!(seconds_of_day("not a time"), None);
    }
}
