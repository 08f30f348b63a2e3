//! The sections of a grid file that say how each job is made: `[data]` (the dataset's recipe),
//! `[pretrain]` (FB's training and its learning curve) and `[baselines]` (the baselines'
//! training and theirs), with their checks. A `[task.NAME]` table replaces their keys per task.

use std::collections::BTreeMap;

use anyhow::bail;
use serde::{Deserialize, Serialize};

use super::task::Flags;
use crate::checks::count;

/// `fbsafe collect`'s settings.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default)]
pub struct DataRecipe {
    /// Transitions per task (the exploratory behaviours; DSRL's recipe sets its own size).
    pub transitions: Option<u64>,
    /// Behaviour policy (`mixture`, `uniform`, `ou`, `held`, `setpoint`, or `dsrl`).
    pub behaviour: String,
    /// Collection seed.
    pub seed: u64,
    /// Other training runs of DSRL's recipe (each a table of `collect` flags) whose buffers
    /// join this file's before DSRL's filters (`--merge-caches`).
    pub merge: Vec<Flags>,
    /// Any other `fbsafe collect` flag (`epochs = 300`, `limit_sweep = 4`, `cost_limits = [5, 100]`).
    #[serde(flatten)]
    pub flags: Flags,
}

impl Default for DataRecipe {
    fn default() -> Self {
        DataRecipe {
            transitions: None,
            behaviour: "mixture".into(),
            seed: 0,
            merge: Vec::new(),
            flags: Flags::new(),
        }
    }
}

impl DataRecipe {
    /// Whether this is DSRL's recipe.
    pub fn is_dsrl(&self) -> bool {
        self.behaviour.eq_ignore_ascii_case("dsrl")
    }

    /// Transitions of an exploratory collection (100,000 unless set).
    pub fn transitions(&self) -> u64 {
        self.transitions.unwrap_or(100_000)
    }
}

/// `fbsafe train`'s settings.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default)]
pub struct Pretrain {
    /// Updates.
    pub updates: u64,
    /// Size preset (`tiny`, `cpu`, `paper`).
    pub preset: String,
    /// A learning curve: FB is also evaluated after these many updates (fewer than
    /// `updates`), one training continued from point to point (`train --resume-from`).
    pub curve: Vec<u64>,
    /// Any other `fbsafe train` flag.
    #[serde(flatten)]
    pub flags: Flags,
}

impl Default for Pretrain {
    fn default() -> Self {
        Pretrain { updates: 2000, preset: "cpu".into(), curve: Vec::new(), flags: Flags::new() }
    }
}

impl Pretrain {
    /// The update counts FB is evaluated at: the curve's, then the full budget.
    pub fn points(&self) -> Vec<u64> {
        curve_points(&self.curve, self.updates)
    }
}

/// A curve's points below `last`, sorted and once each, then `last`.
fn curve_points(curve: &[u64], last: u64) -> Vec<u64> {
    let mut points: Vec<u64> = curve.iter().copied().filter(|&p| p < last).collect();
    points.sort_unstable();
    points.dedup();
    points.push(last);
    points
}

/// Refuses a curve point outside 1..budget.
pub(super) fn check_curve(what: &str, curve: &[u64], last: u64) -> anyhow::Result<()> {
    if let Some(p) = curve.iter().find(|&&p| p == 0 || p >= last) {
        bail!(
            "{what}: {p} is not between 1 and the budget's {last} - 1 (the budget itself is always scored)"
        );
    }
    Ok(())
}

/// `fbsafe baselines`' training settings.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BaselineTraining {
    /// Updates of each baseline.
    pub updates: u64,
    /// Rows per batch.
    pub batch: u64,
    /// Updates of CDT.
    pub cdt_updates: u64,
    /// Windows per CDT batch.
    pub cdt_batch: u64,
    /// A learning curve: each baseline is also scored after these many updates (fewer than
    /// `updates`), one training continued from point to point.
    pub curve: Vec<u64>,
    /// CDT's learning curve, the same way (fewer than `cdt_updates`).
    pub cdt_curve: Vec<u64>,
    /// Budgets of single baselines (catalogue id -> updates; CDT's in its own updates), in place
    /// of `updates` / `cdt_updates`, where a method's learning curve settles elsewhere. A curve
    /// point at or above a method's budget is not scored for it.
    pub budget: BTreeMap<String, u64>,
}

