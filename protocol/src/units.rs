//! What the reward column of a report measures: the DSRL-normalised reward where the task is
//! DSRL's with its own reward, else the raw return of the test-time reward. Every table column
//! and figure axis names it, and `run.json` records it so merged reports never mix them.

use serde::{Deserialize, Serialize};

/// The unit of a report's reward figures.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RewardUnit {
    /// `(R - R_min) / (R_max - R_min)` with DSRL's reference returns.
    DsrlNormalised,
    /// The undiscounted return itself (a reward named at test time has no reference).
    RawReturn,
}

impl RewardUnit {
    /// The unit of scores normalised with `range` (none: raw returns).
    pub fn of(range: Option<(f64, f64)>) -> Self {
        if range.is_some() {
            RewardUnit::DsrlNormalised
        } else {
            RewardUnit::RawReturn
        }
    }

    /// A table column's name.
    pub fn column(self) -> &'static str {
        match self {
            RewardUnit::DsrlNormalised => "nR",
            RewardUnit::RawReturn => "raw return R",
        }
    }

    /// A figure axis' name.
    pub fn axis(self) -> &'static str {
        match self {
            RewardUnit::DsrlNormalised => "DSRL-normalised reward",
            RewardUnit::RawReturn => "raw return (no reference for this reward)",
        }
    }
}
