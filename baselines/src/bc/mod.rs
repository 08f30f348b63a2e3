//! Behaviour cloning (OSRL's `osrl/algorithms/bc.py`): a deterministic tanh actor fitted by
//! mean squared error to the dataset's actions: all of them (BC-All) or those of the episodes
//! whose cost is within the threshold (BC-Safe, OSRL's `bc_mode = "safe"`).

mod hyperparams;

pub use hyperparams::{BcConfig, BcMode};

use nn::optim::Adam;
use nn::Module;

use crate::data::{Batch, OfflineData};
use crate::error::Result;
use crate::nets::DeterministicActor;
use crate::noise::Noise;
use crate::{Baseline, Stats};

/// A BC model and its optimiser.
#[derive(Debug)]
pub struct Bc {
    /// The settings.
    pub config: BcConfig,
    /// The actor.
    pub actor: DeterministicActor,
    opt: Adam,
    grad: Vec<f32>,
}

impl Bc {
    /// A new model for observations of `obs` and actions of `act`.
    pub fn new(config: BcConfig, obs: usize, act: usize) -> Result<Self> {
        config.validate()?;
        crate::check_dims(obs, act)?;
        let actor = DeterministicActor::new(obs, act, &config.hidden, config.seed);
        let opt = Adam::new(config.actor_lr);
        Ok(Bc { config, actor, opt, grad: Vec::new() })
    }

    /// The data this mode imitates: all of `data`, or its episodes within the threshold.
    pub fn select(&self, data: &OfflineData) -> Result<OfflineData> {
        match self.config.mode {
            BcMode::All => Ok(data.clone()),
            BcMode::Safe { kappa } => data.safe_episodes(kappa),
        }
    }
}

impl Baseline for Bc {
    fn algorithm(&self) -> &'static str {
        match self.config.mode {
            BcMode::All => "bc-all",
            BcMode::Safe { .. } => "bc-safe",
        }
    }

    fn update(&mut self, batch: &Batch, _noise: &mut dyn Noise) -> Result<Stats> {
        self.actor.zero_grad();
        let pred = self.actor.forward(&batch.obs, batch.size)?;
        self.grad.clear();
        self.grad.resize(pred.len(), 0.0);
        let loss = nn::loss::mse(pred, &batch.actions, 1.0, &mut self.grad);
        let grad = std::mem::take(&mut self.grad);
        self.actor.backward(&grad)?;
        self.grad = grad;
        self.opt.step_module(&mut self.actor);
        Ok(vec![("actor_loss", loss)])
    }

    fn act(&mut self, obs: &[f32], action: &mut [f32]) -> Result<()> {
        let out = self.actor.forward(obs, 1)?;
        crate::copy_action(out, action)
    }

    fn modules(&self) -> Vec<(&'static str, &dyn nn::ModuleRef)> {
        vec![("actor", &self.actor)]
    }

    fn modules_mut(&mut self) -> Vec<(&'static str, &mut dyn Module)> {
        vec![("actor", &mut self.actor)]
    }

    fn optimisers(&self) -> Vec<(&'static str, &Adam, &dyn nn::ModuleRef)> {
        vec![("adam_actor", &self.opt, &self.actor)]
    }

    fn optimisers_mut(&mut self) -> Vec<(&'static str, &mut Adam, &dyn nn::ModuleRef)> {
        vec![("adam_actor", &mut self.opt, &self.actor)]
    }
}
