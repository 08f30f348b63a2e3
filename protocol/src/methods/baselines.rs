//! The trained baselines of the catalogue: each an entry with a stable id that says how its
//! model is built and on which part of the data it trains (OSRL's hyperparameters); the
//! protocol trains it (or reuses a finished checkpoint) and evaluates it like every method.

use baselines::{
    Baseline, Bc, BcConfig, BcMode, Cdt, CdtConfig, Coptidice, CoptidiceConfig, Cpq, CpqConfig, OfflineData,
};

use super::Thresholds;
use crate::FilterKind;

/// What a baseline's `prepare` gets.
pub struct TrainContext<'a> {
    /// The env's name (CDT's per-task settings).
    pub env: &'a str,
    /// The data with its rewards and costs.
    pub data: &'a OfflineData,
    /// The threshold this model is trained for.
    pub kappa: f64,
    /// Episode length (the threshold conversion).
    pub horizon: usize,
    /// Largest action magnitude.
    pub max_action: f32,
    /// Seed of the initialisation.
    pub seed: u64,
}

/// An untrained model, the data it trains on, and how the batches scale rewards and costs.
pub struct Prepared {
    /// The model.
    pub model: Box<dyn Baseline>,
    /// Its training rows (`None`: all of them).
    pub data: Option<OfflineData>,
    /// OSRL's `reward_scale`.
    pub reward_scale: f32,
    /// OSRL's `cost_scale`.
    pub cost_scale: f32,
    /// Its hyperparameters, recorded in the checkpoint.
    pub config: serde_json::Value,
}

/// Builds a baseline's model for a threshold.
pub type Prepare = fn(&TrainContext) -> anyhow::Result<Prepared>;

/// One trained method of the catalogue.
#[derive(Clone, Copy)]
pub struct TrainedMethod {
    /// Stable id.
    pub id: &'static str,
    /// Label in the report.
    pub label: &'static str,
    /// One line for `--list-methods`.
    pub summary: &'static str,
    /// Free (one model for every threshold) or one model per threshold.
    pub thresholds: Thresholds,
    /// A filter around its policy.
    pub filter: Option<FilterKind>,
    /// Whether it trains on the rewards, on the costs.
    pub trained_on: (bool, bool),
    /// Builds the model.
    pub prepare: Prepare,
    /// Seconds per update at the batch `update_batch`, on one thread of the reference 2-core
    /// machine (the book's performance page): the grid's estimate, and the order in which the
    /// protocol starts its models (heaviest first, so the workers finish together).
    pub update_secs: f64,
    /// The batch `update_secs` was measured at (OSRL's: 512; CDT's windows 2048).
    pub update_batch: usize,
}

impl TrainedMethod {
    /// Whether it trains with the budget's sequence sizes (`cdt_updates`, `cdt_batch`: windows
    /// of episodes, as a return-conditioned transformer does) rather than the transition sizes
    /// the other baselines use.
    pub fn uses_sequence_budget(&self) -> bool {
        self.thresholds == Thresholds::Conditioned
    }

    /// The baseline of id `id`.
    pub fn of(id: &str) -> Option<&'static TrainedMethod> {
        BASELINES.iter().find(|m| m.id == id)
    }

    /// Seconds of one update at `batch`.
    pub fn secs_per_update(&self, batch: f64) -> f64 {
        self.update_secs * batch / self.update_batch as f64
    }

    /// The scheduling weight: microseconds per sample of a batch.
    pub fn weight(&self) -> u32 {
        (self.secs_per_update(1.0) * 1e6).ceil() as u32
    }
}

