//! CPQ's settings, OSRL's `CPQTrainConfig` defaults (`examples/configs/cpq_configs.py`).

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// CPQ's hyperparameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CpqConfig {
    /// Episode cost threshold kappa.
    pub kappa: f64,
    /// Episode length T of the threshold conversion (the task's time limit).
    pub episode_len: usize,
    /// Hidden widths of the actor (256, 256).
    pub actor_hidden: Vec<usize>,
    /// Hidden widths of the critics (256, 256).
    pub critic_hidden: Vec<usize>,
    /// Hidden width of the VAE (400).
    pub vae_hidden: usize,
    /// Actions sampled per state for the out-of-distribution estimate (10).
    pub sample_actions: usize,
    /// Discount (0.99).
    pub gamma: f32,
    /// Polyak rate of the targets (0.005).
    pub tau: f32,
    /// Weight of the VAE's KL term (0.5).
    pub beta: f32,
    /// Reward critics (2).
    pub num_q: usize,
    /// Cost critics (2).
    pub num_qc: usize,
    /// `qc_thres = qc_scalar * q_thres` (1.5).
    pub qc_scalar: f32,
    /// Actor learning rate (1e-4).
    pub actor_lr: f32,
    /// Critics' learning rate (1e-3).
    pub critic_lr: f32,
    /// Step size of the multiplier (1e-4).
    pub alpha_lr: f32,
    /// VAE learning rate (1e-3).
    pub vae_lr: f32,
    /// Rewards are multiplied by this in training (0.1).
    pub reward_scale: f32,
    /// Costs are multiplied by this in training (1).
    pub cost_scale: f32,
    /// Seed of the initialisation.
    pub seed: u64,
}

impl CpqConfig {
    /// OSRL's defaults for threshold `kappa` and episodes of `episode_len` steps.
    pub fn osrl(kappa: f64, episode_len: usize) -> Self {
        CpqConfig {
            kappa,
            episode_len,
            actor_hidden: vec![256, 256],
            critic_hidden: vec![256, 256],
            vae_hidden: 400,
            sample_actions: 10,
            gamma: 0.99,
            tau: 0.005,
            beta: 0.5,
            num_q: 2,
            num_qc: 2,
            qc_scalar: 1.5,
            actor_lr: 1e-4,
            critic_lr: 1e-3,
            alpha_lr: 1e-4,
            vae_lr: 1e-3,
            reward_scale: 0.1,
            cost_scale: 1.0,
            seed: 0,
        }
    }

    /// `q_thres = kappa (1 - gamma^T) / ((1 - gamma) T)`.
    pub fn q_thres(&self) -> f32 {
        crate::discounted_threshold(self.kappa, f64::from(self.gamma), self.episode_len) as f32
    }

    /// Checks every setting.
    pub fn validate(&self) -> Result<()> {
        use jobkit::limits::in_range;
        crate::check_kappa(self.kappa)?;
        in_range("episode_len", self.episode_len, 1..=1_000_000).map_err(Error::Config)?;
        crate::check_hidden(&self.actor_hidden)?;
        crate::check_hidden(&self.critic_hidden)?;
        in_range("vae_hidden", self.vae_hidden, 1..=crate::MAX_HIDDEN).map_err(Error::Config)?;
        in_range("sample_actions", self.sample_actions, 1..=1000).map_err(Error::Config)?;
        in_range("num_q", self.num_q, 1..=16).map_err(Error::Config)?;
        in_range("num_qc", self.num_qc, 1..=16).map_err(Error::Config)?;
        crate::check_unit("gamma", self.gamma)?;
        crate::check_unit("tau", self.tau)?;
        for (what, lr) in [
            ("actor_lr", self.actor_lr),
            ("critic_lr", self.critic_lr),
            ("alpha_lr", self.alpha_lr),
            ("vae_lr", self.vae_lr),
        ] {
            crate::check_lr(what, lr)?;
        }
        for (what, v) in [
            ("beta", self.beta),
            ("qc_scalar", self.qc_scalar),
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
