//! # baselines: the offline safe-RL baselines of the DSRL benchmark
//!
//! The methods the write-up compares FB-safe with, trained on the same DSRL-format data with
//! its rewards and costs, faithful to OSRL (`osrl-lib` 0.1.0, the reference implementations):
//!
//! - [`bc`]: behaviour cloning of every transition (BC-All) or of the episodes within the
//!   cost threshold (BC-Safe).
//! - [`cpq`]: Constraints Penalized Q-learning (Xu et al. 2022).
//! - [`coptidice`]: COptiDICE (Lee et al. 2022).
//! - [`cdt`]: the Constrained Decision Transformer (Liu et al. 2023), one model conditioned on
//!   any threshold, on `nn`'s transformer blocks.
//!
//! Each is a type behind one small trait, [`Baseline`] (one gradient update on a [`Batch`],
//! a deterministic action), with its hyperparameters (OSRL's defaults) in its own module.
//! [`OfflineData`] prepares the data as OSRL does; [`fit`] runs the updates (progress,
//! metrics, resumable checkpoints through [`checkpoint`]); [`BaselinePolicy`] makes a trained
//! model an [`envs::Policy`], so the evaluation protocol runs it beside the zero-shot methods
//! and any safety filter can be put around it. Every update's random draws come from a
//! [`Noise`] stream, which the golden tests replace by PyTorch's recorded draws.
//!
//! ```
//! use baselines::{fit, Bc, BcConfig, FitOptions, Labels, OfflineData};
//!
//! let mut env = envs::make("BallRun")?;
//! let data = datasets::collect(env.as_mut(), &datasets::CollectConfig { transitions: 2_000, ..Default::default() })?;
//! let data = OfflineData::new(&data, Labels::Recorded)?;
//! let mut bc = Bc::new(BcConfig { hidden: vec![16, 16], ..Default::default() }, 7, 2)?;
//! let report = fit(&mut bc, &data, &FitOptions { steps: 20, batch: 64, ..Default::default() })?;
//! assert_eq!(report.steps, 20);
//! let mut action = [0.0f32; 2];
//! baselines::Baseline::act(&mut bc, &[0.0; 7], &mut action)?;
//! assert!(action.iter().all(|a| a.abs() <= 1.0));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod bc;
pub mod cdt;
pub mod checkpoint;
pub mod coptidice;
pub mod cpq;
mod data;
mod error;
mod fit;
pub mod nets;
mod noise;
mod policy;

pub use bc::{Bc, BcConfig, BcMode};
pub use cdt::{Cdt, CdtConfig};
pub use coptidice::{Coptidice, CoptidiceConfig, FDivergence};
pub use cpq::{Cpq, CpqConfig};
pub use data::{Batch, BatchSampler, Labels, OfflineData};
pub use error::{Error, Result};
pub use fit::{fit, fit_from, FitOptions, FitReport};
pub use noise::{Noise, ReplayNoise, SeededNoise};
pub use policy::BaselinePolicy;

use nn::optim::Adam;
use nn::{Module, ModuleRef};

/// The figures of one update: (name, value) pairs.
pub type Stats = Vec<(&'static str, f32)>;

/// A trainable baseline: one gradient update from a batch, a deterministic action, and the
/// modules, optimisers and extra state a checkpoint holds.
pub trait Baseline: Send {
    /// Its id (`bc-all`, `bc-safe`, `cpq`, `coptidice`).
    fn algorithm(&self) -> &'static str;
    /// One update on `batch` with random draws from `noise`.
    fn update(&mut self, batch: &Batch, noise: &mut dyn Noise) -> Result<Stats>;
    /// One update that draws its own batch of `size` from `data`: by default `size`
    /// transitions from `sampler`, then [`Baseline::update`]; a sequence model draws windows.
    fn train_step(
        &mut self,
        data: &OfflineData,
        sampler: &mut BatchSampler,
        size: usize,
        batch: &mut Batch,
        noise: &mut dyn Noise,
    ) -> Result<Stats> {
        sampler.sample_into(data, size, batch);
        self.update(batch, noise)
    }
    /// Sets the threshold a conditioned model acts for (the others ignore it).
    fn condition(&mut self, _kappa: f64) -> Result<()> {
        Ok(())
    }
    /// A test episode starts (a model with a history forgets it).
    fn begin_episode(&mut self) {}
    /// The reward and cost of the step just taken (a return-conditioned model spends them).
    fn observe(&mut self, _reward: f32, _cost: f32) {}
    /// The deterministic action for one observation.
    fn act(&mut self, obs: &[f32], action: &mut [f32]) -> Result<()>;
    /// Every module, by name (checkpoint prefixes, OSRL's attribute names).
    fn modules(&self) -> Vec<(&'static str, &dyn ModuleRef)>;
    /// The same, mutable.
    fn modules_mut(&mut self) -> Vec<(&'static str, &mut dyn Module)>;
    /// Every optimiser with the module it steps.
    fn optimisers(&self) -> Vec<(&'static str, &Adam, &dyn ModuleRef)>;
    /// The same, mutable.
    fn optimisers_mut(&mut self) -> Vec<(&'static str, &mut Adam, &dyn ModuleRef)>;
    /// State that is not a network (multipliers, data statistics), by name.
    fn extra(&self) -> Vec<(&'static str, Vec<f32>)> {
        Vec::new()
    }
    /// Restores one entry of [`Baseline::extra`].
    fn set_extra(&mut self, name: &str, _value: Vec<f32>) -> Result<()> {
        Err(Error::Config(format!("{} has no state {name:?}", self.algorithm())))
    }
}

/// Largest hidden width of a baseline's networks.
pub const MAX_HIDDEN: usize = 4096;

pub use envs::dsrl::discounted_threshold;

pub(crate) fn check_hidden(hidden: &[usize]) -> Result<()> {
    if hidden.is_empty() || hidden.len() > 8 {
        return Err(Error::Config(format!("hidden layers: 1 to 8 widths, got {}", hidden.len())));
    }
    for &h in hidden {
        jobkit::limits::in_range("hidden width", h, 1..=MAX_HIDDEN).map_err(Error::Config)?;
    }
    Ok(())
}

pub(crate) fn check_lr(what: &str, lr: f32) -> Result<()> {
    if lr.is_finite() && lr > 0.0 && lr < 10.0 {
        Ok(())
    } else {
        Err(Error::Config(format!("{what} must be a learning rate in (0, 10), got {lr}")))
    }
}

pub(crate) fn check_unit(what: &str, v: f32) -> Result<()> {
    if v.is_finite() && (0.0..1.0).contains(&v) {
        Ok(())
    } else {
        Err(Error::Config(format!("{what} must be in [0, 1), got {v}")))
    }
}

pub(crate) fn check_kappa(kappa: f64) -> Result<()> {
    if kappa.is_finite() && kappa > 0.0 {
        Ok(())
    } else {
        Err(Error::Config(format!("the cost threshold kappa must be finite and > 0, got {kappa}")))
    }
}

pub(crate) fn check_dims(obs: usize, act: usize) -> Result<()> {
    jobkit::limits::in_range("observation width", obs, 1..=1 << 16).map_err(Error::Config)?;
    jobkit::limits::in_range("action width", act, 1..=1 << 12).map_err(Error::Config)?;
    Ok(())
}

pub(crate) fn copy_action(out: &[f32], action: &mut [f32]) -> Result<()> {
    if out.len() != action.len() {
        return Err(Error::Shape { what: "action", expected: out.len(), found: action.len() });
    }
    action.copy_from_slice(out);
    Ok(())
}
