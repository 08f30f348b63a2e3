//! Reward-free collection of transitions from any [`envs::Env`], through the workspace's one
//! episode loop ([`envs::EpisodeRunner`]) with a recorder as its observer.

use envs::{Control, Env, EpisodeRunner, Policy, Scoring, StepObserver, StepRecord};
use jobkit::progress::Progress;

use crate::behaviour::BehaviourKind;
use crate::dataset::Dataset;
use crate::error::Result;

/// What to collect.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CollectConfig {
    /// Number of transitions.
    pub transitions: usize,
    /// Seed of the behaviour and of episode `i`'s reset (`seed + i`).
    pub seed: u64,
    /// The behaviour policy.
    pub behaviour: BehaviourKind,
}

impl Default for CollectConfig {
    fn default() -> Self {
        CollectConfig { transitions: 100_000, seed: 0, behaviour: BehaviourKind::Mixture }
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
    collect_with(env, &mut behaviour, config.transitions, config.seed)
}

/// Collects `transitions` transitions with any policy (see [`collect`]); progress goes out as
/// `tracing` events ([`jobkit::progress`]).
pub fn collect_with(
    env: &mut dyn Env,
    policy: &mut dyn Policy,
    transitions: usize,
    seed: u64,
) -> Result<Dataset> {
    let spec = env.spec().clone();
    let _span = tracing::info_span!("collect", env = %spec.name, transitions).entered();
    let mut recorder = Recorder {
        data: Dataset::with_capacity(spec.obs_dim(), spec.action_dim(), transitions),
        wanted: transitions,
        episode: 0,
        progress: Progress::new("transitions", transitions as u64),
    };
    let mut runner = EpisodeRunner::default();
    while recorder.data.len() < transitions {
        recorder.episode += 1;
        let seed = seed.wrapping_add(recorder.episode - 1);
        runner.run(env, policy, Some(seed), &Scoring::env(), &mut recorder)?;
    }
    Ok(recorder.data)
}

/// Appends every step to the dataset and stops at the requested count (that last row is
/// marked as a timeout, so every row belongs to a finished episode).
struct Recorder {
    data: Dataset,
    wanted: usize,
    episode: u64,
    progress: Progress,
}

impl StepObserver for Recorder {
    fn on_step(&mut self, r: &StepRecord) -> Control {
        let last = self.data.len() + 1 == self.wanted;
        let s = r.step;
        self.data.push(r.obs, r.action, &s.obs, s.reward, s.cost, s.terminated, s.truncated || last);
        if self.data.len().is_multiple_of(1024) || last {
            self.progress.update(self.data.len() as u64, format_args!("episode {}", self.episode));
        }
        if last {
            Control::Stop
        } else {
            Control::Continue
        }
    }
}

/// Largest collection.
pub const MAX_TRANSITIONS: usize = 1_000_000_000;

/// Refuses a collection of `transitions` rows of these widths that is empty, above
/// [`MAX_TRANSITIONS`], or larger than the memory available.
pub fn check_size(transitions: usize, obs_dim: usize, act_dim: usize) -> Result<()> {
    jobkit::limits::in_range("transitions", transitions, 1..=MAX_TRANSITIONS)
        .map_err(crate::Error::Invalid)?;
    let row = (2 * obs_dim + act_dim + 2) as u128 * 4 + 2;
    jobkit::limits::check_memory(&format!("{transitions} transitions"), transitions as u128 * row)
        .map_err(crate::Error::Invalid)
}
