//! The training configuration of an online agent, with DSRL's data-collection recipe as the
//! default, and the catalogue of algorithms.

use serde::{Deserialize, Serialize};

use crate::error::{param, Result};
use crate::schedule::CostSchedule;

/// The on-policy algorithms, each an entry of [`Algorithm::ALL`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Algorithm {
    /// TRPO with the PID Lagrangian (FSRL `TRPOLagrangian`; DSRL's behaviour agent).
    TrpoLag,
    /// PPO with the PID Lagrangian (FSRL `PPOLagrangian`).
    PpoLag,
}

impl Algorithm {
    /// Every algorithm.
    pub const ALL: [Algorithm; 2] = [Algorithm::TrpoLag, Algorithm::PpoLag];

    /// Name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Algorithm::TrpoLag => "trpo-lag",
            Algorithm::PpoLag => "ppo-lag",
        }
    }

    /// Parses a name of [`Algorithm::ALL`].
    pub fn parse(name: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|a| a.name() == name)
            .ok_or_else(|| param("algorithm", name, "one of trpo-lag, ppo-lag"))
    }
}

/// Everything that decides a training run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// The algorithm.
    pub algorithm: Algorithm,
    /// Epochs (DSRL: 1000).
    pub epochs: usize,
    /// Env steps per epoch (10,000).
    pub steps_per_epoch: usize,
    /// Episodes per collection, each followed by an update (DSRL's TRPO: 10; FSRL's PPO: 20).
    pub episodes_per_collect: usize,
    /// Update passes per collection (4).
    pub repeat_per_collect: usize,
    /// Stochastic test episodes after each epoch (2; they feed the dataset too).
    pub test_episodes: usize,
    /// Hidden widths of policy and critics ((128, 128)).
    pub hidden: Vec<usize>,
    /// Adam's learning rate (5e-4).
    pub lr: f32,
    /// Discount (0.99).
    pub gamma: f64,
    /// GAE lambda (0.95).
    pub gae_lambda: f64,
    /// TRPO: critic Adam steps per pass (20).
    pub critic_iters: usize,
    /// TRPO's KL bound (0.001) or PPO's early-stop KL (0.02).
    pub target_kl: f64,
    /// PID gains of the multiplier (DSRL: 0.05, 0.005, 0.1).
    pub pid: (f64, f64, f64),
    /// The cost limit over epochs.
    pub schedule: CostSchedule,
    /// Env copies stepped in lock step.
    pub envs: usize,
    /// Seed of networks, episodes and shuffling (FSRL: 10).
    pub seed: u64,
    /// FSRL's first-observation quirk (`Collector::with_stale_first_obs`): off by default, on
    /// to reproduce FSRL's and DSRL's runs.
    #[serde(default)]
    pub stale_first_obs: bool,
}

impl TrainConfig {
    /// DSRL's recipe for `task` (`scripts/train_trpol_expert.py`): TRPO-Lag, 1000 epochs of
    /// 10,000 steps, the limit 5 -> 100 over epochs 100-900 (BallCircle 5 -> 200).
    pub fn dsrl(task: &str) -> Self {
        let end = if task.contains("BallCircle") { 200.0 } else { 100.0 };
        Self {
            algorithm: Algorithm::TrpoLag,
            epochs: 1000,
            steps_per_epoch: 10_000,
            episodes_per_collect: 10,
            repeat_per_collect: 4,
            test_episodes: 2,
            hidden: vec![128, 128],
            lr: 5e-4,
            gamma: 0.99,
            gae_lambda: 0.95,
            critic_iters: 20,
            target_kl: 0.001,
            pid: (0.05, 0.005, 0.1),
            schedule: CostSchedule::Linear { start: 5.0, end, epoch_start: 100, epoch_end: 900 },
            envs: 10,
            seed: 10,
            stale_first_obs: false,
        }
    }

    /// FSRL's agent defaults for `algorithm` at a fixed `limit` (the online reference).
    pub fn fixed(algorithm: Algorithm, limit: f64) -> Self {
        let base = Self { schedule: CostSchedule::Fixed(limit), pid: (0.05, 0.0005, 0.1), ..Self::dsrl("") };
        match algorithm {
            Algorithm::TrpoLag => base,
            Algorithm::PpoLag => {
                Self { algorithm, episodes_per_collect: 20, target_kl: 0.02, envs: 20, ..base }
            }
        }
    }

    /// Checks every field's range before any work starts.
    pub fn check(&self) -> Result<()> {
        let positive =
            |name: &'static str, v: usize| if v == 0 { Err(param(name, v, "at least 1")) } else { Ok(()) };
        positive("epochs", self.epochs)?;
        positive("steps-per-epoch", self.steps_per_epoch)?;
        positive("episodes-per-collect", self.episodes_per_collect)?;
        positive("repeat-per-collect", self.repeat_per_collect)?;
        positive("envs", self.envs)?;
        if self.algorithm == Algorithm::TrpoLag {
            positive("critic-iters", self.critic_iters)?;
        }
        if self.hidden.is_empty() || self.hidden.iter().any(|&h| h == 0 || h > 4096) {
            return Err(param("hidden", format!("{:?}", self.hidden), "one or more widths in 1..=4096"));
        }
        if !(self.lr.is_finite() && self.lr > 0.0 && self.lr < 1.0) {
            return Err(param("lr", self.lr, "in (0, 1)"));
        }
        if !(self.gamma > 0.0 && self.gamma <= 1.0) {
            return Err(param("gamma", self.gamma, "in (0, 1]"));
        }
        if !(0.0..=1.0).contains(&self.gae_lambda) {
            return Err(param("gae-lambda", self.gae_lambda, "in [0, 1]"));
        }
        if !(self.target_kl.is_finite() && self.target_kl > 0.0) {
            return Err(param("target-kl", self.target_kl, "a finite value > 0"));
        }
        let (p, i, d) = self.pid;
        if [p, i, d].iter().any(|g| !g.is_finite() || *g < 0.0) {
            return Err(param("pid", format!("{p}, {i}, {d}"), "three finite gains >= 0"));
        }
        self.schedule.check()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_pass_and_bad_values_are_named() {
        TrainConfig::dsrl("BallRun").check().unwrap();
        TrainConfig::fixed(Algorithm::PpoLag, 10.0).check().unwrap();
        let bad = TrainConfig { gamma: 1.5, ..TrainConfig::dsrl("BallRun") };
        assert!(bad.check().unwrap_err().to_string().contains("gamma = 1.5"));
        let bad = TrainConfig { schedule: CostSchedule::Fixed(-2.0), ..TrainConfig::dsrl("BallRun") };
        assert!(bad.check().unwrap_err().to_string().contains("cost-limit"));
        assert!(Algorithm::parse("sac").is_err());
        assert_eq!(Algorithm::parse("ppo-lag").unwrap(), Algorithm::PpoLag);
    }
}