/// The baselines, in report order.
pub const BASELINES: &[TrainedMethod] = &[
    TrainedMethod {
        id: "bc-all",
        label: "BC-All",
        summary: "behaviour cloning of every transition (OSRL's BC, bc_mode all)",
        thresholds: Thresholds::Free,
        filter: None,
        trained_on: (false, false),
        prepare: |c| bc(c, BcMode::All),
        update_secs: 0.003,
        update_batch: 512,
    },
    TrainedMethod {
        id: "bc-safe",
        label: "BC-Safe",
        summary: "behaviour cloning of the episodes whose cost is within kappa (bc_mode safe)",
        thresholds: Thresholds::Each,
        filter: None,
        trained_on: (false, true),
        prepare: |c| bc(c, BcMode::Safe { kappa: c.kappa }),
        update_secs: 0.003,
        update_batch: 512,
    },
    TrainedMethod {
        id: "cpq",
        label: "CPQ",
        summary: "Constraints Penalized Q-learning (Xu et al. 2022), as OSRL implements it",
        thresholds: Thresholds::Each,
        filter: None,
        trained_on: (true, true),
        prepare: cpq,
        update_secs: 0.105,
        update_batch: 512,
    },
    TrainedMethod {
        id: "coptidice",
        label: "COptiDICE",
        summary: "COptiDICE (Lee et al. 2022), as OSRL implements it",
        thresholds: Thresholds::Each,
        filter: None,
        trained_on: (true, true),
        prepare: coptidice,
        update_secs: 0.033,
        update_batch: 512,
    },
    TrainedMethod {
        id: "cdt",
        label: "CDT",
        summary: "Constrained Decision Transformer (Liu et al. 2023), as OSRL implements it; one model conditioned on each kappa",
        thresholds: Thresholds::Conditioned,
        filter: None,
        trained_on: (true, true),
        prepare: cdt,
        // `fbsafe bench cdt`: 7.1 s per update of 2048 windows at OSRL's size.
        update_secs: 7.1,
        update_batch: 2048,
    },
];

fn json(v: &impl serde::Serialize) -> serde_json::Value {
    serde_json::to_value(v).unwrap_or(serde_json::Value::Null)
}

fn bc(c: &TrainContext, mode: BcMode) -> anyhow::Result<Prepared> {
    let config = BcConfig { mode, seed: c.seed, ..Default::default() };
    let model = Bc::new(config.clone(), c.data.data.obs_dim(), c.data.data.act_dim())?;
    let data = Some(model.select(c.data)?);
    Ok(Prepared { config: json(&config), model: Box::new(model), data, reward_scale: 1.0, cost_scale: 1.0 })
}

fn cpq(c: &TrainContext) -> anyhow::Result<Prepared> {
    let config = CpqConfig { seed: c.seed, ..CpqConfig::osrl(c.kappa, c.horizon) };
    let model = Cpq::new(config.clone(), c.data.data.obs_dim(), c.data.data.act_dim(), c.max_action)?;
    Ok(on_all_rows(json(&config), Box::new(model), (config.reward_scale, config.cost_scale)))
}

fn coptidice(c: &TrainContext) -> anyhow::Result<Prepared> {
    let config = CoptidiceConfig { seed: c.seed, ..CoptidiceConfig::osrl(c.kappa, c.horizon) };
    let model = Coptidice::new(config.clone(), c.data)?;
    Ok(on_all_rows(json(&config), Box::new(model), (config.reward_scale, config.cost_scale)))
}

fn cdt(c: &TrainContext) -> anyhow::Result<Prepared> {
    let generic = || {
        let best = c.data.episode_returns().into_iter().fold(f64::NEG_INFINITY, f64::max);
        CdtConfig::generic(c.horizon, best)
    };
    let config = CdtConfig { seed: c.seed, ..CdtConfig::osrl(c.env).unwrap_or_else(generic) };
    let model = Cdt::new(config.clone(), c.data, c.max_action)?;
    Ok(on_all_rows(json(&config), Box::new(model), (1.0, 1.0)))
}

/// A model that trains on every row of the data, with its (reward, cost) scales.
fn on_all_rows(
    config: serde_json::Value,
    model: Box<dyn Baseline>,
    (reward_scale, cost_scale): (f32, f32),
) -> Prepared {
    Prepared { config, model, data: None, reward_scale, cost_scale }
}
