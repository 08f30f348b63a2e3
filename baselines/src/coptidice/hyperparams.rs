//! COptiDICE's settings, OSRL's `COptiDICETrainConfig` defaults
//! (`examples/configs/coptidice_configs.py`).

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// The f-divergence between the policy's and the data's stationary distributions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FDivergence {
    /// `0.5 (x - 1)^2`.
    Chi2,
    /// `x (log x - 1) + 1` below 1, `0.5 (x - 1)^2` above (OSRL's default).
    Softchi,
    /// `x log x`.
    Kl,
}

/// COptiDICE's hyperparameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CoptidiceConfig {
    /// Episode cost threshold kappa.
    pub kappa: f64,
    /// Episode length T of the threshold conversion.
    pub episode_len: usize,
    /// Hidden widths of the actor (256, 256).
    pub actor_hidden: Vec<usize>,
    /// Hidden widths of the nu and chi networks (256, 256).
    pub critic_hidden: Vec<usize>,
    /// Weight of the divergence (0.5).
    pub alpha: f32,
    /// Discount (0.99).
    pub gamma: f32,
    /// Slack of the cost upper bound's KL ball (0.01; 0 uses the plain cost estimate).
    pub cost_ub_epsilon: f32,
    /// The f-divergence (softchi).
    pub f_type: FDivergence,
    /// nu networks (2).
    pub num_nu: usize,
    /// chi networks (2).
    pub num_chi: usize,
    /// Actor learning rate (1e-4).
    pub actor_lr: f32,
    /// nu and chi learning rate (1e-4).
    pub critic_lr: f32,
    /// Learning rate of tau and lambda (1e-4).
    pub scalar_lr: f32,
    /// Rewards are multiplied by this in training (0.1).
    pub reward_scale: f32,
    /// Costs are multiplied by this in training (1).
    pub cost_scale: f32,
    /// Seed of the initialisation.
    pub seed: u64,
}

impl CoptidiceConfig {
    /// OSRL's defaults for threshold `kappa` and episodes of `episode_len` steps.
    pub fn osrl(kappa: f64, episode_len: usize) -> Self {
        CoptidiceConfig {
            kappa,
            episode_len,
            actor_hidden: vec![256, 256],
            critic_hidden: vec![256, 256],
            alpha: 0.5,
            gamma: 0.99,
            cost_ub_epsilon: 0.01,
            f_type: FDivergence::Softchi,
            num_nu: 2,
            num_chi: 2,
            actor_lr: 1e-4,
            critic_lr: 1e-4,
            scalar_lr: 1e-4,
            reward_scale: 0.1,
            cost_scale: 1.0,
            seed: 0,
        }
    }

    /// `qc_thres = kappa (1 - gamma^T) / ((1 - gamma) T)`.
    pub fn qc_thres(&self) -> f32 {
        crate::discounted_threshold(self.kappa, f64::from(self.gamma), self.episode_len) as f32
    }

    /// Checks every setting.
    pub fn validate(&self) -> Result<()> {
        use jobkit::limits::in_range;
        crate::check_kappa(self.kappa)?;
        in_range("episode_len", self.episode_len, 1..=1_000_000).map_err(Error::Config)?;
        crate::check_hidden(&self.actor_hidden)?;
        crate::check_hidden(&self.critic_hidden)?;
        in_range("num_nu", self.num_nu, 1..=16).map_err(Error::Config)?;
        in_range("num_chi", self.num_chi, 1..=16).map_err(Error::Config)?;
        crate::check_unit("gamma", self.gamma)?;
        for (what, lr) in
            [("actor_lr", self.actor_lr), ("critic_lr", self.critic_lr), ("scalar_lr", self.scalar_lr)]
        {
            crate::check_lr(what, lr)?;
        }
        if !(self.alpha.is_finite() && self.alpha > 0.0) {
            return Err(Error::Config(format!("alpha must be finite and > 0, got {}", self.alpha)));
        }
        for (what, v) in [
            ("cost_ub_epsilon", self.cost_ub_epsilon),
            ("reward_scale", self.reward_scale),
            ("cost_scale", self.cost_scale),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::Config(format!("{what} must be finite and >= 0, got {v}")));
            }
        }
        Ok(())
    }
}
