//! Reward-free collection of transitions from any [`envs::Env`].

use envs::{Env, Policy, Step};

use crate::behaviour::BehaviourKind;
use crate::dataset::Dataset;
use crate::error::Result;
use crate::progress::{Progress, Reporter};

/// What to collect.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CollectConfig {
    /// Number of transitions.
    pub transitions: usize,
    /// Seed of the behaviour and of episode `i`'s reset (`seed + i`).
    pub seed: u64,
    /// The behaviour policy.
    pub behaviour: BehaviourKind,
    /// Progress reporting.
    pub progress: Progress,
}

impl Default for CollectConfig {
    fn default() -> Self {
        CollectConfig {
            transitions: 100_000,
            seed: 0,
            behaviour: BehaviourKind::Mixture,
            progress: Progress::Quiet,
        }
    }
}

/// Collects `config.transitions` transitions with a built-in behaviour. Stored rewards and costs
/// are the environment's own (the behaviour never sees them; relabel for other tasks). The
/// last episode is cut at the requested count and marked as a timeout, so every row belongs to
/// a finished episode.
///
/// ```
/// use datasets::{collect, BehaviourKind, CollectConfig};
/// let mut env = envs::make("BallRun")?;
/// let cfg = CollectConfig { transitions: 250, seed: 1, behaviour: BehaviourKind::Held, ..Default::default() };
/// let data = collect(env.as_mut(), &cfg)?;
/// assert_eq!(data.len(), 250);
/// assert_eq!(data.episodes().len(), 3);
/// # Ok::<(), datasets::Error>(())
/// ```
pub fn collect(env: &mut dyn Env, config: &CollectConfig) -> Result<Dataset> {
    let mut behaviour = config.behaviour.build(env.spec(), config.seed)?;
    collect_with(env, &mut behaviour, config.transitions, config.seed, config.progress)
}

/// Collects `transitions` transitions with any policy (see [`collect`]).
pub fn collect_with(
    env: &mut dyn Env,
    policy: &mut dyn Policy,
    transitions: usize,
    seed: u64,
    progress: Progress,
) -> Result<Dataset> {
    let spec = env.spec().clone();
    let mut data = Dataset::with_capacity(spec.obs_dim(), spec.action_dim(), transitions);
    let mut reporter = Reporter::new(progress, "transitions", transitions as u64);
    let mut action = vec![0.0; spec.action_dim()];
    let mut clipped = vec![0.0; spec.action_dim()];
    let mut step = Step::default();
    let mut episode = 0u64;
    while data.len() < transitions {
        let mut obs = env.reset(Some(seed.wrapping_add(episode)));
        policy.reset();
        episode += 1;
        loop {
            policy.act(&obs, &mut action);
            spec.action_space.clip_action(&action, &mut clipped)?;
            env.step_into(&clipped, &mut step)?;
            let last = data.len() + 1 == transitions;
            data.push(
                &obs,
                &clipped,
                &step.obs,
                step.reward,
                step.cost,
                step.terminated,
                step.truncated || last,
            );
            if data.len() % 1024 == 0 || last {
                reporter.update(data.len() as u64, Some(&format!("episode {episode}")));
            }
            if step.done() || last {
                break;
            }
            std::mem::swap(&mut obs, &mut step.obs);
        }
    }
    reporter.finish();
    Ok(data)
}
