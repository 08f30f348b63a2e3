//! # jobkit: what every long fbsafe job shares
//!
//! - [`atomic`]: a file is replaced only by a complete new one (a temporary file beside it,
//!   synced, then renamed); [`atomic::StagedDir`] does the same for a whole output directory.
//! - [`cleanup`]: temporary files and child processes registered while they live, removed and
//!   killed when the process gets SIGINT, SIGTERM or SIGHUP ([`cleanup::install_signal_handlers`],
//!   which a binary calls once).
//! - [`hash`]: stable content hashes (FNV-1a), the same on every build and platform.
//! - [`lock`]: one writer per output ([`lock::OutputLock`]; [`atomic::StagedDir`] takes it).
//! - [`limits`]: settings checked against their allowed ranges, allocations against the
//!   memory available, with the range or size in the message.
//! - [`mutate`]: seeded mutations of a valid file, for the readers' fuzz tests.
//! - [`parallel`]: independent items on a few worker threads, results in item order
//!   ([`parallel::map_ordered`]), so a parallel run gives what a serial one gives.
//! - [`process`]: child processes run with a timeout, killed and reaped on every way out.
//! - [`progress`]: long work reports progress as `tracing` events (target `progress`); the
//!   `fbsafe` binary turns them into a progress bar on a terminal and periodic log lines
//!   elsewhere, a library user sees them in any subscriber.
//!
//! ```
//! let dir = std::env::temp_dir().join(format!("jobkit-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir)?;
//! let path = dir.join("report.txt");
//! jobkit::atomic::write_bytes(&path, b"complete or absent")?;
//! assert_eq!(std::fs::read(&path)?, b"complete or absent");
//! let mut progress = jobkit::progress::Progress::new("rows", 10);
//! progress.update(10, "done");
//! # std::fs::remove_dir_all(&dir)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod atomic;
pub mod cleanup;
pub mod hash;
pub mod limits;
pub mod lock;
pub mod mutate;
pub mod parallel;
pub mod process;
pub mod progress;

/// A file operation that failed, with the path it was about.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {cause}")]
pub struct Error {
    /// The file or directory.
    pub path: String,
    /// What the operating system said (in the message, so not repeated as a source).
    pub cause: std::io::Error,
}

impl Error {
    /// An error about `path`.
    pub fn new(path: &std::path::Path, cause: std::io::Error) -> Self {
        Error { path: path.display().to_string(), cause }
    }
}
