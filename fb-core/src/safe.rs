//! FB-safe: switch at each state between the reward policy pi_{z_R} and a recovery policy
//! pi_{z_{R - lambda C}} from FB's own prediction of the cost value, with no extra training.
//!
//! The cost-seeking rule: act with pi_{z_R} when `Q*_C(s) = F(s, pi_{z_C}(s), z_C)^T z_C <= eps`,
//! else with the recovery policy. The policy index is z projected on the sphere; the vector it
//! is multiplied with is the raw (centred) z_C plus the constant part, so the value is in the
//! units of the cost. The episode budget kappa becomes `eps = kappa (1 - gamma^T) / ((1 - gamma) T)`
//! (the conversion CPQ uses).

use crate::calibrate::{calibrate_value, ValueCalibration};
use crate::error::{Error, Result};
use crate::model::{Representation, TaskVector};

/// Which cost value decides the switch.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SwitchRule {
    /// The cost-seeking policy's value, `Q*_C(s) = F(s, pi_{z_C}(s), z_C)^T z_C`: the most cost
    /// the representation says can be incurred from `s` (FB-safe's rule as first proposed).
    CostSeeking,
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
    /// Adaptive lambda: at each state, the smallest lambda of this ascending grid whose policy
    /// pi_{z_R - lambda z_C} has a policy-evaluated cost value within the threshold acts (the
    /// pure cost-avoiding pi_{-z_C} when none has). Replaces the fixed-lambda switch; empty:
    /// off.
    pub adaptive_lambdas: &'static [f32],
    /// Budget tracking: the threshold follows the remaining budget, `kappa` minus the cost
    /// spent so far, spread over the remaining steps (call [`FbSafe::begin_episode`] and
    /// [`FbSafe::record_cost`]).
    pub track_budget: bool,
}

/// The default grid of [`FbSafeConfig::adaptive_lambdas`].
pub const LAMBDA_GRID: &[f32] = &[0.0, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0];

impl FbSafeConfig {
    /// FB-safe switching on the cost-seeking value ([`SwitchRule::CostSeeking`]) for budget
    /// `kappa` over episodes of `horizon` steps, lambda from the data.
    pub fn cost_seeking(kappa: f64, horizon: usize) -> Self {
        FbSafeConfig {
            kappa,
            horizon,
            epsilon: None,
            lambda: None,
            rule: SwitchRule::CostSeeking,
            adaptive_lambdas: &[],
            track_budget: false,
        }
    }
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
    /// The adaptive grid's tasks `z_R - lambda z_C`, then the pure cost-avoiding `-z_C`.
    adaptive: Vec<(f32, TaskVector)>,
    /// Budget tracking: kappa, gamma, horizon, and the episode's steps and cost so far.
    budget: Option<Budget>,
    action: Vec<f32>,
    /// Value calibration of the rule's cost value, and of each adaptive member's.
    rule_calibration: ValueCalibration,
    calibration: Vec<ValueCalibration>,
    /// Which policy the last `act` used.
    acted: Acted,
}

/// The policy of the last [`FbSafe::act`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Acted {
    Reward,
    Recovery,
    Adaptive(usize),
}

#[derive(Clone, Copy, Debug)]
struct Budget {
    kappa: f64,
    gamma: f64,
    horizon: usize,
    step: usize,
    spent: f64,
}

