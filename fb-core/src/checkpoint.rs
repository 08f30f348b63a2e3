//! FB checkpoints: safetensors weights of every network, target and optimiser, with a JSON
//! header (format, crate version, dimensions, configuration with the training objective,
//! normalisation, step, the objective's state). Files of the first format (`fbsafe-fb-1`,
//! where VC-FB was a `vc` field of the configuration) are read too.

use std::path::Path;

use nn::Checkpoint;
use serde::{Deserialize, Serialize};

use crate::config::FbConfig;
use crate::error::{Error, Result};
use crate::model::{FbModel, ObsNorm};
use crate::train::FbTrainer;

const FORMAT: &str = "fbsafe-fb-2";
/// The format before the objective was recorded on its own.
const FORMAT_V1: &str = "fbsafe-fb-1";

/// What a checkpoint says about itself.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// `fbsafe-fb-2`.
    pub format: String,
    /// Version of `fb-core` that wrote it.
    pub version: String,
    /// Environment the data came from, when known.
    pub env: Option<String>,
    /// Observation width.
    pub obs_dim: usize,
    /// Action width.
    pub act_dim: usize,
    /// Hyperparameters, the training objective among them.
    pub config: FbConfig,
    /// Observation normalisation.
    pub norm: Option<ObsNorm>,
    /// Updates done.
    pub step: u64,
    /// The objective's state ([`crate::Objective::state`]: VC-FB's log alpha and its Adam
    /// moments).
    pub objective_state: Vec<f32>,
}

impl Header {
    /// The name of the representation the checkpoint holds ("FB", "VC-FB").
    pub fn method(&self) -> &'static str {
        self.config.objective.name()
    }
}

impl FbTrainer {
    /// Writes the whole training state atomically (`env` names the data's environment).
    pub fn save(&self, path: impl AsRef<Path>, env: Option<&str>) -> Result<()> {
        let m = &self.model;
        let header = Header {
            format: FORMAT.into(),
            version: env!("CARGO_PKG_VERSION").into(),
            env: env.map(str::to_string),
            obs_dim: m.obs_dim,
            act_dim: m.act_dim,
            config: m.config.clone(),
            norm: m.norm.clone(),
            step: self.step,
            objective_state: self.objective.state(),
        };
        let mut c = Checkpoint::new();
        c.set_meta("header", serde_json::to_string(&header).expect("header serialises"));
        c.add_module("forward", &m.forward);
        c.add_module("backward", &m.backward);
        c.add_module("actor", &m.actor);
        c.add_module("forward_target", &self.f_target);
        c.add_module("backward_target", &self.b_target);
        c.add_adam("adam_forward", &self.opt_f, &m.forward);
        c.add_adam("adam_backward", &self.opt_b, &m.backward);
        c.add_adam("adam_actor", &self.opt_actor, &m.actor);
        Ok(c.save(path)?)
    }

    /// Loads a training state to resume. When `expect` gives (obs_dim, act_dim, env name), a
    /// checkpoint for other dimensions or another environment is refused.
    pub fn load(path: impl AsRef<Path>, expect: Option<(usize, usize, &str)>) -> Result<Self> {
        let path = path.as_ref();
        let c = Checkpoint::load(path)?;
        let header = read_header(&c, path)?;
        check(&header, expect, path)?;
        let model = FbModel::new(header.config.clone(), header.obs_dim, header.act_dim, header.norm.clone())?;
        let mut t = FbTrainer::from_model(model);
        let wrap =
            |e: nn::Error| Error::Checkpoint { path: path.display().to_string(), message: e.to_string() };
        c.restore_module("forward", &mut t.model.forward).map_err(wrap)?;
        c.restore_module("backward", &mut t.model.backward).map_err(wrap)?;
        c.restore_module("actor", &mut t.model.actor).map_err(wrap)?;
        c.restore_module("forward_target", &mut t.f_target).map_err(wrap)?;
        c.restore_module("backward_target", &mut t.b_target).map_err(wrap)?;
        c.restore_adam("adam_forward", &mut t.opt_f, &t.model.forward).map_err(wrap)?;
        c.restore_adam("adam_backward", &mut t.opt_b, &t.model.backward).map_err(wrap)?;
        c.restore_adam("adam_actor", &mut t.opt_actor, &t.model.actor).map_err(wrap)?;
        let modules: [(&str, &dyn nn::ModuleRef); 5] = [
            ("forward", &t.model.forward),
            ("backward", &t.model.backward),
            ("actor", &t.model.actor),
            ("forward_target", &t.f_target),
            ("backward_target", &t.b_target),
        ];
        for (prefix, module) in modules {
            if let Some(p) = module.param_refs().into_iter().find(|p| p.value.iter().any(|v| !v.is_finite()))
            {
                return Err(wrap(nn::Error::Checkpoint(format!(
                    "tensor {prefix}.{} holds a NaN or an infinity: the model diverged or the file is corrupt",
                    p.name
                ))));
            }
        }
        t.step = header.step;
        t.objective.restore(&header.objective_state)?;
        t.reseed();
        Ok(t)
    }
}

