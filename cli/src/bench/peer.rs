//! The peer processes of the benchmarks (PyTorch, h5py, the real simulator): run once with a
//! timeout, their stdout read as one JSON object or as lines.

use std::path::Path;
use std::time::Duration;

use anyhow::{bail, Context};

/// Longest a peer may take.
const TIMEOUT: Duration = Duration::from_secs(1800);

/// A peer script's path in `scripts/`.
pub fn script(relative: &str) -> String {
    format!("{}/../scripts/{relative}", env!("CARGO_MANIFEST_DIR"))
}

/// Runs `python script args...` and returns its stdout.
pub fn stdout(python: &Path, script: &str, args: &[String]) -> anyhow::Result<String> {
    stdout_within(python, script, args, TIMEOUT)
}

/// [`stdout`] with its own time limit, for peers whose work grows with a flag (FSRL's epochs).
pub fn stdout_within(
    python: &Path,
    script: &str,
    args: &[String],
    limit: Duration,
) -> anyhow::Result<String> {
    let out = jobkit::process::output_with_timeout(
        std::process::Command::new(python).arg(script).args(args),
        limit,
    )
    .with_context(|| format!("running {script} (time limit {} s)", limit.as_secs()))?;
    if !out.status.success() {
        bail!("{script} failed ({}): {}", out.status, String::from_utf8_lossy(&out.stderr).trim());
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// The JSON object a peer prints as its last line (a library may print notices before it).
pub fn json_line(python: &Path, script: &str, args: &[String]) -> anyhow::Result<serde_json::Value> {
    let out = stdout(python, script, args)?;
    let line = out.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or_default();
    serde_json::from_str(line.trim()).with_context(|| format!("unexpected output of {script}: {out:?}"))
}

/// The number `field` of the JSON object a peer prints.
pub fn json_field(python: &Path, script: &str, args: &[String], field: &str) -> anyhow::Result<f64> {
    let v = json_line(python, script, args)?;
    v[field].as_f64().with_context(|| format!("no {field} in the output of {script}: {v}"))
}

/// `--name value` pairs as arguments.
pub fn flags(pairs: &[(&str, String)]) -> Vec<String> {
    pairs.iter().flat_map(|(k, v)| [format!("--{k}"), v.clone()]).collect()
}

/// Refuses a `--python` that cannot run, before the Rust side of a benchmark spends its time.
pub fn check_python(python: Option<&Path>) -> anyhow::Result<()> {
    let Some(python) = python else { return Ok(()) };
    let out = jobkit::process::output_with_timeout(
        std::process::Command::new(python).args(["-c", "import sys"]),
        Duration::from_secs(60),
    )
    .with_context(|| format!("--python {}: cannot run it", python.display()))?;
    if !out.status.success() {
        bail!(
            "--python {}: it exited with {}: {}",
            python.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(())
}