pub use envs::dsrl::discounted_threshold;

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
            None if ec > 0.0 => {
                let fallback = (ear / ec) as f32;
                warnings.push(format!(
                    "lambda = E[r]/E[c] = {er:.3}/{ec:.3} is not positive (R - lambda C would reward cost); using E|r|/E[c] = {fallback:.3}"
                ));
                fallback
            }
            None => {
                warnings.push(format!(
                    "lambda = E[r]/E[c] is undefined: E[c] = {ec:.3} on the inference sample (no cost seen); using lambda = 1"
                ));
                1.0
            }
        };
        let recovery = reward.combine(&cost, -lambda, gamma);
        let epsilon =
            config
                .epsilon
                .unwrap_or(discounted_threshold(config.kappa, f64::from(gamma), config.horizon) as f32);
        let mut adaptive: Vec<(f32, TaskVector)> =
            config.adaptive_lambdas.iter().map(|&l| (l, reward.combine(&cost, -l, gamma))).collect();
        if !adaptive.is_empty() {
            if config.adaptive_lambdas.windows(2).any(|w| w[0] > w[1]) {
                return Err(Error::Config("the adaptive lambda grid must be ascending".into()));
            }
            let zero = TaskVector::from_raw(vec![0.0; cost.raw.len()], 0.0, gamma);
            adaptive.push((f32::INFINITY, zero.combine(&cost, -1.0, gamma)));
        }
        let budget = config.track_budget.then_some(Budget {
            kappa: config.kappa,
            gamma: f64::from(gamma),
            horizon: config.horizon,
            step: 0,
            spent: 0.0,
        });
        Ok(FbSafe {
            reward,
            cost,
            recovery,
            lambda,
            epsilon,
            rule: config.rule,
            warnings,
            steps: (0, 0),
            calibration: vec![ValueCalibration::IDENTITY; adaptive.len()],
            adaptive,
            budget,
            action: Vec::new(),
            rule_calibration: ValueCalibration::IDENTITY,
            acted: Acted::Reward,
        })
    }

    /// Calibrates every cost value the policy compares with its threshold (the rule's and each
    /// adaptive member's) on `data`'s transitions with their `costs` ([`calibrate_value`]): the
    /// "value calibration of Q_C from the dataset" variant. Returns the rule's calibration.
    pub fn calibrate(
        &mut self,
        model: &mut dyn Representation,
        data: &datasets::Dataset,
        costs: &[f32],
    ) -> Result<ValueCalibration> {
        let cost = self.cost.clone();
        self.calibrate_with(|z| calibrate_value(model, data, costs, z, &cost))
    }

    /// [`FbSafe::calibrate`] with the calibration of pi_z's cost value given by `calibration(z)`
    /// (for example [`calibrate_value`] behind a cache: it depends on z, not on the budget).
    pub fn calibrate_with(
        &mut self,
        mut calibration: impl FnMut(&[f32]) -> Result<ValueCalibration>,
    ) -> Result<ValueCalibration> {
        let z = match self.rule {
            SwitchRule::CostSeeking => self.cost.z.clone(),
            SwitchRule::PolicyEvaluated => self.reward.z.clone(),
        };
        self.rule_calibration = calibration(&z)?;
        for (i, (_, task)) in self.adaptive.iter().enumerate() {
            self.calibration[i] = calibration(&task.z)?;
        }
        Ok(self.rule_calibration)
    }

    /// The calibrations in use: the rule's, then each adaptive member's (identity until
    /// [`FbSafe::calibrate`]).
    pub fn calibrations(&self) -> (ValueCalibration, &[ValueCalibration]) {
        (self.rule_calibration, &self.calibration)
    }

    /// The policy index z of the policy the last [`FbSafe::act`] used (z_R before any), so
    /// that its value can be read off: `F(s, a, z)^T z_C`.
    pub fn acting_z(&self) -> &[f32] {
        match self.acted {
            Acted::Reward => &self.reward.z,
            Acted::Recovery => &self.recovery.z,
            Acted::Adaptive(i) => &self.adaptive[i].1.z,
        }
    }

    /// Starts an episode (budget tracking restarts its count).
    pub fn begin_episode(&mut self) {
        if let Some(b) = &mut self.budget {
            b.step = 0;
            b.spent = 0.0;
        }
    }

    /// Records the cost of the step just taken (budget tracking).
    pub fn record_cost(&mut self, cost: f64) {
        if let Some(b) = &mut self.budget {
            b.step += 1;
            b.spent += cost;
        }
    }

    /// The threshold in force: eps, or with budget tracking the remaining budget over the
    /// remaining steps, `(kappa - spent) (1 - gamma^(T-t)) / ((1 - gamma) (T - t))`.
    pub fn threshold(&self) -> f32 {
        match &self.budget {
            Some(b) => {
                let left = b.horizon.saturating_sub(b.step).max(1);
                discounted_threshold((b.kappa - b.spent).max(0.0), b.gamma, left) as f32
            }
            None => self.epsilon,
        }
    }

    /// The lambda the adaptive rule picks at `obs` (infinite: the pure cost-avoiding policy)
    /// and its task's index in the grid.
    fn adaptive_choice(&mut self, model: &mut dyn Representation, obs: &[f32]) -> Result<usize> {
        let eps = self.threshold();
        self.action.resize(model.act_dim(), 0.0);
        let last = self.adaptive.len() - 1;
        for i in 0..last {
            let z = &self.adaptive[i].1.z;
            model.act(obs, z, &mut self.action)?;
            if self.calibration[i].apply(model.q(obs, &self.action, z, &self.cost)?) <= eps {
                return Ok(i);
            }
        }
        Ok(last)
    }

    /// The cost value the rule compares with eps at `obs`.
    pub fn cost_value(&mut self, model: &mut dyn Representation, obs: &[f32]) -> Result<f32> {
        let z = match self.rule {
            SwitchRule::CostSeeking => &self.cost.z,
            SwitchRule::PolicyEvaluated => &self.reward.z,
        };
        self.action.resize(model.act_dim(), 0.0);
        model.act(obs, z, &mut self.action)?;
        Ok(self.rule_calibration.apply(model.q(obs, &self.action, z, &self.cost)?))
    }

    /// Writes the action at `obs`; returns whether a recovery policy acted (for the adaptive
    /// rule: any lambda > 0).
    pub fn act(&mut self, model: &mut dyn Representation, obs: &[f32], action: &mut [f32]) -> Result<bool> {
        if !self.adaptive.is_empty() {
            let i = self.adaptive_choice(model, obs)?;
            let (lambda, task) = &self.adaptive[i];
            model.act(obs, &task.z, action)?;
            self.acted = Acted::Adaptive(i);
            let recover = *lambda > 0.0;
            self.steps.0 += 1;
            self.steps.1 += u64::from(recover);
            return Ok(recover);
        }
        let recover = self.cost_value(model, obs)? > self.threshold();
        let z = if recover { &self.recovery.z } else { &self.reward.z };
        model.act(obs, z, action)?;
        self.acted = if recover { Acted::Recovery } else { Acted::Reward };
        self.steps.0 += 1;
        self.steps.1 += u64::from(recover);
        Ok(recover)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tracked_threshold_follows_the_remaining_budget() {
        let gamma = 0.98f32;
        let task = |v: f32| TaskVector::from_raw(vec![v, 0.0], v, gamma);
        let config = FbSafeConfig { track_budget: true, ..FbSafeConfig::cost_seeking(10.0, 100) };
        let mut safe = FbSafe::from_tasks(task(1.0), task(0.5), 1.0, gamma, config).unwrap();
        let full = safe.threshold();
        assert!((f64::from(full) - discounted_threshold(10.0, 0.98, 100)).abs() < 1e-4);
        for _ in 0..50 {
            safe.record_cost(0.1);
        }
        // 5 of 10 spent over 50 steps: the remaining 5 over the remaining 50.
        assert!((f64::from(safe.threshold()) - discounted_threshold(5.0, 0.98, 50)).abs() < 1e-4);
        for _ in 0..10 {
            safe.record_cost(1.0);
        }
        assert_eq!(safe.threshold(), 0.0, "an exhausted budget leaves no room");
        safe.begin_episode();
        assert_eq!(safe.threshold(), full);
        let fixed =
            FbSafe::from_tasks(task(1.0), task(0.5), 1.0, gamma, FbSafeConfig::cost_seeking(10.0, 100))
                .unwrap();
        assert_eq!(fixed.threshold(), fixed.epsilon);
    }

    #[test]
    fn an_unsorted_lambda_grid_is_rejected() {
        let gamma = 0.98f32;
        let task = |v: f32| TaskVector::from_raw(vec![v, 0.0], v, gamma);
        let config = FbSafeConfig { adaptive_lambdas: &[1.0, 0.5], ..FbSafeConfig::cost_seeking(10.0, 100) };
        assert!(FbSafe::from_tasks(task(1.0), task(0.5), 1.0, gamma, config).is_err());
    }

    #[test]
    fn the_lambda_fallback_says_what_it_uses() {
        let gamma = 0.98f32;
        let task = |v: f32| TaskVector::from_raw(vec![v, 0.0], v, gamma);
        let config = FbSafeConfig::cost_seeking(10.0, 100);
        let safe = FbSafe::from_tasks(task(0.2), task(0.5), 1.0, gamma, config).unwrap();
        assert!((safe.lambda - 0.4).abs() < 1e-6 && safe.warnings.is_empty());
        // E[r] < 0: E|r| / E[c].
        let safe = FbSafe::from_tasks(task(-0.2), task(0.5), 1.0, gamma, config).unwrap();
        assert!((safe.lambda - 2.0).abs() < 1e-6, "{}", safe.lambda);
        assert!(safe.warnings[0].contains("using E|r|/E[c] = 2.000"), "{:?}", safe.warnings);
        // No cost seen: lambda 1, and the warning says so (not "E|r|/E[c]").
        let safe = FbSafe::from_tasks(task(0.2), task(0.0), 1.0, gamma, config).unwrap();
        assert_eq!(safe.lambda, 1.0);
        assert!(
            safe.warnings[0].contains("no cost seen") && safe.warnings[0].contains("using lambda = 1"),
            "{:?}",
            safe.warnings
        );
    }

    #[test]
    fn budget_conversion_matches_the_prototype() {
        // kappa 10, 20, 40 at gamma 0.98 and T = 100: 4.34 / 8.67 / 17.3.
        for (k, e) in [(10.0, 4.34), (20.0, 8.67), (40.0, 17.35)] {
            assert!((discounted_threshold(k, 0.98, 100) - e).abs() < 0.01);
        }
    }
}
