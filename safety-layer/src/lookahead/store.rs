//! A [`DynamicsEnsemble`] in a safetensors checkpoint: each member's network under
//! `{prefix}.{m}` with its normalisation tensors, the shapes as metadata.

use nn::Checkpoint;

use super::dynamics::DynamicsEnsemble;
use super::member::{dynamics_net, Member};
use crate::error::{Error, Result};

impl DynamicsEnsemble {
    /// Writes every member under `prefix`.
    pub(crate) fn store(&self, prefix: &str, ckpt: &mut Checkpoint) {
        ckpt.set_meta(&format!("{prefix}.members"), self.members.len());
        for (i, m) in self.members.iter().enumerate() {
            let p = format!("{prefix}.{i}");
            ckpt.add_module(&p, &m.net);
            for (name, v) in [("input_mean", &m.mean), ("input_std", &m.std), ("target_scale", &m.scale)] {
                ckpt.add_tensor(&format!("{p}.{name}"), &[v.len()], v.clone())
                    .expect("a vector's shape is its length");
            }
            ckpt.set_meta(&format!("{p}.act_dim"), m.act_dim);
            ckpt.set_meta(&format!("{p}.hidden"), m.hidden);
            let keep: Vec<String> = m.keep.iter().map(usize::to_string).collect();
            ckpt.set_meta(&format!("{p}.keep_obs"), keep.join(","));
        }
    }

    /// Reads an ensemble written by [`DynamicsEnsemble::store`]; `None` when the file has none.
    pub(crate) fn restore(prefix: &str, ckpt: &Checkpoint) -> Result<Option<Self>> {
        let Some(count) = ckpt.meta(&format!("{prefix}.members")) else {
            return Ok(None);
        };
        let members: usize = count
            .parse()
            .map_err(|_| Error::File(format!("metadata {prefix}.members = {count:?} is not a count")))?;
        jobkit::limits::in_range(&format!("metadata {prefix}.members"), members, 1..=crate::MAX_MEMBERS)
            .map_err(Error::File)?;
        let members =
            (0..members).map(|i| member(&format!("{prefix}.{i}"), ckpt)).collect::<Result<Vec<_>>>()?;
        let shape = |m: &Member| (m.obs_dim, m.act_dim);
        if let Some(odd) = members.iter().find(|m| shape(m) != shape(&members[0])) {
            return Err(Error::File(format!(
                "dynamics members disagree: (observation, action width) {:?} and {:?}",
                shape(&members[0]),
                shape(odd)
            )));
        }
        Ok(Some(DynamicsEnsemble { members }))
    }
}

fn member(p: &str, ckpt: &Checkpoint) -> Result<Member> {
    let meta = |key: &str| -> Result<&str> {
        ckpt.meta(&format!("{p}.{key}")).ok_or_else(|| Error::File(format!("metadata {p}.{key} is missing")))
    };
    let count = |key: &str, hi: usize| -> Result<usize> {
        let v = meta(key)?;
        let n: usize =
            v.parse().map_err(|_| Error::File(format!("metadata {p}.{key} = {v:?} is not a count")))?;
        jobkit::limits::in_range(&format!("metadata {p}.{key}"), n, 1..=hi).map_err(Error::File)?;
        Ok(n)
    };
    let (act_dim, hidden) = (count("act_dim", 1024)?, count("hidden", crate::MAX_HIDDEN)?);
    let keep_text = meta("keep_obs")?;
    let keep = keep_text
        .split(',')
        .filter(|s| !s.is_empty())
        .map(str::parse)
        .collect::<std::result::Result<Vec<usize>, _>>()
        .map_err(|_| {
            Error::File(format!("metadata {p}.keep_obs = {keep_text:?} is not a list of indices"))
        })?;
    let vector = |name: &str| -> Result<Vec<f32>> {
        let key = format!("{p}.{name}");
        let v = ckpt
            .tensor(&key)
            .map(|(_, v)| v.to_vec())
            .ok_or_else(|| Error::File(format!("tensor {key} is missing")))?;
        if let Some(x) = v.iter().find(|x| !x.is_finite()) {
            return Err(Error::File(format!("{key} holds {x}")));
        }
        Ok(v)
    };
    let (mean, std, scale) = (vector("input_mean")?, vector("input_std")?, vector("target_scale")?);
    if mean.len() != keep.len() || std.len() != keep.len() || keep.iter().any(|&k| k >= scale.len()) {
        return Err(Error::File(format!(
            "{p}: {} kept inputs, {} means, {} deviations, {} outputs do not fit together",
            keep.len(),
            mean.len(),
            std.len(),
            scale.len()
        )));
    }
    let mut net = dynamics_net(keep.len() + act_dim, hidden, scale.len(), 0);
    ckpt.restore_module(p, &mut net)?;
    if let Some(q) = nn::Module::params(&net).iter().find(|q| q.value.iter().any(|v| !v.is_finite())) {
        return Err(Error::File(format!("{p}: tensor {} holds a NaN or an infinity", q.name)));
    }
    Ok(Member::new(keep, mean, std, scale, hidden, act_dim, net))
}
