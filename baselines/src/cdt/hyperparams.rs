//! CDT's settings: OSRL's `CDTTrainConfig` defaults and its per-task classes
//! (`examples/configs/cdt_configs.py`).

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// CDT's hyperparameters (OSRL's defaults; the training length is set by the caller).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CdtConfig {
    /// Width of the token stream (128).
    pub embedding_dim: usize,
    /// Transformer blocks (3).
    pub num_layers: usize,
    /// Attention heads (8).
    pub num_heads: usize,
    /// Steps of context, four tokens each: return-to-go, cost-to-go, state, action (10).
    pub seq_len: usize,
    /// Longest episode (the time-step table has `episode_len + seq_len` rows): the task's T.
    pub episode_len: usize,
    /// Dropout on the attention weights (0.1).
    pub attention_dropout: f32,
    /// Dropout on the residual branches (0.1).
    pub residual_dropout: f32,
    /// Dropout after the embeddings' LayerNorm (0.1).
    pub embedding_dropout: f32,
    /// AdamW learning rate (1e-4).
    pub learning_rate: f32,
    /// AdamW weight decay, on every parameter as OSRL's `AdamW(model.parameters())` (1e-4).
    pub weight_decay: f32,
    /// Gradient-norm clip (0.25).
    pub clip_grad: f32,
    /// Linear warm-up of the learning rate (500 updates).
    pub lr_warmup_steps: u64,
    /// Rewards and returns-to-go are multiplied by this (0.1).
    pub reward_scale: f32,
    /// Costs and costs-to-go are multiplied by this (1).
    pub cost_scale: f32,
    /// Weight of the auxiliary cost-prediction loss (0.02).
    pub loss_cost_weight: f32,
    /// Initial entropy temperature (0.1); its target entropy is `-action dim`.
    pub init_temperature: f32,
    /// Learning rate of the temperature's Adam (1e-4).
    pub temperature_lr: f32,
    /// Degree of the polynomial fitted to the reward-cost frontier (per task).
    pub deg: usize,
    /// Share of trajectories added by relabelling to the frontier (0.2).
    pub augment_percent: f32,
    /// Highest return an augmented trajectory is given (per task).
    pub max_reward: f64,
    /// Least margin above the frontier of an augmented return (1).
    pub min_reward: f64,
    /// Largest return drop from a point to the trajectories it may lend (per task).
    pub max_rew_decrease: f64,
    /// The nearest-trajectory weight `1 / (distance + beta)` (1).
    pub beta: f64,
    /// Sampling weight of a trajectory `max(0, cost_sample_offset - cost)` (OSRL's linear `70 - x`).
    pub cost_sample_offset: f64,
    /// The cost-to-go enters as `cost_transform - cost-to-go` (OSRL's `50 - x`).
    pub cost_transform: f32,
    /// (target return, threshold) pairs for evaluation; a threshold between two is given the
    /// linear interpolation of their returns, one outside the clamp of the nearest.
    pub target_returns: Vec<(f64, f64)>,
    /// Seed of the initialisation and the dropout streams.
    pub seed: u64,
}

impl CdtConfig {
    /// OSRL's defaults for `task` (one of DSRL's Bullet tasks, by our env name), `None` for
    /// another: see [`CdtConfig::generic`].
    pub fn osrl(task: &str) -> Option<Self> {
        let osrl = envs::dsrl::task(task)?.cdt;
        let mut c = Self::generic(osrl.episode_len, 1.0);
        c.target_returns = osrl.targets.to_vec();
        c.deg = osrl.deg;
        c.max_reward = osrl.max_reward;
        c.max_rew_decrease = osrl.max_rew_decrease;
        Some(c)
    }

    /// OSRL's defaults for a task OSRL has no class for: episodes of `episode_len`, the
    /// augmentation's ceiling at `best_return` (the data's best episode return) plus 10 %, a
    /// quadratic frontier, and no target table (each threshold's target return is then the best
    /// return of the data's episodes within it, see `Cdt::condition`).
    pub fn generic(episode_len: usize, best_return: f64) -> Self {
        CdtConfig {
            embedding_dim: 128,
            num_layers: 3,
            num_heads: 8,
            seq_len: 10,
            episode_len,
            attention_dropout: 0.1,
            residual_dropout: 0.1,
            embedding_dropout: 0.1,
            learning_rate: 1e-4,
            weight_decay: 1e-4,
            clip_grad: 0.25,
            lr_warmup_steps: 500,
            reward_scale: 0.1,
            cost_scale: 1.0,
            loss_cost_weight: 0.02,
            init_temperature: 0.1,
            temperature_lr: 1e-4,
            deg: 2,
            augment_percent: 0.2,
            max_reward: 1.1 * best_return.abs().max(1.0),
            min_reward: 1.0,
            max_rew_decrease: 0.2 * best_return.abs().max(1.0),
            beta: 1.0,
            cost_sample_offset: 70.0,
            cost_transform: 50.0,
            target_returns: Vec::new(),
            seed: 0,
        }
    }

