//! Baseline checkpoints: safetensors with every module under its OSRL name (`actor.net.0.weight`,
//! `critic.q_nets.1.2.weight`, ...), the Adam moments, the extra state, and a versioned JSON
//! header (algorithm, hyperparameters, dimensions, the data's env and threshold, the update).

use std::path::Path;

use nn::Checkpoint;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::Baseline;

const FORMAT: &str = "fbsafe-baseline-1";

/// What a checkpoint says about itself.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// `fbsafe-baseline-1`.
    pub format: String,
    /// Version of `baselines` that wrote it.
    pub version: String,
    /// The algorithm's id.
    pub algorithm: String,
    /// Its hyperparameters, as JSON.
    pub config: serde_json::Value,
    /// Observation width.
    pub obs_dim: usize,
    /// Action width.
    pub act_dim: usize,
    /// Environment the data came from, when known.
    pub env: Option<String>,
    /// The threshold it was trained for (none for BC-All).
    pub kappa: Option<f64>,
    /// Updates done.
    pub step: u64,
}

/// Writes `model` after `step` updates atomically; `header` gives the config, dimensions, env
/// and threshold (its format, version, algorithm and step are filled in).
pub fn save(model: &dyn Baseline, step: u64, header: &Header, path: &Path) -> Result<()> {
    let header = Header {
        format: FORMAT.into(),
        version: env!("CARGO_PKG_VERSION").into(),
        algorithm: model.algorithm().into(),
        step,
        ..header.clone()
    };
    let mut c = Checkpoint::new();
    c.set_meta("header", serde_json::to_string(&header).map_err(|e| Error::Config(e.to_string()))?);
    for (name, module) in model.modules() {
        c.add_module(name, module);
    }
    for (name, adam, module) in model.optimisers() {
        c.add_adam(name, adam, module);
    }
    for (name, value) in model.extra() {
        let len = value.len();
        c.add_tensor(&format!("extra.{name}"), &[len], value)?;
    }
    c.save(path)?;
    Ok(())
}

/// The header of a checkpoint file.
pub fn read_header(path: &Path) -> Result<Header> {
    let c = Checkpoint::load(path).map_err(|e| bad(path, e.to_string()))?;
    header_of(&c, path)
}

fn bad(path: &Path, message: String) -> Error {
    Error::Checkpoint { path: path.display().to_string(), message }
}

fn header_of(c: &Checkpoint, path: &Path) -> Result<Header> {
    let text = c.meta("header").ok_or_else(|| bad(path, "no header: not a baseline checkpoint".into()))?;
    let h: Header = serde_json::from_str(text).map_err(|e| bad(path, format!("unreadable header: {e}")))?;
    if h.format != FORMAT {
        return Err(bad(path, format!("format {:?}, expected {FORMAT:?}", h.format)));
    }
    Ok(h)
}

/// Restores `model` (built with the header's config) from `path`; refuses another algorithm
/// or other dimensions. Returns the header (its `step` is the updates done).
pub fn load_into(model: &mut dyn Baseline, path: &Path, obs_dim: usize, act_dim: usize) -> Result<Header> {
    let c = Checkpoint::load(path).map_err(|e| bad(path, e.to_string()))?;
    let h = header_of(&c, path)?;
    if h.algorithm != model.algorithm() {
        return Err(bad(path, format!("a {} checkpoint, not {}", h.algorithm, model.algorithm())));
    }
    if (h.obs_dim, h.act_dim) != (obs_dim, act_dim) {
        return Err(bad(
            path,
            format!(
                "made for observations of {} and actions of {}, not {obs_dim} and {act_dim}",
                h.obs_dim, h.act_dim
            ),
        ));
    }
    let wrap = |e: nn::Error| bad(path, e.to_string());
    for (name, module) in model.modules_mut() {
        c.restore_module(name, module).map_err(wrap)?;
        if module.params().iter().any(|p| p.value.iter().any(|v| !v.is_finite())) {
            return Err(bad(path, format!("{name} holds a NaN or an infinity")));
        }
    }
    for (name, adam, module) in model.optimisers_mut() {
        c.restore_adam(name, adam, module).map_err(wrap)?;
    }
    let extras: Vec<(String, Vec<f32>)> = model
        .extra()
        .into_iter()
        .map(|(name, _)| {
            let key = format!("extra.{name}");
            c.tensor(&key)
                .map(|(_, v)| (name.to_string(), v.to_vec()))
                .ok_or_else(|| bad(path, format!("{key} is missing")))
        })
        .collect::<Result<_>>()?;
    for (name, value) in extras {
        model.set_extra(&name, value).map_err(|e| bad(path, e.to_string()))?;
    }
    Ok(h)
}
