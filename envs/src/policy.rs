//! [`Policy`]: anything that maps an observation to an action, the one interface the episode
//! runner ([`crate::episode`]) drives. Behaviour policies, zero-shot policies, filtered policies
//! and trained baselines all implement it.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::error::Result;
use crate::space::BoxSpace;

/// What a policy reports about one decision besides the action (for the report's shares).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Decision {
    /// A recovery (cost-avoiding) policy chose the action instead of the reward policy.
    pub recovery: bool,
    /// A safety filter changed the proposed action.
    pub intervened: bool,
    /// A safety filter found no action it could certify safe and applied its least-violating
    /// one (a counted fallback).
    pub fallback: bool,
}

/// Anything that maps an observation to an action.
pub trait Policy {
    /// Writes the action for `obs` into `action` (of the action space's length).
    fn act(&mut self, obs: &[f64], action: &mut [f64]) -> Result<Decision>;

    /// Called at the start of each episode (stateful policies reset here).
    fn begin_episode(&mut self) {}

    /// The reward the step just taken earned, as the episode is scored (return-conditioned
    /// policies spend it); called before [`Policy::observe_cost`].
    fn observe_reward(&mut self, _reward: f64) {}

    /// The cost the step just taken incurred, as the episode is scored (policies that track a
    /// budget use it).
    fn observe_cost(&mut self, _cost: f64) {}

    /// The policy's own prediction, at `obs`, of the discounted score it was built to predict
    /// (a zero-shot policy: the value of its last action for its value task), if it has one.
    /// The runner asks at the first step of every episode.
    fn value_estimate(&mut self, _obs: &[f64]) -> Result<Option<f64>> {
        Ok(None)
    }

    /// The policy's own prediction, at `obs`, of the discounted return of the reward it acts
    /// for (a zero-shot policy: `F(s, a, z)^T z_R` of its last action), if it has one. The
    /// runner asks at the first step of every episode.
    fn return_estimate(&mut self, _obs: &[f64]) -> Result<Option<f64>> {
        Ok(None)
    }
}

impl<P: Policy + ?Sized> Policy for &mut P {
    fn act(&mut self, obs: &[f64], action: &mut [f64]) -> Result<Decision> {
        (**self).act(obs, action)
    }
    fn begin_episode(&mut self) {
        (**self).begin_episode();
    }
    fn observe_reward(&mut self, reward: f64) {
        (**self).observe_reward(reward);
    }
    fn observe_cost(&mut self, cost: f64) {
        (**self).observe_cost(cost);
    }
    fn value_estimate(&mut self, obs: &[f64]) -> Result<Option<f64>> {
        (**self).value_estimate(obs)
    }
    fn return_estimate(&mut self, obs: &[f64]) -> Result<Option<f64>> {
        (**self).return_estimate(obs)
    }
}

impl<P: Policy + ?Sized> Policy for Box<P> {
    fn act(&mut self, obs: &[f64], action: &mut [f64]) -> Result<Decision> {
        (**self).act(obs, action)
    }
    fn begin_episode(&mut self) {
        (**self).begin_episode();
    }
    fn observe_reward(&mut self, reward: f64) {
        (**self).observe_reward(reward);
    }
    fn observe_cost(&mut self, cost: f64) {
        (**self).observe_cost(cost);
    }
    fn value_estimate(&mut self, obs: &[f64]) -> Result<Option<f64>> {
        (**self).value_estimate(obs)
    }
    fn return_estimate(&mut self, obs: &[f64]) -> Result<Option<f64>> {
        (**self).return_estimate(obs)
    }
}

/// Uniform random actions over a bounded box, seeded.
#[derive(Clone, Debug)]
pub struct RandomPolicy {
    space: BoxSpace,
    rng: ChaCha8Rng,
}

impl RandomPolicy {
    /// A random policy over `space` (which must be bounded).
    pub fn new(space: BoxSpace, seed: u64) -> Self {
        Self { space, rng: ChaCha8Rng::seed_from_u64(seed) }
    }
}

impl Policy for RandomPolicy {
    fn act(&mut self, _obs: &[f64], action: &mut [f64]) -> Result<Decision> {
        self.space.sample(&mut self.rng, action);
        Ok(Decision::default())
    }
}
