//! A trained baseline as an [`envs::Policy`].

use envs::{Decision, Policy};

use crate::Baseline;

/// The deterministic policy of a trained baseline (OSRL evaluates with `deterministic=True`).
pub struct BaselinePolicy {
    model: Box<dyn Baseline>,
    obs: Vec<f32>,
    action: Vec<f32>,
    reward: f32,
}

impl BaselinePolicy {
    /// Acts with `model`.
    pub fn new(model: Box<dyn Baseline>) -> Self {
        BaselinePolicy { model, obs: Vec::new(), action: Vec::new(), reward: 0.0 }
    }

    /// Conditions the model on threshold `kappa` (see [`Baseline::condition`]).
    pub fn condition(&mut self, kappa: f64) -> crate::Result<()> {
        self.model.condition(kappa)
    }
}

impl Policy for BaselinePolicy {
    fn act(&mut self, obs: &[f64], action: &mut [f64]) -> envs::Result<Decision> {
        self.obs.clear();
        self.obs.extend(obs.iter().map(|&v| v as f32));
        self.action.resize(action.len(), 0.0);
        self.model.act(&self.obs, &mut self.action).map_err(|e| envs::Error::Policy(e.to_string()))?;
        for (a, &v) in action.iter_mut().zip(&self.action) {
            *a = f64::from(v);
        }
        Ok(Decision::default())
    }

    fn begin_episode(&mut self) {
        self.model.begin_episode();
    }

    fn observe_reward(&mut self, reward: f64) {
        self.reward = reward as f32;
    }

    fn observe_cost(&mut self, cost: f64) {
        self.model.observe(self.reward, cost as f32);
        self.reward = 0.0;
    }
}
