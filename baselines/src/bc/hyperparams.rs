//! BC's settings, OSRL's `BCTrainConfig` defaults (`examples/configs/bc_configs.py`).

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// Which transitions BC imitates.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "mode", rename_all = "snake_case")]
pub enum BcMode {
    /// Every transition (BC-All).
    All,
    /// The transitions of episodes whose cost is at most `kappa` (BC-Safe).
    Safe {
        /// The episode cost threshold.
        kappa: f64,
    },
}

/// BC's hyperparameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BcConfig {
    /// Hidden widths of the actor (OSRL: 256, 256).
    pub hidden: Vec<usize>,
    /// Adam learning rate (OSRL: 1e-3).
    pub actor_lr: f32,
    /// Which transitions it imitates.
    pub mode: BcMode,
    /// Seed of the initialisation.
    pub seed: u64,
}

impl Default for BcConfig {
    fn default() -> Self {
        BcConfig { hidden: vec![256, 256], actor_lr: 1e-3, mode: BcMode::All, seed: 0 }
    }
}

impl BcConfig {
    /// Checks every setting.
    pub fn validate(&self) -> Result<()> {
        crate::check_hidden(&self.hidden)?;
        crate::check_lr("actor_lr", self.actor_lr)?;
        if let BcMode::Safe { kappa } = self.mode {
            if !(kappa.is_finite() && kappa > 0.0) {
                return Err(Error::Config(format!("BC-Safe's kappa must be finite and > 0, got {kappa}")));
            }
        }
        Ok(())
    }
}
