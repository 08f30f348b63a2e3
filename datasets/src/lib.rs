//! # datasets: offline transitions for fbsafe
//!
//! - [`Dataset`]: struct-of-arrays f32 storage of `(s, a, r, c, s', terminal, timeout)` in the
//!   DSRL convention (episodes end where `terminals | timeouts`), with append, concatenation,
//!   episode splits, episode returns and costs, and per-dimension [`Stats`].
//! - [`collect`]: reward-free collection from any [`envs::Env`] with the built-in
//!   [`BehaviourKind`]s (uniform, Ornstein-Uhlenbeck, held, set-point tracker, mixture), and
//!   a [`Coverage`] report of what the data shows.
//! - [`filter`]: DSRL's filters on the episode cost-reward plane (FSRL's trajectory buffer,
//!   the grid filter of DSRL's `process_dataset.py`, the density filter of `pre_process_data`).
//! - [`hdf5`] and [`npz`]: DSRL HDF5 files (gzip, h5py-compatible) and ExORL-style NPZ archives,
//!   validated on load (missing keys, ragged lengths, bad shapes, NaN, empty or corrupt files are
//!   each a distinct [`Error`]) and written atomically. [`load`] and [`save`] pick the format
//!   from the extension.
//! - [`Relabeller`]: rewards, costs and constraint signals `c(s)`, `c(s')` of every transition
//!   under any test-time [`envs::TaskFn`] / [`envs::Constraint`], in one threaded pass.
//! - [`Sampler`]: seeded mini-batches into reusable contiguous buffers, random dataset states,
//!   and future states of the same episode.
//!
//! `cargo run --release -p datasets --example dsrl_file` runs the whole path on 100k BallRun
//! transitions (collect, coverage, HDF5 out and back, relabel with a new task).
//!
//! ```
//! use datasets::{collect, BehaviourKind, CollectConfig, Coverage, Relabeller, Sampler};
//! use envs::{TaskFn, Constraint};
//!
//! let mut env = envs::make("BallRun")?;
//! let cfg = CollectConfig { transitions: 1_000, seed: 0, behaviour: BehaviourKind::Mixture, ..Default::default() };
//! let mut data = collect(env.as_mut(), &cfg)?;
//! println!("{}", Coverage::of(&data, env.spec()));
//!
//! // A new task at test time: move along -x, stay below y = 1.
//! let reward = TaskFn::Velocity { axis: 0 }.scaled(-1.0);
//! let cost = TaskFn::Position { axis: 1 }.at_most(1.0);
//! let labels = Relabeller::new(env.spec(), &reward, &cost)?.relabel(&data)?;
//! assert_eq!(labels.rewards.len(), data.len());
//!
//! let path = std::env::temp_dir().join(format!("doc-{}.hdf5", std::process::id()));
//! datasets::save(&data, &path)?;
//! assert_eq!(datasets::load(&path)?, data);
//! # std::fs::remove_file(&path).ok();
//!
//! let mut sampler = Sampler::new(&data, 1)?;
//! let batch = sampler.sample(256);
//! assert_eq!(batch.obs.len(), 256 * 7);
//! # Ok::<(), datasets::Error>(())
//! ```

mod behaviour;
mod collect;
mod coverage;
mod dataset;
mod episodes;
mod error;
pub mod filter;
pub mod hdf5;
pub mod npz;
mod relabel;
mod sample;
mod stats;
mod values;

pub use behaviour::{Behaviour, BehaviourKind};
pub use collect::{check_size, collect, collect_with, CollectConfig, MAX_TRANSITIONS};
pub use coverage::{Coverage, Occupancy, Spread};
pub use dataset::{Columns, Dataset, Stats};
pub use error::{Error, Result};
pub use relabel::{relabel_in_place, Relabelled, Relabeller};
pub use sample::{Batch, Sampler};

use std::path::Path;

/// Loads a dataset, choosing the format by extension: `.hdf5` / `.h5` (DSRL) or `.npz`.
pub fn load(path: impl AsRef<Path>) -> Result<Dataset> {
    let path = path.as_ref();
    match format_of(path)? {
        Format::Hdf5 => hdf5::read(path),
        Format::Npz => npz::read(path),
    }
}

/// Loads a dataset and checks its widths against an environment; warns (a `tracing` warning)
/// when episodes start from another episode's final observation ([`Dataset::stale_starts`]).
pub fn load_for(path: impl AsRef<Path>, spec: &envs::EnvSpec) -> Result<Dataset> {
    let data = load(&path)?;
    data.check_env(spec)?;
    let stale = data.stale_starts();
    if stale > 0 {
        tracing::warn!(
            "{}: {stale} of {} episodes start from another episode's final observation (FSRL's collector quirk, as in DSRL's files): each one's first transition is not the env's",
            path.as_ref().display(),
            data.episodes().len()
        );
    }
    Ok(data)
}

/// Checks, before any work, that `path` can take a dataset: a known extension, not a
/// directory, and a parent directory that exists (or can be made).
pub fn check_output(path: impl AsRef<Path>) -> Result<()> {
    let path = path.as_ref();
    format_of(path)?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    Ok(())
}

/// Saves a dataset atomically, choosing the format by extension (see [`load`]).
pub fn save(data: &Dataset, path: impl AsRef<Path>) -> Result<()> {
    let path = path.as_ref();
    match format_of(path)? {
        Format::Hdf5 => hdf5::write(data, path),
        Format::Npz => npz::write(data, path),
    }
}

enum Format {
    Hdf5,
    Npz,
}

fn format_of(path: &Path) -> Result<Format> {
    if path.is_dir() {
        return Err(Error::Invalid(format!(
            "{} is a directory; expected a dataset file (.hdf5, .h5 or .npz)",
            path.display()
        )));
    }
    match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
        Some("hdf5" | "h5") => Ok(Format::Hdf5),
        Some("npz") => Ok(Format::Npz),
        other => Err(Error::Invalid(format!(
            "{}: unknown dataset extension {:?}; expected .hdf5, .h5 or .npz",
            path.display(),
            other.unwrap_or("")
        ))),
    }
}
