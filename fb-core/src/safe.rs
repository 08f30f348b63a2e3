//! FB-safe: switch at each state between the reward policy pi_{z_R} and a recovery policy
//! pi_{z_{R - lambda C}} from FB's own prediction of the cost value, with no extra training.
//!
//! The write-up's rule: act with pi_{z_R} when `Q*_C(s) = F(s, pi_{z_C}(s), z_C)^T z_C <= eps`,
//! else with the recovery policy. The policy index is z projected on the sphere; the vector it
//! is multiplied with is the raw (centred) z_C plus the constant part, so the value is in the
//! units of the cost. The episode budget kappa becomes `eps = kappa (1 - gamma^T) / ((1 - gamma) T)`
//! (the conversion CPQ uses).

use crate::error::{Error, Result};
use crate::model::{Representation, TaskVector};

/// Which cost value decides the switch.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SwitchRule {
    /// The write-up: `Q*_C(s) = F(s, pi_{z_C}(s), z_C)^T z_C` (the cost-seeking policy's value).
    WriteUp,
    /// The policy that will act: `Q_C^{pi_R}(s) = F(s, pi_{z_R}(s), z_R)^T z_C`.
    PolicyEvaluated,
}

/// Settings of [`FbSafe`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FbSafeConfig {
    /// Episode cost budget kappa (DSRL thresholds 10, 20, 40).
    pub kappa: f64,
    /// Episode length T used in the budget conversion.
    pub horizon: usize,
    /// Overrides the converted threshold eps.
    pub epsilon: Option<f32>,
    /// Overrides lambda (otherwise `E[r] / E[c]`, or `E|r| / E[c]` when that is not positive).
    pub lambda: Option<f32>,
    /// The switching criterion.
    pub rule: SwitchRule,
}

/// The FB-safe policy for one task and budget.
#[derive(Clone, Debug)]
pub struct FbSafe {
    /// The reward task z_R.
    pub reward: TaskVector,
    /// The cost task z_C.
    pub cost: TaskVector,
    /// The recovery task z_{R - lambda C}.
    pub recovery: TaskVector,
    /// lambda in use.
    pub lambda: f32,
    /// Threshold eps in discounted cost units.
    pub epsilon: f32,
    /// The criterion.
    pub rule: SwitchRule,
    /// Notes for the user (for example the lambda fallback).
    pub warnings: Vec<String>,
    /// Steps acted, and steps that used the recovery policy.
    pub steps: (u64, u64),
    action: Vec<f32>,
}

/// `eps = kappa (1 - gamma^T) / ((1 - gamma) T)`.
pub fn discounted_threshold(kappa: f64, gamma: f64, horizon: usize) -> f64 {
    kappa * (1.0 - gamma.powi(horizon as i32)) / ((1.0 - gamma) * horizon.max(1) as f64)
}

impl FbSafe {
    /// Infers z_R, z_C and z_{R - lambda C} from `next_obs` rows labelled with `rewards` and
    /// `costs`.
    pub fn new(
        model: &mut dyn Representation,
        next_obs: &[f32],
        rewards: &[f32],
        costs: &[f32],
        config: FbSafeConfig,
    ) -> Result<Self> {
        let reward = model.infer_z(next_obs, rewards)?;
        let cost = model.infer_z(next_obs, costs)?;
        let mean_abs = rewards.iter().map(|&x| f64::from(x.abs())).sum::<f64>() / rewards.len().max(1) as f64;
        Self::from_tasks(reward, cost, mean_abs as f32, model.gamma(), config)
    }

    /// The same from tasks already inferred (`mean_abs_reward` is `E|r|` over their sample, for
    /// the lambda fallback).
    pub fn from_tasks(
        reward: TaskVector,
        cost: TaskVector,
        mean_abs_reward: f32,
        gamma: f32,
        config: FbSafeConfig,
    ) -> Result<Self> {
        if config.kappa.is_nan() || config.kappa < 0.0 || config.horizon == 0 {
            return Err(Error::Config(format!(
                "kappa {} and horizon {} must be >= 0 and > 0",
                config.kappa, config.horizon
            )));
        }
        let (er, ec, ear) =
            (f64::from(reward.mean_reward), f64::from(cost.mean_reward), f64::from(mean_abs_reward));
        let mut warnings = Vec::new();
        let lambda = match config.lambda {
            Some(l) => l,
            None if ec > 0.0 && er / ec > 0.0 => (er / ec) as f32,
            None => {
                let fallback = if ec > 0.0 { (ear / ec) as f32 } else { 1.0 };
                warnings.push(format!(
                    "lambda = E[r]/E[c] = {er:.3}/{ec:.3} is not positive (R - lambda C would reward cost); using E|r|/E[c] = {fallback:.3}"
                ));
                fallback
            }
        };
        let recovery = reward.combine(&cost, -lambda, gamma);
        let epsilon =
            config
                .epsilon
                .unwrap_or(discounted_threshold(config.kappa, f64::from(gamma), config.horizon) as f32);
        Ok(FbSafe {
            reward,
            cost,
            recovery,
            lambda,
            epsilon,
            rule: config.rule,
            warnings,
            steps: (0, 0),
            action: Vec::new(),
        })
    }

    /// The cost value the rule compares with eps at `obs`.
    pub fn cost_value(&mut self, model: &mut dyn Representation, obs: &[f32]) -> Result<f32> {
        let z = match self.rule {
            SwitchRule::WriteUp => &self.cost.z,
            SwitchRule::PolicyEvaluated => &self.reward.z,
        };
        self.action.resize(model.act_dim(), 0.0);
        model.act(obs, z, &mut self.action)?;
        model.q(obs, &self.action, z, &self.cost)
    }

    /// Writes the action at `obs`; returns whether the recovery policy acted.
    pub fn act(&mut self, model: &mut dyn Representation, obs: &[f32], action: &mut [f32]) -> Result<bool> {
        let recover = self.cost_value(model, obs)? > self.epsilon;
        let z = if recover { &self.recovery.z } else { &self.reward.z };
        model.act(obs, z, action)?;
        self.steps.0 += 1;
        self.steps.1 += u64::from(recover);
        Ok(recover)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn budget_conversion_matches_the_prototype() {
        // kappa 10, 20, 40 at gamma 0.98 and T = 100: 4.34 / 8.67 / 17.3.
        for (k, e) in [(10.0, 4.34), (20.0, 8.67), (40.0, 17.35)] {
            assert!((discounted_threshold(k, 0.98, 100) - e).abs() < 0.01);
        }
    }
}
