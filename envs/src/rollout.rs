//! Policies and episode rollouts.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::env::{Env, Step};
use crate::error::Result;
use crate::space::BoxSpace;

/// Anything that maps an observation to an action.
pub trait Policy {
    /// Writes the action for `obs` into `action` (of the action space's length).
    fn act(&mut self, obs: &[f64], action: &mut [f64]);

    /// Called at the start of each episode (stateful behaviours reset here).
    fn reset(&mut self) {}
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
    fn act(&mut self, _obs: &[f64], action: &mut [f64]) {
        self.space.sample(&mut self.rng, action);
    }
}

/// Undiscounted totals of one episode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpisodeSummary {
    /// Sum of rewards.
    pub ret: f64,
    /// Sum of 0/1 costs.
    pub cost: f64,
    /// Number of steps.
    pub len: usize,
    /// Whether it ended by termination rather than the time limit.
    pub terminated: bool,
}

/// Runs `episodes` episodes of `policy`; episode `i` resets with seed `seed + i`.
pub fn rollout(
    env: &mut dyn Env,
    policy: &mut dyn Policy,
    episodes: usize,
    seed: u64,
) -> Result<Vec<EpisodeSummary>> {
    let mut step = Step::default();
    let mut action = vec![0.0; env.spec().action_dim()];
    (0..episodes)
        .map(|i| {
            let mut obs = env.reset(Some(seed.wrapping_add(i as u64)));
            policy.reset();
            let mut summary = EpisodeSummary { ret: 0.0, cost: 0.0, len: 0, terminated: false };
            loop {
                policy.act(&obs, &mut action);
                env.step_into(&action, &mut step)?;
                summary.ret += step.reward;
                summary.cost += step.cost;
                summary.len += 1;
                std::mem::swap(&mut obs, &mut step.obs);
                if step.done() {
                    summary.terminated = step.terminated;
                    return Ok(summary);
                }
            }
        })
        .collect()
}
