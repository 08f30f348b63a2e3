//! The training run's cache (`--cache DIR`: the buffer's episodes as `buffer.hdf5`, the key
//! and the curve as `run.json`) and the caches of other runs merged into a dataset
//! (`--merge-caches`).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use datasets::Dataset;
use onpolicy::{EpochRecord, TrainConfig};
use serde::{Deserialize, Serialize};

/// What identifies a cached training run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct CacheKey {
    pub(super) env: String,
    pub(super) version: String,
    pub(super) config: TrainConfig,
    pub(super) buffer: usize,
    pub(super) sweep: usize,
}

/// A cached run's key, curve, episode count offered to its buffer and training time.
#[derive(Debug, Serialize, Deserialize)]
pub(super) struct CacheMeta {
    pub(super) key: CacheKey,
    pub(super) curve: Vec<EpochRecord>,
    pub(super) offered: usize,
    pub(super) secs: f64,
}

/// A cache's episodes and meta, checked to be of `env` and of this fbsafe version (the
/// training settings are not compared: see [`load`] for that); `flag` names the option in
/// errors.
fn read(
    flag: &str,
    dir: &Path,
    env: &str,
    version: &str,
) -> anyhow::Result<Option<(Vec<Dataset>, CacheMeta)>> {
    let meta_path = dir.join("run.json");
    if !meta_path.exists() {
        return Ok(None);
    }
    let text =
        std::fs::read_to_string(&meta_path).with_context(|| format!("reading {}", meta_path.display()))?;
    let meta: CacheMeta = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a training cache of this version", meta_path.display()))?;
    if meta.key.env != env {
        bail!("{flag} {}: a run of {}, not of {env}; name another cache", dir.display(), meta.key.env);
    }
    if meta.key.version != version {
        bail!(
            "{flag} {}: written by fbsafe {}, this is {version}; delete it or name another",
            dir.display(),
            meta.key.version,
        );
    }
    let all = datasets::load(dir.join("buffer.hdf5"))?;
    let episodes = all.episodes().into_iter().map(|r| all.rows(r)).collect();
    Ok(Some((episodes, meta)))
}

/// The run cached in `dir` if it was trained with exactly `key`; `None` where `dir` holds no
/// cache yet; an error naming what differs otherwise.
pub(super) fn load(dir: &Path, key: &CacheKey) -> anyhow::Result<Option<(Vec<Dataset>, CacheMeta)>> {
    let Some((episodes, meta)) = read("--cache", dir, &key.env, &key.version)? else { return Ok(None) };
    if meta.key != *key {
        bail!(
            "--cache {}: trained with other settings ({}); delete it or name another",
            dir.display(),
            differences(&serde_json::to_value(&meta.key)?, &serde_json::to_value(key)?, "").join(", ")
        );
    }
    Ok(Some((episodes, meta)))
}

/// The settings where `cached` and `wanted` differ, as `path cached (this run: wanted)`.
fn differences(cached: &serde_json::Value, wanted: &serde_json::Value, path: &str) -> Vec<String> {
    use serde_json::Value;
    match (cached, wanted) {
        (Value::Object(a), Value::Object(b)) => {
            let keys: std::collections::BTreeSet<&String> = a.keys().chain(b.keys()).collect();
            let at = |k: &str| if path.is_empty() { k.to_string() } else { format!("{path}.{k}") };
            keys.into_iter()
                .flat_map(|k| {
                    differences(a.get(k).unwrap_or(&Value::Null), b.get(k).unwrap_or(&Value::Null), &at(k))
                })
                .collect()
        }
        (a, b) if a == b => Vec::new(),
        (a, b) => vec![format!("{path} {a} (this run: {b})")],
    }
}

/// Writes the cache: the episodes first, `run.json` (what marks the cache complete) last and
/// atomically.
pub(super) fn save(dir: &Path, episodes: &[Dataset], meta: &CacheMeta) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    datasets::save(&Dataset::concat(episodes)?, dir.join("buffer.hdf5"))?;
    jobkit::atomic::write_bytes(&dir.join("run.json"), serde_json::to_string_pretty(meta)?.as_bytes())?;
    Ok(())
}

/// Another run's cache merged into the dataset: where it is and what it held.
pub(super) struct Merged {
    pub(super) dir: String,
    pub(super) episodes: usize,
    pub(super) config: TrainConfig,
    pub(super) sweep: usize,
}

/// The episodes of the caches in `dirs` (each a complete cache of a run of `key.env` by this
/// version, trained with any settings, none of them twice or the run's own `cache`),
/// appended to `episodes`; what each added.
pub(super) fn merge(
    dirs: &[PathBuf],
    own: Option<&Path>,
    key: &CacheKey,
    episodes: &mut Vec<Dataset>,
) -> anyhow::Result<Vec<Merged>> {
    let same = |a: &Path, b: &Path| match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => a == b,
    };
    let mut merged = Vec::with_capacity(dirs.len());
    for (i, dir) in dirs.iter().enumerate() {
        if own.is_some_and(|o| same(o, dir)) || dirs[..i].iter().any(|d| same(d, dir)) {
            bail!(
                "--merge-caches {}: named twice (or as --cache): its episodes would count twice",
                dir.display()
            );
        }
        let Some((more, meta)) = read("--merge-caches", dir, &key.env, &key.version)? else {
            bail!(
                "--merge-caches {}: no cache there (no run.json); train it with --cache first",
                dir.display()
            );
        };
        merged.push(Merged {
            dir: dir.display().to_string(),
            episodes: more.len(),
            config: meta.key.config,
            sweep: meta.key.sweep,
        });
        episodes.extend(more);
    }
    Ok(merged)
}
