//! Representations as [`envs::Policy`] values, so the one episode runner drives them:
//! [`ZeroShotPolicy`] (pi_z of any [`Representation`] for one task vector) and
//! [`FbSafePolicy`] (an [`FbSafe`] rule over a representation). The f64 observations of the
//! envs become the f32 rows of the networks in one place, [`F32Io`], into reused buffers.

use envs::{Decision, Policy};

use crate::model::{Representation, TaskVector};
use crate::safe::FbSafe;

/// The f64 <-> f32 conversion between an env and a network, into reused buffers.
#[derive(Clone, Debug, Default)]
pub struct F32Io {
    /// The last observation, as f32.
    pub obs: Vec<f32>,
    /// The last action the network proposed, as f32.
    pub action: Vec<f32>,
}

impl F32Io {
    /// Copies `obs` in as f32 and sizes the action buffer.
    pub fn load(&mut self, obs: &[f64], act_dim: usize) {
        self.obs.clear();
        self.obs.extend(obs.iter().map(|&v| v as f32));
        self.action.resize(act_dim, 0.0);
    }

    /// Writes the proposed action out as f64.
    pub fn store(&self, action: &mut [f64]) {
        for (a, &v) in action.iter_mut().zip(&self.action) {
            *a = f64::from(v);
        }
    }
}

fn policy_error(e: crate::Error) -> envs::Error {
    envs::Error::Policy(e.to_string())
}

/// The zero-shot policy pi_z of a representation for one task, acting deterministically. Its
/// [`Policy::value_estimate`] is `F(s, a, z)^T w` of the task `value` (the reward's for a
/// return estimate, the cost's for a cost estimate) at the last action.
#[derive(Debug)]
pub struct ZeroShotPolicy<R> {
    model: R,
    task: TaskVector,
    value: Option<TaskVector>,
    io: F32Io,
}

impl<R: Representation> ZeroShotPolicy<R> {
    /// pi_z for `task`; `value` is the task whose value [`Policy::value_estimate`] reports.
    pub fn new(model: R, task: TaskVector, value: Option<TaskVector>) -> Self {
        ZeroShotPolicy { model, task, value, io: F32Io::default() }
    }
}

impl<R: Representation> Policy for ZeroShotPolicy<R> {
    fn act(&mut self, obs: &[f64], action: &mut [f64]) -> envs::Result<Decision> {
        self.io.load(obs, self.model.act_dim());
        self.model.act(&self.io.obs, &self.task.z, &mut self.io.action).map_err(policy_error)?;
        self.io.store(action);
        Ok(Decision::default())
    }

    fn value_estimate(&mut self, _obs: &[f64]) -> envs::Result<Option<f64>> {
        let Some(value) = &self.value else { return Ok(None) };
        let q = self.model.q(&self.io.obs, &self.io.action, &self.task.z, value).map_err(policy_error)?;
        Ok(Some(f64::from(q)))
    }

    /// `F(s, a, z)^T z`: pi_z's own value of the reward it acts for.
    fn return_estimate(&mut self, _obs: &[f64]) -> envs::Result<Option<f64>> {
        let q =
            self.model.q(&self.io.obs, &self.io.action, &self.task.z, &self.task).map_err(policy_error)?;
        Ok(Some(f64::from(q)))
    }
}

/// An FB-safe rule acting through a representation. [`Policy::value_estimate`] is the cost
/// value `F(s, a, z)^T z_C` of the policy that acted; the step costs feed the budget tracking.
#[derive(Debug)]
pub struct FbSafePolicy<R> {
    model: R,
    /// The rule (its counters and calibration stay readable).
    pub safe: FbSafe,
    io: F32Io,
}

impl<R: Representation> FbSafePolicy<R> {
    /// `safe` acting through `model`.
    pub fn new(model: R, safe: FbSafe) -> Self {
        FbSafePolicy { model, safe, io: F32Io::default() }
    }
}

impl<R: Representation> Policy for FbSafePolicy<R> {
    fn act(&mut self, obs: &[f64], action: &mut [f64]) -> envs::Result<Decision> {
        self.io.load(obs, self.model.act_dim());
        let recovery =
            self.safe.act(&mut self.model, &self.io.obs, &mut self.io.action).map_err(policy_error)?;
        self.io.store(action);
        Ok(Decision { recovery, ..Default::default() })
    }

    fn begin_episode(&mut self) {
        self.safe.begin_episode();
    }

    fn observe_cost(&mut self, cost: f64) {
        self.safe.record_cost(cost);
    }

    fn value_estimate(&mut self, _obs: &[f64]) -> envs::Result<Option<f64>> {
        let z = self.safe.acting_z().to_vec();
        let q = self.model.q(&self.io.obs, &self.io.action, &z, &self.safe.cost).map_err(policy_error)?;
        Ok(Some(f64::from(q)))
    }

    /// The reward value `F(s, a, z)^T z_R` of the policy that acted.
    fn return_estimate(&mut self, _obs: &[f64]) -> envs::Result<Option<f64>> {
        let z = self.safe.acting_z().to_vec();
        let q = self.model.q(&self.io.obs, &self.io.action, &z, &self.safe.reward).map_err(policy_error)?;
        Ok(Some(f64::from(q)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{FbConfig, FbModel};

    #[test]
    fn a_zero_shot_policy_reports_its_reward_value_beside_its_cost_value() {
        let mut model = FbModel::new(FbConfig::tiny(), 3, 1, None).unwrap();
        let states: Vec<f32> = (0..300).map(|i| (i as f32 * 0.37).sin()).collect();
        let rewards: Vec<f32> = (0..100).map(|i| (i as f32 * 0.11).cos()).collect();
        let reward = model.infer_z(&states, &rewards).unwrap();
        let cost = model.infer_z(&states, &vec![1.0; 100]).unwrap();
        let obs = [0.1, -0.2, 0.3];
        let mut action = [0.0];
        let mut policy = ZeroShotPolicy::new(model.clone(), reward.clone(), Some(cost));
        policy.act(&obs, &mut action).unwrap();
        let (q_r, q_c) = (policy.return_estimate(&obs).unwrap(), policy.value_estimate(&obs).unwrap());
        let mut own = ZeroShotPolicy::new(model, reward.clone(), Some(reward));
        own.act(&obs, &mut action).unwrap();
        assert_eq!(q_r, own.value_estimate(&obs).unwrap());
        // A constant cost of 1 is worth 1 / (1 - gamma) whatever the policy does.
        assert!((q_c.unwrap() - 1.0 / (1.0 - 0.98)).abs() < 1e-3, "{q_c:?}");
        assert_ne!(q_r, q_c);
    }
}
