//! Checks every subcommand makes where its arguments enter, before any work: counts and sizes
//! in their allowed ranges, input files that exist, output paths that can be written.

use std::path::Path;

use anyhow::{bail, Context};
use jobkit::limits::in_range;

/// The machine's cores: the most threads a phase may use.
pub fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// `--threads` in `1..=cores`.
pub fn threads(n: usize) -> anyhow::Result<usize> {
    in_range("--threads", n, 1..=cores())
        .map_err(|e| anyhow::anyhow!("{e} (this machine has {} cores)", cores()))
}

/// A count flag (`--steps`, `--episodes`, ...) in `range`.
pub fn count(flag: &str, n: impl Into<u64>, range: std::ops::RangeInclusive<u64>) -> anyhow::Result<()> {
    in_range(flag, n.into(), range).map(|_| ()).map_err(anyhow::Error::msg)
}

/// An input file that must exist (and not be a directory).
pub fn input_file(flag: &str, path: &Path) -> anyhow::Result<()> {
    if path.is_dir() {
        bail!("{flag} {} is a directory; expected a file", path.display());
    }
    if !path.exists() {
        bail!("{flag} {}: no such file", path.display());
    }
    Ok(())
}

/// An output directory: it may exist (as a directory); its parent is made now and must take
/// new files (the new directory is staged beside the old one).
pub fn output_dir(flag: &str, path: &Path) -> anyhow::Result<()> {
    if path.exists() && !path.is_dir() {
        bail!("{flag} {} exists and is not a directory", path.display());
    }
    writable_parent(flag, path)
}

/// An output file: not a directory; its parent made now and able to take new files (the file
/// is written beside itself and renamed).
pub fn output_file(flag: &str, path: &Path) -> anyhow::Result<()> {
    if path.is_dir() {
        bail!("{flag} {} is a directory; expected a file name", path.display());
    }
    writable_parent(flag, path)
}

/// Makes `path`'s parent and checks that a file can be written in it, so an unwritable output
/// is refused before the work, not after it.
fn writable_parent(flag: &str, path: &Path) -> anyhow::Result<()> {
    let parent = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).with_context(|| format!("{flag}: creating {}", parent.display()))?;
    let probe = parent.join(format!(".fbsafe-write-probe-{}", std::process::id()));
    std::fs::write(&probe, b"")
        .with_context(|| format!("{flag} {}: cannot write in {}", path.display(), parent.display()))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// A dataset for `spec`'s env, its errors naming the file once (most of the reader's errors
/// name it already).
pub fn load_dataset(path: &Path, spec: &envs::EnvSpec) -> anyhow::Result<datasets::Dataset> {
    datasets::load_for(path, spec).map_err(|e| {
        let (text, shown) = (e.to_string(), path.display().to_string());
        if text.contains(&shown) {
            anyhow::anyhow!(text)
        } else {
            anyhow::anyhow!("loading {shown}: {text}")
        }
    })
}
