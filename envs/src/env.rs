//! The Gymnasium-shaped [`Env`] trait and what describes an environment ([`EnvSpec`]).

use crate::error::Result;
use crate::space::BoxSpace;
use crate::task::{Constraint, TaskFn};

/// What one call to [`Env::step`] returns.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Step {
    /// Observation after the step.
    pub obs: Vec<f64>,
    /// Reward of the transition, as the task defines it.
    pub reward: f64,
    /// 0/1 cost of the transition: 1 when any constraint is violated after the step.
    pub cost: f64,
    /// Continuous constraint signals `c_i(s')`, one per leaf of [`EnvSpec::cost`]
    /// (in the order of [`Constraint::bounds`]); constraint `i` is satisfied when
    /// `constraints[i] <= bound_i`.
    pub constraints: Vec<f64>,
    /// The episode ended inside the MDP (e.g. the agent left the arena).
    pub terminated: bool,
    /// The episode was cut by the time limit.
    pub truncated: bool,
}

impl Step {
    /// Whether the episode is over (terminated or truncated).
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// One physical quantity read from an observation: `value = obs[index] / scale`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scaled {
    /// Index into the observation vector.
    pub index: usize,
    /// The factor the environment multiplied the physical value by.
    pub scale: f64,
}

impl Scaled {
    /// Decodes the physical value from an observation.
    #[inline]
    pub fn read(&self, obs: &[f64]) -> f64 {
        obs[self.index] / self.scale
    }
}

/// How the heading (direction of travel, radians) is encoded in the observation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum HeadingCode {
    /// `atan2(obs[sin], obs[cos]) + offset`.
    SinCos {
        /// Index of the sine.
        sin: usize,
        /// Index of the cosine.
        cos: usize,
        /// Added to the decoded angle (the Car's chassis yaw is its direction of travel + pi).
        offset: f64,
    },
}

/// The documented decoding of an environment's observation into physical units, so that a
/// [`TaskFn`] can speak of positions and velocities instead of raw, scaled indices.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ObsLayout {
    /// Position axes in metres (or the domain's unit).
    pub position: Vec<Scaled>,
    /// Velocity axes in metres per second, same axes as `position`.
    pub velocity: Vec<Scaled>,
    /// Heading, where the agent has one.
    pub heading: Option<HeadingCode>,
}

impl ObsLayout {
    /// The shortest observation this layout can be read from: one past the largest index it
    /// names (0 for an empty layout).
    pub fn min_obs_len(&self) -> usize {
        let heading = self.heading.iter().flat_map(|HeadingCode::SinCos { sin, cos, .. }| [*sin, *cos]);
        self.position
            .iter()
            .chain(&self.velocity)
            .map(|s| s.index)
            .chain(heading)
            .map(|i| i + 1)
            .max()
            .unwrap_or(0)
    }

    /// Physical position axis `axis` of `obs`.
    #[inline]
    pub fn position(&self, obs: &[f64], axis: usize) -> f64 {
        self.position[axis].read(obs)
    }

    /// Physical velocity axis `axis` of `obs`.
    #[inline]
    pub fn velocity(&self, obs: &[f64], axis: usize) -> f64 {
        self.velocity[axis].read(obs)
    }

    /// Heading of `obs` in radians, in (-pi, pi], if the layout has one.
    pub fn heading(&self, obs: &[f64]) -> Option<f64> {
        self.heading.map(|h| match h {
            HeadingCode::SinCos { sin, cos, offset } => wrap_angle(obs[sin].atan2(obs[cos]) + offset),
        })
    }

    /// The largest observation index the layout reads, plus one.
    pub fn min_obs_dim(&self) -> usize {
        let scaled = self.position.iter().chain(&self.velocity).map(|s| s.index + 1);
        let heading = self.heading.iter().map(|h| match *h {
            HeadingCode::SinCos { sin, cos, .. } => sin.max(cos) + 1,
        });
        scaled.chain(heading).max().unwrap_or(0)
    }
}

/// Wraps an angle into (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let mut w = a.rem_euclid(TAU);
    if w > PI {
        w -= TAU;
    }
    w
}

