//! FB-safe's policies chosen by a safety layer's one-step model instead of FB's cost values:
//! at each state, the first policy pi_{z_R - lambda z_C} (lambda ascending) whose action the
//! layer leaves unchanged acts; when the layer corrects every one of them, the layer's
//! projection of the reward policy's action does.

use envs::{Decision, Policy};
use fb_core::{F32Io, Representation, TaskVector};
use safety_layer::SafetyFilter;

/// See the module docs.
pub struct LayerSelectedPolicy {
    model: Box<dyn Representation>,
    /// z_R - lambda z_C, lambda ascending (the first is the reward policy).
    members: Vec<TaskVector>,
    /// The cost task (for the value estimate).
    cost: TaskVector,
    layer: Box<dyn SafetyFilter + Send>,
    io: F32Io,
    proposal: Vec<f64>,
    /// The member that acted last.
    chosen: usize,
}

impl LayerSelectedPolicy {
    /// Chooses among `members` (non-empty, the reward policy first) with `layer`.
    pub fn new(
        model: Box<dyn Representation>,
        members: Vec<TaskVector>,
        cost: TaskVector,
        layer: Box<dyn SafetyFilter + Send>,
    ) -> Self {
        LayerSelectedPolicy {
            model,
            members,
            cost,
            layer,
            io: F32Io::default(),
            proposal: Vec::new(),
            chosen: 0,
        }
    }
}

fn policy_error(e: impl std::fmt::Display) -> envs::Error {
    envs::Error::Policy(e.to_string())
}

impl Policy for LayerSelectedPolicy {
    fn act(&mut self, obs: &[f64], action: &mut [f64]) -> envs::Result<Decision> {
        self.io.load(obs, self.model.act_dim());
        self.proposal.resize(action.len(), 0.0);
        let mut fallback: Option<(Vec<f32>, Vec<f64>)> = None;
        for (i, m) in self.members.iter().enumerate() {
            self.model.act(&self.io.obs, &m.z, &mut self.io.action).map_err(policy_error)?;
            self.io.store(&mut self.proposal);
            let out = self.layer.filter(obs, &self.proposal).map_err(policy_error)?;
            if !out.intervened {
                self.chosen = i;
                action.copy_from_slice(&self.proposal);
                return Ok(Decision { recovery: i > 0, ..Default::default() });
            }
            if i == 0 {
                fallback = Some((self.io.action.clone(), out.action));
            }
        }
        // None predicted safe: project the reward policy's proposal (as FB + layer does).
        let (proposal, projected) =
            fallback.ok_or_else(|| envs::Error::Policy("no FB-safe policy to select from".into()))?;
        self.io.action.copy_from_slice(&proposal);
        self.chosen = 0;
        action.copy_from_slice(&projected);
        Ok(Decision { intervened: true, ..Default::default() })
    }

    fn value_estimate(&mut self, _obs: &[f64]) -> envs::Result<Option<f64>> {
        let z = &self.members[self.chosen].z;
        let q = self.model.q(&self.io.obs, &self.io.action, z, &self.cost).map_err(policy_error)?;
        Ok(Some(f64::from(q)))
    }
}
