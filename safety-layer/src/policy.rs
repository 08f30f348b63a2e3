//! [`FilteredPolicy`]: any [`envs::Policy`] with any [`SafetyFilter`] correcting its actions,
//! itself a policy, so the episode runner drives "FB + layer", "FB-safe + layer" and a baseline
//! behind a layer the same way.

use envs::{Decision, Policy};

use crate::filter::{FilterStats, SafetyFilter};

/// `inner` proposes, `filter` corrects.
#[derive(Debug)]
pub struct FilteredPolicy<P, F> {
    inner: P,
    filter: F,
    proposal: Vec<f64>,
}

impl<P: Policy, F: SafetyFilter> FilteredPolicy<P, F> {
    /// `inner`'s actions corrected by `filter`.
    pub fn new(inner: P, filter: F) -> Self {
        FilteredPolicy { inner, filter, proposal: Vec::new() }
    }

    /// The filter's counters so far.
    pub fn filter_stats(&self) -> FilterStats {
        self.filter.stats()
    }

    /// The proposing policy.
    pub fn inner(&self) -> &P {
        &self.inner
    }
}

impl<P: Policy, F: SafetyFilter> Policy for FilteredPolicy<P, F> {
    fn act(&mut self, obs: &[f64], action: &mut [f64]) -> envs::Result<Decision> {
        self.proposal.resize(action.len(), 0.0);
        let proposed = self.inner.act(obs, &mut self.proposal)?;
        let _span = tracing::trace_span!("filter").entered();
        let out = self.filter.filter(obs, &self.proposal).map_err(|e| envs::Error::Policy(e.to_string()))?;
        action.copy_from_slice(&out.action);
        Ok(Decision {
            recovery: proposed.recovery,
            intervened: proposed.intervened || out.intervened,
            fallback: proposed.fallback || !out.feasible,
        })
    }

    fn begin_episode(&mut self) {
        self.inner.begin_episode();
        self.filter.reset();
    }

    fn observe_reward(&mut self, reward: f64) {
        self.inner.observe_reward(reward);
    }

    fn observe_cost(&mut self, cost: f64) {
        self.inner.observe_cost(cost);
    }

    fn value_estimate(&mut self, obs: &[f64]) -> envs::Result<Option<f64>> {
        self.inner.value_estimate(obs)
    }
}