impl Default for BaselineTraining {
    fn default() -> Self {
        BaselineTraining {
            updates: 10_000,
            batch: 512,
            cdt_updates: 1_000,
            cdt_batch: 2048,
            curve: Vec::new(),
            cdt_curve: Vec::new(),
            budget: BTreeMap::new(),
        }
    }
}

impl BaselineTraining {
    /// The update counts the baseline `id` is scored at: the curve's below its budget, then its
    /// budget.
    pub fn points(&self, id: &str) -> Vec<u64> {
        let (curve, default) =
            match crate::methods::TrainedMethod::of(id).is_some_and(|m| m.uses_sequence_budget()) {
                true => (&self.cdt_curve, self.cdt_updates),
                false => (&self.curve, self.updates),
            };
        curve_points(curve, self.budget.get(id).copied().unwrap_or(default))
    }

    /// Whether a learning curve is asked for.
    pub fn has_curve(&self) -> bool {
        !self.curve.is_empty() || !self.cdt_curve.is_empty()
    }

    pub(super) fn check(&self, what: &str) -> anyhow::Result<()> {
        count(&format!("{what}.updates"), self.updates, 1..=10_000_000)?;
        count(&format!("{what}.batch"), self.batch, 1..=16_384)?;
        count(&format!("{what}.cdt_updates"), self.cdt_updates, 1..=10_000_000)?;
        count(&format!("{what}.cdt_batch"), self.cdt_batch, 1..=65_536)?;
        check_curve(&format!("{what}.curve"), &self.curve, self.updates)?;
        check_curve(&format!("{what}.cdt_curve"), &self.cdt_curve, self.cdt_updates)?;
        let catalogue = crate::methods::Catalogue::default();
        let ids: Vec<&str> = catalogue.trained.iter().map(|t| t.id).collect();
        for (id, &updates) in &self.budget {
            if !ids.contains(&id.as_str()) {
                bail!("{what}.budget.{id}: not a baseline; budgets are set for {}", ids.join(", "));
            }
            count(&format!("{what}.budget.{id}"), updates, 1..=10_000_000)?;
        }
        Ok(())
    }
}

impl DataRecipe {
    pub(super) fn check(&self, what: &str) -> anyhow::Result<()> {
        self.behaviour
            .parse::<crate::collect::CollectBehaviour>()
            .map_err(|e| anyhow::anyhow!("{what}.behaviour {:?}: {e}", self.behaviour))?;
        match (self.is_dsrl(), self.transitions) {
            (true, Some(_)) => bail!(
                "{what}.transitions: DSRL's recipe sets the file's size itself (its epochs and filters); remove it"
            ),
            (false, Some(n)) => count(&format!("{what}.transitions"), n, 1..=1_000_000_000)?,
            _ => {}
        }
        let dsrl_only = !(self.merge.is_empty() && self.flags.is_empty());
        if dsrl_only && !self.is_dsrl() {
            bail!(
                "{what}: merge and the DSRL recipe's flags ({}) need behaviour = \"dsrl\"; the exploratory \
                 behaviours take transitions and seed only",
                self.flags.keys().cloned().collect::<Vec<_>>().join(", ")
            );
        }
        for (i, m) in self.merge.iter().enumerate() {
            if let Some(k) =
                m.keys().find(|k| ["out", "env", "cache", "merge_caches", "behaviour"].contains(&k.as_str()))
            {
                bail!("{what}.merge[{i}]: {k} is set by the grid (each merged run is DSRL's recipe in the task's env)");
            }
        }
        Ok(())
    }
}
