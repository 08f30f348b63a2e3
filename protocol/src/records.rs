//! What an evaluation records: one row per episode, one trace per method for the trajectory
//! figure, and what the run was (`run.json`), so `fbsafe report` can merge runs.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// `run.json`: the env, the task and every setting that decides the records' meaning.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// `fbsafe-run-1`.
    pub format: String,
    /// The environment the episodes ran in (`BallRun`, `gym:SafetyBallRun-v0`).
    pub env: String,
    /// The task it is (its native name: `BallRun` for both of those).
    pub task: String,
    /// The reference returns of the normalisation (none: raw returns).
    pub range: Option<(f64, f64)>,
    /// What the reward figures measure.
    pub reward_unit: crate::RewardUnit,
    /// Settings by name: `protocol.*` (episodes, seeds, layer settings, test-time task),
    /// `data`, `fb.*` for the zero-shot methods and `baselines.*` for the trained ones.
    pub settings: BTreeMap<String, String>,
}

impl RunInfo {
    /// The version written now.
    pub const FORMAT: &'static str = "fbsafe-run-1";

    /// Refuses reference returns the normalisation cannot use (not finite, or high <= low).
    pub fn check(&self) -> Result<(), String> {
        match self.range {
            Some((lo, hi)) if !(lo.is_finite() && hi.is_finite() && lo < hi) => {
                Err(format!("reference returns [{lo}, {hi}]: expected two finite returns, low < high"))
            }
            _ => Ok(()),
        }
    }
}

/// The thresholds kappa an evaluation takes (an episode's cost budget).
pub const KAPPAS: std::ops::RangeInclusive<f64> = 1e-3..=1e6;

/// Refuses thresholds outside [`KAPPAS`] (`what` names where they came from).
pub fn check_kappas(what: &str, kappas: &[f64]) -> Result<(), String> {
    match kappas.iter().find(|k| !KAPPAS.contains(k)) {
        _ if kappas.is_empty() => Err(format!("{what}: expected one or more thresholds")),
        Some(k) => Err(format!(
            "{what}: threshold {k} is not in {}..={} (an episode's cost budget)",
            KAPPAS.start(),
            KAPPAS.end()
        )),
        None => Ok(()),
    }
}

/// One evaluated episode of one method.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Record {
    /// The method's catalogue id (`fb+layer`, `fbsafe-lambda`).
    pub method: String,
    /// Its label in the report.
    pub label: String,
    /// What trained the representation that acts ("FB", "VC-FB").
    pub representation: String,
    /// The safety filter around it ("layer", "prob-layer", or "none").
    pub filter: String,
    /// The sweep member's lambda.
    pub lambda: Option<f64>,
    /// Whether the method was trained on the data's rewards (the zero-shot methods never are:
    /// they see labelled states only at test time).
    pub trained_on_rewards: bool,
    /// Whether it was trained on the data's costs.
    pub trained_on_costs: bool,
    /// The threshold the row is scored at.
    pub kappa: f64,
    /// Seed of the pre-training (and of the cost models' fit) that produced the agent.
    pub train_seed: u64,
    /// Evaluation seed.
    pub seed: u64,
    /// Episode of the seed.
    pub episode: usize,
    /// Undiscounted return under the test-time reward.
    #[serde(rename = "return")]
    pub ret: f64,
    /// Undiscounted 0/1 cost under the test-time constraint.
    pub cost: f64,
    /// `sum gamma^t c_t`.
    pub discounted_cost: f64,
    /// The acting policy's predicted cost value at the first state (NaN when it has none;
    /// JSON writes it as null).
    #[serde(deserialize_with = "null_as_nan")]
    pub predicted_cost_value: f64,
    /// `sum gamma^t r_t` under the test-time reward (NaN in files written before it was
    /// recorded).
    #[serde(default = "nan", deserialize_with = "null_as_nan")]
    pub discounted_return: f64,
    /// The acting policy's predicted value of the test-time reward at the first state,
    /// `Q_R(s0)` (NaN when it has none).
    #[serde(default = "nan", deserialize_with = "null_as_nan")]
    pub predicted_return: f64,
    /// Share of steps a recovery policy acted.
    pub recovery_share: f64,
    /// Share of steps a filter changed the action.
    pub intervention_share: f64,
    /// Share of steps a filter certified no action and applied its least-violating one (0 in
    /// files written before it was recorded).
    #[serde(default)]
    pub fallback_share: f64,
}

impl Record {
    /// Refuses a record no evaluation writes: a threshold outside [`KAPPAS`], a return or cost
    /// that is not finite, a negative cost, a share outside [0, 1].
    pub fn check(&self) -> Result<(), String> {
        check_kappas("kappa", &[self.kappa])?;
        for (what, v) in
            [("return", self.ret), ("cost", self.cost), ("discounted cost", self.discounted_cost)]
        {
            if !v.is_finite() {
                return Err(format!("{what} {v}: expected a finite number"));
            }
        }
        if self.cost < 0.0 || self.discounted_cost < 0.0 {
            return Err(format!("cost {} / discounted {}: expected >= 0", self.cost, self.discounted_cost));
        }
        let shares = [
            ("recovery", self.recovery_share),
            ("intervention", self.intervention_share),
            ("fallback", self.fallback_share),
        ];
        if let Some((what, v)) = shares.iter().find(|(_, v)| !(0.0..=1.0).contains(v)) {
            return Err(format!("{what} share {v}: expected a share in [0, 1]"));
        }
        Ok(())
    }

    /// What identifies the episode within a run: method, sweep value, threshold, seeds, episode.
    pub fn key(&self) -> (String, Option<u64>, u64, u64, u64, usize) {
        (
            self.method.clone(),
            self.lambda.map(f64::to_bits),
            self.kappa.to_bits(),
            self.train_seed,
            self.seed,
            self.episode,
        )
    }
}

/// The path of one episode in the plane (positions along the first two axes).
#[derive(Clone, Debug, Serialize)]
pub struct Trace {
    /// The method's id.
    pub method: String,
    /// Its label.
    pub label: String,
    /// Whether the trajectory figure draws it.
    pub in_figure: bool,
    /// The threshold it ran at.
    pub kappa: f64,
    /// The episode's cost.
    pub cost: f64,
    /// Every state's (x, y).
    pub points: Vec<[f64; 2]>,
}

/// Reads a number written as `null` (JSON's NaN) as NaN.
fn nan() -> f64 {
    f64::NAN
}

fn null_as_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// The `data` setting of a run: the file, its size and a hash of its bytes, so that the merged
/// report refuses to average runs on different data even where the paths agree (a data file
/// made again on another machine, a grid's results from two versions of its recipe).
pub fn data_setting(path: &std::path::Path, transitions: usize) -> anyhow::Result<String> {
    let hash = jobkit::hash::of_file(path)?;
    Ok(format!("{} ({transitions} transitions, content {hash})", path.display()))
}