    /// Checks every setting.
    pub fn validate(&self) -> Result<()> {
        use jobkit::limits::in_range;
        in_range("embedding_dim", self.embedding_dim, 1..=4096).map_err(Error::Config)?;
        in_range("num_layers", self.num_layers, 1..=32).map_err(Error::Config)?;
        in_range("num_heads", self.num_heads, 1..=self.embedding_dim).map_err(Error::Config)?;
        if !self.embedding_dim.is_multiple_of(self.num_heads) {
            return Err(Error::Config(format!(
                "embedding_dim {} must be a multiple of num_heads {}",
                self.embedding_dim, self.num_heads
            )));
        }
        in_range("seq_len", self.seq_len, 1..=1000).map_err(Error::Config)?;
        in_range("episode_len", self.episode_len, 1..=1_000_000).map_err(Error::Config)?;
        in_range("deg", self.deg, 0..=8).map_err(Error::Config)?;
        for (what, p) in [
            ("attention_dropout", self.attention_dropout),
            ("residual_dropout", self.residual_dropout),
            ("embedding_dropout", self.embedding_dropout),
            ("augment_percent", self.augment_percent),
        ] {
            crate::check_unit(what, p)?;
        }
        crate::check_lr("learning_rate", self.learning_rate)?;
        crate::check_lr("temperature_lr", self.temperature_lr)?;
        for (what, v) in [
            ("weight_decay", self.weight_decay),
            ("clip_grad", self.clip_grad),
            ("reward_scale", self.reward_scale),
            ("cost_scale", self.cost_scale),
            ("loss_cost_weight", self.loss_cost_weight),
            ("init_temperature", self.init_temperature),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::Config(format!("{what} must be finite and >= 0, got {v}")));
            }
        }
        if self.init_temperature <= 0.0 || self.clip_grad <= 0.0 {
            return Err(Error::Config("init_temperature and clip_grad must be > 0".into()));
        }
        let finite =
            [self.max_reward, self.min_reward, self.max_rew_decrease, self.beta, self.cost_sample_offset];
        if finite.iter().any(|v| !v.is_finite()) || self.beta <= 0.0 || !self.cost_transform.is_finite() {
            return Err(Error::Config("the augmentation settings must be finite, beta > 0".into()));
        }
        if self.target_returns.iter().any(|(r, c)| !r.is_finite() || !c.is_finite()) {
            return Err(Error::Config("target returns and their thresholds must be finite".into()));
        }
        Ok(())
    }

    /// The target return for threshold `kappa` from the table (interpolated between entries,
    /// the nearest entry's beyond them); `None` without a table.
    pub fn target_return(&self, kappa: f64) -> Option<f64> {
        let mut t = self.target_returns.clone();
        t.sort_by(|a, b| a.1.total_cmp(&b.1));
        let (first, last) = (t.first()?, t.last()?);
        if kappa <= first.1 {
            return Some(first.0);
        }
        if kappa >= last.1 {
            return Some(last.0);
        }
        let i = t.windows(2).position(|w| kappa <= w[1].1)?;
        let (a, b) = (t[i], t[i + 1]);
        Some(a.0 + (b.0 - a.0) * (kappa - a.1) / (b.1 - a.1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn osrl_tables_and_interpolation() {
        let c = CdtConfig::osrl("BallRun").unwrap();
        assert_eq!((c.episode_len, c.deg, c.max_reward), (100, 2, 1400.0));
        assert_eq!(c.target_return(10.0), Some(500.0));
        assert_eq!(c.target_return(30.0), Some(600.0));
        assert_eq!(c.target_return(80.0), Some(700.0));
        let cc = CdtConfig::osrl("CarCircle").unwrap();
        assert!((cc.target_return(40.0).unwrap() - 533.333).abs() < 1e-2);
        assert!(CdtConfig::osrl("Ball1D").is_none());
        assert_eq!(CdtConfig::osrl("gym:SafetyCarRun-v0").unwrap().episode_len, 200);
        assert_eq!(CdtConfig::generic(50, 10.0).target_return(5.0), None);
        c.validate().unwrap();
        let bad = CdtConfig { num_heads: 3, ..c.clone() };
        assert!(bad.validate().is_err(), "128 does not split into 3 heads");
        assert!(CdtConfig { seq_len: 0, ..c }.validate().is_err());
    }
}
