//! Cost-model files: a fitted [`LinearCostModel`] and/or [`EnsembleCostModel`] in one
//! safetensors file (written atomically), so `fbsafe fit-cost` and `fbsafe eval` can be run
//! apart and a user's own fit can be swapped in.
//!
//! Layout: each network's parameters under `linear.`, `ensemble.{m}.` or `dynamics.{m}.` (the
//! look-ahead filter's dynamics ensemble) with PyTorch names
//! (`linear.0.weight`...), the input normalisation and target scales as tensors
//! (`{prefix}.input_mean`, `{prefix}.input_std`, `{prefix}.target_scale`), the shapes and options
//! as metadata (`{prefix}.constraints`, `.act_dim`, `.hidden`, `.drift`, `.keep_obs`), plus
//! `format = fbsafe-cost-models`, `version = 1` and any notes of the caller (the env, the
//! constraint, the look-ahead...), which [`CostModelFile::notes`] returns.

use std::collections::BTreeMap;
use std::path::Path;

use nn::Checkpoint;

use crate::error::{Error, Result};
use crate::{DynamicsEnsemble, EnsembleCostModel, LinearCostModel};

const FORMAT: &str = "fbsafe-cost-models";
const VERSION: &str = "1";
const NOTE: &str = "note.";

/// The cost models of one constraint, as saved and loaded together.
#[derive(Clone, Debug, Default)]
pub struct CostModelFile {
    /// The deterministic layer's model.
    pub linear: Option<LinearCostModel>,
    /// The probabilistic layer's model.
    pub ensemble: Option<EnsembleCostModel>,
    /// The look-ahead filter's dynamics model (of the env, not of one constraint).
    pub dynamics: Option<DynamicsEnsemble>,
    /// Free-form notes stored with the models (string keys and values).
    pub notes: BTreeMap<String, String>,
}

impl CostModelFile {
    /// Writes every model present (at least one) to `path`, atomically.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let mut ckpt = Checkpoint::new();
        ckpt.set_meta("format", FORMAT);
        ckpt.set_meta("version", VERSION);
        if self.linear.is_none() && self.ensemble.is_none() && self.dynamics.is_none() {
            return Err(Error::Config("a cost-model file needs at least one model".into()));
        }
        if let Some(d) = &self.dynamics {
            d.store("dynamics", &mut ckpt);
        }
        if let Some(m) = &self.linear {
            m.store("linear", &mut ckpt);
        }
        if let Some(e) = &self.ensemble {
            ckpt.set_meta("ensemble.members", e.members().len());
            for (i, m) in e.members().iter().enumerate() {
                m.store(&format!("ensemble.{i}"), &mut ckpt);
            }
        }
        for (k, v) in &self.notes {
            ckpt.set_meta(&format!("{NOTE}{k}"), v);
        }
        Ok(ckpt.save(path)?)
    }

    /// Reads a file written by [`CostModelFile::save`].
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let bad = |what: String| Error::File(format!("{}: {what}", path.display()));
        let ckpt = Checkpoint::load(path).map_err(|e| Error::File(e.to_string()))?;
        if ckpt.meta("format") != Some(FORMAT) {
            return Err(bad(format!(
                "not a cost-model file (format {:?}, expected {FORMAT:?}; write one with `fbsafe fit-cost`)",
                ckpt.meta("format").unwrap_or("missing")
            )));
        }
        if ckpt.meta("version") != Some(VERSION) {
            return Err(bad(format!(
                "cost-model file version {:?}, this build reads version {VERSION}",
                ckpt.meta("version").unwrap_or("missing")
            )));
        }
        let linear = if ckpt.meta("linear.constraints").is_some() {
            Some(LinearCostModel::restore("linear", &ckpt).map_err(|e| bad(e.to_string()))?)
        } else {
            None
        };
        let ensemble = match ckpt.meta("ensemble.members") {
            None => None,
            Some(m) => {
                let m: usize =
                    m.parse().map_err(|_| bad(format!("ensemble.members = {m:?} is not a count")))?;
                jobkit::limits::in_range("metadata ensemble.members", m, 2..=crate::ensemble::MAX_MEMBERS)
                    .map_err(bad)?;
                let members = (0..m)
                    .map(|i| LinearCostModel::restore(&format!("ensemble.{i}"), &ckpt))
                    .collect::<Result<Vec<_>>>()
                    .map_err(|e| bad(e.to_string()))?;
                Some(EnsembleCostModel::from_members(members).map_err(|e| bad(e.to_string()))?)
            }
        };
        let dynamics = DynamicsEnsemble::restore("dynamics", &ckpt).map_err(|e| bad(e.to_string()))?;
        if linear.is_none() && ensemble.is_none() && dynamics.is_none() {
            return Err(bad("the file holds no model".into()));
        }
        let notes = ckpt
            .metadata()
            .iter()
            .filter_map(|(k, v)| k.strip_prefix(NOTE).map(|k| (k.to_string(), v.clone())))
            .collect();
        Ok(CostModelFile { linear, ensemble, dynamics, notes })
    }

    /// A note stored with the models.
    pub fn note(&self, key: &str) -> Option<&str> {
        self.notes.get(key).map(String::as_str)
    }
}