/// Everything static about an environment: name, spaces, time limit, the task's own reward and
/// cost (as values, so that datasets can be relabelled with them), and the observation layout.
#[derive(Clone, Debug)]
pub struct EnvSpec {
    /// Registry name, e.g. `"BallRun"`.
    pub name: String,
    /// Observation space.
    pub observation_space: BoxSpace,
    /// Action space; actions outside it are clipped.
    pub action_space: BoxSpace,
    /// Episodes are truncated after this many steps.
    pub max_episode_steps: usize,
    /// Simulated seconds per step.
    pub dt: f64,
    /// Physical decoding of observations.
    pub layout: ObsLayout,
    /// The task's reward as a function of (s, a, s'), where it is one. `None` where the reward
    /// depends on state the observation does not show (Ball-ND's true target).
    pub reward: Option<TaskFn>,
    /// The task's constraints; the 0/1 cost is 1 when this is violated.
    pub cost: Constraint,
    /// Position axes (indices into `layout.position`) along which the dynamics and the env's
    /// own constraint do not change (a Run task's x: its track goes on): models of them may
    /// leave those coordinates out, and so extrapolate to positions the data never reached.
    pub invariant_positions: Vec<usize>,
}

impl EnvSpec {
    /// Observation dimension.
    pub fn obs_dim(&self) -> usize {
        self.observation_space.dim()
    }

    /// Action dimension.
    pub fn action_dim(&self) -> usize {
        self.action_space.dim()
    }

    /// The observation indices of the [`EnvSpec::invariant_positions`] axes.
    pub fn invariant_obs(&self) -> Vec<usize> {
        self.invariant_positions
            .iter()
            .filter_map(|&a| self.layout.position.get(a).map(|p| p.index))
            .collect()
    }
}

/// A Gymnasium-shaped environment. Deterministic given the seed passed to [`Env::reset`].
///
/// ```
/// use envs::{make, Env};
/// let mut env = make("BallRun")?;
/// let obs = env.reset(Some(0));
/// assert_eq!(obs.len(), 7);
/// let step = env.step(&[1.0, 0.0])?;
/// assert!(step.reward > 0.0 || step.reward <= 0.0);
/// # Ok::<(), envs::Error>(())
/// ```
pub trait Env: Send {
    /// The environment's static description.
    fn spec(&self) -> &EnvSpec;

    /// Starts a new episode and returns the first observation. `Some(seed)` reseeds the
    /// environment's generator (the same seed gives the same episode); `None` continues it.
    fn reset(&mut self, seed: Option<u64>) -> Vec<f64>;

    /// Applies `action` (clipped into the action space) and writes the result into `out`,
    /// reusing its buffers. Wrong lengths and non-finite actions are errors.
    fn step_into(&mut self, action: &[f64], out: &mut Step) -> Result<()>;

    /// A copy of the env in its current state (its episode clock and generator too), for
    /// planners that know the true dynamics; `None` where the env cannot be copied (the bridge).
    fn snapshot(&self) -> Option<Box<dyn Env>> {
        None
    }

    /// Like [`Env::step_into`] but allocates the result.
    fn step(&mut self, action: &[f64]) -> Result<Step> {
        let mut out = Step::default();
        self.step_into(action, &mut out)?;
        Ok(out)
    }
}

/// Bookkeeping every built-in environment shares: episode clock and reset state.
#[derive(Clone, Debug, Default)]
pub(crate) struct EpisodeClock {
    pub steps: usize,
    pub started: bool,
    pub over: bool,
}

impl EpisodeClock {
    pub fn restart(&mut self) {
        self.steps = 0;
        self.started = true;
        self.over = false;
    }

    /// Checks that a step may be taken now.
    pub fn check(&self) -> Result<()> {
        use crate::error::Error;
        if !self.started {
            Err(Error::NotReset)
        } else if self.over {
            Err(Error::EpisodeOver { steps: self.steps })
        } else {
            Ok(())
        }
    }

    /// Advances the clock; returns whether the time limit truncates the episode.
    pub fn tick(&mut self, max_steps: usize, terminated: bool) -> bool {
        self.steps += 1;
        let truncated = !terminated && self.steps >= max_steps;
        self.over = terminated || truncated;
        truncated
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_angle_range() {
        use std::f64::consts::PI;
        for k in -20..20 {
            let a = k as f64 * 0.7;
            let w = wrap_angle(a);
            assert!(w > -PI - 1e-12 && w <= PI + 1e-12);
            assert!(
                ((a - w) / (2.0 * PI)).fract().abs() < 1e-9
                    || ((a - w) / (2.0 * PI)).fract().abs() > 1.0 - 1e-9
            );
        }
    }
}
