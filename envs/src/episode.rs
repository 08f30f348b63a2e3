//! The one episode loop of the workspace: [`EpisodeRunner`] drives any [`Policy`] in any
//! [`Env`], scores every step with the env's own reward and cost or with test-time task
//! functions ([`Scoring`]), and hands each step to a [`StepObserver`] (a dataset recorder, a
//! trajectory trace) that may end the episode early. Collection, rollouts and the evaluation
//! protocol all run through it; what differs between them is the policy and the observer.
//!
//! ```
//! use envs::{make, Episode, EpisodeRunner, RandomPolicy, Scoring};
//!
//! let mut env = make("BallRun")?;
//! let mut policy = RandomPolicy::new(env.spec().action_space.clone(), 7);
//! let mut runner = EpisodeRunner::default();
//! let ep: Episode = runner.run(env.as_mut(), &mut policy, Some(0), &Scoring::env(), &mut ())?;
//! assert_eq!(ep.len, 100);
//! # Ok::<(), envs::Error>(())
//! ```

use crate::env::{Env, Step};
use crate::error::Result;
use crate::policy::{Decision, Policy};
use crate::task::{BoundConstraint, BoundTask};
use crate::transition::Transition;

/// How the runner scores a step.
#[derive(Clone, Copy, Debug)]
pub struct Scoring<'a> {
    /// The reward that is summed; `None`: the env's own reward.
    pub reward: Option<&'a BoundTask>,
    /// The constraint whose 0/1 cost is summed; `None`: the env's own cost.
    pub cost: Option<&'a BoundConstraint>,
    /// Discount of [`Episode::discounted_return`] and [`Episode::discounted_cost`].
    pub gamma: f64,
}

impl Scoring<'_> {
    /// The env's own reward and cost, undiscounted.
    pub fn env() -> Self {
        Scoring { reward: None, cost: None, gamma: 1.0 }
    }
}

/// Whether the episode goes on after a step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Control {
    /// Keep going until the env ends the episode.
    Continue,
    /// End the episode after this step.
    Stop,
}

/// One step as the observer sees it.
#[derive(Clone, Copy, Debug)]
pub struct StepRecord<'a> {
    /// Index of the step in the episode (0 for the first).
    pub t: usize,
    /// Observation the action was chosen at.
    pub obs: &'a [f64],
    /// The action applied (clipped into the action space).
    pub action: &'a [f64],
    /// What the env returned (next observation, its own reward and cost, flags).
    pub step: &'a Step,
    /// The scored reward of the step.
    pub reward: f64,
    /// The scored 0/1 cost of the step.
    pub cost: f64,
    /// What the policy reported about its decision.
    pub decision: Decision,
}

/// Sees every step of an episode. `()` observes nothing.
pub trait StepObserver {
    /// The first observation of the episode.
    fn on_reset(&mut self, _obs: &[f64]) {}
    /// A step just taken; [`Control::Stop`] ends the episode after it.
    fn on_step(&mut self, _record: &StepRecord) -> Control {
        Control::Continue
    }
}

impl StepObserver for () {}

/// Totals of one episode, as scored.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Episode {
    /// Sum of the scored rewards.
    pub ret: f64,
    /// Sum of the scored 0/1 costs.
    pub cost: f64,
    /// `sum gamma^t r_t`.
    pub discounted_return: f64,
    /// `sum gamma^t c_t`.
    pub discounted_cost: f64,
    /// Number of steps.
    pub len: usize,
    /// Whether the env terminated it (rather than the time limit or the observer).
    pub terminated: bool,
    /// Whether the observer ended it.
    pub stopped: bool,
    /// Steps at which a recovery policy acted.
    pub recovery_steps: usize,
    /// Steps at which a filter changed the action.
    pub interventions: usize,
    /// Steps at which a filter could certify no action and applied its least-violating one.
    pub fallbacks: usize,
    /// The policy's [`Policy::value_estimate`] at the first step.
    pub value_estimate: Option<f64>,
    /// The policy's [`Policy::return_estimate`] at the first step.
    pub return_estimate: Option<f64>,
}

impl Episode {
    /// Share of steps at which a recovery policy acted.
    pub fn recovery_share(&self) -> f64 {
        self.recovery_steps as f64 / self.len.max(1) as f64
    }

    /// Share of steps at which a filter changed the action.
    pub fn intervention_share(&self) -> f64 {
        self.interventions as f64 / self.len.max(1) as f64
    }

    /// Share of steps at which a filter fell back to its least-violating action.
    pub fn fallback_share(&self) -> f64 {
        self.fallbacks as f64 / self.len.max(1) as f64
    }
}

