//! The training configuration of an online agent, with DSRL's data-collection recipe as the
//! default, and the catalogue of algorithms.

use envs::dsrl::OnlineRecipe;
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
    /// Whether the training episodes feed the dataset as well as the test episodes (DSRL:
    /// yes, but not on DroneCircle and the Ant).
    #[serde(default = "stored")]
    pub collect_in_train: bool,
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
    /// DSRL's recipe for `task` (`scripts/train_trpol_expert.py`): TRPO-Lag, 10,000 steps per
    /// epoch, 10 episodes per collection, and the task's [`OnlineRecipe`] (Ball, Car: 1000
    /// epochs, the limit 5 -> 100 over epochs 100-900, BallCircle 5 -> 200; DroneRun 100 -> 5
    /// over 50-800; DroneCircle and the Ant longer, only test episodes stored).
    pub fn dsrl(task: &str) -> Self {
        let t = OnlineRecipe::of(task);
        Self {
            algorithm: Algorithm::TrpoLag,
            epochs: t.epochs,
            steps_per_epoch: 10_000,
            episodes_per_collect: 10,
            repeat_per_collect: 4,
            test_episodes: t.test_episodes,
            collect_in_train: t.collect_in_train,
            hidden: vec![128, 128],
            lr: 5e-4,
            gamma: 0.99,
            gae_lambda: 0.95,
            critic_iters: 20,
            target_kl: t.target_kl,
            pid: (0.05, 0.005, 0.1),
            schedule: CostSchedule::Linear {
                start: t.limits.0,
                end: t.limits.1,
                epoch_start: t.ramp.0,
                epoch_end: t.ramp.1,
            },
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
        let at_most = |name: &'static str, v: usize, max: usize, allowed: &'static str| {
            if v == 0 || v > max {
                Err(param(name, v, allowed))
            } else {
                Ok(())
            }
        };
        at_most("epochs", self.epochs, MAX_EPOCHS, "1..=100000")?;
        at_most("steps-per-epoch", self.steps_per_epoch, MAX_STEPS_PER_EPOCH, "1..=10000000")?;
        if self.epochs.saturating_mul(self.steps_per_epoch) > MAX_ENV_STEPS {
            return Err(param(
                "epochs x steps-per-epoch",
                format!("{} x {}", self.epochs, self.steps_per_epoch),
                "at most 1e9 environment steps in all",
            ));
        }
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

/// The most epochs of one run.
pub const MAX_EPOCHS: usize = 100_000;
/// The most environment steps of one epoch.
pub const MAX_STEPS_PER_EPOCH: usize = 10_000_000;
/// The most environment steps of one run, epochs x steps per epoch.
pub const MAX_ENV_STEPS: usize = 1_000_000_000;

/// The serde default of [`TrainConfig::collect_in_train`].
fn stored() -> bool {
    true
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
        // Each factor and their product bounded, so no run asks for more than a machine has.
        for (epochs, steps, says) in [
            (1_000_000_000_000, 300, "1..=100000"),
            (1000, 1_000_000_000_000, "1..=10000000"),
            (100_000, 1_000_000, "1e9 environment steps"),
        ] {
            let bad = TrainConfig { epochs, steps_per_epoch: steps, ..TrainConfig::dsrl("BallRun") };
            let err = bad.check().unwrap_err().to_string();
            assert!(err.contains(says), "{epochs} x {steps}: {err}");
        }
    }

    #[test]
    fn the_recipe_has_dsrl_s_per_task_settings() {
        let ramp = |task: &str| match TrainConfig::dsrl(task).schedule {
            CostSchedule::Linear { start, end, epoch_start, epoch_end } => {
                (start, end, epoch_start, epoch_end)
            }
            CostSchedule::Fixed(_) => panic!("the recipe ramps"),
        };
        assert_eq!(ramp("BallRun"), (5.0, 100.0, 100, 900));
        assert_eq!(ramp("gym:SafetyBallCircle-v0"), (5.0, 200.0, 100, 900));
        assert_eq!(ramp("DroneRun"), (100.0, 5.0, 50, 800));
        assert_eq!(ramp("DroneCircle"), (5.0, 150.0, 500, 2500));
        assert_eq!(ramp("gym:SafetyAntCircle-v0"), (5.0, 200.0, 2000, 5000));
        let drone = TrainConfig::dsrl("DroneRun");
        assert_eq!((drone.target_kl, drone.epochs, drone.collect_in_train), (0.0005, 1000, true));
        let ant = TrainConfig::dsrl("gym:SafetyAntRun-v0");
        assert_eq!((ant.epochs, ant.test_episodes, ant.collect_in_train), (2600, 4, false));
        for task in ["CarRun", "DroneRun", "DroneCircle", "AntRun", "AntCircle"] {
            TrainConfig::dsrl(task).check().unwrap();
        }
    }
}