impl FbModel {
    /// Loads only the model of a checkpoint (for acting and evaluation).
    pub fn load(path: impl AsRef<Path>, expect: Option<(usize, usize, &str)>) -> Result<Self> {
        Ok(FbTrainer::load(path, expect)?.model)
    }
}

/// The header of a checkpoint file.
pub fn header(path: impl AsRef<Path>) -> Result<Header> {
    let path = path.as_ref();
    read_header(&Checkpoint::load(path)?, path)
}

fn read_header(c: &Checkpoint, path: &Path) -> Result<Header> {
    let bad = |message: String| Error::Checkpoint { path: path.display().to_string(), message };
    let text = c.meta("header").ok_or_else(|| bad("no fbsafe header: not an FB checkpoint".into()))?;
    let mut value: serde_json::Value =
        serde_json::from_str(text).map_err(|e| bad(format!("unreadable header: {e}")))?;
    match value.get("format").and_then(|f| f.as_str()) {
        Some(FORMAT) => {}
        Some(FORMAT_V1) => upgrade_v1(&mut value),
        Some(other) => {
            return Err(bad(format!("format \"{other}\", expected \"{FORMAT}\" (or \"{FORMAT_V1}\"): a baseline's or another program's checkpoint?")))
        }
        None => return Err(bad(format!("its header names no format, expected \"{FORMAT}\""))),
    }
    let header: Header = serde_json::from_value(value).map_err(|e| bad(format!("unreadable header: {e}")))?;
    let ours = env!("CARGO_PKG_VERSION");
    let major = |v: &str| v.split('.').take(2).collect::<Vec<_>>().join(".");
    if major(&header.version) != major(ours) {
        return Err(bad(format!("written by fb-core {}, this is {ours}", header.version)));
    }
    Ok(header)
}

fn check(header: &Header, expect: Option<(usize, usize, &str)>, path: &Path) -> Result<()> {
    let Some((obs, act, env)) = expect else { return Ok(()) };
    let bad = |message: String| Err(Error::Checkpoint { path: path.display().to_string(), message });
    if header.obs_dim != obs || header.act_dim != act {
        let from = header.env.as_deref().map(|e| format!("{e}, ")).unwrap_or_default();
        return bad(format!(
            "made for {from}observations of {} and actions of {}, but {env} has {obs} and {act}",
            header.obs_dim, header.act_dim
        ));
    }
    if let Some(e) = &header.env {
        if e != env {
            return bad(format!("trained on {e}, not {env}"));
        }
    }
    Ok(())
}

/// Rewrites a `fbsafe-fb-1` header into the current form: the `vc` field of the configuration
/// becomes the objective, `log_alpha` the objective's state.
fn upgrade_v1(header: &mut serde_json::Value) {
    use serde_json::{json, Value};
    if let Some(config) = header.get_mut("config").and_then(Value::as_object_mut) {
        let objective = match config.remove("vc") {
            Some(Value::Object(mut vc)) => {
                vc.insert("kind".into(), json!("vc-fb"));
                Value::Object(vc)
            }
            _ => json!({ "kind": "fb" }),
        };
        config.insert("objective".into(), objective);
    }
    if let Some(h) = header.as_object_mut() {
        let state = h.remove("log_alpha").unwrap_or(json!([]));
        h.insert("objective_state".into(), state);
        h.insert("format".into(), json!(FORMAT));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objective::ObjectiveSpec;

    /// A header as `fbsafe-fb-1` wrote it: the objective as `config.vc`, the multiplier as
    /// `log_alpha`.
    fn v1(config: &FbConfig, log_alpha: [f32; 3]) -> serde_json::Value {
        let mut c = serde_json::to_value(config).unwrap();
        let vc = match config.objective {
            ObjectiveSpec::Fb => serde_json::Value::Null,
            ObjectiveSpec::VcFb(vc) => serde_json::to_value(vc).unwrap(),
        };
        let obj = c.as_object_mut().unwrap();
        obj.remove("objective");
        obj.insert("vc".into(), vc);
        serde_json::json!({
            "format": FORMAT_V1, "version": env!("CARGO_PKG_VERSION"), "env": "BallRun",
            "obs_dim": 7, "act_dim": 2, "config": c, "norm": null, "step": 12, "log_alpha": log_alpha,
        })
    }

    #[test]
    fn first_format_headers_are_read_with_their_objective() {
        for config in [FbConfig::tiny(), FbConfig::tiny().with_vc()] {
            let mut value = v1(&config, [0.5, 0.1, 0.2]);
            upgrade_v1(&mut value);
            let header: Header = serde_json::from_value(value).unwrap();
            assert_eq!(header.config, config);
            assert_eq!(header.objective_state, vec![0.5, 0.1, 0.2]);
            assert_eq!(header.format, FORMAT);
        }
        let mut value = v1(&FbConfig::tiny().with_vc(), [0.0; 3]);
        upgrade_v1(&mut value);
        assert_eq!(serde_json::from_value::<Header>(value).unwrap().method(), "VC-FB");
    }
}