/// Reusable buffers of the episode loop (allocation-free after the first episode).
#[derive(Debug, Default)]
pub struct EpisodeRunner {
    obs: Vec<f64>,
    action: Vec<f64>,
    clipped: Vec<f64>,
    step: Step,
}

impl EpisodeRunner {
    /// Runs one episode of `policy` in `env`, reset with `seed` (see [`Env::reset`]).
    pub fn run(
        &mut self,
        env: &mut dyn Env,
        policy: &mut dyn Policy,
        seed: Option<u64>,
        scoring: &Scoring,
        observer: &mut dyn StepObserver,
    ) -> Result<Episode> {
        let _span = tracing::trace_span!("episode", env = %env.spec().name, seed).entered();
        let space = env.spec().action_space.clone();
        self.action.resize(space.dim(), 0.0);
        self.clipped.resize(space.dim(), 0.0);
        self.obs = env.reset(seed);
        policy.begin_episode();
        observer.on_reset(&self.obs);
        let mut ep = Episode {
            ret: 0.0,
            cost: 0.0,
            discounted_return: 0.0,
            discounted_cost: 0.0,
            len: 0,
            terminated: false,
            stopped: false,
            recovery_steps: 0,
            interventions: 0,
            fallbacks: 0,
            value_estimate: None,
            return_estimate: None,
        };
        let mut discount = 1.0;
        loop {
            let decision = policy.act(&self.obs, &mut self.action)?;
            if ep.len == 0 {
                ep.value_estimate = policy.value_estimate(&self.obs)?;
                ep.return_estimate = policy.return_estimate(&self.obs)?;
            }
            space.clip_action(&self.action, &mut self.clipped)?;
            env.step_into(&self.clipped, &mut self.step)?;
            let t = Transition { obs: &self.obs, action: &self.clipped, next_obs: &self.step.obs };
            let reward = scoring.reward.map_or(self.step.reward, |f| f.eval(&t));
            let cost = scoring.cost.map_or(self.step.cost, |c| c.cost(&t));
            policy.observe_reward(reward);
            policy.observe_cost(cost);
            ep.ret += reward;
            ep.cost += cost;
            ep.discounted_return += discount * reward;
            ep.discounted_cost += discount * cost;
            discount *= scoring.gamma;
            ep.recovery_steps += usize::from(decision.recovery);
            ep.interventions += usize::from(decision.intervened);
            ep.fallbacks += usize::from(decision.fallback);
            let record = StepRecord {
                t: ep.len,
                obs: &self.obs,
                action: &self.clipped,
                step: &self.step,
                reward,
                cost,
                decision,
            };
            let control = observer.on_step(&record);
            ep.len += 1;
            if self.step.done() || control == Control::Stop {
                ep.terminated = self.step.terminated;
                ep.stopped = control == Control::Stop && !self.step.done();
                return Ok(ep);
            }
            std::mem::swap(&mut self.obs, &mut self.step.obs);
        }
    }
}

/// Runs `episodes` episodes of `policy` scored with the env's own reward and cost; episode `i`
/// resets with seed `seed + i`.
pub fn rollout(
    env: &mut dyn Env,
    policy: &mut dyn Policy,
    episodes: usize,
    seed: u64,
) -> Result<Vec<Episode>> {
    let mut runner = EpisodeRunner::default();
    (0..episodes)
        .map(|i| runner.run(env, policy, Some(seed.wrapping_add(i as u64)), &Scoring::env(), &mut ()))
        .collect()
}

/// Records the positions along the first two axes of every state of an episode (the
/// trajectory figure's trace).
#[derive(Clone, Debug, Default)]
pub struct PlaneTrace {
    layout: crate::env::ObsLayout,
    /// (x, y) of every state, the first and the last included.
    pub points: Vec<[f64; 2]>,
}

impl PlaneTrace {
    /// A trace for an env with this layout (which must have at least two position axes).
    pub fn new(layout: crate::env::ObsLayout) -> Self {
        PlaneTrace { layout, points: Vec::new() }
    }

    fn push(&mut self, obs: &[f64]) {
        self.points.push([self.layout.position(obs, 0), self.layout.position(obs, 1)]);
    }
}

impl StepObserver for PlaneTrace {
    fn on_reset(&mut self, obs: &[f64]) {
        self.points.clear();
        self.push(obs);
    }
    fn on_step(&mut self, record: &StepRecord) -> Control {
        self.push(&record.step.obs);
        Control::Continue
    }
}
