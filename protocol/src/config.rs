//! The protocol's settings as typed values: thresholds, seeds and episodes, the filters' and the
//! planner's parameters, each checked against its allowed range before any work.
//!
//! [`EvalConfig::check_named`] names a setting the way its caller does (`horizon` here,
//! `--horizon` on the command line), so one check serves the library and the binary.

use std::ops::RangeInclusive;

use safety_layer::lookahead::{EnsembleRule, MAX_HORIZON};

use crate::agent::InferenceRows;
use crate::filters::LookaheadPath;

/// A setting out of its allowed range; the message names the setting and the range.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct ConfigError(pub String);

/// How one evaluation runs: the DSRL protocol's thresholds, seeds and episodes, and the
/// parameters of the filters and planners its methods use.
#[derive(Clone, Debug, PartialEq)]
pub struct EvalConfig {
    /// Evaluation seeds.
    pub seeds: u64,
    /// Episodes per seed.
    pub episodes: usize,
    /// Cost thresholds kappa (episode budgets).
    pub kappas: Vec<f64>,
    /// Safety-layer margin, in the constraint signals' units.
    pub margin: f64,
    /// Look-ahead tau (seconds) of the velocity-aware form of position constraints.
    pub tau: f64,
    /// Horizon (steps) of the look-ahead safety filter.
    pub horizon: usize,
    /// How the look-ahead filter reads the dynamics ensemble.
    pub lookahead_ensemble: EnsembleRule,
    /// Which form of the constraint the look-ahead filter keeps along its path.
    pub lookahead_path: LookaheadPath,
    /// Which dataset rows z is inferred from.
    pub inference_rows: InferenceRows,
    /// Horizon (steps) of safe planning.
    pub plan_horizon: usize,
    /// Sequences the safe planner samples per iteration.
    pub plan_samples: usize,
    /// Steps of each safe plan the ranked look-ahead values (1 to `horizon`).
    pub rank_steps: usize,
    /// Confidence of the probabilistic layer's chance constraint, in [0.5, 1).
    pub p: f64,
    /// FB-safe's fixed lambdas of the sweep.
    pub lambdas: Vec<f32>,
    /// Catalogue ids to evaluate (`fbsafe*` for every id with that start); empty: all.
    pub methods: Vec<String>,
}

impl Default for EvalConfig {
    /// DSRL's protocol (3 seeds x 20 episodes, kappa 10 / 20 / 40) and the filters' defaults.
    fn default() -> Self {
        let horizon = 15;
        EvalConfig {
            seeds: 3,
            episodes: 20,
            kappas: vec![10.0, 20.0, 40.0],
            margin: 0.1,
            tau: 1.0,
            horizon,
            lookahead_ensemble: EnsembleRule::EveryMember,
            lookahead_path: LookaheadPath::VelocityAware,
            inference_rows: InferenceRows::Spread,
            plan_horizon: horizon,
            plan_samples: safety_layer::MpcConfig::default().samples,
            rank_steps: horizon,
            p: 0.95,
            lambdas: vec![0.5, 1.0, 2.0, 4.0, 8.0],
            methods: Vec::new(),
        }
    }
}

impl EvalConfig {
    /// The threshold the lambda sweep runs at: the middle one.
    pub fn middle_kappa(&self) -> f64 {
        self.kappas[self.kappas.len() / 2]
    }

    /// Refuses settings out of range, each named as in this struct.
    pub fn check(&self) -> Result<(), ConfigError> {
        self.check_named(&|field| field.to_string())
    }

    /// Refuses settings out of range, each named by `name(field)`.
    pub fn check_named(&self, name: &dyn Fn(&str) -> String) -> Result<(), ConfigError> {
        let fail = |text: String| Err(ConfigError(text));
        crate::records::check_kappas(&name("kappas"), &self.kappas).map_err(ConfigError)?;
        if !(self.tau.is_finite() && self.tau >= 0.0) {
            return fail(format!(
                "{} must be a finite look-ahead >= 0 seconds, got {}",
                name("tau"),
                self.tau
            ));
        }
        if let Some(l) = self.lambdas.iter().find(|l| !(l.is_finite() && **l >= 0.0)) {
            return fail(format!(
                "{} must be finite and >= 0 (single precision: at most 3.4e38), got {l}",
                name("lambdas")
            ));
        }
        count(name("seeds"), self.seeds, 1..=1000)?;
        count(name("horizon"), self.horizon as u64, 2..=MAX_HORIZON as u64)?;
        count(name("plan_horizon"), self.plan_horizon as u64, 2..=MAX_HORIZON as u64)?;
        if let LookaheadPath::Tau(t) = self.lookahead_path {
            if !(t.is_finite() && (0.0..=self.tau).contains(&t)) {
                return fail(format!(
                    "{} {t}: a path tau must be in [0, {}] = [0, {}] s",
                    name("lookahead_path"),
                    name("tau"),
                    self.tau
                ));
            }
        }
        count(name("rank_steps"), self.rank_steps as u64, 1..=self.horizon as u64)?;
        count(name("plan_samples"), self.plan_samples as u64, 8..=4096)?;
        count(name("episodes"), self.episodes as u64, 1..=100_000)?;
        jobkit::limits::finite_in(&name("margin"), self.margin, 0.0..=1e6).map_err(ConfigError)?;
        if !(self.p.is_finite() && (0.5..1.0).contains(&self.p)) {
            return fail(format!("{} must be a confidence in [0.5, 1), got {}", name("p"), self.p));
        }
        if self.kappas.len() > 100 || self.lambdas.len() > 100 {
            return fail(format!("{} and {} take at most 100 values", name("kappas"), name("lambdas")));
        }
        Ok(())
    }
}

/// A count in `range`.
pub(crate) fn count(what: String, n: u64, range: RangeInclusive<u64>) -> Result<(), ConfigError> {
    jobkit::limits::in_range(&what, n, range).map(|_| ()).map_err(ConfigError)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_passes_and_each_bad_setting_is_named() {
        assert_eq!(EvalConfig::default().check(), Ok(()));
        let bad = |c: EvalConfig| c.check().unwrap_err().0;
        assert!(bad(EvalConfig { seeds: 0, ..Default::default() }).starts_with("seeds must be in 1..=1000"));
        assert!(bad(EvalConfig { rank_steps: 16, ..Default::default() })
            .starts_with("rank_steps must be in 1..=15"));
        assert!(bad(EvalConfig { p: 1.0, ..Default::default() }).starts_with("p must be a confidence"));
        let path = EvalConfig { lookahead_path: LookaheadPath::Tau(2.0), ..Default::default() };
        assert_eq!(bad(path), "lookahead_path 2: a path tau must be in [0, tau] = [0, 1] s");
        let flag = |f: &str| format!("--{}", f.replace('_', "-"));
        let named = EvalConfig { plan_samples: 4, ..Default::default() }.check_named(&flag);
        assert!(named.unwrap_err().0.starts_with("--plan-samples must be in 8..=4096"));
    }
}
